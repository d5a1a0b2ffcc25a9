"""Fuzz: seeded random mutations of configs/paper.yaml through `clhbvs validate` — each ends in
exit 0 or 2 within a few seconds, never a traceback or a hang (issue 16)."""

import signal
import time

import numpy as np
import pytest
import yaml
from conftest import PAPER
from typer.testing import CliRunner

from clhbvs.cli import app

pytestmark = pytest.mark.system  # end to end: closed-loop runs, subprocesses, sweeps, figures

runner = CliRunner()
ODD_VALUES = [
    "~",
    "yes",
    "no",
    "on",
    ".nan",
    "-.inf",
    "1e400",
    "0x1F",
    "0o17",
    "017",
    "1_000",
    "1:30",
    "''",
    '"\\u0000"',
    "[]",
    "{}",
    "[[[]]]",
    "!!binary aGk=",
    "!!python/object:os.system x",
    "&a 1",
    "*a",
    "- 1",
    "{a: 1, a: 2}",
    "'x' * 100",
    "2001-12-14",
    "-0",
    "+12",
    "1.0e+308",
    "9" * 400,
    "?",
    "|",
    ">",
    "@x",
    "`x`",
    "%YAML 1.1",
    "\t1",
    "𝛉",
    "[1, 2",
    "{a: [1, {b: }",
]


def _leaves(obj, path=()):
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _leaves(v, (*path, k))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _leaves(v, (*path, i))
    else:
        yield path


def _set(obj, path, value):
    for p in path[:-1]:
        obj = obj[p]
    obj[path[-1]] = value


def mutate(rng: np.random.Generator, text: str, data: dict) -> str:
    kind = rng.integers(6)
    lines = text.splitlines()
    if kind == 0:  # a line replaced by an odd value or dropped
        i = int(rng.integers(len(lines)))
        if ":" in lines[i] and rng.random() < 0.7:
            key = lines[i].split(":", 1)[0]
            lines[i] = f"{key}: {ODD_VALUES[rng.integers(len(ODD_VALUES))]}"
        else:
            del lines[i]
        return "\n".join(lines) + "\n"
    if kind == 1:  # a line duplicated or moved (duplicate keys, broken structure)
        i, j = (int(x) for x in rng.integers(len(lines), size=2))
        lines.insert(j, lines[i])
        return "\n".join(lines) + "\n"
    if kind == 2:  # characters flipped
        chars = list(text)
        for _ in range(int(rng.integers(1, 6))):
            odd = "{}[]:,-&*!#'\"\t 0x.e"
            chars[int(rng.integers(len(chars)))] = odd[int(rng.integers(len(odd)))]
        return "".join(chars)
    if kind == 3:  # truncated
        return text[: int(rng.integers(len(text)))]
    # a leaf of the parsed config replaced by a value of another type or size
    d = yaml.safe_load(text)
    leaves = list(_leaves(d))
    path = leaves[int(rng.integers(len(leaves)))]
    pool = [
        None,
        True,
        -1,
        0,
        10**30,
        -1e-300,
        1e300,
        "x" * 300,
        [],
        {},
        [1.0] * 50,
        {"a": 1},
        float("nan"),
        float("inf"),
        "reference",
        [[0.0] * 3] * 3,
    ]
    _set(d, path, pool[int(rng.integers(len(pool)))])
    if kind == 5 and isinstance(d, dict):  # and an unknown or missing section
        d.pop(list(d)[int(rng.integers(len(d)))], None)
    return yaml.safe_dump(d, allow_unicode=True)


def _alarm(signum, frame):
    raise TimeoutError("validate did not return within 10 s")


def test_mutated_configs_exit_0_or_2(tmp_path):
    rng = np.random.default_rng(2026)
    text = PAPER.read_text(encoding="utf-8")
    data = yaml.safe_load(text)
    old = signal.signal(signal.SIGALRM, _alarm)
    t0, codes = time.monotonic(), {0: 0, 2: 0}
    try:
        for k in range(300):
            p = tmp_path / f"m{k}.yaml"
            p.write_text(mutate(rng, text, data), encoding="utf-8")
            signal.alarm(10)
            res = runner.invoke(app, ["validate", str(p)])
            signal.alarm(0)
            assert res.exit_code in (0, 2), (k, p.read_text()[:2000], res.output, res.exception)
            assert not isinstance(res.exception, TimeoutError), (k, p.read_text()[:2000])
            codes[res.exit_code] += 1
            if time.monotonic() - t0 > 40:  # bounded CI time: at least the first ones ran
                break
    finally:
        signal.signal(signal.SIGALRM, old)
    print(f"{sum(codes.values())} mutations in {time.monotonic() - t0:.1f} s: {codes}")
    assert sum(codes.values()) >= 100 and codes[2] > codes[0] > 0, codes
