"""Estimator kinds: one table that the config, the run labels, the figures and ``compare`` read.

A new kind is a module with a ``WindowedEstimator`` subclass (it supplies ``theta_dot``) and
one line in ``ESTIMATORS``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

import numpy as np

from clhbvs.estimators.base import LearningSample, WindowedEstimator
from clhbvs.estimators.composite import CompositeLearning, GradientAdaptive
from clhbvs.estimators.fixed import CalibratedReference
from clhbvs.estimators.rigid import RigidML
from clhbvs.estimators.window import ExcitationWindow, RegressorFilter, regularized_inverse
from clhbvs.information import PAPER_DATA, DataModel

if TYPE_CHECKING:
    from clhbvs.config import EstimatorConfig

__all__ = [
    "ESTIMATORS",
    "EstimatorKind",
    "ExcitationWindow",
    "LearningSample",
    "RegressorFilter",
    "WindowedEstimator",
    "baseline_kinds",
    "data_model",
    "make_estimator",
    "regularized_inverse",
]


@dataclass(frozen=True)
class EstimatorKind:
    cls: type[WindowedEstimator]
    label: str  # run labels, legends and tables
    theta0: Literal["config", "reference"]  # θ̂(0): estimator.theta0, or the calibrated θ̂_r
    baseline: bool = False  # `clhbvs compare RUN` runs it beside a run of another kind
    # estimator fields a baseline run sets (its own tuning instead of the compared run's)
    baseline_set: dict = field(default_factory=dict)
    # the data it is given, for its Cramér–Rao bound (metrics' theta_crlb_rel)
    data: Callable[[EstimatorConfig], DataModel] = lambda cfg: PAPER_DATA


def _ml_data(cfg: EstimatorConfig) -> DataModel:
    return DataModel(cfg.ml_points, "all", "rigid", cfg.ml_d34 == "given")


ESTIMATORS: dict[str, EstimatorKind] = {
    "composite": EstimatorKind(CompositeLearning, "CL-HBVS", "config"),
    "fixed": EstimatorKind(CalibratedReference, "calibrated (ViSP-style)", "reference", True),
    # γ = 50: the best of configs/sweeps/gradient-gain.yaml (0.4 … 250, 5 seeds; 250 diverges)
    "gradient": EstimatorKind(
        GradientAdaptive, "adaptive HBVS (gradient)", "config", True, {"gamma": 50.0}
    ),
    "ml": EstimatorKind(RigidML, "CL-HBVS, ML pose", "config", data=_ml_data),
}


def data_model(cfg: EstimatorConfig) -> DataModel:
    """What the configured kind learns from (its CRLB's data)."""
    return ESTIMATORS[cfg.kind].data(cfg)


def baseline_kinds() -> list[str]:
    return [name for name, kind in ESTIMATORS.items() if kind.baseline]


def initial_theta(cfg: EstimatorConfig, theta_ref: np.ndarray) -> np.ndarray:
    """θ̂(0) of the configured kind (theta_ref: θ̂_r of the calibrated D̂_r)."""
    if ESTIMATORS[cfg.kind].theta0 == "reference":
        return np.array(theta_ref, float)
    return np.array(cfg.theta0, float)


def make_estimator(
    cfg: EstimatorConfig, theta0: np.ndarray, d34: float, dt: float
) -> WindowedEstimator:
    return ESTIMATORS[cfg.kind].cls(cfg, theta0, d34, dt)
