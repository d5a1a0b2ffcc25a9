"""When a tick's image was taken: its latency, exposure and rolling-shutter readout in physics
steps, the camera's clock against the robot's, and the robot's recent states that the image saw
(the physics loop records them into ``Panda.history``).

The image's timestamp is the middle of its exposure (of its middle row, with a rolling shutter),
``latency`` steps before the tick; a rendered frame integrates the scene over ``2 · half`` steps
around it (motion blur); a rolling shutter exposes row v at (v / (h − 1) − ½) · readout from it.
The camera stamps the image by its own clock, ``Clock.error(t)`` off the robot's.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

MAX_BLUR_SAMPLES = 9  # renders averaged for one blurred frame (evenly spread over the exposure)


@dataclass(frozen=True)
class Clock:
    """The camera's clock against the robot's: the stamp of an image exposed at t reads
    t + offset + drift · t (drift in parts per million)."""

    offset_s: float = 0.0
    drift_ppm: float = 0.0

    def error(self, t: float) -> float:
        """stamp − true time (s) of an image exposed at t."""
        return self.offset_s + 1e-6 * self.drift_ppm * t

    def __bool__(self) -> bool:
        return bool(self.offset_s or self.drift_ppm)


class Exposure:
    def __init__(
        self,
        latency_s: float,
        exposure_s: float,
        physics_hz: float,
        readout_s: float = 0.0,
        clock: Clock = Clock(),
        horizon_s: float = 0.0,
    ):
        """``horizon_s``: the run's length, to keep the states a stamp late by the clock's
        error (up to the horizon) reaches back to."""
        self.hz = physics_hz
        self.latency = int(round(latency_s * physics_hz))
        self.half = int(round(0.5 * exposure_s * physics_hz))
        self.readout = readout_s
        self.clock = clock
        lag = max(0.0, -clock.error(0.0), -clock.error(horizon_s))  # a stamp before the image
        self.depth = (
            self.latency + self.half + math.ceil((0.5 * readout_s + lag) * physics_hz) + 1
            if readout_s or clock
            else self.latency + self.half
        )
        self.active = self.depth > 0
        self.history: deque | None = None

    def attach(self, robot) -> None:
        """Make ``robot`` record its states; before the start it was at rest where it is."""
        if self.active:
            n = self.depth
            self.history = deque([robot.joint_state()[0].tolist()] * n, maxlen=n)
            robot.history = self.history

    def state(self, q_now: np.ndarray, m: int) -> np.ndarray:
        """The joint state m physics steps before the tick (m = 0: q_now)."""
        if m == 0:
            return q_now
        assert self.history is not None, "attach() first"
        return np.array(self.history[-m])

    def state_at(self, q_now: np.ndarray, m: float) -> np.ndarray:
        """The joint state m (fractional) physics steps before the tick, linear between steps."""
        if not 0.0 <= m <= self.depth:
            raise ValueError(f"a state {m:.3f} steps back: outside 0 … {self.depth}")
        lo = math.floor(m)
        w = m - lo
        if w == 0.0:
            return self.state(q_now, lo)
        return (1.0 - w) * self.state(q_now, lo) + w * self.state(q_now, lo + 1)

    def mid(self, q_now: np.ndarray) -> np.ndarray:
        """The state at the image's middle (of its exposure, and of its rows)."""
        return self.state(q_now, self.latency)

    def stamped(self, q_now: np.ndarray, t: float) -> np.ndarray:
        """The state at the image's timestamp as the robot's clock reads it (the clock's error
        at the tick's time t moves it off the image's middle)."""
        if not self.clock:
            return self.mid(q_now)
        return self.state_at(q_now, self.latency - self.clock.error(t) * self.hz)

    def during(self, q_now: np.ndarray) -> list[np.ndarray]:
        """The states over the exposure, oldest first (at most MAX_BLUR_SAMPLES, evenly)."""
        first, last = self.latency + self.half, max(self.latency - self.half, 0)
        steps = np.unique(np.round(np.linspace(first, last, MAX_BLUR_SAMPLES)).astype(int))[::-1]
        return [self.state(q_now, int(m)) for m in steps]
