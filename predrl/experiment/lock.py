"""One writer per experiment: a lock file `.lock` in the experiment folder.

The file is created atomically (O_CREAT | O_EXCL) and holds one JSON line: pid, host, start
time and a random token of the holder (its workers check it before writing: `holds`). A second
process on the same experiment finds it and either stops (one line naming the holder; the
runner exits 2) or, with `runner.wait_for_lock=true`, polls until it is free. A lock whose
holder is gone (same host, pid no longer alive) is stale and taken over; a lock held on another
host is never taken over (remove the file by hand if that host is dead).
The lock is hidden (leading '.'), so no reader of the results sees it.
"""

from __future__ import annotations

import json
import os
import secrets
import socket
import sys
import time
from pathlib import Path

LOCK_NAME = ".lock"
POLL_S = 0.2


class LockHeld(Exception):
    """The experiment is being written by another live process; the message is one line."""


def _host() -> str:
    return socket.gethostname()


def pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    return True


def read_holder(path: Path) -> dict | None:
    """The holder recorded in a lock file, or None if it does not exist; {} if unreadable."""
    try:
        text = path.read_text()
    except FileNotFoundError:
        return None
    except OSError:
        return {}
    try:
        d = json.loads(text)
    except ValueError:
        return {}
    return d if isinstance(d, dict) else {}


def describe(holder: dict) -> str:
    if not holder:
        return "an unknown process (lock file being written or unreadable)"
    started = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(holder.get("started", 0)))
    return f"pid {holder.get('pid')} on host {holder.get('host')} since {started}"


def is_stale(holder: dict | None) -> bool:
    """A recorded holder on this host whose process is gone."""
    if not holder or holder.get("host") != _host():
        return False
    pid = holder.get("pid")
    return isinstance(pid, int) and pid != os.getpid() and not pid_alive(pid)


def holds(directory: str | os.PathLike, pid: int, token: str) -> bool:
    """Whether the lock of the experiment folder is the one process `pid` took with `token`
    (`ExperimentLock.token`): a worker checks it before it writes a run file."""
    holder = read_holder(Path(directory) / LOCK_NAME)
    return bool(holder) and holder.get("host") == _host() and holder.get("pid") == pid \
        and holder.get("token") == token


def live_holder(directory: str | os.PathLike) -> dict | None:
    """The holder of the experiment folder's lock if it is held (not stale), else None."""
    holder = read_holder(Path(directory) / LOCK_NAME)
    if holder is None or is_stale(holder):
        return None
    return holder


class ExperimentLock:
    """`with ExperimentLock(dir, wait=False):` holds the lock of one experiment folder."""

    def __init__(self, directory: str | os.PathLike, *, wait: bool = False):
        self.directory = Path(directory)
        self.path = self.directory / LOCK_NAME
        self.wait = wait
        self.held = False
        self._content = ""
        self.token = ""  # the random token of the lock this object took (`holds`)

    def _try_create(self) -> bool:
        self.token = secrets.token_hex(4)
        self._content = json.dumps({"pid": os.getpid(), "host": _host(),
                                    "started": round(time.time(), 3), "token": self.token})
        try:
            fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            return False
        with os.fdopen(fd, "w") as f:
            f.write(self._content + "\n")
        return True

    def _take_over(self, holder: dict) -> None:
        """Remove a stale lock, but only the one judged stale: move it aside first and put it
        back if another process replaced it in between."""
        aside = self.directory / f".lock.stale.{os.getpid()}.{secrets.token_hex(4)}"
        try:
            os.rename(self.path, aside)
        except FileNotFoundError:
            return
        moved = read_holder(aside)
        if moved != holder:
            try:
                os.link(aside, self.path)  # fails if a new lock exists already
            except OSError:
                pass
        aside.unlink(missing_ok=True)

    def acquire(self) -> None:
        self.directory.mkdir(parents=True, exist_ok=True)
        told = False
        while True:
            if self._try_create():
                self.held = True
                return
            holder = read_holder(self.path)
            if holder is None:
                continue  # released in between
            if is_stale(holder):
                self._take_over(holder)
                continue
            msg = (f"experiment {self.directory} is being written by {describe(holder)} "
                   f"(lock {self.path})")
            if not self.wait:
                raise LockHeld(msg + "; wait for it, or set runner.wait_for_lock=true")
            if not told:
                print(f"predrl: waiting: {msg}", file=sys.stderr)
                told = True
            time.sleep(POLL_S)

    def release(self) -> None:
        if not self.held:
            return
        self.held = False
        try:
            if self.path.read_text().strip() == self._content:
                self.path.unlink()
        except FileNotFoundError:
            pass

    def __enter__(self):
        self.acquire()
        return self

    def __exit__(self, *exc):
        self.release()
        return False
