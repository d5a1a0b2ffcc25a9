"""What the controller is given at a control tick — the whole interface between the simulated
world (plant.py, the cameras) and the controller (agent.py): the feature pixels of the image
and the joint readings, never the state they were measured from."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Observation:
    """What the controller is given of one frame."""

    pixels: np.ndarray | None  # (4, 2) measured raw-image pixels, or None if lost
    image: np.ndarray | None = None  # the frame (models that form images)
    reason: str = ""  # why the target is lost

    def lost(self, reason: str) -> Observation:
        """The same frame with the target declared lost."""
        return Observation(None, self.image, reason)


@dataclass(frozen=True)
class Reading:
    """What the controller is given at a control tick."""

    t: float
    q: np.ndarray  # (9,) the joints as read
    qd: np.ndarray  # (9,) the joint velocities
    q_image: np.ndarray | None  # (9,) the joints as read at the image's timestamp (None: q)
    t_image: float  # the image's timestamp
    observation: Observation
