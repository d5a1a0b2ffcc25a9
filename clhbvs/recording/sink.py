"""The sink interface the experiment writes to, a no-op base and a fan-out to several sinks."""

from __future__ import annotations

from typing import Any

import numpy as np


class Sink:
    """Receives everything a run produces, at sim time ``t``. Every method is optional."""

    def write(self, topic: str, t: float, msg: dict[str, Any]) -> None:
        """A tick, ground-truth or event message (fields as in schema.py)."""

    def write_image(self, topic: str, t: float, data: bytes, fmt: str) -> None:
        """An encoded camera frame."""

    def write_transforms(self, t: float, transforms: list[tuple[str, str, Any, Any]]) -> None:
        """(parent, child, translation, quaternion xyzw) of each frame."""

    def write_calibration(self, t: float, K: np.ndarray, width: int, height: int) -> None:
        """The camera intrinsics (once)."""

    def close(self) -> None:
        """Finish the output (flush, index, close files)."""


class FanOut(Sink):
    def __init__(self, sinks: list[Sink]):
        self.sinks = sinks

    def write(self, topic, t, msg):
        for s in self.sinks:
            s.write(topic, t, msg)

    def write_image(self, topic, t, data, fmt):
        for s in self.sinks:
            s.write_image(topic, t, data, fmt)

    def write_transforms(self, t, transforms):
        for s in self.sinks:
            s.write_transforms(t, transforms)

    def write_calibration(self, t, K, width, height):
        for s in self.sinks:
            s.write_calibration(t, K, width, height)

    def close(self):
        for s in self.sinks:
            s.close()
