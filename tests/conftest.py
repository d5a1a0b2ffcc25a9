from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "configs" / "paper.yaml"


def paper_dict() -> dict:
    return yaml.safe_load(PAPER.read_text())


def tiny_dict(**estimator) -> dict:
    """A short run (6 s) with a learning window of 4 s: enough to see learning, fast in CI."""
    d = paper_dict()
    d["name"] = "tiny"
    d["duration_s"] = 6.0
    d["camera"]["pixel_noise_std_px"] = 0.0
    d["estimator"].update({"t_e_s": 4.0, "tau_d_s": 4.0, "d34": "truth", **estimator})
    d["trajectory"]["waypoints"] = [
        {"t_s": 0.0, "position_m": [0.35, -0.15, 0.50]},
        {"t_s": 6.0, "position_m": [0.33, -0.10, 0.53], "rotation_deg": [0.0, 4.0, 4.0]},
    ]
    d["trajectory"]["excitation"] = {
        "until_s": 4.0,
        "position_amplitude_m": [0.08, 0.10, 0.08],
        "rotation_amplitude_deg": [5.0, 5.0, 5.0],
        "frequency_hz": [0.5, 0.7, 0.6],
    }
    return d


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture
def tiny_config_file(tmp_path: Path) -> Path:
    p = tmp_path / "tiny.yaml"
    p.write_text(yaml.safe_dump(tiny_dict()))
    return p


def estimator(kind="composite", theta0=None, d34=1.0, dt=1 / 30, **fields):
    """An estimator of ``kind`` from an EstimatorConfig of the paper's gains (γ 0.4, κ 15, ϱ 3)
    with T_e = τ_d = 25 s unless ``fields`` say otherwise."""
    from clhbvs.config import EstimatorConfig
    from clhbvs.estimators import make_estimator

    base = {"kind": kind, "gamma": 0.4, "kappa": 15.0, "rho": 3.0, "t_e_s": 25.0, "tau_d_s": 25.0}
    cfg = EstimatorConfig(**{**base, "theta0": [0.0] * 11, **fields})
    th0 = np.zeros(11) if theta0 is None else np.asarray(theta0, float)
    return make_estimator(cfg, th0, d34, dt)


@pytest.fixture(autouse=True, scope="session")
def _calibration_cache(tmp_path_factory):
    """Procedure calibrations go to a session folder, not the working tree."""
    import os

    os.environ["CLHBVS_CACHE"] = str(tmp_path_factory.mktemp("cache"))
