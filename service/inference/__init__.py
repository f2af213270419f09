"""The models: manifests, ONNX Runtime sessions on their execution providers, the one
preprocessing path, the upright estimators (VectorUp, AxisUp, the views' opinion on a frame's
axis) and the depth estimators (panorama and perspective).

May import ``service.geometry``, ``service.io`` and ``service.errors``; never the pipeline,
the API or the CLI.
"""
