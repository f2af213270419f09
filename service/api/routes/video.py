"""``POST /video`` and ``/jobs/{id}``: a 360 video levelled as a job a client starts, follows,
fetches and deletes (``api.jobs`` holds the jobs, ``pipeline.video`` levels them).

``POST /video`` streams the upload into the job's folder, reads its header in the probing
process (a video that cannot be levelled is refused at once, 4xx), and answers 202 with the
job: ``Location`` and ``links.self`` point at ``GET /jobs/{id}``, which gives the state,
the phase, the progress and, once done, the figures and the links of the downloads. The
job runs whether or not the client stays. Beyond ``max_video_jobs`` queued or running, 429
``queue_full`` (``Retry-After``), before the body is read.
"""

from __future__ import annotations

import pathlib
import shutil
import time

from fastapi import APIRouter, Path, Query, Request
from fastapi.responses import FileResponse, JSONResponse, Response
from starlette.concurrency import run_in_threadpool

from service.api import jobs
from service.api.errors import ApiError
from service.api.resources import API_KEY, ResourcesDep
from service.api.routes.common import ORIENTATION_QUERY, UNAUTHORIZED, error_responses
from service.api.schemas import (
    JobResponse,
    Orientation,
    VideoCodec,
    VideoPreset,
)
from service.api.uploads import VIDEO_REQUEST_BODY, read_video_upload
from service.errors import InputError
from service.io.spherical import SphericalVideo
from service.io.video import VideoInfo
from service.pipeline.up_track import TrackSettings, read_known_track

router = APIRouter(dependencies=API_KEY)
RETRY_AFTER_S = 30
ID_PATH = Path(description="the job's id (32 hex digits; any other is not found)")

VIDEO_ERRORS = error_responses(
    {
        401: UNAUTHORIZED,
        413: "upload_too_large, video_too_large (frames), video_too_long",
        415: "unsupported_format: not a video container, a still image, no decoder",
        422: "corrupt_video, no_video, empty_video, not_equirectangular, "
        "unsupported_projection, video_too_small, invalid_track or invalid_request",
        429: "queue_full: max_video_jobs queued or running (Retry-After)",
        503: "not_ready, or no_space: the job folder is full (Retry-After)",
    }
)
JOB_ERRORS = error_responses(
    {
        401: UNAUTHORIZED,
        404: "job_not_found: unknown, deleted or expired",
        409: "job_not_done: the job has no result (yet)",
        503: "not_ready",
    }
)


def input_fields(info: VideoInfo, found: SphericalVideo | None, notes: list[str]) -> dict:
    """The job's ``input`` (``VideoInputInfo``) from ``pipeline.video.read_input``."""
    spherical = None
    if found is not None:
        spherical = {
            "version": found.version,
            "projection": found.projection,
            "stereo": found.stereo,
            "yaw_deg": found.yaw_deg,
            "pitch_deg": found.pitch_deg,
            "roll_deg": found.roll_deg,
            "software": found.software,
        }
    return {
        "container": info.container,
        "codec": info.codec,
        "width": info.width,
        "height": info.height,
        "pixel_format": info.pixel_format,
        "frame_rate": float(info.frame_rate),
        "frames": info.frames,
        "duration_s": info.duration_s,
        "audio": [
            {
                "index": a.index,
                "codec": a.codec,
                "sample_rate": a.sample_rate,
                "channels": a.channels,
            }
            for a in info.audio
        ],
        "spherical": spherical,
        "notes": notes,
    }


def job_response(state: dict) -> JobResponse:
    """The answer of ``GET /jobs/{id}`` from a job's stored state."""
    job_id = state["id"]
    links = {"self": f"/jobs/{job_id}"}
    if state["state"] == "done":
        links |= {
            "video": f"/jobs/{job_id}/video",
            "track_csv": f"/jobs/{job_id}/track.csv",
            "track_json": f"/jobs/{job_id}/track.json",
        }
    eta = None
    progress = float(state.get("progress") or 0.0)
    if state["state"] == "running" and state.get("started_at") and progress > 0.02:
        elapsed = time.time() - state["started_at"]
        eta = round(elapsed * (1.0 - progress) / progress, 1)
    return JobResponse(
        id=job_id,
        state=state["state"],
        phase=state["phase"],
        progress=progress,
        frames_done=state.get("frames_done", 0),
        frames_total=state.get("frames_total", 0),
        created_at=jobs.iso(state["created_at"]),
        started_at=jobs.iso(state.get("started_at")),
        finished_at=jobs.iso(state.get("finished_at")),
        expires_at=jobs.iso(state.get("expires_at")),
        options=state["options"],
        input=state.get("input"),
        summary=state.get("summary"),
        output=state.get("output"),
        timings_s=state.get("timings_s") or {},
        eta_s=eta,
        error=state.get("error"),
        links=links,
    )


@router.post(
    "/video",
    status_code=202,
    response_model=JobResponse,
    openapi_extra={"requestBody": VIDEO_REQUEST_BODY},
    responses={**VIDEO_ERRORS, 202: {"description": "the job, queued; Location: /jobs/{id}"}},
)
async def post_video(
    resources: ResourcesDep,
    request: Request,
    orientation: Orientation = ORIENTATION_QUERY,
    codec: VideoCodec | None = Query(None, description="the output's codec (default: settings)"),
    crf: int | None = Query(
        None, ge=0, le=51, description="constant rate factor (default: 18 for h264, 20 h265)"
    ),
    preset: VideoPreset | None = Query(None, description="encoder preset (default: settings)"),
    key_interval: int = Query(
        TrackSettings.key_interval,
        ge=1,
        le=600,
        description="frames between key frames (an estimate runs on each; more often where "
        "the camera turns fast)",
    ),
) -> Response:
    """Level a 360 video as a job (202 with the job; ``GET /jobs/{id}`` to follow it)."""
    settings, store = resources.settings, resources.jobs.store
    if store.active() >= settings.max_video_jobs:
        raise _queue_full(settings.max_video_jobs)
    try:
        job_id, folder = store.reserve()
    except OSError as exc:
        raise _no_space(exc) from exc
    try:
        with open(folder / jobs.INPUT, "wb") as sink:
            track = await read_video_upload(request, settings.max_video_bytes, sink)
        if track is not None:  # up to 32 MB of CSV: parsed off the event loop
            await run_in_threadpool(_keep_track, track, folder / jobs.TRACK_IN)
        info, found, notes = await run_in_threadpool(resources.jobs.probe, folder / jobs.INPUT)
        options = {
            "orientation": orientation,
            "codec": codec or settings.video_codec,
            "crf": settings.video_crf if crf is None else crf,
            "preset": preset or settings.video_preset,
            "key_interval": key_interval,
            "track": "request" if track is not None else "image",
        }
        state = {
            "id": job_id,
            "state": "queued",
            "phase": "queued",
            "progress": 0.0,
            "frames_done": 0,
            "frames_total": info.frames,
            "created_at": time.time(),
            "options": options,
            "input": input_fields(info, found, notes),
        }
        if not store.admit(job_id, state, settings.max_video_jobs):
            raise _queue_full(settings.max_video_jobs)
    except OSError as exc:  # the folder is full (or gone)
        shutil.rmtree(folder, ignore_errors=True)
        raise _no_space(exc) from exc
    except BaseException:
        shutil.rmtree(folder, ignore_errors=True)
        raise
    resources.jobs.submit(job_id)
    body = job_response(store.read(job_id) or state)
    return JSONResponse(
        body.model_dump(mode="json"), status_code=202, headers={"Location": f"/jobs/{job_id}"}
    )


def _keep_track(track: bytes, path: pathlib.Path) -> None:
    """Check a known track's CSV (``InputError`` ``invalid_track``) and write it at ``path``."""
    try:
        read_known_track(track.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise InputError("invalid_track", "the track is not UTF-8 text") from exc
    path.write_bytes(track)


def _retry_later(status: int, code: str, message: str) -> ApiError:
    return ApiError(status, code, f"{message}; retry later", {"Retry-After": str(RETRY_AFTER_S)})


def _no_space(exc: OSError) -> ApiError:
    return _retry_later(503, "no_space", f"the job folder cannot hold it ({exc.strerror or exc})")


def _queue_full(limit: int) -> ApiError:
    return _retry_later(429, "queue_full", f"{limit} video jobs are queued or running")


def _state(resources: ResourcesDep, job_id: str) -> dict:
    state = resources.jobs.store.read(job_id)
    if state is None:
        raise ApiError(404, "job_not_found", f"no job {job_id} (unknown, deleted or expired)")
    return state


@router.get("/jobs/{job_id}", response_model=JobResponse, responses=JOB_ERRORS)
async def get_job(resources: ResourcesDep, job_id: str = ID_PATH) -> JobResponse:
    """A job's state, progress and, once done, its figures and downloads."""
    return job_response(_state(resources, job_id))


def _result(resources: ResourcesDep, job_id: str, name: str, media_type: str) -> FileResponse:
    state = _state(resources, job_id)
    if state["state"] != "done":
        raise ApiError(409, "job_not_done", f"the job is {state['state']}: no result")
    path = resources.jobs.store.folder(job_id) / name
    if not path.is_file():
        raise ApiError(404, "job_not_found", f"the job's files are gone ({job_id})")
    return FileResponse(path, media_type=media_type, filename=f"{job_id}-{name}")


@router.get(
    "/jobs/{job_id}/video",
    response_class=FileResponse,
    responses={**JOB_ERRORS, 200: {"content": {"video/mp4": {}}, "description": "the MP4"}},
)
async def get_job_video(resources: ResourcesDep, job_id: str = ID_PATH) -> FileResponse:
    """The levelled video: MP4 (moov first), the input's audio, spherical metadata V2 and V1.
    Range requests are answered."""
    return _result(resources, job_id, jobs.VIDEO, "video/mp4")


@router.get(
    "/jobs/{job_id}/track.csv",
    response_class=FileResponse,
    responses={**JOB_ERRORS, 200: {"content": {"text/csv": {}}, "description": "the track"}},
)
async def get_job_track_csv(resources: ResourcesDep, job_id: str = ID_PATH) -> FileResponse:
    """Each frame's up vector as CSV (docs/conventions.md; readable as a known track)."""
    return _result(resources, job_id, jobs.TRACK_CSV, "text/csv")


@router.get(
    "/jobs/{job_id}/track.json",
    response_class=FileResponse,
    responses={
        **JOB_ERRORS,
        200: {"content": {"application/json": {}}, "description": "the track"},
    },
)
async def get_job_track_json(resources: ResourcesDep, job_id: str = ID_PATH) -> FileResponse:
    """Each frame's up vector, the key frames' answers and the figures, as JSON."""
    return _result(resources, job_id, jobs.TRACK_JSON, "application/json")


@router.delete("/jobs/{job_id}", response_model=JobResponse, responses=JOB_ERRORS)
async def delete_job(resources: ResourcesDep, job_id: str = ID_PATH) -> JobResponse:
    """Cancel a job that is queued or running and delete its files (its last state is the
    answer; the job is then 404)."""
    state = resources.jobs.store.delete(job_id)
    if state is None:
        raise ApiError(404, "job_not_found", f"no job {job_id} (unknown, deleted or expired)")
    return job_response(state)
