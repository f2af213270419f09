"""Video jobs: their files and state in one folder that every process serving them shares,
a bounded number of them, and the worker processes that level them.

A job is a folder ``<job_dir>/<id>/`` (``id``: 32 hex digits): ``state.json`` (what
``GET /jobs/{id}`` answers, replaced whole at every change), ``input`` (the upload, deleted
as soon as the job finishes), ``track-in.csv`` (a caller's known track), and once done
``levelled.mp4``, ``track.csv`` and ``track.json``. A ``deleted`` file marks a job cancelled
or deleted by ``DELETE /jobs/{id}``: from then on it answers 404, its worker stops at the
next frame and removes the folder (a job not running is removed at once). A finished job's
folder is removed ``job_ttl_s`` after it finished (``JobStore.sweep``, run by every server
process every ``SWEEP_S``), and a folder without a state (an upload that never finished)
``ORPHAN_S`` after it was made. Since the state lives in files, any worker process and any
replica that shares ``job_dir`` answers for any job; the number of jobs queued or running is
counted there, under a lock file, so the bound holds for all of them together.

Each server process levels the jobs it admitted on ``video_workers`` worker processes of its
own (``ChildProcess``: spawned, the engine loaded once, started again after one dies), so a
video that crashes FFmpeg or exhausts memory ends a worker, never the server. The headers of
uploads are read in such a process too. A job whose worker dies fails with
``worker_lost``; one that reports no progress for ``video_stall_s`` is ended the same way;
a job whose owner went away (a server restarted) is marked so after ``video_stall_s``.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import logging
import multiprocessing
import os
import queue
import re
import secrets
import shutil
import threading
import time
import traceback
from collections.abc import Callable, Iterator
from datetime import UTC, datetime
from multiprocessing.connection import Connection
from pathlib import Path

from service.api.errors import INPUT_STATUS
from service.api.metrics import Metrics
from service.api.settings import Settings
from service.errors import InputError
from service.io import files
from service.io.video import EncodeOptions
from service.pipeline.engine import Engine, UprightOptions
from service.pipeline.up_track import TrackSettings, read_known_track, track_csv, track_json
from service.pipeline.video import CancelledError, Progress, VideoOptions, level_video, read_input

LOG = logging.getLogger("upright360.jobs")
JOB_ID = re.compile(r"^[0-9a-f]{32}$")
ACTIVE = ("queued", "running")
SWEEP_S = 30.0
ORPHAN_S = 3600.0
PROGRESS_S = 0.5  # the least time between two writes of a running job's progress
PROBE_TIMEOUT_S = 60.0
CANCEL_GRACE_S = 15.0  # a deleted job's worker is ended when it has not stopped by then
WORKER_NICE = 5  # video workers yield to image requests on the same cores
INPUT, TRACK_IN = "input", "track-in.csv"
VIDEO, TRACK_CSV, TRACK_JSON = "levelled.mp4", "track.csv", "track.json"


def iso(seconds: float | None) -> str | None:
    """A POSIX time as ISO 8601 UTC, or None."""
    if seconds is None:
        return None
    return datetime.fromtimestamp(seconds, UTC).isoformat(timespec="milliseconds")


class JobStore:
    """The jobs' folders under ``root`` (module docstring)."""

    def __init__(self, root: Path, ttl_s: float, stall_s: float) -> None:
        self.root = Path(root)
        self.ttl_s, self.stall_s = ttl_s, stall_s
        self.root.mkdir(parents=True, exist_ok=True)

    def folder(self, job_id: str) -> Path:
        """A job's folder; ``ValueError`` for an id that is not one of ours."""
        if not JOB_ID.match(job_id):
            raise ValueError(f"not a job id: {job_id!r}")
        return self.root / job_id

    def reserve(self) -> tuple[str, Path]:
        """A new job's id and its (empty) folder."""
        job_id = secrets.token_hex(16)
        folder = self.folder(job_id)
        folder.mkdir()
        return job_id, folder

    @contextlib.contextmanager
    def _lock(self) -> Iterator[None]:
        with open(self.root / ".lock", "a+") as handle:
            fcntl.flock(handle, fcntl.LOCK_EX)
            try:
                yield
            finally:
                fcntl.flock(handle, fcntl.LOCK_UN)

    def read(self, job_id: str) -> dict | None:
        """A job's state; None for an unknown, deleted or unreadable one."""
        try:
            folder = self.folder(job_id)
        except ValueError:
            return None
        if (folder / "deleted").exists():
            return None
        try:
            return json.loads((folder / "state.json").read_text())
        except (OSError, ValueError):
            return None

    def _write(self, job_id: str, state: dict) -> None:
        folder = self.folder(job_id)
        if not folder.is_dir():
            return
        state["updated_at"] = time.time()
        files.write_whole(folder / "state.json", json.dumps(state).encode())

    def update(self, job_id: str, only_if: str | None = None, **fields: object) -> dict | None:
        """Change some fields of a job's state, under the lock (``only_if``: only while its
        state is that); the state, or None where it is gone."""
        with self._lock():
            state = self.read(job_id)
            if state is None or (only_if is not None and state["state"] != only_if):
                return state
            state.update(fields)
            self._write(job_id, state)
            return state

    def deleted_at(self, job_id: str) -> float | None:
        """When a job was marked deleted, or None."""
        try:
            return (self.folder(job_id) / "deleted").stat().st_mtime
        except (OSError, ValueError):
            return None

    def _states(self) -> Iterator[tuple[str, dict | None, Path]]:
        for folder in self.root.iterdir():
            if JOB_ID.match(folder.name):
                yield folder.name, self.read(folder.name), folder

    def active(self) -> int:
        """Jobs queued or running."""
        return sum(1 for _, state, _ in self._states() if state and state["state"] in ACTIVE)

    def admit(self, job_id: str, state: dict, limit: int) -> bool:
        """Write a new job's first state if fewer than ``limit`` jobs are active (under the
        lock, so that processes admitting at once cannot pass the bound together)."""
        with self._lock():
            if self.active() >= limit:
                return False
            self._write(job_id, state)
            return True

    def delete(self, job_id: str) -> dict | None:
        """Mark a job deleted and return its last state (None where unknown); a job not
        running is removed at once, a running one by its worker."""
        state = self.read(job_id)
        if state is None:
            return None
        folder = self.folder(job_id)
        (folder / "deleted").touch()
        if state["state"] != "running":
            shutil.rmtree(folder, ignore_errors=True)
        if state["state"] in ACTIVE:
            state = {**state, "state": "cancelled", "phase": "finished"}
        return state

    def fail(self, job_id: str, code: str, message: str, status: int) -> None:
        """End an active job with an error."""
        now = time.time()
        self.update(
            job_id,
            state="failed",
            phase="finished",
            error={"code": code, "message": message, "status": status},
            finished_at=now,
            expires_at=now + self.ttl_s,
        )
        self.folder(job_id).joinpath(INPUT).unlink(missing_ok=True)

    def sweep(self, now: float | None = None, owned: frozenset[str] = frozenset()) -> None:
        """Remove expired and orphaned folders; fail active jobs not ``owned`` here whose
        state has not changed for ``stall_s`` (their owner went away)."""
        now = time.time() if now is None else now
        for job_id, state, folder in list(self._states()):
            if state is None:
                deleted = (folder / "deleted").exists()
                try:
                    age = now - folder.stat().st_mtime
                except OSError:
                    continue
                if age > (self.stall_s if deleted else ORPHAN_S):
                    shutil.rmtree(folder, ignore_errors=True)
            elif state["state"] in ACTIVE:
                if job_id not in owned and now - state["updated_at"] > self.stall_s:
                    message = "the process that held this job went away; send the video again"
                    self.fail(job_id, "worker_lost", message, 500)
            elif state.get("expires_at") and now > state["expires_at"]:
                shutil.rmtree(folder, ignore_errors=True)


class ChildLostError(RuntimeError):
    """A child process died, or was ended, before it answered."""


class ChildProcess:
    """A process of its own that answers requests one at a time over a pipe: ``target(conn,
    *args)`` runs in it (spawned, so that it shares no thread or lock with the server). Started
    when first called, and again after it dies or is ended."""

    def __init__(self, target: Callable[..., None], args: tuple, name: str) -> None:
        self.target, self.args, self.name = target, args, name
        self._process: multiprocessing.process.BaseProcess | None = None
        self._conn: Connection | None = None
        self._lock = threading.Lock()

    def _start(self) -> None:
        context = multiprocessing.get_context("spawn")
        ours, theirs = context.Pipe()
        self._process = context.Process(
            target=self.target, args=(theirs, *self.args), name=self.name, daemon=True
        )
        self._process.start()
        theirs.close()
        self._conn = ours

    @property
    def pid(self) -> int | None:
        """The process's id while it runs."""
        return self._process.pid if self._process and self._process.is_alive() else None

    def call(
        self,
        request: object,
        timeout_s: float | None = None,
        keep_waiting: Callable[[], bool] | None = None,
    ) -> object:
        """Send ``request`` and wait for the answer; ``ChildLostError`` where the process dies,
        or is ended because ``timeout_s`` passed or ``keep_waiting()`` said no."""
        with self._lock:
            if self._process is None or not self._process.is_alive():
                self._start()
            assert self._conn is not None and self._process is not None
            start = time.monotonic()
            try:
                self._conn.send(request)
                while not self._conn.poll(0.5):
                    if not self._process.is_alive():
                        raise ChildLostError(f"{self.name} ended ({self._process.exitcode})")
                    late = timeout_s is not None and time.monotonic() - start > timeout_s
                    if late or (keep_waiting is not None and not keep_waiting()):
                        self._end()
                        raise ChildLostError(f"{self.name} was ended")
                return self._conn.recv()
            except (EOFError, OSError) as exc:
                self._end()
                raise ChildLostError(f"{self.name} ended ({exc})") from exc

    def _end(self) -> None:
        if self._process is not None:
            self._process.kill()
            self._process.join(5)
        self._process, self._conn = None, None

    def close(self) -> None:
        """End the process."""
        with self._lock:
            if self._conn is not None:
                with contextlib.suppress(OSError):
                    self._conn.send(None)
            if self._process is not None:
                self._process.join(5)
            self._end()


def _probe_loop(conn: Connection, settings: Settings) -> None:
    """The probing process: a path in, ``("ok", (info, spherical, notes))`` or
    ``("error", (code, message))`` out, until None."""
    limits = settings.video_limits()
    while (path := conn.recv()) is not None:
        try:
            conn.send(("ok", read_input(path, limits)))
        except InputError as exc:
            conn.send(("error", (exc.code, exc.message)))


def _level_loop(conn: Connection, settings: Settings) -> None:
    """A video worker: job ids in, ``"finished"`` out once each is, until None."""
    with contextlib.suppress(OSError):
        os.nice(WORKER_NICE)
    engine = video_engine(settings)
    engine.warm_up()
    store = JobStore(settings.job_dir, settings.job_ttl_s, settings.video_stall_s)
    while (job_id := conn.recv()) is not None:
        try:
            run_job(store, engine, settings, job_id)
        except Exception:  # the job is failed inside; the worker lives on
            LOG.exception("video job %s", job_id)
        conn.send("finished")
    engine.close()


def video_engine(settings: Settings) -> Engine:
    """The engine a video is levelled with: the upright models on the settings' execution
    providers, no depth model."""
    return settings.load_engine(
        settings.upright_threads, image_threads=settings.video_threads, with_depth=False
    )


def video_options(settings: Settings, options: dict) -> VideoOptions:
    """``VideoOptions`` from a request's ``options`` (``orientation``, ``codec``, ``crf``,
    ``preset``, ``key_interval``; the API's and the CLI's) and the settings."""
    return VideoOptions(
        UprightOptions(orientation=options["orientation"]),
        TrackSettings(key_interval=int(options["key_interval"])),
        encode=EncodeOptions(options["codec"], options["crf"], options["preset"]),
        threads=settings.video_threads,
        codec_threads=settings.video_threads,
        limits=settings.video_limits(),
        keep_location=settings.keep_location,
    )


def run_job(store: JobStore, engine: Engine, settings: Settings, job_id: str) -> None:
    """Level one job's video (in a worker), its state kept up to date in its folder."""
    state = store.read(job_id)
    if state is None or state["state"] != "queued":
        return
    folder = store.folder(job_id)
    started = time.time()
    store.update(job_id, state="running", phase="analysing", started_at=started)
    if store.read(job_id) is None:
        shutil.rmtree(folder, ignore_errors=True)  # deleted as it started
        return
    last = [0.0]

    def progress(p: Progress) -> None:
        now = time.monotonic()
        if now - last[0] >= PROGRESS_S or p.fraction >= 1.0:
            last[0] = now
            fields = {"phase": p.phase, "progress": round(p.fraction, 4)}
            fields |= {"frames_done": p.frames_done, "frames_total": p.frames_total}
            store.update(job_id, **fields)

    def cancelled() -> bool:
        return (folder / "deleted").exists()

    try:
        known = None
        if (folder / TRACK_IN).exists():
            known = read_known_track((folder / TRACK_IN).read_text())
        options = video_options(settings, state["options"])
        result = level_video(
            folder / INPUT, folder / VIDEO, engine, options, known, progress, cancelled
        )
        files.write_whole(folder / TRACK_CSV, track_csv(result.track).encode())
        files.write_whole(folder / TRACK_JSON, json.dumps(track_json(result.track)).encode())
        finished = time.time()
        output = {
            "codec": result.encode.codec,
            "crf": result.encode.quality,
            "preset": result.encode.preset,
            "pixel_format": result.pixel_format,
            "bytes": (folder / VIDEO).stat().st_size,
        }
        notes = list(dict.fromkeys([*(state["input"] or {}).get("notes", []), *result.notes]))
        store.update(
            job_id,
            state="done",
            phase="finished",
            progress=1.0,
            summary=result.track.summary(),
            output=output,
            timings_s={k: round(v, 3) for k, v in result.timings_s.items()},
            input={**state["input"], "notes": notes},
            finished_at=finished,
            expires_at=finished + store.ttl_s,
        )
    except CancelledError:
        shutil.rmtree(folder, ignore_errors=True)
        return
    except InputError as exc:
        _drop_results(folder)
        store.fail(job_id, exc.code, exc.message, INPUT_STATUS.get(exc.code, 422))
    except Exception as exc:
        _drop_results(folder)
        if isinstance(exc, OSError) and exc.errno == errno.ENOSPC:
            message = "the job folder filled up while the result was written; send it later"
            store.fail(job_id, "no_space", message, 503)
        else:
            LOG.error("video job %s: %s", job_id, traceback.format_exc())
            store.fail(job_id, "internal_error", f"internal error: {type(exc).__name__}", 500)
    finally:
        for name in (INPUT, TRACK_IN):
            folder.joinpath(name).unlink(missing_ok=True)
        if cancelled():
            shutil.rmtree(folder, ignore_errors=True)


def _drop_results(folder: Path) -> None:
    """Remove what a failed job wrote (whole or in part)."""
    for path in folder.glob("*"):
        if path.name.startswith((VIDEO, TRACK_CSV, TRACK_JSON)):
            path.unlink(missing_ok=True)


class VideoJobs:
    """This server process's share of the video jobs: the store, the probing process, the
    queue of the jobs it admitted and the workers that level them (module docstring)."""

    def __init__(self, settings: Settings, metrics: Metrics) -> None:
        self.settings, self.metrics = settings, metrics
        self.store = JobStore(settings.job_dir, settings.job_ttl_s, settings.video_stall_s)
        self.prober = ChildProcess(_probe_loop, (settings,), "upright360-probe")
        self._queue: queue.Queue[str | None] = queue.Queue()
        self._owned: set[str] = set()
        self._workers = [
            ChildProcess(_level_loop, (settings,), f"upright360-video-{i}")
            for i in range(settings.video_workers)
        ]
        self._closing = threading.Event()
        self._threads = [
            threading.Thread(target=self._serve, args=(w,), name=w.name, daemon=True)
            for w in self._workers
        ]
        self._threads.append(threading.Thread(target=self._sweep, name="upright360-sweep"))
        for thread in self._threads:
            thread.daemon = True
            thread.start()

    def probe(self, path: Path) -> tuple:
        """``pipeline.video.read_input`` of an upload, in the probing process;
        ``InputError`` as it raises, ``corrupt_video`` where the file ends that process."""
        try:
            kind, value = self.prober.call(str(path), PROBE_TIMEOUT_S)
        except ChildLostError as exc:
            raise InputError(
                "corrupt_video", f"the file's header could not be read ({exc})"
            ) from exc
        if kind == "error":
            raise InputError(*value)
        return value

    def submit(self, job_id: str) -> None:
        """Queue an admitted job here."""
        self._owned.add(job_id)
        self._queue.put(job_id)

    def _serve(self, worker: ChildProcess) -> None:
        while (job_id := self._queue.get()) is not None:
            try:
                self._level(worker, job_id)
            except Exception:  # a job's failure never ends the thread
                LOG.exception("video job %s", job_id)
            finally:
                self._owned.discard(job_id)

    def _level(self, worker: ChildProcess, job_id: str) -> None:
        store = self.store
        if store.read(job_id) is None:
            return  # deleted while it waited
        began = time.monotonic()

        def keep_waiting() -> bool:
            if self._closing.is_set():
                return False
            deleted = store.deleted_at(job_id)
            if deleted is not None:  # the worker stops by itself at the next frame
                return time.time() - deleted < CANCEL_GRACE_S
            state = store.read(job_id)
            return state is None or time.time() - state["updated_at"] < store.stall_s

        try:
            worker.call(job_id, keep_waiting=keep_waiting)
        except ChildLostError as exc:
            message = f"the worker levelling this video stopped ({exc}); later jobs run"
            store.fail(job_id, "worker_lost", message, 500)
        state = store.read(job_id) or {"state": "cancelled"}  # gone: deleted
        frames = (state.get("summary") or {}).get("frames", 0)
        self.metrics.record_video_job(state["state"], frames, time.monotonic() - began)

    def _sweep(self) -> None:
        while not self._closing.wait(SWEEP_S):
            try:
                for job_id in list(self._owned):  # a job waiting here is not lost
                    self.store.update(job_id, only_if="queued")
                self.store.sweep(owned=frozenset(self._owned))
            except OSError:
                LOG.exception("sweeping %s", self.store.root)

    def close(self) -> None:
        """Stop the threads and end the processes (a job in progress is failed as lost)."""
        self._closing.set()
        for _ in self._workers:
            self._queue.put(None)
        for child in [*self._workers, self.prober]:
            child.close()
