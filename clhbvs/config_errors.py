"""What a config error says: the field path, the value given, and the field meant (did you mean)
from the schema's paths; a sweep file given where a config is expected is named as one."""

from __future__ import annotations

import difflib
from functools import cache
from typing import Any

from pydantic import BaseModel, ValidationError

SWEEP_KEYS = {"base", "grid", "random", "cases", "effects", "detours"}


@cache
def _paths(root: type[BaseModel]) -> dict[str, list[str]]:
    """Every field's dotted path (list indices left out) → the estimator kinds that have it."""
    from clhbvs.config_docs import field_rows

    return {path: kinds for path, _, _, _, kinds in field_rows(root)}


def _shown(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "…"


def did_you_mean(loc: list[str], root: type[BaseModel]) -> str:
    """The field an unknown one at ``loc`` most likely meant ('' when none is close): a
    neighbour of a close name, or a field of that name elsewhere (a top-level ``kappa`` is
    ``estimator.kappa``)."""
    paths = _paths(root)
    bad = [p for p in loc if not p.isdigit()]
    parent, leaf = ".".join(bad[:-1]), bad[-1]
    siblings = [p.rsplit(".", 1)[-1] for p in paths if p.rpartition(".")[0] == parent]
    close = difflib.get_close_matches(leaf, siblings, n=1, cutoff=0.7)
    if close:
        return ".".join([*loc[:-1], close[0]])  # list indices kept
    elsewhere = [p for p in paths if p.rsplit(".", 1)[-1] == leaf]
    if elsewhere:
        return elsewhere[0]
    leaves = {p.rsplit(".", 1)[-1]: p for p in paths}
    close = difflib.get_close_matches(leaf, list(leaves), n=1, cutoff=0.8)
    return leaves[close[0]] if close else ""


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _kinds_with(path: str, root: type[BaseModel]) -> list[str]:
    return _paths(root).get(path, [])


def format_validation_error(
    err: ValidationError, source: str, root: type[BaseModel], kinds: tuple[str, ...]
) -> str:
    """One line a problem: the field path, what is wrong, the value given and, for an unknown
    field, the field meant among ``root``'s. ``kinds``: the estimator kinds (the union's
    tags)."""
    lines = [f"{source}: invalid configuration"]
    for e in err.errors():
        loc = [str(p) for p in e["loc"]]
        kind = None
        if len(loc) >= 2 and loc[0] == "estimator" and loc[1] in kinds:
            kind = loc.pop(1)  # the union's tag: the kind the section was read as
        path = ".".join(loc) or "(top level)"
        msg = e["msg"]
        given = e.get("input")
        if e["type"] == "missing":
            msg = "required field is missing"
        elif e["type"] == "extra_forbidden":
            msg = "unknown field"
            others = _kinds_with(".".join(p for p in loc if not p.isdigit()), root)
            if kind and others:
                msg += f" (an option of estimator kind {', '.join(others)}, not of {kind})"
            else:
                msg += f" (not an option of estimator kind {kind})" if kind else ""
                meant = did_you_mean(loc, root)
                msg += f"; did you mean {meant}?" if meant else ""
            msg += f" (given {_shown(given)})" if not isinstance(given, dict) else ""
        elif e["type"] == "union_tag_invalid":
            path += ".kind"
            msg = "Input should be " + " or ".join(repr(k) for k in kinds)
        elif not isinstance(given, dict | list):
            msg += f" (given {_shown(given)})"
            if isinstance(given, str) and _is_number(given):
                msg += (
                    ": a number in quotes is text (and YAML 1.1 readers take 1e-3 for text "
                    "too); write it unquoted, with a dot if it must be read by YAML 1.1 (1.0e-3)"
                )
        lines.append(f"  {path}: {msg}")
    return "\n".join(lines)


def sweep_file_hint(data: Any, source: str) -> str | None:
    """The error for a sweep file given as a config (its keys say so), else None."""
    if isinstance(data, dict) and "base" in data and SWEEP_KEYS & (set(data) - {"base"}):
        return (
            f"{source} is a sweep file (it has {', '.join(sorted(SWEEP_KEYS & set(data)))}), "
            f"not a config: run it with `clhbvs sweep {source}`, or give its base config"
        )
    return None
