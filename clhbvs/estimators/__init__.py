"""Estimator kinds: one table that the config, the run labels, the figures, the excitation
design and ``compare`` read.

A new kind is a module with its options (a ``WindowOptions`` subclass with a ``kind`` literal)
and a ``WindowedEstimator`` subclass (it supplies ``theta_dot`` and declares the ``data`` it
reads), plus one line in ``ESTIMATORS``. This package imports nothing from the config: the
config takes ``EstimatorConfig`` from here.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Annotated, Any, Union

import numpy as np
from pydantic import Field

from clhbvs.estimators import bundle, composite, fixed, gradient, ml
from clhbvs.estimators.base import (
    Data,
    QeRegressor,
    TagCorners,
    Tick,
    WindowedEstimator,
    WindowOptions,
)
from clhbvs.estimators.window import ExcitationWindow, RegressorFilter, regularized_inverse
from clhbvs.information import DataModel

__all__ = [
    "ESTIMATORS",
    "Data",
    "EstimatorConfig",
    "EstimatorKind",
    "ExcitationWindow",
    "QeRegressor",
    "RegressorFilter",
    "TagCorners",
    "Tick",
    "WindowOptions",
    "WindowedEstimator",
    "baseline_kinds",
    "data_model",
    "make_estimator",
    "regularized_inverse",
]


@dataclass(frozen=True)
class EstimatorKind:
    cls: type[WindowedEstimator]
    options: type[WindowOptions]  # its config section (kind literal, own options)
    label: str  # run labels, legends and tables
    baseline: bool = False  # `clhbvs compare RUN` runs it beside a run of another kind
    # estimator fields a baseline run sets (its own tuning instead of the compared run's)
    baseline_set: dict = field(default_factory=dict)


ESTIMATORS: dict[str, EstimatorKind] = {
    "composite": EstimatorKind(composite.CompositeLearning, composite.CompositeOptions, "CL-HBVS"),
    "fixed": EstimatorKind(
        fixed.CalibratedReference, fixed.FixedOptions, "calibrated (ViSP-style)", True
    ),
    # γ = 50: the best of configs/sweeps/gradient-gain.yaml (0.4 … 250, 5 seeds; 250 diverges)
    "gradient": EstimatorKind(
        gradient.GradientAdaptive,
        gradient.GradientOptions,
        "adaptive HBVS (gradient)",
        True,
        {"gamma": 50.0},
    ),
    "ml": EstimatorKind(ml.RigidML, ml.MLOptions, "CL-HBVS, ML pose"),
    "bundle": EstimatorKind(bundle.Bundle, bundle.BundleOptions, "CL-HBVS, ML pose + nuisances"),
}

DEFAULT_KIND = "composite"

# estimator: the options of one kind, told apart by ``kind`` (for a type checker: the options
# every kind's derive from)
if TYPE_CHECKING:
    EstimatorConfig = WindowOptions
else:
    EstimatorConfig = Annotated[
        Union[tuple(k.options for k in ESTIMATORS.values())],  # noqa: UP007
        Field(discriminator="kind"),
    ]


def options_of(kind: str) -> set[str]:
    """The option names of ``kind`` (its config section's fields)."""
    return set(ESTIMATORS[kind].options.model_fields)


def switch_kind(section: dict[str, Any], kind: str) -> dict[str, Any]:
    """The estimator section with its kind switched to ``kind`` (as a Hydra config group is
    switched): the options the new kind shares are kept, the others dropped."""
    keep = options_of(kind) if kind in ESTIMATORS else set(section)
    return {**{k: v for k, v in section.items() if k in keep}, "kind": kind}


def data_model(cfg: WindowOptions) -> DataModel:
    """What the configured kind learns from (its CRLB's data)."""
    return cfg.data_model()


def baseline_kinds() -> list[str]:
    return [name for name, kind in ESTIMATORS.items() if kind.baseline]


def make_estimator(
    cfg: WindowOptions, theta0: np.ndarray, d34: float, dt: float
) -> WindowedEstimator:
    return ESTIMATORS[cfg.kind].cls(cfg, theta0, d34, dt)
