"""Who holds the GIL while several clients load ``/pipeline``: py-spy on a real server.

Starts ``upright360 serve`` on a free port (of another checkout with ``--checkout``, an
earlier commit, say), sends a real tilted 2048x1024 JPEG from ``--clients`` concurrent
clients, and lets py-spy (``pip install -e '.[bench]'``) sample the server for ``--seconds``
with ``--gil`` (only the thread holding the GIL is recorded). Prints the share of the wall
time in which some thread held the GIL, and the functions that held it most, as leaves and
(ours) inclusive of their callees, in shares of the GIL samples.

    python -m bench.profile_load \
        --image ../shared/data/panoramas/zillow__zind__floor_01_partial_room_01_pano_14.jpg
"""

from __future__ import annotations

import argparse
import asyncio
import shutil
import subprocess
import tempfile
import threading
from collections import Counter
from pathlib import Path

from bench.bench_service import photo_jpeg, throughput
from tests.server import running_server

RATE_HZ = 50


def gil_samples(raw: Path) -> tuple[int, Counter, Counter]:
    """(samples, per leaf function, per function of ``service/`` inclusive of its callees) of
    py-spy's raw output (``function (file:line);...;leaf (file:line) count`` per line)."""
    total, leaves, inclusive = 0, Counter(), Counter()
    for line in raw.read_text().splitlines():
        stack, count = line.rsplit(" ", 1)
        frames = stack.split(";")
        total += int(count)
        leaves[frames[-1].split(" (")[0]] += int(count)
        ours = {f.split(" (")[0] for f in frames if "service/" in f.split(" (", 1)[-1]}
        for name in ours:
            inclusive[name] += int(count)
    return total, leaves, inclusive


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--image", required=True, help="an upright room panorama (real photo)")
    parser.add_argument("--clients", type=int, default=4)
    parser.add_argument("--seconds", type=int, default=25)
    parser.add_argument("--top", type=int, default=12)
    parser.add_argument(
        "--checkout", type=Path, default=None, help="serve another checkout (an earlier commit)"
    )
    args = parser.parse_args()
    if shutil.which("py-spy") is None:
        raise SystemExit("py-spy is not installed: pip install -e '.[bench]'")
    body = photo_jpeg(args.image)
    with running_server(checkout=args.checkout) as (url, pid), tempfile.TemporaryDirectory() as tmp:
        per_client = max(4, args.seconds)  # keeps the load on for the whole sampling window
        load = threading.Thread(
            target=lambda: asyncio.run(throughput(url, "/pipeline", body, args.clients, per_client))
        )
        load.start()
        raw = Path(tmp) / "gil.txt"
        record = ["py-spy", "record", "--gil", "--nonblocking", "--format", "raw"]
        options = ["--rate", str(RATE_HZ), "--duration", str(args.seconds), "--pid", str(pid)]
        subprocess.run([*record, *options, "-o", str(raw)], check=True, capture_output=True)
        load.join()
        total, leaves, inclusive = gil_samples(raw)
    share = total / (RATE_HZ * args.seconds)
    print(f"{args.clients} clients on /pipeline: some thread held the GIL in {share:.1%} of")
    print(f"the wall time ({total} samples of {RATE_HZ * args.seconds}).")
    for title, counts in (("leaf functions", leaves), ("our functions, inclusive", inclusive)):
        print(f"--- {title}, share of the GIL samples")
        for name, count in counts.most_common(args.top):
            print(f"{count / total:6.1%}  {name}")


if __name__ == "__main__":
    main()
