"""Participant profiles: a group of (simulated or synthetic) humans, as YAML in ``participants/``.

    python -c "from chronos_py.profiles import load_profile; print(load_profile('alderisio2017_group1'))"

A profile gives the group's size, interaction graph, coupling gain ``c`` and its normalization
(docs/model.md §1), the natural frequencies (fixed means from the literature, or a uniform draw per
simulation as in the paper's figures), the standard deviation of the per-step Gaussian jitter of
omega_i(k) (rad/s; the paper does not give it, so it is a documented parameter), the initial
phases, and optional per-human traits for synthetic humans (amplitudes of the two half-cycles,
reaction delay, motor noise). Every field is validated by pydantic; a bad file raises
:class:`ProfileError` whose message names the file, the field and the reason.

Units: frequencies rad/s, phases rad, times s, positions screen units (x in [-5, 5]).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Literal, Union

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from chronos_py import resources
from chronos_py.core import graphs, kuramoto
from chronos_py.core.kuramoto import GaussianFrequencies


class ProfileError(ValueError):
    """A participant profile that cannot be read or is invalid (message: file, field, reason)."""


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class GraphSpec(_Model):
    """Interaction graph of the humans (``A[i, j] = 1``: i sees j)."""

    kind: Literal["ring", "complete", "star", "path", "solo", "custom"] = "ring"
    directed: bool = False
    center: int = Field(0, ge=0, description="star centre (kind: star)")
    edges: list[tuple[int, int]] | None = Field(None, description="(i, j) pairs, kind: custom")


class CouplingSpec(_Model):
    """Coupling gain ``c`` and its normalization: none (c per edge), group_size (c / n_humans per
    edge, the avatar's edges included) or degree (c / in-degree of each node)."""

    c: float = Field(..., ge=0.0, allow_inf_nan=False, description="coupling gain (rad/s)")
    normalization: Literal["none", "group_size", "degree"] = "none"


class FixedFrequencies(_Model):
    """Mean natural frequencies per human (rad/s), e.g. from the literature."""

    kind: Literal["fixed"] = "fixed"
    means: list[Annotated[float, Field(allow_inf_nan=False)]] = Field(..., min_length=1)


class UniformFrequencies(_Model):
    """Mean natural frequencies drawn once per simulation, U[low, high] (rad/s)."""

    kind: Literal["uniform"] = "uniform"
    low: float = Field(..., allow_inf_nan=False)
    high: float = Field(..., allow_inf_nan=False)

    @model_validator(mode="after")
    def _ordered(self):
        if self.high < self.low:
            raise ValueError(f"high ({self.high}) must be >= low ({self.low})")
        return self


FrequencySpec = Annotated[Union[FixedFrequencies, UniformFrequencies], Field(discriminator="kind")]


class InitialPhases(_Model):
    """theta_i(0): ``constant`` (all at ``value``) or ``uniform`` in [low, high] (rad)."""

    kind: Literal["constant", "uniform"] = "constant"
    value: float = Field(math.pi / 2, allow_inf_nan=False)
    low: float = Field(math.pi / 4, allow_inf_nan=False)
    high: float = Field(3 * math.pi / 4, allow_inf_nan=False)


class HumanTraits(_Model):
    """What a synthetic human needs beyond its natural frequency (all optional with defaults)."""

    amplitude_pos: float = Field(3.0, gt=0.0, le=5.0, description="amplitude of the x > 0 half-cycle (screen units)")
    amplitude_neg: float = Field(3.0, gt=0.0, le=5.0, description="amplitude of the x < 0 half-cycle (screen units)")
    reaction_delay_s: float = Field(0.0, ge=0.0, le=2.0, description="visuomotor delay of what it perceives (s)")
    reaction_delay_jitter_s: float = Field(0.0, ge=0.0, le=1.0, description="std of the delay's jitter (s)")
    motor_noise_std: float = Field(0.0, ge=0.0, description="std of additive position noise (screen units)")


class Profile(_Model):
    """A group of humans. ``n_humans`` must match the fixed means and the ``humans`` list."""

    name: str = Field(..., min_length=1)
    description: str = ""
    source: str = ""
    n_humans: int = Field(..., ge=1, le=64)
    graph: GraphSpec = GraphSpec()
    coupling: CouplingSpec
    frequencies: FrequencySpec
    frequency_jitter_std: float = Field(
        0.3, ge=0.0, allow_inf_nan=False,
        description="std (rad/s) of the Gaussian omega_i(k) is drawn from at every step")
    initial_phases: InitialPhases = InitialPhases()
    default_human: HumanTraits = HumanTraits()
    humans: list[HumanTraits] | None = Field(None, description="per-human traits (length n_humans)")

    @model_validator(mode="after")
    def _consistent(self):
        if isinstance(self.frequencies, FixedFrequencies) and len(self.frequencies.means) != self.n_humans:
            raise ValueError(f"frequencies.means has {len(self.frequencies.means)} entries, "
                             f"n_humans is {self.n_humans}")
        if self.humans is not None and len(self.humans) != self.n_humans:
            raise ValueError(f"humans has {len(self.humans)} entries, n_humans is {self.n_humans}")
        graphs.make_graph(self.graph.kind, self.n_humans, self.graph.directed, edges=self.graph.edges,
                          center=self.graph.center)  # raises ValueError on a bad graph
        return self

    # ---- what simulations need -------------------------------------------------------------
    def adjacency(self) -> np.ndarray:
        """Adjacency of the humans, (n_humans, n_humans)."""
        g = self.graph
        return graphs.make_graph(g.kind, self.n_humans, g.directed, edges=g.edges, center=g.center)

    def coupling_matrix(self, avatar: bool = False, attach=None, mode: str = "bidirectional",
                        c: float | None = None) -> np.ndarray:
        """Per-edge gains K, (n, n) with n = n_humans (+ 1 with ``avatar``, appended last).

        With ``group_size`` normalization every edge, the avatar's included, carries c / n_humans.
        ``c`` overrides the profile's gain.
        """
        A = self.adjacency()
        if avatar:
            A = graphs.with_avatar(A, attach, mode)
        gain = self.coupling.c if c is None else float(c)
        return kuramoto.coupling_matrix(A, gain, self.coupling.normalization, group_size=self.n_humans)

    def per_edge_gain(self) -> float:
        """The gain on one edge for ``none`` / ``group_size`` normalization (rad/s)."""
        if self.coupling.normalization == "group_size":
            return self.coupling.c / self.n_humans
        if self.coupling.normalization == "none":
            return self.coupling.c
        raise ValueError("per-edge gain depends on the node's degree with 'degree' normalization")

    def mean_frequencies(self, rng: np.random.Generator, batch: int) -> np.ndarray:
        """Mean natural frequencies (batch, n_humans): the fixed means, or one uniform draw per row."""
        f = self.frequencies
        if isinstance(f, FixedFrequencies):
            return np.tile(np.asarray(f.means, float), (batch, 1))
        return kuramoto.uniform_frequencies(rng, batch, self.n_humans, f.low, f.high)

    def frequency_source(self, rng: np.random.Generator, batch: int,
                         jitter_std: float | None = None) -> GaussianFrequencies:
        """omega_i(k) ~ N(mean_i, std^2) every step, (batch, n_humans); ``jitter_std`` overrides."""
        std = self.frequency_jitter_std if jitter_std is None else float(jitter_std)
        return GaussianFrequencies(self.mean_frequencies(rng, batch), std, rng)

    def initial_theta(self, rng: np.random.Generator, batch: int, avatar: bool = False,
                      avatar_theta: float = math.pi / 2) -> np.ndarray:
        """theta(0), (batch, n_humans [+ 1]); the avatar (last) starts at ``avatar_theta``."""
        p = self.initial_phases
        if p.kind == "constant":
            th = np.full((batch, self.n_humans), p.value)
        else:
            th = rng.uniform(p.low, p.high, size=(batch, self.n_humans))
        if avatar:
            th = np.concatenate([th, np.full((batch, 1), avatar_theta)], axis=1)
        return th

    def human(self, i: int) -> HumanTraits:
        """Traits of human ``i`` (the per-human entry, else ``default_human``)."""
        if not 0 <= i < self.n_humans:
            raise IndexError(f"human {i} outside 0..{self.n_humans - 1}")
        return self.humans[i] if self.humans is not None else self.default_human


def _loc(loc: tuple) -> str:
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out or "(top level)"


def parse_profile(data: object, source: str = "<profile>") -> Profile:
    """Validate a mapping as a :class:`Profile`; errors name ``source``, the field and the reason."""
    if not isinstance(data, dict):
        raise ProfileError(f"{source}: expected a mapping of fields at the top level, got {type(data).__name__}")
    try:
        return Profile.model_validate(data)
    except ValidationError as exc:
        reasons = "; ".join(f"field '{_loc(e['loc'])}': {e['msg']}" for e in exc.errors())
        raise ProfileError(f"{source}: invalid participant profile: {reasons}") from None


def load_profile(name_or_path: str | Path) -> Profile:
    """Load a profile by bundled name (``alderisio2017_group1``, ``.yaml`` optional) or path."""
    p = Path(name_or_path)
    if not p.exists() and p.suffix not in (".yaml", ".yml"):
        p = p.with_name(p.name + ".yaml")
    try:
        path = resources.find("participants", p if p.exists() else p.name)
    except FileNotFoundError as exc:
        raise ProfileError(str(exc)) from None
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as exc:
        raise ProfileError(f"{path}: not valid YAML: {exc}") from None
    except OSError as exc:
        raise ProfileError(f"{path}: cannot read: {exc}") from None
    return parse_profile(data, str(path))


def list_profiles() -> list[str]:
    """Names of the bundled profiles."""
    return sorted(f.stem for f in resources.data_dir("participants").glob("*.yaml"))


LITERATURE_GROUPS: tuple[str, ...] = ("alderisio2017_group1", "alderisio2017_group2", "calabrese2022")
