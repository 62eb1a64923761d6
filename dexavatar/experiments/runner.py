"""Running one notebook (:func:`run_notebook`); all in order: :func:`dexavatar.experiments.reproduce.reproduce`.

``run_notebook("00_body_model")`` executes ``notebooks/00_body_model.ipynb`` with papermill and
leaves in ``results/00_body_model/``:

- ``00_body_model.ipynb``: the executed notebook,
- ``00_body_model.html``: the same exported to HTML,
- ``provenance.json``: commit, parameters, environment, timing, status,
- whatever the notebook writes through :mod:`dexavatar.experiments.record` (``metrics.json``,
  ``figures/``, ``tables/``).

The folder belongs to exactly one run: the notebook runs into a staging folder beside it
(:func:`dexavatar.staging.staged_output`) that replaces ``results/NAME/`` whole only when the run
succeeded, with ``run.json`` listing every file with its SHA-256. A failed or interrupted run
leaves the previous ``results/NAME/`` intact and its own outputs (the executed notebook with
papermill's error banner, provenance) in ``results/NAME.failed/``. A second run into the same
folder while one runs is refused (a lock per folder). Parameter values are checked against the
parameters cell's annotations before a kernel starts.

The notebook receives the parameter file's values (``params/NAME.yaml`` by default, with the
selected profile applied), then the overrides, then ``results_dir`` (absolute path of the folder
it writes to, always injected: the staging folder, swapped in as ``results/NAME`` on success). It runs in a kernel on the current interpreter with the repository
root as working directory.
"""
from __future__ import annotations

import os
import platform
import shutil
import sys
import tempfile
import time
import traceback as _traceback
import uuid
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from jupyter_client.manager import AsyncKernelManager

from dexavatar.experiments.html import export_html

from .. import paths
from ..staging import staged_output
from .params import check_param_types, check_params, expand_dotted, load_params, merge_params, notebook_parameters
from .provenance import git_info, now_iso, package_versions
from .record import load_metrics, to_jsonable, write_json

__all__ = [
    "ExperimentError",
    "UnknownNotebookError",
    "RunRecord",
    "discover_notebooks",
    "resolve_notebook",
    "prepare_params",
    "run_notebook",
    "DEFAULT_KERNEL",
]

DEFAULT_KERNEL = "python3"
RESULTS_PARAM = "results_dir"
PROVENANCE_FILE = "provenance.json"


class ExperimentError(ValueError):
    """A problem with what the user asked for (unknown notebook, bad parameters)."""


class UnknownNotebookError(ExperimentError):
    def __init__(self, name: str, available: Sequence[str], folder: Path):
        self.name, self.available = name, list(available)
        listing = ", ".join(self.available) if self.available else f"none (no notebooks in {folder})"
        super().__init__(f"unknown notebook {name!r}; available notebooks: {listing}")


#: threads of the notebook kernels' torch / BLAS (``$DEXAVATAR_THREADS``, default 1). One thread
#: is as fast as two for the fits on an idle machine and much faster on a shared one, and the
#: numbers depend on the thread count (reduction order), so a fixed count keeps reruns identical
#: on any machine size (docs/decisions.md, "One torch thread a kernel").
_THREAD_VARS = ("OMP_NUM_THREADS", "MKL_NUM_THREADS")


def kernel_threads() -> int:
    """Torch / BLAS threads of the notebook kernels: ``$DEXAVATAR_THREADS`` or 1."""
    return paths.positive_int_env("DEXAVATAR_THREADS", 1, "threads of each notebook kernel")


class CurrentInterpreterKernelManager(AsyncKernelManager):
    """Kernel manager that starts the ``python3`` kernel on this very interpreter (``sys.executable``).

    jupyter_client already maps a spec whose command is plain ``python`` to ``sys.executable``, but a
    ``python3`` kernelspec installed elsewhere (e.g. ``~/.local/share/jupyter/kernels``) may name
    another interpreter with an absolute path; that would run the notebooks without this
    environment's packages. Other kernel names are left as their specs say.

    On POSIX systems the kernel talks over local (IPC) sockets in the temp folder instead of
    localhost TCP: nothing listens on a port, and ipykernel's "running over TCP without
    encryption" warning is not printed on every run.
    """

    def __init__(self, *args: Any, **kwargs: Any):
        super().__init__(*args, **kwargs)
        ipc = os.path.join(tempfile.gettempdir(), f"dexavatar-kernel-{uuid.uuid4().hex[:12]}")
        # (unix socket paths are limited to ~104 bytes; "-NNNNN" is appended per channel)
        if os.name == "posix" and "transport" not in kwargs and "ip" not in kwargs and len(ipc) < 96:
            self.transport = "ipc"
            self.ip = ipc

    #: where the kernel process's own stderr goes (ipykernel's log lines; what a cell prints goes
    #: to the notebook): a file :func:`_execute` relays once the run is over and drops when the
    #: run was interrupted (the kernel's shutdown errors, ZMQError and the like, are noise then).
    #: None: inherited from this process.
    stderr_log: str | None = None

    async def start_kernel(self, **kw: Any):  # type: ignore[override]
        if self.stderr_log is None or "stderr" in kw:
            return await super().start_kernel(**kw)
        with open(self.stderr_log, "ab") as fh:  # the kernel keeps its own copy of the descriptor
            return await super().start_kernel(stderr=fh, **kw)

    @property
    def kernel_spec(self):  # type: ignore[override]
        spec = super().kernel_spec
        if spec is not None and self.kernel_name == DEFAULT_KERNEL and spec.argv:
            if spec.argv[0] != sys.executable:
                spec.argv = [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"]
        return spec


@dataclass
class RunRecord:
    """Outcome of one notebook run."""

    name: str
    status: str  # "ok", "failed" (or "skipped" by reproduce after a failure with continue_on_error=False)
    duration_s: float
    results_dir: Path
    error: str | None = None  # "Ename: evalue" of the failing cell (or the runner's error)
    metrics: dict = field(default_factory=dict)  # results_dir/metrics.json
    executed_notebook: Path | None = None
    html: Path | None = None
    failed_cell: int | None = None  # execution count ("In [N]") of the failing cell
    parameters: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    @property
    def error_line(self) -> str:
        """First line of the error ("" when none)."""
        return (self.error or "").strip().splitlines()[0] if (self.error or "").strip() else ""

    def to_dict(self) -> dict:
        return to_jsonable(asdict(self))


# -- notebooks ---------------------------------------------------------------------------------


def _notebooks_folder(notebooks_dir: str | Path | None) -> Path:
    return Path(notebooks_dir) if notebooks_dir is not None else paths.notebooks_dir()


def _order_key(name: str) -> tuple:
    prefix = name.split("_", 1)[0]
    return (0, int(prefix), name) if prefix.isdigit() else (1, 0, name)


def discover_notebooks(notebooks_dir: str | Path | None = None) -> list[str]:
    """Names (without ``.ipynb``) of the notebooks in ``notebooks/``, in ``NN_`` prefix order."""
    folder = _notebooks_folder(notebooks_dir)
    if not folder.is_dir():
        return []
    names = [p.stem for p in folder.glob("*.ipynb") if p.is_file() and not p.name.startswith((".", "_"))]
    return sorted(names, key=_order_key)


def _clean_name(name: str) -> str:
    name = Path(str(name)).name
    return name[: -len(".ipynb")] if name.endswith(".ipynb") else name


def resolve_notebook(name: str, notebooks_dir: str | Path | None = None) -> tuple[str, Path]:
    """``(name, path)`` of a notebook given by name, file name, path or unique prefix (``"00"``).

    Raises :class:`UnknownNotebookError` listing the available notebooks.
    """
    folder = _notebooks_folder(notebooks_dir)
    clean = _clean_name(name)
    available = discover_notebooks(folder)
    if clean in available:
        return clean, (paths.notebook_path(clean) if notebooks_dir is None else folder / f"{clean}.ipynb")
    matches = [n for n in available if clean and (n.startswith(clean + "_") or n.startswith(clean))]
    if len(matches) == 1:
        return resolve_notebook(matches[0], notebooks_dir)
    raise UnknownNotebookError(str(name), available, folder)


# -- parameters --------------------------------------------------------------------------------


def _default_params_file(name: str, params_dir: str | Path | None) -> Path:
    return Path(params_dir) / f"{name}.yaml" if params_dir is not None else paths.params_path(name)


def prepare_params(
    notebook: str | Path,
    params_file: str | Path | None = None,
    overrides: Mapping[str, Any] | None = None,
    profile: str | None = None,
) -> dict:
    """The validated parameters (without ``results_dir``) for a notebook: file + profile, then overrides.

    Override keys may be dotted (``"optimizer.lr"``) to set one entry of a mapping parameter; the
    rest of that mapping comes from the file or else from the notebook's default. Raises
    ValueError/FileNotFoundError on a bad file, a key the notebook does not declare, or a value
    that does not match the parameter's annotation (before any kernel starts).
    """
    notebook = Path(notebook)
    valid = notebook_parameters(notebook)
    params: dict = {}
    if params_file is not None:
        params = load_params(params_file, profile=profile)
        params.pop(RESULTS_PARAM, None)  # always injected by the runner
        check_params(params, notebook, source=str(params_file), notebook_params=valid)
        check_param_types(params, valid, source=str(params_file), notebook_name=notebook.name)
    if overrides:
        expanded = expand_dotted(overrides)
        check_params(expanded, notebook, source="overrides", notebook_params=valid)
        check_param_types({k: v for k, v in expanded.items() if k in overrides}, valid, source="--set",
                          notebook_name=notebook.name)
        for key, value in expanded.items():
            if isinstance(value, Mapping) and key not in params and isinstance(valid[key].default, dict):
                params[key] = valid[key].default
        params = merge_params(params, expanded)
        params.pop(RESULTS_PARAM, None)
    return params


# -- running -----------------------------------------------------------------------------------


def _export_html(executed: Path, html_path: Path) -> None:
    export_html(executed, html_path)


def run_notebook(
    name: str,
    params_file: str | Path | None = None,
    overrides: Mapping[str, Any] | None = None,
    profile: str | None = None,
    results_root: str | Path | None = None,
    kernel_name: str | None = None,
    progress: bool = True,
    *,
    notebook: str | Path | None = None,
    notebooks_dir: str | Path | None = None,
    params_dir: str | Path | None = None,
    raise_on_error: bool = False,
    timeout: float | None = None,
    start_timeout: float = 120,
) -> RunRecord:
    """Execute notebook ``name`` with papermill into its results folder and return a :class:`RunRecord`.

    - ``params_file``: YAML parameters; default ``params/NAME.yaml`` (``params_dir/NAME.yaml``) if it exists.
    - ``overrides``: values applied over the file (dotted keys reach into mapping parameters).
    - ``profile``: the file's ``profiles`` entry to apply (``"quick"``, ``"full"``).
    - ``results_root``: parent of the results folder (default :func:`paths.results_root`).
    - ``notebook`` / ``notebooks_dir``: take the notebook from an explicit file / folder instead of
      ``notebooks/`` (``name`` still names the results folder).
    - ``timeout``: per-cell limit in seconds (default none).

    Unknown notebooks and invalid parameters raise (:class:`ExperimentError`, ValueError,
    FileNotFoundError) before anything runs. A notebook that fails while running gives a record
    with ``status="failed"`` and the cell's error; it raises only with ``raise_on_error=True``.
    """
    if notebook is not None:
        nb_path = Path(notebook).expanduser().resolve()
        if not nb_path.is_file():
            raise FileNotFoundError(f"notebook {nb_path} not found")
        name = _clean_name(name) if name else nb_path.stem
    else:
        name, nb_path = resolve_notebook(name, notebooks_dir)
        nb_path = nb_path.resolve()

    if params_file is None:
        default = _default_params_file(name, params_dir)
        params_file = default if default.is_file() else None
    params_file = Path(params_file).expanduser().resolve() if params_file is not None else None
    params = prepare_params(nb_path, params_file, overrides, profile)

    out_dir = (Path(results_root) / name if results_root is not None else paths.results_dir(name)).expanduser()
    out_dir = out_dir.resolve()
    failed_dir = out_dir.with_name(out_dir.name + FAILED_SUFFIX)
    kernel = kernel_name or DEFAULT_KERNEL
    outcome: dict[str, Any] = {}
    try:
        # the run is built in a staging folder beside results/NAME and swapped in only when it
        # succeeded; a failed or interrupted run leaves results/NAME as it was (its own outputs
        # go to results/NAME.failed/); a lock refuses a second run into the same folder
        with staged_output(out_dir, overwrite=True, what="results folder", kind="run", keep_failed=True,
                           recognise=_RUN_OUTPUT) as stage:
            _execute(name, nb_path, stage, out_dir, failed_dir, params, params_file, profile, overrides, kernel,
                     progress, timeout, start_timeout, outcome)
            if outcome["status"] != "ok":
                raise _RunFailed()
    except _RunFailed:
        pass
    if outcome["status"] == "ok" and failed_dir.is_dir():  # an earlier failure's outputs: superseded
        shutil.rmtree(failed_dir, ignore_errors=True)
    params = {**params, RESULTS_PARAM: str(out_dir)}
    final = out_dir if outcome["status"] == "ok" else failed_dir
    executed, html = final / f"{name}.ipynb", final / f"{name}.html"
    record = RunRecord(
        name=name,
        status=outcome["status"],
        duration_s=outcome["duration"],
        results_dir=final,
        error=outcome["error"],
        metrics=outcome["metrics"],
        executed_notebook=executed if executed.is_file() else None,
        html=html if html.is_file() else None,
        failed_cell=outcome["failed_cell"],
        parameters=params,
    )
    if outcome["exc"] is not None and raise_on_error:
        raise outcome["exc"]
    return record


def _relocate(executed: Path, stage: Path, final_dir: Path) -> None:
    """Name the folder the run ends in, not the staging folder, in the executed notebook (the
    injected ``results_dir`` and any printed path)."""
    text = executed.read_text(encoding="utf-8")
    if str(stage) in text:
        executed.write_text(text.replace(str(stage), str(final_dir)), encoding="utf-8")


#: the folder a failed (or interrupted) run's own outputs go to: ``results/NAME.failed/``
FAILED_SUFFIX = ".failed"
#: what marks a results folder as the kit's (older runs have no run.json)
_RUN_OUTPUT = ("run.json", PROVENANCE_FILE, "*.ipynb", "metrics.json")


class _RunFailed(Exception):
    """The notebook failed: leave the staging folder as results/NAME.failed, keep results/NAME."""


def _relay_kernel_log(path: str, show: bool) -> None:
    """Pass on what the kernel process wrote to its stderr (``show``; to this process's stderr
    descriptor, where the kernel's own writes went before) and remove the file."""
    try:
        if show:
            data = Path(path).read_bytes()
            if data:
                sys.stderr.flush()
                os.write(2, data)
    except OSError:
        pass
    finally:
        try:
            os.unlink(path)
        except OSError:
            pass


def _execute(name, nb_path, stage, out_dir, failed_dir, params, params_file, profile, overrides, kernel,
             progress, timeout, start_timeout, outcome) -> None:
    """Run the notebook into the staging folder ``stage``; fills ``outcome`` (status, error, ...).
    Paths in provenance.json name where the folder ends: ``out_dir``, or ``failed_dir`` on failure."""
    executed, html_path, prov_path = stage / f"{name}.ipynb", stage / f"{name}.html", stage / PROVENANCE_FILE
    params = {**params, RESULTS_PARAM: str(stage)}
    threads = kernel_threads()
    provenance = _start_provenance(name, nb_path, stage, out_dir, failed_dir, params, params_file, profile,
                                   overrides, kernel, threads)
    write_json(prov_path, provenance)
    status, error, failed_cell, exc_to_raise, duration = _run_papermill(
        nb_path, executed, params, kernel, progress, timeout, start_timeout, threads, provenance, prov_path, failed_dir)
    ok = status == "ok"
    html_out: Path | None = None
    if executed.is_file():
        _relocate(executed, stage, out_dir if ok else failed_dir)
        try:
            _export_html(executed, html_path)
            html_out = html_path
        except Exception as exc:  # the HTML is a convenience; never lose the run over it
            provenance["html_error"] = f"{type(exc).__name__}: {exc}"
    metrics = load_metrics(stage)
    provenance.update(
        status=status,
        error=error,
        failed_cell=failed_cell,
        results_dir=str(out_dir if ok else failed_dir),
        html=_final(html_out, out_dir, failed_dir, ok) if html_out else None,
        executed_notebook=_final(executed, out_dir, failed_dir, ok) if executed.is_file() else None,
        end_time=now_iso(),
        duration_s=round(duration, 3),
        metrics=metrics,
    )
    write_json(prov_path, provenance)
    outcome.update(status=status, error=error, failed_cell=failed_cell, exc=exc_to_raise,
                   duration=round(duration, 3), metrics=metrics)


def _final(path, out_dir: Path, failed_dir: Path, ok: bool = True) -> str:
    """Where ``path`` of the staging folder ends: in ``out_dir``, or ``failed_dir`` when not ``ok``."""
    return str((out_dir if ok else failed_dir) / Path(path).name)


def _start_provenance(name, nb_path, stage, out_dir, failed_dir, params, params_file, profile, overrides,
                      kernel, threads: int) -> dict[str, Any]:
    """provenance.json as a run starts (status ``running``): the notebook, its parameters (the
    results folder where it ends), the code's commit, the interpreter, packages and environment."""
    return {
        "name": name,
        "status": "running",
        "error": None,
        "failed_cell": None,
        "notebook": str(nb_path),
        "executed_notebook": _final(stage / f"{name}.ipynb", out_dir, failed_dir),
        "html": _final(stage / f"{name}.html", out_dir, failed_dir),
        "results_dir": str(out_dir),
        "staged_in": str(stage),
        "parameters": {**params, RESULTS_PARAM: str(out_dir)},
        "params_file": str(params_file) if params_file else None,
        "profile": profile,
        "overrides": dict(overrides or {}),
        "seed": params.get("seed"),
        "git": git_info(),
        "python_version": platform.python_version(),
        "python_executable": sys.executable,
        "platform": platform.platform(),
        "machine": platform.machine(),
        "packages": package_versions(),
        "kernel_name": kernel,
        "cwd": str(paths.REPO_ROOT),
        "environment": {k: v for k, v in sorted(os.environ.items()) if k.startswith("DEXAVATAR_")},
        "torch_threads": threads,
        "command": sys.argv,
        "start_time": now_iso(),
        "end_time": None,
        "duration_s": None,
    }


class _CtrlC:
    """SIGINT during a run: raises KeyboardInterrupt as Python's own handler does, and remembers it,
    so that an interrupt a library caught on the way still ends the run as interrupted. Only in
    the main thread (the only one that may set handlers); elsewhere it changes nothing."""

    def __init__(self):
        self.hit = False
        self._previous = None

    def _handler(self, signum, frame):
        self.hit = True
        raise KeyboardInterrupt

    def __enter__(self):
        import signal
        import threading

        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._handler)
        return self

    def __exit__(self, *exc):
        import signal

        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
        return False


def _run_papermill(nb_path, executed: Path, params: dict, kernel, progress, timeout, start_timeout, threads: int,
                   provenance: dict, prov_path: Path, failed_dir: Path):
    """Execute the notebook with papermill into ``executed``, the kernel on ``threads`` threads
    (its environment), its stderr relayed at the end. Returns ``(status, error, failed_cell,
    exception to raise, seconds)``; an interrupt records ``interrupted`` in provenance and re-raises."""
    import papermill
    from papermill.exceptions import PapermillExecutionError

    status, error, failed_cell, exc_to_raise = "ok", None, None, None
    log_fd, kernel_log = tempfile.mkstemp(prefix="dexavatar-kernel-", suffix=".log")
    os.close(log_fd)
    manager = type("CurrentInterpreterKernelManager", (CurrentInterpreterKernelManager,), {"stderr_log": kernel_log})
    interrupted = False
    start = time.perf_counter()
    saved_env = {k: os.environ.get(k) for k in _THREAD_VARS}
    os.environ.update({k: str(threads) for k in _THREAD_VARS})  # the kernel inherits them
    ctrl_c = _CtrlC()
    try:
        with ctrl_c:
            papermill.execute_notebook(
                str(nb_path),
                str(executed),
                parameters=params,
                kernel_name=kernel,
                language="python",
                progress_bar=progress,
                log_output=False,
                request_save_on_cell_execute=True,
                start_timeout=start_timeout,
                execution_timeout=timeout,
                cwd=str(paths.REPO_ROOT),
                kernel_manager_class=manager,
            )
        if ctrl_c.hit:  # a library on the way (nbclient's event loop) caught the KeyboardInterrupt
            raise KeyboardInterrupt
    except PapermillExecutionError as exc:
        status, failed_cell, exc_to_raise = "failed", exc.exec_count, exc
        error = f"{exc.ename}: {exc.evalue}" if exc.evalue else str(exc.ename)
    except KeyboardInterrupt:
        interrupted = True
        provenance.update(status="interrupted", error="KeyboardInterrupt", end_time=now_iso(),
                          results_dir=str(failed_dir), html=None, duration_s=round(time.perf_counter() - start, 3),
                          executed_notebook=str(failed_dir / executed.name))  # fmt: skip
        write_json(prov_path, provenance)
        raise
    except Exception as exc:  # kernel died, timeout, kernel could not start ...
        status, exc_to_raise = "failed", exc
        error = f"{type(exc).__name__}: {exc}".strip()
        provenance["traceback"] = _traceback.format_exc()
    finally:
        for k, v in saved_env.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
        _relay_kernel_log(kernel_log, show=not interrupted)
    return status, error, failed_cell, exc_to_raise, time.perf_counter() - start
