"""What watches the loop: fault events that start and clear, the target-lost policy, the
divergence guard."""

from __future__ import annotations

from collections import deque

import numpy as np

from clhbvs.config import TargetLostConfig
from clhbvs.recording.records import Event
from clhbvs.recording.sink import Sink

COND_WARN = 1e4  # cond(Ĵ_p) above which the event log says the Jacobian is ill-conditioned
DIVERGED = 50.0  # ‖θ̂ − θ̂(0)‖ beyond 50·max(1, ‖θ̂(0)‖) stops the run


class FaultLog:
    """Writes an event when a fault condition starts and when it ends (not every tick)."""

    def __init__(self, sink: Sink):
        self.sink = sink
        self.active: dict[str, bool] = {}

    def update(self, t: float, name: str, state: bool | str, detail: str = "") -> None:
        """``state``: whether the fault holds now (a non-empty string holds, as its detail)."""
        on = bool(state)
        if on != self.active.get(name, False):
            self.active[name] = on
            text = state if isinstance(state, str) and state else detail
            self.sink.write(Event(t, name if on else f"{name}_cleared", text if on else ""))


class DivergenceGuard:
    """Whether the estimate is not finite, or ran away from θ̂(0) by more than
    DIVERGED·max(1, ‖θ̂(0)‖) (the bound is fixed once per run)."""

    def __init__(self, theta0: np.ndarray):
        self.theta0 = np.asarray(theta0, float)
        self.bound = DIVERGED * max(1.0, float(np.linalg.norm(self.theta0)))

    def __call__(self, theta_hat: np.ndarray) -> bool:
        if not np.all(np.isfinite(theta_hat)):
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
