"""Build the tidy tables of :mod:`chronos_py.export.spec` from session recordings, write CSV/Parquet.

    from chronos_py.export import export_session
    result = export_session(["S.mcap", "S.resume1.mcap"], "out/", fmt="parquet")
    result.rows["hand_samples"], result.messages["/hand"]

One pass over each file, in file order, with the project's non-seeking record reader (so the file
of a killed server is exported up to its last complete chunk; ``truncated`` says so). Every
message on an exported topic is decoded once (JSON) and becomes its rows; the columns are then
typed with pyarrow as the specs say. Several files of one session (its resumptions) become one
table set: rows concatenated, the ``part``/``file`` columns saying where each came from, ordered
by the specs' sort keys. A value that does not fit its column's type is written as null and
counted per table and column in ``bad_values``; a message that is not JSON is counted in
``undecodable``; nothing else is dropped.
"""

from __future__ import annotations

import json
import math
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable

import numpy as np

from .files import mcap_file_problem
from .spec import TABLES, Col, TableSpec

FORMATS = ("csv", "parquet")
#: Column sources filled after reading, from the session context (see :mod:`.spec`).
CONTEXT = frozenset({"@trial_index", "@state", "@condition", "@t_s", "@part", "@file"})


class ExportError(Exception):
    """Inputs that cannot be exported (not MCAP, several sessions, ...): one line per problem."""

    def __init__(self, problems: list[str]):
        super().__init__("; ".join(problems))
        self.problems = problems


@dataclass
class FileInfo:
    path: Path
    session_id: str | None = None
    part: int = 0
    truncated: bool = False
    truncation_reason: str | None = None
    messages: Counter = field(default_factory=Counter)
    first_log_time_ns: int | None = None


@dataclass
class ExportResult:
    session_id: str | None
    files: list[FileInfo]
    rows: dict[str, int]
    messages: Counter  # per topic, over all files
    paths: dict[str, Path]
    bad_values: Counter  # (table, column) -> count
    undecodable: Counter  # topic -> count

    @property
    def truncated(self) -> bool:
        return any(f.truncated for f in self.files)


#: Rows gathered as Python values before they are typed into Arrow arrays (bounds the memory a
#: long session takes: a Python int or float costs ~30 bytes, in Arrow 8).
BATCH_ROWS = 1 << 16


class _Acc:
    """Column values of one table from one file: Python lists, typed into Arrow every
    BATCH_ROWS rows."""

    def __init__(self, spec: TableSpec, bad: Counter):
        self.spec = spec
        self.bad = bad
        self.own = [c for c in spec.columns if c.source not in CONTEXT]
        self.cols: dict[str, list] = {c.name: [] for c in self.own}
        self.batches: list[dict] = []
        self.n = 0
        self._pending = 0
        plain, elem, special = [], [], []
        for c in spec.columns:
            s = c.source
            if s.endswith("[]"):
                elem.append((c.name, s[:-2]))
            elif s in ("@log_time_ns", "@publish_time_ns", "@sequence"):
                special.append((c.name, s[1:]))
            elif s.startswith("@json:"):
                special.append((c.name, s))
            elif s.startswith("@len:"):
                special.append((c.name, s))
            elif not s.startswith("@"):
                plain.append((c.name, s))
        self._plain, self._elem, self._special = plain, elem, special

    def add(self, d: dict, log_time: int, publish_time: int, sequence: int) -> None:
        cols = self.cols
        if self.spec.explode is None:
            for name, src in self._plain:
                cols[name].append(d.get(src))
            for name, src in self._special:
                cols[name].append(_special(d, log_time, publish_time, sequence, src))
            self.n += 1
            self._pending += 1
            if self._pending >= BATCH_ROWS:
                self.flush()
            return
        key = d.get(self.spec.explode)
        k = len(key) if isinstance(key, list) else 0
        if k == 0:
            return
        for name, src in self._elem:
            v = d.get(src)
            if not isinstance(v, list):
                v = []
            cols[name].extend(v[:k] if len(v) >= k else v + [None] * (k - len(v)))
        for name, src in self._plain:
            cols[name].extend([d.get(src)] * k)
        for name, src in self._special:
            cols[name].extend([_special(d, log_time, publish_time, sequence, src)] * k)
        self.n += k
        self._pending += k
        if self._pending >= BATCH_ROWS:
            self.flush()

    def flush(self) -> None:
        if self._pending or not self.batches:
            self.batches.append({c.name: _array(self.cols[c.name], c, self.spec.name, self.bad)
                                 for c in self.own})
            self.cols = {c.name: [] for c in self.own}
            self._pending = 0

    def columns(self) -> dict:
        """The typed columns gathered (pyarrow arrays), after a last flush."""
        import pyarrow as pa

        self.flush()
        return {c.name: pa.concat_arrays([b[c.name] for b in self.batches]) for c in self.own}


def _special(d: dict, log_time: int, publish_time: int, sequence: int, src: str):
    if src == "log_time_ns":
        return log_time
    if src == "publish_time_ns":
        return publish_time
    if src == "sequence":
        return sequence
    if src.startswith("@len:"):
        v = d.get(src[5:])
        return len(v) if isinstance(v, list) else None
    v = d.get(src[6:])
    if v is None:
        return None
    try:
        return json.dumps(v, separators=(",", ":"), allow_nan=False, default=str)
    except ValueError:  # NaN / infinity inside: null, as JSON has no such numbers
        return json.dumps(_finite_json(v), separators=(",", ":"), default=str)


def _finite_json(v):
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, list):
        return [_finite_json(x) for x in v]
    if isinstance(v, dict):
        return {k: _finite_json(x) for k, x in v.items()}
    return v


CONTEXT_TOPICS = frozenset({"/state", "/control", "/trial_config", "/trial"})


def _read_file(path: Path, accs: dict[str, list[_Acc]], timeline: list, conditions: dict,
               undecodable: Counter) -> FileInfo:
    """Stream one recording into the accumulators; collect the state timeline and conditions."""
    from .mcapscan import scan

    info = FileInfo(path)
    topic_of: dict[int, str] = {}
    controls: list = []
    states: list = []
    stats: dict = {}
    first = None
    decode = json.JSONDecoder().decode  # str input: skips json.loads' encoding sniffing

    def want(channel) -> bool:
        topic_of[channel.id] = channel.topic
        return channel.topic in accs or channel.topic in CONTEXT_TOPICS

    with open(path, "rb", buffering=1 << 20) as f:
        for item in scan(f, want, stats):
            kind = item[0]
            if kind == "message":
                _, cid, seq, log_time, publish_time, data = item
                topic = topic_of[cid]
                if first is None or log_time < first:
                    first = log_time
                try:
                    d = decode(data.decode("utf-8"))
                    if not isinstance(d, dict):
                        raise ValueError("not a JSON object")
                except ValueError:  # UnicodeDecodeError and JSONDecodeError alike
                    undecodable[topic] += 1
                    continue
                targets = accs.get(topic)
                if targets:
                    for acc in targets:
                        acc.add(d, log_time, publish_time, seq)
                if topic in CONTEXT_TOPICS:
                    if topic in ("/state", "/control"):
                        t, st = d.get("server_time_ns"), d.get("state")
                        if isinstance(t, int) and isinstance(st, str):
                            (states if topic == "/state" else controls).append(
                                (t, st, d.get("trial_index")))
                    elif isinstance(d.get("trial_index"), int) and isinstance(d.get("condition"), str):
                        conditions.setdefault(d["trial_index"], d["condition"])
            elif kind == "metadata" and item[1].name == "session":
                md = item[1].metadata
                info.session_id = md.get("session_id") or info.session_id
                try:
                    info.part = int(md.get("part", info.part))
                except (TypeError, ValueError):
                    pass
    for cid, n in stats.get("messages", {}).items():
        info.messages[topic_of.get(cid, f"<channel {cid}>")] += n
    timeline.extend(states or controls)
    info.first_log_time_ns = first
    info.truncated = bool(stats.get("truncated"))
    info.truncation_reason = stats.get("reason")
    return info


# --------------------------------------------------------------------------- typing
def _arrow_type(t: str):
    import pyarrow as pa
    return {"int": pa.int64(), "float": pa.float64(), "bool": pa.bool_(), "str": pa.string(),
            "json": pa.string()}[t]


def _coerce(v, t: str):
    """One value into its column type; raises ValueError/TypeError when it does not fit."""
    if v is None:
        return None
    if t == "int":
        if isinstance(v, bool) or not isinstance(v, int):
            if isinstance(v, float) and v.is_integer():
                return int(v)
            raise TypeError
        return v
    if t == "float":
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise TypeError
        return float(v) if math.isfinite(v) else None
    if t == "bool":
        if not isinstance(v, bool):
            raise TypeError
        return v
    return v if isinstance(v, str) else json.dumps(v, default=str)


def _array(values: list, col: Col, table: str, bad: Counter):
    import pyarrow as pa
    typ = _arrow_type(col.type)
    try:
        if col.type in ("int", "bool", "str", "json"):
            return pa.array(values, type=typ)
        return pa.array(values, type=typ, from_pandas=True)  # NaN -> null
    except (pa.ArrowInvalid, pa.ArrowTypeError, TypeError, ValueError, OverflowError):
        out = []
        for v in values:
            try:
                out.append(_coerce(v, col.type))
            except (TypeError, ValueError, OverflowError):
                out.append(None)
                bad[(table, col.name)] += 1
        return pa.array(out, type=typ)


def _context(spec: TableSpec, cols: dict, n: int, timeline: list, conditions: dict,
             t0: int | None, part: int, file: str) -> None:
    """Add the context columns (``@trial_index``, ``@state``, ``@condition``, ``@t_s``, ``@part``,
    ``@file``) to ``cols`` (pyarrow arrays of one file), looked up at the spec's time column."""
    import pyarrow as pa
    import pyarrow.compute as pc

    times = cols.get(spec.time)
    t = (pc.fill_null(times, -1).to_numpy(zero_copy_only=False).astype(np.int64)
         if times is not None else np.full(n, -1, np.int64))
    known = t >= 0
    if timeline:
        tl = np.array([e[0] for e in timeline], dtype=np.int64)
        idx = np.searchsorted(tl, t, side="right") - 1
        at = known & (idx >= 0)
        idx = np.where(at, idx, 0)
        tl_trial = np.array([e[2] if isinstance(e[2], int) else -1 for e in timeline], np.int64)
        tl_state = np.array([e[1] for e in timeline], dtype=object)
    else:
        at = np.zeros(n, bool)
        idx = np.zeros(n, np.int64)
        tl_trial, tl_state = np.full(1, -1, np.int64), np.array([None], dtype=object)
    for c in spec.columns:
        if c.source == "@trial_index":
            ti = tl_trial[idx]
            cols[c.name] = pa.array(ti, pa.int64(), mask=~(at & (ti >= 0)))
        elif c.source == "@state":
            cols[c.name] = pa.array(np.where(at, tl_state[idx], None), pa.string())
        elif c.source == "@t_s":
            ts = (t - (t0 or 0)) * 1e-9
            cols[c.name] = pa.array(ts, pa.float64(), mask=~known if t0 is not None else np.ones(n, bool))
        elif c.source == "@part":
            cols[c.name] = pa.array(np.full(n, part, np.int64), pa.int64())
        elif c.source == "@file":
            cols[c.name] = pa.array([file] * n, pa.string())
    for c in spec.columns:
        if c.source == "@condition":
            ti = cols.get("trial_index")
            if ti is None or not conditions:
                cols[c.name] = pa.nulls(n, pa.string())
                continue
            k = pc.fill_null(ti, -1).to_numpy(zero_copy_only=False).astype(np.int64)
            names = np.array([None] * (max(conditions) + 2), dtype=object)
            for i, name in conditions.items():
                if i >= 0:
                    names[i] = name
            ok = (k >= 0) & (k < len(names) - 1)
            cols[c.name] = pa.array(np.where(ok, names[np.where(ok, k, len(names) - 1)], None),
                                    pa.string())


def build_tables(paths: Iterable[str | Path], specs: Iterable[TableSpec] = TABLES):
    """The tables of one session's recordings as ``{name: pyarrow.Table}``, and the details."""
    import pyarrow as pa

    specs = list(specs)
    paths = [Path(p) for p in paths]
    problems = [f"{p} {why}" for p in paths if (why := mcap_file_problem(p))]
    if problems:
        raise ExportError(problems)
    timeline: list = []
    conditions: dict[int, str] = {}
    undecodable: Counter = Counter()
    per_file: list[tuple[FileInfo, dict[str, _Acc]]] = []
    bad: Counter = Counter()
    for p in paths:
        by_name = {s.name: _Acc(s, bad) for s in specs}
        accs: dict[str, list[_Acc]] = {}
        for a in by_name.values():
            accs.setdefault(a.spec.topic, []).append(a)
        info = _read_file(p, accs, timeline, conditions, undecodable)
        per_file.append((info, by_name))
    sids = {i.session_id for i, _ in per_file if i.session_id}
    if len(sids) > 1:
        raise ExportError([f"the files belong to {len(sids)} sessions ({', '.join(sorted(sids))}): "
                           "export each session on its own"])
    per_file.sort(key=lambda x: x[0].part)
    timeline.sort(key=lambda e: e[0])
    firsts = [i.first_log_time_ns for i, _ in per_file if i.first_log_time_ns is not None]
    t0 = min(firsts) if firsts else None
    tables = {}
    for spec in specs:
        parts = []
        for info, accs in per_file:
            acc = accs[spec.name]
            cols = acc.columns()
            _context(spec, cols, acc.n, timeline, conditions, t0, info.part, info.path.name)
            parts.append(pa.Table.from_arrays([cols[c.name] for c in spec.columns],
                                              names=[c.name for c in spec.columns]))
        tab = pa.concat_tables(parts)
        if spec.sort and tab.num_rows:
            tab = tab.sort_by([(k, "ascending") for k in spec.sort])
        tables[spec.name] = tab
    messages: Counter = Counter()
    for info, _ in per_file:
        messages.update(info.messages)
    return tables, [i for i, _ in per_file], messages, bad, undecodable


def write_table(tab, path: Path, fmt: str) -> None:
    """Write ``tab`` to ``path``, created with the data files' mode (0640 unless
    ``$CHRONOS_FILE_MODE`` says otherwise; :func:`chronos_py.security.files.create_data_file`)."""
    from chronos_py.security.files import create_data_file

    if fmt not in FORMATS:
        raise ValueError(f"format {fmt!r}: one of {', '.join(FORMATS)}")
    with create_data_file(path, exclusive=False) as f:
        if fmt == "parquet":
            import pyarrow.parquet as pq
            pq.write_table(tab, f, compression="zstd")
        else:
            import pyarrow.csv as pcsv
            pcsv.write_csv(tab, f)


def export_session(paths: Iterable[str | Path], out_dir: str | Path, fmt: str = "csv",
                   specs: Iterable[TableSpec] = TABLES) -> ExportResult:
    """Export one session's recordings into ``out_dir`` (one file per table plus ``tables.json``,
    the columns and their types, and ``dictionary.md``, the data dictionary)."""
    from .spec import markdown

    if fmt not in FORMATS:
        raise ExportError([f"format {fmt!r}: one of {', '.join(FORMATS)}"])
    specs = list(specs)
    tables, files, messages, bad, undecodable = build_tables(paths, specs)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = {}
    for spec in specs:
        p = out / f"{spec.name}.{fmt}"
        write_table(tables[spec.name], p, fmt)
        written[spec.name] = p
    sid = next((f.session_id for f in files if f.session_id), None)
    manifest = {
        "session_id": sid, "format": fmt,
        "files": [{"file": f.path.name, "part": f.part, "truncated": f.truncated,
                   "truncation_reason": f.truncation_reason} for f in files],
        "tables": {s.name: {"file": written[s.name].name, "topic": s.topic,
                            "rows": tables[s.name].num_rows,
                            "columns": {c.name: c.type for c in s.columns}} for s in specs},
    }
    from chronos_py.security.files import create_data_file
    for name, text in (("tables.json", json.dumps(manifest, indent=1)),
                       ("dictionary.md", "# Data dictionary\n\n" + markdown() + "\n")):
        with create_data_file(out / name, exclusive=False) as f:
            f.write(text.encode("utf-8"))
    return ExportResult(sid, files, {k: t.num_rows for k, t in tables.items()}, messages, written,
                        bad, undecodable)
