"""The paper's update law (34): composite learning from the gradient, passivity and prediction
terms."""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

from clhbvs.estimators.base import AdaptiveOptions, Data, QeRegressor, WindowedEstimator
from clhbvs.options import NonNegFloat


class CompositeOptions(AdaptiveOptions):
    """estimator.kind composite: the paper's law (34)."""

    kind: Literal["composite"] = Field(
        "composite", description="the estimator kind (estimators/: composite, fixed, gradient, ml)"
    )
    kappa: NonNegFloat = Field(
        15.0, description="κ of (34): weight of the composite (prediction) term"
    )


def law_34(
    est: WindowedEstimator, gamma: float, kappa: float, qe: QeRegressor, xi: np.ndarray
) -> np.ndarray:
    """(34): θ̂̇ = Γ(Y1 q̇ − Y2 K_p e_v − κ Ψ_ϱ⁺ ξ), Γ = γI, with Ψ_ϱ⁺ of (33)."""
    return gamma * (qe.Y1_qdot - qe.Y2_Kp_ev - kappa * (est._Psi_rho_inv @ xi))


class CompositeLearning(WindowedEstimator):
    def __init__(self, cfg: CompositeOptions, theta0, d34, dt):
        super().__init__(cfg, theta0, d34, dt)
        self.gamma, self.kappa = cfg.gamma, cfg.kappa

    def theta_dot(self, t: float, data: Data, xi: np.ndarray) -> np.ndarray:
        return law_34(self, self.gamma, self.kappa, data[QeRegressor], xi)
