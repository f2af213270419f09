"""Bytes and pixels: image and depth codecs, upload headers and decoding, pixel formats, files
written whole, metadata blocks (EXIF, ICC, Photo Sphere XMP) and partial photo spheres'
canvases.

Knows nothing of the sphere or the models. May import only ``service.errors``.
"""
