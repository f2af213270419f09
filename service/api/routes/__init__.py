"""The HTTP routes, one router per endpoint group: parse, call the engine, shape the answer."""

from service.api.routes import depth, page, pipeline, system, upright, video

ROUTERS = (
    system.router,
    upright.router,
    depth.router,
    pipeline.router,
    video.router,
    page.router,
)
