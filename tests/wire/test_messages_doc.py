"""docs/wire-messages.md matches the models: every payload example decodes with its model and
shows every field, every field table lists exactly the model's fields, the View example is the
server's own writing byte for byte, and every message of the protocol has its section."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

from chronos_py.wire import WIRE_MODELS, View, decode
from chronos_py.wire.viewbuf import ViewBlock, fixed_x, view_head, view_suffix

DOCS = Path(__file__).resolve().parents[2] / "docs"
PAGE = DOCS / "wire-messages.md"
MODELS = {m.__name__: m for m in WIRE_MODELS}


def _sections() -> dict[str, str]:
    text = PAGE.read_text()
    parts = re.split(r"(?m)^## ", text)[1:]
    return {p.split("\n", 1)[0]: p for p in parts}


def _models_of(heading: str) -> list[type]:
    names = re.findall(r"[A-Z][A-Za-z]+", heading.split(" — ")[0])
    return [MODELS[n] for n in names if n in MODELS]


def test_every_client_facing_message_has_a_section():
    named = {m.__name__ for h in _sections() for m in _models_of(h)}
    assert named == set(MODELS) - {"Presence"}  # Presence: recorded by the server; a client declares a token


def test_every_example_decodes_with_its_model_and_shows_every_field():
    n = 0
    for heading, body in _sections().items():
        models = _models_of(heading)
        for block in re.findall(r"```json\n(.*?)\n```", body, re.S):
            obj = json.loads(block)
            fits = []
            for m in models:
                try:
                    decode(block.encode(), m)
                except Exception:  # noqa: BLE001 - trying each model of the section
                    continue
                fits.append(m)
            assert len(fits) == 1, (heading, block, fits)
            assert set(obj) == set(fits[0].model_fields), (heading, fits[0].__name__)
            n += 1
    assert n == 8


def test_every_field_table_lists_exactly_the_models_fields():
    tables = 0
    for heading, body in _sections().items():
        table = re.search(r"(?m)^\| field \| type \| meaning \|\n\|[-|]+\|\n((?:\|.*\n)+)", body)
        if not table:
            continue
        rows = re.findall(r"(?m)^\| ([^|]*) \|", table.group(1))
        (model,) = _models_of(heading)
        fields = {f for row in rows for f in re.findall(r"`(\w+)`", row)}
        assert fields == set(model.model_fields), heading
        tables += 1
    assert tables == 3  # HandSample, View, ControlEvent


def test_the_view_example_is_the_servers_writing_byte_for_byte():
    sections = _sections()
    view_section = sections[next(h for h in sections if h.startswith("View"))]
    (example,) = re.findall(r"```json\n(.*?)\n```", view_section, re.S)
    view = decode(example.encode(), View)
    slots = np.arange(len(view.balls))[None, :]  # slot k+1 shows row k
    block = ViewBlock([view.participant], slots, [view_suffix(view.instruction)])
    assert block.set_head(view_head(view.tick, view.server_time_ns, view.state, view.trial_index))
    block.fill(fixed_x(np.array([b.x for b in view.balls])))
    assert block.payload(0).decode() == example


def test_the_protocol_pages_link_each_other():
    overview = (DOCS / "wire-protocol.md").read_text()
    assert "(wire-messages.md)" in overview and "(coordinator.md)" in overview
    assert "(wire-protocol.md)" in PAGE.read_text()
