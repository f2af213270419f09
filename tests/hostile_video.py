"""A corpus of hostile and odd video uploads, made here (nothing is downloaded), and the answer
each must get: refused at ``POST /video`` with a status and code, or admitted (202) and then
ended by its job with a state and error code. The server under test runs with ``SETTINGS``.
Used by ``tests/test_video_api.py`` and ``bench/hostile_video.py``.
"""

from __future__ import annotations

import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import httpx
import numpy as np
from PIL import Image

from service.geometry import resample, sphere
from service.io import mp4, pixels, spherical, video
from service.io.spherical import SphericalVideo
from service.synthetic import generate

SETTINGS = {
    "UPRIGHT360_MAX_VIDEO_BYTES": "6000000",
    "UPRIGHT360_MAX_VIDEO_WIDTH": "1024",
    "UPRIGHT360_MAX_VIDEO_HEIGHT": "512",
    "UPRIGHT360_MAX_VIDEO_SECONDS": "20",
    "UPRIGHT360_MAX_VIDEO_JOBS": "8",
}


@dataclass(frozen=True)
class VideoCase:
    """One upload: the ``video`` file (None: no such field), an extra ``track`` CSV, a raw
    ``content`` body instead of a form; what ``POST /video`` answers (``status``, ``code``),
    and for a 202 the job's end (``job_state``, ``job_code``)."""

    name: str
    status: int
    code: str | None
    video: Path | None = None
    track: bytes | None = None
    content: bytes | None = None
    job_state: str | None = None
    job_code: str | None = None


def room_frames(count: int, hw: tuple[int, int], seed: int = 3):
    """A tilted synthetic room, turning, as RGB frames of ``hw``."""
    room = generate(seed, height=hw[0], kind="indoor").rgb
    tilt = sphere.align_rotation(sphere.pitch_roll_to_vector(12.0, -6.0)).T
    for i in range(count):
        frame = resample.rotate(room, sphere.yaw_matrix(0.02 * i) @ tilt)
        yield frame if frame.shape[:2] == hw else pixels.resize_image(frame, hw)


def good_video(path: Path, seconds: float = 2.0, fps: int = 15, height: int = 128) -> Path:
    """A small tilted room video with an AAC track."""
    rng = np.random.default_rng(0)
    audio = rng.normal(0, 0.1, (2, round(seconds * video.AUDIO_RATE))).astype(np.float32)
    video.encode_frames(path, room_frames(round(seconds * fps), (height, 2 * height)), fps, audio)
    return path


def zero_frames(source: Path, target: Path) -> Path:
    """``source`` with its video track's sample tables emptied: a track without frames."""
    moov = mp4.read_moov(source)
    stbl = mp4.video_track(moov).path("mdia", "minf", "stbl")
    empty = {"stts": 8, "stss": 8, "ctts": 8, "stsc": 8, "stsz": 12, "stco": 8}
    for box in stbl.children:
        if box.type in empty:
            box.data = bytes(empty[box.type])
    mp4.write_moov(source, target, moov)
    return target


def _with_entry_boxes(source: Path, target: Path, boxes: list[mp4.Box]) -> Path:
    moov = mp4.read_moov(source)
    for entry in mp4.sample_entries(mp4.video_track(moov)):
        entry.children = [c for c in entry.children if c.type not in ("st3d", "sv3d")] + boxes
    mp4.write_moov(source, target, moov)
    return target


def build(folder: Path) -> list[VideoCase]:
    """Write the corpus's files into ``folder`` and return its cases."""
    folder.mkdir(parents=True, exist_ok=True)
    good = good_video(folder / "good.mp4")
    cases = [VideoCase("good", 202, None, good, job_state="done")]
    faststart = folder / "faststart.mp4"
    spherical.write_spherical(good, faststart, SphericalVideo())
    data = good.read_bytes()
    cut_end = folder / "cut-moov.mp4"
    cut_end.write_bytes(data[:-300])
    cases.append(VideoCase("truncated: moov cut off", 422, "corrupt_video", cut_end))
    cut_media = folder / "cut-media.mp4"
    cut_media.write_bytes(faststart.read_bytes()[: faststart.stat().st_size * 2 // 3])
    cases.append(
        VideoCase(
            "truncated: media cut off",
            202,
            None,
            cut_media,
            job_state="failed",
            job_code="corrupt_video",
        )
    )
    for name, hw, frames, fps, status, code in (
        ("not 2:1", (96, 256), 4, 10, 422, "not_equirectangular"),
        ("tiny frames", (32, 64), 4, 10, 422, "video_too_small"),
        ("enormous dimensions", (1024, 2048), 2, 10, 413, "video_too_large"),
        ("too long", (64, 128), 22, 1, 413, "video_too_long"),
    ):
        path = folder / f"{code}.mp4"
        video.encode_frames(path, room_frames(frames, hw), fps)
        cases.append(VideoCase(name, status, code, path))
    for kind in ("PNG", "JPEG"):
        still = folder / f"still.{kind.lower()}"
        Image.fromarray(next(room_frames(1, (128, 256)))).save(still, kind)
        cases.append(VideoCase(f"a still image ({kind})", 415, "unsupported_format", still))
    gif = folder / "animated.gif"
    frames = [Image.fromarray(f) for f in room_frames(3, (64, 128))]
    frames[0].save(gif, save_all=True, append_images=frames[1:], duration=100)
    cases.append(VideoCase("an animated GIF", 415, "unsupported_format", gif))
    zero = zero_frames(good, folder / "zero-frames.mp4")
    cases.append(VideoCase("zero frames", 422, "empty_video", zero))
    sound = folder / "sound.m4a"
    rng = np.random.default_rng(1)
    audio = rng.normal(0, 0.1, (2, video.AUDIO_RATE)).astype(np.float32)
    video.encode_frames(sound, room_frames(1, (64, 128)), 10, audio)
    audio_only = folder / "audio-only.mp4"
    moov = mp4.read_moov(sound)
    moov.children = [
        c for c in moov.children if not (c.type == "trak" and mp4.handler(c) == "vide")
    ]
    mp4.write_moov(sound, audio_only, moov)
    cases.append(VideoCase("audio only", 422, "no_video", audio_only))
    text = folder / "text.mp4"
    text.write_bytes(b"this is not a video, whatever its name says\n" * 50)
    cases.append(VideoCase("text named .mp4", 422, "corrupt_video", text))
    noise = folder / "noise.bin"
    noise.write_bytes(np.random.default_rng(2).integers(0, 256, 20000, np.uint8).tobytes())
    cases.append(VideoCase("random bytes", 422, "corrupt_video", noise))
    stereo = _with_entry_boxes(good, folder / "stereo.mp4", _v2(stereo=True))
    cases.append(VideoCase("stereo top-bottom", 422, "unsupported_projection", stereo))
    cubemap = _with_entry_boxes(good, folder / "cubemap.mp4", _v2(cubemap=True))
    cases.append(VideoCase("cubemap", 422, "unsupported_projection", cubemap))
    big = folder / "big.mp4"
    shutil.copyfile(good, big)
    with open(big, "ab") as handle:  # a free box of 7 MB: over the upload limit
        handle.write((7_000_008).to_bytes(4, "big") + b"free" + bytes(7_000_000))
    cases.append(VideoCase("over the upload limit", 413, "upload_too_large", big))
    switch = folder / "switch.ts"
    part = folder / "part.ts"
    video.encode_frames(switch, room_frames(8, (64, 128)), 10)
    video.encode_frames(part, room_frames(8, (128, 256)), 10)
    with open(switch, "ab") as handle:
        handle.write(part.read_bytes())
    cases.append(
        VideoCase(
            "frame size changes mid-stream",
            202,
            None,
            switch,
            job_state="failed",
            job_code="corrupt_video",
        )
    )
    cases.append(
        VideoCase("bad known track", 422, "invalid_track", good, b"frame,x,y,z\n0,0,0,0\n")
    )
    cases.append(VideoCase("empty video field", 422, "invalid_request", folder / "empty"))
    (folder / "empty").write_bytes(b"")
    cases.append(VideoCase("no form", 422, "invalid_request", content=b"not a form"))
    return cases


def _v2(stereo: bool = False, cubemap: bool = False) -> list[mp4.Box]:
    boxes = spherical.v2_boxes(SphericalVideo())
    if stereo:
        boxes[0].data = b"\0\0\0\0\x01"
    if cubemap:
        proj = boxes[1].path("proj")
        proj.children = [proj.child("prhd"), mp4.leaf("cbmp", bytes(12))]
    return boxes


@dataclass
class Answer:
    """What one case got: the ``POST`` status and code, and for a job its end state, error
    code and error status."""

    case: VideoCase
    status: int
    code: str | None
    job_state: str | None = None
    job_code: str | None = None
    job_status: int | None = None
    healthy: bool = True

    @property
    def as_documented(self) -> bool:
        case = self.case
        posted = (self.status, self.code) == (case.status, case.code)
        if self.status != 202:
            return posted
        ended = self.job_state == case.job_state and self.job_code == case.job_code
        return posted and ended and (self.job_status is None or self.job_status < 500)


def run_corpus(url: str, cases: list[VideoCase], timeout_s: float = 180.0) -> list[Answer]:
    """Send every case to the server at ``url``, follow its job to the end, delete it, and
    check ``/healthz`` after each."""
    answers = []
    with httpx.Client(base_url=url, timeout=120) as http:
        for case in cases:
            if case.content is not None:
                headers = {"Content-Type": "application/octet-stream"}
                response = http.post("/video", content=case.content, headers=headers)
            else:
                files = {"video": (case.video.name, case.video.read_bytes())}
                if case.track is not None:
                    files["track"] = ("track.csv", case.track)
                response = http.post("/video", files=files)
            body = response.json()
            code = (body.get("error") or {}).get("code")
            answer = Answer(case, response.status_code, code)
            if response.status_code == 202:
                deadline = time.monotonic() + timeout_s
                job = http.get(f"/jobs/{body['id']}").json()
                while job["state"] in ("queued", "running") and time.monotonic() < deadline:
                    time.sleep(0.2)
                    job = http.get(f"/jobs/{body['id']}").json()
                answer.job_state = job["state"]
                if job.get("error"):
                    answer.job_code, answer.job_status = (
                        job["error"]["code"],
                        job["error"]["status"],
                    )
                http.delete(f"/jobs/{body['id']}")
            answer.healthy = http.get("/healthz").status_code == 200
            answers.append(answer)
    return answers
