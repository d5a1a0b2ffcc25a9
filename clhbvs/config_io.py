"""Configs in and out: YAML (strict: duplicate keys and YAML-1.1 octals refused) to the frozen
models of config.py, ``extends:`` (a config by difference from another), ``--set`` overrides,
validation errors that name the field path or the file, and the resolved config back to YAML.

A section told apart by its kind (``estimator``) is switched as a Hydra config group is: when
an override or an extending config sets another ``estimator.kind``, the options the new kind
shares are kept and the others dropped.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from clhbvs.config import ExperimentConfig, config_to_yaml
from clhbvs.config_errors import format_validation_error, sweep_file_hint
from clhbvs.estimators import ESTIMATORS, options_of, switch_kind
from clhbvs.options import ConfigError
from clhbvs.yaml_io import parse_yaml, read_text

__all__ = [
    "ConfigError",
    "apply_override",
    "build_config",
    "config_to_yaml",
    "load_config",
    "parse_yaml",
    "read_text",
    "run_config",
]


def _reject_nonfinite(obj: Any, path: str, source: str) -> None:
    if isinstance(obj, float) and not math.isfinite(obj):
        raise ConfigError(f"{source}: {path or '(top level)'}: {obj!r} is not a finite number")
    if isinstance(obj, dict):
        for k, v in obj.items():
            _reject_nonfinite(v, f"{path}.{k}" if path else str(k), source)
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            _reject_nonfinite(v, f"{path}.{i}", source)


def _list_index(node: list, k: str, path: str, parent: list[str]) -> None:
    """``k`` must index the list ``node`` (at ``parent``): a clear error otherwise."""
    if not (k.isdigit() and int(k) < len(node)):
        where, n = ".".join(parent), len(node)
        raise ConfigError(
            f"--set {path}: {where} is a list of {n}; {k!r} is not an index 0–{n - 1}"
        )


def apply_override(data: dict, assignment: str) -> dict:
    """Apply one ``dotted.path=value`` (value parsed as YAML) to a nested dict (copy)."""
    if "=" not in assignment:
        raise ConfigError(f"--set {assignment!r}: expected dotted.path=value")
    path, raw = assignment.split("=", 1)
    keys = path.strip().split(".")
    if not all(keys):
        raise ConfigError(f"--set {assignment!r}: empty field name in {path!r}")
    value = parse_yaml(raw, f"--set {path}")
    out = _deep_copy(data)
    node: Any = out
    for i, k in enumerate(keys[:-1]):
        if isinstance(node, list):
            _list_index(node, k, path, keys[:i])
            node = node[int(k)]
            continue
        if not isinstance(node, dict):
            raise ConfigError(f"--set {path}: {'.'.join(keys[: i + 1])} is not a section")
        node = node.setdefault(k, {})
    last = keys[-1]
    switch = keys == ["estimator", "kind"] and isinstance(node, dict) and node.get(last) != value
    if isinstance(node, list):
        _list_index(node, last, path, keys[:-1])
        node[int(last)] = value
    elif isinstance(node, dict):
        node[last] = value
    else:
        raise ConfigError(f"--set {path}: {'.'.join(keys[:-1])} is not a section")
    if switch and isinstance(value, str):  # another kind: its options, not the old kind's
        out["estimator"] = switch_kind(out["estimator"], value)
    return out


def merge(base: Any, child: Any) -> Any:
    """``child`` over ``base``: mappings merged key by key (recursively), anything else
    replaced; an estimator section of another kind switches the base's first."""
    if not (isinstance(base, dict) and isinstance(child, dict)):
        return _deep_copy(child)
    out = _deep_copy(base)
    for k, v in child.items():
        b = out.get(k)
        if k == "estimator" and isinstance(b, dict) and isinstance(v, dict) and "kind" in v:
            b = switch_kind(b, v["kind"]) if v["kind"] != b.get("kind") else b
        out[k] = merge(b, v) if k in out else _deep_copy(v)
    return out


MAX_EXTENDS = 8  # configs in one chain of extends


def resolve_extends(data: Any, path: Path, chain: tuple[Path, ...] = ()) -> Any:
    """The config ``data`` read from ``path`` with its ``extends:`` chain merged in (a base path
    relative to the extending file)."""
    if not isinstance(data, dict) or "extends" not in data:
        return data
    base_ref = data["extends"]
    if not isinstance(base_ref, str) or not base_ref:
        raise ConfigError(f"{path}: extends: the path of a config, got {base_ref!r}")
    base_path = (path.parent / base_ref).resolve()
    chain = (*chain, path.resolve())
    if base_path in chain:
        loop = " → ".join(str(p) for p in (*chain, base_path))
        raise ConfigError(f"{path}: extends: a loop ({loop})")
    if len(chain) >= MAX_EXTENDS:
        raise ConfigError(f"{path}: extends: more than {MAX_EXTENDS} configs in one chain")
    if not base_path.is_file():
        raise ConfigError(f"{path}: extends: {base_path} not found")
    base = parse_yaml(read_text(base_path), str(base_path))
    base = resolve_extends(base, base_path, chain)
    if not isinstance(base, dict):
        raise ConfigError(f"{base_path}: the top level must be a mapping of fields")
    return merge(base, {k: v for k, v in data.items() if k != "extends"})


def _deep_copy(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _deep_copy(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_deep_copy(v) for v in obj]
    return obj


def build_config(data: Any, source: str) -> ExperimentConfig:
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: the top level must be a mapping of fields")
    _reject_nonfinite(data, "", source)
    try:
        return ExperimentConfig.model_validate(data)
    except ValidationError as err:
        raise ConfigError(
            format_validation_error(err, source, ExperimentConfig, tuple(ESTIMATORS))
        ) from None


# Fields whose default changed after runs were made: a run directory's config.yaml that lacks
# one was made with the old behaviour (see run_config).
LEGACY_DEFAULTS: dict[tuple[str, ...], Any] = {
    ("trajectory", "desired_through"): "truth",  # runs made before the field: the truth made p_d
    ("trajectory", "orientation_from"): "truth",  # … the true camera oriented the path
    ("trajectory", "reference_image"): "exact",  # … p_ref was the exact projection
}


def _own_options_only(est: Any) -> Any:
    """An estimator section of a run made when every kind's options were in one section: the
    options of other kinds dropped (they had no effect on this kind)."""
    if not isinstance(est, dict) or est.get("kind", "composite") not in ESTIMATORS:
        return est
    mine = options_of(est.get("kind", "composite"))
    others = set().union(*(options_of(k) for k in ESTIMATORS)) - mine
    return {k: v for k, v in est.items() if k not in others}


def run_config(data: Any, source: str) -> ExperimentConfig:
    """The config of an existing run directory: ``build_config`` after filling each field of
    LEGACY_DEFAULTS that the file lacks with the value the run was made with, and dropping the
    other kinds' options of an estimator section written before each kind owned its own."""
    if isinstance(data, dict):
        data = _deep_copy(data)
        for path, value in LEGACY_DEFAULTS.items():
            node = data
            for key in path[:-1]:
                node = node.setdefault(key, {}) if isinstance(node, dict) else None
            if isinstance(node, dict) and path[-1] not in node:
                node[path[-1]] = value
        if "estimator" in data:
            data["estimator"] = _own_options_only(data["estimator"])
    with warnings.catch_warnings():  # an old run may use a since-renamed spelling: no nagging
        warnings.simplefilter("ignore", FutureWarning)
        return build_config(data, source)


def load_config(path: str | Path, overrides: list[str] | None = None) -> ExperimentConfig:
    """Load a YAML config and apply ``--set`` overrides; raises ConfigError naming the problem."""
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"{path}: a directory, not a config file (give a .yaml file in it)")
    if not path.is_file():
        raise ConfigError(f"{path}: config file not found")
    raw = parse_yaml(read_text(path), str(path))
    hint = sweep_file_hint(raw, str(path))
    if hint:
        raise ConfigError(hint)
    data = resolve_extends(raw, path)
    for ov in overrides or []:
        data = apply_override(data, ov)
    source = str(path) + (" (with --set overrides)" if overrides else "")
    return build_config(data, source)
