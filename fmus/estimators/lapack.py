"""The two LAPACK routines the filters call, without importing scipy.

The Kalman update solves its innovation covariance by Cholesky (``dposv``) and the covariance check
asks whether a Cholesky factor exists (``dpotrf``). scipy's wrappers of both cost 0.3-0.6 s of
import at every start-up (``scipy.linalg`` imports most of scipy), so they are called here in the
OpenBLAS that numpy's wheels bundle (``numpy.libs``, with LAPACKE and 64-bit integers), through
ctypes. The arguments are laid out as scipy's f2py wrappers lay them out (a Fortran-ordered copy
of the matrix, the same triangle), so the result is scipy's bit for bit where both libraries run
the same OpenBLAS code (tests/test_lapack.py compares them on random systems; this machine's
numpy 2.4 / OpenBLAS 0.3.31 and scipy 1.17 / OpenBLAS 0.3.30 agree exactly). Where numpy's library
or its symbols are not found (another numpy build), scipy's wrappers are imported at the first
call instead: :data:`BACKEND` says which.

Work arrays are kept per thread and per shape (a filter's shapes repeat every step).
"""

import ctypes
import glob
import os
import threading

import numpy as np

_COL_MAJOR = 102                 # LAPACK_COL_MAJOR
_PREFIXES = ("scipy_LAPACKE_", "LAPACKE_")       # numpy >= 2 wheels, numpy 1.26 wheels
_local = threading.local()


def _numpy_lapack():
    """(dposv_work, dpotrf_work) of numpy's bundled OpenBLAS (ILP64 LAPACKE), or None."""
    root = os.path.join(os.path.dirname(np.__file__), os.pardir)
    paths = glob.glob(os.path.join(root, "numpy.libs", "lib*openblas*64*.so*")) + \
        glob.glob(os.path.join(os.path.dirname(np.__file__), ".dylibs", "lib*openblas*64*.dylib"))
    i64, ptr = ctypes.c_int64, ctypes.c_void_p
    for path in paths:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for prefix in _PREFIXES:
            posv = getattr(lib, f"{prefix}dposv_work64_", None)
            potrf = getattr(lib, f"{prefix}dpotrf_work64_", None)
            if posv is None or potrf is None:
                continue
            posv.restype, potrf.restype = i64, i64
            posv.argtypes = [ctypes.c_int, ctypes.c_char, i64, i64, ptr, i64, ptr, i64]
            potrf.argtypes = [ctypes.c_int, ctypes.c_char, i64, ptr, i64]
            return posv, potrf
    return None


_found = _numpy_lapack()
BACKEND = "numpy's OpenBLAS" if _found is not None else "scipy"
_posv, _potrf = _found if _found is not None else (None, None)


def _work(key, shape):
    """This thread's work array of ``shape`` for ``key``, with its address."""
    cache = getattr(_local, "cache", None)
    if cache is None:
        cache = _local.cache = {}
    found = cache.get((key, shape))
    if found is None:
        array = np.empty(shape)
        found = cache[(key, shape)] = (array, array.__array_interface__["data"][0])
    return found


def cholesky_solve(S, HP, innovation):
    """(solved (m, n + 1), info): S^-1 [H P, e] for the innovation covariance ``S`` (m, m, its
    upper triangle read), ``HP`` (m, n) and the innovation ``e`` (m,), by Cholesky; ``info`` is
    LAPACK's (0: solved; > 0: S not positive definite). ``solved`` is a Fortran-ordered view of
    this thread's work array, valid until the next call."""
    m, n = HP.shape
    a, a_at = _work("S", (m, m))
    b, b_at = _work("rhs", (n + 1, m))             # [H P, e] column-major, as scipy's copy
    a[...] = S.T
    b[:n] = HP.T
    b[n] = innovation
    if _posv is None:
        from scipy.linalg.lapack import dposv
        info = dposv(a.T, b.T, overwrite_a=1, overwrite_b=1)[2]
    else:
        info = _posv(_COL_MAJOR, b"U", m, n + 1, a_at, m, b_at, m)
    return b.T, int(info)


def is_positive_definite(P):
    """True if the symmetric ``P`` (n, n) has a Cholesky factor (its lower triangle read)."""
    n = P.shape[0]
    a, a_at = _work("P", (n, n))
    a[...] = P.T
    if _potrf is None:
        from scipy.linalg.lapack import dpotrf
        return dpotrf(a.T, lower=1, clean=0, overwrite_a=1)[1] == 0
    return _potrf(_COL_MAJOR, b"L", n, a_at, n) == 0
