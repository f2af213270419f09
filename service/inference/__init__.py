"""The models: manifests, ONNX Runtime sessions on their execution providers, the one
preprocessing path, the upright and depth estimators (panorama and perspective).

May import ``service.geometry``, ``service.io`` and ``service.errors``; never the pipeline,
the API or the CLI.
"""
