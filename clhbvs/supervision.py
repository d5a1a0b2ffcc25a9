"""What watches the loop: fault events that start and clear, the target-lost policy, the
divergence guard."""

from __future__ import annotations

from collections import deque
from typing import Literal

import numpy as np
from pydantic import Field

from clhbvs.options import NonNegFloat, Options, PosFloat

COND_WARN = 1e4  # cond(Ĵ_p) above which the event log says the Jacobian is ill-conditioned
DIVERGED = 50.0  # ‖θ̂ − θ̂(0)‖ beyond 50·max(1, ‖θ̂(0)‖) stops the run


class TargetLostConfig(Options):
    """What the robot does while the tag is not seen: ``hold`` brakes (q̇_c = 0) until it is
    re-detected; ``backoff`` holds for ``backoff_after_s`` and then returns, in joint space, to
    the configuration it had ``lookback_s`` before the loss (where the tag was in view)."""

    policy: Literal["hold", "backoff"] = Field(
        "hold",
        description="hold: brake until the tag is seen again; backoff: then return to where it was",
    )
    backoff_after_s: NonNegFloat = Field(0.5, description="backoff: hold this long first (s)")
    lookback_s: PosFloat = Field(
        1.0, description="backoff: return to the configuration this long before the loss (s)"
    )


# (t, event name, detail): what the loop writes to the log as an Event
EventTuple = tuple[float, str, str]


class FaultLog:
    """An event when a fault condition starts and when it ends (not every tick), appended to
    ``events``."""

    def __init__(self, events: list[EventTuple]):
        self.events = events
        self.active: dict[str, bool] = {}

    def update(self, t: float, name: str, state: bool | str, detail: str = "") -> None:
        """``state``: whether the fault holds now (a non-empty string holds, as its detail)."""
        on = bool(state)
        if on != self.active.get(name, False):
            self.active[name] = on
            text = state if isinstance(state, str) and state else detail
            self.events.append((t, name if on else f"{name}_cleared", text if on else ""))


class DivergenceGuard:
    """Whether the estimate is not finite, or ran away from θ̂(0) by more than
    DIVERGED·max(1, ‖θ̂(0)‖) (the bound is fixed once per run)."""

    def __init__(self, theta0: np.ndarray):
        self.theta0 = np.asarray(theta0, float)
        self.bound = DIVERGED * max(1.0, float(np.linalg.norm(self.theta0)))

    def __call__(self, theta_hat: np.ndarray) -> bool:
        if not np.isfinite(theta_hat).all():
            return True
        return bool(np.linalg.norm(theta_hat - self.theta0) > self.bound)


class TargetLostPolicy:
    """q̇_c while the target is lost: hold, or hold then return to an earlier configuration."""

    def __init__(self, cfg: TargetLostConfig, dt: float):
        self.cfg = cfg
        self.history: deque[tuple[float, np.ndarray]] = deque(
            maxlen=int(round((cfg.lookback_s + 1.0) / dt)) + 1
        )
        self.t_lost: float | None = None
        self.q_back: np.ndarray | None = None

    def seen(self, t: float, q: np.ndarray) -> None:
        self.history.append((t, q.copy()))
        self.t_lost, self.q_back = None, None

    def command(self, t: float, q: np.ndarray) -> np.ndarray:
        if self.t_lost is None:
            self.t_lost = t
            older = [qq for tt, qq in self.history if tt <= t - self.cfg.lookback_s]
            self.q_back = older[-1] if older else (self.history[0][1] if self.history else None)
        if (
            self.cfg.policy == "backoff"
            and self.q_back is not None
            and t - self.t_lost >= self.cfg.backoff_after_s
        ):
            return 2.0 * (self.q_back - q)  # joint-space return, 2 s⁻¹
        return np.zeros_like(q)
