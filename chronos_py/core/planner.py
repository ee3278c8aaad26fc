"""A model-predictive avatar: it fits a delayed Kuramoto model of the humans it watches, simulates
that model forward under candidate leads, and leads the group by the one predicted best.

Why: how much an avatar should lead a group whose members react tau s late depends on
the group - on its frequencies, its coupling and its delay (group 1 of Alderisio 2017 wants
~1.2 rad at tau = 0.2 s; Calabrese 2022, strongly coupled, wants none). A fixed law fitted to a
training distribution (``chronos_py.core.lead``) gets the typical group right and the unusual
ones wrong. The humans' motion tells which group it is: every human's phase velocity is the sum of
its own frequency and the pulls of what it sees, late.

Model (per group b; the avatar knows the interaction graph and its own coupling, as its host does):

    dtheta_j/dt = omega_j + a * sum_{k in N(j)} sin(theta_k(t - L) - theta_j(t))
                          + c * sin(theta_a(t - L) - theta_j(t)) + noise_j,

fitted by least squares on the observed phases sampled every ``sample_s`` (rounded to whole
steps) over the last ``window_s``: per-human omega_j, shared human gain a and avatar gain c, for
every lag L on the sampling grid up to ``max_lag_s``, keeping the L with the smallest residual;
noise_j's std is the residual's (capped by ``max_diffusion`` if set). ``N(j)``: the humans j sees (``adjacency``). The avatar's own
dynamics are its host's: dtheta_a/dt = omega_a + sum_j k_j sin(theta_j - theta_a), k_j =
``self_coupling``.

Plan: every ``plan_every_s`` (the first after ``warmup_s``), the fitted model is simulated for
``horizon_s`` from the observed recent past under the naive avatar and under the lead law
``omega_a = omega_hat + gain * wrap(delta - x)`` for each delta in ``leads`` (x = arg q_a, the
avatar's phase relative to the observed humans; omega_hat the naive avatar's estimate), with
``n_samples`` noise draws shared by all candidates. The avatar switches to the candidate with the
largest predicted mean r_net when it beats the current one by ``margin``, and goes back to the
naive avatar whenever the current lead is no longer predicted to beat it. The planning work is
spread over the following control steps (``chunk_steps`` model steps or one lag per step), so a
40 Hz host never stalls; the choice is adopted when the plan is complete.

Groups of more than ``max_humans`` humans are not modelled: the avatar stays naive there.

Output of each step: ``omega_a = omega_hat + g * gain * wrap(delta - x)`` with g = 1 while a lead
is chosen and g = 0 (exactly the naive avatar) otherwise. Pure numpy, seeded; units rad, s, rad/s.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

import numpy as np

from .angles import wrap
from .avatars import OMEGA_BOUNDS, NaiveController, ca_observation
from .controller import Capability
from .fields import reject_unknown_fields
from .lead import gated_law_frequency

DEFAULT_LEADS = (0.0, 0.2, 0.4, 0.6, 0.8, 1.0, 1.2, 1.4, 1.6)


@dataclass(frozen=True)
class PlanParams:
    """Parameters of :class:`PlanningController` (all scalars)."""

    gain: float = 5.3            # 1/s: tracking gain of the lead law (the CEM-searched one)
    sample_s: float = 0.025      # s: sampling of the observed history (rounded to whole steps)
    window_s: float = 120.0      # s: identification window
    warmup_s: float = 30.0       # s: naive avatar before the first plan
    plan_every_s: float = 15.0   # s: a new plan starts this often
    horizon_s: float = 60.0      # s: simulated time per candidate
    leads: tuple = DEFAULT_LEADS  # rad: the candidate leads (besides the naive avatar)
    max_lag_s: float = 0.4       # s: the longest loop lag fitted
    n_samples: int = 4           # noise draws per candidate
    margin: float = 0.003        # predicted <r_net> a new choice must add to the current one
    ridge: float = 1e-3          # Tikhonov term of the least squares (per unit of the Gram matrix)
    chunk_steps: int = 25        # model steps (or one lag of the fit) per control step
    naive_pole_rate: float = 30.0  # 1/s: the naive avatar's frequency filter (docs/model.md §4)
    # rad^2/s: cap on the model's phase diffusion noise_std^2 * sample_s (None: no cap). On the
    # server the residual is mostly Algorithm 1's estimation error, not the humans' own jitter.
    max_diffusion: float | None = None
    instrument_lag_s: float = 0.0  # s: > 0 fits by instrumental variables this far back (estimated phases)
    shared_gain: bool = False      # the humans pull towards the avatar as towards any ball (a = c)
    # larger groups are not modelled (the avatar stays naive): the fit's cost grows as n^2 per
    # sample (a 7-person plan's chunk is already a large part of a 25 ms tick, docs/performance.md),
    # and the planner was validated on groups of 5 and 7
    max_humans: int = 8
    seed: int = 0

    def to_dict(self) -> dict:
        d = asdict(self)
        d["leads"] = [float(x) for x in self.leads]
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "PlanParams":
        reject_unknown_fields(cls, d, "plan_params")
        d = dict(d)
        if "leads" in d:
            d["leads"] = tuple(float(x) for x in d["leads"])
        return cls(**d).validate()

    def validate(self) -> "PlanParams":
        positive = ("gain", "sample_s", "window_s", "plan_every_s", "horizon_s", "max_lag_s",
                    "naive_pole_rate")
        for name in positive:
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                raise ValueError(f"plan_params.{name} must be a positive number, got {v!r}")
        for name in ("warmup_s", "margin", "ridge", "instrument_lag_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v >= 0):
                raise ValueError(f"plan_params.{name} must be a number >= 0, got {v!r}")
        if self.max_diffusion is not None and not (isinstance(self.max_diffusion, (int, float))
                                                   and np.isfinite(self.max_diffusion) and self.max_diffusion > 0):
            raise ValueError(f"plan_params.max_diffusion must be a positive number or null, got {self.max_diffusion!r}")
        for name in ("n_samples", "chunk_steps", "max_humans"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"plan_params.{name} must be >= 1, got {getattr(self, name)!r}")
        if len(self.leads) == 0 or not np.all(np.isfinite(np.asarray(self.leads, float))):
            raise ValueError(f"plan_params.leads must be a non-empty list of finite leads (rad), got {self.leads!r}")
        if self.horizon_s > self.window_s:
            raise ValueError("plan_params.horizon_s must not exceed window_s")
        return self


@dataclass
class FittedModel:
    """The identified model of B groups of n_h observed humans (see the module docstring)."""

    omega: np.ndarray         # (B, n_h) rad/s
    human_gain: np.ndarray    # (B,) rad/s: a
    avatar_gain: np.ndarray   # (B,) rad/s: c
    lag_steps: np.ndarray     # (B,) int: L in samples
    noise_std: np.ndarray     # (B, n_h) rad/s per sample
    sample_s: float

    @property
    def lag_s(self) -> np.ndarray:
        return self.lag_steps * self.sample_s


def _regressors(H: np.ndarray, now: slice, past: slice, adj: np.ndarray, nh: int):
    """The pooled model's two regressors (Nf, B, nh): sum_{k in N(j)} sin(theta_k(past) - theta_j(now))
    and sin(theta_a(past) - theta_j(now))."""
    S = np.sin(H[past][:, :, None, :] - H[now][:, :, :nh, None])  # (Nf, B, nh, n)
    return np.einsum("ibjk,bjk->ibj", S[..., :nh], adj), S[..., nh]


def fit_delayed_kuramoto(history: np.ndarray, adjacency: np.ndarray, sample_s: float,
                         max_lag: int, ridge: float = 1e-3, lags=None, instrument_lag: int = 0,
                         shared_gain: bool = False):
    """Fit of the model on ``history`` (N, B, n_h + 1) phases sampled every ``sample_s`` s (avatar
    last). ``adjacency``: (B, n_h, n_h) 0/1, row j = the humans j sees. ``lags``: the lags
    (samples) to try (default 0..max_lag).

    ``instrument_lag`` = 0: least squares. q > 0: instrumental variables, the regressors q samples
    earlier as instruments. Why: with estimated phases the error of theta_j(t) is in both the
    velocity (theta_j(t + h) - theta_j(t)) / h and the regressors at t, which biases least squares
    (the gains come out ~2x too large on the server); q samples earlier it is not (for q beyond the
    estimator's error correlation time).

    ``shared_gain``: a = c, one gain for every ball a human sees (the balls are anonymous: nobody
    knows which one is the avatar); the avatar's column then carries a ridge-only zero.

    A generator: it yields after each lag and returns the :class:`FittedModel` (StopIteration.value)."""
    H = np.asarray(history, float)
    N, B, n = H.shape
    nh = n - 1
    M = int(max_lag)
    q = int(instrument_lag)
    s0 = M + q  # first sample whose regressors and instruments exist
    if N < s0 + 3:
        raise ValueError(f"need at least {s0 + 3} samples to fit lags up to {M}, got {N}")
    adj = np.asarray(adjacency, float)
    v = wrap(H[s0 + 1:, :, :nh] - H[s0:-1, :, :nh]) / sample_s  # (Nf, B, nh)
    Nf = len(v)
    p = nh + 2
    idx = np.arange(nh)
    best_rss = np.full(B, np.inf)
    best_beta = np.zeros((B, p))
    best_lag = np.zeros(B, dtype=np.int64)
    best_res = np.zeros((B, nh))
    for m in (range(M + 1) if lags is None else lags):
        xs, xa = _regressors(H, slice(s0, N - 1), slice(s0 - m, N - 1 - m), adj, nh)
        if q:
            zs, za = _regressors(H, slice(s0 - q, N - 1 - q), slice(s0 - q - m, N - 1 - q - m), adj, nh)
        else:
            zs, za = xs, xa
        if shared_gain:  # one gain for every ball a human sees, the avatar's included
            xs, xa, zs, za = xs + xa, np.zeros_like(xa), zs + za, np.zeros_like(za)
        # normal equations Z'X beta = Z'v of the columns [indicator_j, shh, sa], pooled over j
        G = np.zeros((B, p, p))
        G[:, idx, idx] = Nf
        G[:, idx, nh] = xs.sum(axis=0)
        G[:, idx, nh + 1] = xa.sum(axis=0)
        G[:, nh, idx] = zs.sum(axis=0)
        G[:, nh + 1, idx] = za.sum(axis=0)
        G[:, nh, nh] = (zs * xs).sum(axis=(0, 2))
        G[:, nh, nh + 1] = (zs * xa).sum(axis=(0, 2))
        G[:, nh + 1, nh] = (za * xs).sum(axis=(0, 2))
        G[:, nh + 1, nh + 1] = (za * xa).sum(axis=(0, 2))
        rhs = np.concatenate([v.sum(axis=0), (zs * v).sum(axis=(0, 2))[:, None],
                              (za * v).sum(axis=(0, 2))[:, None]], axis=1)
        G += ridge * Nf * np.eye(p)
        beta = np.linalg.solve(G, rhs[..., None])[..., 0]
        pred = beta[None, :, :nh] + beta[None, :, nh, None] * xs + beta[None, :, nh + 1, None] * xa
        if shared_gain:
            beta[:, nh + 1] = beta[:, nh]  # xa is zero: the avatar's term is in xs
        res2 = ((v - pred) ** 2).mean(axis=0)  # (B, nh)
        rss = res2.sum(axis=1)
        better = rss < best_rss
        best_rss = np.where(better, rss, best_rss)
        best_beta[better] = beta[better]
        best_lag[better] = m
        best_res[better] = res2[better]
        yield
    return FittedModel(best_beta[:, :nh], best_beta[:, nh], best_beta[:, nh + 1], best_lag,
                       np.sqrt(best_res), float(sample_s))


def predict_r_net(model: FittedModel, recent: np.ndarray, adjacency: np.ndarray,
                  self_coupling: np.ndarray, omega_hat: np.ndarray, leads: np.ndarray, gain: float,
                  horizon_steps: int, n_samples: int, rng: np.random.Generator, pole_rate: float,
                  chunk_steps: int):
    """Mean predicted r_net (B, 1 + len(leads)) of the naive avatar (column 0) and the lead law
    with each lead, from ``recent`` (M + 1, B, n_h + 1) phases (the last = now). A generator that
    yields every ``chunk_steps`` model steps and returns the array."""
    M1, B, n = recent.shape
    nh = n - 1
    h = model.sample_s
    C = 1 + len(leads)
    S = int(n_samples)
    R = B * C * S
    group_of_row = np.repeat(np.arange(B), C * S)
    candidate_of_row = np.tile(np.repeat(np.arange(C), S), B)
    draw_of_row = np.tile(np.arange(S), B * C)
    # (R, nh, nh): every row is one (group, candidate, noise draw)
    A = np.asarray(adjacency, float)[group_of_row] * model.human_gain[group_of_row, None, None]
    avatar_gain = model.avatar_gain[group_of_row, None]
    omega = model.omega[group_of_row]
    noise_std = model.noise_std[group_of_row]
    lag = model.lag_steps[group_of_row]
    avatar_pull = np.asarray(self_coupling, float)[group_of_row]  # (R, nh)
    ring = recent[:, group_of_row].copy()  # (M1, R, n)
    pos = M1 - 1
    theta = ring[pos].copy()
    omega_hat_rows = np.asarray(omega_hat, float)[group_of_row].copy()
    naive_memory = max(0.0, 1.0 - pole_rate * h)
    lead = np.r_[0.0, np.asarray(leads, float)][candidate_of_row]
    tracking = candidate_of_row > 0
    rows = np.arange(R)
    acc = np.zeros(R)
    for k in range(int(horizon_steps)):
        seen = ring[(pos - lag) % M1, rows]  # (R, n)
        theta_h = theta[:, :nh]
        pull = np.einsum("rjk,rjk->rj", A, np.sin(seen[:, None, :nh] - theta_h[:, :, None]))
        pull += avatar_gain * np.sin(seen[:, nh:] - theta_h)
        z = rng.standard_normal((B, S, nh))[group_of_row, draw_of_row]
        x = np.angle(np.exp(1j * (theta[:, nh:] - theta_h)).mean(axis=1))
        omega_a = np.where(tracking, omega_hat_rows + gain * wrap(lead - x), omega_hat_rows)
        new = np.empty_like(theta)
        new[:, :nh] = wrap(theta_h + h * (omega + pull + noise_std * z))
        avatar_pulled = (avatar_pull * np.sin(theta_h - theta[:, nh:])).sum(axis=1)
        new[:, nh] = wrap(theta[:, nh] + h * (omega_a + avatar_pulled))
        vel = wrap(new[:, :nh] - theta_h).mean(axis=1) / h
        omega_hat_rows = naive_memory * omega_hat_rows + (1.0 - naive_memory) * vel
        theta = new
        pos = (pos + 1) % M1
        ring[pos] = theta
        acc += np.abs(np.exp(1j * theta[:, :nh]).mean(axis=1))
        if (k + 1) % chunk_steps == 0:
            yield
    return (acc / max(int(horizon_steps), 1)).reshape(B, C, S).mean(axis=2)


class PlanningController:
    """An :class:`~chronos_py.core.controller.AvatarController` (``reset(B)``, ``step(theta (B, n),
    observed, dt) -> omega_a (B,)``): :meth:`bind_coupling` tells it the coupling matrix (the graph
    and its own gains) before a run, it continues from a previous one and records its features
    ``last_xi`` (B, 5). Its rows are not independent (one random stream and one planning schedule
    for the batch), so it does not declare ``ROW_MASKS`` although ``step`` takes (B, n) masks.

    State after each step (all (B,)): ``omega_a`` (rad/s), ``lead`` (rad, NaN while naive),
    ``gate`` g (1 while leading, else 0), ``lag_s`` the fitted loop lag L (s), ``predicted_gain``
    the last plan's predicted <r_net> gain of the choice over the naive avatar, ``plans`` the
    number of plans completed. ``model``: the last :class:`FittedModel`.
    """

    capabilities = frozenset({Capability.COUPLING, Capability.CONTINUE, Capability.FEATURES})

    def __init__(self, params: PlanParams = PlanParams(), bounds: tuple[float, float] = OMEGA_BOUNDS,
                 initial_omega: float = 0.0, law=None, coupling: np.ndarray | None = None):
        self.params = params.validate()
        self.bounds = (float(bounds[0]), float(bounds[1]))
        self.initial_omega = float(initial_omega)
        # law: optional callable (B, 5) [x, 1 - |q_a|, omega_hat, delta, g] -> omega_a (B,), e.g. the
        # TorchScript module of a ca_plan_v1 file; None evaluates omega_hat + g * gain * wrap(delta - x)
        self.law = law
        self._K = None if coupling is None else np.asarray(coupling, float)
        self._start: dict | None = None
        self.omega_a = np.zeros(1)
        self.reset(1)

    def bind_coupling(self, K: np.ndarray) -> None:
        """The coupling matrix of the run, (n, n) or (B, n, n) with the avatar last: row j's
        nonzero entries among the humans are the humans j sees; the last row is the avatar's own
        gain to each human."""
        self._K = np.asarray(K, float)

    def reset(self, batch: int) -> None:
        B = int(batch)
        p = self.params
        self._naive = NaiveController(pole_rate=p.naive_pole_rate, initial_omega=self.initial_omega,
                                      bounds=self.bounds)
        self._naive.reset(B)
        self.omega_a = np.full(B, self.initial_omega)
        self.lead = np.full(B, np.nan)
        self.gate = np.zeros(B)
        self.choice = np.full(B, -1, dtype=np.int64)  # index into leads; -1 = naive
        self.lag_s = np.zeros(B)
        self.predicted_gain = np.zeros(B)
        self.plans = 0
        self.model: FittedModel | None = None
        self._hist: list[np.ndarray] = []
        self._k = 0
        self._every = None
        self._next_plan_s = p.warmup_s
        self._job = None
        self._rng = np.random.default_rng(p.seed)
        self.last_xi = None
        st = self._start
        if st is not None and st["choice"].shape == (B,):
            for k, v in st.items():
                setattr(self, k, v.copy() if isinstance(v, np.ndarray) else (list(v) if k == "_hist" else v))

    _STATE = ("lead", "gate", "choice", "lag_s", "predicted_gain", "plans", "model", "_k", "_every",
              "_h", "_cap", "_next_plan_s")

    def continue_from(self, other: "PlanningController") -> None:
        """Start (now and at every later ``reset`` of the same batch size) where ``other`` - e.g.
        the previous trial's avatar with the same people - left: its choice, its model, its
        observed history (so short trials need no new warm-up; the gap between the trials costs
        one velocity sample and max_lag_s of delayed regressors) and its planning schedule. A
        plan still in progress is dropped."""
        st = {k: getattr(other, k) for k in self._STATE}
        st = {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in st.items()}
        st["_hist"] = list(other._hist)
        self._start = st
        self.reset(len(self.choice))

    # ---- the plan, spread over control steps
    def _graph(self, B: int, nh: int) -> tuple[np.ndarray, np.ndarray]:
        if self._K is None:
            raise ValueError("PlanningController needs the coupling matrix: call bind_coupling(K) "
                             "(the simulator and the server do)")
        K = self._K if self._K.ndim == 3 else np.broadcast_to(self._K, (B,) + self._K.shape)
        if K.shape != (B, nh + 1, nh + 1):
            raise ValueError(f"coupling matrix {self._K.shape} does not fit {B} groups of {nh} humans + avatar")
        return (K[:, :nh, :nh] != 0).astype(float), K[:, nh, :nh]

    def _plan(self, omega_hat: np.ndarray, modelled: np.ndarray):
        p = self.params
        H = np.asarray(self._hist)
        B, nh = H.shape[1], H.shape[2] - 1
        adj, ks = self._graph(B, nh)
        max_lag = int(round(p.max_lag_s / self._h))
        model = yield from fit_delayed_kuramoto(H, adj, self._h, max_lag, p.ridge,
                                                instrument_lag=int(round(p.instrument_lag_s / self._h)),
                                                shared_gain=bool(p.shared_gain))
        if p.max_diffusion is not None:
            model.noise_std = np.minimum(model.noise_std, np.sqrt(p.max_diffusion / self._h))
        leads = np.asarray(p.leads, float)
        score = yield from predict_r_net(model, H[-(max_lag + 1):], adj, ks, omega_hat, leads,
                                         p.gain, int(round(p.horizon_s / self._h)), p.n_samples,
                                         self._rng, p.naive_pole_rate, p.chunk_steps)
        gain_vs_naive = score[:, 1:] - score[:, :1]  # (B, n_leads)
        rows = np.arange(B)
        best = np.argmax(gain_vs_naive, axis=1)
        cur = self.choice
        cur_gain = np.where(cur >= 0, gain_vs_naive[rows, np.maximum(cur, 0)], 0.0)
        choice = np.where(gain_vs_naive[rows, best] > cur_gain + p.margin, best, cur)
        chosen_gain = gain_vs_naive[rows, np.maximum(choice, 0)]
        choice = np.where(((choice >= 0) & (chosen_gain <= 0)) | ~modelled, -1, choice)
        self.choice = choice
        leading = choice >= 0
        self.lead = np.where(leading, leads[np.maximum(choice, 0)], np.nan)
        self.gate = leading.astype(float)
        self.predicted_gain = np.where(leading, chosen_gain, 0.0)  # a leading row kept its choice
        self.lag_s = model.lag_s
        self.model = model
        self.plans += 1

    def step(self, theta: np.ndarray, observed: np.ndarray, dt: float) -> np.ndarray:
        p = self.params
        theta = np.asarray(theta, float)
        others = theta[:, :-1]
        obs = np.broadcast_to(np.asarray(observed, dtype=bool)[..., : others.shape[1]], others.shape)
        omega_hat = self._naive.step(theta, obs, dt)
        if self._every is None:
            self._every = max(1, int(round(p.sample_s / dt)))
            self._h = self._every * dt
            self._cap = int(round(p.window_s / self._h)) + int(round(p.max_lag_s / self._h)) + 2
        if self._k % self._every == 0:
            if self._hist and self._hist[-1].shape != theta.shape:
                self._hist.clear()  # other people (continue_from a different trial): start anew
            self._hist.append(theta.copy())
            if len(self._hist) > self._cap:
                del self._hist[0]
        t = self._k * dt
        self._k += 1
        if (self._job is None and t >= self._next_plan_s and others.shape[1] <= p.max_humans
                and len(self._hist) > int(round((p.max_lag_s + p.instrument_lag_s) / self._h)) + 10):
            self._next_plan_s = t + p.plan_every_s
            # only groups whose every human the avatar observes are modelled; the others stay naive
            self._job = self._plan(omega_hat.copy(), obs.all(axis=1))
        if self._job is not None:
            try:
                next(self._job)
            except StopIteration:
                self._job = None
        xi = ca_observation(theta[:, -1], others, obs, self.omega_a)
        x = xi[:, 0].astype(float)
        delta = np.nan_to_num(self.lead)
        g = self.gate
        self.last_xi = np.stack([x, xi[:, 1].astype(float), omega_hat, delta, g], axis=1)  # (B, 5)
        if self.law is None:
            out = omega_hat + g * p.gain * wrap(delta - x)
        else:
            out = gated_law_frequency(self.law, self.last_xi.astype(np.float32), omega_hat)
        self.omega_a = np.clip(out, *self.bounds)
        return self.omega_a
