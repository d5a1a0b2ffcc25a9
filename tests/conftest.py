from __future__ import annotations

import os
import platform
from pathlib import Path

# OpenBLAS picks its kernels by CPU (Haswell's AVX2, SkylakeX's AVX-512) and their sums differ
# in the last bits, which a nonlinear fit carries to 1e-7; the committed results tables were
# computed with Haswell's, so the tests use them on every x86 CPU that has AVX2 (set before NumPy
# loads; the subprocesses inherit it). `make results` does the same.
_CPUINFO = Path("/proc/cpuinfo")
if platform.machine() == "x86_64" and "avx2" in (
    _CPUINFO.read_text(errors="replace") if _CPUINFO.exists() else ""
):
    os.environ.setdefault("OPENBLAS_CORETYPE", "Haswell")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
import yaml  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "configs" / "paper.yaml"


def paper_dict() -> dict:
    return yaml.safe_load(PAPER.read_text())


def tiny_dict(**estimator) -> dict:
    """A short run (6 s) with a learning window of 4 s: enough to see learning, fast in CI."""
    d = paper_dict()
    d["name"] = "tiny"
    d["duration_s"] = 6.0
    d["camera"]["pixel_noise_std_px"] = 0.0
    d["estimator"].update({"t_e_s": 4.0, "tau_d_s": 4.0, "d34": "truth", **estimator})
    d["trajectory"]["waypoints"] = [
        {"t_s": 0.0, "position_m": [0.35, -0.15, 0.50]},
        {"t_s": 6.0, "position_m": [0.33, -0.10, 0.53], "rotation_deg": [0.0, 4.0, 4.0]},
    ]
    d["trajectory"]["excitation"] = {
        "until_s": 4.0,
        "position_amplitude_m": [0.08, 0.10, 0.08],
        "rotation_amplitude_deg": [5.0, 5.0, 5.0],
        "frequency_hz": [0.5, 0.7, 0.6],
    }
    return d


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture
def tiny_config_file(tmp_path: Path) -> Path:
    p = tmp_path / "tiny.yaml"
    p.write_text(yaml.safe_dump(tiny_dict()))
    return p


def estimator(kind="composite", theta0=None, d34=1.0, dt=1 / 30, **fields):
    """An estimator of ``kind`` with its options of the paper's gains (γ 0.4, κ 15, ϱ 3) and
    T_e = τ_d = 25 s unless ``fields`` say otherwise (options the kind lacks are left out)."""
    from clhbvs.estimators import ESTIMATORS, make_estimator, options_of

    base = {"kind": kind, "gamma": 0.4, "kappa": 15.0, "rho": 3.0, "t_e_s": 25.0, "tau_d_s": 25.0}
    opts = {**base, "theta0": [0.0] * 11, **fields}
    cfg = ESTIMATORS[kind].options(**{k: v for k, v in opts.items() if k in options_of(kind)})
    th0 = np.zeros(11) if theta0 is None else np.asarray(theta0, float)
    return make_estimator(cfg, th0, d34, dt)


def learning_data(Phi, y, Y1q=None, Y2e=None, pixels=None, points=None, K=None):
    """The data items of one measured tick: Q_e's regressor (Y1 q̇, Y2 K_p e_v default 0) and,
    given the corners' pixels, base points and K̂, the tag's corners."""
    from clhbvs.estimators import Data, QeRegressor, TagCorners

    zero = np.zeros(11)
    items = {
        QeRegressor: QeRegressor(Phi, y, zero if Y1q is None else Y1q, zero if Y2e is None else Y2e)
    }
    if pixels is not None:
        from clhbvs.estimators.bundle import JointFrame

        items[TagCorners] = TagCorners(pixels, points, K)
        # kind bundle's joint frame (it stores it until bundle_start_s, 5 s, later than these)
        items[JointFrame] = JointFrame(np.zeros(7), np.zeros(7), np.eye(4), np.zeros((4, 3)))
    return Data(items)


def setup_of(cfg):
    from clhbvs.setup import build_setup

    return build_setup(cfg)


def simulate(cfg, sink=None):
    """run_experiment of ``cfg`` (its set-up built here) into ``sink`` (a MemorySink by
    default); returns (result, sink)."""
    from clhbvs.experiment import run_experiment
    from clhbvs.recording.sink import MemorySink

    sink = MemorySink() if sink is None else sink
    return run_experiment(cfg, sink, setup_of(cfg)), sink


@pytest.fixture(autouse=True, scope="session")
def _calibration_cache(tmp_path_factory):
    """Procedure calibrations go to a session folder, not the working tree."""
    import os

    os.environ["CLHBVS_CACHE"] = str(tmp_path_factory.mktemp("cache"))


@pytest.fixture(autouse=True, scope="session")
def _sigint_not_ignored():
    """A suite started as a background job of a non-interactive shell (`make test &`, nohup)
    inherits SIGINT ignored, and so would every process a test starts: the tests that stop a
    viewer or a run with SIGINT (as Ctrl-C does) would wait for it forever. Give the suite
    Python's own handler, so that its children start with the default."""
    import signal

    if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    yield


@pytest.fixture(autouse=True)
def _nothing_started_outlives_its_test(monkeypatch):
    """Every process a test starts with subprocess.Popen (run, communicate and check_output go
    through it) is killed when the test ends — with its process group when it has one of its
    own — so a test that fails or times out waiting for one leaves nothing behind."""
    import os
    import signal
    import subprocess

    started: list[tuple[subprocess.Popen, bool]] = []
    init = subprocess.Popen.__init__

    def recording_init(self, *args, **kwargs):
        init(self, *args, **kwargs)
        own_group = bool(kwargs.get("start_new_session")) or kwargs.get("process_group") == 0
        started.append((self, own_group))

    monkeypatch.setattr(subprocess.Popen, "__init__", recording_init)
    yield
    for proc, own_group in started:
        try:
            if own_group:  # its group, even once the leader is gone
                os.killpg(proc.pid, signal.SIGKILL)
            elif proc.poll() is None:
                proc.kill()
        except (ProcessLookupError, PermissionError):
            pass
        proc.poll()
