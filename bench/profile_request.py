"""Where a request's time goes: cProfile of the engine on a real tilted 2048x1024 photo.

Decodes the JPEG and runs ``Engine.run_pipeline`` (the /pipeline work, one image thread, one
ONNX Runtime thread per session, as the service runs) ``--repeats`` times under cProfile,
then prints the functions with the most cumulative time, as a share of the whole.

    python -m bench.profile_request \
        --image ../shared/data/panoramas/zillow__zind__floor_01_partial_room_01_pano_14.jpg
"""

from __future__ import annotations

import argparse
import cProfile
import pstats

import cv2

from service.evaluation import poses
from service.geometry import sphere
from service.io import codecs
from service.io.decode import DecodeLimits, decode_panorama
from service.pipeline.engine import Engine


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--image", required=True, help="an upright panorama")
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--top", type=int, default=25)
    args = parser.parse_args()
    cv2.setNumThreads(1)
    upright = poses.load_rgb_panorama(args.image)
    v = sphere.pitch_roll_to_vector(20.0, 30.0)
    body = codecs.encode_image(poses.tilt(upright, v, (1024, 2048)), ".jpg", 90)
    engine = Engine.load()
    engine.warm_up()

    def request() -> None:
        decoded = decode_panorama(body, DecodeLimits())
        engine.run_pipeline(decoded.image)

    request()
    profile = cProfile.Profile()
    profile.enable()
    for _ in range(args.repeats):
        request()
    profile.disable()
    stats = pstats.Stats(profile)
    total = stats.total_tt
    print(f"{args.repeats} requests, {1000 * total / args.repeats:.0f} ms each (profiled)")
    print(f"{'cumulative':>10} {'share':>6}  function")
    rows = sorted(stats.stats.items(), key=lambda item: item[1][3], reverse=True)
    for (path, line, name), (_, _, _, cumulative, _) in rows[: args.top]:
        where = f"{path.split('site-packages/')[-1].split('/work/main/')[-1]}:{line}"
        per_request = 1000 * cumulative / args.repeats
        print(f"{per_request:8.1f} ms {cumulative / total:6.1%}  {name} ({where})")
    engine.close()


if __name__ == "__main__":
    main()
