"""The world apart from what the controller knows: the controller, the estimators, the
calibration solver and the excitation design cannot reach the simulator's truth — not by
import, not by the types they take, not through any object they are given, and the design's
results do not change when the truth does."""

from __future__ import annotations

import ast
import gc
import inspect
import re
import types

import numpy as np
import pytest
from conftest import ROOT, paper_dict, tiny_dict

from clhbvs.config_io import build_config, load_config
from clhbvs.experiment import ClosedLoop
from clhbvs.recording.records import GroundTruth, TickRecord
from clhbvs.recording.sink import MemorySink
from clhbvs.setup import build_setup

PKG = ROOT / "clhbvs"
# the controller side: what runs on the lab's computer, and what it is built from
KNOWING = [
    "clhbvs.agent",
    "clhbvs.control",
    "clhbvs.measurement",
    "clhbvs.homography",
    "clhbvs.observation",
    "clhbvs.kinematics",
    "clhbvs.lab",
    "clhbvs.supervision",
    "clhbvs.change",
    "clhbvs.feature_filter",
    "clhbvs.trajectory",
    "clhbvs.information",
    "clhbvs.calibration.solve",
    *(f"clhbvs.estimators.{p.stem}" for p in (PKG / "estimators").glob("[!_]*.py")),
    "clhbvs.estimators",
]
# where the truth lives or that can reach it: the world, the simulated plant, cameras and
# arm, pybullet (any client), the config (it holds the true camera), the set-up's builders
WORLD = {
    "clhbvs.world",
    "clhbvs.plant",
    "clhbvs.cameras",
    "clhbvs.robot",
    "clhbvs._pybullet",
    "clhbvs.config",
    "clhbvs.config_io",
    "clhbvs.setup",
    "clhbvs.experiment",
    "clhbvs.calibration.procedure",
    "clhbvs.calibration.cache",
    "clhbvs.arm",
}
WORLD_TYPES = (
    "World",
    "Setup",
    "Plant",
    "Truth",
    "Shot",
    "ExperimentConfig",
    "CameraConfig",
    "RobotConfig",
    "Panda",
    "PinholeView",
)


def _module_path(name: str):
    rel = name.split(".")[1:]
    p = PKG.joinpath(*rel)
    return p / "__init__.py" if p.is_dir() else p.with_suffix(".py")


def _imports(name: str) -> set[str]:
    """Every clhbvs module ``name`` imports (anywhere in the file, type-only included)."""
    tree = ast.parse(_module_path(name).read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("clhbvs"):
            out.add(node.module)
            out |= {f"{node.module}.{a.name}" for a in node.names}
        elif isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.startswith("clhbvs")}
    return {m for m in out if _module_path(m).is_file()}


def test_the_controller_side_imports_nothing_of_the_world():
    for start in KNOWING:
        seen, todo = set(), [start]
        while todo:
            m = todo.pop()
            if m in seen:
                continue
            seen.add(m)
            assert m not in WORLD, f"{start} reaches {m}"
            todo += sorted(_imports(m))


def test_the_controller_side_takes_no_truth_by_type():
    """No function or class of the controller side, nor the calibration solver or the design's
    objective, names a type that holds the truth in its signature."""
    import clhbvs.design as design

    modules = [__import__(m, fromlist=["_"]) for m in KNOWING]
    objs = [
        o
        for mod in modules
        for o in vars(mod).values()
        if getattr(o, "__module__", "") == mod.__name__
    ]
    objs += [design.predicted_crlb, design.feasible]
    checked = 0
    for obj in objs:
        funcs = [obj] if isinstance(obj, types.FunctionType) else []
        if inspect.isclass(obj):
            funcs = [f for f in vars(obj).values() if isinstance(f, types.FunctionType)]
        for f in funcs:
            names = re.findall(r"\w+", " ".join(str(a) for a in f.__annotations__.values()))
            bad = [t for t in WORLD_TYPES if t in names]
            assert not bad, f"{obj.__module__}.{f.__qualname__} takes {bad}"
            checked += 1
    assert checked > 100


def _reachable(root) -> list:
    """Every object reachable from ``root`` through references (modules, classes, functions
    and code not followed: what a component holds, not what it could import)."""
    seen, out, todo = set(), [], [root]
    skip = (types.ModuleType, type, types.FunctionType, types.BuiltinFunctionType, types.CodeType)
    while todo:
        o = todo.pop()
        if id(o) in seen or isinstance(o, skip):
            continue
        seen.add(id(o))
        out.append(o)
        todo += gc.get_referents(o)
    return out


@pytest.fixture(scope="module")
def lab_loop():
    """lab.yaml for 2 s: K̂, the lens estimate and D̂_r differ from the truth, the arm has
    joint offsets and link errors, the tag size and mount errors — every unknown of the truth
    differs from what the lab knows."""
    cfg = load_config(ROOT / "configs" / "lab.yaml", ["duration_s=2.0"])
    S = build_setup(cfg)
    assert S.lab.oracles == ()
    loop = ClosedLoop(cfg, S, MemorySink())
    with loop:
        for k in range(loop.n_ticks):
            loop.step(k)
            loop.advance()
        yield loop, S


@pytest.mark.system
def test_no_truth_is_reachable_from_the_controller(lab_loop):
    """After a run, nothing the agent holds (its estimator, measurer, arm model, lab, …) is a
    world object, a config, or an array equal to a piece of the truth."""
    loop, S = lab_loop
    w = S.world
    truths = {
        "D": w.D,
        "K": w.K,
        "lens": np.array(w.dist),
        "joint offsets": w.joint_offsets,
        "link errors": w.link_errors,
        "tag as mounted": w.T_hand_tag,
        "tag as made": w.P_tag,
        "theta": w.D.reshape(-1)[:11],
    }
    for name, arr in truths.items():  # the lab knows estimates, all different
        assert not np.allclose(arr, 0.0), name
    objs = _reachable(loop.agent)
    ids = {id(o) for o in objs}
    a = loop.agent  # the walk reaches what the agent holds, its reference's arrays included
    held = [a.est, a.arm, a.measurer, a.lab, *a.reference.arrays, *a.desired.arrays]
    assert all(id(o) in ids for o in held) and len(objs) > 500
    for o in objs:
        cls = type(o).__name__
        assert cls not in WORLD_TYPES or (cls == "Panda" and o is not loop.plant.robot), cls
        if isinstance(o, np.ndarray) and o.dtype.kind == "f":
            for name, arr in truths.items():
                assert not (o.shape == arr.shape and np.array_equal(o, arr)), name
    assert loop.agent.arm.client != loop.plant.client


@pytest.mark.system
def test_the_agent_acts_the_same_in_another_world():
    """The controller's commands depend on its readings and the lab's knowledge alone: one
    run's readings, replayed to the agent of a loop whose world (camera, lens, arm) differs,
    give the same commands, bit for bit."""
    cfg = build_config(tiny_dict(), "x")
    S = build_setup(cfg)
    readings, commands = [], []
    with ClosedLoop(cfg, S, MemorySink()) as loop:
        for k in range(60):
            readings.append(loop.plant.sense(k * loop.dt)[0])
            commands.append(loop.agent.act(k, readings[-1]).qd_c.copy())
            loop.plant.actuate(commands[-1])
    with ClosedLoop(cfg, type(S)(_other_world(S.world), S.lab), MemorySink()) as other:
        replayed = [other.agent.act(k, r).qd_c for k, r in enumerate(readings)]
        own = other.plant.sense(0.0)[0].observation.pixels  # its world is another
    assert all(np.array_equal(a, b) for a, b in zip(commands, replayed))
    assert not np.allclose(own, readings[0].observation.pixels, atol=1.0)


def _other_world(w):
    from dataclasses import replace

    from clhbvs.camera import bumped_extrinsics

    D = bumped_extrinsics(w.D, [1.0, -2.0, 0.5], [0.05, -0.03, 0.02])
    K = w.K.copy()
    K[0, 0] *= 1.02
    return replace(
        w, D=D, K=K, dist=(-0.1, 0.05, 0.0, 0.0, 0.0), joint_offsets=w.joint_offsets + 1e-3,
        link_errors=w.link_errors + 1e-3, tag_size=w.tag_size * 1.01,
    )  # fmt: skip


@pytest.mark.system
def test_the_design_is_blind_to_the_truth():
    """The excitation design's objective and its closed-loop check, given one lab and configs
    whose true cameras (placement, K, lens) and arms differ, compute the same numbers and
    simulate the same runs: they read the world only as the lab believes it."""
    from clhbvs.design import Limits, check_runs
    from clhbvs.trajectory import ExcitationConfig

    d = paper_dict()
    d["duration_s"] = 8.0
    cfg = build_config(d, "x")
    lab = build_setup(cfg).lab
    other = dict(d, camera={**d["camera"], "position_m": [1.9, 0.2, 0.8],
                           "K": [[620.0, 0.0, 320.0], [0.0, 615.0, 240.0], [0.0, 0.0, 1.0]],
                           "distortion": [-0.1, 0.05, 0.0, 0.0, 0.0]},
                 robot={**d["robot"], "joint_offset_std_rad": 1e-3})  # fmt: skip
    cfg2 = build_config(other, "y")
    assert cfg2.camera != cfg.camera
    exc = ExcitationConfig(until_s=3.0, position_amplitude_m=[0.05, 0.05, 0.05])
    lim = Limits(check_noise_px=(1.0,), check_seeds=(0,))
    runs = [list(check_runs(c, lab, exc, lim)) for c in (cfg, cfg2)]
    for (wa, ra, sa), (wb, rb, sb) in zip(*runs):
        assert wa == wb and ra.status == rb.status == "completed"
        for kind in (TickRecord, GroundTruth):
            a, b = sa.of(kind), sb.of(kind)
            assert len(a) == len(b) > 100 and all(x == y for x, y in zip(a, b)), kind
