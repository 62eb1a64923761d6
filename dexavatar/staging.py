"""Output folders that belong to exactly one run: build in a staging folder, swap in on success.

Used by ``dexavatar fit`` (``--out``), ``dexavatar fit-video`` (``--out``) and ``dexavatar run``
(``results/NAME/``)::

    with staged_output(out, overwrite=False, what="--out") as stage:
        ...write everything into stage...
    # on success: out is the new run, whole; on any exception (Ctrl-C included): out untouched

- A lock per target folder (``.NAME.lock`` beside it, ``flock``): a second run into the same
  folder fails at once with :class:`FolderBusyError` instead of both printing "ok".
- The staging folder ``.NAME.staging-XXXX`` is a sibling of the target (same file system, so
  the swap is two renames). During the swap the previous results are ``NAME.previous/``; it is
  removed once the new folder is in place, and a leftover one (a swap cut short) is put back
  before the next run starts.
- A used target (not empty) is refused unless ``overwrite=True``; then it is replaced whole,
  never merged. Folders that are not kit outputs (no :data:`MARKER` file) are never replaced.
- Every file is written with one mode (``0o666`` less the umask) and directories ``0o777``
  less the umask, whichever library wrote them (``tempfile`` makes files ``0o600``).
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import shutil
import tempfile
import uuid
from collections.abc import Iterator
from pathlib import Path

__all__ = [
    "MARKER",
    "FolderBusyError",
    "OutputExistsError",
    "folder_lock",
    "staged_output",
    "atomic_write",
    "file_mode",
    "normalize_modes",
    "file_hashes",
    "sha256_file",
    "new_run_id",
    "restore_interrupted",
]

#: File at the top of every staged output folder: ``{"run_id", "kind", "files": {path: sha256}}``.
MARKER = "run.json"


class FolderBusyError(ValueError):
    """Another run holds the lock of the output folder."""


class OutputExistsError(ValueError):
    """The output folder holds an earlier run (or other files) and overwriting was not asked for."""


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def file_mode() -> int:
    """The mode every output file gets: ``0o666`` less the umask."""
    return 0o666 & ~_umask()


def new_run_id() -> str:
    """A fresh, unique run id (hex)."""
    return uuid.uuid4().hex


def sha256_file(path, chunk: int = 1 << 20) -> str:
    """Hex SHA-256 of a file."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(chunk), b""):
            h.update(block)
    return h.hexdigest()


def file_hashes(folder, exclude=()) -> dict[str, str]:
    """``{relative posix path: sha256}`` of every file below ``folder`` (sorted), less ``exclude``
    (relative paths)."""
    folder = Path(folder)
    skip = {str(e) for e in exclude}
    out = {}
    for p in sorted(folder.rglob("*")):
        rel = p.relative_to(folder).as_posix()
        if p.is_file() and rel not in skip:
            out[rel] = sha256_file(p)
    return out


def atomic_write(path, data: bytes | str, encoding: str = "utf-8") -> Path:
    """Write ``data`` to ``path`` through a uniquely named temporary file in the same folder and
    an atomic rename, with :func:`file_mode`. Returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    raw = data.encode(encoding) if isinstance(data, str) else data
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(raw)
        os.chmod(tmp, file_mode())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return path


def normalize_modes(folder) -> None:
    """Give every file below ``folder`` :func:`file_mode` and every folder ``0o777`` less the umask."""
    folder = Path(folder)
    fmode, dmode = file_mode(), 0o777 & ~_umask()
    os.chmod(folder, dmode)
    for root, dirs, files in os.walk(folder):
        for d in dirs:
            os.chmod(os.path.join(root, d), dmode)
        for f in files:
            p = os.path.join(root, f)
            if not os.path.islink(p):
                os.chmod(p, fmode)


@contextlib.contextmanager
def folder_lock(target) -> Iterator[Path]:
    """Hold an exclusive, non-blocking lock for the folder ``target`` (file ``.NAME.lock`` beside
    it). Raises :class:`FolderBusyError` when another process holds it."""
    import fcntl

    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    lock_path = target.parent / f".{target.name}.lock"
    fd = os.open(lock_path, os.O_RDWR | os.O_CREAT, file_mode())
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            if exc.errno in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                raise FolderBusyError(
                    f"{target} is being written by another run right now (lock {lock_path}); wait for it to "
                    "finish or choose another output folder"
                ) from None
            raise
        yield lock_path
    finally:
        os.close(fd)  # releases the lock; the lock file stays (removing it would race a waiting run)


def _previous(target: Path) -> Path:
    return target.with_name(target.name + ".previous")


def restore_interrupted(target) -> None:
    """Clean up after a run that was killed: remove its staging folders, and finish a swap that
    was cut short (put ``NAME.previous/`` back when ``NAME`` is missing, drop it when the new
    ``NAME`` is in place). Call with the folder's lock held."""
    target = Path(target)
    for leftover in target.parent.glob(f".{target.name}.staging-*"):  # a run killed before its swap
        shutil.rmtree(leftover, ignore_errors=True)
    prev = _previous(target)
    if prev.is_dir():
        if target.exists():
            shutil.rmtree(prev, ignore_errors=True)
        else:
            os.rename(prev, target)


def _is_empty(folder: Path) -> bool:
    return folder.is_dir() and not any(folder.iterdir())


def check_target(target, overwrite: bool, what: str = "output folder", recognise=(MARKER,)) -> None:
    """Raise when ``target`` may not be replaced: a file, a used folder without ``overwrite``, or
    (even with ``overwrite``) a folder that is not a kit output. ``recognise``: file names (glob
    patterns, relative to the folder) of which one marks a kit output (default :data:`MARKER`;
    e.g. ``provenance.json`` for results written before the marker existed)."""
    target = Path(target)
    if target.exists() and not target.is_dir():
        raise OutputExistsError(f"{what} {target} exists and is not a folder; pass a folder for the outputs")
    if not target.is_dir() or _is_empty(target):
        return
    if not any(any(target.glob(pattern)) for pattern in recognise):
        raise OutputExistsError(
            f"{what} {target} already holds files that are not a DexAvatar run's outputs of this kind (no "
            f"{' or '.join(recognise)}); choose a new or empty folder (it is never merged into or deleted)"
        )
    if not overwrite:
        raise OutputExistsError(
            f"{what} {target} already holds an earlier run; pass --overwrite to replace it whole, or choose "
            "a new folder"
        )


@contextlib.contextmanager
def staged_output(
    target,
    overwrite: bool = False,
    what: str = "output folder",
    kind: str = "run",
    keep_failed: bool = False,
    run_id: str | None = None,
    recognise=(MARKER,),
) -> Iterator[Path]:
    """Build a run's outputs in a staging folder beside ``target``; on success swap it in whole.

    Yields the staging folder (empty). When the block ends normally, :data:`MARKER` is written
    (run id, ``kind``, every file with its SHA-256), modes are made uniform and the staging folder
    replaces ``target``. When it raises (``KeyboardInterrupt`` too), ``target`` is left as it was;
    the staging folder is deleted, or with ``keep_failed`` kept as ``NAME.failed/`` (an earlier one
    replaced) for inspection. See :func:`check_target` for ``overwrite`` and ``recognise``.
    """
    target = Path(target).expanduser().absolute()
    run_id = run_id or new_run_id()
    with folder_lock(target):
        restore_interrupted(target)
        check_target(target, overwrite, what, recognise)
        stage = Path(tempfile.mkdtemp(prefix=f".{target.name}.staging-", dir=target.parent))
        try:
            yield stage
        except BaseException:
            if keep_failed:
                failed = target.with_name(target.name + ".failed")
                shutil.rmtree(failed, ignore_errors=True)
                with contextlib.suppress(OSError):
                    normalize_modes(stage)
                    os.rename(stage, failed)
            shutil.rmtree(stage, ignore_errors=True)
            raise
        try:  # a full disk can strike here too: no staging folder is left behind then either
            marker = {"run_id": run_id, "kind": kind, "files": file_hashes(stage, exclude=(MARKER,))}
            atomic_write(
                stage / MARKER, json.dumps(marker, indent=1) + "\n"
            )  # plain strings; io.jsonio is a layer above
            normalize_modes(stage)
        except BaseException:
            shutil.rmtree(stage, ignore_errors=True)
            raise
        _swap(stage, target)


def _swap(stage: Path, target: Path) -> None:
    prev = _previous(target)
    if target.exists():
        if target.is_dir() and not _is_empty(target):
            os.rename(target, prev)
        else:
            target.rmdir()
    os.rename(stage, target)
    shutil.rmtree(prev, ignore_errors=True)
