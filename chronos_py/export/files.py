"""Recording files on the command line: which are MCAP files at all, and which belong together.

Shared by ``chronos-export`` and ``chronos-analyze``: a file that is empty or not MCAP is refused
with one line saying so (a killed server's file is MCAP with a cut end: that one is "truncated"
and read up to its last complete chunk, not refused), and the files of one session - ``S.mcap``
and its resumptions ``S.resume1.mcap``, ... - are grouped by the session id in their metadata.
"""

from __future__ import annotations

from pathlib import Path

#: The 8 bytes every MCAP file starts with (magic + major version "0").
MCAP_MAGIC = b"\x89MCAP0\r\n"


def mcap_file_problem(path: str | Path) -> str | None:
    """None when ``path`` starts like an MCAP file, else a short reason (empty, not MCAP, ...)."""
    p = Path(path)
    try:
        with open(p, "rb") as f:
            head = f.read(len(MCAP_MAGIC))
    except IsADirectoryError:
        return "is a folder, not a recording"
    except OSError as exc:
        return f"cannot be read ({exc.strerror or exc})"
    if not head:
        return "is empty (0 bytes), not a recording"
    if head != MCAP_MAGIC:
        if head[:5] == MCAP_MAGIC[:5]:
            return f"is an MCAP file of an unsupported version ({head[5:6]!r})"
        return f"is not an MCAP recording (it starts with {head[:8]!r}, not the MCAP magic)"
    return None


def expand_inputs(inputs: list[str]) -> list[Path]:
    """The recording files named by ``inputs``: files as given, folders by their ``*.mcap``
    (sorted). FileNotFoundError naming the argument when it is neither or a folder has none."""
    out: list[Path] = []
    for s in inputs:
        p = Path(s)
        if p.is_dir():
            found = sorted(p.glob("*.mcap"))
            if not found:
                raise FileNotFoundError(f"{p}: no .mcap recordings in this folder")
            out += found
        elif p.is_file():
            out.append(p)
        else:
            raise FileNotFoundError(f"{p}: no such recording or folder")
    return out
