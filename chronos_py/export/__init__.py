"""Session recordings out to the lab's other tools: tidy CSV or Parquet tables (``chronos-export``).

The tables and their columns are declared in :mod:`chronos_py.export.spec` (the data dictionary
docs/export.md is generated from them); :func:`export_session` writes them.
"""

from __future__ import annotations

import importlib

_LAZY = {"TABLES": "spec", "Col": "spec", "TableSpec": "spec", "ExportError": "tables",
         "ExportResult": "tables", "build_tables": "tables", "export_session": "tables"}


def __getattr__(name: str):
    # imported on first use, so that ``python -m chronos_py.export.spec`` runs the module cleanly
    if name in _LAZY:
        return getattr(importlib.import_module(f"{__name__}.{_LAZY[name]}"), name)
    raise AttributeError(name)


__all__ = list(_LAZY)
