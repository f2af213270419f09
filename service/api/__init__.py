"""The HTTP service: app factory, routers, schemas, error mapping, settings, metrics, the
inference pool, video jobs and their worker processes (``jobs``) and a typed client.

May import every layer below (``pipeline`` and down); nothing below imports it.
"""
