"""`RefitPolicy`: the close-the-loop search's tuning, as one object the caller may
pass (`fitting.close_loop`'s `policy=`), as optimistix's `ClassicalTrustRegion` holds
its cutoffs: each field defaulted, with one line saying the principle it states, and
checked where it enters.

Which candidate a round refits and which it passes over (`pass_over`, `alias_share`,
`explained_share`, `smooth_share`), and how long a second start may walk
(`small_start_steps`). What is a candidate's own (its probe, its secant steps, its
bounds, its starts, what it nests) is on the candidate (`fitting.loop._candidate`).
"""

from __future__ import annotations

import dataclasses
import math

from jslew import InvalidInput


@dataclasses.dataclass(frozen=True)
class RefitPolicy:
    """When a round refits a significant candidate, and how a refit's second start runs.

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
    search_limit: int = 30

    def __post_init__(self):
        for name in (
            "alias_share",
            "explained_share",
            "smooth_share",
            "material_excess",
            "material_floor",
        ):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and 0 <= value <= 1):
                raise InvalidInput(f"RefitPolicy: {name} = {value!r}: must be a share in [0, 1]")
        if not (isinstance(self.pass_over, (int, float)) and math.isfinite(self.pass_over)):
            raise InvalidInput(f"RefitPolicy: pass_over = {self.pass_over!r}: must be finite")
        if self.pass_over < 1:
            raise InvalidInput(
                f"RefitPolicy: pass_over = {self.pass_over!r}: must be >= 1 (a factor of the "
                "noise floor)"
            )
        for name in ("small_start_steps", "search_limit"):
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
