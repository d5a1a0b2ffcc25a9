"""Where a panel's legend goes so that it covers no data: the corner whose box holds the fewest
of the panel's points, and, when every corner holds some, the y range widened until the best
one is clear, from a finished run's values (report/view_blueprint.py: the blueprint `clhbvs view`
gives the viewer beside the recording, whose own has each legend in its panel's corner)."""

from __future__ import annotations

import numpy as np

from clhbvs.recording.panels import Corner

# a legend line and the plot's height in the viewer at the docs' 1920×937 screenshots
# (measured on them: 23 px a line, ≈ 370 px a panel); the legend's width, of the plot's
LINE_OF_PLOT = 23.0 / 370.0
WIDTH_OF_PLOT = 0.22
PAD = 0.04  # of the range: the legend's margin
MARGIN = 0.02  # of the range: beyond the data at either end, as the viewer's own range has
CORNERS: tuple[Corner, ...] = ("RightTop", "RightBottom", "LeftTop", "LeftBottom")


def legend_place(
    t: np.ndarray, series: list[np.ndarray], lines: int, duration_s: float, preferred: Corner
) -> tuple[Corner, tuple[float, float] | None]:
    """(corner, y range or None: the viewer's own) for a legend of ``lines`` lines over the
    ``series`` sampled at ``t``, the x axis spanning 0 … ``duration_s``."""
    y = np.concatenate([np.asarray(s, float) for s in series]) if series else np.zeros(0)
    x = np.tile(np.asarray(t, float), len(series))
    ok = np.isfinite(y)
    x, y = x[ok], y[ok]
    if len(y) == 0:
        return preferred, None
    lo, hi = float(y.min()), float(y.max())
    span = max(hi - lo, 1e-12)
    h = min(lines * LINE_OF_PLOT + PAD, 1.0)
    order = (preferred, *(c for c in CORNERS if c != preferred))

    def in_x(corner: Corner) -> np.ndarray:
        w = WIDTH_OF_PLOT * duration_s
        return x >= duration_s - w if corner.startswith("Right") else x <= w

    def covered(corner: Corner) -> int:
        top = corner.endswith("Top")
        in_y = y >= hi - h * span if top else y <= lo + h * span
        return int(np.sum(in_x(corner) & in_y))

    counts = {c: covered(c) for c in order}
    best = min(order, key=lambda c: counts[c])  # the first of the fewest, preferred first
    if counts[best] == 0 or h >= 0.6:  # clear, or a legend too tall to make room for
        return best, None

    def widened(corner: Corner) -> tuple[float, float]:
        """The range whose legend box at ``corner`` lies beyond the data under it."""
        under = y[in_x(corner)]
        if corner.endswith("Top"):  # hi' − h (hi' − lo) = max under it → hi'
            m = float(under.max()) + PAD * span
            return lo, max(hi, (m - h * lo) / (1.0 - h))
        m = float(under.min()) - PAD * span
        return min(lo, (m - h * hi) / (1.0 - h)), hi

    ranges = {c: widened(c) for c in order}
    corner = min(order, key=lambda c: ranges[c][1] - ranges[c][0])
    a, b = ranges[corner]
    return corner, (a - MARGIN * span, b + MARGIN * span)


def panel_legends(t: np.ndarray, values: dict[str, np.ndarray], cfg) -> dict:
    """Every panel's (corner, y range) from its series' values (panels.plot_values) at ``t``
    and the config's reference levels."""
    from clhbvs.recording.panels import PANELS
    from clhbvs.recording.rerun_view import REFERENCE_LINES

    out = {}
    for panel in PANELS.values():
        series = [values[f"plots/{panel.key}/{leaf}"] for leaf, _ in panel.series]
        levels = [v(cfg) for key, _, _, v in REFERENCE_LINES if key == panel.key]
        series += [np.full(len(t), float(v)) for v in levels]
        lines = len(series) + 2  # and the two kinds of marks
        out[panel.key] = legend_place(t, series, lines, cfg.duration_s, panel.legend)
    return out
