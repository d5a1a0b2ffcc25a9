"""The calibrated-extrinsics baseline (ViSP-style): θ̂ held at the calibrated θ̂_r."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from clhbvs.estimators.base import WindowedEstimator, WindowOptions


class FixedOptions(WindowOptions):
    """estimator.kind fixed: θ̂ = θ̂_r throughout (θ̂(0) is the calibration's)."""

    kind: Literal["fixed"] = Field(
        "fixed", description="the estimator kind (estimators/: composite, fixed, gradient, ml)"
    )


class CalibratedReference(WindowedEstimator):
    """θ̂ never moves (but for scale recovery, if asked); Ψ_e and ξ are still logged."""

    def theta_dot(self, t, data, xi) -> None:
        return None
