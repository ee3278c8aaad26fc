"""Train the delay-compensating avatar (kind ``ca_lead_v1``) by the cross-entropy method.

    chronos-train --config policies/ca_lead.yaml --out policies/ca_lead.pt

What is trained: the parameters of :class:`chronos_py.core.lead.LeadParams` (tracking gain,
dither amplitude and period, averaging time of the lag estimate, lead per unit of Omega * L, the
coupling scale above which the lead shrinks, the lead's time constant). Why not a DQN: the
paper's DQN acts every 10 ms on a myopic reward (gamma = 0.9 per step, a 0.1 s horizon), while
leading a late-seeing group pays off over seconds; the DQN trained with delays
(``ca_dqn_delay``) did not learn to lead enough (docs/policies.md). A low-dimensional adaptive law
searched on the objective itself does.

Training distribution (every generation draws fresh groups, the same for every candidate: common
random numbers): ``n_humans`` humans on a ring or complete graph, per-edge gain log-uniform in
``coupling`` (the avatar's edges too, avatar connected to all, bidirectional), natural-frequency
centre and spread uniform, per-step jitter uniform in ``jitter_std``, a reaction delay per human
(not told to the avatar): the group's delay uniform in ``delay_seconds`` plus a per-human offset
uniform in +-``delay_spread_s`` (``None``: every human's delay uniform in ``delay_seconds``), random
initial phases; with ``outlier_probability`` one member's mean frequency is replaced by the centre
+- U[``outlier_offset``] (at least 0.5 rad/s), the others' half-spread optionally redrawn from
``outlier_cluster_spread``. The fitness of a
candidate is computed against the naive avatar on the same groups and noise:
``mean(d) + loss_weight * mean(min(d, 0))`` with d = <r_net>(candidate) - <r_net>(naive) per group,
so a candidate is punished for every group where it does worse than the naive avatar.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field, fields

import numpy as np

from chronos_py.core import graphs
from chronos_py.core.fields import reject_unknown_fields
from chronos_py.core.lead import LeadParams, LeadSeekingController
from chronos_py.core.observation import EstimatedObservation
from chronos_py.core.simulation import simulate_group

# searchable parameters: name -> (scale, low, high); "log" searches log(value)
SEARCH_SPACE: dict[str, tuple[str, float, float]] = {
    "gain": ("log", 1.0, 12.0),
    "dither": ("log", 0.03, 0.4),
    "dither_response": ("log", 0.003, 0.3),
    "dither_period_s": ("log", 0.8, 5.0),
    "response_time_s": ("log", 3.0, 40.0),
    "kappa": ("lin", 0.0, 2.5),
    "coupling_scale": ("log", 0.05, 5.0),
    "lead_time_s": ("log", 1.0, 30.0),
    # the estimate's safeguards (useful when the avatar sees estimated, noisy phases)
    "dither_min": ("lin", 0.0, 0.3),
    "min_snr": ("lin", 0.0, 6.0),
    # the synchrony gate (sync_gate: 1 in ``fixed``; kind ca_lead_sync_v1)
    "sync_low": ("lin", 0.2, 0.95),
    "sync_width": ("log", 0.02, 0.5),
    "sync_time_s": ("log", 1.0, 30.0),
}
#: what is searched unless a config says otherwise (the order fixes the search's random stream)
DEFAULT_SEARCH = ("gain", "dither", "dither_response", "dither_period_s", "response_time_s", "kappa",
                  "coupling_scale", "lead_time_s")
OBSERVATIONS = ("true", "estimated")


@dataclass
class LeadTrainConfig:
    """Every knob of the search (defaults: the shipped ``policies/ca_lead.yaml``)."""

    name: str = "ca_lead"
    algorithm: str = "cem_lead"
    seed: int = 11
    generations: int = 10
    population: int = 16
    elite_fraction: float = 0.25
    groups_per_generation: int = 24
    episode_seconds: float = 200.0
    dt: float = 0.01
    n_humans: list = field(default_factory=lambda: [3, 5, 7])
    graphs: list = field(default_factory=lambda: ["ring", "complete"])
    coupling: list = field(default_factory=lambda: [0.1, 2.0])        # per-edge gain (rad/s)
    omega_center: list = field(default_factory=lambda: [2.5, 6.0])    # rad/s
    omega_spread: list = field(default_factory=lambda: [0.2, 3.5])    # rad/s, half-width
    jitter_std: list = field(default_factory=lambda: [0.0, 0.4])      # rad/s per step
    delay_seconds: list = field(default_factory=lambda: [0.0, 0.3])   # the group's delay tau_g
    delay_spread_s: float | None = 0.05  # per human tau_g + U[-spread, spread]; None: each human U[delay_seconds]
    loss_weight: float = 3.0
    init_mean: dict = field(default_factory=lambda: {k: v for k, v in asdict(LeadParams()).items()
                                                     if k in SEARCH_SPACE})
    init_std: float = 0.5          # in the search's (log/linear, range-normalized) units
    min_std: float = 0.05
    fixed: dict = field(default_factory=lambda: {"lead0": 0.0, "lead_min": 0.0, "lead_max": 1.6,
                                                 "warmup_s": 5.0, "max_lag_s": 0.6,
                                                 "naive_pole_rate": 30.0})
    eval_seconds: float = 300.0
    eval_jitter_std: float = 0.3
    search: list = field(default_factory=lambda: list(DEFAULT_SEARCH))  # names from SEARCH_SPACE
    # "true": the avatar sees the humans' phases; "estimated": what the server gives it - Algorithm 1
    # on 40 Hz positions A± cos(theta) + noise (chronos_py.core.observation), extrapolated in a tick
    observation: str = "true"
    amplitude: list = field(default_factory=lambda: [2.5, 3.5])          # half-cycle amplitudes (screen units)
    motor_noise_std: list = field(default_factory=lambda: [0.0, 0.1])    # position noise std per group
    # with this probability a group has one outlier: a member whose mean frequency is the centre
    # +- U[outlier_offset] rad/s (sign at random) instead - as in real groups (Alderisio group 1 has
    # one member 1.4 rad/s below the others, Calabrese 2022 one 4.7 above its median)
    outlier_probability: float = 0.0
    outlier_offset: list = field(default_factory=lambda: [1.0, 3.0])  # rad/s
    # None: the other members keep their spread; [lo, hi]: in a group with an outlier the others'
    # half-spread is redrawn from U[lo, hi] rad/s (a tight group and one who differs, like group 1)
    outlier_cluster_spread: list | None = None

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "LeadTrainConfig":
        reject_unknown_fields(cls, d, "LeadTrainConfig")
        cfg = cls(**d)
        if cfg.algorithm != "cem_lead":
            raise ValueError(f"algorithm must be 'cem_lead', got {cfg.algorithm!r}")
        for key in ("coupling", "omega_center", "omega_spread", "jitter_std", "delay_seconds",
                    "amplitude", "motor_noise_std", "outlier_offset", "outlier_cluster_spread"):
            v = getattr(cfg, key)
            if v is None and key == "outlier_cluster_spread":
                continue
            if not (isinstance(v, list) and len(v) == 2 and v[0] <= v[1]):
                raise ValueError(f"{key} must be [low, high] with low <= high, got {v!r}")
        bad = set(cfg.init_mean) - {f.name for f in fields(LeadParams)}
        if bad:
            raise ValueError(f"init_mean has unknown LeadParams field(s): {', '.join(sorted(bad))}")
        for key in ("init_mean", "fixed"):  # e.g. YAML reads 1.0e9 (no exponent sign) as a string
            bad = {k: v for k, v in getattr(cfg, key).items()
                   if isinstance(v, bool) or not isinstance(v, (int, float))}
            if bad:
                raise ValueError(f"{key} values must be numbers; got {bad!r}")
        bad = set(cfg.fixed) - {f.name for f in fields(LeadParams)}
        if bad:
            raise ValueError(f"fixed has unknown LeadParams field(s): {', '.join(sorted(bad))}")
        unknown = [k for k in cfg.search if k not in SEARCH_SPACE]
        if unknown or not cfg.search or len(set(cfg.search)) != len(cfg.search):
            raise ValueError(f"search must be distinct names from {', '.join(SEARCH_SPACE)}; got {cfg.search!r}")
        if cfg.observation not in OBSERVATIONS:
            raise ValueError(f"observation must be one of {OBSERVATIONS}, got {cfg.observation!r}")
        if not 0.0 <= cfg.outlier_probability <= 1.0:
            raise ValueError(f"outlier_probability must be in [0, 1], got {cfg.outlier_probability!r}")
        if cfg.population < 2 or not 0 < cfg.elite_fraction <= 1:
            raise ValueError("population must be >= 2 and elite_fraction in (0, 1]")
        return cfg


def _to_unit(name: str, v: np.ndarray) -> np.ndarray:
    scale, lo, hi = SEARCH_SPACE[name]
    if scale == "log":
        return (np.log(v) - np.log(lo)) / (np.log(hi) - np.log(lo))
    return (np.asarray(v, float) - lo) / (hi - lo)


def _from_unit(name: str, u: np.ndarray) -> np.ndarray:
    scale, lo, hi = SEARCH_SPACE[name]
    u = np.clip(u, 0.0, 1.0)
    if scale == "log":
        return np.exp(np.log(lo) + u * (np.log(hi) - np.log(lo)))
    return lo + u * (hi - lo)


@dataclass
class TrainingGroups:
    """One generation's groups for one group size: K (G, n+1, n+1), means (G, n), etc."""

    K: np.ndarray
    means: np.ndarray
    jitter: np.ndarray
    delay_steps: np.ndarray
    theta0: np.ndarray
    amp_pos: np.ndarray | None = None     # (G, n) with observation "estimated"
    amp_neg: np.ndarray | None = None
    motor_noise: np.ndarray | None = None  # (G,)


def draw_groups(cfg: LeadTrainConfig, n: int, count: int, rng: np.random.Generator) -> TrainingGroups:
    K = np.zeros((count, n + 1, n + 1))
    for g in range(count):
        kind = cfg.graphs[int(rng.integers(len(cfg.graphs)))]
        A = graphs.with_avatar(graphs.make_graph(kind, n))
        gain = float(np.exp(rng.uniform(np.log(cfg.coupling[0]), np.log(cfg.coupling[1]))))
        K[g] = gain * A
    center = rng.uniform(*cfg.omega_center, size=(count, 1))
    spread = rng.uniform(*cfg.omega_spread, size=(count, 1))
    means = center + spread * rng.uniform(-1.0, 1.0, size=(count, n))
    jitter = rng.uniform(*cfg.jitter_std, size=count)
    if cfg.delay_spread_s is None:
        delay_s = rng.uniform(*cfg.delay_seconds, size=(count, n))
    else:
        delay_s = (rng.uniform(*cfg.delay_seconds, size=(count, 1))
                   + rng.uniform(-cfg.delay_spread_s, cfg.delay_spread_s, size=(count, n)))
    delay = np.round(np.maximum(delay_s, 0.0) / cfg.dt).astype(np.int64)
    theta0 = rng.uniform(-np.pi, np.pi, size=(count, n + 1))
    groups = TrainingGroups(K, means, jitter, delay, theta0)
    if cfg.observation == "estimated":  # drawn last: the "true" configs keep their random stream
        groups.amp_pos = rng.uniform(*cfg.amplitude, size=(count, n))
        groups.amp_neg = rng.uniform(*cfg.amplitude, size=(count, n))
        groups.motor_noise = rng.uniform(*cfg.motor_noise_std, size=count)
    if cfg.outlier_probability > 0:  # drawn after everything: configs without outliers keep their stream
        has = rng.uniform(size=count) < cfg.outlier_probability
        who = rng.integers(n, size=count)
        offset = rng.uniform(*cfg.outlier_offset, size=count) * rng.choice([-1.0, 1.0], size=count)
        rows = np.flatnonzero(has)
        if cfg.outlier_cluster_spread is not None:
            tight = rng.uniform(*cfg.outlier_cluster_spread, size=count)
            frac = (means - center) / spread  # each member's place in U[-1, 1], kept
            means[rows] = center[rows] + tight[rows, None] * frac[rows]
        means[rows, who[rows]] = np.maximum(center[rows, 0] + offset[rows], 0.5)  # a slow person, not a reversed one
    return groups


class _Frequencies:
    """omega(k) (B, n) = means[group] + jitter[group] * z_k[group]: rows of one group share noise."""

    def __init__(self, means, jitter, group_of_row, rng):
        self.means, self.jitter, self.rows, self.rng = means, jitter, group_of_row, rng

    def __call__(self, k: int) -> np.ndarray:
        z = self.rng.standard_normal(self.means.shape)
        return (self.means + self.jitter[:, None] * z)[self.rows]


def simulate_on_groups(cfg: LeadTrainConfig, groups: TrainingGroups, controller, copies: int,
                       noise_seed: int) -> np.ndarray:
    """<r_net> (copies, G): ``controller`` drives ``copies`` consecutive copies of the G groups
    (row c * G + g is group g), every copy on the same groups and the same noise; with the
    observation "estimated" the controller sees Algorithm 1's estimates, as on the server."""
    G = groups.K.shape[0]
    group_of_row = np.tile(np.arange(G), copies)
    if groups.amp_pos is not None:
        controller = EstimatedObservation(controller, groups.amp_pos, groups.amp_neg, groups.motor_noise,
                                          np.random.default_rng([noise_seed, 1]), group_of_row=group_of_row)
    K = groups.K[group_of_row]
    freq = _Frequencies(groups.means, groups.jitter, group_of_row, np.random.default_rng(noise_seed))
    n_steps = int(round(cfg.episode_seconds / cfg.dt))
    delay = groups.delay_steps[group_of_row]
    res = simulate_group(K, groups.theta0[group_of_row], freq, n_steps, cfg.dt, controller,
                         delay_steps=delay if delay.any() else None)
    return res.mean_r_net.reshape(copies, G)


def evaluate_candidates(cfg: LeadTrainConfig, candidates: list[dict], groups: TrainingGroups,
                        noise_seed: int) -> np.ndarray:
    """<r_net> (P + 1, G): row 0 the naive avatar, then each candidate, on the same groups/noise."""
    G = groups.K.shape[0]
    P = len(candidates) + 1
    naive = {"gain": 0.0, "dither": 0.0, "lead0": 0.0}
    rows = [naive] + candidates
    arrays = {}
    for f in fields(LeadParams):
        vals = [r.get(f.name, cfg.fixed.get(f.name, getattr(LeadParams(), f.name))) for r in rows]
        arrays[f.name] = np.repeat(np.asarray(vals, float), G)
    return simulate_on_groups(cfg, groups, LeadSeekingController(LeadParams(**arrays)), P, noise_seed)


@dataclass
class LeadTrainResult:
    params: LeadParams
    history: list
    wall_seconds: float


def train_lead(cfg: LeadTrainConfig, progress: bool = True, log=print) -> LeadTrainResult:
    """Cross-entropy search over ``cfg.search`` (names of :data:`SEARCH_SPACE`); returns the final mean as the policy."""
    t0 = time.perf_counter()
    root = np.random.default_rng(cfg.seed)
    names = list(cfg.search)
    base = {**asdict(LeadParams()), **cfg.init_mean}
    mean = np.array([float(_to_unit(k, np.asarray(base[k], float))) for k in names])
    std = np.full(len(names), float(cfg.init_std))
    n_elite = max(1, int(round(cfg.elite_fraction * cfg.population)))
    history = []
    for gen in range(cfg.generations):
        g_rng, s_rng, n_rng = root.spawn(3)
        units = mean + std * s_rng.standard_normal((cfg.population, len(names)))
        units[0] = mean  # the current mean is always evaluated
        units = np.clip(units, 0.0, 1.0)
        cands = [{k: float(_from_unit(k, u[i])) for i, k in enumerate(names)} for u in units]
        diffs = []
        for n in cfg.n_humans:
            count = max(1, cfg.groups_per_generation // len(cfg.n_humans))
            groups = draw_groups(cfg, int(n), count, g_rng)
            r = evaluate_candidates(cfg, cands, groups, int(n_rng.integers(2**31)))
            diffs.append(r[1:] - r[0][None])
        d = np.concatenate(diffs, axis=1)  # (population, groups)
        fitness = d.mean(axis=1) + cfg.loss_weight * np.minimum(d, 0.0).mean(axis=1)
        order = np.argsort(-fitness)
        elite = units[order[:n_elite]]
        history.append({"generation": gen, "best_fitness": float(fitness[order[0]]),
                        "mean_candidate_fitness": float(fitness[0]),
                        "mean_gain_over_naive": float(d[0].mean()),
                        "worst_group_vs_naive": float(d[0].min()),
                        "mean": {k: float(_from_unit(k, mean[i])) for i, k in enumerate(names)},
                        "seconds": round(time.perf_counter() - t0, 1)})
        if progress:
            h = history[-1]
            log(f"gen {gen}: best {h['best_fitness']:+.4f}, mean-candidate {h['mean_candidate_fitness']:+.4f} "
                f"(gain over naive {h['mean_gain_over_naive']:+.4f}, worst {h['worst_group_vs_naive']:+.4f}) "
                + " ".join(f"{k}={v:.3g}" for k, v in h["mean"].items()) + f" [{h['seconds']} s]")
        mean = elite.mean(axis=0)
        std = np.maximum(elite.std(axis=0), cfg.min_std)
    final = {k: float(_from_unit(k, mean[i])) for i, k in enumerate(names)}
    params = LeadParams(**{**asdict(LeadParams()), **cfg.fixed, **final}).validate()
    return LeadTrainResult(params, history, time.perf_counter() - t0)
