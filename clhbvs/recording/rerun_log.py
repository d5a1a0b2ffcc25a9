"""The Rerun recording of a run (``recording.rrd``): explicit RecordingStream, batched columns.

Entities (timeline ``sim_time``):

* ``world/robot/<link>``: the Panda's link frames (per tick) with their meshes from pybullet_data;
* ``world/tag``: the tag frame (per tick) with the plate and its feature points Q_1..Q_4;
* ``world/camera`` (true pose, static) and ``world/camera/image``: Pinhole from K, the camera
  image (rendered model) or nothing (ideal model); ``…/image/features`` (measured),
  ``…/image/desired`` and ``…/image/reference`` points;
* ``world/camera_estimate``: the camera where θ̂ places it, a ghost frustum converging on the
  true one;
* ``world/paths/actual``, ``world/paths/desired``: the paths of Q_e;
* ``plots/<panel>/<series>``: the Fig. 4 panels and the learning signals.

Scalars are buffered and sent with ``send_columns`` when the run ends (per-sample ``log`` would
cost ≈ 100 µs each); only images are logged as they come.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np
import pybullet_data
import rerun as rr
import rerun.blueprint as rrb

from clhbvs.camera import camera_centre
from clhbvs.frames import rpy_to_matrix
from clhbvs.recording.records import Event, GroundTruth, Image, Record, TickRecord, Transforms
from clhbvs.recording.sink import Sink

TIMELINE = "sim_time"

# panel → title: the blueprint's time-series views (Fig. 4 (a)–(h) and the learning signals)
PANELS: dict[str, str] = {
    "pixels": "(a) pixel tracking of Q_e",
    "pixel_error": "(b) pixel errors e_v1, e_v2",
    "depth_ratio_error": "(c) |e_v3|",
    "rotation_error": "(d) ‖e_ω‖",
    "theta_error_1_6": "(e) θ̃_1 … θ̃_6",
    "theta_error_7_11": "(f) θ̃_7 … θ̃_11",
    "depth": "(g) ẑ, z, z_d",
    "torque": "(h) τ",
    "excitation": "λ_min(Ψ_e)",
    "prediction_error": "‖ε_p‖: θ̂ and calibrated θ̂_r",
    "theta_rel_error": "‖θ̃‖/‖θ‖",
}


def robot_visuals(urdf: str = "franka_panda/panda.urdf") -> list[tuple[str, str, np.ndarray]]:
    """(link name, mesh file, T_link_visual (4, 4)) of each visual mesh of the URDF, read from
    the file itself (loading it into pybullet just for this costs ≈ 70 ms a run)."""
    import xml.etree.ElementTree as ET

    path = Path(pybullet_data.getDataPath()) / urdf
    out = []
    for link in ET.parse(path).getroot().iter("link"):
        for visual in link.iter("visual"):
            mesh = visual.find("geometry/mesh")
            if mesh is None:
                continue
            origin = visual.find("origin")
            T = np.eye(4)
            if origin is not None:
                T[:3, 3] = [float(v) for v in origin.get("xyz", "0 0 0").split()]
                T[:3, :3] = rpy_to_matrix(*(float(v) for v in origin.get("rpy", "0 0 0").split()))
            mesh_file = path.parent / mesh.get("filename").split("://")[-1]  # package:// → here
            out.append((link.get("name"), str(mesh_file), T))
    return out


def blueprint_views() -> list[tuple[str, str, str]]:
    """(kind, name, origin) of every view of the blueprint, laid out like the paper's Fig. 4."""
    return [("3d", "3-D scene", "world"), ("2d", "camera image", "world/camera/image")] + [
        ("series", title, f"plots/{key}") for key, title in PANELS.items()
    ]


def make_blueprint() -> rrb.Blueprint:
    views = blueprint_views()
    spatial = [
        rrb.Spatial3DView(origin=o, name=n) if k == "3d" else rrb.Spatial2DView(origin=o, name=n)
        for k, n, o in views
        if k != "series"
    ]
    series = [rrb.TimeSeriesView(origin=o, name=n) for k, n, o in views if k == "series"]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(*spatial, row_shares=[3, 2]),
            rrb.Grid(*series, grid_columns=2),
            column_shares=[2, 3],
        ),
        collapse_panels=True,
    )


class RerunRecorder(Sink):
    def __init__(self, path: str | Path, cfg, setup, recording_id: str):
        self.rec = rr.RecordingStream("clhbvs", recording_id=recording_id)
        self.rec.save(str(path))
        self.cfg, self.S = cfg, setup
        self.t: list[float] = []
        self.tick: dict[str, list] = defaultdict(list)
        self.truth: dict[str, list] = defaultdict(list)
        self.tf: dict[str, list] = defaultdict(list)
        self._log_static()

    # ---- static scene -------------------------------------------------------------------
    def _log_static(self) -> None:
        self.rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        self._log_robot()
        self._log_cameras()
        self._log_tag()
        self._send_blueprint()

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
            image_from_camera=self.S.K,
            width=c.width_px,
            height=c.height_px,
            camera_xyz=rr.ViewCoordinates.RDF,
            image_plane_distance=0.3,
            **style,
        )

    def _log_cameras(self) -> None:
        """The true camera (static), the θ̂ ghost's frustum and the reference points p_ri."""
        rec, S = self.rec, self.S
        R_base_cam = S.D_true[:, :3].T
        pose = rr.Transform3D(translation=camera_centre(S.D_true), mat3x3=R_base_cam)
        rec.log("world/camera", pose, static=True)
        rec.log("world/camera/image", self._pinhole(), static=True)
        ghost = self._pinhole(color=[255, 160, 0, 160])
        rec.log("world/camera_estimate/image", ghost, static=True)
        labels = [f"Q_r{i + 1}" for i in range(len(S.p_ref))]
        ref = rr.Points2D(S.p_ref, radii=2.0, colors=[120, 120, 255], labels=labels)
        rec.log("world/camera/image/reference", ref, static=True)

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
        labels = [f"Q_{i + 1}" for i in range(4)]
        points = rr.Points3D(self.S.P_tag, radii=0.006, colors=[255, 40, 40], labels=labels)
        self.rec.log("world/tag/features", points, static=True)

    def _send_blueprint(self) -> None:
        self.rec.send_blueprint(make_blueprint())

    # ---- per tick -----------------------------------------------------------------------
    def write(self, record: Record) -> None:
        kind = type(record)
        if kind is TickRecord:
            self.t.append(record.t)
            for k, v in vars(record).items():
                self.tick[k].append(v)
        elif kind is GroundTruth:
            for k, v in vars(record).items():
                self.truth[k].append(v)
        elif kind is Transforms:
            for _parent, child, p, q in record.frames:
                self.tf[child].append((record.t, p, q))
        elif kind is Image:
            self.rec.set_time(TIMELINE, duration=record.t)
            self.rec.log(
                "world/camera/image",
                rr.EncodedImage(contents=record.data, media_type=f"image/{record.fmt}"),
            )
        elif kind is Event:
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

    def close(self) -> None:
        if self.t:
            self._flush_ticks()
        if self.tf:
            self._flush_transforms()
        self.rec.flush()
        self.rec.disconnect()

    def _flush_ticks(self) -> None:
        tk = {k: np.asarray(v, float) for k, v in self.tick.items()}
        gt = {k: np.asarray(v, float) for k, v in self.truth.items()}
        n = len(self.t)
        self._time = rr.TimeColumn(TIMELINE, duration=np.asarray(self.t))
        sc = self._scalars
        sc("plots/pixels/u", tk["p"][:, 0])
        sc("plots/pixels/v", tk["p"][:, 1])
        sc("plots/pixels/u_d", tk["p_d"][:, 0])
        sc("plots/pixels/v_d", tk["p_d"][:, 1])
        sc("plots/pixel_error/e_v1", tk["e_v"][:, 0])
        sc("plots/pixel_error/e_v2", tk["e_v"][:, 1])
        sc("plots/depth_ratio_error/abs_e_v3", np.abs(tk["e_v"][:, 2]))
        sc("plots/rotation_error/norm_e_w", np.linalg.norm(tk["e_w"], axis=1))
        err = tk["theta_hat"] - gt["theta"]
        for i in range(11):
            sc(f"plots/theta_error_{'1_6' if i < 6 else '7_11'}/theta_{i + 1}", err[:, i])
        sc("plots/depth/z_hat", tk["z_hat"])
        sc("plots/depth/z", gt["z"])
        sc("plots/depth/z_d", tk["z_d"])
        for i in range(tk["tau"].shape[1]):
            sc(f"plots/torque/tau_{i + 1}", tk["tau"][:, i])
        sc("plots/excitation/psi_min_eig", tk["psi_min_eig"])
        sc("plots/prediction_error/eps_p", np.linalg.norm(tk["eps_p"], axis=1))
        sc("plots/prediction_error/eps_p_ref", np.linalg.norm(tk["eps_p_ref"], axis=1))
        rel = np.linalg.norm(err, axis=1) / np.linalg.norm(gt["theta"], axis=1)
        sc("plots/theta_rel_error/theta_rel_error", rel)
        sc("signals/target_visible", tk["target_visible"])
        sc("signals/jp_cond", tk["jp_cond"])
        for name in ("q", "qd", "qd_c", "xi"):
            for i in range(tk[name].shape[1]):
                sc(f"signals/{name}/{i + 1}", tk[name][:, i])
        # image-plane points: measured (all four), desired, as 4-point batches per tick
        for entity, key, color in (
            ("features", "p", [255, 40, 40]),
            ("desired", "p_d", [40, 220, 40]),
        ):
            self.rec.send_columns(
                f"world/camera/image/{entity}",
                indexes=[self._time],
                columns=rr.Points2D.columns(
                    positions=tk[key].reshape(-1, 2),
                    colors=np.tile(color, (4 * n, 1)),
                    radii=np.full(4 * n, 2.5),
                ).partition([4] * n),
            )
        self.rec.log(
            "world/paths/actual",
            rr.LineStrips3D([gt["x_base"]], colors=[255, 60, 60], radii=0.002),
            static=True,
        )
        self.rec.log(
            "world/paths/desired",
            rr.LineStrips3D([gt["x_d_base"]], colors=[60, 200, 60], radii=0.002),
            static=True,
        )

    def _flush_transforms(self) -> None:
        entities = {"tag": "world/tag", "camera_estimate": "world/camera_estimate"}
        for child, poses in self.tf.items():
            if child == "camera":
                continue  # static
            entity = entities.get(child, f"world/robot/{child}")
            time = rr.TimeColumn(TIMELINE, duration=np.array([x[0] for x in poses]))
            p = np.array([x[1] for x in poses], float)
            q = np.array([x[2] for x in poses], float)
            self.rec.send_columns(
                entity, indexes=[time], columns=rr.Transform3D.columns(translation=p, quaternion=q)
            )
