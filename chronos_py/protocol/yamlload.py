"""Strict YAML loading with a source line for every field path.

PyYAML implements YAML 1.1, where ``yes``/``no``/``on``/``off`` (any case) are booleans: a
condition called ``NO`` or a value ``off`` would silently become ``False``. This loader resolves
only ``true``/``false`` as booleans (YAML 1.2 core schema), so those stay strings and pydantic
reports a wrong type where a boolean was meant. Duplicate mapping keys are an error (PyYAML keeps
the last one silently).

:func:`load_with_marks` returns the plain Python data and a map from field paths (tuples of keys
and list indices) to 1-based source lines, for error messages.
"""

from __future__ import annotations

import re
from typing import Any

import yaml


class StrictLoader(yaml.SafeLoader):
    """SafeLoader with YAML 1.2 booleans (true/false only)."""


StrictLoader.yaml_implicit_resolvers = {
    ch: [(tag, rx) for tag, rx in resolvers if tag != "tag:yaml.org,2002:bool"]
    for ch, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
StrictLoader.add_implicit_resolver(
    "tag:yaml.org,2002:bool", re.compile(r"^(?:true|True|TRUE|false|False|FALSE)$"), list("tTfF"))


class YamlError(ValueError):
    """Unparseable YAML, or a duplicate key; ``line`` is 1-based (or None)."""

    def __init__(self, reason: str, line: int | None = None, path: tuple = ()):
        super().__init__(reason)
        self.reason, self.line, self.path = reason, line, path


Path_ = tuple


def load_with_marks(text: str) -> tuple[Any, dict[Path_, int]]:
    """Parse ``text``; returns ``(data, lines)`` with ``lines[path] = 1-based line``."""
    try:
        loader = StrictLoader(text)
        try:
            node = loader.get_single_node()
        finally:
            loader.dispose()
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        raise YamlError(f"invalid YAML: {exc.problem or exc}", mark.line + 1 if mark else None) from None
    except yaml.YAMLError as exc:
        raise YamlError(f"invalid YAML: {exc}") from None
    lines: dict[Path_, int] = {}
    if node is None:
        return None, lines
    constructor = StrictLoader("")
    return _convert(node, (), lines, constructor), lines


def _convert(node: yaml.Node, path: Path_, lines: dict[Path_, int], ctor: StrictLoader) -> Any:
    lines[path] = node.start_mark.line + 1
    if isinstance(node, yaml.MappingNode):
        ctor.flatten_mapping(node)
        out: dict = {}
        for knode, vnode in node.value:
            key = _convert(knode, path + ("<key>",), {}, ctor)
            if isinstance(key, (dict, list)):
                raise YamlError("a mapping key must be a scalar", knode.start_mark.line + 1, path)
            if key in out:
                raise YamlError(f"duplicate key {key!r}", knode.start_mark.line + 1, path + (key,))
            out[key] = _convert(vnode, path + (key,), lines, ctor)
            lines[path + (key,)] = knode.start_mark.line + 1
        return out
    if isinstance(node, yaml.SequenceNode):
        return [_convert(v, path + (i,), lines, ctor) for i, v in enumerate(node.value)]
    return ctor.construct_object(node, deep=True)
