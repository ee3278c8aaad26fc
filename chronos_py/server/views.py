"""The participants' views: each present participant's :class:`~chronos_py.wire.messages.View`,
prepared before the tick's deadline, patched with what arrived after, put at the deadline.

A view shows the balls of the viewer's graph neighbours and of the avatar when attached, in the
trial's anonymous slot order, and only in the states ``countdown`` and ``trial``. The views that
show the same number of balls are rows of one buffer (``chronos_py.wire.viewbuf.ViewBlock``),
filled by one numpy gather; a view that leaves a ball out (a participant not live) is written
unpadded on its own.
"""

from __future__ import annotations

import time
from collections import Counter
from dataclasses import dataclass

import numpy as np

from chronos_py.wire import keys
from chronos_py.wire.viewbuf import ViewBlock, ball_texts, fixed_x, view_head, view_prefix, view_suffix

from .realtime import QuietWindow
from .sink import SinkPump, lazy_view_record
from .trial import AVATAR, Routing

BALL_STATES = ("countdown", "trial")
AVATAR_ROW = -1  # in a viewer's slot order: the avatar (the last entry of the x array)


@dataclass(slots=True)
class PreparedView:
    """One viewer's payload in parts: its block's row when it has one, else prefix + the tick's
    head + ``balls`` + suffix."""

    pid: int
    publisher: object
    prefix: bytes
    suffix: bytes
    block: ViewBlock | None
    row: int  # in ``block``
    balls: bytes  # without a block: the balls written out

    def payload(self, head: bytes) -> bytes:
        if self.block is not None:
            return self.block.payload(self.row)
        return self.prefix + head + self.balls + self.suffix


@dataclass
class PreparedViews:
    """The next tick's views as prepared before its deadline (see :meth:`ViewWriter.prepare`)."""

    state: str
    trial_index: int | None
    routing: Routing | None
    present: tuple[int, ...]
    live: np.ndarray  # (n,) bool: rows shown, as of the preparation
    x_text: np.ndarray | None  # (n+1,) every row's x and the avatar's last, as View text (fixed_x); None without balls
    live_ext: np.ndarray | None  # (n+1,) live, and whether there is an avatar
    views: list[PreparedView]
    shown: object  # the AvatarStep the views show, or None
    index_of: dict[int, int]  # viewer -> its index in ``views``
    # the whole payloads for the planned tick (index k, head), built ahead; None at the tick
    k: int | None = None
    head: bytes | None = None
    payloads: list[bytes] | None = None
    zpayloads: list | None = None  # the same as zenoh.ZBytes, ready to put

    def has_balls(self) -> bool:
        return self.x_text is not None

    def holds(self, routing: Routing | None, present: tuple[int, ...], state: tuple[str, int | None], n: int) -> bool:
        """Whether these views still fit the trial's ``routing``, the ``present`` participants
        (the same object), the (state, trial index) and the ``n`` rows."""
        return (self.routing is routing and self.present is present and (self.state, self.trial_index) == state
                and len(self.live) == n)


class ViewWriter:
    """Owns the view publishers and the trial's view layout (slot order, blocks, payload ends)."""

    def __init__(self, window: QuietWindow, sink: SinkPump | None):
        self.counts: Counter = Counter()
        self._window, self._sink = window, sink  # sink: where the View records go (None: not recorded)
        self._z = None
        self._session_id = ""
        self._publishers: dict[int, object] = {}
        self._slot_rows: dict[int, np.ndarray] = {}  # viewer -> rows in slot order (AVATAR_ROW = the avatar)
        self._block_of: dict[int, tuple[ViewBlock, int]] = {}  # viewer -> (its block, its row there)
        self._ends: dict[int, tuple[bytes, bytes]] = {}  # viewer -> (payload prefix, suffix)
        self._blocks: list[ViewBlock] = []
        self._viewers_of: dict[int, list[int]] = {}  # row -> the viewers whose balls show it

    def attach(self, z, session_id: str) -> None:
        self._z, self._session_id = z, session_id

    def install(self, routing: Routing, row_of: dict[int, int]) -> None:
        """The trial's layout: per viewer its rows in slot order and the ends of its payload (the
        instruction is fixed within a trial); the viewers who see the same number of balls share
        one block."""
        self._slot_rows, self._block_of, self._ends = {}, {}, {}
        self._viewers_of = viewers_of = {}
        behaviour = routing.spec.avatar.replaced_behaviour if routing.spec.avatar else "move"
        by_size: dict[int, list[int]] = {}
        for v, idents in routing.slots.items():
            idx = [AVATAR_ROW if i == AVATAR else row_of[i] for i in idents]
            instruction = "rest" if (v == routing.replaced and behaviour == "rest") else "move"
            self._slot_rows[v] = np.asarray(idx, dtype=np.int64)
            self._ends[v] = (view_prefix(v), view_suffix(instruction))
            by_size.setdefault(len(idx), []).append(v)
            for i in set(idx) - {AVATAR_ROW}:
                viewers_of.setdefault(i, []).append(v)
        self._blocks = []
        for m, vs in by_size.items():
            block = ViewBlock(vs, np.array([self._slot_rows[v] for v in vs], dtype=np.int64).reshape(len(vs), m),
                              [self._ends[v][1] for v in vs])
            self._blocks.append(block)
            for j, v in enumerate(vs):
                self._block_of[v] = (block, j)

    def prepare(self, *, state: str, trial_index: int | None, routing: Routing | None,
                present: tuple[int, ...], x: np.ndarray, live: np.ndarray, shown,
                has_avatar: bool) -> PreparedViews:
        """Every present viewer's view from the positions ``x`` (n,) of the rows ``live`` and the
        avatar ``shown`` (an AvatarStep or None); balls only in the ball states with a trial."""
        show = state in BALL_STATES and routing is not None
        views = []
        x_text = live_ext = None
        all_live = False
        if show:
            x_text = fixed_x(np.append(x, shown.x if shown is not None else 0.0))
            live_ext = np.append(live, has_avatar)
            all_live = bool(live_ext.all())
        publishers, blocks = self._publishers, self._block_of
        for pid in present:
            pub = publishers.get(pid)
            if pub is None:
                pub = publishers[pid] = self._declare_publisher(pid)
            if show and pid in blocks:
                prefix, suffix = self._ends[pid]
                views.append(PreparedView(pid, pub, prefix, suffix, *self._balls(pid, x_text, live_ext, all_live)))
            else:
                views.append(PreparedView(pid, pub, view_prefix(pid), view_suffix(), None, 0, b""))
        return PreparedViews(state=state, trial_index=trial_index, routing=routing, present=present,
                             live=live, x_text=x_text, live_ext=live_ext, views=views, shown=shown,
                             index_of={v.pid: i for i, v in enumerate(views)})

    def build_ahead(self, prep: PreparedViews, k: int, head: bytes) -> None:
        """The whole payloads of tick ``k`` (its ``head``), ready to put at its deadline."""
        import zenoh

        prep.k, prep.head = k, head
        prep.payloads = self._payloads(prep, head)
        prep.zpayloads = [zenoh.ZBytes(b) for b in prep.payloads]

    def patch(self, prep: PreparedViews, late: np.ndarray, changed: np.ndarray, x: np.ndarray,
              live: np.ndarray) -> set[int]:
        """Re-write the prepared views that show a row with a sample taken after the preparation
        (``late``; ``x`` the rows' positions now) or whose liveness changed since (``changed``);
        returns their indices."""
        x_text = prep.x_text
        if late.size:
            x_text[late] = fixed_x(x[late])
        rows = np.union1d(late, changed)
        live_ext = np.append(live, prep.live_ext[-1])
        viewers_of, index_of = self._viewers_of, prep.index_of
        todo = set()
        for r in rows.tolist():
            todo.update(viewers_of.get(r, ()))
        self.counts["views_patched"] += len(todo)
        all_live = bool(live_ext.all())
        views, done, refill = prep.views, set(), {}
        for pid in todo:
            i = index_of.get(pid)
            if i is not None and pid in self._block_of:
                v = views[i]
                v.block, v.row, v.balls = self._balls(pid, x_text, live_ext, all_live)
                if v.block is not None:
                    refill.setdefault(v.block, []).append(v.row)
                done.add(i)
        for block, js in refill.items():  # one gather per block
            block.fill(x_text, np.asarray(js))
        return done

    def publish(self, prep: PreparedViews, k: int, view_ns: int, patched, now: int) -> tuple[int, int]:
        """Put every prepared view for tick ``k`` (``view_ns``: the time the views carry): the
        payloads built ahead for this tick where nothing changed since, else the prepared parts
        around this tick's head. Ends the quiet window, then queues the View records (log time
        ``now``). Returns the monotonic ns of the first put and of the last put's end."""
        views = prep.views
        if prep.payloads is not None and prep.k == k:
            head, payloads, zpayloads = prep.head, prep.payloads, prep.zpayloads
            for i in patched:
                payloads[i] = views[i].payload(head)
            t_puts = time.monotonic_ns()
            for i, v in enumerate(views):
                v.publisher.put(payloads[i] if i in patched else zpayloads[i])
        else:  # built at the tick (nothing prepared for it, or the planned tick was missed)
            payloads = self._payloads(prep, view_head(k, view_ns, prep.state, prep.trial_index))
            t_puts = time.monotonic_ns()
            for v, payload in zip(views, payloads):
                v.publisher.put(payload)
        t_end = time.monotonic_ns()
        self._window.release()
        self.counts["views_sent"] += len(payloads)
        if self._sink is not None:
            for payload in payloads:
                self._sink.put(keys.TOPIC_VIEW, lazy_view_record(payload), now)
        return t_puts, t_end

    def _balls(self, pid: int, x_text: np.ndarray, live_ext: np.ndarray, all_live: bool) -> tuple:
        """(block, row, balls) of ``pid``'s view: its block's row when every ball it shows is
        shown (the common case), else no block and the balls unpadded, the unshown left out."""
        if all_live or live_ext[self._slot_rows[pid]].all():
            return (*self._block_of[pid], b"")
        return None, 0, ball_texts(self._slot_rows[pid], x_text, live_ext)

    def _payloads(self, prep: PreparedViews, head: bytes) -> list[bytes]:
        """Every prepared view's whole payload around one tick's ``head``: the blocks' heads and x
        values written (one gather per block), then each view's row copied out."""
        views = prep.views
        if prep.x_text is not None and self._blocks:
            if all([b.set_head(head) for b in self._blocks]):
                for b in self._blocks:
                    b.fill(prep.x_text)
            else:  # a head longer than the room kept for it (a tick beyond 10^13): unpadded views
                for v in views:
                    if v.block is not None:
                        v.block, v.row, v.balls = None, 0, ball_texts(self._slot_rows[v.pid], prep.x_text)
        return [v.payload(head) for v in views]

    def _declare_publisher(self, pid: int):
        import zenoh
        return self._z.declare_publisher(keys.view(self._session_id, pid), express=False,
                                         congestion_control=zenoh.CongestionControl.DROP)
