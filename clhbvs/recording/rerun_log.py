"""The Rerun recording of a run (``recording.rrd``): explicit RecordingStream, batched columns.

Entities (timeline ``sim_time``):

* ``world/robot/<link>``: the Panda's link frames (per tick) with their meshes from pybullet_data;
* ``world/tag``: the tag frame (per tick) with the plate and its feature points Q_1..Q_4;
* ``world/camera`` (true pose, static) and ``world/camera/image``: Pinhole from K, the camera
  image (rendered model) or nothing (ideal model), ``…/image/frame`` (the image's outline);
  ``…/image/features`` (measured), ``…/image/desired`` and ``…/image/reference``: the four
  points and the tag's outline through them;
* ``world/camera_estimate``: the camera where θ̂ places it, a ghost frustum converging on the
  true one;
* ``world/paths/actual``, ``world/paths/desired``: the paths of Q_e;
* ``plots/<panel>/<series>``: the Fig. 4 panels and the learning signals (rerun_view.py names
  them, with the blueprint);
* ``events``: the run's events and the start of every sub-task, as a text log.

Scalars are buffered and sent with ``send_columns`` when the run ends (per-sample ``log`` would
cost ≈ 100 µs each); only images are logged as they come.
"""

from __future__ import annotations

import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import rerun as rr

from clhbvs.camera import camera_centre
from clhbvs.frames import matrix_to_quat_xyzw
from clhbvs.recording.panels import PANELS, plot_values
from clhbvs.recording.records import Event, Image, Record
from clhbvs.recording.rerun_rows import SIGNALS, TICK_KEPT, TRUTH_KEPT, Row, row_of
from clhbvs.recording.rerun_view import (
    MARKS,
    REFERENCE_LINES,
    RESULTS,
    SUBTASK_MARKS,
    TIMELINE,
    make_blueprint,
    series_style,
)
from clhbvs.recording.results_doc import results_markdown
from clhbvs.recording.robot_meshes import robot_visuals
from clhbvs.recording.sink import Sink

MEASURED, DESIRED, REFERENCE = [230, 30, 30], [30, 200, 30], [90, 110, 255]


class RerunRecorder(Sink):
    def __init__(
        self,
        path: str | Path | None,
        cfg,
        setup,
        recording_id: str,
        connect: str | None = None,
        flush_every_s: float = 0.0,
        close_timeout_s: float = float("inf"),
    ):
        """To the file ``path``, or streamed to the gRPC server ``connect`` (a live view).
        ``flush_every_s``: send the buffered ticks when this much wall time has passed since
        the last send (0: once, at the end). A viewer watches in wall time: a fast run is sent
        in few large pieces (each send costs ≈ 100 µs per entity), a paced one in many.
        ``close_timeout_s``: how long ``close`` waits for everything to be sent (a viewer
        that is not there would hold it for ever); past it, close raises TimeoutError."""
        self.rec = rr.RecordingStream("clhbvs", recording_id=recording_id)
        self.connect = connect or None  # live: the cursor follows, paths and marks as they come
        self.marked: set[tuple[str, float]] = set()  # marks already sent (live: every flush)
        self.started: set[float] = set()  # sub-task starts already in the events log
        self.ended = False  # end_data done
        if connect:
            self.rec.connect_grpc(connect)
        else:
            self.rec.save(str(path))
        self.cfg, self.S = cfg, setup
        self.flush_every_s = flush_every_s
        self.close_timeout_s = close_timeout_s
        self.last_flush = time.perf_counter()
        self.t: list[float] = []
        self.tick: dict[str, list] = {k: [] for k in TICK_KEPT}
        self.truth: dict[str, list] = {k: [] for k in TRUTH_KEPT}
        self.sent_tick: dict[str, list[np.ndarray]] = {k: [] for k in TICK_KEPT}  # as arrays
        self.sent_truth: dict[str, list[np.ndarray]] = {k: [] for k in TRUTH_KEPT}
        self.tf: dict[str, list] = defaultdict(list)
        self.sent = 0  # ticks already sent
        self.tf_sent: dict[str, int] = defaultdict(int)
        self.frozen: list[float] = []  # times Ψ_e froze (T_e or earlier)
        self._log_static()

    # ---- static scene -------------------------------------------------------------------
    def _log_static(self) -> None:
        self.rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        self._log_robot()
        self._log_cameras()
        self._log_tag()
        self._send_blueprint()
        c, e = self.cfg, self.cfg.estimator
        self.rec.set_time(TIMELINE, duration=0.0)
        summary = (
            f"{c.name}: seed {c.seed}, {c.duration_s:g} s, estimator {e.kind}, "
            f"T_e = {e.t_e_s:g} s, pixel noise {c.camera.pixel_noise_std_px:g} px "
            f"({c.camera.model} camera)"
        )
        self.rec.log("events", rr.TextLog(summary, level="INFO"))
        waiting = "The run's results beside the paper's appear here when it ends."
        self.rec.log(RESULTS, rr.TextDocument(waiting), static=True)

    def _log_robot(self) -> None:
        for link, mesh, T in robot_visuals():
            entity = f"world/robot/{link}/mesh"
            self.rec.log(entity, rr.Asset3D(path=mesh), static=True)
            if not np.allclose(T, np.eye(4)):  # the visual's origin in the link frame
                tf = rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3])
                self.rec.log(entity, tf, static=True)

    def _pinhole(self, **style) -> rr.Pinhole:
        c = self.cfg.camera
        return rr.Pinhole(
            image_from_camera=self.S.lab.K,
            width=c.width_px,
            height=c.height_px,
            camera_xyz=rr.ViewCoordinates.RDF,
            image_plane_distance=0.3,
            **style,
        )

    def _log_cameras(self) -> None:
        """The true camera (static), the θ̂ ghost's frustum and the reference points p_ri."""
        rec, world, p_ref = self.rec, self.S.world, self.S.lab.p_ref
        R_base_cam = world.D[:, :3].T
        quat = rr.Quaternion(xyzw=matrix_to_quat_xyzw(R_base_cam))  # as the per-tick poses
        pose = rr.Transform3D(translation=camera_centre(world.D), quaternion=quat)
        # a bumped camera moves: its pose is then logged per tick (a static one would hide it)
        rec.set_time(TIMELINE, duration=0.0)
        rec.log("world/camera", pose, static=self.cfg.camera.bump is None)
        rec.log("world/camera/image", self._pinhole(), static=True)
        ghost = self._pinhole(color=[255, 160, 0, 160])
        rec.log("world/camera_estimate/image", ghost, static=True)
        w, h = self.cfg.camera.width_px, self.cfg.camera.height_px
        frame = rr.LineStrips2D([[[0, 0], [w, 0], [w, h], [0, h], [0, 0]]], colors=[[40, 40, 40]])
        rec.log("world/camera/image/frame", frame, static=True)
        labels = [f"Q_r{i + 1}" for i in range(len(p_ref))]
        ref = rr.Points2D(p_ref, radii=4.0, colors=REFERENCE, labels=labels)
        rec.log("world/camera/image/reference", ref, static=True)
        outline = rr.LineStrips2D([np.vstack([p_ref, p_ref[:1]])], colors=[REFERENCE])
        rec.log("world/camera/image/reference/outline", outline, static=True)

    def _log_tag(self) -> None:
        s = self.cfg.robot.tag.size_m
        m = 0.15 * s
        plate = rr.Boxes3D(
            centers=[[s / 2, s / 2, -0.002]],
            half_sizes=[[s / 2 + m, s / 2 + m, 0.002]],
            colors=[235, 235, 235],
            fill_mode="solid",
        )
        self.rec.log("world/tag/plate", plate, static=True)
        points = rr.Points3D(self.S.world.P_tag, radii=0.006, colors=[255, 40, 40])
        self.rec.log("world/tag/features", points, static=True)
        # one label in 3-D (four would pile up at the scene's scale): Q_e = Q_1, the origin
        q_e = rr.Points3D(self.S.world.P_tag[:1], radii=0.0, labels=["Q_e"], show_labels=True)
        self.rec.log("world/tag/Q_e", q_e, static=True)

    def _send_blueprint(self) -> None:
        c = self.cfg.camera
        live = self.connect is not None
        self.rec.send_blueprint(make_blueprint(self.cfg.duration_s, c.width_px, c.height_px, live))
        for panel in PANELS.values():
            for entity, name, color, width in series_style(panel):
                style = rr.SeriesLines(names=name, colors=color, widths=width)
                self.rec.log(entity, style, static=True)
            marks = rr.SeriesPoints(
                names="T_e: Ψ_e frozen", colors=[0, 0, 0], markers="cross", marker_sizes=6.0
            )
            self.rec.log(f"plots/{panel.key}/{MARKS}", marks, static=True)
            starts = rr.SeriesPoints(
                names="sub-task starts", colors=[90, 90, 90], markers="diamond", marker_sizes=4.0
            )
            self.rec.log(f"plots/{panel.key}/{SUBTASK_MARKS}", starts, static=True)
        for key, leaf, name, _ in REFERENCE_LINES:
            style = rr.SeriesLines(names=name, colors=[120, 120, 120], widths=1.0)
            self.rec.log(f"plots/{key}/{leaf}", style, static=True)

    def _reference_lines(self, times: np.ndarray) -> None:
        """The reference levels at ``times`` (a line drawn as far as the data: a point past
        the last tick would move a following cursor there)."""
        index = rr.TimeColumn(TIMELINE, duration=times)
        for key, leaf, _, value in REFERENCE_LINES:
            level = np.full(len(times), float(value(self.cfg)))
            self.rec.send_columns(
                f"plots/{key}/{leaf}", indexes=[index], columns=rr.Scalars.columns(scalars=level)
            )

    # ---- per tick -----------------------------------------------------------------------
    def write(self, record: Record) -> None:
        row = row_of(record)
        if row is not None:
            self.add(row)

    def add(self, row: Row) -> None:
        """A row of rerun_rows.row_of."""
        kind = row[0]
        if kind == "tick":
            self.t.append(row[1][0])
            for column, v in zip(self.tick.values(), row[1]):
                column.append(v)
        elif kind == "truth":  # written after its tick's row
            for column, v in zip(self.truth.values(), row[1]):
                column.append(v)
            if self.flush_every_s and time.perf_counter() - self.last_flush >= self.flush_every_s:
                self._flush()
                self.last_flush = time.perf_counter()
        elif kind == "tf":
            t = row[1]
            for child, p, q in row[2]:
                self.tf[child].append((t, p, q))
        else:
            self._record(row[1])

    def _record(self, record: Image | Event) -> None:
        if isinstance(record, Image):
            self.rec.set_time(TIMELINE, duration=record.t)
            self.rec.log(
                "world/camera/image",
                rr.EncodedImage(contents=record.data, media_type=f"image/{record.fmt}"),
            )
        else:
            if record.event == "learning_window_frozen":
                self.frozen.append(record.t)
            self.rec.set_time(TIMELINE, duration=record.t)
            level = "WARN" if record.event == "target_lost" else "INFO"
            self.rec.log("events", rr.TextLog(f"{record.event}: {record.detail}", level=level))

    # ---- flush everything as columns ----------------------------------------------------
    def _scalars(self, entity: str, values) -> None:
        self.rec.send_columns(
            entity,
            indexes=[self._time],
            columns=rr.Scalars.columns(scalars=np.asarray(values, float)),
        )

    def end_data(self) -> None:
        """Every tick is in: send the rest, the paths and the marks (close does it if not)."""
        if not self.ended:
            self._flush()
            if self.sent:
                self._paths_and_marks()
            self.ended = True

    def results(self, metrics: dict) -> None:
        """The results panel: the run's metrics beside the paper's values."""
        text = results_markdown(metrics)
        self.rec.log(RESULTS, rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN), static=True)

    def close(self) -> None:
        self.end_data()
        try:
            self.rec.flush(timeout_sec=self.close_timeout_s)
        except Exception as exc:  # rerun-sdk raises a plain error on timeout
            raise TimeoutError(f"not everything could be sent ({exc})") from exc
        self.rec.disconnect()

    def _paths_and_marks(self) -> None:
        """The paths of Q_e so far and the marks of the times passed (each once): at the end
        of a recording's file, after every flush of a live one."""
        tk = {k: np.concatenate(v) for k, v in self.sent_tick.items()}
        gt = {k: np.concatenate(v) for k, v in self.sent_truth.items()}
        self._marks(plot_values(tk, gt))
        for entity, key, color in (
            ("actual", "x_base", MEASURED),
            ("desired", "x_d_base", DESIRED),
        ):
            path = rr.LineStrips3D([gt[key]], colors=color, radii=0.002)
            self.rec.log(f"world/paths/{entity}", path, static=True)

    def _flush(self) -> None:
        """Send the ticks and transforms buffered since the last flush, as columns."""
        a, b = self.sent, len(self.t)
        if b > a and len(self.truth["t"]) >= b:
            tk: dict[str, np.ndarray] = {}  # each value converted once, kept for close()
            gt: dict[str, np.ndarray] = {}
            for kept, sent, out in (
                (self.tick, self.sent_tick, tk),
                (self.truth, self.sent_truth, gt),
            ):
                for k, v in kept.items():
                    out[k] = np.asarray(v[a:b], float)
                    sent[k].append(out[k])
            self._time = rr.TimeColumn(TIMELINE, duration=np.asarray(self.t[a:b]))
            for entity, values in plot_values(tk, gt).items():
                self._scalars(entity, values)
            sc = self._scalars
            sc("signals/target_visible", tk["target_visible"])
            sc("signals/jp_cond", tk["jp_cond"])
            for name in SIGNALS:
                for i in range(tk[name].shape[1]):
                    sc(f"signals/{name}/{i + 1}", tk[name][:, i])
            self._image_points(tk)
            self._reference_lines(np.unique([self.t[0], self.t[b - 1]]))
            self.sent = b
            if self.connect is not None:
                self._paths_and_marks()
        self._flush_transforms()

    def _marks(self, values: dict[str, np.ndarray]) -> None:
        """Crosses along the bottom of each panel's first series at the freeze of Ψ_e and at each
        sub-task start, and the sub-task starts in the events log."""
        t = np.asarray(self.t[: self.sent])
        starts = [w.t_s for w in self.cfg.trajectory.waypoints[1:-1]]
        for k, s in enumerate(starts):
            if s <= t[-1] and s not in self.started:
                self.started.add(s)
                self.rec.set_time(TIMELINE, duration=s)
                self.rec.log("events", rr.TextLog(f"sub-task {k + 2} starts", level="INFO"))
        for leaf, kind in ((MARKS, self.frozen), (SUBTASK_MARKS, starts)):
            new = [x for x in kind if t[0] <= x <= t[-1] and (leaf, x) not in self.marked]
            self.marked.update((leaf, x) for x in new)
            if not new:
                continue
            at = np.minimum(np.searchsorted(t, np.array(sorted(new))), len(t) - 1)
            index = rr.TimeColumn(TIMELINE, duration=t[at])
            for panel in PANELS.values():
                first = values[f"plots/{panel.key}/{panel.series[0][0]}"]
                finite = first[np.isfinite(first)]
                bottom = np.full(len(at), finite.min() if finite.size else 0.0)
                self.rec.send_columns(
                    f"plots/{panel.key}/{leaf}",
                    indexes=[index],
                    columns=rr.Scalars.columns(scalars=bottom),
                )

    def _image_points(self, tk: dict[str, np.ndarray]) -> None:
        """Measured and desired corners with the tag's outline through them, per tick."""
        n = len(tk["t"])
        for entity, key, color in (("features", "p", MEASURED), ("desired", "p_d", DESIRED)):
            corners = tk[key].reshape(n, 4, 2)
            self.rec.send_columns(
                f"world/camera/image/{entity}",
                indexes=[self._time],
                columns=rr.Points2D.columns(
                    positions=corners.reshape(-1, 2),
                    colors=np.tile(color, (4 * n, 1)),
                    radii=np.full(4 * n, 4.0),
                ).partition([4] * n),
            )
            closed = np.concatenate([corners, corners[:, :1]], axis=1)  # (n, 5, 2)
            self.rec.send_columns(
                f"world/camera/image/{entity}/outline",
                indexes=[self._time],
                columns=rr.LineStrips2D.columns(  # an (n, 5, 2) array: 20× faster than a list
                    strips=closed, colors=np.tile(color, (n, 1))
                ).partition([1] * n),
            )

    def _flush_transforms(self) -> None:
        entities = {"tag": "world/tag", "camera_estimate": "world/camera_estimate"}
        for child, all_poses in self.tf.items():
            if child == "camera" and self.cfg.camera.bump is None:
                continue  # static
            poses, self.tf_sent[child] = all_poses[self.tf_sent[child] :], len(all_poses)
            if not poses:
                continue
            entity = entities.get(child, f"world/{child}" if child == "camera" else None)
            entity = entity or f"world/robot/{child}"
            time = rr.TimeColumn(TIMELINE, duration=np.array([x[0] for x in poses]))
            p = np.array([x[1] for x in poses], float)
            q = np.array([x[2] for x in poses], float)
            self.rec.send_columns(
                entity, indexes=[time], columns=rr.Transform3D.columns(translation=p, quaternion=q)
            )
