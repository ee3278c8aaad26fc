"""The coordinator's View payloads, written with numpy into fixed-layout byte rows.

    block = ViewBlock([3, 7], idx=np.array([[1, -1], [-1, 0]]), suffixes=[view_suffix("move")] * 2)
    block.set_head(view_head(tick=12, server_time_ns=t_ns, state="trial", trial_index=0))
    block.fill(fixed_x(np.array([0.5, -1.25, 2.0])))   # rows' x, the avatar's last (index -1)
    payload = block.payload(0)                          # participant 3's View, JSON bytes

Every x is written as exactly 8 characters, ``"-d.ddddd"`` or ``" d.ddddd"`` (5 decimals: a
resolution of 1e-5 screen units, far below what a screen or a hand resolves), and every slot
number right-aligned to the width of the largest. So in the views of one trial that show the same
number of balls, every ball's x sits at the same byte offset. One numpy gather then fills the x
values of all those views at once: 0.2 ms for 200 views of 200 balls on the benchmark machine,
against 2-3 ms for formatting them one by one (docs/performance.md). The padding is JSON
whitespace; a View written here validates as the same :class:`~chronos_py.wire.messages.View`
the model would write, its x rounded to 1e-5 (tested).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from chronos_py.wire.messages import TRIAL_STATES, X_LIMIT

X_WIDTH = 8  # bytes per x: sign or space, one digit, '.', five decimals
X_DECIMALS = 5
X_RESOLUTION = 10.0 ** -X_DECIMALS
assert X_LIMIT < 10, "fixed_x writes one integer digit"

_DIGITS = np.frombuffer(b"0123456789", np.uint8)
_SPACE, _MINUS = ord(" "), ord("-")
_POW = 10 ** np.arange(X_DECIMALS - 1, -1, -1, dtype=np.int64)  # 10000 ... 1


def view_head(tick: int, server_time_ns: int, state: str, trial_index: int | None) -> bytes:
    """The per-tick middle of a View payload: from ``"tick"`` to the opening ``[`` of ``balls``."""
    ti = b"null" if trial_index is None else b"%d" % int(trial_index)
    return b'"tick":%d,"server_time_ns":%d,"state":"%s","trial_index":%s,"balls":[' % (
        tick, server_time_ns, state.encode(), ti)


#: room kept for the head in a block's rows (ticks up to 10^13, i.e. 7900 years at 40 Hz)
HEAD_WIDTH = len(view_head(10**13, 2**63 - 1, max(TRIAL_STATES, key=len), 10**9))


def view_prefix(pid: int) -> bytes:
    return b'{"v":1,"participant":%d,' % pid


def view_suffix(instruction: str = "move") -> bytes:
    return b'],"instruction":"%s"}' % instruction.encode()


@lru_cache(maxsize=64)
def _ball_layout(n: int) -> tuple[bytes, int, int]:
    """The balls of a block of n slots as written, x fields blank, each followed by a comma (so
    every ball is one row of the same stride), the column where each x starts, and the stride.
    Slot numbers are right-aligned to the width of n."""
    width = len(str(n))
    balls = b"".join(b'{"slot":%*d,"x":%s},' % (width, k + 1, b" " * X_WIDTH) for k in range(n))
    return balls, len(b'{"slot":%*d,"x":' % (width, 1)), len(balls) // n if n else 0


def fixed_x(x: np.ndarray) -> np.ndarray:
    """(n,) positions -> (n,) uint64, each holding the 8 ASCII bytes of that x as written in a View.

    Clipped to [-X_LIMIT, X_LIMIT] and rounded to 1e-5; non-finite values are written as 0
    (the ingest gate never lets one in; this only keeps a payload valid JSON)."""
    x = np.asarray(x, dtype=float)
    x = np.clip(np.where(np.isfinite(x), x, 0.0), -X_LIMIT, X_LIMIT)
    q = np.rint(np.abs(x) * 10**X_DECIMALS).astype(np.int64)
    out = np.empty((x.size, X_WIDTH), np.uint8)
    out[:, 0] = np.where((x < 0) & (q > 0), ord("-"), ord(" "))
    out[:, 1] = _DIGITS[q // 10**X_DECIMALS]
    out[:, 2] = ord(".")
    out[:, 3:] = _DIGITS[(q[:, None] // _POW) % 10]
    return out.view(np.uint64).reshape(x.size)


def x_texts(xq: np.ndarray) -> np.ndarray:
    """The (n,) uint64 of :func:`fixed_x` as (n,) ``S8`` (indexing gives ``bytes``)."""
    return xq.view("S8")


def ball_texts(idx, xq: np.ndarray, shown=None) -> bytes:
    """The content of a ``balls`` array, unpadded: slot k+1 shows row ``idx[k]`` (-1: the last
    entry of ``xq``, the avatar); slots whose row is not ``shown`` (bool per row) are left out."""
    xs = x_texts(xq)
    return b",".join(b'{"slot":%d,"x":%s}' % (k + 1, xs[i]) for k, i in enumerate(idx)
                     if shown is None or shown[i])


class ViewBlock:
    """The View payloads of ``viewers`` who all see ``m`` balls, as the rows of one byte buffer.

    ``idx``: (len(viewers), m) int, the row of x shown in each slot (slot k+1 in column k; -1 is
    the avatar, the last entry of the x array). ``suffixes``: each viewer's payload end, all the
    same length. The head (:meth:`set_head`) and the x values (:meth:`fill`) are written in
    place; :meth:`payload` copies a viewer's row out as ``bytes``.
    """

    def __init__(self, viewers: list[int], idx: np.ndarray, suffixes: list[bytes]):
        self.viewers = list(viewers)
        self.idx = np.asarray(idx, dtype=np.int64).reshape(len(self.viewers), -1)
        self.m = m = self.idx.shape[1]
        if len({len(s) for s in suffixes}) > 1:
            raise ValueError("a block's suffixes must have one length")
        prefixes = [view_prefix(v) for v in self.viewers]
        pw = max(map(len, prefixes), default=0)
        balls, x_offset, stride = _ball_layout(m)
        rows = [p.ljust(pw) + b" " * HEAD_WIDTH + balls[:-1] + s for p, s in zip(prefixes, suffixes)]
        self.length = n_bytes = len(rows[0]) if rows else 0
        self.buf = np.frombuffer(b"".join(rows), np.uint8).reshape(len(rows), n_bytes).copy()
        self._head = self.buf[:, pw:pw + HEAD_WIDTH]
        self._x = None
        if m and rows:
            # (viewers, m) uint64 over the x fields (unaligned: numpy copies byte-wise there)
            self._x = np.ndarray((len(rows), m), dtype=np.uint64, buffer=self.buf,
                                 offset=pw + HEAD_WIDTH + x_offset, strides=(n_bytes, stride))

    def set_head(self, head: bytes) -> bool:
        """Write one tick's head into every row; False (nothing written) if it does not fit."""
        if len(head) > HEAD_WIDTH:
            return False
        self._head[:] = np.frombuffer(head.ljust(HEAD_WIDTH), np.uint8)
        return True

    def fill(self, xq: np.ndarray, rows=None) -> None:
        """Write the x values (``xq`` from :func:`fixed_x`) of every row, or only of ``rows``."""
        if self._x is None:
            return
        if rows is None:
            self._x[...] = xq[self.idx]
        else:
            self._x[rows] = xq[self.idx[rows]]

    def payload(self, j: int) -> bytes:
        return self.buf[j].tobytes()


# an x text's bytes by class (digit, sign or space, point, anything else) for one bytes.translate
_X_CLASS = b"".join(b"d" if 48 <= b <= 57 else b"s" if b in b" -" else b"p" if b == ord(".") else b"x"
                    for b in range(256))
_X_PATTERN = b"sdp" + b"d" * X_DECIMALS
_X_WEIGHT = np.array([0, 10**X_DECIMALS, 0] + [10**p for p in range(X_DECIMALS - 1, -1, -1)], np.int64)


def read_fixed_balls(content: bytes) -> tuple[np.ndarray, np.ndarray] | None:
    """The (slots, x) of a ``balls`` array's content exactly as :class:`ViewBlock` writes it
    (leading padding included), or None when it is anything else (then parse it as JSON).

    Everything but the x texts is compared with the block layout byte for byte, so what is
    accepted is exactly slots 1..n in order, each with an x of the form ``[ -]d.ddddd`` in
    [-X_LIMIT, X_LIMIT]; each x is the float a JSON parser gives for its text (q / 10^5, with q
    an exact integer, is the correctly rounded decimal)."""
    content = content.lstrip(b" ")
    if not content.startswith(b'{"slot":'):
        return None
    width = content.find(b",", 8) - 8
    if width < 1:
        return None
    stride = len(b'{"slot":,"x":},') + width + X_WIDTH
    n, rest = divmod(len(content) + 1, stride)
    if rest or n < 1 or len(str(n)) != width:
        return None
    tpl, xo, _stride = _ball_layout(n)
    got = np.frombuffer(content + b",", np.uint8).reshape(n, stride)
    xs = got[:, xo:xo + X_WIDTH]
    blank = got.copy()
    blank[:, xo:xo + X_WIDTH] = _SPACE
    if blank.tobytes() != tpl or xs.tobytes().translate(_X_CLASS) != _X_PATTERN * n:
        return None
    q = (xs.astype(np.int64) - ord("0")) @ _X_WEIGHT  # the x in units of 1e-5, unsigned
    if q.max() > X_LIMIT * 10**X_DECIMALS:
        return None
    x = q / float(10**X_DECIMALS)
    np.negative(x, out=x, where=xs[:, 0] == _MINUS)
    return np.arange(1, n + 1, dtype=np.int64), x

