"""The product's data path: the upright policy (``upright``: the CNN sharpened by vanishing
points), the rotation-aware depth pipeline (``depth``) and the ``engine`` that the API, the CLI
and the evaluation call.

May import ``service.inference``, ``service.geometry``, ``service.io`` and ``service.errors``;
knows nothing of HTTP.
"""
