"""The closed loop through an in-memory sink: record order, events, noise-free convergence."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, paper_dict, simulate, tiny_dict

from clhbvs.config_io import build_config, load_config
from clhbvs.experiment import ClosedLoop
from clhbvs.metrics import theta_rel_error
from clhbvs.recording.records import (
    CameraInfo,
    GroundTruth,
    TickRecord,
    Transforms,
)
from clhbvs.recording.schema import EVENT_KINDS, TICK_FIELDS, TRUTH_FIELDS
from clhbvs.recording.sink import MemorySink
from clhbvs.setup import build_setup

pytestmark = pytest.mark.system  # end to end: closed-loop runs, subprocesses, sweeps, figures


def run(d: dict) -> tuple[MemorySink, object]:
    sink = MemorySink()
    result = simulate(build_config(d, "test"), sink)[0]
    return sink, result


def arrays(sink: MemorySink, kind: type, field: str) -> np.ndarray:
    return np.array([getattr(r, field) for r in sink.of(kind)], float)


def test_records_match_the_schema():
    assert list(TickRecord.__dataclass_fields__) == list(TICK_FIELDS)
    assert list(GroundTruth.__dataclass_fields__) == list(TRUTH_FIELDS)


def test_step_writes_a_tick_in_order_and_ends_it():
    """reset writes the intrinsics; each step: transforms, the tick, its truth, end of tick."""
    cfg = build_config(tiny_dict(), "tiny")
    sink = MemorySink()
    with ClosedLoop(cfg, build_setup(cfg), sink) as loop:
        assert [type(r) for r in sink.records] == [CameraInfo]
        for k in range(3):
            n = len(sink.records)
            rec = loop.step(k)
            kinds = [type(r) for r in sink.records[n:]]
            assert kinds == [Transforms, TickRecord, GroundTruth]
            assert sink.records[n + 1] is rec and rec.t == pytest.approx(k / 30)
            assert sink.ticks_ended[-1] == rec.t
            loop.advance()
    assert loop.plant.client is None and loop.agent.arm.client is None  # disconnected


def test_noise_free_paper_experiment_converges():
    """Exact features, d34 known: θ̂ → θ, ẑ → z and tracking at the level the physics allows
    (measured: ‖θ̃‖/‖θ‖ 2.1e-8 at 40 s, |ẑ − z| 6.8e-9 m, pixel error 0.0025 px, ‖e_ω‖
    2.6e-5 rad after 30 s, below 1 % from 14.5 s); the bounds are 10× those."""
    d = paper_dict()
    d["duration_s"] = 40.0
    d["camera"]["pixel_noise_std_px"] = 0.0
    d["estimator"]["d34"] = "truth"
    d["trajectory"]["desired_through"] = "truth"
    sink, result = run(d)
    assert result.status == "completed"
    t = arrays(sink, TickRecord, "t")
    rel = theta_rel_error(arrays(sink, TickRecord, "theta_hat"), arrays(sink, GroundTruth, "theta"))
    steady = t >= 30.0
    z_err = np.abs(arrays(sink, TickRecord, "z_hat") - arrays(sink, GroundTruth, "z"))[steady]
    pix = np.linalg.norm(arrays(sink, TickRecord, "e_v")[steady, :2], axis=1)
    rot = np.linalg.norm(arrays(sink, TickRecord, "e_w")[steady], axis=1)
    assert rel[0] > 0.5 and rel[-1] < 2e-7
    assert z_err.max() < 1e-7 and pix.max() < 0.025 and rot.max() < 3e-4
    t_conv = t[np.nonzero(rel >= 0.01)[0][-1] + 1]
    assert 13.0 < t_conv < 16.0
    # the measured pixels are the simulator's projection exactly (no noise configured)
    assert np.array_equal(arrays(sink, TickRecord, "p"), arrays(sink, GroundTruth, "p_true"))
    assert [(e.t, e.event) for e in sink.events] == [(25.0, "learning_window_frozen")]


def test_lost_and_reacquired_events():
    """The tag turned 100° about its normal leaves the image; hold, then tracking resumes."""
    d = load_config(ROOT / "configs" / "leave-view.yaml").model_dump(mode="json")
    d["camera"]["model"] = "ideal"
    sink, result = run(d)
    assert result.status == "completed"
    ev = [(e.event, e.t) for e in sink.events if e.event.startswith("target_")]
    kinds = [k for k, _ in ev]
    assert kinds[0] == "target_lost" and "target_reacquired" in kinds
    assert all(a != b for a, b in zip(kinds, kinds[1:]))  # they alternate
    visible = arrays(sink, TickRecord, "target_visible")
    t = arrays(sink, TickRecord, "t")
    for (k1, t1), (_, t2) in zip(ev, ev[1:]):
        if k1 == "target_lost":  # not visible from the loss until the reacquisition
            inside = (t >= t1 - 1e-9) & (t < t2 - 1e-9)
            assert not visible[inside].any() and visible[np.argmin(np.abs(t - t2))] == 1.0
    # while lost, the measured fields repeat the last valid measurement (never NaN)
    p = arrays(sink, TickRecord, "p")
    assert np.all(np.isfinite(p))
    lost = np.nonzero(visible == 0)[0]
    assert np.array_equal(p[lost[0]], p[lost[0] - 1])


def test_divergence_is_an_event_and_ends_the_run():
    sink, result = run(tiny_dict(gamma=5.0e4))
    assert result.status == "failed" and "divergence guard" in result.reason
    last = sink.events[-1]
    assert last.event == "estimate_diverged" and last.detail == result.reason
    # the diverging tick writes no record (here the very first: γ = 5e4 jumps at once)
    assert all(r.t < last.t for r in sink.of(TickRecord)) and result.n_ticks == 1


def test_bump_moves_the_true_camera_and_restarts_learning():
    """The change detector needs 5 s to settle after the freeze and 3 s of baseline."""
    d = tiny_dict(change_detection=True)
    d["duration_s"] = 15.0
    d["camera"]["bump"] = {"t_s": 13.0, "rotation_deg": [0.0, 0.0, 1.0]}
    sink, _ = run(d)
    bumped = [e for e in sink.events if e.event == "camera_bumped"]
    assert len(bumped) == 1 and bumped[0].t == pytest.approx(13.0)
    theta = arrays(sink, GroundTruth, "theta")
    t = arrays(sink, GroundTruth, "t")
    assert np.ptp(theta[t < 13.0 - 1e-9], axis=0).max() == 0.0  # constant before
    assert np.ptp(theta[t >= 13.0 - 1e-9], axis=0).max() == 0.0  # and after
    assert np.linalg.norm(theta[-1] - theta[0]) > 1e-3
    restarts = [e.t for e in sink.events if e.event == "learning_restarted"]
    assert len(restarts) == 1 and 13.0 < restarts[0] < 14.0  # seen within a second


def _emitted_event_kinds() -> set[str]:
    """Every event-kind string literal the package writes: Event(t, "kind", …), an estimator's
    events.append((t, "kind", …)) and FaultLog.update(t, "kind", …) (+ its _cleared)."""
    kinds: set[str] = set()
    for f in (ROOT / "clhbvs").rglob("*.py"):
        for node in ast.walk(ast.parse(Path(f).read_text())):
            if not isinstance(node, ast.Call):
                continue
            name = getattr(node.func, "attr", getattr(node.func, "id", ""))
            args = node.args
            if name == "append" and args and isinstance(args[0], ast.Tuple):
                args = args[0].elts
            if name in ("Event", "append", "update") and len(args) >= 2:
                if isinstance(args[1], ast.Constant) and isinstance(args[1].value, str):
                    kinds.add(args[1].value)
                    if name == "update":
                        kinds.add(args[1].value + "_cleared")
    return kinds


def test_schema_lists_every_event_kind():
    emitted = _emitted_event_kinds()
    assert {"target_lost", "camera_bumped", "scale_recovered", "joint_limit"} <= emitted
    assert emitted == set(EVENT_KINDS)


@pytest.mark.parametrize("through", ["reference", "truth"])
def test_desired_features_are_made_through_the_chosen_camera(through):
    """p_d, z_d and α_d of every tick are the designed tag pose seen through D̂_r (what a lab
    knows) or through the true camera; the reference image is the true camera's either way."""
    from clhbvs.camera import project

    d = tiny_dict()
    d["trajectory"]["desired_through"] = through
    cfg = build_config(d, "x")
    S = build_setup(cfg)
    D = S.lab.D_ref if through == "reference" else S.world.D
    loop = ClosedLoop(cfg, S, MemorySink())
    ref = cfg.trajectory.reference  # the tiny config has one
    for k in (0, 50, 120):
        pose = S.lab.trajectory.sample(k / 30)
        pix, z = project(S.lab.K, D, pose.p + S.lab.P_tag @ pose.R.T)
        des = loop.agent.desired[k]
        assert np.allclose(des.p_d, pix, atol=1e-9) and des.z_d == pytest.approx(z[0], abs=1e-12)
        assert des.alpha_d == pytest.approx(S.lab.z_ref / z[0], rel=1e-12)
    p_ref_true, _ = project(S.lab.K, S.world.D, np.asarray(ref.position_m)[None])
    assert np.allclose(S.lab.p_ref[0], p_ref_true[0])
    assert np.array_equal(S.lab.D_desired, D)


def test_joint_centering_keeps_the_shoulder_off_its_limit():
    """Measured: on the paper's path with kind ml at 2 px the servo's null-space drift takes
    joint 2 into its limit after ≈ 51 s (seed 1); the null-space pull towards mid-range
    (controller.joint_centering_rad_s) keeps it off, the tracking unchanged."""
    d = paper_dict()
    d.update(seed=1, duration_s=56.0)
    d["camera"]["pixel_noise_std_px"] = 2.0
    d["estimator"]["kind"] = "ml"
    # as when it was measured: the reference image exact (one frame at 2 px would offset the
    # tracking by itself) and the path facing the true camera
    d["trajectory"].update(reference_image="exact", orientation_from="truth")
    limits = {}
    for speed in (0.0, 0.3):
        d["controller"]["joint_centering_rad_s"] = speed
        sink, _ = run(d)
        limits[speed] = [e.detail for e in sink.events if e.event == "joint_limit"]
        e_v = arrays(sink, TickRecord, "e_v")
        assert np.median(np.abs(e_v[len(e_v) // 2 :, :2])) < 3.0  # px: tracking either way
    assert limits[0.0] and "joint 2" in limits[0.0][0]
    assert limits[0.3] == []


def test_the_reference_image_is_measured_through_the_camera():
    """trajectory.reference_image: measured — p_ri is the exact projection plus the camera's
    noise (σ per coordinate, its own stream, independent of the run's), and the mean of
    reference_frames frames has σ/√n; exact — the projection itself, an oracle of the lab."""
    from clhbvs.camera import project, tag_facing_camera
    from clhbvs.setup import _reference_image, build_world, lab_intrinsics

    d = tiny_dict()
    d["camera"]["pixel_noise_std_px"] = 0.5
    errs = {1: [], 16: []}
    for seed in range(60):
        for n in errs:
            d.update(seed=seed)
            d["trajectory"].update(reference_image="measured", reference_frames=n)
            cfg = build_config(d, "x")
            w = build_world(cfg)
            R = tag_facing_camera(w.D)
            p = np.array(cfg.trajectory.reference.position_m)
            exact, _ = project(w.K, w.D, p + w.P_tag @ R.T)
            errs[n].append(_reference_image(cfg, w, lab_intrinsics(cfg), p, R) - exact)
    for n, e in errs.items():  # 480 coordinates: the std within ±10 %
        assert np.std(e) == pytest.approx(0.5 / np.sqrt(n), rel=0.1), n
        assert abs(np.mean(e)) < 4 * 0.5 / np.sqrt(n * 480)
    d["trajectory"]["reference_image"] = "exact"
    S = build_setup(build_config(d, "x"))
    assert "trajectory.reference_image" in S.lab.oracles


def test_the_path_faces_the_camera_the_lab_knows():
    """trajectory.orientation_from: reference — the nominal tag orientation faces D̂_r; truth
    faces the true camera and is recorded as an oracle."""
    from clhbvs.camera import tag_facing_camera

    d = tiny_dict()
    d["estimator"]["d34"] = "reference"
    S = build_setup(build_config(d, "x"))
    assert np.array_equal(S.lab.trajectory.R0, tag_facing_camera(S.lab.D_ref)) and not S.lab.oracles
    d["trajectory"]["orientation_from"] = "truth"
    S = build_setup(build_config(d, "x"))
    assert np.array_equal(S.lab.trajectory.R0, tag_facing_camera(S.world.D))
    assert S.lab.oracles == ("trajectory.orientation_from",)
