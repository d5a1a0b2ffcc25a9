"""A sweep file: many runs of one base config over a grid and/or random draws.

    base: ../paper.yaml          # relative to the sweep file
    name: monte-carlo
    seed: 0                      # seeds the random draws
    set: [duration_s=100]        # overrides applied to every job
    cases:                       # optional: named override sets, each crossed with the rest
      ideal: [trajectory.desired_through=truth]
      lab: [camera.latency_s=0.05, robot.interface=libfranka]
    effects:                     # optional, instead of cases: effects of the base config in
      latency: [camera.latency_s=0.0]     # order, each with the overrides that switch it off;
      lens: ["camera.distortion=[0, 0, 0, 0, 0]"]   # the cases are "ideal" (all off), then
    detours:                     # "+ latency", "+ lens" … (each on with those before it; the
      untimed: {after: latency, set: [camera.timestamps=false]}   # last is the base itself);
                                 # a detour is the case after its effect, plus its own set
    base_case: ideal             # the name of the case with every effect off
    grid:                        # every combination of the listed values
      camera.pixel_noise_std_px: [0.0, 0.5, 1.0]
    random:                      # n draws, each combined with every grid point
      n: 50
      draws:
        estimator.theta0: {kind: theta_relative_error, low: 0.2, high: 1.0}
        seed: {kind: integer, low: 0, high: 1000000}

Draw kinds: ``uniform`` / ``normal`` (low/high or mean/std; ``size`` for vectors), ``integer``
(low ≤ x < high), ``choice`` (values), ``theta_relative_error`` (θ + ‖θ‖·e·u with e ~ U(low,
high) and u a random unit vector: θ̂(0) at a relative error e from the truth).

A swept estimator option that the job's kind does not have (θ̂(0) drawn for every case, one of
them the calibrated baseline) is left out of that job. Each job's id is a content hash of its
resolved config, so a restarted sweep skips finished jobs and never renumbers.
"""

from __future__ import annotations

import hashlib
import itertools
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, ValidationError, field_validator, model_validator

from clhbvs.config_io import (
    apply_override,
    build_config,
    config_to_yaml,
    parse_yaml,
    read_text,
    resolve_extends,
)
from clhbvs.estimators import ESTIMATORS, options_of
from clhbvs.options import ConfigError
from clhbvs.streams import stream

MAX_JOBS = 100_000  # refused above (the job list is built in memory)
MAX_DRAW_SIZE = 1_000  # a drawn vector's length (θ̂(0) is 11; a config has no longer list)
CONFIRM_JOBS = 2_000  # above this, `clhbvs sweep` asks for --yes
DRAW_KEYS = {  # the keys each draw kind takes (besides kind): (required, optional)
    "uniform": ({"low", "high"}, {"size"}),
    "normal": ({"mean", "std"}, {"size"}),
    "integer": ({"low", "high"}, set()),
    "choice": ({"values"}, set()),
    "theta_relative_error": ({"low", "high"}, set()),
}


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


class Draw(BaseModel):
    """One random draw: ``kind`` and its parameters (DRAW_KEYS)."""

    model_config = ConfigDict(frozen=True, extra="allow")
    kind: str

    @classmethod
    def check(cls, spec: Any, where: str) -> Draw:
        if not isinstance(spec, dict):
            raise ValueError(f"{where}: a mapping with kind: and its parameters, got {spec!r}")
        kind = spec.get("kind")
        if kind not in DRAW_KEYS:
            raise ValueError(f"{where}.kind: unknown kind {kind!r} (one of {', '.join(DRAW_KEYS)})")
        need, may = DRAW_KEYS[kind]
        keys = set(spec) - {"kind"}
        if need - keys or keys - need - may:
            optional = f" and optionally {sorted(may)}" if may else ""
            raise ValueError(
                f"{where}: kind {kind} takes {sorted(need)}{optional}, got {sorted(keys)}"
            )
        for k in need | (keys & may):
            v = spec[k]
            ok = isinstance(v, list) if k == "values" else _is_number(v) and np.isfinite(v)
            if not ok or (k == "values" and not v):
                what = "a non-empty list" if k == "values" else "a finite number"
                raise ValueError(f"{where}.{k}: {what}, got {v!r}")
        if "low" in need and not spec["low"] <= spec["high"]:
            raise ValueError(f"{where}: low ({spec['low']!r}) above high ({spec['high']!r})")
        if kind == "integer" and (
            spec["low"] == spec["high"] or not all(float(spec[k]).is_integer() for k in need)
        ):
            raise ValueError(f"{where}: integer draws need whole low < high, got {spec!r}")
        if kind == "normal" and spec["std"] < 0:
            raise ValueError(f"{where}.std: ≥ 0, got {spec['std']!r}")
        size = spec.get("size")
        if size is not None and not (float(size).is_integer() and 1 <= size <= MAX_DRAW_SIZE):
            raise ValueError(f"{where}.size: a whole number in [1, {MAX_DRAW_SIZE}], got {size!r}")
        return cls(**spec)

    def draw(self, rng: np.random.Generator, theta_true: np.ndarray) -> Any:
        p, kind = self.model_extra or {}, self.kind
        if kind == "integer":
            return int(rng.integers(p["low"], p["high"]))
        if kind == "choice":
            return p["values"][int(rng.integers(len(p["values"])))]
        if kind == "uniform":
            x = rng.uniform(p["low"], p["high"], p.get("size"))
        elif kind == "normal":
            x = rng.normal(p["mean"], p["std"], p.get("size"))
        else:  # theta_relative_error
            e = rng.uniform(p["low"], p["high"])
            u = rng.normal(size=11)
            x = theta_true + np.linalg.norm(theta_true) * e * u / np.linalg.norm(u)
        return x.tolist() if isinstance(x, np.ndarray) else float(x)


class RandomSpec(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")
    n: Any = 0
    draws: Any = None

    @field_validator("n")
    @classmethod
    def _n(cls, n: Any) -> int:
        if not isinstance(n, int) or isinstance(n, bool) or not 0 <= n <= MAX_JOBS:
            raise ValueError(f"random.n: a whole number of draws in [0, {MAX_JOBS}], got {n!r}")
        return n

    @field_validator("draws")
    @classmethod
    def _draws(cls, draws: Any) -> dict[str, Draw]:
        if not isinstance(draws or {}, dict):
            raise ValueError("random.draws: a mapping of dotted.path to a draw")
        return {str(k): Draw.check(v, f"random.draws.{k}") for k, v in (draws or {}).items()}


def _overrides(v: Any, where: str) -> list[str]:
    if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
        raise ValueError(f"{where}: a list of dotted.path=value overrides, got {v!r}")
    return v


def is_sweep_name(name: str) -> bool:
    """A name a sweep directory can take under runs/sweeps/: letters, digits, _ . - (not . or
    ..)."""
    return bool(re.fullmatch(r"[A-Za-z0-9_.-]+", name)) and name not in (".", "..")


def _named_overrides(v: Any, name: str, what: str) -> dict[str, list[str]] | None:
    """``cases`` / ``effects``: None, or a non-empty mapping of names to override lists."""
    if v is None:
        return None
    if not isinstance(v, dict) or not v:
        raise ValueError(f"{name}: {what}")
    names = [str(k) for k in v]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ValueError(f"{name}: {', '.join(map(repr, twice))} named twice (as text and number)")
    return {str(k): _overrides(x, f"{name}.{k}") for k, x in v.items()}


class SweepSpec(BaseModel):
    """The sweep file (module docstring). ``base`` is relative to the file."""

    model_config = ConfigDict(frozen=True, extra="forbid", validate_default=True)
    base: str
    name: str = ""
    seed: Any = 0
    set: Any = []
    cases: Any = None
    effects: Any = None
    detours: Any = None
    base_case: str = "ideal"
    grid: Any = None
    random: RandomSpec | None = None

    @field_validator("name", mode="before")
    @classmethod
    def _name(cls, name: Any) -> str:
        name = "" if name is None else str(name)
        if name and not is_sweep_name(name):
            raise ValueError(f"name: {name!r} must be letters, digits, _ . - (not . or ..)")
        return name

    @field_validator("seed")
    @classmethod
    def _seed(cls, seed: Any) -> int:
        if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
            raise ValueError(f"seed: a whole number ≥ 0, got {seed!r}")
        return seed

    @field_validator("set")
    @classmethod
    def _set(cls, v: Any) -> list[str]:
        return _overrides(v, "set")

    @field_validator("cases")
    @classmethod
    def _cases(cls, cases: Any) -> dict[str, list[str]] | None:
        return _named_overrides(cases, "cases", "a mapping of names to lists of dotted.path=value")

    @field_validator("effects")
    @classmethod
    def _effects(cls, effects: Any) -> dict[str, list[str]] | None:
        what = "a mapping of effect names to the overrides that switch each off"
        return _named_overrides(effects, "effects", what)

    @model_validator(mode="after")
    def _detours(self) -> SweepSpec:
        if self.effects is not None and self.cases is not None:
            raise ValueError("cases, effects: give one (effects make the cases)")
        for name, d in (self.detours or {}).items():
            if self.effects is None:
                raise ValueError(f"detours.{name}: detours need effects")
            if not isinstance(d, dict) or set(d) != {"after", "set"}:
                raise ValueError(f"detours.{name}: a mapping with after: and set:, got {d!r}")
            if d["after"] not in self.effects:
                raise ValueError(
                    f"detours.{name}.after: {d['after']!r} is not one of the effects "
                    f"({', '.join(self.effects)})"
                )
            _overrides(d["set"], f"detours.{name}.set")
        return self

    @model_validator(mode="after")
    def _one_owner_per_field(self) -> SweepSpec:
        """A field set by the cases (or effects, detours) and also swept by the grid or the
        draws: the axis would overwrite the cases' value and the cases be mislabelled."""
        swept = {*(self.grid or {}), *((self.random.draws or {}) if self.random else {})}
        named = {
            **{f"cases.{k}": v for k, v in (self.cases or {}).items()},
            **{f"effects.{k}": v for k, v in (self.effects or {}).items()},
            **{f"detours.{k}.set": d["set"] for k, d in (self.detours or {}).items()},
        }
        for where, overrides in named.items():
            for ov in overrides:
                field = ov.split("=", 1)[0].strip()
                if field in swept:
                    raise ValueError(
                        f"{where}: {field} is swept by the grid or the draws too; set it in "
                        "one place (the axis would overwrite the case's value)"
                    )
        return self

    def case_sets(self) -> dict[str, list[str]] | None:
        """The named override sets of the jobs: ``cases``, or those the effects make."""
        if self.effects is None:
            return self.cases
        names = list(self.effects)

        def off(after: int) -> list[str]:  # every effect after the first `after` switched off
            return [ov for n in names[after:] for ov in self.effects[n]]

        out = {self.base_case: off(0)}
        for i, name in enumerate(names, start=1):
            out[f"+ {name}"] = off(i)
            for detour, d in (self.detours or {}).items():
                if d["after"] == name:
                    out[f"({detour})"] = off(i) + list(d["set"])
        return out

    @field_validator("grid")
    @classmethod
    def _grid(cls, grid: Any) -> dict[str, list]:
        if not isinstance(grid or {}, dict):
            raise ValueError("grid: a mapping of dotted.path to a list of values")
        for axis, values in (grid or {}).items():
            if not isinstance(values, list) or not values:
                raise ValueError(f"grid.{axis}: a non-empty list of values, got {values!r}")
        return dict(grid or {})


def parse_spec(data: Any, path: Path) -> SweepSpec:
    """The sweep file's data as a SweepSpec; ConfigError names the file and the field."""
    if not isinstance(data, dict) or "base" not in data:
        raise ConfigError(f"{path}: a sweep needs `base:` (the config it varies)")
    unknown = set(data) - set(SweepSpec.model_fields)
    if unknown:
        raise ConfigError(f"{path}: unknown field(s) {sorted(unknown)}")
    if isinstance(data.get("random"), dict) and set(data["random"]) - {"n", "draws"}:
        raise ConfigError(f"{path}: random: a mapping with n: and draws:, got {data['random']!r}")
    if data.get("random") is not None and not isinstance(data["random"], dict):
        raise ConfigError(f"{path}: random: a mapping with n: and draws:, got {data['random']!r}")
    try:
        return SweepSpec.model_validate(data)
    except ValidationError as err:
        e = err.errors()[0]
        if e["type"] == "value_error":  # the validators' own messages name the field
            msg = str(e.get("ctx", {}).get("error", e["msg"]))
        else:
            msg = f"{'.'.join(str(p) for p in e['loc'])}: {e['msg']}"
        raise ConfigError(f"{path}: {msg}") from None


@dataclass(frozen=True)
class Job:
    id: str
    overrides: dict[str, Any]  # the swept values (dotted path → value)
    config: dict  # the resolved config as plain data


def _yaml_value(v: Any) -> str:
    return yaml.safe_dump(v, default_flow_style=True, width=10**6).strip().removesuffix("...")


def _foreign_option(data: dict, path: str) -> bool:
    """Whether ``path`` is an estimator option of another kind than the job's (a draw of θ̂(0)
    crossed with the calibrated baseline's case, which has none): such a value is not applied."""
    parts = path.split(".")
    if len(parts) < 2 or parts[0] != "estimator" or parts[1] == "kind":
        return False
    kind = str(data.get("estimator", {}).get("kind", "composite"))
    if kind not in ESTIMATORS or parts[1] in options_of(kind):
        return False
    return any(parts[1] in options_of(k) for k in ESTIMATORS)


def _count(spec: SweepSpec) -> float:
    n = spec.random.n if spec.random else 0
    sets = spec.case_sets()
    cases = len(sets) if sets else 1
    return cases * max(1, n) * float(np.prod([len(v) for v in spec.grid.values()], dtype=float))


def load_sweep(path: str | Path, confirm_above: int | None = None) -> tuple[SweepSpec, list[Job]]:
    """The sweep spec and its jobs (deterministic: the same file gives the same jobs). More
    than MAX_JOBS jobs, or than ``confirm_above``, are refused before any is built."""
    from clhbvs.camera import theta_from_D
    from clhbvs.setup import build_world

    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: sweep file not found")
    spec = parse_spec(parse_yaml(read_text(path), str(path)), path)
    base_path = (path.parent / spec.base).resolve()
    if not base_path.is_file():
        raise ConfigError(f"{path}: base: {base_path} not found")
    base = resolve_extends(parse_yaml(read_text(base_path), str(base_path)), base_path)
    for ov in spec.set:
        base = apply_override(base, ov)
    base_cfg = build_config(base, str(base_path))
    count = _count(spec)
    if count > MAX_JOBS:
        raise ConfigError(
            f"{path}: {count:.3g} jobs (cases × grid × random.n), more than {MAX_JOBS:,}: "
            "split the sweep"
        )
    if confirm_above is not None and count > confirm_above:
        raise ConfigError(
            f"{path}: {count:.0f} jobs (cases × grid × random.n), more than {confirm_above:,}: "
            "pass --yes to run them"
        )
    theta_true = theta_from_D(build_world(base_cfg).D)
    return spec, _jobs(spec, path, base, base_cfg.name, theta_true)


def _jobs(spec: SweepSpec, path: Path, base: dict, base_name: str, theta_true) -> list[Job]:
    axes = list(spec.grid)
    points = [dict(zip(axes, combo)) for combo in itertools.product(*(spec.grid[a] for a in axes))]
    rng = stream("sweep_draws", spec.seed)
    rand = spec.random or RandomSpec()
    draws_spec: dict[str, Draw] = rand.draws or {}
    draws = [
        {p: d.draw(rng, theta_true) for p, d in draws_spec.items()} for _ in range(rand.n)
    ] or [{}]
    jobs, seen = [], set()
    for case, case_sets in (spec.case_sets() or {"": []}).items():
        case_base = base
        for ov in case_sets:
            case_base = apply_override(case_base, ov)
        for point in points:
            for draw in draws:
                overrides = {**point, **draw}
                data = case_base
                for k, v in overrides.items():
                    if not _foreign_option(data, k):
                        data = apply_override(data, f"{k}={_yaml_value(v)}")
                data = {**data, "name": spec.name or base_name}
                label = f"{path} (job {overrides}{f', case {case}' if case else ''})"
                cfg = build_config(data, label)
                # a case is part of the job's identity: two cases may resolve alike
                text = (f"case: {case}\n" if case else "") + config_to_yaml(cfg)
                job_id = hashlib.sha256(text.encode()).hexdigest()[:12]
                if job_id in seen:
                    continue
                seen.add(job_id)
                if case:
                    overrides = {"case": case, **overrides}
                jobs.append(Job(job_id, overrides, cfg.model_dump(mode="json")))
    return jobs
