"""One BLAS thread for the calibrating filter's medium-sized matrices.

The filter with the photodiodes calibrated keeps 102 states; its update multiplies 102 x 102
matrices, which OpenBLAS splits over threads. On the 2-core machine shared by several processes
that is twenty times slower than one thread (a 102 x 102 product 2.2 ms with 2 threads, 0.11 ms
with one, measured). :func:`single_thread` sets the process's OpenBLAS libraries (numpy's and
scipy's bundled scipy-openblas, found next to each package) to one thread, as
OPENBLAS_NUM_THREADS=1 would; it does nothing where they are not found, or where the environment
already chose a number. scipy's library only where scipy is already imported, or where the filters'
LAPACK calls go through scipy (fmus.estimators.lapack's fallback): a run that needs no scipy does
not import it for this.
"""

import ctypes
import glob
import os
import sys

import numpy as np

from . import lapack

_SETTERS = ("scipy_openblas_set_num_threads64_", "scipy_openblas_set_num_threads",
            "openblas_set_num_threads64_", "openblas_set_num_threads")
_done = False


def single_thread():
    """Limit numpy's and scipy's OpenBLAS to one thread (once per process); the number of
    libraries set."""
    global _done
    if _done or os.environ.get("OPENBLAS_NUM_THREADS"):
        return 0
    _done = True
    count = 0
    packages = [(np, "numpy.libs")]
    if "scipy" in sys.modules or lapack.BACKEND == "scipy":
        import scipy
        packages.append((scipy, "scipy.libs"))
    for package, folder in packages:
        where = os.path.join(os.path.dirname(package.__file__), os.pardir, folder)
        for path in glob.glob(os.path.join(where, "libscipy_openblas*.so*")):
            try:
                lib = ctypes.CDLL(path)
            except OSError:
                continue
            setter = next((getattr(lib, n) for n in _SETTERS if hasattr(lib, n)), None)
            if setter is not None:
                setter(1)
                count += 1
    return count
