"""What every config field means, read from the fields' own descriptions (``Field(description=…)``
beside the code each section configures): the JSON Schema (``clhbvs config schema``,
configs/schema.json, editors' hover help) and the table of docs/configuration.md (``clhbvs config
table``)."""

from __future__ import annotations

import json
import typing
from typing import Any

from pydantic import BaseModel

SCHEMA_DIALECT = "https://json-schema.org/draft/2020-12/schema"
EXTENDS_DOC = (
    "the config this one states its difference from (a path relative to this file): its "
    "fields are merged in, this file's win; a run directory keeps the fully resolved config"
)


def submodels(annotation: Any) -> list[type[BaseModel]]:
    """The pydantic models inside a field's annotation (Optional, unions, lists, Annotated)."""
    out = [a for arg in typing.get_args(annotation) for a in submodels(arg)]
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        out.append(annotation)
    return out


def _kind(model: type[BaseModel]) -> str | None:
    """The tag of a member of a union told apart by ``kind`` (None for other models)."""
    f = model.model_fields.get("kind")
    args = typing.get_args(f.annotation) if f is not None else ()
    return str(args[0]) if len(args) == 1 else None


def field_rows(root: type[BaseModel]) -> list[tuple[str, type[BaseModel], str, Any, list[str]]]:
    """(dotted path, model, field, default, kinds) of every field, depth first. A model used in
    several places (Waypoint) is listed under its first path; the members of a union told
    apart by ``kind`` share one path, and ``kinds`` lists the members that have the field
    (empty: not a kind's option)."""
    rows: list[tuple[str, type[BaseModel], str, Any, list[str]]] = []
    index: dict[str, int] = {}
    seen: set[type[BaseModel]] = set()

    def walk(model: type[BaseModel], prefix: str) -> None:
        kind = _kind(model)
        for name, f in model.model_fields.items():
            path = prefix + name
            if path in index:  # another kind with the same option
                if kind is not None:
                    rows[index[path]][4].append(kind)
                continue
            index[path] = len(rows)
            rows.append((path, model, name, f.get_default(), [kind] if kind else []))
            for sub in submodels(f.annotation):
                if sub not in seen:
                    seen.add(sub)
                    walk(sub, f"{path}.")

    walk(root, "")
    return rows


def _relax(node: Any) -> None:
    """No ``required`` lists (a config may extend another and state only what differs) and
    ``anyOf`` for the kinds' union (one config may match several kinds' options)."""
    if isinstance(node, dict):
        node.pop("required", None)
        if "oneOf" in node and "discriminator" in node:
            node["anyOf"] = node.pop("oneOf")
        for v in node.values():
            _relax(v)
    elif isinstance(node, list):
        for v in node:
            _relax(v)


def json_schema(root: type[BaseModel]) -> dict:
    """The model's JSON Schema with every field's description and its YAML name as title."""
    schema = root.model_json_schema()
    for model in [schema, *schema.get("$defs", {}).values()]:
        model.pop("title", None)
        for field, prop in model.get("properties", {}).items():
            prop["title"] = field
    schema["properties"] = {
        "extends": {"title": "extends", "type": "string", "description": EXTENDS_DOC},
        **schema["properties"],
    }
    _relax(schema)
    return {"$schema": SCHEMA_DIALECT, "title": "clhbvs experiment config", **schema}


def _default(value: Any) -> str:
    if isinstance(value, BaseModel) or value is None or repr(value) == "PydanticUndefined":
        return ""
    text = json.dumps(value, ensure_ascii=False)
    return f"`{text}`" if len(text) <= 40 else "(see paper.yaml)"


def description(model: type[BaseModel], field: str) -> str:
    return model.model_fields[field].description or ""


def markdown_table(root: type[BaseModel]) -> str:
    rows = field_rows(root)
    every = {p.rsplit(".", 1)[0]: set(k) for p, _, name, _, k in rows if name == "kind" and k}
    lines = ["| field | default | meaning |", "|---|---|---|"]
    lines.append(f"| `extends` |  | {EXTENDS_DOC} |")
    for path, model, name, default, kinds in rows:
        doc = description(model, name)
        if kinds and set(kinds) != every.get(path.rsplit(".", 1)[0], set(kinds)):
            doc += f" (kind{'s' if len(kinds) > 1 else ''} {', '.join(kinds)})"
        lines.append(f"| `{path}` | {_default(default)} | {doc.replace('|', '∣')} |")
    return "\n".join(lines) + "\n"


def write_config_table(doc: str, root: type[BaseModel]) -> None:
    """Replace the configuration table of the Markdown file ``doc`` (between its config-table
    markers) by ``markdown_table(root)``."""
    from pathlib import Path

    path = Path(doc)
    text = path.read_text(encoding="utf-8")
    begin, end = "<!-- config-table:begin -->\n", "<!-- config-table:end -->"
    head, rest = text.split(begin)
    _, tail = rest.split(end)
    path.write_text(head + begin + markdown_table(root) + end + tail, encoding="utf-8")
