"""The Panda's URDF as pybullet loads it: pybullet_data's file without its visual and collision
shapes, nominal or as built (each joint's origin moved by the arm's link errors).

Nothing collides in the simulation (there is nothing else, self-collision is off) and the inertia
is the file's, so removing the shapes leaves the dynamics and kinematics the same bits, and the
file loads in < 1 ms instead of 75–200 ms (the meshes). Files are written once into the temporary
directory, named by their content's hash.
"""

from __future__ import annotations

import hashlib
import os
import re
import tempfile
import xml.etree.ElementTree as ET
from functools import lru_cache
from pathlib import Path

import numpy as np

URDF = "franka_panda/panda.urdf"  # in pybullet_data
BASE, HAND = "panda_link0", "panda_hand"


def _source() -> str:
    import pybullet_data  # the data files only: no pybullet

    return (Path(pybullet_data.getDataPath()) / URDF).read_text(encoding="utf-8")


@lru_cache(maxsize=1)
def _nominal_text() -> str:
    return re.sub(r"<(visual|collision)>.*?</\1>", "", _source(), flags=re.S)


def chain_joint_names() -> list[str]:
    """The joints from the base to the hand, in order (7 revolute, then 2 fixed)."""
    root = ET.fromstring(_nominal_text())
    by_child = {j.find("child").get("link"): j for j in root.iter("joint")}  # type: ignore[union-attr]
    names, link = [], HAND
    while link != BASE:
        j = by_child[link]
        names.append(j.get("name", ""))
        link = j.find("parent").get("link", "")  # type: ignore[union-attr]
    return names[::-1]


N_LINKS = 9  # joint origins from the base to the hand a link error moves


def _write(text: str) -> str:
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    path = Path(tempfile.gettempdir()) / f"clhbvs-panda-{digest}.urdf"
    if not path.is_file():
        tmp = path.with_name(f".{path.name}.{os.getpid()}")
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)  # atomic: concurrent workers write the same bytes
    return str(path)


@lru_cache(maxsize=8)
def _as_built(errors: tuple[float, ...]) -> str:
    root = ET.fromstring(_nominal_text())
    joints = {j.get("name"): j for j in root.iter("joint")}
    for name, d in zip(chain_joint_names(), np.reshape(errors, (N_LINKS, 3))):
        origin = joints[name].find("origin")
        assert origin is not None
        xyz = np.array([float(v) for v in origin.get("xyz", "0 0 0").split()]) + d
        origin.set("xyz", " ".join(repr(float(v)) for v in xyz))
    return _write(ET.tostring(root, encoding="unicode"))


def panda_urdf(link_errors: np.ndarray | None = None) -> str:
    """The path of the Panda's URDF to load: nominal, or with each joint origin of the chain
    (N_LINKS, base to hand) moved by ``link_errors`` (N_LINKS, 3) m, in its parent link's frame."""
    if link_errors is None or not np.any(link_errors):
        return _write(_nominal_text())
    return _as_built(tuple(float(v) for v in np.ravel(link_errors)))
