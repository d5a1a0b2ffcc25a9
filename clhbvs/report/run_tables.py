"""The docs' results tables computed from one run's log (the bounds of its data: the config
run, the function of clhbvs.report.bounds that computes the cells, the rows and columns) or
from calibrations (`clhbvs calibrate`'s errors against the truth)."""

from __future__ import annotations

from clhbvs.report.table_kinds import CalibrationTable, RunTable

_DATA_MODELS = (
    ("qe dlt given", "Q_e's pixels, θ's 11 free entries, d34 given (the paper's (9))"),
    ("qe rigid given", "Q_e, D = [R t] with R ∈ SO(3) (K is calibrated), d34 given"),
    ("qe rigid estimated", "Q_e, D = [R t], d34 estimated"),
    ("tag dlt given", "the tag's four corners, 11 free entries"),
    ("tag rigid given", "the four corners, D = [R t], d34 given"),
    ("tag rigid estimated", "the four corners, D = [R t], d34 estimated"),
)
_NUISANCE_SETS = (
    ("nothing", "nothing"),
    ("joints", "joints 2–7"),
    ("intrinsics", "f_x, f_y, c_x, c_y"),
    ("intrinsics, joints", "K and joints 2–7"),
    ("intrinsics, distortion, joints", "K, k1, k2 and joints 2–7"),
    ("intrinsics, distortion, joints, clock", "… and the clock offset"),
    ("mount, tag_size", "the tag's mount (shift, turn) and size"),
    ("links", "the link errors (origins of joints 2–7, 0.2 mm)"),
    (
        "intrinsics, distortion, joints, clock, mount, tag_size",
        "all of the above but the links (metrics.json's `…_nuisance`)",
    ),
    (
        "intrinsics, distortion, joints, clock, mount, tag_size, drift, readout, links",
        "… and the clock's drift, the readout time, the links (`…_nuisance_prior`)",
    ),
)

RUN_TABLES: tuple[RunTable | CalibrationTable, ...] = (
    RunTable(
        "paper-bounds",
        "configs/paper.yaml",
        (),
        "bounds",
        1.0,
        "data",
        _DATA_MODELS,
        (("window", "0–25 s (the learning window)", "%"), ("whole", "whole run (0–100 s)", "%")),
    ),
    RunTable(
        "lab-nuisance-bounds",
        "configs/lab.yaml",
        ("estimator.kind=ml",),
        "nuisance-bounds",
        0.2,
        "unknown besides the pose",
        _NUISANCE_SETS,
        (
            ("theta", "θ, no prior", "%"),
            ("d34", "d34, no prior", "mm"),
            ("theta prior", "θ, the lab's spreads", "%"),
            ("d34 prior", "d34, the lab's spreads", "mm"),
        ),
    ),
    CalibrationTable(
        "calibration-poses",
        "configs/paper.yaml",
        (5, 10, 20),
        (
            ("gray 2", "image noise 2 grey levels", ()),
            ("gray 8", "image noise 8 grey levels", ("camera.sensor.noise_std_gray=8",)),
            ("joints 0.02", "+ joint noise 0.02°", ("calibration.joint_noise_std_deg=0.02",)),
            ("joints 0.1", "+ joint noise 0.1°", ("calibration.joint_noise_std_deg=0.1",)),
        ),
    ),
)
