"""The rotation core: sphere conventions (``sphere``), equirectangular resampling
(``resample``), pinhole views (``perspective``), vanishing points of line segments
(``vanishing``), the horizontal planes of a depth map (``planes``), point clouds
(``pointcloud``), textured glTF meshes (``mesh``, with pygltflib) and motion on the sphere
(``motion``: the rotation between video frames, geodesic interpolation, the robust mean).

Pure numpy, OpenCV and pygltflib; may import ``service.io`` (pixel formats) and ``service.errors``.
"""
