"""The rotation core: sphere conventions (``sphere``), equirectangular resampling
(``resample``, with maps reused over a video's frames), pinhole views (``perspective``) and
sets of them covering the sphere, cut, overlapping and blended back (``view_sets``),
vanishing points of line segments (``vanishing``), the horizontal planes of a depth map
(``planes``), where its depth really jumps (``depth_edges``), point clouds (``pointcloud``),
textured glTF meshes (``mesh``, with pygltflib) and motion on the sphere (``motion``: the
rotation between video frames, geodesic interpolation, the robust mean).

Pure numpy, OpenCV and pygltflib; may import ``service.io`` (pixel formats) and ``service.errors``.
"""
