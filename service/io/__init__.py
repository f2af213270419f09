"""Bytes and pixels: image and depth codecs, upload headers and decoding, pixel formats, files
written whole.

Knows nothing of the sphere or the models. May import only ``service.errors``.
"""
