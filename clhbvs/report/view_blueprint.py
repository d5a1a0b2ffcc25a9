"""The view's blueprint for a finished run: rerun_view.make_blueprint with each legend off the
run's data (recording/legend.py), what `clhbvs view` and the docs' screenshots give the viewer
beside the recording."""

from __future__ import annotations

from pathlib import Path

from clhbvs.recording.legend import panel_legends


def view_blueprint(run_dir: Path, active_tab: int = 0):
    """The view's blueprint (rerun_view.make_blueprint) for a finished run, each legend placed
    off its data by ``panel_legends`` of the run's log."""
    import yaml

    from clhbvs.config_io import run_config
    from clhbvs.recording import topics
    from clhbvs.recording.mcap_log import read_log
    from clhbvs.recording.panels import plot_values
    from clhbvs.recording.rerun_view import make_blueprint

    log = read_log(run_dir / "log.mcap")
    tk, gt = log[topics.TICK], log[topics.GROUND_TRUTH]
    n = min(len(tk["t"]), len(gt["t"]))
    tk, gt = {k: v[:n] for k, v in tk.items()}, {k: v[:n] for k, v in gt.items()}
    with open(run_dir / "config.yaml", encoding="utf-8") as f:
        cfg = run_config(yaml.safe_load(f), str(run_dir))
    legends = panel_legends(tk["t"], plot_values(tk, gt), cfg)
    c = cfg.camera
    return make_blueprint(
        cfg.duration_s, c.width_px, c.height_px, active_tab=active_tab, legends=legends
    )
