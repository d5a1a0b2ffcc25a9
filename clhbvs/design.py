"""Excitation design: the learning-window motion that minimises the predicted Cramér–Rao bound.

The designer knows what a lab knows (``lab.Lab``): the calibrated D̂_r and K̂, the nominal robot
and tag, the planned path; its closed-loop check simulates the world as the lab believes it
(the camera at D̂_r with K̂, ``setup.believed_setup``), never the simulator's truth.
It chooses the amplitudes and frequencies of the excitation sinusoids on [0, T_e] (the
trajectory's form, ``trajectory.excitation``) to minimise the bound on θ predicted through D̂_r
at 1 px for the chosen data (the paper's: Q_e in the window, d34 given; or kind ml's), subject to

- visibility: every corner inside the image by ``margin_px`` and the tag facing the camera;
- trackability by the 30-Hz servo: peak tag speed ≤ ``max_speed_m_s``, rate ≤ ``max_rate_deg_s``;
- the robot: an IK solution every 0.1 s of the whole run at least ``joint_margin_rad`` inside
  the joint limits, and joint velocity / acceleration from those solutions ≤
  ``joint_limit_fraction`` of libfranka's limits.

All three are checked inside a seeded differential evolution (scipy) — the robot's (IK at 5 Hz
over the window) only for a candidate better than every one before —, and the robot's again on
the result at 10 Hz over the whole run; were it to fail, the amplitudes shrink until it passes.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from clhbvs._pybullet import pb
from clhbvs.bound_metrics import BoundInputs
from clhbvs.camera import project
from clhbvs.cameras import faces_camera, in_image
from clhbvs.config import ExperimentConfig
from clhbvs.config_io import build_config
from clhbvs.estimators import ESTIMATORS
from clhbvs.experiment import RunResult, run_experiment
from clhbvs.franka import MAX_ACC, MAX_VEL
from clhbvs.information import PAPER_DATA, DataModel, theta_crlb_rel
from clhbvs.lab import Lab
from clhbvs.nuisance import pose_bound, pose_frames, sensor_rows, theta_d34_bound
from clhbvs.options import ConfigError
from clhbvs.recording.records import Event
from clhbvs.recording.sink import MemorySink
from clhbvs.robot import REACH_TOL, Panda, solve_ik
from clhbvs.setup import believed_config, believed_setup
from clhbvs.trajectory import Excitation, ExcitationConfig, TagTrajectory, excitation_of

SAMPLE_HZ = 10.0  # the design's sampling of the window (the camera's 30 Hz: F × 3)
DESIGN_LEAVES_OUT = ("joints", "links")  # of the nuisance bound: they need the arm's path
# bounds of the search: amplitudes (m, m, m, deg, deg, deg) and frequencies (Hz)
BOUNDS = [(0.0, 0.25)] * 3 + [(0.0, 30.0)] * 3 + [(0.05, 0.35)] * 3


@dataclass(frozen=True)
class Limits:
    margin_px: float = 30.0
    # assumed: the paper's excitation peaks at ≈ 0.2 m/s and 8 °/s and is tracked to millimetres
    max_speed_m_s: float = 0.25
    max_rate_deg_s: float = 30.0
    joint_limit_fraction: float = 0.5  # of libfranka's q̇_max, q̈_max
    # measured: designs whose IK path came within 0.05 rad of a joint limit drove the servo's
    # joint 4 (the elbow) into its limit at 0.5–2 px of noise (configs/sweeps/information.yaml)
    joint_margin_rad: float = 0.3
    # measured: the servo's elbow (joint 4) opens up to 0.2 rad further than the IK path at
    # 0 px and reaches full extension (a singular J_p) at 2 px on a design whose IK path kept it
    # 1.0 rad inside its extended limit; the paper's path keeps 1.6 rad and passes at 2 px
    elbow_margin_rad: float = 1.3
    # the closed loop (the config's controller and estimator, ideal camera) must follow the
    # window plus 5 s at each of these pixel noise levels without a joint limit or a lost tag:
    # the servo's joint path is not the IK path
    check_noise_px: tuple[float, ...] = (0.0, 1.0, 2.0)
    check_seeds: tuple[int, ...] = (0, 1, 2)  # noise seeds of each noisy check


@dataclass(frozen=True)
class Design:
    excitation: ExcitationConfig
    # predicted √tr(CRLB)/‖θ‖ at 1 px over ``span`` of each distinct data model of the
    # registered kinds (label → (the config's own excitation, the designed one))
    crlb: dict[str, tuple[float, float]]
    shrink: float  # the factor the amplitudes were scaled by to pass the robot check
    span: str = "data"  # the bound of the kind's data ("data") or of the learning window's
    # with a design for the nuisance bound: its (θ rel, d34 std m), (own, designed), at the
    # config's pixel noise
    nuisance: tuple[tuple[float, float], tuple[float, float]] | None = None


def kind_data(cfg: ExperimentConfig, kind: str) -> DataModel:
    """The data model of estimator ``kind``: the configured options' if it is the config's
    kind, else its defaults'."""
    if cfg.estimator.kind == kind:
        return cfg.estimator.data_model()
    return ESTIMATORS[kind].options.model_construct(kind=kind).data_model()


def kinds_by_data(cfg: ExperimentConfig) -> dict[str, DataModel]:
    """One registered kind per distinct data model (label → data)."""
    out: dict[str, DataModel] = {}
    for kind, entry in ESTIMATORS.items():
        data = kind_data(cfg, kind)
        if data not in out.values():
            out[entry.label] = data
    return out


def _excitation(x: np.ndarray, until_s: float) -> Excitation:
    return Excitation(0.0, until_s, x[0:3], np.deg2rad(x[3:6]), x[6:9])


def _trajectory(lab: Lab, excs: list[Excitation]) -> TagTrajectory:
    tr = lab.trajectory
    return TagTrajectory(tr.times, tr.positions, tr.rotvecs, tr.R0, excs)


def _window_samples(traj: TagTrajectory, t_e: float):
    return traj.sample_many(np.arange(0.0, t_e, 1.0 / SAMPLE_HZ))


def _data_samples(traj: TagTrajectory, data: DataModel, span: str, t_e: float, duration_s: float):
    """The desired poses whose pixels the bound counts: the learning window's (``span``
    "window", or data that stop at the window), or the whole run's for a kind that learns from
    every measured tick (``span`` "data", data.window "all")."""
    whole = span == "data" and data.window == "all"
    return _window_samples(traj, duration_s if whole else t_e)


def predicted_crlb(lab: Lab, samples, data: DataModel, fps: float) -> float:
    """√tr(CRLB)/‖θ‖ at 1 px of the desired poses ``samples``, through D̂_r (what a user
    knows)."""
    n = 1 if data.points == "qe" else 4
    pts = np.concatenate([s.p + lab.P_tag[:n] @ s.R.T for s in samples])
    return theta_crlb_rel(lab.K, lab.D_ref, pts, 1.0, data) / np.sqrt(fps / SAMPLE_HZ)


def predicted_nuisance_bound(
    lab: Lab, samples, fps: float, bound: BoundInputs, sigma_px: float
) -> tuple[float, float]:
    """(√tr C_θ/‖θ‖, std of d34 (m)) of the Bayesian nuisance bound (nuisance.py) of the four
    corners at the desired poses ``samples`` (SAMPLE_HZ apart) at ``sigma_px``, through D̂_r and
    K̂, with the unknowns and priors of ``bound`` but the joints and links (they need the arm's
    path, i.e. IK, per candidate)."""
    p, R = np.array([s.p for s in samples]), np.array([s.R for s in samples])
    v, w = np.array([s.v for s in samples]), np.array([s.w for s in samples])
    times = np.arange(len(samples)) / SAMPLE_HZ
    fr = pose_frames(p, R, v, w, lab.P_tag, lab.T_hand_tag, times)
    pix = project(lab.K, lab.D_ref, fr.corners.reshape(-1, 3))[0].reshape(len(p), -1, 2)
    fr = replace(fr, rows=sensor_rows(pix[..., 1], bound.height_px))
    unknown = tuple(n for n in bound.nuisances if n not in DESIGN_LEAVES_OUT)
    sigma = sigma_px / np.sqrt(fps / SAMPLE_HZ)  # the camera's frames, not the design's samples
    C = pose_bound(lab.K, lab.D_ref, fr, sigma, unknown, bound.prior_std, lab.intrinsics.dist)
    return theta_d34_bound(C, lab.D_ref)


def feasible(lab: Lab, samples, lim: Limits) -> bool:
    """Visible through D̂_r with the margin, and within the tracking speed limits."""
    w, h, m = lab.width, lab.height, lim.margin_px
    for s in samples:
        if np.linalg.norm(s.v) > lim.max_speed_m_s:
            return False
        if np.rad2deg(np.linalg.norm(s.w)) > lim.max_rate_deg_s:
            return False
        pix, z = project(lab.K, lab.D_ref, s.p + lab.P_tag @ s.R.T)
        inside = np.all((pix > m) & (pix < [w - m, h - m]))
        if not (inside and in_image(pix, z, w, h) and faces_camera(lab.D_ref, s.p, s.R)):
            return False
    return True


def robot_feasible(
    robot: Panda, cfg: ExperimentConfig, traj: TagTrajectory, lim: Limits, until_s: float, hz: float
) -> str:
    """'' if the Panda follows the desired run on [0, until_s] (IK every 1/hz s, continued from
    robot.q0) within its limits, else why not."""
    q = np.array(cfg.robot.q0, float)
    dt, qs = 1.0 / hz, []
    times = np.arange(0.0, until_s + 1e-9, dt)
    for t, s in zip(times, traj.sample_many(times)):
        q, err = solve_ik(robot, s.p, s.R, q)
        if err > REACH_TOL:
            return f"out of reach at t = {t:.1f} s (IK error {err:.3g})"
        m = lim.joint_margin_rad
        near = (q[:7] < robot.q_lower + m) | (q[:7] > robot.q_upper - m)
        if near.any():
            return (
                f"joint {int(np.argmax(near)) + 1} within {m:g} rad of its limit at t = {t:.1f} s"
            )
        if q[3] > robot.q_upper[3] - lim.elbow_margin_rad:
            return (
                f"the elbow (joint 4) within {lim.elbow_margin_rad:g} rad of full extension at "
                f"t = {t:.1f} s"
            )
        qs.append(q[:7].copy())
    qd = np.diff(qs, axis=0) / dt
    qdd = np.diff(qd, axis=0) / dt
    f = lim.joint_limit_fraction
    if np.any(np.abs(qd) > f * np.array(MAX_VEL)):
        return f"joint velocity above {f:g} × libfranka's limit"
    if np.any(np.abs(qdd) > f * np.array(MAX_ACC)):
        return f"joint acceleration above {f:g} × libfranka's limit"
    return ""


def check_runs(cfg: ExperimentConfig, lab: Lab, exc: ExcitationConfig, lim: Limits):
    """The closed-loop check's runs: (where, result, sink) of the loop following the designed
    window (and 5 s more) at each of ``lim.check_noise_px`` (seeds ``lim.check_seeds``), in
    the world the lab believes in (setup.believed_setup), ideal camera; ``cfg`` is read only as
    the lab believes it (setup.believed_config). A ConfigError of a run is its result."""
    cfg = believed_config(cfg, lab)
    checks = [(n, s) for n in lim.check_noise_px for s in (lim.check_seeds if n else (0,))]
    for noise, seed in checks:
        data = cfg.model_dump(mode="json")
        data["seed"] = seed
        data["duration_s"] = min(cfg.duration_s, cfg.estimator.t_e_s + 5.0)
        data["trajectory"]["excitation"] = exc.model_dump(mode="json")
        data["camera"].update(model="ideal", pixel_noise_std_px=noise)
        sink = MemorySink()
        res: RunResult | ConfigError
        try:
            check = build_config(data, "the design's closed-loop check")
            res = run_experiment(check, sink, believed_setup(check, lab))
        except ConfigError as exc_:
            res = exc_
        yield f"at {noise:g} px, seed {seed}", res, sink


def closed_loop_problem(cfg: ExperimentConfig, lab: Lab, exc: ExcitationConfig, lim: Limits) -> str:
    """'' if the simulated closed loop follows the designed window (and 5 s more) at every
    ``lim.check_noise_px`` without touching a joint limit or losing the tag, else why not."""
    for where, res, sink in check_runs(cfg, lab, exc, lim):
        if isinstance(res, ConfigError):
            return f"{where}: {res}"
        bad = [
            e
            for e in sink.of(Event)
            if e.event in ("joint_limit", "target_lost", "estimate_diverged")
        ]
        if bad:
            return f"{where}: {bad[0].event} at t = {bad[0].t:.1f} s ({bad[0].detail})"
        if res.status != "completed":
            return f"{where}: {res.reason}"
    return ""


def design_excitation(
    cfg: ExperimentConfig,
    lab: Lab,
    data: DataModel = PAPER_DATA,
    lim: Limits = Limits(),
    iterations: int = 30,
    seed: int = 0,
    progress=None,
    span: str = "data",
    nuisance: BoundInputs | None = None,
) -> Design:
    """The excitation on [0, T_e] that minimises the predicted bound of ``data`` within
    ``lim``, from the lab's knowledge: the bound of the data the kind learns from (``span``
    "data": the whole run for kind ml), or of the learning window's only ("window"); with
    ``nuisance`` (bound_metrics.bound_inputs of the lab) the Bayesian nuisance bound's θ × d34
    (predicted_nuisance_bound, at the config's pixel noise) instead of the known-nuisance
    bound of θ. ``progress(generation, iterations, best)`` after each generation (best: the
    predicted CRLB at 1 px, or θ's × d34's nuisance bound), and ``progress(-1, iterations,
    why)`` each time the result is shrunk."""
    cfg = believed_config(cfg, lab)  # what the config says of the world: the lab's belief
    t_e, fps = cfg.estimator.t_e_s, cfg.camera.fps
    best = [np.inf]
    sigma = cfg.camera.pixel_noise_std_px or 1.0

    def objective(samples) -> float:
        if nuisance is None:
            return float(np.log(predicted_crlb(lab, samples, data, fps)))
        return float(np.log(np.prod(predicted_nuisance_bound(lab, samples, fps, nuisance, sigma))))

    own = _data_samples(
        _trajectory(lab, lab.trajectory.excitations), data, span, t_e, cfg.duration_s
    )
    if not np.isfinite(objective(own)):  # a window too short for any bound: nothing to design
        raise ConfigError(
            f"estimator.t_e_s: {t_e:g} s leaves the design {len(own)} pose(s) at {SAMPLE_HZ:g} "
            "Hz, too few for a finite bound of any excitation; make the learning window longer"
        )

    def cost(x: np.ndarray) -> float:
        """log CRLB; 1e3 where infeasible. The robot is checked (IK over the window at 5 Hz)
        only for a candidate better than every one so far: the minimum is always checked."""
        traj = _trajectory(lab, [_excitation(x, t_e)])
        if not feasible(lab, _window_samples(traj, t_e), lim):
            return 1e3
        c = objective(_data_samples(traj, data, span, t_e, cfg.duration_s))
        if c < best[0]:
            if robot_feasible(robot, cfg, traj, lim, t_e, 5.0):
                return 1e3
            best[0] = c
        return c

    client = pb.connect(pb.DIRECT)
    robot = Panda(client, 1.0 / cfg.physics_hz, lab.T_hand_tag)
    try:
        x0 = _search(cost, iterations, seed, progress)
        design = _shrink_until_checked(
            cfg, lab, data, lim, x0, robot, progress, iterations, span, objective
        )
    finally:
        pb.disconnect(client)
    if nuisance is None:
        return design

    def nuisance_bound(excs) -> tuple[float, float]:
        samples = _data_samples(_trajectory(lab, excs), data, span, t_e, cfg.duration_s)
        return predicted_nuisance_bound(lab, samples, fps, nuisance, sigma)

    designed = [excitation_of(design.excitation)]
    pair = (nuisance_bound(lab.trajectory.excitations), nuisance_bound(designed))
    return replace(design, nuisance=pair)


def _search(cost, iterations: int, seed: int, progress) -> np.ndarray:
    """Seeded differential evolution of the amplitudes and frequencies (BOUNDS)."""
    from scipy.optimize import differential_evolution

    generation = [0]

    def report(intermediate_result) -> None:
        generation[0] += 1
        if progress is not None:
            progress(generation[0], iterations, float(np.exp(intermediate_result.fun)))

    res = differential_evolution(
        cost, BOUNDS, seed=seed, maxiter=iterations, popsize=10, polish=False, tol=1e-4,
        callback=report,
    )  # fmt: skip
    return np.array(res.x)


def _as_config(x: np.ndarray, t_e: float) -> ExcitationConfig:
    return ExcitationConfig(
        from_s=0.0,
        until_s=t_e,
        position_amplitude_m=x[0:3].tolist(),
        rotation_amplitude_deg=x[3:6].tolist(),
        frequency_hz=x[6:9].tolist(),
    )


def _shrink_until_checked(
    cfg, lab: Lab, data, lim, x0, robot, progress, iterations, span: str, objective
) -> Design:
    """The search's result, its amplitudes shrunk by 0.85 until it passes the robot check over
    the whole run and the closed-loop check; refused if that leaves it no better than the
    config's own excitation by ``objective`` (the search's, of the data's samples)."""
    t_e, fps = cfg.estimator.t_e_s, cfg.camera.fps
    shrink, last = 1.0, "none"
    while True:
        x = x0 * _amp(shrink)
        x = np.r_[np.round(x[:3], 4), np.round(x[3:6], 2), np.round(x[6:], 4)]  # as the config
        exc = _as_config(x, t_e)
        traj = _trajectory(lab, [_excitation(x, t_e)])
        why = robot_feasible(robot, cfg, traj, lim, cfg.duration_s, 10)
        why = why or closed_loop_problem(cfg, lab, exc, lim)
        if not why:
            break
        if progress is not None:
            progress(-1, iterations, why)
        last = why
        shrink *= 0.85
        if shrink < 0.2:
            raise ValueError(f"no excitation the robot follows within its limits (last: {why})")

    def bound(excs, d: DataModel) -> float:
        samples = _data_samples(_trajectory(lab, excs), d, span, t_e, cfg.duration_s)
        return float(predicted_crlb(lab, samples, d, fps))

    own, designed = lab.trajectory.excitations, [_excitation(x, t_e)]

    def score(excs) -> float:
        return objective(_data_samples(_trajectory(lab, excs), data, span, t_e, cfg.duration_s))

    if score(designed) >= score(own):
        raise ValueError(
            f"the design passes its checks only shrunk × {shrink:.3g}, where its bound "
            f"({100 * bound(designed, data):.3g} % at 1 px) is no better than the config's "
            f"own excitation's (last check that failed: {last})"
        )
    crlb = {label: (bound(own, d), bound(designed, d)) for label, d in kinds_by_data(cfg).items()}
    return Design(exc, crlb, shrink, span)


def _amp(shrink: float) -> np.ndarray:
    """Scale the amplitudes, keep the frequencies."""
    return np.r_[np.full(6, shrink), np.ones(3)]


def designed_config(
    cfg: ExperimentConfig, source: str, kind: str, d: Design, lim: Limits
) -> tuple[ExperimentConfig, str]:
    """``cfg`` with the designed excitation, and its YAML text headed by what the design did
    (``source``: where ``cfg`` came from)."""
    from clhbvs.config import config_to_yaml

    # one comment line whatever the path holds (a newline, a tab): those written escaped
    source = "".join(c if c.isprintable() else repr(c)[1:-1] for c in source)

    tr = cfg.trajectory.model_copy(update={"excitation": d.excitation})
    designed = cfg.model_copy(update={"trajectory": tr})
    bounds = "; ".join(f"{k} {100 * a:.3g} % → {100 * b:.3g} %" for k, (a, b) in d.crlb.items())
    if d.nuisance is not None:
        (t0, z0), (t1, z1) = d.nuisance
        noise = cfg.camera.pixel_noise_std_px or 1.0
        bounds += (
            f"\n# minimised: the Bayesian nuisance bound (K, lens, clock, readout, the tag's "
            f"mount and size unknown; the joints and links left out) at {noise:g} px: "
            f"θ {100 * t0:.3g} % → {100 * t1:.3g} %, d34 {1e3 * z0:.3g} → {1e3 * z1:.3g} mm"
        )
    over = "each kind's data (kind ml: the whole run)" if d.span == "data" else "[0, T_e]"
    header = (
        f"# {source} with the learning-window excitation designed by `clhbvs design` "
        f"(--data {kind} --span {d.span}{' --bound nuisance' if d.nuisance else ''}):\n"
        f"# predicted √tr(CRLB)/‖θ‖ at 1 px through D̂_r, over {over}: {bounds}\n"
        f"# within: {lim.margin_px:g} px of the image border, {lim.max_speed_m_s:g} m/s, "
        f"{lim.max_rate_deg_s:g} °/s, {lim.joint_margin_rad:g} rad inside the joint limits and "
        f"the elbow {lim.elbow_margin_rad:g} rad short of full extension (IK), "
        f"{lim.joint_limit_fraction:g} × libfranka's q̇/q̈ limits; the closed loop at "
        f"{', '.join(f'{n:g}' for n in lim.check_noise_px)} px without a joint limit or a lost "
        f"tag (amplitudes × {d.shrink:.3g})\n"
    )
    return designed, header + config_to_yaml(designed)
