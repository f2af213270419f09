"""The product's data path: the upright policy (``upright``: the CNN sharpened by vanishing
points) and its prior over the camera's pose (``orientation``), the rotation-aware depth
pipeline (``depth``) with its metric scale from the floor (``metric``), any depth model on a
panorama (``panorama_depth``: perspective models on views, affine outputs) with its views
aligned (``view_alignment``), a file's Photo Sphere pose and the metadata written on outputs
(``photo_sphere``), and the ``engine`` that the API, the CLI and the evaluation call; for
video, the up vector in time (``up_track``) and the levelling of a whole file, frame by frame
(``video``).

May import ``service.inference``, ``service.geometry``, ``service.io`` and ``service.errors``;
knows nothing of HTTP.
"""
