"""Ours against ViSP 3.5 on the same data (needs `make visp`):

    python -m clhbvs.report.visp_study calibration [--seeds 7] [--config configs/lab.yaml]
    python -m clhbvs.report.visp_study detector [--frames 200]

calibration: the lab's procedure (the same poses and images) solved by ours and by ViSP, seed by
seed (``seed`` and ``calibration.seed`` = 0 … N−1), each D̂_r against the simulator's truth, the
two against each other, and each one's spread over the seeds.
detector: rendered frames of the paper's camera (its default sensor noise), the tag's corners
found by ours (OpenCV ArUco + edge refinement) and by vpDetectorAprilTag against the renderer's
truth, and the depth of the tag's centre (the mean of its corners' depths) from ViSP's pose
(the detector's default, HOMOGRAPHY_VIRTUAL_VS) against the truth.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from clhbvs.frames import matrix_to_rotvec


def _angle_deg(Ra: np.ndarray, Rb: np.ndarray) -> float:
    return float(np.rad2deg(np.linalg.norm(matrix_to_rotvec(Ra @ Rb.T))))


def _spread(Ds: list[np.ndarray]) -> dict:
    """RMS over the seeds of each D̂_r from their mean: rotation (°), translation (mm), d34."""
    from clhbvs.calibration.visp_solver import homogeneous, mean_transform

    mean = mean_transform([homogeneous(D[:, :3], D[:, 3]) for D in Ds])
    rms = lambda v: float(np.sqrt(np.mean(np.square(v))))  # noqa: E731
    return {
        "rotation_deg": rms([_angle_deg(D[:, :3], mean[:3, :3]) for D in Ds]),
        "translation_mm": rms([1e3 * np.linalg.norm(D[:, 3] - mean[:3, 3]) for D in Ds]),
        "d34_mm": rms([1e3 * (D[2, 3] - mean[2, 3]) for D in Ds]),
    }


def calibration(config: str, seeds: int) -> dict:
    from clhbvs.calibration.procedure import observe
    from clhbvs.calibration.solve import opencv_method, solve
    from clhbvs.calibration.visp_solver import solve_visp
    from clhbvs.config_io import load_config
    from clhbvs.robot import tag_mount
    from clhbvs.setup import build_world, lab_intrinsics

    rows: list[dict[str, Any]] = []
    ours, visp = [], []
    for s in range(seeds):
        cfg = load_config(config, [f"seed={s}", f"calibration.seed={s}"])
        world = build_world(cfg)
        _, P_tag = tag_mount(cfg.robot.tag.size_m, cfg.robot.tag.center_in_hand_m)  # nominal
        intr, obs = observe(cfg, world, lab_intrinsics(cfg))
        a = solve(intr, P_tag, obs, opencv_method(cfg.calibration.method))
        b = solve_visp(intr, P_tag, obs)
        ours.append(a.D)
        visp.append(b.D)
        rows.append(
            {
                "seed": s,
                "poses": len(obs),
                "ours": a.errors_against(world.D),
                "visp": b.errors_against(world.D),
                "ours_minus_visp": {
                    "rotation_deg": _angle_deg(a.D[:, :3], b.D[:, :3]),
                    "translation_mm": float(1e3 * np.linalg.norm(a.D[:, 3] - b.D[:, 3])),
                    "d34_mm": float(1e3 * (a.D[2, 3] - b.D[2, 3])),
                },
                "reprojection_rms_px": {
                    "ours": float(np.sqrt(np.mean(np.square(a.residuals_px)))),
                    "visp": float(np.sqrt(np.mean(np.square(b.residuals_px)))),
                },
            }
        )
        print(f"seed {s}: {json.dumps(rows[-1]['ours_minus_visp'])}", file=sys.stderr)
    diffs = [r["ours_minus_visp"] for r in rows]
    rms = lambda k: float(np.sqrt(np.mean([d[k] ** 2 for d in diffs])))  # noqa: E731
    return {
        "config": config,
        "seeds": seeds,
        "runs": rows,
        "difference_rms": {k: rms(k) for k in ("rotation_deg", "translation_mm", "d34_mm")},
        "spread_ours": _spread(ours),
        "spread_visp": _spread(visp),
    }


def detector(frames: int, seed: int = 0) -> dict:
    from clhbvs.camera import project, tag_facing_camera
    from clhbvs.config_io import load_config
    from clhbvs.frames import rotvec_to_matrix
    from clhbvs.robot import tag_mount
    from clhbvs.vision.detect import TagDetector
    from clhbvs.vision.render import Renderer, SensorModel, apply_sensor
    from clhbvs.vision.tag import make_texture
    from clhbvs.visp import Visp
    from clhbvs.visp.detect import VispTagDetector

    cfg = load_config(Path(__file__).resolve().parents[2] / "configs" / "paper.yaml")
    K = np.array(cfg.camera.K)
    size = cfg.robot.tag.size_m
    _, P = tag_mount(size, cfg.robot.tag.center_in_hand_m)
    R0 = tag_facing_camera(np.eye(3, 4))
    rend = Renderer(K, cfg.camera.width_px, cfg.camera.height_px, make_texture(size))
    sensor = SensorModel(cfg.camera.sensor.noise_std_gray)
    rng = np.random.default_rng(seed)
    ours_err, visp_err, raw_offset, depth_err = [], [], [], []
    cost: dict[str, list[float]] = {"ours": [], "visp": []}
    with Visp() as visp:
        ours, theirs = TagDetector(), VispTagDetector(visp)
        for _ in range(frames):
            R = rotvec_to_matrix(rng.normal(scale=0.3, size=3)) @ R0
            t = np.array([rng.uniform(-0.3, 0.2), rng.uniform(-0.2, 0.1), rng.uniform(1.35, 1.6)])
            true, _ = project(K, np.hstack([R, t[:, None]]), P)
            frame = apply_sensor(rend.render(R, t), sensor, rng)
            if frame is None:  # a dropped frame (not with the default sensor)
                continue
            ours.reset()  # each frame searched whole, as ViSP does
            t0 = time.perf_counter()
            found = ours.detect(frame)
            t1 = time.perf_counter()
            tag = theirs.find(frame, size, K)
            cost["ours"].append(t1 - t0)
            cost["visp"].append(time.perf_counter() - t1)
            if found is not None:
                ours_err.append(found - true)
            if tag is not None:
                corners, T = tag
                visp_err.append(corners - true)
                raw_offset.append(corners + theirs.origin_px - true)
                centre = R @ P.mean(axis=0) + t
                depth_err.append(T[2, 3] - centre[2])
    rms = lambda e: float(np.sqrt(np.mean(np.square(e)))) if len(e) else None  # noqa: E731
    return {
        "frames": frames,
        "noise_std_gray": cfg.camera.sensor.noise_std_gray,
        "ours": {
            "detected": len(ours_err),
            "corner_rms_px": rms(ours_err),
            "frame_ms_median": 1e3 * float(np.median(cost["ours"])),
        },
        "visp": {
            "detected": len(visp_err),
            "corner_rms_px": rms(visp_err),
            "frame_ms_median": 1e3 * float(np.median(cost["visp"])),  # with its pose
            "raw_mean_offset_px": np.mean(raw_offset, axis=(0, 1)).round(4).tolist(),
            "pose_centre_depth_error_mm": {
                "median": float(1e3 * np.median(depth_err)),
                "rms": float(1e3 * np.sqrt(np.mean(np.square(depth_err)))),
                "max_abs": float(1e3 * np.max(np.abs(depth_err))),
            },
        },
    }


def run(argv: list[str]) -> dict:
    """The study that ``argv`` (this module's command line) names: its JSON as a dict
    (VispMissing without the backend)."""
    args = _parser().parse_args(argv)
    return (
        calibration(args.config, args.seeds)
        if args.what == "calibration"
        else detector(args.frames)
    )


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m clhbvs.report.visp_study", description=__doc__)
    sub = ap.add_subparsers(dest="what", required=True)
    c = sub.add_parser("calibration")
    c.add_argument("--seeds", type=int, default=7)
    c.add_argument("--config", default="configs/lab.yaml")
    d = sub.add_parser("detector")
    d.add_argument("--frames", type=int, default=200)
    return ap


def main(argv: list[str] | None = None) -> None:
    from clhbvs.visp import VispMissing

    try:
        out = run(sys.argv[1:] if argv is None else argv)
    except VispMissing as exc:
        print(f"error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
