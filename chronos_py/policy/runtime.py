"""Load a shipped policy (TorchScript + metadata JSON) and run it as an avatar controller.

    from chronos_py.policy import load_policy
    policy = load_policy("ca_dqn.pt")            # a path, or a bare name bundled in policies/
    out = policy.forward(x)                       # x (B, input_dim) -> (B, output_dim) np.float32
    q = policy.q_values(xi)                       # not the law kinds: xi (B, input_dim) -> (B, A)
    ctrl = policy.make_controller()               # an AvatarController: reset/step

The file is loaded first (a corrupt or non-TorchScript ``.pt`` is refused as such), then its
metadata is checked against the module and the kind's contract; anything missing, unknown or
inconsistent raises :class:`PolicyError`, one line naming the file and the problem.
"""

from __future__ import annotations

import json
import math
import re
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from chronos_py.core.avatars import ACTIONS
from chronos_py.core.controller import AvatarController, check_controller
from chronos_py.core.kuramoto import NORMALIZATIONS
from chronos_py import resources

from .kinds import (KIND_DQN_LEAD, KIND_PAPER, KIND_PLAN, has_discrete_actions, input_dim,
                    is_gated_law, is_law_kind, known_kinds, make_controller, output_dim, registered)

REQUIRED_FIELDS: tuple[str, ...] = ("kind", "input_contract", "dt", "omega_bounds",
                                    "coupling_normalization", "training_config", "seed",
                                    "git_commit")
# per kind, on top of REQUIRED_FIELDS
KIND_FIELDS: dict[str, tuple[str, ...]] = {KIND_PAPER: ("actions",), KIND_PLAN: ("plan_params",),
                                           KIND_DQN_LEAD: ("lead_dqn_params", "regimes")}


class PolicyError(ValueError):
    """A policy file or its metadata is missing, unreadable or inconsistent (one line)."""


def _fail(where: Path, msg: str) -> None:
    raise PolicyError(" ".join(f"policy {where}: {msg}".split()))


def _reason(exc: BaseException) -> str:
    """One line of an exception's message: TorchScript's carry a whole traceback, whose last
    ``...Error: ...`` line says what failed; otherwise the first line."""
    lines = [ln.strip() for ln in str(exc).strip().splitlines() if ln.strip()]
    errors = [ln for ln in lines if re.match(r"^[A-Za-z_.]*Error: ", ln)]
    return errors[-1] if errors else (lines or [type(exc).__name__])[0].split(". ")[0]


def validate_metadata(meta: object, where: Path) -> dict:
    """Check the metadata dict; returns it. Raises PolicyError on the first problem."""
    if not isinstance(meta, dict):
        _fail(where, "metadata must be a JSON object")
    missing = [k for k in REQUIRED_FIELDS if k not in meta]
    if missing:
        _fail(where, f"metadata lacks field(s) {', '.join(missing)}")
    kind = meta["kind"]
    spec = registered(kind)
    if kind not in known_kinds():
        _fail(where, f"unknown kind {kind!r} (known: {', '.join(known_kinds())}; the retired kinds "
                     f"of research/ are known once research/retired_kinds.py is imported)")
    fields = spec.fields if spec is not None else KIND_FIELDS.get(kind, ())
    missing = [k for k in fields if k not in meta]
    if missing:
        _fail(where, f"metadata of a {kind} policy lacks field(s) {', '.join(missing)}")
    if spec is not None and spec.validate is not None:
        try:
            spec.validate(meta)
        except (TypeError, ValueError, AttributeError) as exc:
            _fail(where, str(exc))
    if kind == KIND_PLAN:
        from chronos_py.core.planner import PlanParams

        try:
            PlanParams.from_dict(meta["plan_params"])
        except (TypeError, ValueError, AttributeError) as exc:
            _fail(where, f"plan_params invalid: {exc}")
    if kind == KIND_DQN_LEAD:
        from .lead_dqn import LEADS, LeadDQNParams

        try:
            LeadDQNParams.from_dict(meta["lead_dqn_params"])
        except (TypeError, ValueError, AttributeError) as exc:
            _fail(where, f"lead_dqn_params invalid: {exc}")
        want = ["naive"] + [float(d) for d in LEADS]
        if meta["regimes"] != want:
            _fail(where, f"regimes must be {want} (the module's outputs, in order), got {meta['regimes']!r}")
    contract = meta["input_contract"]
    if not isinstance(contract, dict):
        _fail(where, "input_contract must be an object")
    try:
        dim = input_dim(kind, contract)
    except (KeyError, TypeError, ValueError) as exc:
        _fail(where, f"input_contract inconsistent with kind {kind!r}: {exc}")
    if dim <= 0:
        _fail(where, f"input_contract gives input dimension {dim} for kind {kind!r}")
    acts = meta.get("actions", [float(a) for a in ACTIONS])
    if has_discrete_actions(kind) and (not isinstance(acts, list) or len(acts) != len(ACTIONS)
            or not np.allclose(np.asarray(acts, float), ACTIONS, atol=1e-9)):
        _fail(where, f"actions must be {[float(a) for a in ACTIONS]} in that order, got {acts!r}")
    dt = meta["dt"]
    if not isinstance(dt, (int, float)) or not math.isfinite(dt) or dt <= 0:
        _fail(where, f"dt must be a positive number of seconds, got {dt!r}")
    b = meta["omega_bounds"]
    if (not isinstance(b, list) or len(b) != 2 or not all(isinstance(x, (int, float)) for x in b)
            or not b[0] < b[1]):
        _fail(where, f"omega_bounds must be [low, high] with low < high (rad/s), got {b!r}")
    if meta["coupling_normalization"] not in NORMALIZATIONS:
        _fail(where, f"coupling_normalization must be one of {NORMALIZATIONS}, "
                     f"got {meta['coupling_normalization']!r}")
    if not isinstance(meta["training_config"], dict):
        _fail(where, "training_config must be an object")
    if not isinstance(meta["seed"], int):
        _fail(where, f"seed must be an integer, got {meta['seed']!r}")
    return meta


@dataclass
class Policy:
    """A loaded policy. ``forward(x)`` maps (B, input_dim) -> (B, output_dim) float32 (numpy):
    Q-values for the DQN kinds (also :meth:`q_values`), frequencies omega_a (rad/s) for a law kind."""

    path: Path
    module: object  # torch.jit.ScriptModule
    metadata: dict

    @property
    def kind(self) -> str:
        return self.metadata["kind"]

    @property
    def dt(self) -> float:
        return float(self.metadata["dt"])

    @property
    def actions(self) -> np.ndarray:
        return np.asarray(self.metadata.get("actions", ACTIONS), dtype=float)

    @property
    def output_dim(self) -> int:
        return output_dim(self.kind)

    @property
    def omega_bounds(self) -> tuple[float, float]:
        lo, hi = self.metadata["omega_bounds"]
        return float(lo), float(hi)

    @property
    def normalization(self) -> str:
        return self.metadata["coupling_normalization"]

    @property
    def input_dim(self) -> int:
        return input_dim(self.kind, self.metadata["input_contract"])

    @property
    def name(self) -> str:
        return self.metadata.get("name", self.path.stem)

    def forward(self, x: np.ndarray) -> np.ndarray:
        """The module's output (B, output_dim) float32 for inputs ``x`` (B, input_dim) (or
        (input_dim,) -> (1, output_dim)): Q-values (B, 11) for the DQN kinds, omega_a (B, 1) in
        rad/s for the law kinds."""
        import torch

        a = np.asarray(x, dtype=np.float32)
        if a.ndim == 1:
            a = a[None]
        if a.ndim != 2 or a.shape[1] != self.input_dim:
            raise ValueError(f"policy {self.name}: input must be (B, {self.input_dim}) for kind "
                             f"{self.kind}, got shape {np.shape(x)}")
        with torch.no_grad():
            return self.module(torch.from_numpy(np.ascontiguousarray(a))).numpy()

    def q_values(self, xi: np.ndarray) -> np.ndarray:
        """Q-values (B, output_dim) float32 for the actions in order, for the states ``xi``
        (B, input_dim); a law kind's module gives frequencies, not Q-values (use :meth:`forward`)."""
        if is_law_kind(self.kind):
            raise TypeError(f"policy {self.name}: a {self.kind} module returns frequencies omega_a "
                            f"(rad/s), not Q-values; use forward()")
        return self.forward(xi)

    def _forward_features(self, x: np.ndarray) -> np.ndarray:
        """The module on the controller's own float32 (B, input_dim) features, without
        :meth:`forward`'s checks and autograd context (the parameters need no gradient, set at
        load): the decision step of the lead kind, on the server's tick."""
        import torch

        return self.module(torch.from_numpy(x)).numpy()

    def make_controller(self, initial_omega: float = 0.0) -> AvatarController:
        """A fresh :class:`~chronos_py.core.controller.AvatarController` driven by the module,
        starting at ``initial_omega`` (rad/s)."""
        fwd = self._forward_features if self.kind == KIND_DQN_LEAD else self.forward
        return make_controller(self.kind, fwd, self.actions, self.omega_bounds,
                               self.metadata["input_contract"], initial_omega, self.metadata)


def load_policy(path: str | Path, threads: int | None = 1) -> Policy:
    """Load ``path`` (.pt, or a bare name bundled in ``policies/``) and its ``.json`` metadata.

    The module is loaded before the metadata is read, so a corrupt file is refused as corrupt
    whatever its metadata. ``threads``: torch's intra-op thread count is set to this
    (process-wide) - one thread is the fastest for these tiny nets and avoids 10-100x slow-downs
    on a busy machine; None leaves it.
    """
    import torch

    if threads is not None:
        torch.set_num_threads(int(threads))

    try:
        p = resources.find("policies", path)
    except FileNotFoundError as exc:
        raise PolicyError(str(exc)) from None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            module = torch.jit.load(str(p), map_location="cpu")
    except Exception as exc:  # noqa: BLE001 - torch raises many types; report them alike
        _fail(p, f"the file is corrupt or not a TorchScript module (torch.jit.load: {_reason(exc)})")
    mp = p.with_suffix(".json")
    if not mp.exists():
        _fail(p, f"metadata file {mp.name} is missing beside it")
    try:
        meta = json.loads(mp.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        _fail(p, f"metadata {mp.name} is corrupt (not valid JSON: {_reason(exc)})")
    meta = validate_metadata(meta, p)
    module.eval()
    for prm in module.parameters():  # inference only: no autograd bookkeeping on any call
        prm.requires_grad_(False)
    pol = Policy(p, module, meta)
    try:
        out = pol.forward(np.zeros((2, pol.input_dim), np.float32))
    except Exception as exc:  # noqa: BLE001
        _fail(p, f"the metadata contradicts the module: a {pol.kind} policy takes float32 "
                 f"(B, {pol.input_dim}) input, the module refuses it ({_reason(exc)})")
    if out.shape != (2, pol.output_dim):
        _fail(p, f"the metadata contradicts the module: it returns shape {out.shape[1:]} per state, "
                 f"a {pol.kind} policy must give ({pol.output_dim},)")
    if is_law_kind(pol.kind):
        _check_law_module(pol)
    check_controller(pol.make_controller())
    return pol


def _check_law_module(pol: Policy) -> None:
    """The module of a law kind (lead or plan) must compute the documented law with the metadata's
    gain (on probe inputs)."""
    from chronos_py.core.angles import wrap

    if pol.kind == KIND_PLAN:
        from chronos_py.core.planner import PlanParams

        gain = float(PlanParams.from_dict(pol.metadata["plan_params"]).gain)
    else:
        gain = float(registered(pol.kind).law_gain(pol.metadata))
    rng = np.random.default_rng(0)
    cols = [rng.uniform(-np.pi, np.pi, 16), rng.uniform(0, 1, 16), rng.uniform(0, 10, 16),
            rng.uniform(-0.5, 2.0, 16)]
    gated = is_gated_law(pol.kind)
    if gated:
        cols.append(np.r_[0.0, 1.0, rng.uniform(0, 1, 14)])
    x = np.column_stack(cols).astype(np.float32)
    g = x[:, 4].astype(float) if gated else 1.0
    want = x[:, 2].astype(float) + g * gain * wrap(x[:, 3].astype(float) - x[:, 0].astype(float))
    got = pol.forward(x)[:, 0].astype(float)
    if not np.allclose(got, want, atol=1e-3):
        law = "omega_hat + g * gain * wrap(delta - arg q_a)" if gated else "omega_hat + gain * wrap(delta - arg q_a)"
        _fail(pol.path, f"the metadata contradicts the module: it disagrees with {law} for "
                        f"the metadata's gain = {gain:.4g} (max error {np.max(np.abs(got - want)):.3g} rad/s)")
