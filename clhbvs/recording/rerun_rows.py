"""What the Rerun recording keeps of each record, as plain rows of Python values.

The run's process turns records into these rows (cheap to pickle: no numpy objects) and the
recorder (rerun_log.py), in that process or in one of its own (rerun_child.py), adds them. This
module does not import rerun-sdk.
"""

from __future__ import annotations

import numpy as np

from clhbvs.recording.panels import PLOT_TICK_FIELDS, PLOT_TRUTH_FIELDS
from clhbvs.recording.records import Event, GroundTruth, Image, Record, TickRecord, Transforms

SIGNALS = ("q", "qd", "qd_c", "xi")  # shown as signals/<name>/<i>
TICK_KEPT = ("t", *PLOT_TICK_FIELDS, "target_visible", "jp_cond", *SIGNALS)
TRUTH_KEPT = ("t", *PLOT_TRUTH_FIELDS, "x_base", "x_d_base")

Row = tuple


def _plain(v):
    return v.tolist() if type(v) is np.ndarray else v


def row_of(record: Record) -> Row | None:
    """("tick", values of TICK_KEPT) | ("truth", values of TRUTH_KEPT) | ("tf", t, ((child,
    translation, quaternion), …)) | ("record", an Image or Event) | None (not recorded)."""
    if isinstance(record, TickRecord):
        values = vars(record)
        return ("tick", tuple(values[k] for k in TICK_KEPT))
    if isinstance(record, GroundTruth):
        values = vars(record)
        return ("truth", tuple(values[k] for k in TRUTH_KEPT))
    if isinstance(record, Transforms):
        frames = tuple((child, _plain(p), _plain(q)) for _, child, p, q in record.frames)
        return ("tf", record.t, frames)
    if isinstance(record, Image | Event):
        return ("record", record)
    return None
