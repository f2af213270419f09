"""upright360: gravity alignment and rotation-aware depth for equirectangular panoramas.

Importing the package limits numpy's OpenBLAS to one thread per calling thread, unless
``OPENBLAS_NUM_THREADS`` is already set (it only takes effect when this package is imported
before numpy, as the ``upright360`` command and the server's workers do). OpenBLAS's worker
threads busy-wait after every call; the service already computes several requests, the line
detection and the image remaps in parallel, so a spinning BLAS pool only burns the cores they
need (``python bench/bench_service.py`` compares: run it with ``OPENBLAS_NUM_THREADS=2``).
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

__version__ = "0.1.0"
