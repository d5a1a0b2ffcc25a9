"""LAPACK's dsyev, called in SciPy's own OpenBLAS without importing SciPy; NumPy's symmetric
eigensolver without its wrapper.

``scipy.linalg.lapack`` costs a process 0.15–0.2 s to import (SciPy's array-API layer clones
NumPy's modules), a third of what a run spends outside its loop. The routine is the same
(``scipy_dsyev_`` of ``scipy.libs/libscipy_openblas-*.so``, the library SciPy's wrapper calls)
with the arguments SciPy's wrapper passes (jobz 'V', uplo 'U', lwork = max(3n − 1, 1)), so the
results are SciPy's to the bit (tests/test_lapack.py compares them). Where the library is not
found (another SciPy build), SciPy's wrapper is used.
"""

from __future__ import annotations

import ctypes
import importlib.util
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

_INT = ctypes.c_int
_LEN = ctypes.c_size_t  # gfortran's hidden length of a character argument


@lru_cache(maxsize=1)
def _routine():
    """The bound ``scipy_dsyev_`` routine, or None."""
    spec = importlib.util.find_spec("scipy")  # finds the package without importing it
    if spec is None or not spec.submodule_search_locations:
        return None
    libs = Path(next(iter(spec.submodule_search_locations))).parent / "scipy.libs"
    for path in sorted(libs.glob("libscipy_openblas-*.so")):
        try:
            f = ctypes.CDLL(str(path)).scipy_dsyev_
        except (OSError, AttributeError):
            continue
        f.restype = None
        return f
    return None


def dsyev(a: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """(w, v, info) as ``scipy.linalg.lapack.dsyev(a)``: the eigenvalues of the symmetric ``a``
    (its upper triangle read) in ascending order and the eigenvectors as columns."""
    f = _routine()
    if f is None:
        from scipy.linalg.lapack import dsyev as scipy_dsyev

        return scipy_dsyev(a)
    n = a.shape[0]
    v = np.array(a, dtype=np.float64, order="F")  # overwritten by the eigenvectors
    w = np.empty(n)
    lwork = max(3 * n - 1, 1)
    work = np.empty(lwork)
    info = _INT(0)
    f(
        ctypes.c_char_p(b"V"),
        ctypes.c_char_p(b"U"),
        ctypes.byref(_INT(n)),
        v.ctypes.data_as(ctypes.c_void_p),
        ctypes.byref(_INT(max(1, n))),
        w.ctypes.data_as(ctypes.c_void_p),
        work.ctypes.data_as(ctypes.c_void_p),
        ctypes.byref(_INT(lwork)),
        ctypes.byref(info),
        _LEN(1),
        _LEN(1),
    )
    return w, v, info.value


# numpy.linalg's own LAPACK gufunc, called without its wrapper (its type checks and errstate
# cost more than the routine at 6 × 6): the same routine, so the same results to the bit
# (tests/test_lapack.py); a non-finite result goes through numpy's wrapper, which decides
# whether it is a LinAlgError (a nonconvergence) or NaNs (frames.svd does the same for SVD)
_gufuncs: Any
try:
    from numpy.linalg import _umath_linalg as _gufuncs
except ImportError:  # pragma: no cover - another NumPy layout
    _gufuncs = None


def eigh(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``np.linalg.eigh(a)`` of a real symmetric float64 matrix (its lower triangle read):
    (w ascending, v)."""
    if _gufuncs is None:
        return np.linalg.eigh(a)
    w, v = _gufuncs.eigh_lo(a, signature="d->dd")
    if not np.isfinite(w).all():
        return np.linalg.eigh(a)
    return w, v
