"""Sweeps: many runs of one base config over a grid and/or random draws (spec.py), run
resumably on local processes or Ray (run.py)."""

from clhbvs.sweep.run import (
    JOBS_DIR,
    LOCK_NAME,
    WALL_NAME,
    SweepBusy,
    check_ray_address,
    job_done,
    machine,
    read_walls,
    run_job,
    run_sweep,
    stale_job_dirs,
    sweep_lock,
)
from clhbvs.sweep.spec import CONFIRM_JOBS, MAX_JOBS, Job, SweepSpec, load_sweep

__all__ = [
    "CONFIRM_JOBS",
    "JOBS_DIR",
    "LOCK_NAME",
    "MAX_JOBS",
    "Job",
    "SweepBusy",
    "WALL_NAME",
    "SweepSpec",
    "check_ray_address",
    "job_done",
    "load_sweep",
    "machine",
    "read_walls",
    "run_job",
    "run_sweep",
    "stale_job_dirs",
    "sweep_lock",
]
