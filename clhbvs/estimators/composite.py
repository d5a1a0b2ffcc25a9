"""The paper's update law (34) and its gradient-only special case (classic adaptive HBVS)."""

from __future__ import annotations

import numpy as np

from clhbvs.estimators.base import LearningSample, WindowedEstimator


class CompositeLearning(WindowedEstimator):
    """(34): θ̂̇ = Γ(Y1 q̇ − Y2 K_p e_v − κ Ψ_ϱ⁺ ξ), Γ = γI, with Ψ_ϱ⁺ of (33)."""

    def __init__(self, cfg, theta0, d34, dt):
        super().__init__(cfg, theta0, d34, dt)
        self.kappa = self._kappa(cfg)

    def _kappa(self, cfg) -> float:
        return cfg.kappa

    def theta_dot(self, s: LearningSample, xi: np.ndarray) -> np.ndarray:
        return self.gamma * (s.Y1_qdot - s.Y2_Kp_ev - self.kappa * (self._Psi_rho_inv @ xi))


class GradientAdaptive(CompositeLearning):
    """(34) without the composite term (κ = 0): the gradient and passivity terms alone."""

    def _kappa(self, cfg) -> float:
        return 0.0
