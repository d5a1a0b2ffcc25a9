"""The physics floor of a run: the same torque-controlled Panda stepped alone, as many physics
steps as the run, with nothing else (no controller, camera, estimator, logs) — the process a
whole `clhbvs run` is compared with:

    python -m clhbvs.physics_floor configs/paper.yaml
"""

from __future__ import annotations

import sys
import time

import numpy as np

from clhbvs._pybullet import pb
from clhbvs.config import ExperimentConfig
from clhbvs.config_io import load_config
from clhbvs.robot import Panda, tag_mount


def step_alone(cfg: ExperimentConfig) -> float:
    """Seconds to step the config's robot for its whole duration (q̇_c = 0)."""
    client = pb.connect(pb.DIRECT)
    try:
        T_hand_tag, _ = tag_mount(cfg.robot.tag.size_m, cfg.robot.tag.center_in_hand_m)
        robot = Panda(client, 1.0 / cfg.physics_hz, T_hand_tag, cfg.robot.velocity_gain)
        robot.reset(np.array(cfg.robot.q0))
        n = int(round(cfg.duration_s * cfg.camera.fps))
        t0 = time.perf_counter()
        for _ in range(n):
            robot.step(cfg.substeps)
        return time.perf_counter() - t0
    finally:
        pb.disconnect(client)


if __name__ == "__main__":
    cfg = load_config(sys.argv[1] if len(sys.argv) > 1 else "configs/paper.yaml")
    print(f"{step_alone(cfg):.3f} s")
