"""Bytes and pixels: image and depth codecs, upload headers and decoding, pixel formats, files
written whole, metadata blocks (EXIF, ICC, Photo Sphere XMP), partial photo spheres'
canvases, and video: files through PyAV (``video``), MP4 boxes (``mp4``) and spherical
video metadata (``spherical``).

Knows nothing of the sphere or the models. May import only ``service.errors``.
"""
