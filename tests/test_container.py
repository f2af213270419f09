"""The container, built from the Dockerfile and served as docker-compose.yml runs it.

Podman (Debian's) builds the image and runs it with the compose service's settings: its
environment, a read-only root filesystem with a tmpfs on /tmp, its named volumes (the video
jobs' tmpfs) made with their driver options, its CPU and memory limits, the image's non-root
user. A panorama sent to /pipeline must come back levelled, with its depth.
No image registry is reachable here, so the base image the Dockerfile names (Debian bookworm)
is made from Debian's own packages when it is missing (debootstrap, trimmed like Debian's slim
image; the machine's CA bundle goes in beside it, named by pip's configuration, so that the
build's pip reaches PyPI through this network). The image's size is printed.

Podman runs with runc and ulimits of 4096 (crun and higher limits fail on these machines'
cgroups) and the build on the host's network, for pip.
"""

from __future__ import annotations

import base64
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import numpy as np
import pytest
import yaml

from service.api.client import UprightClient
from service.evaluation.depth_metrics import image_metrics
from service.geometry import resample, sphere
from service.io import codecs, spherical
from service.synthetic import generate
from tests import hostile_video
from tests.conftest import ROOT
from tests.server import free_port, wait_until_ready

pytestmark = pytest.mark.slow

BASE_IMAGE = "docker.io/library/debian:bookworm-slim"
IMAGE = "localhost/upright360:ci"
MIRROR = "http://deb.debian.org/debian"
PODMAN = ["podman", "--runtime", "runc"]
LIMITS = ["--ulimit", "nofile=4096:4096", "--ulimit", "nproc=4096:4096"]
SLIM = (  # what Debian's slim images leave out of every package
    "path-exclude /usr/share/doc/*\npath-include /usr/share/doc/*/copyright\n"
    "path-exclude /usr/share/man/*\npath-exclude /usr/share/info/*\n"
)


def podman(*args: str, timeout: float = 900, check: bool = True) -> subprocess.CompletedProcess:
    return subprocess.run(
        [*PODMAN, *args], capture_output=True, text=True, timeout=timeout, check=check
    )


def ca_bundle() -> Path:
    """The CA bundle pip is configured with on this machine (``PIP_CERT``, ``pip config``),
    or the system's."""
    named = os.environ.get("PIP_CERT")
    if not named:
        listed = subprocess.run(
            [sys.executable, "-m", "pip", "config", "get", "global.cert"],
            capture_output=True,
            text=True,
        )
        named = listed.stdout.strip() if listed.returncode == 0 else ""
    return Path(named or "/etc/ssl/certs/ca-certificates.crt")


def build_base(folder: Path) -> None:
    """The Debian bookworm base image from Debian's packages, tagged as the Dockerfile names
    it: debootstrap (minbase), apt's caches and lists emptied and documentation left out as in
    Debian's slim image, the machine's CA bundle with a pip configuration naming it."""
    root = folder / "root"
    subprocess.run(
        ["debootstrap", "--variant=minbase", "bookworm", str(root), MIRROR],
        capture_output=True,
        check=True,
        timeout=900,
    )
    for emptied in ("var/cache/apt/archives", "var/lib/apt/lists"):
        for item in (root / emptied).glob("*"):
            if item.is_file():
                item.unlink()
    for docs in ("usr/share/doc", "usr/share/man", "usr/share/info"):
        shutil.rmtree(root / docs, ignore_errors=True)
        (root / docs).mkdir()
    (root / "etc/dpkg/dpkg.cfg.d/slim").write_text(SLIM)
    (root / "etc/ssl/certs").mkdir(parents=True, exist_ok=True)
    shutil.copy(ca_bundle(), root / "etc/ssl/certs/machine-ca-bundle.pem")
    (root / "etc/pip.conf").write_text("[global]\ncert = /etc/ssl/certs/machine-ca-bundle.pem\n")
    archive = folder / "root.tar"
    subprocess.run(["tar", "-C", str(root), "-cf", str(archive), "."], check=True, timeout=300)
    podman("import", str(archive), BASE_IMAGE, timeout=300)


@pytest.fixture(scope="module")
def image(tmp_path_factory, request) -> str:
    """The image built from the Dockerfile (its base made first where missing)."""
    if shutil.which("podman") is None:
        pytest.skip("podman is not installed (.ci/run installs it)")
    if podman("image", "exists", BASE_IMAGE, check=False).returncode != 0:
        if shutil.which("debootstrap") is None or os.geteuid() != 0:
            pytest.skip("making the Debian base image needs debootstrap and root")
        build_base(tmp_path_factory.mktemp("base"))
    started = time.monotonic()
    podman("build", "--network", "host", "--pull=never", "--format", "docker", *LIMITS,
           "-t", IMAGE, str(ROOT), timeout=1800)  # fmt: skip
    size = int(podman("image", "inspect", IMAGE, "--format", "{{.Size}}").stdout)
    seconds = time.monotonic() - started
    capture = request.config.pluginmanager.get_plugin("capturemanager")
    with capture.global_and_fixture_disabled():  # CI's log shows it, whatever the capture
        print(f"\nupright360 image {IMAGE}: {size / 1e6:.0f} MB, built in {seconds:.0f} s")
    return IMAGE


def tmpfs_mount(compose: dict, mount: str) -> str:
    """Podman's ``--mount`` for one of the service's named volumes, a tmpfs as compose makes it
    from the volume's ``driver_opts`` (podman 4.3 takes no size in a volume's own options):
    its size and mode, owned by the image's user where compose names a uid."""
    volume, target = mount.split(":")[:2]
    opts = compose["volumes"][volume]["driver_opts"]
    assert opts["type"] == "tmpfs", f"the test makes tmpfs volumes only, not {opts['type']}"
    given = dict(item.split("=") for item in opts["o"].split(","))
    parts = [f"type=tmpfs,destination={target}", f"tmpfs-size={given['size']}"]
    parts += [f"tmpfs-mode={given['mode']}"] if "mode" in given else []
    parts += ["U=true"] if "uid" in given else []  # chowned to the container's user (10001)
    return ",".join(parts)


@pytest.fixture(scope="module")
def served(image) -> Iterator[tuple[str, str]]:
    """The image run as compose runs it; yields (base URL, container name)."""
    compose = yaml.safe_load((ROOT / "docker-compose.yml").read_text())
    service = compose["services"]["upright360"]
    limits = service["deploy"]["resources"]["limits"]
    options = ["--read-only"] if service.get("read_only") else []
    for mount in service.get("tmpfs", []):
        options += ["--tmpfs", mount]
    for key, value in service["environment"].items():
        options += ["-e", f"{key}={value}"]
    options += ["--cpus", str(limits["cpus"]), "--memory", str(limits["memory"])]
    port = free_port()
    name = f"upright360-test-{port}"
    for mount in service.get("volumes", []):
        options += ["--mount", tmpfs_mount(compose, mount)]
    podman("run", "-d", "--name", name, *LIMITS, *options, "-p", f"127.0.0.1:{port}:8000", image)
    url = f"http://127.0.0.1:{port}"

    def alive() -> None:
        state = podman("inspect", name, "--format", "{{.State.Running}}", check=False)
        if state.stdout.strip() != "true":
            logs = podman("logs", name, check=False)
            raise RuntimeError(f"the container stopped:\n{logs.stdout}{logs.stderr}")

    try:
        wait_until_ready(url, 180, alive)
        yield url, name
    finally:
        podman("rm", "-f", name, check=False, timeout=120)


def test_the_container_answers_pipeline_right(served):
    url, _ = served
    v = sphere.pitch_roll_to_vector(22.0, -12.0)
    room = generate(4_000_200, 512, "indoor")
    tilted = resample.rotate(room.rgb, sphere.align_rotation(v).T)
    truth = resample.rotate_depth(room.depth, sphere.align_rotation(v).T)
    body = codecs.encode_image(tilted, ".jpg", 92)
    response = httpx.post(f"{url}/pipeline", files={"image": ("room.jpg", body)}, timeout=180)
    answer = response.raise_for_status().json()
    assert answer["applied"] and sphere.angular_error_deg(np.array(answer["upright"]), v) < 3.0
    assert answer["depth_model"] == "depth" and answer["depth_metric"]
    depth = codecs.decode_depth_exr(base64.b64decode(answer["depth"]["data"]))
    assert depth.shape == truth.shape
    assert image_metrics(depth, truth)["abs_rel"] < 0.2  # the bundled model's own error
    aligned = codecs.decode_image(base64.b64decode(answer["aligned_image"]["data"]))
    assert aligned.shape == tilted.shape


def test_the_container_runs_as_a_user_on_a_read_only_root(served):
    _, name = served
    assert podman("exec", name, "id", "-u").stdout.strip() == "10001"
    assert podman("exec", name, "touch", "/app/written", check=False).returncode != 0
    assert podman("exec", name, "touch", "/tmp/written", check=False).returncode == 0
    assert podman("exec", name, "touch", "/jobs/written", check=False).returncode == 0
    models = httpx.get(f"{served[0]}/models", timeout=30).json()
    assert models["execution_providers"] == ["CPUExecutionProvider"]


def test_the_container_levels_a_video_in_its_jobs_volume(served, tmp_path):
    url, name = served
    clip = hostile_video.good_video(tmp_path / "clip.mp4", seconds=1.0)
    with UprightClient(url) as client:
        job = client.submit_video(clip, key_interval=5)
        done = client.wait(job.id, poll_s=0.5)
        assert done.state == "done" and done.summary.levelled_frames == 15
        levelled = client.download(job.id, "video", tmp_path / "levelled.mp4")
        assert spherical.read_spherical(levelled).whole_sphere
        assert podman("exec", name, "ls", f"/jobs/{job.id}").returncode == 0  # the volume holds it
