"""``GET /``: the page that shows a panorama levelled, looked around in, and its depth (static
files in ``service/api/web``, served by the service itself; no CDN)."""

from __future__ import annotations

from pathlib import Path

from fastapi import APIRouter
from fastapi.responses import FileResponse

WEB = Path(__file__).resolve().parent.parent / "web"

router = APIRouter()


@router.get("/", include_in_schema=False)
async def page() -> FileResponse:
    """The page (it loads ``/static/app.js``, ``/static/style.css`` and vendored three.js)."""
    return FileResponse(WEB / "index.html")
