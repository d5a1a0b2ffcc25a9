"""The building blocks of every config section: a frozen pydantic model that refuses unknown
keys, the numeric field types, and the error every config problem raises.

Each section is defined next to the code it configures (``trajectory.TrajectoryConfig``, each
estimator kind's options in its own module, …); ``config.ExperimentConfig`` only composes them.
Every field says what it means in ``Field(description=…)``: the JSON Schema, the table of
docs/configuration.md and the editors' hover help are generated from those descriptions.
"""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field


class ConfigError(ValueError):
    """A configuration problem; the message names the field path or the file."""


class Options(BaseModel):
    """A config section: frozen, unknown keys are errors."""

    model_config = ConfigDict(frozen=True, extra="forbid")


# strict: a YAML boolean (true/on/yes) or a string such as "1e-3" (YAML 1.1 reads it as text)
# is never taken for a number; ints are accepted as floats.
FiniteFloat = Annotated[float, Field(strict=True, allow_inf_nan=False)]
PosFloat = Annotated[float, Field(strict=True, gt=0, allow_inf_nan=False)]
NonNegFloat = Annotated[float, Field(strict=True, ge=0, allow_inf_nan=False)]
StrictBool = Annotated[bool, Field(strict=True)]
Vec3 = Annotated[list[FiniteFloat], Field(min_length=3, max_length=3)]
# a place in a lab: |x| ≤ 100 m (beyond it the set-up's IK and projections only overflow)
LabFloat = Annotated[float, Field(strict=True, allow_inf_nan=False, ge=-100.0, le=100.0)]
Position = Annotated[list[LabFloat], Field(min_length=3, max_length=3)]
# a rotation vector in degrees: |r_i| ≤ 360
Degrees = Annotated[
    list[Annotated[float, Field(strict=True, allow_inf_nan=False, ge=-360.0, le=360.0)]],
    Field(min_length=3, max_length=3),
]
# on the hand: |x| ≤ 1 m
HandFloat = Annotated[float, Field(strict=True, allow_inf_nan=False, ge=-1.0, le=1.0)]
