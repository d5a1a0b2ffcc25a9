"""The Panda's joint-velocity interface as libfranka runs it at 1 kHz.

Each control cycle, libfranka low-passes the commanded q̇ against the previous command
(``franka::lowpassFilter``, first order, default cut-off 100 Hz) and then limits its rate
(``franka::limitRate`` for joint velocities: jerk, then acceleration with a velocity-dependent
bound, so that the stream never asks for more than the robot accepts). The limits are
libfranka's published ones (include/franka/rate_limiting.h): q̇_max 2.175 / 2.61 rad/s, q̈_max
[15, 7.5, 10, 12.5, 15, 20, 20] rad/s², jerk [7500, 3750, 5000, 6250, 7500, 10000, 10000] rad/s³,
each less kLimitEps = 1e-3 and the velocities also less 3 lost packets of acceleration.
The stream runs at the physics rate here (990 Hz, the multiple of 30 Hz nearest 1 kHz).
"""

from __future__ import annotations

import math

from pydantic import Field

from clhbvs.options import Options, PosFloat, StrictBool

LIMIT_EPS = 1e-3  # kLimitEps
PACKETS_LOST = 3.0  # kTolNumberPacketsLost
DELTA_T = 1e-3  # kDeltaT, the period the velocity margin is defined with
MAX_JERK = [v - LIMIT_EPS for v in (7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0)]
MAX_ACC = [v - LIMIT_EPS for v in (15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0)]
MAX_VEL = [
    v - LIMIT_EPS - PACKETS_LOST * DELTA_T * a
    for v, a in zip((2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61), MAX_ACC)
]
DEFAULT_CUTOFF_HZ = 100.0  # kDefaultCutoffFrequency
MAX_CUTOFF_HZ = 1000.0  # kMaxCutoffFrequency: at or above it libfranka does not filter


class FrankaInterfaceConfig(Options):
    """libfranka's joint-velocity interface: the held 30-Hz q̇_c becomes a command per physics
    step, low-passed and rate-limited with libfranka's published limits."""

    cutoff_hz: PosFloat = Field(
        DEFAULT_CUTOFF_HZ,
        description="low-pass cutoff (Hz), franka::kDefaultCutoffFrequency; ≥ 1000: no filter",
    )
    rate_limit: StrictBool = Field(
        True, description="apply franka::limitRate with libfranka's published q̇, q̈, q⃛ limits"
    )


def lowpass(dt: float, y: float, y_last: float, cutoff_hz: float) -> float:
    """First-order low-pass of one sample against the previous output (franka::lowpassFilter)."""
    gain = dt / (dt + 1.0 / (2.0 * math.pi * cutoff_hz))
    return gain * y + (1.0 - gain) * y_last


def limit_rate(dt, v_max, a_max, j_max, v_cmd, v_last, a_last) -> float:
    """One joint's rate-limited velocity command (the scalar franka::limitRate): limit the
    jerk, then the acceleration to what still lets the velocity stop at ±v_max."""
    jerk = ((v_cmd - v_last) / dt - a_last) / dt
    acc = a_last + max(min(jerk, j_max), -j_max) * dt
    acc_hi = min((j_max / a_max) * (v_max - v_last), a_max)
    acc_lo = max((j_max / a_max) * (-v_max - v_last), -a_max)
    return v_last + max(min(acc, acc_hi), acc_lo) * dt


class VelocityStream:
    """The 1-kHz command stream between the 30-Hz controller and the joint velocity loop."""

    def __init__(self, dt: float, cutoff_hz: float = DEFAULT_CUTOFF_HZ, rate_limit: bool = True):
        self.dt, self.cutoff, self.rate_limit = dt, cutoff_hz, rate_limit
        self.v = [0.0] * 7  # last command sent (robot_state.dq_c)
        self.a = [0.0] * 7  # its derivative (robot_state.ddq_c)
        self._gain = dt / (dt + 1.0 / (2.0 * math.pi * cutoff_hz))  # lowpass's
        self._limits = [(MAX_VEL[i], MAX_ACC[i], MAX_JERK[i]) for i in range(7)]

    def next(self, target: list[float]) -> list[float]:
        """The command of the next cycle for the held controller output ``target`` (7,):
        ``lowpass`` then ``limit_rate`` per joint, written out in one loop (it runs at 990 Hz;
        the same operations in the same order, so the same doubles)."""
        dt, v, a = self.dt, self.v, self.a
        filtered, limited = self.cutoff < MAX_CUTOFF_HZ, self.rate_limit
        gain = self._gain
        out, acc_out = [0.0] * 7, [0.0] * 7
        for i, (v_max, a_max, j_max) in enumerate(self._limits):
            vl = v[i]
            y = gain * target[i] + (1.0 - gain) * vl if filtered else target[i]
            if limited:
                al = a[i]
                jerk = ((y - vl) / dt - al) / dt
                jerk = j_max if jerk > j_max else (-j_max if jerk < -j_max else jerk)
                acc = al + jerk * dt
                hi = (j_max / a_max) * (v_max - vl)
                hi = a_max if a_max < hi else hi
                lo = (j_max / a_max) * (-v_max - vl)
                lo = -a_max if -a_max > lo else lo
                acc = hi if hi < acc else acc
                y = vl + (lo if lo > acc else acc) * dt
            out[i] = y
            acc_out[i] = (y - vl) / dt
        self.a, self.v = acc_out, out
        return out
