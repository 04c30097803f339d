"""One run at a time per results folder: ``results/<study>/run.lock``.

The lock is an advisory ``flock`` on ``run.lock``, which also records who holds it (pid, host,
start time, the process's kernel start tick). The kernel drops a ``flock`` when its process dies,
even by SIGKILL, so a lock file whose ``flock`` can be taken belongs to a run that is gone: it is
recovered with a notice. As a second guard (file systems that do not share ``flock`` between
hosts), a recorded holder on this host whose pid is still alive with the same start tick, or a
holder on another host, is never taken over.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import socket
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

__all__ = ["LOCK_NAME", "LockHolder", "RunLockedError", "active_run", "read_holder", "run_lock"]

LOCK_NAME = "run.lock"


class RunLockedError(ValueError):
    """Another run holds the results folder (one line, for the CLI's exit status 2)."""


@dataclass(frozen=True)
class LockHolder:
    """Who holds (or held) a lock.

    Attributes
    ----------
    pid : int
    host : str
    started : str
        ISO 8601 UTC time the run took the lock.
    proc_start : str or None
        The process's start time in clock ticks since boot (``/proc/<pid>/stat`` field 22), which
        tells a live holder from an unrelated process that re-used its pid; None off Linux.
    """

    pid: int
    host: str
    started: str
    proc_start: str | None = None

    def describe(self) -> str:
        """``pid 123 on host h since 2024-01-01T00:00:00+00:00``."""
        return f"pid {self.pid} on host {self.host} since {self.started}"


def _proc_start(pid: int) -> str | None:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    # The command name (field 2) is in parentheses and may contain spaces: split after it.
    fields = stat[stat.rfind(")") + 2 :].split()
    return fields[19] if len(fields) > 19 else None


def _alive(holder: LockHolder) -> bool:
    """Whether the holder's process still runs (on this host)."""
    try:
        os.kill(holder.pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass  # exists, owned by someone else
    if holder.proc_start is not None:
        now = _proc_start(holder.pid)
        if now is not None and now != holder.proc_start:
            return False  # the pid was re-used by another process
    return True


def read_holder(path: Path) -> LockHolder | None:
    """The holder recorded in a lock file (None if missing, empty or unreadable)."""
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
        return LockHolder(int(data["pid"]), str(data["host"]), str(data["started"]),
                          None if data.get("proc_start") is None else str(data["proc_start"]))
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _me() -> LockHolder:
    return LockHolder(
        pid=os.getpid(), host=socket.gethostname(),
        started=datetime.now(timezone.utc).isoformat(timespec="seconds"),
        proc_start=_proc_start(os.getpid()),
    )


def _refusal(folder: Path, holder: LockHolder | None, why: str) -> RunLockedError:
    who = holder.describe() if holder is not None else "another process"
    return RunLockedError(
        f"{folder}: results folder in use by another run ({who}; {why}); wait for it to finish, "
        f"or delete {folder / LOCK_NAME} if you are sure that run is gone"
    )


def active_run(folder: Path) -> LockHolder | None:
    """The live run that holds ``folder``'s lock, if one does (None: no run, or the lock of a
    run that was killed)."""
    holder = read_holder(Path(folder) / LOCK_NAME)
    if holder is None or holder.host != socket.gethostname() or not _alive(holder):
        return None
    return holder


def _notice(text: str) -> None:
    print(text, file=sys.stderr)


def _open_locked(path: Path) -> int | None:
    """An fd holding ``flock`` on the file at ``path`` (None if another process holds it)."""
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            return None
        except BaseException:
            os.close(fd)
            raise
        # A releasing run unlinks the file before it lets go: make sure ours is still the one
        # at the path, or we would hold a lock nobody else can see.
        try:
            same = os.fstat(fd).st_ino == os.stat(path).st_ino
        except FileNotFoundError:
            same = False
        if same:
            return fd
        os.close(fd)


@contextlib.contextmanager
def run_lock(folder: Path, *, notify: Callable[[str], None] = _notice) -> Iterator[LockHolder]:
    """Hold the run lock of a results folder for the duration of the ``with`` block.

    Parameters
    ----------
    folder : Path
        The study's results folder (created if missing).
    notify : callable
        Receives the one-line notice when a stale lock of a killed run is recovered.

    Yields
    ------
    LockHolder
        This process's record in the lock file.

    Raises
    ------
    RunLockedError
        If another live run holds the folder; the message names its pid, host and start time.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / LOCK_NAME
    fd = _open_locked(path)
    if fd is None:
        raise _refusal(folder, read_holder(path), "its lock is held")
    try:
        previous = read_holder(path)
        if previous is not None:
            if previous.host != socket.gethostname():
                raise _refusal(folder, previous, "cannot check a process on another host")
            if previous.pid != os.getpid() and _alive(previous):
                raise _refusal(folder, previous, "that process is still alive")
            notify(f"workbench: recovered a stale lock in {folder} left by {previous.describe()}, "
                   "which is no longer running")
        me = _me()
        os.ftruncate(fd, 0)
        os.pwrite(fd, (json.dumps(me.__dict__) + "\n").encode(), 0)
        os.fsync(fd)
    except BaseException:
        os.close(fd)
        raise
    try:
        yield me
    finally:
        # Unlink while still holding the flock (see _open_locked), then let go.
        with contextlib.suppress(FileNotFoundError):
            os.unlink(path)
        os.close(fd)

