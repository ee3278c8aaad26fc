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


class _Acc:
    """Raw column values of one table from one file (types applied later)."""

    def __init__(self, spec: TableSpec):
        self.spec = spec
        self.cols: dict[str, list] = {c.name: [] for c in spec.columns if c.source not in CONTEXT}
        self.n = 0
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

    def add(self, d: dict, rec) -> None:
        cols = self.cols
        if self.spec.explode is None:
            for name, src in self._plain:
                cols[name].append(d.get(src))
            for name, src in self._special:
                cols[name].append(_special(d, rec, src))
            self.n += 1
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
            cols[name].extend([_special(d, rec, src)] * k)
        self.n += k


def _special(d: dict, rec, src: str):
    if src == "log_time_ns":
        return rec.log_time
    if src == "publish_time_ns":
        return rec.publish_time
    if src == "sequence":
        return rec.sequence
    if src.startswith("@len:"):
        v = d.get(src[5:])
        return len(v) if isinstance(v, list) else None
    v = d.get(src[6:])
    return None if v is None else json.dumps(v, separators=(",", ":"), allow_nan=False, default=str)


def _read_file(path: Path, accs: dict[str, list[_Acc]], timeline: list, conditions: dict,
               undecodable: Counter) -> FileInfo:
    """Stream one recording into the accumulators; collect the state timeline and conditions."""
    from mcap.records import Channel, Message, Metadata

    from chronos_py.recording.reader import iter_records

    info = FileInfo(path)
    channels: dict[int, str] = {}
    controls: list = []
    states: list = []
    stats: dict = {}
    first = None
    loads = json.loads
    with open(path, "rb", buffering=1 << 20) as f:
        for rec in iter_records(f, stats):
            if isinstance(rec, Message):
                topic = channels.get(rec.channel_id)
                info.messages[topic] += 1
                if first is None or rec.log_time < first:
                    first = rec.log_time
                targets = accs.get(topic)
                ctx = topic in ("/state", "/control", "/trial_config", "/trial")
                if targets is None and not ctx:
                    continue
                try:
                    d = loads(rec.data)
                    if not isinstance(d, dict):
                        raise ValueError("not a JSON object")
                except ValueError:
                    undecodable[topic] += 1
                    continue
                if targets:
                    for acc in targets:
                        acc.add(d, rec)
                if ctx:
                    if topic in ("/state", "/control"):
                        t, s = d.get("server_time_ns"), d.get("state")
                        if isinstance(t, int) and isinstance(s, str):
                            (states if topic == "/state" else controls).append(
                                (t, s, d.get("trial_index")))
                    elif isinstance(d.get("trial_index"), int) and isinstance(d.get("condition"), str):
                        conditions.setdefault(d["trial_index"], d["condition"])
            elif isinstance(rec, Channel):
                channels[rec.id] = rec.topic
            elif isinstance(rec, Metadata) and rec.name == "session":
                info.session_id = rec.metadata.get("session_id") or info.session_id
                try:
                    info.part = int(rec.metadata.get("part", info.part))
                except (TypeError, ValueError):
                    pass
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


def _context(spec: TableSpec, cols: dict, timeline: list, conditions: dict, t0: int | None) -> None:
    """Fill the ``@trial_index``, ``@state``, ``@condition``, ``@t_s`` columns from the time column."""
    n = cols["__n"]
    times = cols.get(spec.time)
    tarr = None
    if times is not None:
        tarr = np.array([t if isinstance(t, int) else -1 for t in times], dtype=np.int64)
    idx = None
    if timeline and tarr is not None:
        tl = np.array([t for t, _, _ in timeline], dtype=np.int64)
        idx = np.searchsorted(tl, tarr, side="right") - 1
    for c in spec.columns:
        s = c.source
        if s == "@trial_index":
            if idx is None:
                cols[c.name] = [None] * n
            else:
                cols[c.name] = [timeline[i][2] if i >= 0 and t >= 0 else None
                                for i, t in zip(idx.tolist(), tarr.tolist())]
        elif s == "@state":
            if idx is None:
                cols[c.name] = [None] * n
            else:
                cols[c.name] = [timeline[i][1] if i >= 0 and t >= 0 else None
                                for i, t in zip(idx.tolist(), tarr.tolist())]
    for c in spec.columns:
        if c.source == "@condition":
            ti = cols.get("trial_index", [])
            cols[c.name] = [conditions.get(i) if isinstance(i, int) else None for i in ti]
        elif c.source == "@t_s":
            if tarr is None or t0 is None:
                cols[c.name] = [None] * n
            else:
                ts = (tarr - t0) * 1e-9
                cols[c.name] = [float(v) if t >= 0 else None for v, t in zip(ts.tolist(), tarr.tolist())]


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
    for p in paths:
        by_name = {s.name: _Acc(s) for s in specs}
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
    bad: Counter = Counter()
    tables = {}
    for spec in specs:
        merged: dict[str, list] = {c.name: [] for c in spec.columns}
        for info, accs in per_file:
            acc = accs[spec.name]
            cols = dict(acc.cols)
            n = acc.n
            cols["__n"] = n
            _context(spec, cols, timeline, conditions, t0)
            for c in spec.columns:
                if c.source == "@part":
                    vals = [info.part] * n
                elif c.source == "@file":
                    vals = [info.path.name] * n
                else:
                    vals = cols[c.name]
                merged[c.name].extend(vals)
        arrays = [_array(merged[c.name], c, spec.name, bad) for c in spec.columns]
        tab = pa.Table.from_arrays(arrays, names=[c.name for c in spec.columns])
        if spec.sort and tab.num_rows:
            tab = tab.sort_by([(k, "ascending") for k in spec.sort])
        tables[spec.name] = tab
    messages: Counter = Counter()
    for info, _ in per_file:
        messages.update(info.messages)
    return tables, [i for i, _ in per_file], messages, bad, undecodable


def write_table(tab, path: Path, fmt: str) -> None:
    if fmt == "parquet":
        import pyarrow.parquet as pq
        pq.write_table(tab, path, compression="zstd")
    elif fmt == "csv":
        import pyarrow.csv as pcsv
        pcsv.write_csv(tab, path)
    else:
        raise ValueError(f"format {fmt!r}: one of {', '.join(FORMATS)}")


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
    (out / "tables.json").write_text(json.dumps(manifest, indent=1), encoding="utf-8")
    (out / "dictionary.md").write_text("# Data dictionary\n\n" + markdown() + "\n", encoding="utf-8")
    return ExportResult(sid, files, {k: t.num_rows for k, t in tables.items()}, messages, written,
                        bad, undecodable)
