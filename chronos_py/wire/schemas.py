"""The JSON Schema of every wire message, generated from the pydantic models, for client writers
who use nothing from this package.

    python -m chronos_py.wire.schemas --out docs/schemas           # write (or rewrite) the files
    python -m chronos_py.wire.schemas --out docs/schemas --check   # exit 1 if any file is stale

One file per message, ``<Model>.schema.json`` (JSON Schema draft 2020-12), with the key
expression it travels on and its direction, and ``index.json`` listing them. The models are the
source of truth; a test fails when the files differ from what this writes.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .messages import (PROTOCOL_VERSION, WIRE_MODELS, Admission, AnswerAck, ClockPing, ClockPong,
                       ControlEvent, HandSample, Presence, QuestionnaireAnswer, QuestionnairePrompt, View)

DRAFT = "https://json-schema.org/draft/2020-12/schema"

#: message -> (key expression under chronos/<session>/, direction)
ROUTES: dict[type, tuple[str, str]] = {
    HandSample: ("hand/<pid>", "client -> server"),
    View: ("view/<pid>", "server -> client"),
    ControlEvent: ("control", "server -> all clients"),
    Admission: ("status/<pid>", "server -> client"),
    QuestionnairePrompt: ("prompt/<pid>", "server -> client"),
    QuestionnaireAnswer: ("answer/<pid>", "client -> server"),
    AnswerAck: ("ack/<pid>", "server -> client"),
    ClockPing: ("clock/ping/<pid>", "server -> client"),
    ClockPong: ("clock/pong/<pid>", "client -> server"),
    Presence: ("presence/<pid>", "recorded by the server (clients declare a liveliness token, no payload)"),
}


def file_name(model: type) -> str:
    return f"{model.__name__}.schema.json"


def schema_of(model: type) -> dict:
    key, direction = ROUTES[model]
    s = model.model_json_schema()
    return {"$schema": DRAFT, "$id": file_name(model), **s,
            "x-chronos": {"protocol_version": PROTOCOL_VERSION, "key": f"chronos/<session>/{key}",
                          "direction": direction}}


def render(model: type) -> str:
    return json.dumps(schema_of(model), indent=2, ensure_ascii=False) + "\n"


def index() -> str:
    rows = [{"message": m.__name__, "schema": file_name(m), "key": f"chronos/<session>/{ROUTES[m][0]}",
             "direction": ROUTES[m][1]} for m in WIRE_MODELS]
    return json.dumps({"protocol_version": PROTOCOL_VERSION, "messages": rows}, indent=2) + "\n"


def expected_files() -> dict[str, str]:
    """File name -> content, for every file of the schema folder."""
    missing = set(WIRE_MODELS) - set(ROUTES)
    if missing:
        raise RuntimeError(f"no key for {sorted(m.__name__ for m in missing)} in ROUTES")
    return {**{file_name(m): render(m) for m in WIRE_MODELS}, "index.json": index()}


def stale(out: Path) -> list[str]:
    """Names of the files of ``out`` that are missing, differ, or should not be there."""
    want = expected_files()
    bad = [n for n, text in want.items() if not (out / n).is_file() or (out / n).read_text() != text]
    extra = [p.name for p in out.glob("*.json") if p.name not in want] if out.is_dir() else []
    return sorted(bad + extra)


def write(out: Path) -> list[str]:
    """Write the schema files into ``out`` (removing stale ones); returns the names changed."""
    changed = stale(out)
    out.mkdir(parents=True, exist_ok=True)
    want = expected_files()
    for name in changed:
        if name in want:
            (out / name).write_text(want[name])
        else:
            (out / name).unlink()
    return changed


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m chronos_py.wire.schemas",
                                description="Write the JSON Schema of every wire message into a folder.")
    p.add_argument("--out", required=True, type=Path, help="folder of the schema files (e.g. docs/schemas)")
    p.add_argument("--check", action="store_true", help="write nothing; exit 1 if any file is stale")
    args = p.parse_args(argv)
    if args.check:
        bad = stale(args.out)
        for n in bad:
            print(f"stale: {args.out / n}", file=sys.stderr)
        if bad:
            print(f"run: python -m chronos_py.wire.schemas --out {args.out}", file=sys.stderr)
        return 1 if bad else 0
    changed = write(args.out)
    print(f"{args.out}: {len(changed)} file(s) written" + (f" ({', '.join(changed)})" if changed else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
