"""The physics floor of a run: the same torque-controlled Panda stepped alone, as many physics
steps as the run, with nothing else (no controller, camera, estimator, logs) — the process a
whole `clhbvs run` is compared with. Given a run's commands (q̇_c of each control period, as
its log has them: ``commands_of``) it makes the run's own motion, step for step; without, it
holds the arm at rest (a still arm costs pybullet ≈ 10 % less than the paper run's motion):

    python -m clhbvs.physics_floor configs/paper.yaml [COMMANDS.npy]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from clhbvs._pybullet import pb
from clhbvs.config import ExperimentConfig
from clhbvs.config_io import load_config
from clhbvs.robot import Panda, tag_mount

# bench_process.whole_process's keys of the two floors
FLOOR = "physics floor: the run's own motion (python -m clhbvs.physics_floor)"
STILL = "physics floor, the arm at rest (as many steps, q̇_c = 0)"


def floor_robot(cfg: ExperimentConfig, client: int) -> Panda:
    """The config's robot at q(0) in ``client``, as the plant builds it for the nominal arm."""
    T_hand_tag, _ = tag_mount(cfg.robot.tag.size_m, cfg.robot.tag.center_in_hand_m)
    robot = Panda(client, 1.0 / cfg.physics_hz, T_hand_tag, cfg.robot.velocity_gain)
    robot.reset(np.array(cfg.robot.q0))
    return robot


def step_alone(cfg: ExperimentConfig, commands: np.ndarray | None = None) -> float:
    """Seconds to step the config's robot through ``commands`` (n, 7), one control period of
    physics steps each; without them for its whole duration at rest (q̇_c = 0)."""
    client = pb.connect(pb.DIRECT)
    try:
        robot = floor_robot(cfg, client)
        if commands is None:
            commands = np.zeros((int(round(cfg.duration_s * cfg.camera.fps)), 7))
        t0 = time.perf_counter()
        for qd_c in commands:
            robot.qdot_c = qd_c
            robot.step(cfg.substeps)
        return time.perf_counter() - t0
    finally:
        pb.disconnect(client)


def commands_of(run_dir: str | Path) -> np.ndarray:
    """The q̇_c a run held over each of its control periods (n_ticks − 1, 7), from its log."""
    from clhbvs.recording import topics
    from clhbvs.recording.mcap_log import read_log

    log = read_log(Path(run_dir) / "log.mcap", only={topics.TICK: ["qd_c"]})
    return log[topics.TICK]["qd_c"][:-1]


if __name__ == "__main__":
    cfg = load_config(sys.argv[1] if len(sys.argv) > 1 else "configs/paper.yaml")
    commands = np.load(sys.argv[2]) if len(sys.argv) > 2 else None
    print(f"{step_alone(cfg, commands):.3f} s")
