"""The paper's figures (Fig. 3, Fig. 4 a–h, Fig. 5) and two more panels, from a run's log."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes

from clhbvs.report.rundata import RunData

STYLE = {
    "font.size": 9,
    "axes.titlesize": 9,
    "axes.labelsize": 9,
    "legend.fontsize": 7.5,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "lines.linewidth": 1.0,
    "figure.dpi": 100,
    "savefig.dpi": 150,
    "savefig.bbox": "tight",
}
SUBTASK_COLORS = ("tab:red", "tab:blue", "black", "tab:green", "tab:purple")


def subtask_bounds(run: RunData) -> list[float]:
    """Interior waypoint times (the paper's sub-task boundaries, 30 s and 60 s)."""
    ts = [w.t_s for w in run.config.trajectory.waypoints]
    return [t for t in ts[1:-1] if t < run.t[-1]]


def mark_subtasks(ax: Axes, run: RunData) -> None:
    for tb in subtask_bounds(run):
        ax.axvline(tb, color="0.45", ls=":", lw=0.8, zorder=0)
    ax.set_xlim(run.t[0], run.t[-1])
    ax.set_xlabel("t (s)")


# ---- Fig. 4 panels ---------------------------------------------------------------------------


def panel_pixels(ax: Axes, run: RunData) -> None:
    t, p, pd = run.t, run.tick["p"], run.tick["p_d"]
    ax.plot(t, p[:, 0], color="tab:blue", label="$u$")
    ax.plot(t, pd[:, 0], color="tab:blue", ls="--", label="$u_d$")
    ax.plot(t, p[:, 1], color="tab:red", label="$v$")
    ax.plot(t, pd[:, 1], color="tab:red", ls="--", label="$v_d$")
    ax.set_ylabel("pixel (px)")
    ax.set_title("(a) pixel tracking of $Q_e$")
    ax.legend(ncol=4, loc="best")


def panel_pixel_errors(ax: Axes, run: RunData) -> None:
    ev = run.tick["e_v"]
    ax.plot(run.t, ev[:, 0], label="$e_{v1}$")
    ax.plot(run.t, ev[:, 1], label="$e_{v2}$")
    ax.set_ylabel("error (px)")
    ax.set_title("(b) pixel errors")
    _zoom(ax, run, ev[:, 0], ev[:, 1])
    ax.legend(ncol=2)


def panel_ev3(ax: Axes, run: RunData) -> None:
    ax.plot(run.t, np.abs(run.tick["e_v"][:, 2]), color="tab:green")
    ax.set_ylabel(r"$|e_{v3}|$")
    ax.set_title(r"(c) depth-ratio error $|e_{v3}| = |\ln(z/z_d)|$")


def panel_ew(ax: Axes, run: RunData) -> None:
    ax.plot(run.t, np.linalg.norm(run.tick["e_w"], axis=1), color="tab:purple")
    ax.set_ylabel(r"$\|e_\omega\|$ (rad)")
    ax.set_title(r"(d) rotation error $\|e_\omega\|$")


def _theta_panel(ax: Axes, run: RunData, idx: range, title: str) -> None:
    err = run.tick["theta_hat"] - run.truth["theta"]
    for i in idx:
        ax.plot(run.t, err[:, i], label=rf"$\tilde\theta_{{{i + 1}}}$")
    ax.set_ylabel(r"$\tilde\theta_i = \hat\theta_i - \theta_i$")
    ax.set_title(title)
    ax.legend(ncol=3)


def panel_theta_a(ax: Axes, run: RunData) -> None:
    _theta_panel(ax, run, range(6), r"(e) parameter errors $\tilde\theta_1 \ldots \tilde\theta_6$")


def panel_theta_b(ax: Axes, run: RunData) -> None:
    _theta_panel(
        ax, run, range(6, 11), r"(f) parameter errors $\tilde\theta_7 \ldots \tilde\theta_{11}$"
    )


def panel_depths(ax: Axes, run: RunData) -> None:
    ax.plot(run.t, run.tick["z_hat"], label=r"$\hat z$")
    ax.plot(run.t, run.truth["z"], label="$z$")
    ax.plot(run.t, run.tick["z_d"], ls="--", color="k", label="$z_d$")
    ax.set_ylabel("depth (m)")
    ax.set_title(r"(g) estimated, current and desired depth of $Q_e$")
    ax.legend(ncol=3)


def panel_torques(ax: Axes, run: RunData) -> None:
    tau = run.tick["tau"]
    for i in range(tau.shape[1]):
        ax.plot(run.t, tau[:, i], label=rf"$\tau_{i + 1}$")
    ax.set_ylabel(r"$\tau$ (N$\cdot$m)")
    ax.set_title(r"(h) joint torques $\tau \in \mathbb{R}^7$")
    ax.legend(ncol=4)


def _zoom(ax: Axes, run: RunData, *series: np.ndarray) -> None:
    """Limit the y range to 5× the largest steady value (t ≥ the first sub-task boundary), so
    that a large initial transient does not flatten the steady error. series: (T,) each."""
    steady_from = (subtask_bounds(run) or [run.t[-1] / 3])[0]
    values = np.concatenate(series)
    steady = np.concatenate([s[run.t >= steady_from] for s in series])
    if steady.size:
        m = max(np.abs(steady).max(), 1e-9) * 5
        lo, hi = np.clip([values.min(), values.max()], -m, m)
        ax.set_ylim(lo - 0.05 * (hi - lo), hi + 0.05 * (hi - lo))


FIG4_PANELS: list[tuple[str, Callable[[Axes, RunData], None]]] = [
    ("fig4a_pixels", panel_pixels),
    ("fig4b_pixel_errors", panel_pixel_errors),
    ("fig4c_ev3", panel_ev3),
    ("fig4d_rotation_error", panel_ew),
    ("fig4e_theta_1_6", panel_theta_a),
    ("fig4f_theta_7_11", panel_theta_b),
    ("fig4g_depths", panel_depths),
    ("fig4h_torques", panel_torques),
]


# ---- other figures ---------------------------------------------------------------------------


def fig3_path(run: RunData) -> plt.Figure:
    fig = plt.figure(figsize=(5.5, 4.6))
    ax = fig.add_subplot(projection="3d")
    x, xd, t = run.truth["x_base"], run.truth["x_d_base"], run.t
    bounds = [w.t_s for w in run.config.trajectory.waypoints]
    edges = [0.0] + [b for b in bounds[1:-1]] + [t[-1] + 1]
    for k in range(len(edges) - 1):
        m = (t >= edges[k]) & (t <= edges[k + 1])
        c = SUBTASK_COLORS[k % len(SUBTASK_COLORS)]
        ax.plot(*xd[m].T, color=c, ls="--", lw=1.2, label=f"desired, sub-task {k + 1}")
        ax.plot(*x[m].T, color=c, lw=0.8, alpha=0.6)
    ax.plot([], [], color="0.3", lw=0.8, label="actual $Q_e$")
    for i, w in enumerate(run.config.trajectory.waypoints):
        k = int(np.argmin(np.abs(t - w.t_s)))
        if abs(t[k] - w.t_s) < 1.0:
            ax.scatter(*xd[k], color="limegreen", s=30, depthshade=False, zorder=5)
            ax.text(*xd[k], f" {i + 1}", color="green", fontsize=9)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title(r"Fig. 3: desired and actual path of $Q_e$ in {B}")
    ax.legend(loc="upper left", fontsize=7)
    return fig


def fig5_prediction_error(run: RunData) -> plt.Figure:
    fig, axs = plt.subplots(3, 1, figsize=(6.5, 6.0), sharex=True)
    e, er = run.tick["eps_p"], run.tick["eps_p_ref"]
    axs[0].semilogy(
        run.t,
        np.linalg.norm(er, axis=1),
        color="tab:orange",
        label=r"calibrated $\hat\theta_r$ (ViSP-style)",
    )
    axs[0].semilogy(
        run.t,
        np.maximum(np.linalg.norm(e, axis=1), 1e-12),
        color="tab:blue",
        label=rf"{run.label} $\hat\theta$",
    )
    axs[0].set_ylabel(r"$\|\epsilon_p\|$")
    axs[0].set_title(
        r"Fig. 5: prediction error $\epsilon_p = y(p, {}^bx) - \Phi^T(p, {}^bx)\hat\theta$"
    )
    axs[0].legend()
    for i, ax in enumerate(axs[1:]):
        ax.plot(
            run.t, er[:, i], color="tab:orange", label=rf"$\epsilon_{{p{i + 1}}}$, $\hat\theta_r$"
        )
        ax.plot(run.t, e[:, i], color="tab:blue", label=rf"$\epsilon_{{p{i + 1}}}$, $\hat\theta$")
        ax.set_ylabel(rf"$\epsilon_{{p{i + 1}}}$")
        _zoom(ax, run, er[:, i], e[:, i])
        ax.legend(ncol=2)
    for ax in axs:
        mark_subtasks(ax, run)
    for ax in axs[:-1]:
        ax.set_xlabel("")
    return fig


def fig_excitation(run: RunData) -> plt.Figure:
    fig, axs = plt.subplots(2, 1, figsize=(6.5, 4.6), sharex=True)
    e = run.config.estimator
    lam = np.maximum(run.tick["psi_min_eig"], 1e-12)
    axs[0].semilogy(run.t, lam, label=r"$\lambda_{\min}(\Psi_e)$")
    axs[0].axhline(e.rho, color="tab:red", ls="--", label=rf"$\varrho$ = {e.rho:g}")
    axs[0].axvline(e.t_e_s, color="k", ls="-.", label=rf"$T_e$ = {e.t_e_s:g} s")
    axs[0].set_ylabel(r"$\lambda_{\min}(\Psi_e)$")
    axs[0].set_title("excitation of the learning window (Definition 1)")
    axs[0].legend()
    rel = np.maximum(run.theta_rel_error, 1e-12)
    axs[1].semilogy(run.t, 100 * rel, color="tab:green")
    axs[1].axhline(1.0, color="0.5", ls="--", lw=0.8, label="1 %")
    axs[1].axvline(e.t_e_s, color="k", ls="-.")
    axs[1].set_ylabel(r"$\|\tilde\theta\| / \|\theta\|$ (%)")
    axs[1].set_title("relative parameter error")
    axs[1].legend()
    for ax in axs:
        mark_subtasks(ax, run)
    axs[0].set_xlabel("")
    return fig


def save_figure(fig: plt.Figure, out: Path, stem: str, written: list[Path]) -> None:
    """Write ``fig`` as out/stem.png and out/stem.pdf, append both paths, close it."""
    for ext in ("png", "pdf"):
        path = out / f"{stem}.{ext}"
        fig.savefig(path)
        written.append(path)
    plt.close(fig)


def _render(task: str, run: RunData, out: Path) -> list[Path]:
    """Draw and save one figure (a task name: fig4, a Fig. 4 panel stem, fig3, fig5, …)."""
    written: list[Path] = []
    with plt.rc_context(STYLE):
        if task == "fig4":
            fig, axs = plt.subplots(4, 2, figsize=(11, 11))
            for ax, (_, draw) in zip(axs.reshape(-1), FIG4_PANELS):
                draw(ax, run)
                mark_subtasks(ax, run)
            fig.suptitle(f"Fig. 4: control results — {run.label}, {run.path.name}", fontsize=10)
            fig.tight_layout()
        elif task in PANELS:
            fig, ax = plt.subplots(figsize=(5.5, 3.0))
            PANELS[task](ax, run)
            mark_subtasks(ax, run)
        else:
            fig = OTHER_FIGURES[task](run)
        save_figure(fig, out, task, written)
    return written


PANELS = dict(FIG4_PANELS)
OTHER_FIGURES = {
    "fig3_path": fig3_path,
    "fig5_prediction_error": fig5_prediction_error,
    "excitation_and_theta_error": fig_excitation,
}
TASKS = ["fig4", *PANELS, *OTHER_FIGURES]


def write_figures(run: RunData, out: Path, workers: int = 2) -> list[Path]:
    """All figures of ``run`` as PNG and PDF into ``out``; returns the files written.

    Figures are independent, so they are drawn in ``workers`` processes (matplotlib is
    single-threaded); ``workers=1`` draws them here.
    """
    out.mkdir(parents=True, exist_ok=True)
    if workers <= 1:
        return [p for task in TASKS for p in _render(task, run, out)]
    import multiprocessing as mp
    import os
    from concurrent.futures import ProcessPoolExecutor

    from clhbvs.children import (
        ForwardTermination,
        as_completed,
        pool_pids,
        stop_workers,
        worker_init,
    )

    ctx, parent = mp.get_context("fork"), (os.getpid(),)
    pool = ProcessPoolExecutor(workers, mp_context=ctx, initializer=worker_init, initargs=parent)
    stop = ForwardTermination(lambda: pool_pids(pool))  # SIGTERM: the workers go too
    try:
        with stop:
            futures = [pool.submit(_render, task, run, out) for task in TASKS]
            list(as_completed(futures, stop))
    except BaseException:
        stop_workers(pool)
        stop.check()  # a SIGTERM is the reason: say so
        raise
    pool.shutdown()
    return [p for f in futures for p in f.result()]
