"""Atomic outputs: files and folders appear under their final name only when complete.

Every command that writes results uses these helpers, so that

* a reader never sees a half-written file under its final name (:func:`atomic_path`,
  :func:`write_bytes`, :func:`write_text`: a temporary file beside the target, renamed over
  it when complete);
* a failed run leaves the previous complete result untouched and no partial new one
  (:func:`staged_output`: the command writes into a hidden staging folder, published when
  the command succeeds, removed when it fails);
* two runs never write into one folder at the same time (:func:`output_lock`: a lock file
  ``.<name>.smear.lock`` beside the folder, holding the owner's pid; the second run ends with
  an error naming the pid and the folder, and the lock of a run that died is taken over);
* what killed runs left behind is removed by the next run on the same folder
  (:func:`cleanup_leftovers`).

Names of temporary entries (all hidden, with the writer's pid)::

    .<name>.tmp-<pid>-<hex>[.<ext>]     a file or folder being written
    .<name>.old-<pid>                   an old folder being replaced
    .smear-stage.tmp-<pid>-<hex>/       staging folder inside an existing output folder
    .<name>.smear.lock                  the lock of output folder <name>

Publishing (:func:`staged_output`). When the output folder does not exist yet, the staging
folder is a sibling (``.<name>.tmp-<pid>-<hex>``) renamed to the final name in one step.
When it exists (a re-run), the staging folder is inside it (same file system, also for a
mount point) and is published entry by entry: first the folder's completion markers (e.g.
``manifest.json``) are removed, so that the folder never reads as complete while entries are
swapped, then every staged entry replaces its old version (folders via a rename to
``.<name>.old-<pid>``), the command's own entries that the new run did not produce are
removed, and the completion markers are moved in last. Entries the command does not own
(e.g. a ``render/`` folder inside a bake folder) are kept. A journal in the staging folder
lets the next run finish a publish that was killed half-way (roll forward).
"""

from __future__ import annotations

import contextlib
import errno
import json
import logging
import os
import re
import secrets
import shutil
import socket
import time
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

from harness.errors import InputError

log = logging.getLogger(__name__)

PathLike = str | os.PathLike[str]

LOCK_SUFFIX = ".smear.lock"
STAGE_PREFIX = ".smear-stage.tmp-"
JOURNAL = ".smear-commit.json"

#: Temporary entries of this module: ``.<name>.tmp-<pid>[-<hex>][.<ext>]`` and
#: ``.<name>.old-<pid>``.
_OURS = re.compile(r"^\..*\.(?:tmp|old)-(\d+)(?:-[0-9a-f]+)?(?:\.[A-Za-z0-9]+)?$")
#: Temporary files of the project's other writers: ``manifest.json.tmp``-style files, the
#: metrics tables' ``.metrics.csv.<random>.tmp`` and the video writer's
#: ``.sequence.mp4.<pid>.<hex>.tmp``.
_LEGACY = re.compile(
    r"^(?:.+\.(?:json|csv|npz)\.tmp|\.metrics\.(?:parquet|csv)\..+\.tmp"
    r"|\..+\.(?:mp4|gif)\.\d+\.[0-9a-f]+\.tmp)$"
)
#: File systems that are not for results.
_PSEUDO_ROOTS = ("/proc", "/sys")
#: Free space under which a failed write is reported as a full disk (bytes).
_FULL_BELOW = 256 * 1024
#: Free space under which a command refuses to start (bytes).
_MIN_FREE = 64 * 1024

#: Locks held by this process: lock path -> [fd, depth, pid].
_HELD: dict[str, list[int]] = {}
#: Staging folders and temporary files in use by this process (never cleaned as leftovers).
_ACTIVE: set[str] = set()


class OutputLockedError(InputError):
    """The output folder is in use by another run (``str(err)`` names the folder and pid)."""


# ----------------------------------------------------------------------------- checks


def check_output_dir(path: PathLike) -> Path:
    """Refuse, before any work, an output folder that cannot be created or written.

    Parameters
    ----------
    path : path-like
        The output folder (it may not exist yet).

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    InputError
        ``path`` is a file; a parent is a file; it is under ``/proc`` or ``/sys``; the first
        existing parent is not writable; or its disk is full.
    """
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise InputError(p, "exists and is not a folder")
    _check_parent(p)
    if p.is_dir() and not os.access(p, os.W_OK | os.X_OK):
        raise InputError(p, "the folder is not writable")
    return p


def check_output_file(path: PathLike, *, suffixes: Sequence[str] | None = None) -> Path:
    """Refuse, before any work, an output file that cannot be written.

    Parameters
    ----------
    path : path-like
        The output file (it may not exist yet).
    suffixes : sequence of str, optional
        Allowed extensions (lower case, with the dot, e.g. ``(".png", ".exr")``).

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    InputError
        Unknown extension; ``path`` is a folder; a parent is a file; it is under ``/proc`` or
        ``/sys``; the first existing parent is not writable; or its disk is full.
    """
    p = Path(path)
    if p.is_dir():
        raise InputError(p, "is a folder, not a file")
    if suffixes is not None and p.suffix.lower() not in suffixes:
        what = f"unknown image extension {p.suffix!r}" if p.suffix else "no image extension"
        raise InputError(p, f"{what} (use {' or '.join(suffixes)})")
    _check_parent(p)
    return p


def _check_parent(p: Path) -> None:
    absolute = Path(os.path.abspath(p))
    for root in _PSEUDO_ROOTS:
        for candidate in (absolute, Path(os.path.realpath(p))):
            if candidate == Path(root) or Path(root) in candidate.parents:
                raise InputError(p, f"cannot write under {root} (not a file system for results)")
    anc = absolute.parent
    while not anc.exists() and anc != anc.parent:
        anc = anc.parent
    if not anc.is_dir():
        raise InputError(p, f"cannot create it: {anc} is a file, not a folder")
    if not os.access(anc, os.W_OK | os.X_OK):
        raise InputError(p, f"cannot create it: {anc} is not writable")
    free = free_bytes(anc)
    if free is not None and free < _MIN_FREE:
        raise InputError(p, f"no space left on device ({free} bytes free)")


def free_bytes(path: PathLike) -> int | None:
    """Bytes available to this user on the file system of ``path`` (None if unknown)."""
    try:
        st = os.statvfs(path)
    except (OSError, AttributeError):
        return None
    return int(st.f_bavail * st.f_frsize)


def output_error(
    target: PathLike, err: BaseException, *, stage: PathLike | None = None
) -> InputError:
    """An :class:`~harness.errors.InputError` naming ``target`` for a failed write.

    ``err`` is the error raised while writing (an :class:`OSError` with or without errno, or
    any error when the disk is full, e.g. a failed video encoder); a file named in it inside
    ``stage`` is shown relative to it (``writing frames/frame_0003.ply``).
    """
    if isinstance(err, InputError):
        return err
    problems = {
        errno.ENOSPC: "no space left on device",
        errno.EDQUOT: "disk quota exceeded",
        errno.EROFS: "read-only file system",
        errno.EACCES: "permission denied",
        errno.EPERM: "operation not permitted",
        errno.ENOTDIR: "a parent is not a folder",
        errno.EISDIR: "is a folder",
        errno.ENAMETOOLONG: "file name too long",
        errno.EFBIG: "file too large",
        errno.EIO: "input/output error",
    }
    problem = None
    code = getattr(err, "errno", None)
    if isinstance(err, OSError) and code in problems:
        problem = problems[code]
    else:
        where = Path(stage) if stage is not None else Path(target)
        probe = where if where.exists() else Path(os.path.abspath(target)).parent
        free = free_bytes(probe) if probe.exists() else None
        if free is not None and free < _FULL_BELOW:
            problem = "no space left on device"
        elif isinstance(err, OSError):
            problem = err.strerror or str(err) or type(err).__name__
    if problem is None:
        problem = f"{type(err).__name__}: {err}"
    name = getattr(err, "filename", None)
    if isinstance(name, str) and stage is not None:
        try:
            rel = Path(name).resolve().relative_to(Path(stage).resolve())
        except ValueError:
            rel = None
        if rel is not None and str(rel) != ".":
            problem += f" (writing {_public_name(rel)})"
    return InputError(target, problem)


def _public_name(rel: Path) -> str:
    """``frames/.frame_0003.tmp-12-ab.ply`` -> ``frames/frame_0003.ply``."""
    parts = []
    for part in rel.parts:
        m = re.match(r"^\.(.*)\.tmp-\d+(?:-[0-9a-f]+)?(\.[A-Za-z0-9]+)?$", part)
        parts.append(f"{m.group(1)}{m.group(2) or ''}" if m else part)
    return "/".join(parts)


# ----------------------------------------------------------------------------- files


def _tmp_sibling(path: Path, *, keep_suffix: bool = True) -> Path:
    suffix = path.suffix if keep_suffix and path.suffix[1:].isalnum() else ""
    stem = path.name[: len(path.name) - len(suffix)] if suffix else path.name
    return path.with_name(f".{stem}.tmp-{os.getpid()}-{secrets.token_hex(3)}{suffix}")


@contextlib.contextmanager
def atomic_path(path: PathLike) -> Iterator[Path]:
    """A temporary path beside ``path``, renamed over it when the block ends without error.

    The temporary name keeps the extension (``.frame_0003.tmp-<pid>-<hex>.exr``), so writers
    that choose the format by extension work; it is removed when the block raises.

    Examples
    --------
    >>> with atomic_path(out / "grid.png") as tmp:  # doctest: +SKIP
    ...     write_png(tmp, image)
    """
    p = Path(path)
    tmp = _tmp_sibling(p)
    _ACTIVE.add(str(tmp))
    try:
        yield tmp
        os.replace(tmp, p)
    except BaseException:
        with contextlib.suppress(OSError):
            if tmp.is_dir() and not tmp.is_symlink():
                shutil.rmtree(tmp)
            else:
                tmp.unlink()
        raise
    finally:
        _ACTIVE.discard(str(tmp))


def write_bytes(path: PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (temporary file, then rename)."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def write_text(path: PathLike, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically (temporary file, then rename)."""
    write_bytes(path, text.encode("utf-8"))


def replace_dir(src: PathLike, dst: PathLike) -> None:
    """Move folder ``src`` to ``dst``, replacing an existing ``dst`` only at the end.

    The old ``dst`` is renamed to ``.<name>.old-<pid>`` first, then removed; a run killed in
    between leaves that name, which :func:`cleanup_leftovers` removes.
    """
    s, d = Path(src), Path(dst)
    if not d.exists() and not d.is_symlink():
        os.rename(s, d)
        return
    old = d.with_name(f".{d.name}.old-{os.getpid()}")
    _remove(old)
    os.rename(d, old)
    try:
        os.rename(s, d)
    except BaseException:
        os.rename(old, d)  # put the old one back
        raise
    _remove(old)


def _remove(p: Path) -> None:
    if p.is_dir() and not p.is_symlink():
        shutil.rmtree(p, ignore_errors=True)
    else:
        with contextlib.suppress(FileNotFoundError):
            p.unlink()


# ----------------------------------------------------------------------------- lock


def lock_path(folder: PathLike) -> Path:
    """The lock file of output folder ``folder``: ``.<name>.smear.lock`` beside it, or
    ``.smear.lock`` inside it where the folder exists and its parent is not writable."""
    p = Path(os.path.realpath(folder))
    if p.parent == p or (
        p.is_dir() and p.parent.is_dir() and not os.access(p.parent, os.W_OK | os.X_OK)
    ):
        return p / LOCK_SUFFIX
    return p.parent / f".{p.name}{LOCK_SUFFIX}"


def _pid_alive(pid: int) -> bool:
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _read_lock(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text(encoding="utf-8") or "{}")
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def _locked_error(folder: Path, lock: Path, info: dict[str, Any]) -> OutputLockedError:
    pid = info.get("pid", "?")
    host = info.get("host")
    where = f" on {host}" if host and host != socket.gethostname() else ""
    cmd = f" `{info['command']}`" if info.get("command") else ""
    since = f" since {info['started']}" if info.get("started") else ""
    return OutputLockedError(
        folder,
        f"in use by another smear run{cmd} (pid {pid}{where}{since}); wait for it to end, "
        f"or remove {lock} if no such run exists",
    )


def _open_lock(lock: Path, folder: Path) -> int:
    try:
        lock.parent.mkdir(parents=True, exist_ok=True)
        return os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as err:
        raise output_error(folder, err) from None


def _acquire(folder: Path, command: str) -> tuple[Path, int]:
    lock = lock_path(folder)
    for _ in range(20):
        fd = _open_lock(lock, folder)
        try:
            import fcntl

            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                flocked = True
            except BlockingIOError:
                raise _locked_error(folder, lock, _read_lock(lock)) from None
            except OSError:  # no flock on this file system: the pid decides
                flocked = False
            try:
                same = os.fstat(fd).st_ino == os.stat(lock).st_ino
            except FileNotFoundError:
                same = False
            if not same:  # released and removed while we waited: try again
                os.close(fd)
                continue
            old = _read_lock(lock)
            old_pid = old.get("pid")
            if isinstance(old_pid, int) and old_pid != os.getpid():
                alive = old.get("host", socket.gethostname()) != socket.gethostname() or (
                    _pid_alive(old_pid)
                )
                if not flocked and alive:
                    raise _locked_error(folder, lock, old)
                log.info("taking over the stale lock %s of pid %s (no longer held)", lock, old_pid)
            info = {
                "pid": os.getpid(),
                "host": socket.gethostname(),
                "command": command,
                "folder": str(folder),
                "started": time.strftime("%Y-%m-%d %H:%M:%S"),
            }
            os.ftruncate(fd, 0)
            os.pwrite(fd, (json.dumps(info) + "\n").encode(), 0)
            return lock, fd
        except BaseException:
            with contextlib.suppress(OSError):
                os.close(fd)
            raise
    raise InputError(folder, f"cannot take the lock {lock}")  # pragma: no cover


@contextlib.contextmanager
def output_lock(folder: PathLike, *, command: str = "") -> Iterator[Path]:
    """Hold the lock of output folder ``folder`` for the block; yields the lock file.

    The lock is ``.<name>.smear.lock`` beside the folder (the folder may not exist yet),
    held with ``flock`` and holding the owner's pid, host, command and start time. It is
    re-entrant within a process. A lock whose owner died (no ``flock`` held, or, on file
    systems without ``flock``, a dead pid on this host) is taken over.

    Raises
    ------
    OutputLockedError
        Another live run holds the lock: the message names the folder, the pid and the
        lock file.
    InputError
        The lock cannot be created (e.g. a read-only parent).
    """
    p = Path(folder)
    key = str(lock_path(p))
    held = _HELD.get(key)
    if held is not None and held[2] == os.getpid():
        held[1] += 1
        try:
            yield Path(key)
        finally:
            held[1] -= 1
        return
    lock, fd = _acquire(p, command)
    _HELD[key] = [fd, 1, os.getpid()]
    try:
        yield lock
    finally:
        _HELD.pop(key, None)
        with contextlib.suppress(OSError):
            if os.fstat(fd).st_ino == os.stat(lock).st_ino:
                os.unlink(lock)
        with contextlib.suppress(OSError):
            os.close(fd)


def holds_lock(folder: PathLike) -> bool:
    """Whether this process holds the lock of ``folder``."""
    held = _HELD.get(str(lock_path(folder)))
    return held is not None and held[2] == os.getpid()


# ----------------------------------------------------------------------------- leftovers


def _leftover_pid(name: str) -> int | None:
    """The pid of a temporary entry of this module, -1 for other writers' ``.tmp`` files,
    None for anything else."""
    m = _OURS.match(name)
    if m:
        return int(m.group(1))
    if name.startswith(STAGE_PREFIX):
        digits = re.match(r"(\d+)", name[len(STAGE_PREFIX) :])
        return int(digits.group(1)) if digits else -1
    if _LEGACY.match(name):
        return -1
    return None


def _is_leftover(path: Path) -> bool:
    pid = _leftover_pid(path.name)
    if pid is None or str(path) in _ACTIVE:
        return False
    return pid == -1 or not _pid_alive(pid)


def cleanup_leftovers(folder: PathLike, *, depth: int = 3) -> list[Path]:
    """Remove the temporary files and folders that killed runs left in and beside ``folder``.

    Call it while holding :func:`output_lock` of ``folder``. Removed: hidden
    ``.<name>.tmp-<pid>...`` and ``.<name>.old-<pid>`` entries of dead pids, staging folders
    of dead pids (a staging folder whose publish had started is first published: roll
    forward), and other writers' ``*.json.tmp``-style files, in ``folder`` and its
    subfolders down to ``depth`` levels, and the folder's own temporary siblings.

    Returns
    -------
    list of Path
        What was removed (or published).
    """
    p = Path(os.path.abspath(folder))
    removed: list[Path] = []
    parent = p.parent
    if parent.is_dir() and parent != p:
        prefixes = (f".{p.name}.tmp-", f".{p.name}.old-")
        for entry in _scandir(parent):
            if entry.name.startswith(prefixes) and _is_leftover(Path(entry.path)):
                _remove(Path(entry.path))
                removed.append(Path(entry.path))
    if p.is_dir():
        _cleanup_tree(p, depth, removed)
    if removed:
        log.info("removed %d leftover(s) of killed runs in %s", len(removed), p)
    return removed


def cleanup_file_leftovers(path: PathLike) -> list[Path]:
    """Remove the temporary siblings of output file ``path`` (``.<stem>.tmp-<pid>...``) that
    killed runs left (their pid is dead).

    Returns
    -------
    list of Path
        What was removed.
    """
    p = Path(path)
    suffix = p.suffix if p.suffix[1:].isalnum() else ""
    stem = p.name[: len(p.name) - len(suffix)] if suffix else p.name
    removed = []
    parent = Path(os.path.abspath(p)).parent
    for entry in _scandir(parent) if parent.is_dir() else []:
        if entry.name.startswith(f".{stem}.tmp-") and _is_leftover(Path(entry.path)):
            _remove(Path(entry.path))
            removed.append(Path(entry.path))
    return removed


def _scandir(folder: Path) -> list[os.DirEntry[str]]:
    try:
        with os.scandir(folder) as it:
            return list(it)
    except OSError:
        return []


def _cleanup_tree(folder: Path, depth: int, removed: list[Path]) -> None:
    for entry in _scandir(folder):
        path = Path(entry.path)
        if _is_leftover(path):
            if entry.name.startswith(STAGE_PREFIX) and (path / JOURNAL).is_file():
                try:
                    _roll_forward(path, folder)
                    log.info("finished the interrupted publish of %s", folder)
                except OSError as err:
                    log.warning("cannot finish the interrupted publish %s: %s", path, err)
            _remove(path)
            removed.append(path)
        elif depth > 1 and entry.is_dir(follow_symlinks=False) and not entry.name.startswith("."):
            _cleanup_tree(path, depth - 1, removed)


# ----------------------------------------------------------------------------- staging


@contextlib.contextmanager
def staged_output(
    final: PathLike,
    *,
    owned: Iterable[str] | None = None,
    last: Sequence[str] = ("manifest.json",),
    command: str | None = None,
    lock: bool = True,
) -> Iterator[Path]:
    """Write an output folder in a hidden staging folder; publish it when the block succeeds.

    Parameters
    ----------
    final : path-like
        The output folder.
    owned : iterable of str, optional
        Names of the entries the command writes (files or folders directly in ``final``).
        On a re-run, owned entries the new run did not produce are removed (e.g. ``frames/``
        of an earlier bake, re-baked with ``--no-ply``); other entries are kept.
    last : sequence of str
        Entries that mark the folder complete (moved in last, removed first).
    command : str, optional
        The command writing the folder (the ``command`` of its ``manifest.json``): a folder
        whose ``manifest.json`` was written by another command is refused.
    lock : bool
        Hold :func:`output_lock` of ``final`` during the block (and clean the leftovers of
        killed runs first).

    Yields
    ------
    Path
        The staging folder to write into (with the layout of ``final``).

    Raises
    ------
    InputError
        Bad output folder (see :func:`check_output_dir`), a folder of another command, a
        folder in use by another run (:class:`OutputLockedError`), or a write that failed
        (a full disk, a read-only file system...), naming ``final``. The staging folder is
        removed whenever the block raises; the previous result stays as it was.
    """
    p = check_output_dir(final)
    with output_lock(p, command=command or "") if lock else contextlib.nullcontext():
        if lock:
            cleanup_leftovers(p)
        if command:
            _refuse_foreign(p, command)
        tag = f"{os.getpid()}-{secrets.token_hex(3)}"
        try:
            if p.is_dir():
                stage = p / f"{STAGE_PREFIX}{tag}"
            else:
                p.parent.mkdir(parents=True, exist_ok=True)
                stage = p.parent / f".{p.name}.tmp-{tag}"
            stage.mkdir()
        except OSError as err:
            raise output_error(p, err) from None
        _ACTIVE.add(str(stage))
        try:
            try:
                with _public_log_paths(stage, p):
                    yield stage
            except BaseException as err:
                _unstage_error(err, stage, p)
                translated = (
                    output_error(p, err, stage=stage)
                    if isinstance(err, Exception) and not isinstance(err, InputError)
                    else None
                )
                shutil.rmtree(stage, ignore_errors=True)
                if translated is not None and (
                    isinstance(err, OSError) or "no space left" in translated.problem
                ):
                    raise translated from err
                raise
            try:
                _publish(stage, p, owned=owned, last=last)
            except OSError as err:
                translated = output_error(p, err, stage=stage)
                shutil.rmtree(stage, ignore_errors=True)
                raise translated from err
        finally:
            _ACTIVE.discard(str(stage))


def _stage_prefixes(stage: Path, final: Path) -> list[tuple[str, str]]:
    """``(staging prefix, final prefix)`` pairs, longest first: the staging folder as given,
    absolute and with symbolic links resolved, each mapped to the same form of ``final``."""
    pairs = {
        str(stage): str(final),
        os.path.abspath(stage): os.path.abspath(final),
        os.path.realpath(stage): os.path.join(os.path.realpath(final.parent), final.name),
    }
    return sorted(pairs.items(), key=lambda kv: -len(kv[0]))


def unstage_text(text: str, stage: PathLike, final: PathLike) -> str:
    """``text`` with every path inside the staging folder ``stage`` named as the path the
    user gave (inside ``final``), temporary file names included
    (``OUT/.smear-stage.tmp-1-ab/frames/.frame_0003.tmp-1-cd.ply`` ->
    ``OUT/frames/frame_0003.ply``)."""
    if not text:
        return text
    out = text
    for staged, public in _stage_prefixes(Path(stage), Path(final)):
        if staged == public or staged not in out:
            continue
        pattern = re.compile(re.escape(staged) + r"((?:/[^\s'\"(),:;]*)?)")

        def repl(m: re.Match[str], public: str = public) -> str:
            rest = m.group(1).strip("/")
            return os.path.join(public, _public_name(Path(rest))) if rest else public

        out = pattern.sub(repl, out)
    return out


class _PublicPaths(logging.Filter):
    """Rewrites the log records that name paths in a staging folder to name the paths
    they are published as (:func:`unstage_text`)."""

    def __init__(self, stage: Path, final: Path) -> None:
        super().__init__()
        self.stage, self.final = stage, final

    def filter(self, record: logging.LogRecord) -> bool:
        try:
            text = record.getMessage()
        except (TypeError, ValueError):  # a record that does not format: left to logging
            return True
        if self.stage.name in text:
            record.msg, record.args = unstage_text(text, self.stage, self.final), None
        return True


@contextlib.contextmanager
def _public_log_paths(stage: Path, final: Path) -> Iterator[None]:
    """While writing into ``stage``, log lines name the published paths (a video's
    ``wrote mp4 OUT/thrown/turntable.mp4``, not the hidden staging folder, gone once
    published): a filter on the handlers of the root and ``harness`` loggers (the
    console's and a batch's ``run.log``)."""
    f = _PublicPaths(stage, final)
    handlers = {h for name in ("", "harness") for h in logging.getLogger(name).handlers}
    for h in handlers:
        h.addFilter(f)
    try:
        yield
    finally:
        for h in handlers:
            h.removeFilter(f)


def _unstage_error(err: BaseException, stage: Path, final: Path) -> None:
    """Rename, in place, the staging paths an error raised inside :func:`staged_output`
    names (its arguments, and an :class:`InputError`'s ``path`` and ``problem``), so the
    message names the output folder the user gave, never the hidden staging folder."""
    try:
        if isinstance(err, InputError):
            err.path = unstage_text(err.path, stage, final)
            err.problem = unstage_text(err.problem, stage, final)
        if not isinstance(err, OSError):  # output_error names those (relative to stage)
            err.args = tuple(
                unstage_text(a, stage, final) if isinstance(a, str) else a for a in err.args
            )
    except (AttributeError, TypeError):  # an exception type with read-only fields
        pass


def _refuse_foreign(folder: Path, command: str) -> None:
    m = folder / "manifest.json"
    if not m.is_file():
        return
    try:
        data = json.loads(m.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return
    other = data.get("command") if isinstance(data, dict) else None
    if isinstance(other, str) and other and other != command:
        raise InputError(
            folder,
            f"holds the output of `smear {other}`, not of `smear {command}`: choose another folder",
        )


def _publish(stage: Path, final: Path, *, owned: Iterable[str] | None, last: Sequence[str]) -> None:
    if stage.parent != final:  # a sibling: the folder did not exist
        if final.exists():  # pragma: no cover - only without the lock
            raise InputError(final, "appeared while it was being written")
        os.rename(stage, final)
        return
    names = {e.name for e in _scandir(stage)}
    journal = {
        "remove": sorted(set(owned or ()) - names - {JOURNAL}),
        "last": [n for n in last],
    }
    write_text(stage / JOURNAL, json.dumps(journal))
    _roll_forward(stage, final)


def _roll_forward(stage: Path, final: Path) -> None:
    """Publish the entries of ``stage`` into ``final`` (idempotent: a publish killed half-way
    is finished by calling it again)."""
    journal = json.loads((stage / JOURNAL).read_text(encoding="utf-8"))
    last = [str(n) for n in journal.get("last", [])]
    for n in last:  # the folder reads as incomplete while entries are swapped
        target = final / n
        if target.is_file() or target.is_symlink():
            target.unlink()
    entries = [e.name for e in _scandir(stage) if e.name != JOURNAL]
    for n in sorted(e for e in entries if e not in last):
        _move_in(stage / n, final / n)
    for n in journal.get("remove", []):
        if n not in last and "/" not in n and n not in (".", ".."):
            _remove(final / str(n))
    for n in last:
        if (stage / n).exists():
            _move_in(stage / n, final / n)
    shutil.rmtree(stage, ignore_errors=True)


def _move_in(src: Path, dst: Path) -> None:
    if src.is_dir() and not src.is_symlink():
        if dst.exists() and not dst.is_dir():
            dst.unlink()
        replace_dir(src, dst)
    else:
        if dst.is_dir() and not dst.is_symlink():
            shutil.rmtree(dst)
        os.replace(src, dst)
