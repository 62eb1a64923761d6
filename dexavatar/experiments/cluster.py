"""Scale-out on Dask: where the independent units of the experiments run.

A *unit* is a piece of work whose result does not depend on where or with what it runs: one
chunk of signs under one method preset for the fits of notebooks 05-09
(:func:`~dexavatar.experiments.fitting_runs.compare_methods`), one configuration of a prior sweep
(:func:`~dexavatar.experiments.sweeps.run_sweep`). :func:`run_units` runs a list of them

- ``serial``: one after another in this process (what a 1-core machine gets);
- ``local`` (the default): on a :class:`distributed.LocalCluster` sized to the machine, one
  worker process per core with one torch thread each, started once per process (the reproduce
  run starts one for all its notebooks and hands its address to their kernels);
- ``tcp://HOST:PORT``: on an existing scheduler (``dask scheduler`` + ``dask worker``);
- ``path/to/cluster.yaml``: a dask-jobqueue cluster (SLURM or PBS) described by the file (see
  ``params/cluster.example.yaml``).

The setting comes from the ``scheduler`` argument, else ``$DEXAVATAR_SCHEDULER`` (what
``dexavatar reproduce --scheduler`` / ``dexavatar run --scheduler`` set for the kernels), else
``local``. Results are identical whichever scheduler ran them: a unit is a deterministic function
of its inputs, run with the caller's number of torch threads, and the callers split work into the
same units whatever runs them. Every unit's result comes back to the caller, which writes it (the
workers need no shared disk); a worker lost mid-run costs only its unit, which Dask reruns
(``retries``).
"""
from __future__ import annotations

import atexit
import contextlib
import os
import shutil
from pathlib import Path
from typing import Any, Callable, Sequence

from dexavatar.paths import positive_int_env, scoped_env

__all__ = ["SCHEDULER_ENV", "scheduler_setting", "get_client", "close_client", "run_units", "describe",
           "local_workers", "shared_scheduler", "jobqueue_spec", "check_scheduler", "ClusterStartError"]

#: environment variable naming the scheduler (``serial``, ``local``, an address or a cluster file)
SCHEDULER_ENV = "DEXAVATAR_SCHEDULER"
#: seconds to wait for an existing scheduler before giving up
CONNECT_TIMEOUT = 10

_STATE: dict = {"client": None, "cluster": None, "setting": None}


class ClusterStartError(ConnectionError):
    """The scheduler could not be started (a LocalCluster without a network, a batch system whose
    commands are missing); the message says what to run instead."""


def local_workers() -> int:
    """Worker processes of the default LocalCluster: ``$DEXAVATAR_WORKERS`` or the usable cores."""
    n = positive_int_env("DEXAVATAR_WORKERS", 0, "worker processes")
    if n:
        return n
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def scheduler_setting(scheduler: str | None = None) -> str:
    """The scheduler to use: ``scheduler`` if given, else ``$DEXAVATAR_SCHEDULER``, else
    ``local`` (``serial`` on a one-core machine, where a cluster only adds start-up time)."""
    value = (scheduler if scheduler not in (None, "") else os.environ.get(SCHEDULER_ENV, "")).strip()
    if not value or value == "local":
        return "local" if local_workers() > 1 else "serial"
    return value


def describe(scheduler: str | None = None) -> str:
    """A line saying where units run (for notebooks and logs)."""
    s = scheduler_setting(scheduler)
    if s == "serial":
        return "serial (in this process)"
    if s == "local":
        return f"LocalCluster, {local_workers()} worker processes x 1 thread"
    return s


def _threads_env(threads: int) -> dict:
    return {"OMP_NUM_THREADS": str(threads), "MKL_NUM_THREADS": str(threads), "DEXAVATAR_THREADS": str(threads)}


def _start_local(workers: int | None = None, threads: int = 1):
    from distributed import Client, LocalCluster

    n = workers or local_workers()
    # worker processes read their thread counts at start: pin torch / BLAS to `threads`
    try:
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                               env=_threads_env(threads), silence_logs=40)
    except Exception as e:  # noqa: BLE001 - distributed raises RuntimeError, OSError, TimeoutError ...
        raise ClusterStartError(
            f"could not start a LocalCluster of {n} workers on this machine ({type(e).__name__}: {e}); run with "
            "--scheduler serial (one unit after another in this process), or point --scheduler at a running "
            "scheduler (tcp://HOST:PORT)") from e
    return cluster, Client(cluster)


def jobqueue_spec(path) -> tuple[type, dict, int]:
    """A dask-jobqueue cluster file (``params/cluster.example.yaml``): the cluster class its
    ``kind`` names, the keyword arguments for it (everything else in the file) and ``jobs``."""
    import yaml

    path = Path(path)
    try:
        spec = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        raise ValueError(f"{path}: not valid YAML{where} ({getattr(e, 'problem', None) or e}); fix the file, see "
                         "params/cluster.example.yaml") from None
    if not isinstance(spec, dict):
        raise ValueError(f"{path}: expected a mapping (kind, jobs, cores, memory, ...); see params/cluster.example.yaml")
    kind = str(spec.pop("kind", "")).lower()
    try:
        jobs = int(spec.pop("jobs", 1))
    except (TypeError, ValueError):
        jobs = 0
    if jobs < 1:
        raise ValueError(f"{path}: 'jobs' must be a whole number >= 1 (the batch jobs to request); see "
                         "params/cluster.example.yaml")
    classes = {"slurm": "SLURMCluster", "pbs": "PBSCluster", "sge": "SGECluster", "lsf": "LSFCluster"}
    if kind not in classes:
        raise ValueError(f"{path}: 'kind' must be one of {sorted(classes)} (the batch system), got {kind!r}; "
                         f"see params/cluster.example.yaml")
    dask_jobqueue = _import_jobqueue()
    return getattr(dask_jobqueue, classes[kind]), spec, jobs


def _import_jobqueue():
    """``dask_jobqueue``, imported without its side effect on Ctrl-C: importing it replaces the
    SIGINT handler with one that calls ``sys.exit()`` (exit code 0, no KeyboardInterrupt), so the
    handler it found is put back."""
    import signal

    previous = signal.getsignal(signal.SIGINT)
    import dask_jobqueue

    if previous is not None and signal.getsignal(signal.SIGINT) is not previous:
        with contextlib.suppress(ValueError):  # only the main thread may set handlers
            signal.signal(signal.SIGINT, previous)
    return dask_jobqueue


def _check_batch_commands(cls, path: Path) -> None:
    """Raise :class:`ClusterStartError` when the batch system's submit or cancel command of the
    jobqueue class ``cls`` is not on PATH: every job submission would fail, and the cluster's
    shutdown would wait on jobs it cannot cancel."""
    job = getattr(cls, "job_cls", None)
    for role in ("submit_command", "cancel_command"):
        command = str(getattr(job, role, "") or "").split()
        if command and shutil.which(command[0]) is None:
            raise ClusterStartError(
                f"{path}: a {cls.__name__} submits its workers with `{job.submit_command}` and cancels them with "
                f"`{job.cancel_command}`, and `{command[0]}` is not on this machine's PATH; run on a login node of "
                "that batch system, or use --scheduler local (this machine) or serial")


def _start_jobqueue(path: Path):
    from distributed import Client

    cls, kwargs, jobs = jobqueue_spec(path)
    _check_batch_commands(cls, path)  # before anything starts: nothing to wait for on shutdown
    try:
        cluster = cls(**kwargs)
    except TypeError as e:  # an option the class does not take
        raise ValueError(f"{path}: {e}; see params/cluster.example.yaml and https://jobqueue.dask.org") from None
    except Exception as e:  # noqa: BLE001 - the scheduler could not start
        raise ClusterStartError(f"{path}: could not start the {cls.__name__} scheduler ({type(e).__name__}: {e}); "
                                "use --scheduler local or serial") from e
    cluster.scale(jobs=jobs)
    return cluster, Client(cluster)


def check_scheduler(scheduler: str | None = None) -> None:
    """Raise for a cluster file that is missing or malformed (:func:`jobqueue_spec`), at once and
    whether or not the run will have more than one unit to send there: a fit of one unit never
    starts the cluster, so the broken file would only surface on a later, larger run. Starts nothing."""
    s = scheduler_setting(scheduler)
    if s.endswith((".yaml", ".yml")):
        path = Path(s).expanduser()
        if not path.is_file():
            raise FileNotFoundError(f"scheduler {s!r}: no such cluster file; pass an address (tcp://HOST:PORT), "
                                    f"'local', 'serial' or a dask-jobqueue file like params/cluster.example.yaml")
        jobqueue_spec(path)


def get_client(scheduler: str | None = None):
    """The Dask client for ``scheduler`` (:func:`scheduler_setting`), started on first use and
    kept for the process; None for ``serial``. Prints the dashboard link when it starts one."""
    s = scheduler_setting(scheduler)
    if s == "serial":
        return None
    if _STATE["client"] is not None and _STATE["setting"] == s:
        return _STATE["client"]
    close_client()
    if s == "local":
        cluster, client = _start_local()
        what = f"LocalCluster with {len(cluster.workers)} workers x 1 thread"
    elif s.endswith((".yaml", ".yml")):
        check_scheduler(s)
        path = Path(s).expanduser()
        cluster, client = _start_jobqueue(path)
        what = f"dask-jobqueue cluster from {path}"
    else:
        from distributed import Client

        cluster = None
        address = s if "://" in s else f"tcp://{s}"
        try:
            client = Client(address, timeout=f"{CONNECT_TIMEOUT}s")
        except (OSError, TimeoutError) as e:
            raise ConnectionError(
                f"no Dask scheduler answers at {address} (within {CONNECT_TIMEOUT} s): start one there "
                f"(`dask scheduler` and `dask worker {address}`), or run with --scheduler local (a LocalCluster on "
                f"this machine) or --scheduler serial") from e
        what = f"scheduler {address}"
    _STATE.update(client=client, cluster=cluster, setting=s)
    print(f"Dask: {what}; dashboard {client.dashboard_link}", flush=True)
    return client


def close_client() -> None:
    """Close the client (and the cluster this process started)."""
    client, cluster = _STATE["client"], _STATE["cluster"]
    _STATE.update(client=None, cluster=None, setting=None)
    for x in (client, cluster):
        if x is not None:
            try:
                x.close()
            except Exception:  # noqa: BLE001  (closing at exit: nothing left to report to)
                pass


atexit.register(close_client)


@contextlib.contextmanager
def shared_scheduler(scheduler: str | None = None):
    """Start (or connect to) the scheduler once and point ``$DEXAVATAR_SCHEDULER`` at its address
    for the processes started inside (the notebook kernels of a reproduce run), so they share its
    workers instead of each starting a cluster. Yields the setting the kernels see."""
    s = scheduler_setting(scheduler)
    value = "serial" if s == "serial" else get_client(s).scheduler.address
    try:
        with scoped_env({SCHEDULER_ENV: value}):
            yield value
    finally:
        if s != "serial":
            close_client()


def run_units(fn: Callable, units: Sequence[tuple], shared: dict | None = None, scheduler: str | None = None,
              on_result: Callable[[int, Any], None] | None = None, progress: bool = True, desc: str = "units",
              retries: int = 2) -> list:
    """``[fn(*unit, **shared) for unit in units]``, run where ``scheduler`` says.

    ``shared``: keyword arguments every unit takes (e.g. the body model); on a cluster they are
    sent to the workers once (``scatter``), not once per unit. ``on_result(i, result)`` is called in
    this process as each unit finishes (in completion order), so the caller writes what is done
    before the rest finishes. A unit whose worker dies is rerun up to ``retries`` times; an
    exception raised by ``fn`` itself is raised here, naming the unit. Returns the results in the
    order of ``units``."""
    from tqdm.auto import tqdm

    shared = dict(shared or {})
    units = list(units)
    out: list = [None] * len(units)
    if not units:
        return out
    client = get_client(scheduler) if len(units) > 1 else None
    if client is None:
        for i, u in enumerate(tqdm(units, desc=desc, disable=not progress or len(units) < 2)):
            out[i] = fn(*u, **shared)
            if on_result is not None:
                on_result(i, out[i])
        return out
    from distributed import as_completed

    scattered = {k: client.scatter(v, broadcast=True) for k, v in shared.items()}
    futures = [client.submit(fn, *u, **scattered, pure=False, retries=retries, key=f"{desc}-{i}-{os.urandom(4).hex()}")
               for i, u in enumerate(units)]
    index = {f.key: i for i, f in enumerate(futures)}
    bar = tqdm(total=len(units), desc=f"{desc} ({len(client.nthreads())} workers)",
               disable=not progress)
    try:
        for f in as_completed(futures):
            i = index[f.key]
            try:
                out[i] = f.result()
            except Exception as e:
                raise RuntimeError(f"{desc} unit {i} failed on the Dask cluster: {type(e).__name__}: {e}") from e
            if on_result is not None:
                on_result(i, out[i])
            bar.update(1)
    finally:
        bar.close()
        for f in futures:
            f.release()
    return out
