r"""Calibration to modal data: fit uncertain parameters to measured closed-loop
frequencies and damping (the paper's Table 3) with the same machinery as trace fits
(transforms, optimistix from vmapped starts, forward-mode Jacobian, Gauss-Newton
covariance, identifiability warnings, profiles).

The model's modes are the complex eigenvalue pairs of its state matrix linearised at
rest (`jslew.state_matrix`), by frequency $|\lambda|/2\pi$, damping
$-100\,\mathrm{Re}\lambda/|\lambda|$ %. Air's quadratic drag $C_1 v|v|$ has no slope at
rest, so the linear model in air equals the vacuum one (plus any `C2`): the air rows
of Table 3 (identified by ERA from large, drag-damped motion) are not what this
linearisation predicts, and the calibrations here use the **vacuum** rows. An air
target is accepted, but it tests only the linear model.

Residuals are $(f - f_m)/(\sigma_f f_m)$ and $(\zeta - \zeta_m)/\sigma_\zeta$, divided
by $\sqrt n$; the defaults $\sigma_f = 2$ % (Table 3 gives two digits: 0.25 Hz is
$\pm 0.005$) and $\sigma_\zeta = 2$ points (ERA damping of short records) are
assumptions, and only their ratio matters: the covariance is scaled by the residual
variance.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

import jslew
from jslew import InvalidInput

from ..problem._problem import AIR_PARAMETERS, DEFAULT_INITIAL, FreeParameter
from ..problem._transform import Transform
from ._fit import fit_result, not_converged, run_fit
from ._optimise import FitError
from ._options import FitOptions, FitShortcuts, fit_options
from ._result import METHOD, FitResult, _clean, analyse

if TYPE_CHECKING:
    from typing_extensions import Unpack

#: The paper's Table 3 (`jslew.PAPER_TABLE3`) by row:
#: `(rows, controller, atmosphere) -> [(frequency Hz, damping %)]` by mode, up to the
#: first mode the row lacks (the experiment could not identify mode 3).
TABLE3: dict[tuple[str, str, str], list[tuple[float, float]]] = {
    (rows, controller, atmosphere): list(
        itertools.takewhile(
            lambda mode: mode is not None, jslew.PAPER_TABLE3[(atmosphere, controller)][rows]
        )
    )
    for controller in jslew.CONTROLLERS
    for rows in ("analysis", "experiment")
    for atmosphere in jslew.ATMOSPHERES
}

FAILED_RESIDUAL = 1e3


@dataclasses.dataclass(frozen=True)
class ModalTarget:
    """A measured closed-loop mode.

    - `controller`, `atmosphere`: the configuration it was measured in.
    - `mode`: 1-based index by frequency; `frequency_hz`; `damping_pct` (`None`: not
      measured).
    - `sigma_frequency`: relative uncertainty of the frequency; `sigma_damping`:
      uncertainty of the damping, percentage points.
    """

    controller: str
    atmosphere: str
    mode: int
    frequency_hz: float
    damping_pct: float | None = None
    sigma_frequency: float = 0.02
    sigma_damping: float = 2.0

    def __post_init__(self):
        if self.controller not in jslew.CONTROLLERS:
            raise InvalidInput(f"ModalTarget.controller = {self.controller!r}: unknown")
        if self.atmosphere not in jslew.ATMOSPHERES:
            raise InvalidInput(f"ModalTarget.atmosphere = {self.atmosphere!r}: unknown")
        if not (isinstance(self.mode, int) and self.mode >= 1):
            raise InvalidInput(f"ModalTarget.mode = {self.mode!r}: must be an integer >= 1")
        values = [self.frequency_hz, self.sigma_frequency, self.sigma_damping]
        if self.damping_pct is not None:
            values.append(self.damping_pct)
        if not all(math.isfinite(float(v)) for v in values):
            raise InvalidInput(f"ModalTarget {self}: values must be finite")
        if self.frequency_hz <= 0 or self.sigma_frequency <= 0 or self.sigma_damping <= 0:
            raise InvalidInput(f"ModalTarget {self}: frequency and uncertainties must be > 0")


def table3_targets(
    rows: str = "experiment", atmosphere: str = "vacuum", modes: Sequence[int] | None = None, **kw
) -> list[ModalTarget]:
    """Table 3's rows as `ModalTarget`s (both controllers)."""
    out = []
    for (r, ctrl, atm), values in TABLE3.items():
        if r != rows or atm != atmosphere:
            continue
        for i, (f, d) in enumerate(values):
            if modes is None or i + 1 in modes:
                out.append(ModalTarget(ctrl, atm, i + 1, f, d, **kw))
    if not out:
        raise InvalidInput(f"Table 3 has no {rows!r} rows in {atmosphere!r} for modes {modes}")
    return out


class ModalLayout(eqx.Module):
    """A modal problem for the compiled residuals."""

    models: tuple[jslew.SlewModel, ...]
    applies: tuple[Float[Array, " p"], ...]
    measured: tuple[Float[Array, "m 2"], ...]
    weights: tuple[Float[Array, "m 2"], ...]
    transforms: tuple[Transform, ...]
    modes: tuple[tuple[int, ...], ...] = eqx.field(static=True)
    names: tuple[str, ...] = eqx.field(static=True)


def _modes(model, count: int):
    a, _ = jslew.state_matrix(model)
    lam = jnp.linalg.eigvals(a)
    mag = jnp.abs(lam)
    pair = lam.imag > 1e-9 * jnp.maximum(1.0, mag)
    key = jnp.where(pair, mag, jnp.inf)
    idx = jnp.argsort(key)[:count]
    sel = lam[idx]
    ok = jnp.all(jnp.isfinite(key[idx]))
    freq = jnp.abs(sel) / (2 * jnp.pi)
    damp = -100 * sel.real / jnp.abs(sel)
    return freq, damp, ok


def modal_residuals(u, layout: ModalLayout):
    """Weighted residuals of the modal targets; aux: `status` per model (0 ok, 1 too
    few modes), `predicted` `(frequency, damping)` per target."""
    v = [t.value(u[j]) for j, t in enumerate(layout.transforms)]
    rs, status, predicted = [], [], []
    for model, applies, meas, w, modes in zip(
        layout.models, layout.applies, layout.measured, layout.weights, layout.modes, strict=True
    ):
        current = [jslew.get_parameter(model, n) for n in layout.names]
        own = {n: jnp.where(applies[j], v[j], current[j]) for j, n in enumerate(layout.names)}
        freq, damp, ok = _modes(jslew.set_parameters(model, own), max(modes))
        idx = jnp.asarray([m - 1 for m in modes])
        pred = jnp.stack([freq[idx], damp[idx]], axis=1)
        r = jnp.where(ok, (pred - meas) * w, FAILED_RESIDUAL * (w > 0))
        rs.append(r.ravel())
        status.append(jnp.where(ok, 0, 1))
        predicted.append(pred)
    return jnp.concatenate(rs), {
        "status": jnp.stack(status),
        "predicted": jnp.concatenate(predicted),
    }


def modal_scale(layout: ModalLayout):
    """The modal residuals are fitted as they are."""
    return jnp.ones(sum(w.size for w in layout.weights))


class ModalProblem:
    """Modal targets plus free parameters.

    **Arguments:**

    - `targets`: `ModalTarget`s.
    - `free`: names or `FreeParameter`s (as `Problem`).
    - `n_modes`, `effects`, `fixed`: the `jslew.paper` configuration (drag does not
      enter a linearisation at rest).
    """

    def __init__(
        self,
        targets: Sequence[ModalTarget],
        free: Sequence[str | FreeParameter],
        *,
        n_modes: int = 3,
        effects: Sequence[jslew.AbstractEffect] = (),
        fixed: Mapping[str, float] | None = None,
    ):
        self.targets = tuple(targets)
        if not self.targets:
            raise InvalidInput("ModalProblem: need at least one target")
        self.n_modes, self.effects, self.fixed = int(n_modes), tuple(effects), dict(fixed or {})
        keys = []
        for t in self.targets:
            if (t.controller, t.atmosphere) not in keys:
                keys.append((t.controller, t.atmosphere))
        self.keys = keys
        self.models = []
        for ctrl, atm in keys:
            m = jslew.paper(atm, ctrl, n_modes=self.n_modes, effects=self.effects)
            known = jslew.parameter_names(m)
            bad = [n for n in self.fixed if n not in known]
            if bad:
                raise InvalidInput(
                    f"fixed parameter(s) {bad} do not exist; known: {', '.join(known)}"
                )
            vals = {
                n: float(v)
                for n, v in self.fixed.items()
                if n not in AIR_PARAMETERS or atm == "air"
            }
            self.models.append(jslew.set_parameters(m, vals) if vals else m)
        self.free = tuple(
            p if isinstance(p, FreeParameter) else FreeParameter(str(p)) for p in free
        )
        if not self.free:
            raise InvalidInput("free: need at least one free parameter")
        known = jslew.parameter_names(self.models[0])
        for p in self.free:
            if p.name not in known:
                raise InvalidInput(
                    f"free parameter {p.name!r} does not exist in this model; known: "
                    + ", ".join(known)
                )
        names = [p.name for p in self.free]
        if len(set(names)) != len(names):
            raise InvalidInput(f"free parameters {names}: each at most once")
        self.names = tuple(names)
        self.transforms = tuple(p.resolved_transform() for p in self.free)
        self.owners = tuple(p.owner() for p in self.free)
        init = []
        for p, t in zip(self.free, self.transforms, strict=True):
            value = p.initial
            if value is None:
                value = float(jslew.get_parameter(self.models[0], p.name))
                if not t.admits(value):
                    value = DEFAULT_INITIAL.get(p.name, value)
            if not t.admits(value):
                raise InvalidInput(f"free parameter {p.name!r}: initial {value!r} {t.rule()}")
            init.append(float(value))
        self.initial = np.array(init)
        n = sum(1 + (t.damping_pct is not None) for t in self.targets)
        self.n_obs = n
        if n < len(self.names):
            raise InvalidInput(
                f"{n} modal figures cannot determine {len(self.names)} free parameters"
            )
        measured, weights, modes, applies = [], [], [], []
        for key in keys:
            ts = [t for t in self.targets if (t.controller, t.atmosphere) == key]
            measured.append(
                jnp.asarray([[t.frequency_hz, t.damping_pct or 0.0] for t in ts], float)
            )
            weights.append(
                jnp.asarray(
                    [
                        [
                            1 / (t.sigma_frequency * t.frequency_hz * math.sqrt(n)),
                            0.0 if t.damping_pct is None else 1 / (t.sigma_damping * math.sqrt(n)),
                        ]
                        for t in ts
                    ],
                    float,
                )
            )
            modes.append(tuple(t.mode for t in ts))
            applies.append(jnp.asarray([o in ("shared", key[1]) for o in self.owners]))
        self.layout = ModalLayout(
            models=tuple(self.models),
            applies=tuple(applies),
            measured=tuple(measured),
            weights=tuple(weights),
            transforms=self.transforms,
            modes=tuple(modes),
            names=self.names,
        )

    def coordinates(self, values) -> np.ndarray:
        if isinstance(values, Mapping):
            values = [values[n] for n in self.names]
        out = []
        for n, t, v in zip(self.names, self.transforms, values, strict=True):
            if not t.admits(v):
                raise InvalidInput(f"free parameter {n!r} = {v!r}: {t.rule()}")
            out.append(t.coordinate(v))
        return np.array(out)

    def predict(self, values: Mapping[str, float] | None = None) -> list[tuple[float, float]]:
        """`(frequency, damping)` per target at `values` (default: the base models,
        i.e. the literal preset plus `fixed`)."""
        out = []
        for key, model in zip(self.keys, self.models, strict=True):
            if values:
                model = jslew.set_parameters(
                    model,
                    {
                        n: values[n]
                        for n, o in zip(self.names, self.owners, strict=True)
                        if o in ("shared", key[1])
                    },
                )
            table = jslew.modal_table(model)
            for t in self.targets:
                if (t.controller, t.atmosphere) == key:
                    m = table.modes[t.mode - 1] if t.mode <= len(table.modes) else None
                    out.append((m.frequency_hz, m.damping_pct) if m else (math.nan, math.nan))
        # Back to target order.
        order = [
            i for key in self.keys for i, t in enumerate(self.targets)
            if (t.controller, t.atmosphere) == key
        ]  # fmt: skip
        result = [None] * len(self.targets)
        for pos, i in enumerate(order):
            result[i] = out[pos]
        return result


@dataclasses.dataclass(frozen=True, eq=False)
class ModalFit:
    """A modal calibration: the `FitResult` and, per target, measured / preset /
    fitted `(frequency, damping)`."""

    result: FitResult
    problem: ModalProblem
    preset: list[tuple[float, float]]
    fitted: list[tuple[float, float]]

    def rows(self) -> list[dict]:
        return [
            {
                "controller": t.controller,
                "atmosphere": t.atmosphere,
                "mode": t.mode,
                "measured": [t.frequency_hz, t.damping_pct],
                "preset": list(p),
                "fitted": list(f),
            }
            for t, p, f in zip(self.problem.targets, self.preset, self.fitted, strict=True)
        ]

    def table(self) -> str:
        lines = [
            f"{'controller':<16} {'mode':>4}  {'measured':>14}  {'preset':>14}  {'fitted':>14}",
        ]

        def fd(x):
            f, d = x
            return f"{f:6.3f} Hz {d:5.1f}%" if d is not None else f"{f:6.3f} Hz   -  "

        for row in self.rows():
            lines.append(
                f"{row['controller']:<16} {row['mode']:>4}  {fd(row['measured'])}  "
                f"{fd(row['preset'])}  {fd(row['fitted'])}"
            )
        return "\n".join(lines)

    def to_dict(self) -> dict:
        return _clean({"fit": self.result.to_dict(), "rows": self.rows()})


#: `fit_modal`'s options where the caller gives none: `fitting.fit`'s, with 200 steps.
DEFAULT_OPTIONS = FitOptions(max_steps=200)


def fit_modal(
    problem: ModalProblem,
    *,
    options: FitOptions | None = None,
    throw: bool = True,
    **shortcuts: Unpack[FitShortcuts],
) -> ModalFit:
    """Fit `problem`'s free parameters to its modal targets (`options`, its shortcuts
    and `throw` as `fitting.fit`; the default options take 200 steps, `DEFAULT_OPTIONS`)."""
    options = fit_options("fit_modal", options, DEFAULT_OPTIONS, **shortcuts)
    layout = problem.layout
    optimiser, solved = run_fit(problem, options, modal_residuals, modal_scale, layout)
    if not solved.ok and throw:
        raise FitError(f"modal fit did not converge from any start ({not_converged(solved)})")
    u = solved.u[solved.best]
    aux = solved.at(solved.best)
    r, jac = np.asarray(aux["score"]), np.asarray(aux["jac"])
    keep = np.asarray(jnp.concatenate([w.ravel() for w in layout.weights])) > 0
    stats = analyse(problem.names, problem.transforms, u, jac[keep], r[keep], problem.n_obs)
    warnings = stats.pop("warnings")
    values = stats["values"]
    method = dict(METHOD)
    method["params"] = (
        "least squares on (f - f_m)/(sigma_f f_m) and (zeta - zeta_m)/sigma_zeta of the "
        "closed-loop modes linearised at rest, optimistix from several starts"
    )
    method["error"] = "root-mean-square of the normalised modal residuals"
    result = fit_result(
        problem,
        solved,
        optimiser,
        options.max_steps,
        stats,
        warnings,
        n_obs=problem.n_obs,
        method=method,
        residuals=(modal_residuals, modal_scale, layout),
        score=(r, jac, np.ones(r.size)),
    )
    return ModalFit(
        result=result,
        problem=problem,
        preset=problem.predict(None),
        fitted=problem.predict(values),
    )


def calibrate_table3(
    free: Sequence[str | FreeParameter] = ("EI", "rho", "1/k_g"),
    *,
    rows: str = "experiment",
    atmosphere: str = "vacuum",
    modes: Sequence[int] | None = None,
    effects: Sequence[jslew.AbstractEffect] | None = None,
    **fit_kwargs,
) -> ModalFit:
    """Fit `free` to the paper's Table 3 `rows` (both controllers) in `atmosphere`.

    Default: the experiment's vacuum rows (modes 1 and 2; mode 3 was not identified)
    with the panel's `EI`, `rho` and a root compliance `1/k_g` (the `gear_compliance`
    effect, added when `1/k_g` or `c_g` is free and `effects` is not given).
    """
    names = [p.name if isinstance(p, FreeParameter) else p for p in free]
    if effects is None:
        effects = (jslew.GearCompliance(),) if {"1/k_g", "c_g"} & set(names) else ()
    targets = table3_targets(rows, atmosphere, modes)
    return fit_modal(ModalProblem(targets, free, effects=effects), **fit_kwargs)
