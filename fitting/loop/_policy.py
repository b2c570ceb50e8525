"""`RefitPolicy`: the close-the-loop search's tuning, as one object the caller may
pass (`fitting.close_loop`'s `policy=`), as optimistix's `ClassicalTrustRegion` holds
its cutoffs: each field defaulted, with one line saying the principle it states, and
checked where it enters.

Which candidate a round refits and which it passes over (`pass_over`, `alias_share`,
`explained_share`, `smooth_share`), how long a second start may walk
(`small_start_steps`), what matters (`material_excess`, `material_floor`), when the
residual's spectrum asks for one mode more (`peak_prominence`, `near_top`), which
candidate sets are aliases and when one replaces another (`alias_bic`, `exchange_bic`,
`joint_pairs`), the verdict's rules (`floor_factor`, `more_modes`, `line_alarm`) and
the search's safety limit (`search_limit`). What is a candidate's own (its probe, its
secant steps, its bounds, its starts, what it nests) is on the candidate
(`fitting.loop._candidate`).
"""

from __future__ import annotations

import dataclasses
import math

from jslew import InvalidInput


@dataclasses.dataclass(frozen=True)
class RefitPolicy:
    r"""When a round refits a significant candidate, and how a refit's second start runs.

    - `pass_over`: a kept refit within this factor of its residual's noise floor has
      left noise only: a candidate it could not alias is not refitted after it.
    - `alias_share`: ... unless the score predicts the candidate at least this share of
      that refit's drop of the sum of squares (a one-step prediction understates a
      non-smooth law's drop several fold: an alias must not be passed over).
    - `explained_share`: a kept refit that left at most this share of the round's sum of
      squares above the floor counts as at the floor for `pass_over`'s rule (what it
      left is a rounding of the model, not a departure another candidate could name).
    - `smooth_share`: a candidate smooth at its null (no secant) predicted under this
      share of the best kept refit's drop is passed over at any error (its one-step
      prediction is exact to first order: it would have to understate tenfold).
    - `small_start_steps`: a refit from a small law's start may take this many times the
      step limit (from a small law the baseline's imitation of it unwinds slowly).
    - `material_excess`, `material_floor`: practical significance. A significant refit
      names its candidate only where it removes at least `material_excess` of the sum
      of squares the current model leaves above the noise floor *and* at least
      `material_floor` of the floor's own sum of squares; below either it is
      "significant but negligible" (with thousands of samples a rounding of the model,
      a smoothed law's width, is significant; a finding must also matter: against what
      is left to explain, and against the noise: 2 % of the floor's sum of squares
      moves the error figure by 1 % of the floor, where a departure that counts as
      present moves it by 20 %).
    - `peak_prominence`: the residual spectrum's strongest line asks for one mode more
      only where it stands this many times above the spectrum's median level (a
      periodogram bin of noise is exponential: it exceeds 30 times its median,
      $30 \ln 2$ times its mean, with probability $2^{-30} \approx 10^{-9}$, so no
      record's bins raise a false line).
    - `near_top`: ... and lies at or above this fraction of the highest modelled mode's
      frequency (Rayleigh-Ritz frequencies bound the truth's from above: a truncated
      model's top mode sits above the panel's by what the missing modes' flexibility
      lowers it, so the panel's own line may lie below the model's top mode).
    - `alias_bic`: candidate sets whose BICs (on one effective sample size) differ by
      less than this explain the data about equally well, aliases (Kass & Raftery
      1995: a BIC difference under 10 is not "very strong" evidence).
    - `exchange_bic`: an alias swapped into the final joint fit replaces the pick it
      rivals where it lowers the BIC by at least this (Kass & Raftery's "positive"
      evidence, $2 \ln B \ge 2$; less either way is no evidence, and the pick stays).
    - `joint_pairs`: at most this many alias pairs are swapped together in the joint
      exchange (a bound on its cost: $2^4 - 5 = 11$ joint refits at most).
    - `floor_factor`: the verdict's "explained" allows the final error this many times
      the noise floor (the issue's right case: within 1.5x the true floor), and a
      channel whose residual rms exceeds its noise's by this factor carries structure
      (its signature).
    - `more_modes`: the verdict's model-order check simulates the final estimate with
      this many more modes (two: the next mode and what it leaves to the one after).
    - `line_alarm`: a bin of the residual's spectrum is a line above the noise
      spectrum (the verdict's signature) at this false-alarm level over the channel's
      bins (Bonferroni).
    - `search_limit`: a safety limit, not a rule: at most this many rounds that grow the
      selection where `close_loop`'s `max_rounds` is not given (a forward step adds a
      library candidate at most once; the library holds about 25), named in the report
      where reached.
    """

    pass_over: float = 1.1
    alias_share: float = 0.25
    explained_share: float = 0.01
    smooth_share: float = 0.1
    small_start_steps: int = 2
    material_excess: float = 0.02
    material_floor: float = 0.02
    peak_prominence: float = 30.0
    near_top: float = 0.8
    alias_bic: float = 10.0
    exchange_bic: float = 2.0
    joint_pairs: int = 4
    floor_factor: float = 1.5
    more_modes: int = 2
    line_alarm: float = 1e-3
    search_limit: int = 30

    def __post_init__(self):
        for name in (
            "alias_share",
            "explained_share",
            "smooth_share",
            "material_excess",
            "material_floor",
            "near_top",
            "line_alarm",
        ):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and 0 <= value <= 1):
                raise InvalidInput(f"RefitPolicy: {name} = {value!r}: must be a share in [0, 1]")
        for name in ("pass_over", "floor_factor", "peak_prominence"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value)):
                raise InvalidInput(f"RefitPolicy: {name} = {value!r}: must be finite")
            if value < 1:
                raise InvalidInput(
                    f"RefitPolicy: {name} = {value!r}: must be >= 1 (a factor of the noise)"
                )
        for name in ("alias_bic", "exchange_bic"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and 0 <= value < math.inf):
                raise InvalidInput(
                    f"RefitPolicy: {name} = {value!r}: must be a finite BIC difference >= 0"
                )
        for name in ("small_start_steps", "search_limit", "joint_pairs", "more_modes"):
            value = getattr(self, name)
            if not (isinstance(value, int) and not isinstance(value, bool) and value >= 1):
                raise InvalidInput(f"RefitPolicy: {name} = {value!r}: must be an integer >= 1")

    def negligible(self, before, after, floor: float) -> str | None:
        """Why the refit `after` of the model `before` (error figures, MODEL-SPEC
        section 9) is negligible against the noise floor `floor` (the same figure pure
        noise gives), or `None` where it matters (`material_excess`,
        `material_floor`)."""
        drop = before**2 - after**2
        excess = before**2 - floor**2
        of_excess = drop / excess if excess > 0 else 0.0
        of_floor = drop / floor**2 if floor > 0 else math.inf
        if of_excess >= self.material_excess and of_floor >= self.material_floor:
            return None
        return (
            f"significant but negligible: the refit removes {100 * of_excess:.2g} % of the "
            f"sum of squares above the noise floor {floor:.4g} (at least "
            f"{100 * self.material_excess:g} % matters) and {100 * of_floor:.2g} % of the "
            f"floor's own (at least {100 * self.material_floor:g} %): not a finding"
        )


#: The policy `close_loop` uses where the caller gives none.
DEFAULT_POLICY = RefitPolicy()
