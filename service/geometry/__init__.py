"""The rotation core: sphere conventions (``sphere``), equirectangular resampling
(``resample``), pinhole views (``perspective``), vanishing points of line segments
(``vanishing``) and point clouds (``pointcloud``).

Pure numpy and OpenCV; may import ``service.io`` (pixel formats) and ``service.errors``.
"""
