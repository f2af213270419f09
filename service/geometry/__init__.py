"""The rotation core: sphere conventions (``sphere``), equirectangular resampling
(``resample``), pinhole views (``perspective``) and sets of them covering the sphere, cut,
overlapping and blended back (``view_sets``), vanishing points of line segments
(``vanishing``), the horizontal planes of a depth map (``planes``), where its depth really
jumps (``depth_edges``), point clouds (``pointcloud``) and textured glTF meshes (``mesh``,
with pygltflib).

Pure numpy, OpenCV and pygltflib; may import ``service.io`` (pixel formats) and ``service.errors``.
"""
