"""What the Rerun viewer opens on: the time-series panels (the paper's symbols and units) and the
blueprint that lays them out with the 3-D scene, the camera image and the events.

Every series of panels.py is the entity ``plots/<panel>/<leaf>``.
Each panel also has ``plots/<panel>/marks`` (crosses along the bottom of its first series at the
freeze of Ψ_e, T_e) and ``plots/<panel>/subtask_marks`` (diamonds at the start of every sub-task
after the first), each named in the legend; two panels have a reference line (REFERENCE_LINES).
"""

from __future__ import annotations

import rerun.blueprint as rrb

from clhbvs.recording.panels import PANELS, TABS, Corner, Panel

TIMELINE = "sim_time"
PALETTE = [  # matplotlib's tab10
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
]
MARKS = "marks"
SUBTASK_MARKS = "subtask_marks"
# (panel, entity leaf, legend name, value from the config): the levels a reader compares with
REFERENCE_LINES = (
    ("theta_rel_error", "one_percent", "1 % (log₁₀ = −2)", lambda cfg: -2.0),
    ("excitation", "rho", "ϱ, the freeze threshold", lambda cfg: cfg.estimator.rho),
)
RESULTS = "results"  # the run's metrics beside the paper's, a Markdown document


def series_style(panel: Panel) -> list[tuple[str, str, tuple[int, ...], float]]:
    """(entity, legend name, colour, width) of every line of a panel: a desired signal is a wide
    translucent band, its entity named to sort (and be drawn) before the measured one on it."""
    out = []
    leaves = [leaf for leaf, _ in panel.series]
    for i, (leaf, name) in enumerate(panel.series):
        width = 1.5
        if leaf.startswith("desired_"):  # the band of the signal it is the desired value of
            pair = leaf.removeprefix("desired_")
            j = leaves.index(pair) if pair in leaves else i
            color: tuple[int, ...] = (*PALETTE[j % len(PALETTE)], 90)
            width = 6.0
        else:
            color = PALETTE[i % len(PALETTE)]
        out.append((f"plots/{panel.key}/{leaf}", name, color, width))
    return out


def blueprint_views() -> list[tuple[str, str, str]]:
    """(kind, name, origin) of every view of the blueprint."""
    return [
        ("3d", "3-D scene", "world"),
        ("2d", "camera image", "world/camera/image"),
        ("text", "events", "events"),
        ("document", "results", RESULTS),
    ] + [("series", p.title, f"plots/{p.key}") for p in PANELS.values()]


Legends = dict[str, tuple[Corner, tuple[float, float] | None]]  # panel → (corner, y range)


def make_blueprint(
    duration_s: float,
    width_px: int,
    height_px: int,
    live: bool = False,
    active_tab: int = 0,
    legends: Legends | None = None,
) -> rrb.Blueprint:
    """The whole run in every plot (0 … duration_s, whatever the time cursor), the cursor paused
    at the start (``live``: following the newest data), the camera view framed on the image,
    the tab ``active_tab`` of TABS shown; each panel's legend where ``legends`` puts it (legend.py:
    off the data), else in its panel's corner."""
    legends = legends or {}
    whole = rrb.TimeAxis(
        view_range=rrb.TimeRange(
            start=rrb.TimeRangeBoundary.absolute(seconds=0.0),
            end=rrb.TimeRangeBoundary.absolute(seconds=float(duration_s)),
        )
    )
    everything = rrb.VisibleTimeRange(
        TIMELINE,
        start=rrb.TimeRangeBoundary.absolute(seconds=0.0),
        end=rrb.TimeRangeBoundary.absolute(seconds=float(duration_s)),
    )

    def series(p: Panel) -> rrb.TimeSeriesView:
        corner, y_range = legends.get(p.key, (p.legend, None))
        return rrb.TimeSeriesView(
            origin=f"plots/{p.key}",
            name=p.title,
            axis_x=whole,
            axis_y=None if y_range is None else rrb.ScalarAxis(range=y_range),
            time_ranges=everything,
            plot_legend=rrb.PlotLegend(corner=corner, visible=True),
        )

    def cells(panels: list[Panel]) -> list:
        views: list = [series(p) for p in panels]
        if len(views) % 2:  # the grid's last cell: the run's results beside the paper's
            views.append(rrb.TextDocumentView(origin=RESULTS, name="results"))
        return views

    tabs = [rrb.Grid(*cells(panels), grid_columns=2, name=name) for name, panels in TABS.items()]
    image = rrb.Spatial2DView(
        origin="world/camera/image",
        name="camera image",
        visual_bounds=rrb.VisualBounds2D(x_range=[0, width_px], y_range=[0, height_px]),
    )
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(origin="world", name="3-D scene"),
                image,
                rrb.TextLogView(origin="events", name="events"),
                row_shares=[3, 3, 2],
            ),
            rrb.Tabs(*tabs, active_tab=active_tab),
            column_shares=[2, 3],
        ),
        rrb.TimePanel(
            timeline=TIMELINE, play_state="following" if live else "paused", state="collapsed"
        ),
        collapse_panels=True,
    )
