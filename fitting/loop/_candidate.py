"""The loop's candidates: how it tests and refits one section 7 effect, one section 7a
departure, or the model order. Below both the loop (`fitting.loop._loop`, the effects'
candidates and the rounds) and the departures (`fitting.loop._departures`), which make
candidates alike.

`CandidateSpec` declares what every candidate has (abstract declares); the final
classes fill what differs (`EffectCandidate`: a jslew effect switched on by its name;
`DepartureCandidate`: a model, record or calibration parameter, switched on by its
values; `ModelOrderCandidate`: one mode more, a structure and no parameter). What is
one candidate's own (its probe, its secant steps, its bounds, a small law's start,
the law it nests) is data on it, so that the loop has no branch on a name.
"""

from __future__ import annotations

import abc
import dataclasses
from collections.abc import Mapping


@dataclasses.dataclass(frozen=True)
class CandidateSpec(abc.ABC):
    """How the loop tests and refits one candidate.

    - `name`: the section 7 name, or the departure's (`EI`, `c_s_e_o1`, `delay`, ...).
    - `tested`: the parameters the score test differentiates.
    - `probe`: values at which the Jacobian is taken where the null is singular (a
      rigid mesh, $L_a = 0$); 0 where the null is regular. Once the candidate's own law
      is selected (itself, the law it nests or the one nesting it), the estimate is
      regular and the test is taken there (`probe_at`).
    - `refit`: the parameters freed when the candidate is refitted, with default starts.
    - `signed`: parameters that may take either sign (two-sided test).
    - `air_only`: acts in air only (needs an air trace).
    - `upper`: upper bounds (a bounded coordinate) of some refit parameters;
      `lower`: their lower bounds where not 0.
    - `restart`: starts for parameters already free (the baseline's) when this candidate
      is refitted, where the current estimate is a poor start for it.
    - `secant`: tested parameters whose null is not smooth (a gap, a dead zone, a
      Coulomb torque at 0), each with the step $h$ of its one-sided secant: the score
      test's column for it is $(r(e + h) - r(e))/h$, two simulations, instead of the
      forward sensitivity (`fitting.loop._loop._score_all` says why).
    - `effect`: the jslew effect that holds the parameters where it is not the one
      called `name` (`gauge_calibration` holds `c_s_e_o1`).
    - `null`: the parameters' nulls where they are not 0 (a departure's preset value,
      a point mass's station).
    - `two_sided`: tested parameters whose test is two-sided although they are fitted
      in their default coordinate (a positive `EI` in a log coordinate that may depart
      either way).
    - `bounds`: parameters fitted in a bounded coordinate `(lower, upper)` (a station
      on the span), started inside it.
    - `small`: a second start of the refit at a small law (a non-smooth null's, whose
      score's one-step estimate can overshoot into a basin where the baseline's drag
      imitates the law); empty: none.
    - `parent`: the candidate this one holds at a null of its own (backlash at b = 0 is
      gear compliance): it is refitted once the parent is selected and, kept, replaces
      it.
    - `carrier`: the candidate whose effect holds this one in the composite model (gear
      compliance is backlash's effect at b = 0): one effect carries both.
    """

    name: str
    tested: tuple[str, ...]
    probe: dict[str, float]
    refit: dict[str, float]
    signed: tuple[str, ...] = ()
    air_only: bool = False
    upper: dict[str, float] = dataclasses.field(default_factory=dict)
    lower: dict[str, float] = dataclasses.field(default_factory=dict)
    restart: dict[str, float] = dataclasses.field(default_factory=dict)
    secant: dict[str, float] = dataclasses.field(default_factory=dict)
    effect: str | None = None
    null: dict[str, float] = dataclasses.field(default_factory=dict)
    two_sided: tuple[str, ...] = ()
    bounds: dict[str, tuple[float, float]] = dataclasses.field(default_factory=dict)
    small: dict[str, float] = dataclasses.field(default_factory=dict)
    parent: str | None = None
    carrier: CandidateSpec | None = None

    # ---- what the final classes fill ----

    @abc.abstractmethod
    def holder(self) -> str | None:
        """The jslew effect that holds this candidate's parameters, or `None`."""

    @abc.abstractmethod
    def switched_on(
        self, starts_at: Mapping[str, float], parent_values: Mapping[str, float]
    ) -> dict[str, float]:
        """The values under this candidate's name in a refit's effects (`Composite.fit`):
        `starts_at` its new parameters' starts, `parent_values` its parent's estimate."""

    @abc.abstractmethod
    def structural(self) -> bool:
        """Whether adding this candidate changes the model's structure (a new compiled
        program), not a parameter of the composite."""

    # ---- shared ----

    def one_sided(self, name: str) -> bool:
        """Whether the test of parameter `name` is one-sided (its null on a bound)."""
        return name not in self.signed and name not in self.two_sided

    def family(self) -> set[str]:
        """This candidate's law and the laws nested with it (its parent, its carrier)."""
        own = {self.name, self.parent}
        if self.carrier is not None:
            own.add(self.carrier.name)
        return own - {None}

    def probe_at(self, selected) -> dict[str, float]:
        """Where the score is taken instead of the exact null: the probe's non-zero
        values, unless a law of this candidate's family is selected (`selected`): then
        at its estimate, which is regular."""
        if self.family() & set(selected):
            return {}
        return {n: v for n, v in self.probe.items() if v != 0}


@dataclasses.dataclass(frozen=True)
class EffectCandidate(CandidateSpec):
    """A jslew effect (MODEL-SPEC section 7, or a point mass or spring of section 7a),
    switched on by its name."""

    def holder(self) -> str | None:
        return self.effect if self.effect is not None else self.name

    def switched_on(self, starts_at, parent_values) -> dict[str, float]:
        return dict(parent_values)  # its own parameters are free: their starts are theirs

    def structural(self) -> bool:
        return False


@dataclasses.dataclass(frozen=True)
class DepartureCandidate(CandidateSpec):
    """A departure of a model, controller, calibration or record parameter (MODEL-SPEC
    section 7a), switched on by its values: they name the effect that holds them
    (`effect`), if any."""

    def holder(self) -> str | None:
        return self.effect

    def switched_on(self, starts_at, parent_values) -> dict[str, float]:
        return dict(starts_at)

    def structural(self) -> bool:
        return False


@dataclasses.dataclass(frozen=True)
class ModelOrderCandidate(CandidateSpec):
    """One mode more (`fitting.loop._departures.refit_model_order`): a structure, no
    parameter of the composite."""

    def holder(self) -> str | None:
        return None

    def switched_on(self, starts_at, parent_values) -> dict[str, float]:
        return {}

    def structural(self) -> bool:
        return True
