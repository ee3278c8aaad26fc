"""Files a session leaves behind: their permission bits, and the router's temporary password folder.

* :func:`data_file_mode` / :func:`create_data_file`: recordings (and exports) are created with mode
  :data:`DEFAULT_DATA_FILE_MODE` (0640: the owner writes, the owner's group reads, others
  nothing), whatever the process's umask; ``$CHRONOS_FILE_MODE`` (octal, e.g. ``0600`` or
  ``0644``) or an explicit ``mode`` changes it.
* :func:`make_auth_dir` / :func:`remove_stale_auth_dirs`: the embedded router reads its
  user/password dictionary from a file, so the server writes one into a private temporary folder
  named ``chronos-auth-<pid>-<random>`` (0700, the file 0600). The folder is removed as soon as the
  router has read it and again on every exit path; a folder left by a server that was killed
  (its pid no longer runs) is removed at the next start.
"""

from __future__ import annotations

import os
import re
import shutil
import stat
import tempfile
import time
from pathlib import Path
from typing import IO

__all__ = ["DEFAULT_DATA_FILE_MODE", "FILE_MODE_ENV", "data_file_mode", "create_data_file",
           "AUTH_DIR_PREFIX", "make_auth_dir", "remove_stale_auth_dirs"]

DEFAULT_DATA_FILE_MODE = 0o640
FILE_MODE_ENV = "CHRONOS_FILE_MODE"
AUTH_DIR_PREFIX = "chronos-auth-"
_AUTH_DIR = re.compile(r"^chronos-auth-(\d+)-[A-Za-z0-9_]+$")
_LEGACY_AUTH_DIR = re.compile(r"^chronos-auth-[A-Za-z0-9_]+$")  # without the pid (older servers)
_LEGACY_MIN_AGE_S = 24 * 3600.0


def parse_mode(text: str, where: str = FILE_MODE_ENV) -> int:
    """An octal permission string (``640``, ``0640``, ``0o640``) as an int; ValueError naming ``where``."""
    t = text.strip().lower().removeprefix("0o")
    try:
        mode = int(t, 8)
    except ValueError:
        raise ValueError(f"{where}={text!r}: expected an octal file mode such as 0640") from None
    if mode & ~0o777:
        raise ValueError(f"{where}={text!r}: only permission bits (0000-0777) are accepted")
    if not mode & stat.S_IWUSR or not mode & stat.S_IRUSR:
        raise ValueError(f"{where}={text!r}: the owner must be able to read and write the file")
    return mode


def data_file_mode(mode: int | None = None) -> int:
    """The mode for a new recording or export: ``mode``, else ``$CHRONOS_FILE_MODE``, else 0640."""
    if mode is not None:
        return parse_mode(f"{mode:o}", "file mode")
    env = os.environ.get(FILE_MODE_ENV)
    return parse_mode(env) if env else DEFAULT_DATA_FILE_MODE


def create_data_file(path: str | os.PathLike, mode: int | None = None, *, exclusive: bool = True) -> IO[bytes]:
    """Create ``path`` for binary writing with exactly :func:`data_file_mode` (the umask does not
    widen or narrow it); ``exclusive``: fail if it exists (FileExistsError)."""
    m = data_file_mode(mode)
    flags = os.O_WRONLY | os.O_CREAT | (os.O_EXCL if exclusive else os.O_TRUNC)
    fd = os.open(path, flags, m)
    try:
        os.fchmod(fd, m)
    except OSError:
        os.close(fd)
        raise
    return os.fdopen(fd, "wb")


def _pid_alive(pid: int) -> bool:
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process: alive
        return True
    return True


def remove_stale_auth_dirs(tmp_root: str | os.PathLike | None = None) -> list[Path]:
    """Remove this user's ``chronos-auth-<pid>-*`` folders whose server no longer runs (and older
    ones without a pid, after a day); return what was removed."""
    root = Path(tmp_root or tempfile.gettempdir())
    removed: list[Path] = []
    try:
        entries = list(root.iterdir())
    except OSError:
        return removed
    uid = os.getuid()
    now = time.time()
    for p in entries:
        if not p.name.startswith(AUTH_DIR_PREFIX):
            continue
        try:
            st = p.lstat()
        except OSError:
            continue
        if not stat.S_ISDIR(st.st_mode) or st.st_uid != uid:
            continue
        m = _AUTH_DIR.match(p.name)
        if m:
            if int(m.group(1)) == os.getpid() or _pid_alive(int(m.group(1))):
                continue
        elif not (_LEGACY_AUTH_DIR.match(p.name) and now - st.st_mtime > _LEGACY_MIN_AGE_S):
            continue
        shutil.rmtree(p, ignore_errors=True)
        if not p.exists():
            removed.append(p)
    return removed


def make_auth_dir(tmp_root: str | os.PathLike | None = None) -> Path:
    """A new private folder (0700) for the router's password dictionary, named after this pid."""
    d = Path(tempfile.mkdtemp(prefix=f"{AUTH_DIR_PREFIX}{os.getpid()}-", dir=tmp_root))
    os.chmod(d, 0o700)
    return d
