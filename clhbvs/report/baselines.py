"""The baselines of a run: the same experiment with each estimator kind registered as a
baseline, reused when an identical run made by the same code lies beside it, else run now."""

from __future__ import annotations

import json
from pathlib import Path

import yaml

from clhbvs.config_io import apply_override, run_config
from clhbvs.estimators import ESTIMATORS
from clhbvs.options import ConfigError
from clhbvs.rundir import read_manifest
from clhbvs.runner import run_to_dir
from clhbvs.setup import build_setup


def _code_version(manifest: dict) -> tuple:
    git = manifest.get("git") or {}
    return (git.get("commit"), git.get("dirty"), git.get("diff")), manifest.get("packages")


def variant_sets(kind: str) -> list[str]:
    """The overrides that make a run's experiment one with estimator ``kind`` (its kind switched,
    its registered baseline tuning applied)."""
    sets = [f"estimator.kind={kind}"]
    return sets + [f"estimator.{k}={v}" for k, v in ESTIMATORS[kind].baseline_set.items()]


def find_or_run_variant(
    run_dir: str | Path, kind: str, progress=None, stop=None, extra: tuple[str, ...] = ()
) -> tuple[Path, bool]:
    """A completed run of ``run_dir``'s experiment with ``estimator.kind = kind``: reused if an
    identical one (same resolved config but the name, made by the same code: git commit, diff
    and package versions) exists beside it, else run now (``stop``: the caller's
    runner.StopOnSignals, as for run_to_dir; ``extra``: overrides of a variant that is meant
    to have its own calibration, as calibration.method=visp).  Returns (directory, reused)."""
    run_dir = Path(run_dir)
    base = run_config(yaml.safe_load((run_dir / "config.yaml").read_text(encoding="utf-8")), "")
    manifest = read_manifest(run_dir)
    code = _code_version(manifest)
    data = base.model_dump(mode="json")
    sets = variant_sets(kind) + list(extra)
    for s in sets:
        data = apply_override(data, s)
    data["name"] = f"{base.name}-{kind}" + ("-visp" if extra else "")
    cfg = run_config(data, f"{run_dir / 'config.yaml'} with {', '.join(sets)}")
    wanted = cfg.model_dump(exclude={"name"})
    for other in sorted(run_dir.parent.iterdir()):
        cfg_file, man_file = other / "config.yaml", other / "manifest.json"
        if other == run_dir or not (cfg_file.is_file() and man_file.is_file()):
            continue
        try:
            found = run_config(yaml.safe_load(cfg_file.read_text(encoding="utf-8")), str(cfg_file))
            other_manifest = json.loads(man_file.read_text(encoding="utf-8"))
        except (yaml.YAMLError, json.JSONDecodeError, OSError, ConfigError):
            continue
        if (
            other_manifest.get("status") == "completed"
            and _code_version(other_manifest) == code
            and (extra or _pinned(other_manifest) == _pinned(manifest))  # the run's D̂_r
            and (other / "metrics.json").is_file()
            and found.model_dump(exclude={"name"}) == wanted
        ):
            return other, True
    setup = build_setup(cfg)
    if not extra:
        _same_calibration(run_dir, manifest, cfg)
    new_dir, _ = run_to_dir(
        cfg, setup, run_dir.parent, str(run_dir / "config.yaml"), sets, progress, stop=stop
    )
    return new_dir, False


def _pinned(manifest: dict) -> str | None:
    """The sha256 of the calibration cache entry a run's D̂_r came from (None: not the cache)."""
    pin = manifest.get("calibration_cache")
    return pin.get("sha256") if isinstance(pin, dict) else None


def _same_calibration(run_dir: Path, manifest: dict, cfg) -> None:
    """ConfigError when the cache entry the run used has changed since: the baseline would be
    run on another D̂_r than the run it is compared with."""
    from clhbvs.calibration.cache import cache_pin

    was, now = _pinned(manifest), (cache_pin(cfg) or {}).get("sha256")
    if was is not None and now != was:
        entry = manifest["calibration_cache"].get("entry", "?")
        raise ConfigError(
            f"{run_dir} used the calibration {entry} (sha256 {was[:12]}…), which has changed "
            f"since (now {str(now)[:12]}…): its baselines would be run on another D̂_r; "
            "run the experiment again to compare it"
        )
