"""`CandidateSpec`: how the loop tests and refits one candidate (a section 7 effect
or a section 7a departure). Below both the loop (`fitting.loop._loop`, the effects'
specs and the rounds) and the departures (`fitting.loop._departures`), which make
specs alike.
"""

from __future__ import annotations

import dataclasses

import jslew


@dataclasses.dataclass(frozen=True)
class CandidateSpec:
    """How the loop tests and refits one section 7 effect or section 7a departure
    (`fitting.loop._departures`).

    - `name`: the section 7 name, or the departure's (`EI`, `c_s_e_o1`, `delay`, ...).
    - `tested`: the parameters the score test differentiates.
    - `probe`: values at which the Jacobian is taken (0 where the null is regular).
    - `refit`: the parameters freed when the effect is refitted, with default starts.
    - `signed`: parameters that may take either sign (two-sided test).
    - `air_only`: acts in air only (needs an air trace).
    - `upper`: upper bounds (a bounded coordinate) of some refit parameters;
      `lower`: their lower bounds where not 0.
    - `restart`: starts for parameters already free (the baseline's) when this effect
      is refitted, where the current estimate is a poor start for it.
    - `secant`: tested parameters whose null is not smooth (a gap, a dead zone, a
      Coulomb torque at 0), each with the step $h$ of its one-sided secant: the score
      test's column for it is $(r(e + h) - r(e))/h$, two simulations, instead of the
      forward sensitivity (`_score_all` says why).
    - `effect`: the jslew effect that holds the parameters (default: the effect
      called `name`, if there is one; a departure of a model or record parameter has
      none).
    - `null`: the parameters' nulls where they are not 0 (a departure's preset value,
      a point mass's station).
    - `two_sided`: tested parameters whose test is two-sided although they are fitted
      in their default coordinate (a positive `EI` in a log coordinate that may depart
      either way).
    - `bounds`: parameters fitted in a bounded coordinate `(lower, upper)` (a station
      on the span), started inside it.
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

    def holder(self) -> str | None:
        """The jslew effect that holds this candidate's parameters, or `None`."""
        if self.effect is not None:
            return self.effect
        return self.name if self.name in jslew.EFFECTS else None

    def one_sided(self, name: str) -> bool:
        """Whether the test of parameter `name` is one-sided (its null on a bound)."""
        return name not in self.signed and name not in self.two_sided
