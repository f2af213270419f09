"""The models: manifests, ONNX Runtime sessions, the one preprocessing path, the upright and
depth estimators.

May import ``service.geometry``, ``service.io`` and ``service.errors``; never the pipeline,
the API or the CLI.
"""
