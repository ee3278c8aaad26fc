"""The random training groups of the model-predictive avatar's trainer, and their config.

:class:`LeadTrainConfig` and :func:`draw_groups` / :func:`simulate_on_groups` are what
``chronos_py.policy.plan_trainer`` validates the planner's settings on. The config also carries the
fields of the cross-entropy search of the lead law's parameters (``algorithm: cem_lead``), which
trained the retired ``ca_lead*`` policies; that search lives outside the package,
``research/cem_lead.py``.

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

from dataclasses import asdict, dataclass, field, fields

import numpy as np

from chronos_py.core import graphs
from chronos_py.core.fields import reject_unknown_fields
from chronos_py.core.lead import LeadParams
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
    """Every knob of the training groups and of the search (defaults: ``research/policies/ca_lead.yaml``)."""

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
