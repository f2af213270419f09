"""The HTTP routes, one router per endpoint group: parse, call the engine, shape the answer."""

from service.api.routes import depth, page, pipeline, system, upright

ROUTERS = (system.router, upright.router, depth.router, pipeline.router, page.router)
