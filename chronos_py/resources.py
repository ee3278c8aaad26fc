"""Find the bundled data folders (participants/, policies/, protocols/) by bare file name.

A name that is an existing path is used as is; otherwise it is looked up in the source checkout's
top-level folder of that kind, then in the copy shipped inside the wheel (chronos_py/_bundled/).
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Literal

Kind = Literal["participants", "policies", "protocols"]
_REPO_ROOT = Path(__file__).resolve().parent.parent


def data_dir(kind: Kind) -> Path:
    """The folder of bundled files of ``kind`` (source checkout first, then the installed wheel)."""
    src = _REPO_ROOT / kind
    if src.is_dir():
        return src
    return Path(str(resources.files(f"chronos_py._bundled.{kind}")))


def find(kind: Kind, name: str | Path) -> Path:
    """Resolve ``name`` to a file: an existing path, else a bundled file of ``kind``."""
    p = Path(name)
    if p.exists():
        return p
    candidate = data_dir(kind) / p.name
    if candidate.exists():
        return candidate
    if not p.suffix and (data_dir(kind) / (p.name + _ITEM_SUFFIX[kind])).exists():
        return data_dir(kind) / (p.name + _ITEM_SUFFIX[kind])
    singular = {"participants": "participant profile", "policies": "policy", "protocols": "protocol"}[kind]
    names = ", ".join(bundled_names(kind)) or "none"
    raise FileNotFoundError(f"{singular} file {str(name)!r} not found (bundled {kind}: {names})")


#: The file that names a bundled item of each kind (a policy is its ``.pt`` and the ``.json``
#: beside it; its training curves, figures and configs are not policies).
_ITEM_SUFFIX = {"participants": ".yaml", "policies": ".pt", "protocols": ".yaml"}


def bundled_names(kind: Kind) -> list[str]:
    """The bare names of the bundled items of ``kind`` (e.g. ``ca_dqn_lead`` for ``ca_dqn_lead.pt``)."""
    suffix = _ITEM_SUFFIX[kind]
    return sorted(f.stem for f in data_dir(kind).iterdir()
                  if f.is_file() and f.suffix == suffix and not f.name.startswith("."))
