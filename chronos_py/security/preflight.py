"""Checks made before a session starts, so that a session never begins that cannot be recorded.

:func:`check_recording_dir` creates the recording folder if needed, writes and fsyncs a probe
file of ``probe_bytes`` there (this catches read-only mounts, missing permissions and a full
disk even for root, who ignores permission bits) and checks the free space against
``min_free_bytes``. Any failure raises :class:`PreflightError` whose message says what is wrong,
where, and what to do.
"""

from __future__ import annotations

import errno
import os
import shutil
from pathlib import Path

__all__ = ["PreflightError", "check_recording_dir", "DEFAULT_MIN_FREE_BYTES"]

#: default free space required in the recording folder: 256 MiB. A session records ~1.8 MiB per
#: minute with 5 participants and ~22 MiB per minute with 100 (benchmarks/bench_soak.py,
#: docs/performance.md), so this covers the 5-participant five-condition protocol (~30 min) several
#: times over, and ~10 minutes of a 100-participant session.
DEFAULT_MIN_FREE_BYTES = 256 * 1024 * 1024


class PreflightError(RuntimeError):
    """The session cannot start: the message says what, where and why."""


def _fmt(n: int) -> str:
    for unit in ("B", "KiB", "MiB", "GiB", "TiB"):
        if abs(n) < 1024 or unit == "TiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return str(n)


def check_recording_dir(path: str | os.PathLike, *, min_free_bytes: int = DEFAULT_MIN_FREE_BYTES,
                        probe_bytes: int = 4096) -> Path:
    """Make sure recordings can be written to ``path``; return it resolved.

    Raises :class:`PreflightError` if the folder cannot be created, is not a folder, is not
    writable (read-only file system, permissions), the disk is full, or fewer than
    ``min_free_bytes`` bytes are free.
    """
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise PreflightError(f"recording folder {str(p)!r} is not a folder (a file of that name exists); "
                             f"give --record another folder")
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise PreflightError(f"recording folder {str(p)!r} cannot be created: {e.strerror} "
                             f"(errno {errno.errorcode.get(e.errno, e.errno)}); give --record a writable folder") from None
    probe = p / f".chronos-write-probe-{os.getpid()}"
    try:
        fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        try:
            os.write(fd, b"\0" * probe_bytes)
            os.fsync(fd)
        finally:
            os.close(fd)
    except OSError as e:
        reason = {errno.ENOSPC: "the disk is full", errno.EDQUOT: "the disk quota is exhausted",
                  errno.EROFS: "the file system is read-only", errno.EACCES: "permission denied",
                  errno.EPERM: "operation not permitted"}.get(e.errno, e.strerror)
        raise PreflightError(f"recording folder {str(p)!r} is not writable: {reason}; "
                             f"free space or give --record a writable folder") from None
    finally:
        try:
            probe.unlink()
        except OSError:
            pass
    free = shutil.disk_usage(p).free
    if free < min_free_bytes:
        raise PreflightError(f"recording folder {str(p)!r} has only {_fmt(free)} free, the session needs "
                             f"at least {_fmt(min_free_bytes)}; free space or give --record another disk")
    return p.resolve()
