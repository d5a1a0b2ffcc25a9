"""dsyev without SciPy's import gives SciPy's dsyev to the bit (clhbvs/lapack.py); NumPy's SVD
and eigh without their wrapper give NumPy's."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg.lapack import dsyev as scipy_dsyev

from clhbvs import lapack
from clhbvs.frames import svd


def test_dsyev_is_scipys_to_the_bit():
    assert lapack._routine() is not None  # this install's SciPy ships the library
    rng = np.random.default_rng(0)
    cases = []
    for n in (1, 2, 3, 11, 30):
        for _ in range(40):
            A = rng.normal(size=(n, n))
            cases.append(A @ A.T * 10.0 ** rng.uniform(-12, 6))  # PSD, as Ψ_e
            cases.append(A + A.T)  # indefinite
            cases.append(np.triu(A))  # only the upper triangle is read
    cases.append(np.diag([1.0, 1.0, 2.0, 0.0]))  # repeated and zero eigenvalues
    cases.append(np.zeros((11, 11)))
    for A in cases:
        w, v, info = lapack.dsyev(A)
        w_s, v_s, info_s = scipy_dsyev(A)
        assert info == info_s == 0
        assert w.tobytes() == w_s.tobytes() and v.tobytes() == v_s.tobytes()
    A = cases[5].copy()
    lapack.dsyev(A)
    assert np.array_equal(A, cases[5])  # the input is not overwritten


def test_a_run_imports_no_scipy():
    code = (
        "import sys; from clhbvs.config_io import load_config; from clhbvs.setup import "
        "build_setup; from clhbvs.experiment import run_experiment; from clhbvs.recording.sink "
        "import Sink; cfg = load_config('configs/paper.yaml', ['duration_s=2.0']); "
        "run_experiment(cfg, Sink(), build_setup(cfg)); "
        "print(sorted(m for m in sys.modules if m.split('.')[0] == 'scipy'))"
    )
    root = Path(__file__).resolve().parent.parent
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=root
    )
    assert out.stdout.strip() == "[]"


def test_svd_and_eigh_without_numpys_wrapper_are_numpys_to_the_bit():
    rng = np.random.default_rng(1)
    for n in (2, 3, 6, 9):
        for _ in range(50):
            A = rng.normal(size=(n, n)) * 10.0 ** rng.uniform(-8, 4)
            U, s, Vt = svd(A)
            U_n, s_n, Vt_n = np.linalg.svd(A)
            assert U.tobytes() == U_n.tobytes() and s.tobytes() == s_n.tobytes()
            assert Vt.tobytes() == Vt_n.tobytes()
            S = A @ A.T
            w, v = lapack.eigh(S)
            w_n, v_n = np.linalg.eigh(S)
            assert w.tobytes() == w_n.tobytes() and v.tobytes() == v_n.tobytes()
    A = rng.normal(size=(8, 9))  # the homography's wide system: full matrices
    assert all(x.tobytes() == y.tobytes() for x, y in zip(svd(A), np.linalg.svd(A)))


def test_svd_and_eigh_of_a_non_finite_matrix_do_what_numpys_do():
    bad = np.eye(3)
    bad[1, 1] = np.nan
    with np.errstate(invalid="ignore"):
        with pytest.raises(np.linalg.LinAlgError):
            np.linalg.svd(bad)
        with pytest.raises(np.linalg.LinAlgError):
            svd(bad)
        w, v = lapack.eigh(bad)  # numpy's eigh returns NaNs here
        w_n, v_n = np.linalg.eigh(bad)
    assert w.tobytes() == w_n.tobytes() and v.tobytes() == v_n.tobytes() and np.isnan(w).any()
