"""What the Rerun viewer opens on: the time-series panels (the paper's symbols and units) and the
blueprint that lays them out with the 3-D scene, the camera image and the events.

Every series of panels.py is the entity ``plots/<panel>/<leaf>``.
Each panel also has ``plots/<panel>/marks``: crosses along the bottom of its first series at the
freeze of Ψ_e (T_e) and at the start of every sub-task after the first.
"""

from __future__ import annotations

import rerun.blueprint as rrb

from clhbvs.recording.panels import PANELS, TABS, Panel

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


def series_style(panel: Panel) -> list[tuple[str, str, tuple[int, ...], float]]:
    """(entity, legend name, colour, width) of every line of a panel: a desired signal is a wide
    translucent band, its entity named to sort (and be drawn) before the measured one on it."""
    out = []
    for i, (leaf, name) in enumerate(panel.series):
        color: tuple[int, ...] = PALETTE[i % len(PALETTE)]
        width = 1.5
        if leaf.startswith("desired_"):
            color, width = (*color, 110), 5.0
        out.append((f"plots/{panel.key}/{leaf}", name, color, width))
    return out


def blueprint_views() -> list[tuple[str, str, str]]:
    """(kind, name, origin) of every view of the blueprint."""
    return [
        ("3d", "3-D scene", "world"),
        ("2d", "camera image", "world/camera/image"),
        ("text", "events", "events"),
    ] + [("series", p.title, f"plots/{p.key}") for p in PANELS.values()]


def make_blueprint(
    duration_s: float, width_px: int, height_px: int, live: bool = False
) -> rrb.Blueprint:
    """The whole run in every plot (0 … duration_s, whatever the time cursor), the cursor paused
    at the start (``live``: following the newest data), the camera view framed on the image."""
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
        return rrb.TimeSeriesView(
            origin=f"plots/{p.key}",
            name=p.title,
            axis_x=whole,
            time_ranges=everything,
            plot_legend=rrb.PlotLegend(corner=p.legend, visible=True),
        )

    tabs = [
        rrb.Grid(*(series(p) for p in panels), grid_columns=2, name=name)
        for name, panels in TABS.items()
    ]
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
            rrb.Tabs(*tabs, active_tab=0),
            column_shares=[2, 3],
        ),
        rrb.TimePanel(
            timeline=TIMELINE, play_state="following" if live else "paused", state="collapsed"
        ),
        collapse_panels=True,
    )
