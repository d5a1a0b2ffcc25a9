"""Classic adaptive HBVS: (34) without the composite term (κ = 0), the gradient and passivity
terms alone."""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

from clhbvs.estimators.base import AdaptiveOptions, Data, QeRegressor, WindowedEstimator
from clhbvs.estimators.composite import law_34


class GradientOptions(AdaptiveOptions):
    """estimator.kind gradient: (34) with κ = 0."""

    kind: Literal["gradient"] = Field(
        "gradient", description="the estimator kind (estimators/: composite, fixed, gradient, ml)"
    )


class GradientAdaptive(WindowedEstimator):
    def __init__(self, cfg: GradientOptions, theta0, d34, dt):
        super().__init__(cfg, theta0, d34, dt)
        self.gamma = cfg.gamma

    def theta_dot(self, t: float, data: Data, xi: np.ndarray) -> np.ndarray:
        return law_34(self, self.gamma, 0.0, data[QeRegressor], xi)
