"""Camera latency and image timestamps."""

import numpy as np
import pytest
from conftest import paper_dict, simulate, tiny_dict

from clhbvs.camera import project
from clhbvs.config_io import build_config
from clhbvs.metrics import theta_rel_error
from clhbvs.recording.records import GroundTruth, TickRecord
from clhbvs.recording.sink import MemorySink
from clhbvs.setup import build_setup

pytestmark = pytest.mark.system  # end to end: closed-loop runs, subprocesses, sweeps, figures


def run(d):
    cfg = build_config(d, "x")
    sink = MemorySink()
    assert simulate(cfg, sink)[0].status == "completed"
    return cfg, sink


def test_the_image_is_the_one_exposed_latency_ago():
    """latency 2/30 s (66 physics steps): the true pixel of Q_e at tick k is Q_e's position at
    tick k − 2 projected (at rest before the start); the tick logs that exposure time; the
    true depth stays the tick's."""
    d = tiny_dict()
    d["duration_s"] = 2.0
    d["camera"]["latency_s"] = 2 / 30
    cfg, sink = run(d)
    S = build_setup(cfg)
    ticks, truth = sink.of(TickRecord), sink.of(GroundTruth)
    x = np.array([g.x_base for g in truth])
    p_true = np.array([g.p_true for g in truth])[:, :2]
    exposed = np.r_[x[:1], x[:1], x[:-2]]  # the position at tick k − 2
    expect, _ = project(S.lab.K, S.world.D, exposed)
    assert np.allclose(p_true, expect, atol=1e-9)
    _, z_now = project(S.lab.K, S.world.D, x)  # the depth is the tick's own, for ẑ and z_d
    assert np.allclose([g.z for g in truth], z_now, atol=1e-12)
    assert np.abs(np.diff(x, axis=0)).max() > 1e-4  # it moved: the test can tell
    t = np.array([r.t for r in ticks])
    assert np.allclose([r.t_exposure for r in ticks], t - 66 / 990, atol=1e-12)


@pytest.mark.parametrize("timestamps", [True, False])
def test_timestamps_keep_the_estimator_consistent(timestamps):
    """Noise-free paper run, 50 ms latency: pairing each image with the joint state at its
    exposure keeps θ̂ → θ (measured 7e-8 at 40 s); pairing it with the joint state of the tick
    (50 ms later) makes Φᵀθ = y false while Q_e moves, and θ̂ converges elsewhere (140 %)."""
    d = paper_dict()
    d["duration_s"] = 40.0
    d["camera"].update(pixel_noise_std_px=0.0, latency_s=0.05, timestamps=timestamps)
    d["estimator"]["d34"] = "truth"
    d["trajectory"]["desired_through"] = "truth"
    _, sink = run(d)
    th = np.array([r.theta_hat for r in sink.of(TickRecord)])
    rel = theta_rel_error(th, np.array([g.theta for g in sink.of(GroundTruth)]))
    if timestamps:
        assert rel[-1] < 1e-6
    else:
        assert rel[-1] > 0.3


def test_a_blurred_rendered_run_completes_and_tracks():
    """Rendered camera, 8 ms exposure centred 10 ms before the tick: frames are averages of
    the moving tag, detected every tick, and the tracking error stays at a fraction of a px."""
    d = tiny_dict()
    d["duration_s"] = 2.0
    d["camera"].update(model="rendered", latency_s=0.01, sensor={"exposure_s": 0.008})
    _, sink = run(d)
    ticks = sink.of(TickRecord)
    assert all(r.target_visible == 1.0 for r in ticks)
    p = np.array([r.p for r in ticks])[:, :2]
    p_true = np.array([g.p_true for g in sink.of(GroundTruth)])[:, :2]
    assert np.sqrt(np.mean(np.sum((p - p_true) ** 2, axis=1))) < 0.2
