"""The paper's figures (Fig. 3, Fig. 4 a–h, Fig. 5) and two more panels, from a run's log."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes

from clhbvs.report.rundata import RunData

# print sizes (IEEE): fonts of 8 pt and more at the size the figure is printed
STYLE: dict[Any, Any] = {
    "font.size": 8,
    "axes.titlesize": 8,
    "axes.labelsize": 8,
    "xtick.labelsize": 8,
    "ytick.labelsize": 8,
    "legend.fontsize": 8,
    "legend.handlelength": 1.6,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "lines.linewidth": 0.9,
    "figure.dpi": 100,
    "savefig.dpi": 300,
    "figure.constrained_layout.use": True,  # exact figure sizes: no bbox="tight" cropping
    "pdf.fonttype": 42,  # TrueType in the PDF, as IEEE's PDF eXpress wants
}
MIN_FONT_PT = 8.0
# IEEE Transactions: one column 3.5 in, the page (two columns) 7.16 in wide
WIDTHS_IN = {"column": 3.5, "page": 7.16}
SUBTASK_COLORS = ("tab:red", "tab:blue", "black", "tab:green", "tab:purple")
DESIRED_BAND: dict[str, Any] = {"lw": 3.0, "alpha": 0.35, "solid_capstyle": "butt", "zorder": 1}


def subtask_bounds(run: RunData) -> list[float]:
    """Interior waypoint times (the paper's sub-task boundaries, 30 s and 60 s)."""
    ts = [w.t_s for w in run.config.trajectory.waypoints]
    return [t for t in ts[1:-1] if t < run.t[-1]]


def freeze_time(run: RunData) -> float | None:
    """When Ψ_e froze (T_e in the paper's law), from the logged window state."""
    frozen = np.nonzero(run.tick["window_frozen"] > 0.5)[0]
    return float(run.t[frozen[0]]) if frozen.size else None


def mark_subtasks(ax: Axes, run: RunData, labels: bool = True) -> None:
    """Dotted lines at the sub-task starts and a dash-dot line at T_e, labelled at the top."""
    top = ax.get_xaxis_transform()  # x in data, y in axes fraction
    for k, tb in enumerate(subtask_bounds(run)):
        ax.axvline(tb, color="0.45", ls=":", lw=0.8, zorder=0)
        if labels:
            ax.text(tb, 0.99, f" {k + 2}", transform=top, ha="left", va="top", color="0.35")
    t_e = freeze_time(run)
    if t_e is not None:
        ax.axvline(t_e, color="0.3", ls="-.", lw=0.8, zorder=0)
        if labels:
            ax.text(t_e, 0.99, "$T_e$ ", transform=top, ha="right", va="top", color="0.25")
    ax.set_xlim(run.t[0], run.t[-1])
    ax.set_xlabel("t (s)")


def legend_outside(ax: Axes, **kw) -> None:
    """The legend to the right of the axes, where it covers no data."""
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, **kw)


# ---- Fig. 4 panels ---------------------------------------------------------------------------


def panel_pixels(ax: Axes, run: RunData) -> None:
    t, p, pd = run.t, run.tick["p"], run.tick["p_d"]
    ax.plot(t, pd[:, 0], color="tab:blue", label="$u_d$", **DESIRED_BAND)
    ax.plot(t, p[:, 0], color="tab:blue", label="$u$")
    ax.plot(t, pd[:, 1], color="tab:red", label="$v_d$", **DESIRED_BAND)
    ax.plot(t, p[:, 1], color="tab:red", label="$v$")
    ax.set_ylabel("pixel (px)")
    ax.set_title("(a) pixel tracking of $Q_e$")
    legend_outside(ax)


def panel_pixel_errors(ax: Axes, run: RunData) -> None:
    ev = run.tick["e_v"]
    ax.plot(run.t, ev[:, 0], label="$e_{v1}$")
    ax.plot(run.t, ev[:, 1], label="$e_{v2}$")
    ax.set_ylabel("error (px)")
    ax.set_title("(b) pixel errors")
    _zoom(ax, run, ev[:, 0], ev[:, 1])
    legend_outside(ax)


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
    legend_outside(ax)


def panel_theta_a(ax: Axes, run: RunData) -> None:
    _theta_panel(ax, run, range(6), r"(e) parameter errors $\tilde\theta_1 \ldots \tilde\theta_6$")


def panel_theta_b(ax: Axes, run: RunData) -> None:
    _theta_panel(
        ax, run, range(6, 11), r"(f) parameter errors $\tilde\theta_7 \ldots \tilde\theta_{11}$"
    )


def panel_depths(ax: Axes, run: RunData) -> None:
    ax.plot(run.t, run.tick["z_d"], color="k", label="$z_d$", **DESIRED_BAND)
    ax.plot(run.t, run.tick["z_hat"], label=r"$\hat z$")
    ax.plot(run.t, run.truth["z"], label="$z$")
    ax.set_ylabel("depth (m)")
    ax.set_title(r"(g) estimated, current and desired depth of $Q_e$")
    legend_outside(ax)


def panel_torques(ax: Axes, run: RunData) -> None:
    tau = run.tick["tau"]
    for i in range(tau.shape[1]):
        ax.plot(run.t, tau[:, i], label=rf"$\tau_{i + 1}$")
    ax.set_ylabel(r"$\tau$ (N$\cdot$m)")
    ax.set_title(r"(h) joint torques $\tau \in \mathbb{R}^7$")
    legend_outside(ax)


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


def fig3_path(run: RunData, width: float) -> plt.Figure:
    """The path in 3-D and, below it, how far the actual path is from the desired one: at the
    path's scale the two lines of a well-tracked sub-task cannot be told apart."""
    fig = plt.figure(figsize=(width, 1.4 * width if width < 5 else 0.9 * width))
    grid = fig.add_gridspec(2, 1, height_ratios=[3.2, 1])
    ax = fig.add_subplot(grid[0], projection="3d")
    x, xd, t = run.truth["x_base"], run.truth["x_d_base"], run.t
    _path_error_panel(fig.add_subplot(grid[1]), run, x, xd)
    bounds = [w.t_s for w in run.config.trajectory.waypoints]
    edges = [0.0] + [b for b in bounds[1:-1]] + [t[-1] + 1]
    for k in range(len(edges) - 1):
        m = (t >= edges[k]) & (t <= edges[k + 1])
        c = SUBTASK_COLORS[k % len(SUBTASK_COLORS)]
        ax.plot(*xd[m].T, color=c, ls="--", lw=1.2)
        ax.plot(*x[m].T, color=c, lw=0.8)
        ax.plot([], [], color=c, lw=3, label=f"sub-task {k + 1}")
    ax.plot([], [], color="0.2", ls="--", lw=1.2, label="desired")
    ax.plot([], [], color="0.2", lw=0.8, label="actual")
    marked = []
    for i, w in enumerate(run.config.trajectory.waypoints):
        k = int(np.argmin(np.abs(t - w.t_s)))
        if abs(t[k] - w.t_s) < 1.0:
            ax.scatter(*xd[k], color="limegreen", s=18, depthshade=False, zorder=5)
            marked.append((i + 1, xd[k]))
    _label_waypoints(fig, ax, marked)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_box_aspect(None, zoom=0.8 if width < 5 else 0.85)  # room for the z label
    if width < 5:  # a column: fewer ticks, legible
        for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
            axis.set_major_locator(matplotlib.ticker.MaxNLocator(4))
    fig.suptitle(r"Fig. 3: desired and actual path of $Q_e$ in {B}")
    fig.legend(loc="outside lower center", ncol=3)
    return fig


def _label_waypoints(fig: plt.Figure, ax, marked: list[tuple[int, np.ndarray]]) -> None:
    """Each waypoint's number beside its point, 7 pt to its left or right in the image —
    the side away from the points' median (the path runs between them), so it sits off the path."""
    from matplotlib.transforms import offset_copy
    from mpl_toolkits.mplot3d import proj3d  # type: ignore[import-untyped]

    fig.canvas.draw()  # the 3-D projection is set when drawn
    u = [proj3d.proj_transform(*p, ax.get_proj())[0] for _, p in marked]
    mid = float(np.median(u)) if u else 0.0
    for (n, p), ui in zip(marked, u):
        right = ui >= mid
        shift = offset_copy(ax.transData, fig=fig, x=7 if right else -7, units="points")
        ax.text(
            *p,
            f"{n}",
            transform=shift,
            ha="left" if right else "right",
            va="center",
            color="darkgreen",
            bbox={"fc": "white", "ec": "none", "pad": 0.5},
        )


def _path_error_panel(ax: Axes, run: RunData, x: np.ndarray, xd: np.ndarray) -> None:
    """‖x − x_d‖ of Q_e in {B} over time (mm), by sub-task colour."""
    t, err = run.t, 1e3 * np.linalg.norm(x - xd, axis=1)
    bounds = [w.t_s for w in run.config.trajectory.waypoints]
    edges = [0.0] + list(bounds[1:-1]) + [t[-1] + 1]
    for k in range(len(edges) - 1):
        m = (t >= edges[k]) & (t <= edges[k + 1])
        ax.plot(t[m], err[m], color=SUBTASK_COLORS[k % len(SUBTASK_COLORS)], lw=0.8)
    ax.set_ylim(0, 1.05 * max(err.max(), 1e-6))
    ax.set_xlabel("t (s)")
    ax.set_ylabel(r"$\|x - x_d\|$ (mm)")
    ax.set_xlim(0, t[-1])
    ax.grid(True, alpha=0.4)


def fig5_prediction_error(run: RunData, width: float) -> plt.Figure:
    fig, axs = plt.subplots(
        3, 1, figsize=(width, 1.45 * width if width < 5 else 0.72 * width), sharex=True
    )
    e, er = run.tick["eps_p"], run.tick["eps_p_ref"]
    axs[0].semilogy(
        run.t, np.linalg.norm(er, axis=1), color="tab:orange", label=r"$\hat\theta_r$ (calibrated)"
    )
    axs[0].semilogy(
        run.t,
        np.maximum(np.linalg.norm(e, axis=1), 1e-12),
        color="tab:blue",
        label=r"$\hat\theta$ (" + run.label + ")",
    )
    axs[0].set_ylabel(r"$\|\epsilon_p\|$")
    axs[0].set_title(r"Fig. 5: prediction error $\epsilon_p = y - \Phi^T \hat\theta$")
    for i, ax in enumerate(axs[1:]):
        ax.plot(run.t, er[:, i], color="tab:orange")
        ax.plot(run.t, e[:, i], color="tab:blue")
        ax.set_ylabel(rf"$\epsilon_{{p{i + 1}}}$")
        _zoom(ax, run, er[:, i], e[:, i])
    fig.legend(*axs[0].get_legend_handles_labels(), loc="outside lower center", ncol=2)
    for ax in axs:
        mark_subtasks(ax, run, labels=ax is axs[0])
    for ax in axs[:-1]:
        ax.set_xlabel("")
    return fig


def fig_excitation(run: RunData, width: float) -> plt.Figure:
    fig, axs = plt.subplots(
        2, 1, figsize=(width, 1.05 * width if width < 5 else 0.55 * width), sharex=True
    )
    e = run.config.estimator
    lam = np.maximum(run.tick["psi_min_eig"], 1e-12)
    axs[0].semilogy(run.t, lam, label=r"$\lambda_{\min}(\Psi_e)$")
    axs[0].axhline(e.rho, color="tab:red", ls="--", label=rf"$\varrho$ = {e.rho:g}")
    axs[0].set_ylabel(r"$\lambda_{\min}(\Psi_e)$")
    axs[0].set_title("excitation of the learning window (Definition 1)")
    rel = np.maximum(run.theta_rel_error, 1e-12)
    axs[1].semilogy(run.t, 100 * rel, color="tab:green", label=r"$\|\tilde\theta\|/\|\theta\|$")
    axs[1].axhline(1.0, color="0.5", ls="--", lw=0.8, label="1 %")
    axs[1].set_ylabel(r"$\|\tilde\theta\| / \|\theta\|$ (%)")
    axs[1].set_title("relative parameter error")
    for ax in axs:
        mark_subtasks(ax, run, labels=ax is axs[0])
        legend_outside(ax)
    axs[0].set_xlabel("")
    return fig


def save_figure(
    fig: plt.Figure, out: Path, stem: str, written: list[Path], about: str = "", title: str = ""
) -> None:
    """Write ``fig`` as out/stem.png and out/stem.pdf at its exact size, append both paths,
    close it. ``about`` (e.g. the run id) and ``title`` (default: the suptitle) go into the
    files' metadata."""
    title = title or fig.get_suptitle() or stem
    for ext in ("png", "pdf"):
        path = out / f"{stem}.{ext}"
        meta = {"Title": title, ("Subject" if ext == "pdf" else "Description"): about}
        fig.savefig(path, metadata=meta if about else {"Title": title})
        written.append(path)
    plt.close(fig)


def draw_figure(task: str, run: RunData, size: str = "page") -> plt.Figure:
    """One figure (a task name: fig4, a Fig. 4 panel stem, fig3, fig5, …) at the print width
    ``size`` (column or page; Fig. 4 is always page-wide, as in the paper). Call inside
    ``plt.rc_context(STYLE)``."""
    width = WIDTHS_IN[size]
    if task == "fig4":
        fig, axs = plt.subplots(4, 2, figsize=(WIDTHS_IN["page"], 8.6))
        for ax, (_, draw) in zip(axs.reshape(-1), FIG4_PANELS):
            draw(ax, run)
            mark_subtasks(ax, run)
        fig.suptitle(
            f"Fig. 4: control results — {run.label} "
            "(dotted: sub-task 2, 3 start; dash-dot: $T_e$, the window freezes)"
        )
        return fig
    if task in PANELS:
        fig, ax = plt.subplots(figsize=(width, 0.62 * width if width < 5 else 0.36 * width))
        PANELS[task](ax, run)
        mark_subtasks(ax, run)
        return fig
    return OTHER_FIGURES[task](run, width)


def drop_titles(fig: plt.Figure) -> str:
    """Take the figure's own title off it (its suptitle, or a first panel's title that names
    the figure, "Fig. 5: …"), for a caption set by LaTeX; returns that title (for the files'
    metadata). Panel labels, (a)…(h), stay."""
    title = fig.get_suptitle()
    if title:
        fig.suptitle("")
    for ax in fig.axes:
        if ax.get_title().startswith("Fig. "):
            title = title or ax.get_title()
            ax.set_title("")
    return title


def _render(
    task: str, run: RunData, out: Path, size: str = "page", titles: bool = True
) -> list[Path]:
    """Draw and save one figure; the run id goes into the files' metadata."""
    written: list[Path] = []
    with plt.rc_context(STYLE):
        fig = draw_figure(task, run, size)
        title = fig.get_suptitle() if titles else drop_titles(fig)
        about = f"clhbvs run {run.path.name} ({run.label})"
        save_figure(fig, out, task, written, about, title)
    return written


PANELS = dict(FIG4_PANELS)
OTHER_FIGURES = {
    "fig3_path": fig3_path,
    "fig5_prediction_error": fig5_prediction_error,
    "excitation_and_theta_error": fig_excitation,
}
TASKS = ["fig4", *PANELS, *OTHER_FIGURES]


def write_figures(
    run: RunData, out: Path, workers: int = 2, size: str = "page", drawn=None, titles=True
) -> list[Path]:
    """All figures of ``run`` as PNG and PDF into ``out`` at the print width ``size`` (column:
    3.5 in, page: 7.16 in); returns the files written. ``drawn(task, k, n)`` is told of each
    figure as it is done; ``titles=False`` leaves the figures' own titles off (drop_titles).

    Figures are independent, so they are drawn in ``workers`` processes (matplotlib is
    single-threaded); ``workers=1`` draws them here.
    """
    import os

    out.mkdir(parents=True, exist_ok=True)
    workers = min(workers, len(TASKS), os.cpu_count() or 1)  # no idle or oversubscribed ones
    tell = drawn or (lambda task, k, n: None)
    if workers <= 1:
        files = []
        for k, task in enumerate(TASKS, 1):
            files += _render(task, run, out, size, titles)
            tell(task, k, len(TASKS))
        return files
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    from clhbvs.children import ForwardTermination, as_completed, pool_pids, stop_workers

    # The run goes to the forked workers with their memory, not pickled through the pool's
    # pipe once a figure (3 MB each for the paper run): a task is a few bytes, so the queue's
    # feeder thread never blocks on a pipe a stopped worker no longer reads.
    ctx, args = mp.get_context("fork"), (os.getpid(), run)
    pool = ProcessPoolExecutor(workers, mp_context=ctx, initializer=_worker_init, initargs=args)
    stop = ForwardTermination(lambda: pool_pids(pool))  # SIGTERM: the workers go too
    try:
        with stop:
            futures = [pool.submit(_render_forked, task, out, size, titles) for task in TASKS]
            for k, f in enumerate(as_completed(futures, stop), 1):
                tell(TASKS[futures.index(f)], k, len(TASKS))
            pool.shutdown()
    except BaseException:
        stop_workers(pool)
        stop.check()  # a SIGTERM is the reason: say so
        raise
    return [p for f in futures for p in f.result()]


_WORKER_RUN: list[RunData] = []  # a figure worker's run, from its parent's memory (fork)


def _worker_init(parent: int, run: RunData) -> None:
    from clhbvs.children import worker_init

    worker_init(parent)
    _WORKER_RUN[:] = [run]


def _render_forked(task: str, out: Path, size: str, titles: bool) -> list[Path]:
    return _render(task, _WORKER_RUN[0], out, size, titles)


def plot_run(
    run: RunData, out: Path, workers: int = 2, size: str = "page", drawn=None, titles=True
) -> list[Path]:
    """`clhbvs plot`: every figure and Table I of ``run`` into ``out``; Table I from metrics
    computed afresh from the log (the current definitions, also for old runs)."""
    from clhbvs.report.table1 import write_table1

    return write_figures(run, out, workers, size, drawn, titles) + write_table1(
        run.computed_metrics(), out
    )
