"""The Panda's visual meshes as its URDF places them on its links (Rerun's and Foxglove's 3-D
scene)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pybullet_data

from clhbvs.frames import rpy_to_matrix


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
            mesh_file = path.parent / mesh.get("filename", "").split("://")[-1]  # package://
            out.append((link.get("name", ""), str(mesh_file), T))
    return out
