"""What camarray promises about its outputs under faults: one writer per output directory, and a failed write
(a full disk, a quota, an I/O error, a read-only file system) ends in one line saying what failed and what to do.

* :func:`output_lock` — an advisory lock (``flock``) on ``.<name>.lock`` beside an output directory, held for
  as long as a command writes into it. A second writer exits at once naming the first (its process id and
  since when); the kernel drops the lock of a process that dies, so a lock file left by a killed process is
  taken over, and that is said.
* :class:`WriteError` — an ``OSError`` on write, as a :class:`~common.errors.CamarrayError`: the
  command line prints it as one line with exit status 2. Nothing claims completeness after it (every capture,
  part and sample is marked complete last, atomically), and the same command run again resumes.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import hashlib
import json
import os
import shutil
import sys
import time

from common.errors import CamarrayError

__all__ = ["nearest_existing", "file_sha256", "WriteError", "WRITE_ERRNOS", "write_error", "output_lock", "OutputBusy", "free_bytes", "lock_path"]

#: the errors of a write that the user can act on: space, quota, the device, a read-only mount
WRITE_ERRNOS = (errno.ENOSPC, errno.EDQUOT, errno.EIO, errno.EROFS)


_HELD: set[str] = set()  #: the lock files this process holds


class WriteError(CamarrayError, OSError):
    """A file could not be written (disk full, quota, I/O error, read-only file system)."""


class OutputBusy(CamarrayError):
    """Another process is writing the same output directory."""


def file_sha256(path: str) -> str:
    """The SHA-256 of a file's bytes, hex (read in 1 MiB blocks)."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def nearest_existing(path: str) -> str:
    """``path`` (absolute) if it exists, else its nearest existing ancestor: where it would be made."""
    probe = os.path.abspath(path)
    while not os.path.exists(probe) and os.path.dirname(probe) != probe:
        probe = os.path.dirname(probe)
    return probe


def free_bytes(path: str) -> int:
    """Free space for an unprivileged writer on the file system that holds ``path`` (or would hold it)."""
    return shutil.disk_usage(nearest_existing(path)).free


def write_error(exc: OSError, need_bytes: int | None = None) -> WriteError:
    """The one-line error of a failed write: what failed, where, and (when it is known) the space the job
    needs."""
    where = exc.filename or "the output"
    what = exc.strerror or os.strerror(exc.errno) if exc.errno else str(exc)
    need = f"; the job needs about {need_bytes / 1e6:.0f} MB" if need_bytes else ""
    try:
        free = f", {free_bytes(where) / 1e6:.1f} MB are free there" if exc.filename else ""
    except OSError:
        free = ""
    fix = {errno.EROFS: "choose a writable --out", errno.EIO: "check the disk"}.get(
        exc.errno, "free space or choose another --out")
    return WriteError(exc.errno or errno.EIO, f"could not write {where}: {what}{need}{free}; {fix}, then run the "
                      "same command again (finished work is kept and resumed; nothing is marked complete)")


def lock_path(directory: str) -> str:
    """The lock file of an output directory: ``.<name>.lock`` beside it (never inside: the directory's own
    content stays what its readers expect)."""
    d = os.path.abspath(directory)
    return os.path.join(os.path.dirname(d), f".{os.path.basename(d)}.lock")


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


@contextlib.contextmanager
def output_lock(directory: str, option: str = "--out", log=None):
    """Hold the advisory lock of ``directory`` while the body writes into it; :class:`OutputBusy` at once if
    another live process holds it. ``log`` (a callable) hears when a dead process's lock is taken over.
    Re-entrant: a process that holds the lock already (two outputs of one command in one directory) holds it
    once."""
    path = lock_path(directory)
    if path in _HELD:
        yield
        return
    os.makedirs(os.path.dirname(path), exist_ok=True)
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _read_holder(fd)
            os.close(fd)
            since = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(holder.get("since", 0)))
            raise OutputBusy(f"{directory} is being written by process {holder.get('pid', '?')} (since {since}); "
                             f"wait for it or choose another {option}") from None
        try:
            same = os.fstat(fd).st_ino == os.stat(path).st_ino
        except FileNotFoundError:  # the holder released (and removed) it between our open and our lock
            same = False
        if same:
            break
        os.close(fd)
    previous = _read_holder(fd)
    if previous.get("pid") and previous["pid"] != os.getpid() and not _pid_alive(previous["pid"]):
        (log or (lambda m: print(m, file=sys.stderr)))(
            f"camarray: taking over {directory} from process {previous['pid']}, which is gone")
    os.ftruncate(fd, 0)
    os.pwrite(fd, json.dumps({"pid": os.getpid(), "since": time.time()}).encode(), 0)
    _HELD.add(path)
    try:
        yield
    finally:
        _HELD.discard(path)
        with contextlib.suppress(OSError):
            os.unlink(path)
        os.close(fd)


def _read_holder(fd: int) -> dict:
    try:
        data = json.loads(os.pread(fd, 4096, 0) or b"{}")
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}
