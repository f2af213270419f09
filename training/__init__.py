"""Training code that produces the ONNX models in ``models/`` (needs the ``train`` extra)."""
