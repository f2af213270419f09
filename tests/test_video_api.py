"""Video jobs through a real uvicorn server with the shipped models: a job started, followed,
downloaded and deleted; the queue bound, cancelling, a client that goes away, a worker that
dies; and the hostile corpus (``tests/hostile_video.py``): every upload gets its documented
answer, never a 5xx, and the server and its workers live on."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import time
from pathlib import Path
from urllib.parse import urlparse

import httpx
import numpy as np
import pytest

from service.api import jobs
from service.api.client import ApiClientError, UprightClient
from service.cli.main import main
from service.geometry import sphere
from service.io import spherical, video
from service.pipeline.up_track import read_known_track
from tests import hostile_video
from tests import server as server_module
from tests.conftest import MODELS, running_server
from tests.test_mp4 import packets

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def corpus(tmp_path_factory) -> list[hostile_video.VideoCase]:
    return hostile_video.build(tmp_path_factory.mktemp("hostile-video"))


@pytest.fixture(scope="module")
def good(corpus) -> Path:
    return next(c.video for c in corpus if c.name == "good")


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    jobs = tmp_path_factory.mktemp("jobs")
    env = {**hostile_video.SETTINGS, "UPRIGHT360_JOB_DIR": str(jobs)}
    with running_server(env) as url:
        yield url, jobs


def wait(client: UprightClient, job_id: str, timeout_s: float = 120.0):
    deadline = time.monotonic() + timeout_s
    seen = []

    def note(job) -> None:
        seen.append(job)
        assert time.monotonic() < deadline, f"job {job_id} still {job.state}"

    job = client.wait(job_id, poll_s=0.2, on_progress=note)
    return job, seen


def test_a_job_is_started_followed_downloaded_and_deleted(server, good, tmp_path):
    url, folder = server
    with UprightClient(url) as client:
        job = client.submit_video(good, codec="h265", key_interval=5)
        assert job.state == "queued" and job.links["self"] == f"/jobs/{job.id}"
        assert job.input.width == 256 and job.input.audio[0].codec == "aac"
        assert job.input.notes == [
            "no spherical metadata: the 2:1 frames are taken as equirectangular"
        ]
        done, seen = wait(client, job.id)
        assert done.state == "done" and done.error is None
        progress = [j.progress for j in seen]
        assert progress == sorted(progress) and progress[-1] == 1.0
        assert done.summary.frames == 30 and done.summary.levelled_frames == 30
        assert done.summary.key_frames >= 6 and done.output.codec == "h265"
        levelled = client.download(job.id, "video", tmp_path / "levelled.mp4")
        assert video.probe(levelled, video.VideoLimits()).codec == "hevc"
        assert spherical.read_spherical(levelled).whole_sphere
        assert packets(levelled, "audio") == packets(good, "audio")
        track = client.download(job.id, "track.csv", tmp_path / "track.csv")
        assert len(read_known_track(track.read_text()).vectors) == 30
        client.download(job.id, "track.json", tmp_path / "track.json")
        assert client.delete_job(job.id).state == "done"
        with pytest.raises(ApiClientError) as gone:
            client.job(job.id)
        assert (gone.value.status, gone.value.code) == (404, "job_not_found")
        assert not (folder / job.id).exists()
        metrics = client.get("/metrics").text
        assert 'upright360_video_jobs_total{state="done"}' in metrics


def test_a_known_track_is_used_instead_of_an_estimate(server, good, tmp_path):
    url, _ = server
    track = tmp_path / "known.csv"
    track.write_text("time_s,pitch_deg,roll_deg\n0,12,-6\n10,12,-6\n")
    with UprightClient(url) as client:
        job = client.submit_video(good, track)
        done, _ = wait(client, job.id)
        assert done.state == "done" and done.summary.source == "request"
        assert done.summary.key_frames == 0 and done.options["track"] == "request"
        client.delete_job(job.id)


def test_a_job_survives_its_client_and_results_wait_for_it(server, good):
    url, _ = server
    with UprightClient(url) as first:
        job = first.submit_video(good)
        with pytest.raises(ApiClientError) as early:
            first.download(job.id, "video", os.devnull)
        assert (early.value.status, early.value.code) == (409, "job_not_done")
    time.sleep(1.0)  # nobody asks
    with UprightClient(url) as second:
        done, _ = wait(second, job.id)
        assert done.state == "done"
        second.delete_job(job.id)


def test_an_upload_cut_off_leaves_no_job_behind(server, good):
    url, folder = server
    before = {p.name for p in folder.iterdir()}
    address = urlparse(url)
    data = good.read_bytes()
    head = (
        f"POST /video HTTP/1.1\r\nHost: {address.hostname}\r\n"
        "Content-Type: multipart/form-data; boundary=XX\r\n"
        f"Content-Length: {len(data) + 200}\r\n\r\n"
        '--XX\r\nContent-Disposition: form-data; name="video"; filename="v.mp4"\r\n\r\n'
    ).encode()
    with socket.create_connection((address.hostname, address.port)) as sock:
        sock.sendall(head + data[: len(data) // 2])
    deadline = time.monotonic() + 10
    while {p.name for p in folder.iterdir()} != before and time.monotonic() < deadline:
        time.sleep(0.1)
    assert {p.name for p in folder.iterdir()} == before
    assert httpx.get(f"{url}/healthz").status_code == 200


def test_the_queue_is_bounded_and_a_running_job_can_be_cancelled(tmp_path, good):
    longer = hostile_video.good_video(tmp_path / "longer.mp4", seconds=12.0, height=256)
    env = {"UPRIGHT360_JOB_DIR": str(tmp_path / "jobs"), "UPRIGHT360_MAX_VIDEO_JOBS": "1"}
    with running_server(env) as url, UprightClient(url) as client:
        job = client.submit_video(longer)
        refused = httpx.post(f"{url}/video", files={"video": ("v.mp4", good.read_bytes())})
        assert refused.status_code == 429 and refused.json()["error"]["code"] == "queue_full"
        assert int(refused.headers["Retry-After"]) > 0
        deadline = time.monotonic() + 60
        while client.job(job.id).state != "running":
            assert time.monotonic() < deadline
            time.sleep(0.2)
        cancelled = client.delete_job(job.id)
        assert cancelled.state == "cancelled"
        with pytest.raises(ApiClientError):
            client.job(job.id)
        deadline = time.monotonic() + 30
        while (tmp_path / "jobs" / job.id).exists():  # its worker stops and removes it
            assert time.monotonic() < deadline
            time.sleep(0.2)
        again = client.submit_video(good)  # the slot is free again
        assert wait(client, again.id)[0].state == "done"


def worker_pids(server_pid: int) -> list[int]:
    out = subprocess.run(
        ["ps", "-o", "pid=,args=", "--ppid", str(server_pid)], capture_output=True, text=True
    )
    return [int(line.split()[0]) for line in out.stdout.splitlines() if "spawn" in line]


def test_a_worker_that_dies_fails_its_job_and_the_next_job_runs(tmp_path, good):
    longer = hostile_video.good_video(tmp_path / "longer.mp4", seconds=12.0, height=256)
    env = {"UPRIGHT360_JOB_DIR": str(tmp_path / "jobs")}
    with (
        server_module.running_server({"UPRIGHT360_MODELS_DIR": str(MODELS), **env}) as (url, pid),
        UprightClient(url) as client,
    ):
        first = client.submit_video(longer)
        deadline = time.monotonic() + 60
        while client.job(first.id).state != "running":
            assert time.monotonic() < deadline
            time.sleep(0.2)
        before = set(worker_pids(pid))
        for child in before:
            os.kill(child, signal.SIGKILL)  # the prober and the video worker
        failed, _ = wait(client, first.id)
        assert failed.state == "failed" and failed.error.code == "worker_lost"
        after = client.submit_video(good)
        assert wait(client, after.id)[0].state == "done"
        assert set(worker_pids(pid)).isdisjoint(before)


def test_hostile_videos_get_their_documented_answers(server, corpus):
    url, _ = server
    answers = hostile_video.run_corpus(url, corpus)
    wrong = [
        (a.case.name, a.status, a.code, a.job_state, a.job_code)
        for a in answers
        if not a.as_documented
    ]
    assert not wrong
    assert all(a.healthy for a in answers) and not any(a.status >= 500 for a in answers)
    assert {a.case.name for a in answers if a.status == 202} >= {"good", "truncated: media cut off"}


def test_the_api_key_guards_the_video_routes(tmp_path, good):
    env = {"UPRIGHT360_JOB_DIR": str(tmp_path / "jobs"), "UPRIGHT360_API_KEY": "k3y"}
    with running_server(env) as url:
        files = {"video": ("v.mp4", good.read_bytes())}
        assert httpx.post(f"{url}/video", files=files).status_code == 401
        assert httpx.get(f"{url}/jobs/{'0' * 32}").status_code == 401
        answer = httpx.get(f"{url}/jobs/{'0' * 32}", headers={"X-API-Key": "k3y"})
        assert answer.status_code == 404 and answer.json()["error"]["code"] == "job_not_found"


def test_the_track_of_a_levelled_job_matches_a_known_tilt(server, tmp_path):
    url, _ = server
    path = hostile_video.good_video(tmp_path / "tilted.mp4", seconds=1.0, height=256)
    with UprightClient(url) as client:
        job = client.submit_video(path)
        assert wait(client, job.id)[0].state == "done"
        track = read_known_track(
            client.download(job.id, "track.csv", tmp_path / "t.csv").read_text()
        )
        client.delete_job(job.id)
    # hostile_video.room_frames: frame i is the room tilted to v, then turned by 0.02 i
    # radians about its z, so its up vector is v turned so
    v = sphere.pitch_roll_to_vector(12.0, -6.0)
    truth = np.array([sphere.yaw_matrix(0.02 * i) @ v for i in range(len(track.vectors))])
    assert sphere.angular_error_deg(track.vectors, truth).max() < 1.0


def test_the_command_levels_through_a_server(server, good, tmp_path, capsys):
    url, folder = server
    target = tmp_path / "remote.mp4"
    assert main(["video", str(good), str(target), "--url", url, "--quiet"]) == 0
    assert "30 of 30 frames levelled" in capsys.readouterr().out
    assert spherical.read_spherical(target).whole_sphere
    assert (tmp_path / "remote.track.csv").is_file() and (tmp_path / "remote.track.json").is_file()
    assert not [p for p in folder.iterdir() if jobs.JOB_ID.match(p.name)]  # deleted
