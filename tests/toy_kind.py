"""A toy estimator kind for tests/test_estimator.py: (34) whose gradient term is scaled down
while the arm moves fast — it reads the measured joint velocity, a data item no other kind asks
for. As a kind of the package it is this module plus one line in estimators.ESTIMATORS."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from pydantic import Field

from clhbvs.estimators.base import Data, QeRegressor, Tick
from clhbvs.estimators.composite import CompositeLearning, CompositeOptions, law_34


@dataclass(frozen=True, slots=True)
class JointSpeed:
    """‖q̇‖ of the measured joint velocity (rad/s)."""

    norm: float

    @classmethod
    def provide(cls, tick: Tick) -> JointSpeed:
        return cls(float(np.linalg.norm(tick.qd)))


class ToyOptions(CompositeOptions):
    kind: Literal["toy"] = Field("toy", description="the estimator kind")  # type: ignore[assignment]
    speed_scale: float = Field(1.0, description="‖q̇‖ (rad/s) at which Γ is halved")


class Toy(CompositeLearning):
    data = (QeRegressor, JointSpeed)

    def __init__(self, cfg: ToyOptions, theta0, d34, dt):
        super().__init__(cfg, theta0, d34, dt)
        self.scale, self.seen = cfg.speed_scale, []

    def theta_dot(self, t: float, data: Data, xi: np.ndarray) -> np.ndarray:
        speed = data[JointSpeed].norm
        self.seen.append(speed)
        return law_34(
            self, self.gamma / (1.0 + speed / self.scale), self.kappa, data[QeRegressor], xi
        )
