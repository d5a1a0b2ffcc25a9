"""The calibrated-extrinsics baseline (ViSP-style): θ̂ held at the calibrated θ̂_r."""

from __future__ import annotations

from clhbvs.estimators.base import WindowedEstimator


class CalibratedReference(WindowedEstimator):
    """θ̂ never moves (but for scale recovery, if asked); Ψ_e and ξ are still logged."""

    def theta_dot(self, s, xi) -> None:
        return None
