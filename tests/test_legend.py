"""A panel's legend off its data (recording/legend.py): the emptiest corner, or a y range widened
until the best corner's box holds no point."""

import numpy as np

from clhbvs.recording.legend import LINE_OF_PLOT, PAD, WIDTH_OF_PLOT, legend_place

T = np.linspace(0.0, 100.0, 1001)


def _covered(corner, t, ys, lines, y_range):
    """Points inside the legend's box at ``corner`` for the y axis ``y_range`` (an independent
    count: the box in axis coordinates, the panel spanning 0 … 100 s)."""
    lo, hi = y_range
    h = lines * LINE_OF_PLOT + PAD
    right = corner.startswith("Right")
    in_x = t >= 100.0 * (1 - WIDTH_OF_PLOT) if right else t <= 100.0 * WIDTH_OF_PLOT
    n = 0
    for y in ys:
        frac = (y - lo) / (hi - lo)
        in_y = frac >= 1 - h if corner.endswith("Top") else frac <= h
        n += int(np.sum(in_x & in_y))
    return n


def test_the_legend_goes_to_the_preferred_corner_when_it_is_clear():
    y = np.where(T < 50, 1.0, 0.0)  # high on the left, low on the right: RightTop is clear
    assert legend_place(T, [y], 3, 100.0, "RightTop") == ("RightTop", None)


def test_the_legend_moves_to_an_empty_corner():
    y = np.where(T > 70, 1.0, 0.0)  # the right is high: RightTop is taken, RightBottom is not
    corner, y_range = legend_place(T, [y], 3, 100.0, "RightTop")
    assert (corner, y_range) == ("RightBottom", None)
    assert _covered(corner, T, [y], 3, (0.0, 1.0)) == 0


def test_with_every_corner_taken_the_range_widens_until_the_legend_covers_nothing():
    ys = [np.sin(T), np.cos(T)]  # fills the whole plot
    for corner in ("RightTop", "LeftTop", "RightBottom", "LeftBottom"):
        assert _covered(corner, T, ys, 4, (-1.0, 1.0)) > 0
    corner, y_range = legend_place(T, ys, 4, 100.0, "RightTop")
    assert y_range is not None and _covered(corner, T, ys, 4, y_range) == 0
    lo, hi = y_range
    assert lo < -1.0 and hi > 1.0  # the data inside, with a margin
    h = 4 * LINE_OF_PLOT + PAD  # the least widening: the data then fills the rest
    assert (hi - lo) * (1 - h) < 2.0 * 1.2


def test_a_legend_too_tall_to_make_room_for_keeps_the_viewers_range():
    ys = [np.sin(T + k) for k in range(9)]
    corner, y_range = legend_place(T, ys, 12, 100.0, "RightTop")
    assert y_range is None and corner == "RightTop"
