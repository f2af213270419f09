"""A small typed httpx client for the upright360 API, sync and async.

    with UprightClient("http://127.0.0.1:8000") as client:
        result = client.upright("pano.jpg")
        print(result.upright, result.tilt_deg)

Errors come back as ``ApiClientError`` with the server's status, code and message.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import httpx

from service.api.schemas import JobResponse, PipelineResponse, UprightResponse

ImageInput = str | Path | bytes
JOB_FILES = {"video": "video", "track.csv": "track.csv", "track.json": "track.json"}


class ApiClientError(Exception):
    """A non-2xx answer: ``status``, ``code`` (stable) and ``message`` (human)."""

    def __init__(self, status: int, code: str, message: str) -> None:
        super().__init__(f"{status} {code}: {message}")
        self.status, self.code, self.message = status, code, message


def _files(image: ImageInput) -> dict[str, tuple[str, bytes]]:
    if isinstance(image, bytes):
        return {"image": ("image", image)}
    path = Path(image)
    return {"image": (path.name, path.read_bytes())}


def _check(response: httpx.Response) -> httpx.Response:
    if response.is_success:
        return response
    try:
        error = response.json()["error"]
        raise ApiClientError(response.status_code, error["code"], error["message"])
    except (ValueError, KeyError, TypeError):
        raise ApiClientError(response.status_code, "http_error", response.text[:200]) from None


def _params(options: dict[str, Any]) -> dict[str, Any]:
    return {
        k: (str(v).lower() if isinstance(v, bool) else v)
        for k, v in options.items()
        if v is not None
    }


class UprightClient:
    """Synchronous client; ``timeout`` in seconds."""

    def __init__(self, base_url: str, timeout: float = 120.0) -> None:
        self._http = httpx.Client(base_url=base_url, timeout=timeout)

    def __enter__(self) -> UprightClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self._http.close()

    def upright(self, image: ImageInput, **options: Any) -> UprightResponse:
        """POST /upright (JSON answer). Options: model, augment."""
        response = self._http.post("/upright", files=_files(image), params=_params(options))
        return UprightResponse.model_validate(_check(response).json())

    def aligned_image(self, image: ImageInput, image_format: str = "jpeg", **options: Any) -> bytes:
        """POST /upright?output=image: the gravity-aligned panorama, encoded."""
        params = _params({**options, "output": "image", "image_format": image_format})
        return _check(self._http.post("/upright", files=_files(image), params=params)).content

    def depth(self, image: ImageInput, depth_format: str = "exr", **options: Any) -> bytes:
        """POST /depth: the encoded depth of the image as given (EXR by default). Options:
        depth_model."""
        params = _params({"format": depth_format, **options})
        return _check(self._http.post("/depth", files=_files(image), params=params)).content

    def pipeline(self, image: ImageInput, **options: Any) -> PipelineResponse:
        """POST /pipeline (JSON). Options: threshold_deg, derotate, image_format, upright
        (a vector as "x,y,z" or a sequence), model, augment, depth_model."""
        upright = options.get("upright")
        if upright is not None and not isinstance(upright, str):
            options["upright"] = ",".join(str(float(x)) for x in upright)
        response = self._http.post("/pipeline", files=_files(image), params=_params(options))
        return PipelineResponse.model_validate(_check(response).json())

    def get(self, path: str) -> httpx.Response:
        """GET a plain endpoint (/healthz, /readyz, /metrics, /models), checked."""
        return _check(self._http.get(path))

    def submit_video(
        self, video: str | Path, track: str | Path | None = None, **options: Any
    ) -> JobResponse:
        """POST /video: the file streamed from disk, with a known ``track`` (CSV) if given;
        the job, queued. Options: orientation, codec, crf, preset, key_interval."""
        with open(video, "rb") as handle:
            files: dict[str, Any] = {"video": (Path(video).name, handle)}
            if track is not None:
                files["track"] = (Path(track).name, Path(track).read_bytes())
            response = self._http.post("/video", files=files, params=_params(options))
        return JobResponse.model_validate(_check(response).json())

    def job(self, job_id: str) -> JobResponse:
        """GET /jobs/{id}."""
        return JobResponse.model_validate(_check(self._http.get(f"/jobs/{job_id}")).json())

    def wait(
        self,
        job_id: str,
        poll_s: float = 1.0,
        on_progress: Callable[[JobResponse], None] | None = None,
    ) -> JobResponse:
        """Poll a job until it is no longer queued or running; ``on_progress`` sees each
        answer."""
        while True:
            job = self.job(job_id)
            if on_progress is not None:
                on_progress(job)
            if job.state not in ("queued", "running"):
                return job
            time.sleep(poll_s)

    def download(self, job_id: str, what: str, target: str | Path) -> Path:
        """A done job's ``video``, ``track.csv`` or ``track.json``, streamed into ``target``."""
        if what not in JOB_FILES:
            raise ValueError(f"what must be one of {sorted(JOB_FILES)}. Got {what!r}.")
        with self._http.stream("GET", f"/jobs/{job_id}/{JOB_FILES[what]}") as response:
            if not response.is_success:
                response.read()
                _check(response)
            with open(target, "wb") as out:
                for block in response.iter_bytes(1 << 20):
                    out.write(block)
        return Path(target)

    def delete_job(self, job_id: str) -> JobResponse:
        """DELETE /jobs/{id}: cancel it if it runs, delete its files."""
        return JobResponse.model_validate(_check(self._http.delete(f"/jobs/{job_id}")).json())


class AsyncUprightClient:
    """Asynchronous twin of ``UprightClient`` for concurrent callers."""

    def __init__(self, base_url: str, timeout: float = 120.0) -> None:
        self._http = httpx.AsyncClient(base_url=base_url, timeout=timeout)

    async def __aenter__(self) -> AsyncUprightClient:
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self._http.aclose()

    async def upright(self, image: ImageInput, **options: Any) -> UprightResponse:
        response = await self._http.post("/upright", files=_files(image), params=_params(options))
        return UprightResponse.model_validate(_check(response).json())

    async def pipeline(self, image: ImageInput, **options: Any) -> PipelineResponse:
        response = await self._http.post("/pipeline", files=_files(image), params=_params(options))
        return PipelineResponse.model_validate(_check(response).json())

    async def get(self, path: str) -> httpx.Response:
        return _check(await self._http.get(path))
