"""Every random stream, by name, in one place.

A stream is ``numpy.random.default_rng([seed, salt])`` (``SeedSequence`` entropy) for one
purpose, so that adding a random effect never shifts another's draws. The salts of the streams
that existed before this table keep their values (their runs stay byte-identical); a stream
added since takes a salt derived from its name.
"""

from __future__ import annotations

import hashlib

import numpy as np

NAMED = "named"  # the salt is derived from the stream's name

# name → salt (None: the seed alone). The seed is the run's ``seed`` unless noted.
STREAMS: dict[str, int | str | None] = {
    "camera": None,  # pixel noise, sensor noise, dropped frames
    "joint_noise": 2,  # white noise of the joint readings
    "joint_offsets": 3,  # the arm as built: its joint zero offsets
    "calibration_perturbation": 7919,  # D̂_r of source perturbation (calibration.seed)
    "intrinsics_error": 104729,  # K̂ and the lens estimate (calibration.seed)
    "calibration_procedure": 31337,  # the procedure's poses, images, readings (calibration.seed)
    "reference_image": NAMED,  # the noise of the measured reference image
    "sweep_draws": None,  # a sweep file's random draws (the sweep's seed)
    "tag_as_made": NAMED,  # the tag's true size and mount
    "link_lengths": NAMED,  # the arm as built: its link errors
    "bootstrap": NAMED,  # the reports' bootstrap resamples (seed 0: the same report each time)
}


def salt_of(name: str) -> int | None:
    if name not in STREAMS:
        raise KeyError(f"no random stream {name!r} (streams.STREAMS lists them)")
    salt = STREAMS[name]
    if salt == NAMED:
        return int.from_bytes(hashlib.sha256(name.encode()).digest()[:4], "little")
    return salt if salt is None else int(salt)


def stream(name: str, seed: int) -> np.random.Generator:
    """The generator of stream ``name`` for ``seed``."""
    salt = salt_of(name)
    return np.random.default_rng(seed if salt is None else [seed, salt])
