"""Export a trained Q network as a TorchScript file plus its ``<name>.json`` metadata.

The contract (see :mod:`chronos_py.policy.kinds`): the scripted module maps float32 (B, input_dim)
to (B, 11) Q-values for ``ACTIONS`` in order. The metadata JSON beside it holds the kind, the input
contract, the action list, dt (s), omega bounds (rad/s), coupling normalization, the full training
config, the seed, the git commit, and an evaluation summary (may be filled in later by
:func:`update_metadata`).
"""

from __future__ import annotations

import json
import subprocess
import warnings
from pathlib import Path

import torch

from chronos_py.core.avatars import ACTIONS

from .kinds import KIND_DQN_LEAD, KIND_PAPER, KIND_PLAN, is_gated_law, is_law_kind, registered
from .kinds import input_contract as contract_of

METADATA_VERSION = 1


def metadata_path(policy_path: str | Path) -> Path:
    """``<name>.json`` beside ``<name>.pt``."""
    return Path(policy_path).with_suffix(".json")


def git_commit(cwd: str | Path | None = None) -> str:
    """The current git commit (with ``-dirty`` when the tree has changes), or ``unknown``."""
    try:
        here = Path(cwd) if cwd else Path(__file__).resolve().parent
        sha = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True,
                             check=True, timeout=10).stdout.strip()
        return sha or "unknown"
    except Exception:  # noqa: BLE001 - no git, not a checkout: record that honestly
        return "unknown"


def script_module(module: torch.nn.Module) -> torch.jit.ScriptModule:
    """``torch.jit.script`` with torch's TorchScript deprecation warnings filtered."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*TorchScript.*")
        warnings.filterwarnings("ignore", message=".*torch.jit.*")
        warnings.filterwarnings("ignore", category=DeprecationWarning)
        return torch.jit.script(module.eval())


class LeadLaw(torch.nn.Module):
    """The module of the law kinds, omega_a (B, 1) in rad/s, wrap to (-pi, pi]:

    * ``gated=False``: (B, 4) [arg q_a, 1 - |q_a|, omega_hat, delta],
      omega_a = omega_hat + gain * wrap(delta - arg q_a);
    * ``gated=True`` (``ca_plan_v1``): (B, 5) [..., g], omega_a = omega_hat + g * gain *
      wrap(delta - arg q_a), with g in [0, 1] (1 while a lead is chosen)."""

    def __init__(self, gain: float, gated: bool = False):
        super().__init__()
        self.register_buffer("gain", torch.tensor([float(gain)], dtype=torch.float32))
        self.gated = bool(gated)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        e = x[:, 3] - x[:, 0]
        e = -(torch.remainder(-e + torch.pi, 2.0 * torch.pi) - torch.pi)  # wrap to (-pi, pi]
        if self.gated:
            e = x[:, 4] * e
        return (x[:, 2] + self.gain * e).unsqueeze(1)


def lead_law_module(kind: str, gain: float) -> torch.nn.Module:
    """The module of a law kind (``ca_plan_v1``, or a registered one) with tracking ``gain`` (1/s)."""
    if not is_law_kind(kind):
        raise ValueError(f"{kind!r} is not a law kind")
    return LeadLaw(gain, gated=is_gated_law(kind))


def _contract(kind: str) -> str:
    return contract_of(kind)


def build_metadata(*, kind: str = KIND_PAPER, dt: float, omega_bounds: tuple[float, float],
                   normalization: str, training_config: dict, seed: int, name: str,
                   input_contract: dict | None = None, evaluation: dict | None = None,
                   training_summary: dict | None = None, commit: str | None = None,
                   plan_params: dict | None = None, lead_dqn_params: dict | None = None,
                   kind_fields: dict | None = None) -> dict:
    """The metadata of a policy. ``kind_fields``: a registered kind's own fields (its
    ``KindSpec.fields``), instead of the 11 actions unless the kind has them."""
    contract = {"description": _contract(kind), "dtype": "float32"}
    contract.update(input_contract or {})
    spec = registered(kind)
    if spec is not None:
        missing = [f for f in spec.fields if f not in (kind_fields or {}) and f != "actions"]
        if missing:
            raise ValueError(f"a {kind} policy needs {', '.join(missing)}")
        specific = dict(kind_fields or {})
        if spec.actions:
            specific["actions"] = [float(a) for a in ACTIONS]
    elif kind == KIND_PLAN:
        if plan_params is None:
            raise ValueError(f"a {kind} policy needs plan_params")
        specific = {"plan_params": plan_params}
    elif kind == KIND_DQN_LEAD:
        from .lead_dqn import LEADS

        if lead_dqn_params is None:
            raise ValueError(f"a {kind} policy needs lead_dqn_params")
        specific = {"regimes": ["naive"] + [float(d) for d in LEADS], "lead_dqn_params": lead_dqn_params}
    else:
        specific = {"actions": [float(a) for a in ACTIONS]}
    return {
        "metadata_version": METADATA_VERSION,
        "name": name,
        "kind": kind,
        "input_contract": contract,
        **specific,
        "dt": float(dt),
        "omega_bounds": [float(omega_bounds[0]), float(omega_bounds[1])],
        "coupling_normalization": normalization,
        "seed": int(seed),
        "git_commit": commit or git_commit(),
        "training_config": training_config,
        "training_summary": training_summary or {},
        "evaluation": evaluation,
    }


def save_policy(module: torch.nn.Module, path: str | Path, metadata: dict) -> tuple[Path, Path]:
    """Script ``module`` and write ``path`` (.pt) and its metadata JSON. Returns both paths."""
    path = Path(path)
    if path.suffix != ".pt":
        raise ValueError(f"policy file must end in .pt, got {path.name!r}")
    path.parent.mkdir(parents=True, exist_ok=True)
    scripted = script_module(module)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scripted.save(str(path))
    meta_path = metadata_path(path)
    meta_path.write_text(json.dumps(metadata, indent=2, sort_keys=False) + "\n")
    return path, meta_path


def update_metadata(path: str | Path, **fields) -> dict:
    """Merge ``fields`` into the metadata JSON beside ``path`` and rewrite it."""
    mp = metadata_path(path)
    meta = json.loads(mp.read_text())
    meta.update(fields)
    mp.write_text(json.dumps(meta, indent=2) + "\n")
    return meta
