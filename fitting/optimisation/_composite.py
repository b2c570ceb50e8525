r"""Fits inside one composite model: every candidate effect present, most of them
pinned at their nulls, so that one compilation serves many fits.

A fit's compiled program is specific to its model structure and free-parameter
count. The close-the-loop search fits the baseline, then refits each candidate
effect with its parameters free, then fits the air alone to predict the vacuum:
built as separate problems, each would compile its own forward-mode Jacobian
through diffrax (tens of seconds on two cores, the dominant cost). Here the model
holds every candidate effect once; a fit selects which parameters are free
(`fitting.optimisation._layout.Selection`: coordinate $j$ drives parameter `slot`$^{-1}(j)$, every
other parameter sits at a pinned value, by default its null). Each effect is exactly
the canonical model at its null (MODEL-SPEC section 7; `jslew` tests it to 1e-12), so
a fit in the composite is the fit of the smaller model, with the same estimate.

Slot counts are rounded up to a multiple of `slot_step`: the unused coordinates
drive nothing (zero Jacobian columns, which Levenberg-Marquardt's damping keeps at
their start) and are dropped from the result, so fits of 3-4, 5-8, ... free
parameters share one program each.

The result is reported against the *view* problem (the baseline plus the effects
actually switched on, with these free parameters), so it reads exactly as
`fitting.fit` of that problem would.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import jax.numpy as jnp
import numpy as np

import jslew
from jslew import InvalidInput

from ..problem._problem import FreeParameter, Problem
from ._fit import build_result, run_fit
from ._layout import Selection, row_scale, score_residuals
from ._optimise import Solved
from ._options import FitOptions, FitShortcuts, fit_options
from ._result import FitResult

if TYPE_CHECKING:
    from typing_extensions import Unpack

#: `Composite.fit`'s options where the caller gives none: `fitting.fit`'s, from two
#: starts.
DEFAULT_OPTIONS = FitOptions(starts=2)


class Composite:
    """A `Problem` whose model holds every candidate effect, for fits that free a
    subset of its parameters.

    **Arguments:**

    - `base`: the problem without effects (experiments, configuration, tolerances).
    - `effects`: the candidate effects, one per role at most (their values do not
      matter: every parameter is set by the selection at each fit).
    - `parameters`: every parameter a fit may free, with its transform (fixed per
      name: the transform kind is part of the compiled program; bounds are not).
    - `nulls`: each effect parameter's null value (default: the value in `effects`).
    - `slot_step`: slot counts are rounded up to a multiple of this.
    """

    def __init__(
        self,
        base: Problem,
        effects: Sequence[jslew.AbstractEffect],
        parameters: Sequence[FreeParameter],
        *,
        nulls: Mapping[str, float] | None = None,
        slot_step: int = 4,
    ):
        if slot_step < 1:
            raise InvalidInput(f"slot_step = {slot_step!r}: must be >= 1")
        self.base = base
        self.slot_step = int(slot_step)
        self.problem = base.replace(free=tuple(parameters), effects=tuple(effects))
        self.names = self.problem.names
        self.kinds = {n: type(t) for n, t in zip(self.names, self.problem.transforms, strict=True)}
        # Values where not free: the preset's (air parameters from an air model), the
        # records' logged values and the effects' nulls.
        self.defaults = {n: self.problem.preset_value(n) for n in self.names}
        self.defaults.update({n: float(v) for n, v in (nulls or {}).items()})
        self._layouts: dict = {}

    def layout(self, hold_out: str | None = None):
        """The composite problem packed (cached), with `hold_out`'s experiments held
        out (the same structure: the same compiled program)."""
        if hold_out not in self._layouts:
            prob = self.problem if hold_out is None else self.problem.holding_out(hold_out)
            self._layouts[hold_out] = prob.layout()
        return self._layouts[hold_out]

    def view(
        self,
        free: Sequence[FreeParameter],
        effects: Mapping[str, Mapping[str, float]],
        hold_out: str | None = None,
    ) -> Problem:
        """The problem this fit stands for: the base with `effects` (name ->
        parameter values) and `free` free. A name that is no section 7 effect is a
        departure (MODEL-SPEC section 7a): its parameters are those of an effect that
        holds them (`gauge_calibration` holds `c_s_e_o1`), switched on with them, or
        the model's own (`EI`, `k_1`) or a record's (`delay@air`), which need none."""
        view = self.base.replace(free=tuple(free), effects=_effects(effects))
        return view if hold_out is None else view.holding_out(hold_out)

    def fit(
        self,
        free: Sequence[FreeParameter],
        effects: Mapping[str, Mapping[str, float]] | None = None,
        *,
        hold_out: str | None = None,
        options: FitOptions | None = None,
        throw: bool = True,
        **shortcuts: Unpack[FitShortcuts],
    ) -> FitResult:
        """Fit `free` with `effects` switched on at the given values (the rest of the
        composite at its nulls), as `fitting.fit` would fit the view problem.

        **Arguments:**

        - `free`: the free parameters (names of the composite, with its transform
          kinds; bounds and initial values are this fit's).
        - `effects`: section 7 name -> parameter values of the effects switched on
          (values of free parameters are only the view's defaults; the others are
          pinned there).
        - `hold_out`: an atmosphere whose experiments are simulated but not fitted.
        - `options`, its shortcuts (`solver`, `starts`, ...) and `throw`: as
          `fitting.fit`; the default options start twice (`DEFAULT_OPTIONS`).
        """
        options = fit_options("Composite.fit", options, DEFAULT_OPTIONS, **shortcuts)
        effects = dict(effects or {})
        view = self.view(free, effects, hold_out)
        names = view.names
        index = {n: j for j, n in enumerate(self.names)}
        unknown = [n for n in names if n not in index]
        if unknown:
            raise InvalidInput(
                f"free parameter(s) {', '.join(unknown)} are not in the composite model "
                f"({', '.join(self.names)})"
            )
        for n, t in zip(names, view.transforms, strict=True):
            if type(t) is not self.kinds[n]:
                raise InvalidInput(
                    f"free parameter {n!r}: transform {t.kind!r}, but the composite model "
                    f"fits it as {self.kinds[n].kind!r} (the transform's class is part of the "
                    "compiled program)"
                )
        pinned = dict(self.defaults)
        for values in effects.values():
            for n, v in dict(values).items():
                if n in index:
                    pinned[n] = float(v)
        k = len(names)
        slots = self.slot_step * math.ceil(k / self.slot_step)
        slot = np.zeros(len(self.names), int)
        mask = np.zeros(len(self.names), bool)
        for i, n in enumerate(names):
            slot[index[n]], mask[index[n]] = i, True
        layout = self.layout(hold_out)
        transforms = list(layout.transforms)
        for n, t in zip(names, view.transforms, strict=True):
            transforms[index[n]] = t  # this fit's bounds (traced): no new program
        layout = dataclasses.replace(
            layout,
            transforms=tuple(transforms),
            selection=Selection(
                slot=jnp.asarray(slot),
                free=jnp.asarray(mask),
                pinned=jnp.asarray([pinned[n] for n in self.names], float),
            ),
        )
        optimiser, solved = run_fit(view, options, score_residuals, row_scale, layout, slots)
        return build_result(
            view, layout, optimiser, _first(solved, k), options.max_steps, throw=throw, slots=slots
        )


def _effects(effects: Mapping[str, Mapping[str, float]]) -> tuple[jslew.AbstractEffect, ...]:
    """The jslew effects that `effects` (section 7 or 7a name -> parameter values)
    switch on: each named effect, and for a departure the effect whose parameters its
    values name (several departures in one effect merge into it)."""
    merged: dict[str, dict[str, float]] = {}
    for name, values in effects.items():
        values = dict(values)
        if name in jslew.EFFECTS:
            merged.setdefault(name, {}).update(values)
            continue
        for effect, cls in jslew.EFFECTS.items():
            if values and set(values) <= set(cls.parameters):
                merged.setdefault(effect, {}).update(values)
                break
    return tuple(jslew.make_effect(n, **v) for n, v in merged.items())


def _first(solved: Solved, k: int) -> Solved:
    """`solved` restricted to its first `k` coordinates (the rest drove nothing)."""
    aux = dict(solved.aux)
    aux["jac"] = np.asarray(aux["jac"])[..., :k]
    return dataclasses.replace(solved, u0s=solved.u0s[:, :k], u=solved.u[:, :k], aux=aux)
