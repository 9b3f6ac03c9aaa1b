"""The LAPACK routines the filters call, without importing scipy.

The Kalman update solves its innovation covariance by Cholesky (``dposv``, :func:`cholesky_solve`)
or, for a large covariance, whitens H P and the innovation by its Cholesky factor (``dpotrf``,
then ``dtrtrs``: :func:`cholesky_whiten`), and the covariance check asks whether a Cholesky factor
exists (``dpotrf``). scipy's wrappers of both cost 0.3-0.6 s of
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
    """(dposv_work, dpotrf_work, dtrtrs_work) of numpy's bundled OpenBLAS (ILP64 LAPACKE), or
    None."""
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
            trtrs = getattr(lib, f"{prefix}dtrtrs_work64_", None)
            if posv is None or potrf is None or trtrs is None:
                continue
            posv.restype, potrf.restype, trtrs.restype = i64, i64, i64
            char = ctypes.c_char
            posv.argtypes = [ctypes.c_int, char, i64, i64, ptr, i64, ptr, i64]
            potrf.argtypes = [ctypes.c_int, char, i64, ptr, i64]
            trtrs.argtypes = [ctypes.c_int, char, char, char, i64, i64, ptr, i64, ptr, i64]
            return posv, potrf, trtrs
    return None


_found = _numpy_lapack()
BACKEND = "numpy's OpenBLAS" if _found is not None else "scipy"
_posv, _potrf, _trtrs = _found if _found is not None else (None, None, None)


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


def cholesky_whiten(S, HP, innovation):
    """(whitened (n + 1, m), info): U^-T [H P, e] transposed, U the upper Cholesky factor of the
    innovation covariance ``S`` (m, m, its upper triangle read; S = U^T U), for ``HP`` (m, n)
    and the innovation ``e`` (m,). With Y = U^-T H P and y = U^-T e (rows ``[:n]`` and ``n`` of
    ``whitened``): (H P)^T S^-1 H P = Y^T Y, e^T S^-1 e = y . y and (H P)^T S^-1 e = Y^T y.
    ``info`` is LAPACK's (0: done; > 0: S not positive definite). ``whitened`` is this thread's
    work array (C-ordered, so row j is column j of U^-T [H P, e]), valid until the next call."""
    m, n = HP.shape
    a, a_at = _work("S", (m, m))
    b, b_at = _work("rhs", (n + 1, m))             # [H P, e] column-major
    a[...] = S.T
    b[:n] = HP.T
    b[n] = innovation
    if _potrf is None or _trtrs is None:
        from scipy.linalg.lapack import dpotrf, dtrtrs
        _, info = dpotrf(a.T, lower=0, clean=0, overwrite_a=1)
        if info == 0:
            info = dtrtrs(a.T, b.T, lower=0, trans=1, overwrite_b=1)[1]
        return b, int(info)
    info = _potrf(_COL_MAJOR, b"U", m, a_at, m)
    if info == 0:
        info = _trtrs(_COL_MAJOR, b"U", b"T", b"N", m, n + 1, a_at, m, b_at, m)
    return b, int(info)


def is_positive_definite(P):
    """True if the symmetric ``P`` (n, n) has a Cholesky factor (its lower triangle read)."""
    n = P.shape[0]
    a, a_at = _work("P", (n, n))
    a[...] = P.T
    if _potrf is None:
        from scipy.linalg.lapack import dpotrf
        return dpotrf(a.T, lower=1, clean=0, overwrite_a=1)[1] == 0
    return _potrf(_COL_MAJOR, b"L", n, a_at, n) == 0
