"""Detecting that the camera moved, from the prediction error ε_p of the learnt model.

With θ̂ converged, ‖ε_p‖² fluctuates around a level set by the pixel noise. After the learning
window is frozen (plus ``settle_s``), the detector takes that level from ``baseline_s`` of data,
then compares the mean of ‖ε_p‖² over a sliding ``window_s`` with it: a ratio above
``threshold`` for ``confirm`` consecutive ticks is a change (a bumped camera, a loosened tag).
The ratio of two means of χ²-like samples of a few tens of ticks each stays far below such a
threshold under noise alone, so false alarms are rare while a bump of a degree is seen at once.
"""

from __future__ import annotations

from collections import deque

import numpy as np


class ChangeDetector:
    def __init__(
        self,
        dt: float,
        settle_s: float = 5.0,
        baseline_s: float = 3.0,
        window_s: float = 1.0,
        threshold: float = 6.0,
        confirm: int = 5,
    ):
        self.dt, self.settle_s = dt, settle_s
        self.n_base = max(2, int(round(baseline_s / dt)))
        self.n_win = max(2, int(round(window_s / dt)))
        self.threshold, self.confirm = threshold, confirm
        self.reset()

    def reset(self) -> None:
        self.base: list[float] = []
        self.level: float | None = None
        self.win: deque[float] = deque(maxlen=self.n_win)
        self.above = 0
        self.ratio = 0.0

    def update(self, t: float, t_frozen: float | None, eps_sq: float) -> bool:
        """Feed ‖ε_p‖² of a measured tick; True when a change is detected."""
        if t_frozen is None or t < t_frozen + self.settle_s:
            return False
        if self.level is None:
            self.base.append(eps_sq)
            if len(self.base) >= self.n_base:
                self.level = max(float(np.mean(self.base)), 1e-12)
            return False
        self.win.append(eps_sq)
        if len(self.win) < self.n_win:
            return False
        self.ratio = float(np.mean(self.win)) / self.level
        self.above = self.above + 1 if self.ratio > self.threshold else 0
        return self.above >= self.confirm
