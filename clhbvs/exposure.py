"""When a tick's image was taken: its latency and exposure in physics steps, and the robot's
recent states that the image saw (the physics loop records them into ``Panda.history``).

The image's timestamp is the middle of its exposure, ``latency`` steps before the tick; a
rendered frame integrates the scene over ``2 · half`` steps around it (motion blur).
"""

from __future__ import annotations

from collections import deque

import numpy as np

MAX_BLUR_SAMPLES = 9  # renders averaged for one blurred frame (evenly spread over the exposure)


class Exposure:
    def __init__(self, latency_s: float, exposure_s: float, physics_hz: float):
        self.latency = int(round(latency_s * physics_hz))
        self.half = int(round(0.5 * exposure_s * physics_hz))
        self.active = self.latency > 0 or self.half > 0
        self.history: deque | None = None

    def attach(self, robot) -> None:
        """Make ``robot`` record its states; before the start it was at rest where it is."""
        if self.active:
            n = self.latency + self.half
            self.history = deque([robot.joint_state()[0].tolist()] * n, maxlen=n)
            robot.history = self.history

    def state(self, q_now: np.ndarray, m: int) -> np.ndarray:
        """The joint state m physics steps before the tick (m = 0: q_now)."""
        if m == 0:
            return q_now
        assert self.history is not None, "attach() first"
        return np.array(self.history[-m])

    def mid(self, q_now: np.ndarray) -> np.ndarray:
        """The state at the image's timestamp."""
        return self.state(q_now, self.latency)

    def during(self, q_now: np.ndarray) -> list[np.ndarray]:
        """The states over the exposure, oldest first (at most MAX_BLUR_SAMPLES, evenly)."""
        first, last = self.latency + self.half, max(self.latency - self.half, 0)
        steps = np.unique(np.round(np.linspace(first, last, MAX_BLUR_SAMPLES)).astype(int))[::-1]
        return [self.state(q_now, int(m)) for m in steps]
