"""YAML as clhbvs reads it, for every file it reads (configs, sweep files, calibration files,
cache entries): UTF-8 whatever the locale, duplicate keys refused, YAML 1.1's traps refused or
read as YAML 1.2 does, and caps on size, alias expansion and nesting. ConfigError names the file
and the problem."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml

from clhbvs.options import ConfigError


class _Loader(yaml.SafeLoader):
    """SafeLoader that rejects duplicate keys."""


# YAML 1.1 reads 1e-4 (an exponent without a dot) as the string "1e-4"; YAML 1.2 and every
# reader of numbers take it as a float: so does this loader
_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


def _construct_mapping(loader: _Loader, node: yaml.MappingNode, deep: bool = False) -> dict:
    keys = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        if not isinstance(key, str | int | float | bool | type(None)):
            raise ConfigError(
                f"line {key_node.start_mark.line + 1}: a {type(key).__name__} cannot be a key"
            )
        if key in keys:
            raise ConfigError(f"duplicate key {key!r} at line {key_node.start_mark.line + 1}")
        keys.add(key)
    return loader.construct_mapping(node, deep=deep)


def _no_base_60(node: yaml.ScalarNode, value) -> None:
    """YAML 1.1 reads 1:30 as 90 and 1:00:00 as 3600 (base 60): refuse, it is never meant."""
    if ":" in str(node.value):
        raise ConfigError(
            f"line {node.start_mark.line + 1}: {node.value!r} is read by YAML 1.1 as a base-60 "
            f"number ({value:g}); write the number itself, or quote it"
        )


def _no_yaml11_only(node: yaml.ScalarNode) -> None:
    """YAML 1.1 alone reads 1_000 as 1000 and 0b101 as 5 (YAML 1.2 and JSON: strings)."""
    text = str(node.value)
    if "_" in text or text.lstrip("+-").lower().startswith("0b"):
        raise ConfigError(
            f"line {node.start_mark.line + 1}: {text!r} is a number only in YAML 1.1 (digit "
            "separators, binary); write the plain decimal number, or quote it"
        )


def _construct_float(loader: _Loader, node: yaml.ScalarNode) -> float:
    value = yaml.SafeLoader.construct_yaml_float(loader, node)
    _no_base_60(node, value)
    _no_yaml11_only(node)
    return value


def _construct_int(loader: _Loader, node: yaml.ScalarNode) -> int:
    if ":" in str(node.value):
        _no_base_60(node, yaml.SafeLoader.construct_yaml_int(loader, node))
    _no_yaml11_only(node)
    text = str(node.value).replace("_", "")
    digits = text.lstrip("+-")
    if len(digits) > 1 and digits.startswith("0") and digits[1:2].isdigit():
        raise ConfigError(
            f"line {node.start_mark.line + 1}: {node.value!r} is read by YAML 1.1 as an octal "
            f"number ({int(digits, 8) if set(digits) <= set('01234567') else 'invalid'}); "
            f"write it without the leading zero, or quote it"
        )
    return yaml.SafeLoader.construct_yaml_int(loader, node)


_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)
_Loader.add_constructor("tag:yaml.org,2002:int", _construct_int)
_Loader.add_constructor("tag:yaml.org,2002:float", _construct_float)


MAX_CONFIG_BYTES = 1 << 20  # 1 MiB: the shipped configs are 2–4 kB
MAX_NODES = 100_000  # YAML nodes after alias expansion (paper.yaml: ≈ 200)
MAX_DEPTH = 64  # nesting (paper.yaml: 4)


def read_text(path: str | Path) -> str:
    """A config's text, UTF-8 whatever the locale (a BOM is allowed); ConfigError for a file
    that is not UTF-8 text or larger than MAX_CONFIG_BYTES."""
    try:
        size = Path(path).stat().st_size
        if size > MAX_CONFIG_BYTES:
            raise ConfigError(
                f"{path}: {size / 2**20:.1f} MiB, more than the {MAX_CONFIG_BYTES >> 20} MiB a "
                "config may have"
            )
        return Path(path).read_bytes().decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ConfigError(
            f"{path}: not UTF-8 text (byte {exc.start}: {exc.object[exc.start : exc.start + 1]!r})"
        ) from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot be read ({exc.strerror})") from None


def _check_size(obj: Any, source: str) -> None:
    """Refuse a document whose aliases expand it beyond MAX_NODES (a "billion laughs" of a
    few kB) or that nests deeper than MAX_DEPTH; linear in the shared structure."""
    sizes: dict[int, tuple[int, int]] = {}  # id → (expanded nodes, depth)

    def walk(o: Any, level: int) -> tuple[int, int]:
        if not isinstance(o, dict | list):
            return 1, 0
        if id(o) in sizes:
            return sizes[id(o)]
        if level > MAX_DEPTH:
            raise ConfigError(f"{source}: nested more than {MAX_DEPTH} levels deep")
        items = o.values() if isinstance(o, dict) else o
        n, d = 1, 0
        for v in items:
            nv, dv = walk(v, level + 1)
            n, d = n + nv, max(d, dv + 1)
        if n > MAX_NODES:
            raise ConfigError(
                f"{source}: expands to more than {MAX_NODES:,} values (YAML aliases repeat "
                "structure): not a config"
            )
        sizes[id(o)] = (n, d)
        return n, d

    walk(obj, 0)


def parse_yaml(text: str, source: str) -> Any:
    if len(text) > MAX_CONFIG_BYTES:
        raise ConfigError(f"{source}: more than the {MAX_CONFIG_BYTES >> 20} MiB a config may have")
    try:
        data = yaml.load(text, Loader=_Loader)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{source}: not valid YAML: {exc}") from None
    except ConfigError as exc:  # from the constructors: name the file
        raise ConfigError(f"{source}: {exc}") from None
    except RecursionError:
        raise ConfigError(f"{source}: nested too deeply to be a config") from None
    _check_size(data, source)
    return data
