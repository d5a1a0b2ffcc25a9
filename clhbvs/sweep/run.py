"""Running a sweep: every unfinished job of a sweep file (spec.py) into ``out/jobs/<id>/``,
resumable, as pure functions (config in, metrics out) on local processes or on Ray."""

from __future__ import annotations

import fcntl
import json
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable
from contextlib import contextmanager
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

import numpy as np

from clhbvs.children import (
    ForwardTermination,
    as_completed,
    hold_signals,
    pool_pids,
    spawning_workers,
    stop_workers,
    worker_init,
)
from clhbvs.config import config_to_yaml
from clhbvs.config_io import build_config
from clhbvs.options import ConfigError
from clhbvs.rundir import atomic_write_json, atomic_write_text
from clhbvs.runner import run_into_dir
from clhbvs.setup import build_setup
from clhbvs.sweep.spec import Job, SweepSpec, load_sweep

JOBS_DIR = "jobs"
WALL_NAME = "wall.json"  # each invocation's wall time (WallLog)
LOCK_NAME = ".sweep.lock"  # held (flock) by the one `clhbvs sweep` running in a directory


class SweepBusy(ConfigError):
    """Another sweep holds the directory."""


@contextmanager
def sweep_lock(out: Path):
    """Exclusive use of a sweep directory: a second sweep on it is refused (the lock goes with
    its holder, even killed)."""
    out.mkdir(parents=True, exist_ok=True)
    f = open(out / LOCK_NAME, "a+", encoding="utf-8")
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        f.seek(0)
        holder = f.read().strip() or "?"
        f.close()
        raise SweepBusy(
            f"{out}: another `clhbvs sweep` is running in this directory (pid {holder}); "
            "wait for it to end or stop it, then run this command again to resume"
        ) from None
    f.seek(0)
    f.truncate()
    f.write(f"{os.getpid()}\n")
    f.flush()
    try:
        yield
    finally:
        f.close()  # releases the lock


def run_job(config: dict, job_dir: str) -> dict:
    """The job function (pure: its result depends on ``config`` only), for any backend."""

    cfg = build_config(config, job_dir)
    try:
        setup = build_setup(cfg)
    except ConfigError as exc:  # refused at set-up (e.g. the tag out of view): the job's end
        metrics = {"status": "failed", "reason": f"set-up: {exc}"}
        Path(job_dir).mkdir(parents=True, exist_ok=True)
        atomic_write_text(Path(job_dir) / "config.yaml", config_to_yaml(cfg))
        atomic_write_json(Path(job_dir) / "metrics.json", metrics)
        return metrics
    try:
        metrics = run_into_dir(cfg, setup, Path(job_dir))
    except Exception as exc:  # recorded, the sweep goes on (and a resume runs it again)
        metrics = {"status": "failed", "reason": f"{type(exc).__name__}: {exc}"}
    return metrics


def job_done(job_dir: Path) -> bool:
    m = job_dir / "metrics.json"
    if not m.is_file():
        return False
    try:
        return json.loads(m.read_text(encoding="utf-8")).get("status") in ("completed", "failed")
    except json.JSONDecodeError:
        return False


def stale_job_dirs(out: Path, jobs: list[Job]) -> list[str]:
    """Job directories under ``out/jobs/`` that belong to no job of this sweep: its file, or the
    config fields of this version (ids hash the resolved config), changed since they ran."""
    d = Path(out) / JOBS_DIR
    if not d.is_dir():
        return []
    ids = {j.id for j in jobs}
    return sorted(p.name for p in d.iterdir() if p.is_dir() and p.name not in ids)


def run_sweep(
    sweep_file: str | Path,
    out: str | Path,
    workers: int = 1,
    backend: str = "process",
    address: str | None = None,
    on_done: Callable[[Job, dict], None] | None = None,
    loaded: tuple[SweepSpec, list[Job]] | None = None,
) -> tuple[list[Job], list[str]]:
    """Run every unfinished job of the sweep into ``out/jobs/<id>/``. Returns (jobs, ids run).
    ``loaded``: load_sweep(sweep_file), if the caller has it already."""
    if backend not in ("process", "ray"):
        raise ConfigError(f"--backend: {backend!r} is not one of process, ray")
    started = time.perf_counter()
    pool = _start_pool(workers) if backend == "process" and workers > 1 else None
    try:
        spec, jobs = loaded or load_sweep(sweep_file)  # while the workers start up
    except BaseException:
        if pool is not None:
            stop_workers(pool)
        raise
    stop = ForwardTermination(lambda: pool_pids(pool) if pool else [])
    try:
        with sweep_lock(Path(out)), stop:
            clock = WallLog(Path(out), workers, started)
            return _run_loaded(
                spec, jobs, sweep_file, out, workers, backend, address, clock.counting(on_done),
                pool, stop,
            )  # fmt: skip
    except KeyboardInterrupt:
        if pool is not None:
            stop_workers(pool)
            pool = None
        raise
    finally:
        if pool is not None:
            pool.shutdown(cancel_futures=True)


def _run_loaded(spec, jobs, sweep_file, out, workers, backend, address, on_done, pool, stop):

    out = Path(out)
    (out / JOBS_DIR).mkdir(parents=True, exist_ok=True)
    atomic_write_json(
        out / "sweep.json",
        {
            "sweep_file": str(sweep_file),
            "spec": spec.model_dump(mode="json"),
            "jobs": [{"id": j.id, "overrides": j.overrides} for j in jobs],
        },
    )
    todo = [j for j in jobs if not job_done(out / JOBS_DIR / j.id)]
    if backend == "ray":
        results = _run_ray(todo, out, workers, address, on_done, stop)
    else:
        results = _run_processes(todo, out, pool, on_done, stop)
    ran = [j.id for j in results]
    return jobs, ran


class WallLog:
    """Each invocation's wall time (from its start to its last finished job) and jobs run, in
    ``out/wall.json``, rewritten as each job finishes: a sweep killed and resumed keeps the
    time of every invocation (``make results`` adds them up)."""

    def __init__(self, out: Path, workers: int, started: float):
        self.path, self.started = out / WALL_NAME, started
        self.before = read_walls(out)
        utc = datetime.now(UTC) - timedelta(seconds=time.perf_counter() - started)
        self.entry: dict[str, Any] = {
            "started_utc": utc.isoformat(timespec="seconds"),
            "workers": workers,
            "jobs_run": 0,
            "wall_s": 0.0,
            "machine": machine(),
        }

    def counting(self, on_done: Callable[[Job, dict], None] | None) -> Callable[[Job, dict], None]:
        def done(job: Job, metrics: dict) -> None:
            self.entry["jobs_run"] += 1
            self.entry["wall_s"] = round(time.perf_counter() - self.started, 3)
            atomic_write_json(self.path, {"invocations": [*self.before, self.entry]})
            if on_done is not None:
                on_done(job, metrics)

        return done


def machine() -> str:
    """'<logical CPUs> × <CPU model>', as wall.json names the machine that ran an invocation."""
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text(encoding="utf-8").splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{os.cpu_count()} × {model}"


def read_walls(out: Path) -> list[dict]:
    """The invocations wall.json records (none where it is missing or unreadable: it is only
    timing, and the next invocation rewrites it)."""
    try:
        found = json.loads((out / WALL_NAME).read_text(encoding="utf-8"))["invocations"]
    except (OSError, ValueError, KeyError, TypeError):
        return []
    ok = isinstance(found, list) and all(isinstance(e, dict) and "wall_s" in e for e in found)
    return found if ok else []


def _warm_up(parent: int) -> None:
    """A worker's start-up, while the parent loads the jobs: the imports a job needs and one
    load of the Panda (a process's first loadURDF reads the meshes: ≈ 0.2 s, later ones 0.06).
    The worker exits as soon as the sweep that started it is gone."""
    worker_init(parent)
    import clhbvs.recording.mcap_log  # noqa: F401
    import clhbvs.runner  # noqa: F401
    from clhbvs._pybullet import pb
    from clhbvs.robot import Panda

    client = pb.connect(pb.DIRECT)
    try:
        Panda(client, 1e-3, np.eye(4))
    finally:
        pb.disconnect(client)


def _noop() -> None:
    pass


def _start_pool(workers: int):
    """A spawn-context process pool whose workers all start (and warm up) right away. A
    signal during the spawning is held until every worker has its start-up data, then ends
    the pool (KeyboardInterrupt)."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    ctx = mp.get_context("spawn")
    pool = None
    held = hold_signals()
    try:
        with held, spawning_workers():
            pool = ProcessPoolExecutor(
                workers, mp_context=ctx, initializer=_warm_up, initargs=(os.getpid(),)
            )
            for _ in range(workers):  # the pool spawns a worker per pending task, up to ``workers``
                pool.submit(_noop)
        held.check()
    except BaseException:
        if pool is not None:
            stop_workers(pool)
        raise
    return pool


def _run_processes(todo, out, pool, on_done, stop: ForwardTermination):
    """Run the jobs in this process (``pool`` None: one worker) or on the pool; a SIGTERM
    (``stop``) or an interrupted job ends the sweep with KeyboardInterrupt."""
    from concurrent.futures.process import BrokenProcessPool

    done = []
    if pool is None:
        for j in todo:
            stop.check()
            m = run_job(j.config, str(out / JOBS_DIR / j.id))
            done.append(j)
            if on_done:
                on_done(j, m)
            if m.get("status") == "interrupted":  # SIGINT/SIGTERM reached the run: stop here
                raise KeyboardInterrupt(m.get("reason", "interrupted"))
        return done
    futures = {pool.submit(run_job, j.config, str(out / JOBS_DIR / j.id)): j for j in todo}
    for f in as_completed(futures, stop):
        j = futures[f]
        try:
            m = f.result()
        except BrokenProcessPool:  # a worker was stopped: by our SIGTERM, or it died
            stop.check()
            raise
        done.append(j)
        if on_done:
            on_done(j, m)
    return done


RAY_CONNECT_S = 5.0  # Ray itself retries an unreachable cluster for > 90 s


def check_ray_address(address: str, timeout_s: float = RAY_CONNECT_S) -> None:
    """ConfigError unless a TCP connection to the Ray cluster's host:port opens within
    ``timeout_s`` ("auto" and "local" are left to Ray)."""
    import socket

    if address in ("auto", "local"):
        return
    hostport = address.split("://", 1)[-1].rsplit("/", 1)[0]
    host, _, port = hostport.rpartition(":")
    if not host or not port.isdigit():
        raise ConfigError(f"--address {address!r}: not HOST:PORT (or ray://HOST:PORT, auto)")
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s):
            pass
    except OSError as exc:
        why = "no answer" if isinstance(exc, TimeoutError) else (exc.strerror or str(exc))
        raise ConfigError(
            f"--address {address}: cannot reach the Ray cluster ({why} within {timeout_s:g} s)"
        ) from None


def _ray_job(config: dict, job_dir: str) -> dict:
    """run_job in a Ray worker that ends within 0.2 s of its raylet — which Ray's fate sharing
    ends with a local sweep, even a SIGKILLed one — not when Ray notices, ≈ 60 s later."""
    from clhbvs.children import die_with_parent_once

    die_with_parent_once(os.getppid())
    return run_job(config, job_dir)


def _start_reaper(ray):
    """clhbvs/reaper.py watching the raylet Ray just started (None where Ray's private node
    API does not say which process that is)."""
    try:
        raylet = ray._private.worker._global_node.all_processes["raylet"][0].process.pid
    except (AttributeError, KeyError, IndexError, TypeError):
        return None
    cmd = [sys.executable, "-m", "clhbvs.reaper", str(raylet)]
    return subprocess.Popen(cmd, stdin=subprocess.PIPE)


def _cancel_gently(ray, refs: list, timeout_s: float = 60.0) -> None:
    """Cancel Ray tasks as Ctrl-C would (KeyboardInterrupt in a running one: its run ends
    ``interrupted`` with its directory complete) and wait for them to end."""
    for ref in refs:
        ray.cancel(ref, force=False)
    if refs:
        ray.wait(refs, num_returns=len(refs), timeout=timeout_s)


def _run_ray(todo, out, workers, address, on_done, stop: ForwardTermination):
    """The jobs as Ray tasks. A SIGTERM (``stop``, taken back from Ray's own handler, which
    dumps a stack and exits 1) or Ctrl-C cancels them gently — a running job ends
    ``interrupted`` as a run does on Ctrl-C — and ends the sweep with KeyboardInterrupt."""
    if address:
        check_ray_address(address)
    try:
        import ray
    except ImportError:
        raise ConfigError("--backend ray needs Ray: pip install '.[ray]'") from None
    started = False
    if not ray.is_initialized():
        if address:
            ray.init(address=address)
        else:
            ray.init(num_cpus=max(1, workers), include_dashboard=False, log_to_driver=False)
        started = True
    reaper = _start_reaper(ray) if started else None
    stop.reinstall()
    pending: list = []
    try:
        remote = ray.remote(num_cpus=1)(_ray_job)
        refs = {remote.remote(j.config, str(out / JOBS_DIR / j.id)): j for j in todo}
        done = []
        pending = list(refs)
        while pending:
            ready, pending = ray.wait(pending, num_returns=1, timeout=0.2)
            for ref in ready:
                j, m = refs[ref], ray.get(ref)
                done.append(j)
                if on_done:
                    on_done(j, m)
            stop.check()
        return done
    except KeyboardInterrupt:
        _cancel_gently(ray, pending)
        raise
    finally:
        if started:
            ray.shutdown()
        if reaper is not None:  # Ray ended its processes itself: nothing for the reaper to do
            try:
                reaper.communicate(b"done", timeout=10)
            except (OSError, subprocess.TimeoutExpired):
                reaper.kill()
