"""Shared machinery of the numerical studies: avatars, batched runs, outputs.

    chronos-sim literature-table --quick --out /tmp/lit

Every study puts all its simulations of one group size into ONE call of
:func:`chronos_py.core.simulation.simulate_group`; different avatars (several CAs, the naive
avatar, a sweep of fixed frequencies) share that batch through :class:`MultiController`, which
evaluates each policy once per step on its whole slice of the batch. Repetition r of every
condition sees the same per-step frequency noise (:class:`SharedNoiseFrequencies`, common random
numbers), so differences between conditions are not blurred by noise draws.

Units: rad, rad/s, s. Shapes: batch first, (B, n); the avatar is the last node.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from chronos_py import resources
from chronos_py.core.avatars import CAController, NaiveController, mlp_q_function
from chronos_py.core.controller import AvatarController, Capability, supports
from chronos_py.policy import DEFAULT_CA_POLICY

DT = 0.01  # s, the paper's step
DEFAULT_POLICY = DEFAULT_CA_POLICY
REFERENCE_ENV = "CHRONOS_REFERENCE_JSON"
DEFAULT_WINDOW_S = 5.0  # T_w of the group synchronization index (docs/model.md §2: the paper gives none)


# ---- avatars ---------------------------------------------------------------------------------
@dataclass
class Avatar:
    """A named avatar condition: ``make()`` returns a fresh :class:`AvatarController`."""

    label: str
    make: Callable[[], AvatarController]
    source: str = ""
    kind: str = "ca"  # ca | naive | fixed


class RowFixedController:
    """Fixed-frequency avatars with one frequency per batch row (rad/s), shape (B,)."""

    capabilities = frozenset({Capability.ROW_MASKS})

    def __init__(self, omegas: Sequence[float]):
        self.omegas = np.asarray(omegas, dtype=float)
        self.omega_a = self.omegas.copy()

    def reset(self, batch: int) -> None:
        if batch != len(self.omegas):
            raise ValueError(f"RowFixedController has {len(self.omegas)} rows, batch is {batch}")
        self.omega_a = self.omegas.copy()

    def step(self, theta, observed, dt):
        return self.omega_a


class MultiController:
    """Several controllers on consecutive row slices of one batch: [(controller, n_rows), ...].
    It declares ``COUPLING`` when a part does, ``ROW_MASKS`` when every part does."""

    def __init__(self, parts: Sequence[tuple[AvatarController, int]]):
        self.parts = [(c, int(n)) for c, n in parts if int(n) > 0]
        caps = [c.capabilities for c, _ in self.parts]
        declared = set()
        if any(Capability.COUPLING in c for c in caps):
            declared.add(Capability.COUPLING)
        if all(Capability.ROW_MASKS in c for c in caps):
            declared.add(Capability.ROW_MASKS)
        self.capabilities = frozenset(declared)
        bounds = np.cumsum([0] + [n for _, n in self.parts])
        self.slices = [slice(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:])]
        self.total = int(bounds[-1])
        self.omega_a = np.zeros(self.total)

    def reset(self, batch: int) -> None:
        if batch != self.total:
            raise ValueError(f"MultiController covers {self.total} rows, batch is {batch}")
        for (c, n), sl in zip(self.parts, self.slices):
            c.reset(n)
            self.omega_a[sl] = c.omega_a

    def bind_coupling(self, K: np.ndarray) -> None:
        """Pass the coupling matrix ((n, n), or (B, n, n) sliced by rows) to parts that take it."""
        K = np.asarray(K)
        for (c, _), sl in zip(self.parts, self.slices):
            if supports(c, Capability.COUPLING):
                c.bind_coupling(K[sl] if K.ndim == 3 else K)

    def step(self, theta: np.ndarray, observed: np.ndarray, dt: float) -> np.ndarray:
        obs = np.asarray(observed, dtype=bool)
        out = np.empty(self.total)
        for (c, _), sl in zip(self.parts, self.slices):
            out[sl] = c.step(theta[sl], obs[sl] if obs.ndim == 2 else obs, dt)
        self.omega_a = out
        return out


def naive_avatar() -> Avatar:
    return Avatar("naive", lambda: NaiveController(), "a = max(0, 1 - 30 dt), as the original Chronos", "naive")


def reference_avatar(path: str | Path) -> Avatar:
    """A CA from a JSON of MLP weights (keys l1.weight [out, in], l1.bias, l2.*, l3.*)."""
    p = Path(path)
    try:
        data = json.loads(p.read_text())
        layers = [(np.asarray(data[f"l{k}.weight"], float), np.asarray(data[f"l{k}.bias"], float))
                  for k in (1, 2, 3)]
    except (OSError, json.JSONDecodeError, KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"reference weights {p.name}: cannot read l1..l3 weight/bias: {exc}") from None
    if layers[0][0].shape[1] != 3 or layers[-1][0].shape[0] != 11:
        raise ValueError(f"reference weights {p.name}: need 3 inputs and 11 outputs")
    q = _torch_mlp(layers)
    return Avatar("authors' weights", lambda: CAController(q), "yardstick (not shipped)", "ca")


def _torch_mlp(layers):
    """The ReLU MLP in float32 torch on one thread (numpy's threaded BLAS is much slower for
    (B, 128) layers on a busy machine); falls back to the numpy MLP without torch."""
    try:
        import torch
    except ImportError:
        return mlp_q_function(layers)
    torch.set_num_threads(1)
    Ws = [(torch.tensor(W, dtype=torch.float32), torch.tensor(b, dtype=torch.float32)) for W, b in layers]

    def q(xi):
        with torch.no_grad():
            h = torch.from_numpy(np.ascontiguousarray(xi, dtype=np.float32))
            for k, (W, b) in enumerate(Ws):
                h = torch.addmm(b, h, W.T)
                if k < len(Ws) - 1:
                    h = torch.relu_(h)
            return h.numpy()

    return q


def policy_avatar(name: str | Path) -> Avatar:
    """A shipped (or given) TorchScript policy through the policy runtime."""
    import torch

    from chronos_py.policy import load_policy  # torch only when a policy is used

    # torch's intra-op thread pool makes a small forward pass many times slower on a busy
    # machine (threads wait for each other): the studies run one thread (batched numpy does the rest).
    torch.set_num_threads(1)
    pol = load_policy(name)
    label = Path(pol.path).stem
    return Avatar(label, pol.make_controller, f"{pol.path.name} ({pol.kind})", "ca")


def shipped_policies() -> list[Path]:
    """The bundled policies/*.pt (with metadata)."""
    try:
        d = resources.data_dir("policies")
    except (FileNotFoundError, ModuleNotFoundError):
        return []
    return sorted(p for p in d.glob("*.pt") if p.with_suffix(".json").exists())


def resolve_avatars(args, compare: bool = True) -> list[Avatar]:
    """The CAs of a study: ``--policy`` first, then (``compare``) the other shipped policies named by
    ``--compare-policy`` (default: every shipped one), then the reference weights if given."""
    primary = policy_avatar(args.policy)
    cas = [primary]
    if compare:
        names = args.compare_policy
        if names is None:
            names = [str(p) for p in shipped_policies()]
        seen = {Path(primary.source.split(" ")[0]).name}
        for n in names:
            if n in ("", "none"):
                continue
            av = policy_avatar(n)
            key = av.source.split(" ")[0]
            if key in seen:
                continue
            seen.add(key)
            cas.append(av)
    ref = getattr(args, "reference_json", None)
    if ref:
        cas.append(reference_avatar(ref))
    return cas


# ---- frequencies and progress ------------------------------------------------------------------
class SharedNoiseFrequencies:
    """omega(k) = mean + std * z_k[rep], z_k ~ N(0, 1) of shape (n_reps, n) drawn every step.

    ``mean`` (B, n); ``rep`` (B,) int: rows with the same rep index share the noise (common random
    numbers). Two sources built with equal seeds and ``n_reps`` draw identical noise.
    """

    def __init__(self, mean: np.ndarray, std: float, rep: np.ndarray, n_reps: int,
                 rng: np.random.Generator, progress=None):
        self.mean = np.atleast_2d(np.asarray(mean, float))
        self.std = float(std)
        self.rep = np.asarray(rep, dtype=np.int64)
        self.n_reps = int(n_reps)
        self.rng = rng
        self.progress = progress

    def __call__(self, k: int) -> np.ndarray:
        if self.progress is not None and k % 100 == 0:
            self.progress.update(100)
        if self.std == 0:
            return self.mean
        z = self.rng.standard_normal((self.n_reps, self.mean.shape[1]))
        return self.mean + self.std * z[self.rep]


def progress_bar(total_steps: int, desc: str, enabled: bool = True):
    """A tqdm bar over simulation steps (a null object when disabled or tqdm is missing)."""
    if enabled:
        try:
            from tqdm import tqdm
            return tqdm(total=total_steps, desc=desc, unit="step", mininterval=1.0, leave=False,
                        file=sys.stderr)
        except ImportError:
            pass
    return _NullBar()


class _NullBar:
    def update(self, n):
        pass

    def close(self):
        pass


# ---- CLI ------------------------------------------------------------------------------------
def add_common_arguments(p: argparse.ArgumentParser, policies: bool = True) -> None:
    p.add_argument("--out", required=True, help="output directory (created)")
    p.add_argument("--quick", action="store_true", help="reduced size: runs in seconds")
    p.add_argument("--seed", type=int, default=20240613, help="seed of every random draw")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    if policies:
        p.add_argument("--policy", default=DEFAULT_POLICY,
                       help="the CA's TorchScript policy (path or bundled name; default %(default)s)")
        p.add_argument("--compare-policy", action="append", default=None, metavar="P",
                       help="also run this policy (repeatable; default: every shipped policy; "
                            "'none' for none)")
        p.add_argument("--reference-json", default=os.environ.get(REFERENCE_ENV),
                       help="JSON of MLP weights run as an extra yardstick CA (never shipped; "
                            f"default from ${REFERENCE_ENV})")


def out_dir(path: str | Path) -> Path:
    p = Path(path)
    p.mkdir(parents=True, exist_ok=True)
    return p


# ---- outputs ---------------------------------------------------------------------------------
def write_csv(path: Path, rows: list[dict]) -> None:
    if not rows:
        path.write_text("")
        return
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: _fmt(v) for k, v in r.items()})


def _fmt(v):
    if isinstance(v, float):
        return f"{v:.6g}"
    return v


def _jsonable(o):
    if isinstance(o, dict):
        return {str(k): _jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_jsonable(v) for v in o]
    if isinstance(o, np.ndarray):
        return _jsonable(o.tolist())
    if isinstance(o, (np.floating, float)):
        x = float(o)
        return x if math.isfinite(x) else None
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.bool_):
        return bool(o)
    return o


def write_json(path: Path, data: dict) -> None:
    path.write_text(json.dumps(_jsonable(data), indent=2) + "\n")


def md_table(header: Sequence[str], rows: Sequence[Sequence]) -> str:
    def cell(v):
        if v is None:
            return "—"
        if isinstance(v, float):
            return f"{v:.3f}" if math.isfinite(v) else "—"
        return str(v)
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cell(v) for v in r) + " |" for r in rows]
    return "\n".join(lines)


def pct(new: float, base: float) -> float:
    """Percentage increase of ``new`` over ``base``."""
    return 100.0 * (new - base) / base if base else float("nan")


def fmt_pct(x: float | None) -> str:
    return "—" if x is None or not math.isfinite(x) else f"{x:+.1f} %"


def figure():
    """matplotlib.pyplot with the non-interactive backend."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def save_figure(fig, path: Path) -> None:
    fig.savefig(path, dpi=90)
    import matplotlib.pyplot as plt
    plt.close(fig)


def settings_block(d: dict) -> str:
    return "\n".join(f"- {k}: {v}" for k, v in d.items())


@dataclass
class StudyOutput:
    """What a study returns to ``chronos-sim all``: its folder, key numbers and wall time."""

    name: str
    out: Path
    summary: dict = field(default_factory=dict)
    seconds: float = 0.0
