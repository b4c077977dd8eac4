"""Batches of files replaced whole or not at all, and output locations checked before work.

Every batch is written by :func:`write_files_atomically`: each file goes to a temporary sibling
first; once all are complete a commit journal naming them is written (one atomic rename: the
commit point), then the files are renamed into place and the journal is removed. A process
killed before the commit point leaves the old files untouched (its temporary files are removed
by the next writer or reader of that directory); one killed after it leaves a journal that the
next reader or writer rolls forward (:func:`recover`), so nobody ever sees old and new files
mixed.

A batch holds an exclusive lock on each of its directories (``flock`` on the directory itself,
:func:`directory_lock`) from its first temporary file to its last rename, and so do
:func:`recover` and the bundle readers: two writers of one directory take turns (the later one's
files win, whole), and no recovery runs while a live batch is between its journal and its
renames. The kernel drops a killed process's lock.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import secrets
import tempfile
import threading
from collections.abc import Callable, Iterator
from pathlib import Path

try:
    import fcntl
except ImportError:  # not POSIX: batches are still atomic, just not mutually excluded
    fcntl = None

from hydroilqr.core.errors import InputError, one_line

JOURNAL_PREFIX = ".hydroilqr-commit."
# Temporary files are named .NAME.PID.RANDOM.tmp: a temp whose writer is dead is stale.
_TEMP = re.compile(r"^\.(?P<name>.+?)\.(?:(?P<pid>\d+)\.)?[A-Za-z0-9_]{8}\.tmp$")

_LEGACY_NAMES = frozenset({"result.npz", "result.json", "convergence.png", "mpc.npz", "mpc.json",
                           "checkpoint.npz", "checkpoint.json"})

# Test hook: called as _fault_hook(stage, index) at "written" (all temps complete), "committed"
# (journal in place) and "renamed" (after the index-th rename); tests kill the process there.
_fault_hook: Callable[[str, int], None] | None = None


def write_files_atomically(files: dict[Path, bytes]) -> None:
    """Writes a batch of files so that readers see all of them replaced or none.

    See the module docstring: temporary siblings, a commit journal, renames. An error while
    writing leaves the previous files (if any) untouched and no temporary file behind.

    Args:
        files: Path -> contents. Parent directories are created as needed.
    """
    files = {Path(path): data for path, data in files.items()}
    if not files:
        return
    directories = list(dict.fromkeys(path.parent for path in files))
    for directory in directories:
        directory.mkdir(parents=True, exist_ok=True)
    with contextlib.ExitStack() as locks:
        for directory in sorted(directories, key=lambda d: os.path.realpath(d)):
            locks.enter_context(directory_lock(directory))  # one order: no deadlock
        for directory in directories:
            recover(directory)  # finish or discard an earlier interrupted batch first
        _write_batch(files)


def _write_batch(files: dict[Path, bytes]) -> None:
    """Temporary files, the commit journal and the renames (the directories locked)."""
    temps: list[tuple[Path, Path]] = []
    mode = 0o666 & ~_umask()
    committed = False
    root = next(iter(files)).parent
    journal = root / f"{JOURNAL_PREFIX}{os.getpid()}.{secrets.token_hex(4)}.json"
    try:
        for path, data in files.items():
            path.parent.mkdir(parents=True, exist_ok=True)
            temps.append((_write_temp(path, data, mode), path))
        _fire("written", 0)
        entries = [[os.path.relpath(tmp, root), os.path.relpath(path, root)]
                   for tmp, path in temps]
        os.replace(_write_temp(journal, json.dumps(entries).encode(), mode), journal)
        _fsync_directory(root)
        committed = True
        _fire("committed", 0)
        for i, (tmp, path) in enumerate(temps):
            # A concurrent reader may have rolled this batch forward already (see recover).
            with contextlib.suppress(FileNotFoundError):
                os.replace(tmp, path)
            _fire("renamed", i)
        for directory in dict.fromkeys(path.parent for path in files):
            _fsync_directory(directory)
        with contextlib.suppress(FileNotFoundError):
            journal.unlink()
    finally:
        if not committed:
            for tmp, _ in temps:
                with contextlib.suppress(FileNotFoundError):
                    tmp.unlink()


def recover(directory: str | Path) -> None:
    """Completes interrupted batches in ``directory`` and removes stale temporary files.

    Rolls every commit journal forward (renames whatever of its files is still temporary,
    in commit order), then deletes temporary files whose writing process is gone.

    Raises:
        InputError: The directory holds an interrupted batch that cannot be completed here
            (e.g. it is read-only).
    """
    directory = Path(directory)
    with directory_lock(directory):  # no live batch commits meanwhile (its temps look stale)
        _recover(directory)


def _recover(directory: Path) -> None:
    try:
        journals = sorted(directory.glob(f"{JOURNAL_PREFIX}*.json"),
                          key=lambda p: p.stat().st_mtime_ns)
        for journal in journals:
            try:
                entries = json.loads(journal.read_bytes())
            except FileNotFoundError:
                continue  # its writer (still running) finished meanwhile
            except (ValueError, UnicodeDecodeError):
                entries = []  # cannot happen with a completed rename; nothing to roll forward
            for tmp, final in entries:
                with contextlib.suppress(FileNotFoundError):  # already renamed (or by its writer)
                    os.replace(directory / tmp, directory / final)
            with contextlib.suppress(FileNotFoundError):
                journal.unlink()
        for path in directory.iterdir():
            match = _TEMP.match(path.name)
            if match and not _alive(match["pid"], match["name"]):
                with contextlib.suppress(FileNotFoundError):
                    path.unlink()
    except PermissionError as exc:
        raise InputError(f"{directory} holds an interrupted write that cannot be completed "
                         f"here ({one_line(exc)}); rerun with write access to it") from exc


# Locks this process holds: real path -> [thread lock, directory fd or None, depth]. A thread
# that holds a directory may take it again (a batch recovers its own directory).
_HELD: dict[str, list] = {}
_HELD_GUARD = threading.Lock()


@contextlib.contextmanager
def directory_lock(directory: str | Path) -> Iterator[None]:
    """Holds an exclusive lock on ``directory`` (re-entrant within a thread, exclusive between
    threads and processes). Where a directory cannot be opened or locked (it does not exist, a
    file system without ``flock``) it is not locked: nobody can write there either, or nothing
    would be gained."""
    key = os.path.realpath(directory)
    with _HELD_GUARD:
        entry = _HELD.setdefault(key, [threading.RLock(), None, 0])
    with entry[0]:
        if entry[2] == 0:
            entry[1] = _flock(key)
        entry[2] += 1
        try:
            yield
        finally:
            entry[2] -= 1
            if entry[2] == 0 and entry[1] is not None:
                os.close(entry[1])  # releases the flock
                entry[1] = None


def _flock(path: str) -> int | None:
    if fcntl is None:
        return None
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
    except OSError:
        os.close(fd)
        return None
    return fd


def _forget_locks() -> None:
    """In a forked child: the parent's locks are not the child's to hold or release."""
    for entry in _HELD.values():
        if entry[1] is not None:
            with contextlib.suppress(OSError):
                os.close(entry[1])
    _HELD.clear()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_locks)


def _write_temp(path: Path, data: bytes, mode: int) -> Path:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.{os.getpid()}.",
                               suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(tmp, mode)  # mkstemp creates 0600; results should be readable like any file
    except OSError as exc:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        if exc.filename is None:  # a full disk names no file: name the one being written
            raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from exc
        raise
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    return Path(tmp)


def _fire(stage: str, index: int) -> None:
    if _fault_hook is not None:
        _fault_hook(stage, index)


def _fsync_directory(directory: Path) -> None:
    """Makes renames in ``directory`` durable (a no-op where directories cannot be opened)."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _alive(pid: str | None, name: str) -> bool:
    """Whether the process that wrote a temporary file may still be writing it."""
    if pid is None:
        # Written before temporary names carried the writer's pid: only ours are removed.
        return name not in _LEGACY_NAMES
    if int(pid) == os.getpid():
        return True
    try:
        os.kill(int(pid), 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True
    return True


def _umask() -> int:
    current = os.umask(0)
    os.umask(current)
    return current


def check_output_dir(path: str | Path, option: str = "--output") -> Path:
    """Checks, before any work, that ``path`` can become (or is) a writable directory.

    Nothing is created: the nearest existing ancestor is probed with a temporary file.

    Raises:
        InputError: ``path`` (or an ancestor) is a file, or the location is not writable.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise InputError(f"{option} {path} exists and is not a directory")
    existing = path
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        raise InputError(f"{option} {path}: {existing} is not a directory")
    try:
        fd, probe = tempfile.mkstemp(dir=existing, prefix=f".hydroilqr-probe.{os.getpid()}.",
                                     suffix=".tmp")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise InputError(f"{option} {path}: cannot write in {existing} "
                         f"({exc.strerror or one_line(exc)})") from exc
    return path


def check_output_file(path: str | Path, option: str = "--output") -> Path:
    """Checks, before any work, that a file can be written at ``path``."""
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{option} {path} is a directory, not a file")
    check_output_dir(path.parent, option)
    return path
