r"""A fitting problem: a model configuration, the experiments (measured traces), and
the free parameters with their transforms and owners.

**Weighting.** Each measured channel $c$ of experiment $k$, with $T_k$ samples in
the fitted window, counts by its own scale $s_{kc} = \mathrm{rms}(y_{kc} - \bar
y_{kc})$ (MODEL-SPEC section 9). The residuals are

$$r_{kci} = \frac{\hat y_{kc}(t_i) - y_{kc}(t_i)}{s_{kc}\sqrt{T_k N}},$$

$N$ the number of fitted channels over all fitted experiments, so that
$\sum r^2 = \operatorname{mean}_{k,c}\mathrm{nrmse}_{kc}^2 = E^2$: the weighted sum
of squares *is* the square of the section 9 error figure, and "error before / after"
of a fit is $\sqrt{\sum r^2}$ at the start and at the end.

**Owners.** A parameter is either shared by every experiment (`C_v`, the structure,
the motor, effects) or belongs to one atmosphere: `C1`, `C2`, `rho_a` and `mu_a`
belong to the air, and in vacuum they stay at the preset's 0 whatever the fit does.

**Record parameters** (MODEL-SPEC section 7a) belong to one record, not to the panel:
`delay@<record>`, the trigger delay $d$ in s (the record is the slew shifted by $d$:
$y_\mathrm{rec}(t) = y(t - d)$, the rest values before; null 0), and
`slew_deg@<record>`, the slew the panel made, degrees (null the logged one).
`<record>` is the experiment's `key` (`Problem.record_keys`). They act in that
record alone and are no `SlewModel` parameter: `fitting.optimisation._layout` applies them.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Mapping, Sequence

import numpy as np

import jslew
from jslew import InvalidInput
from jslew.internal import CLOCK_KEY, late_start, solve_options

from ._packed import Layout, build_layout
from ._transform import TRANSFORMS, Bounded, Transform, make_transform

#: Parameters that belong to the air (fixed at the vacuum preset's value in vacuum).
AIR_PARAMETERS: tuple[str, ...] = ("C1", "C2", "rho_a", "mu_a")

#: Parameters that are positive (or non-negative) by their physics: a log transform by
#: default.
POSITIVE_PARAMETERS: frozenset[str] = frozenset(
    {
        "l", "W", "EI", "rho", "h", "k_t", "k_b", "R_a", "I_m", "N_g", "C_v",
        "c_p", "c_s", "rho_a", "C1", "C2", "a",
        "1/k_g", "c_g", "b", "T_c", "e_0", "mu_a", "L_a",
        "c_s_e_o1", "c_s_e_o2", "c_s_e_o3", "m_p", "k_r",
    }
)  # fmt: skip

#: Starting values for parameters whose preset value is 0 (a log transform cannot start
#: there): about a tenth of the effect that would matter.
DEFAULT_INITIAL: dict[str, float] = {
    # N s/m^2: C2 v equals C1 v|v| at v = 0.04 m/s (the tip moves at ~1 m/s).
    "C2": 0.1,
    # N m s/rad motor side: C_v N_g^2 = 8.9 N m s/rad, 5 % of the back-EMF damping
    # k_t k_b N_g^2 / R_a = 190 N m s/rad.
    "C_v": 1e-5,
    "1/k_g": 1e-3,  # rad/(N m)
    "c_g": 1.0,  # N m s/rad
    "b": 1e-3,  # rad
    "T_c": 0.1,  # N m
    "e_0": 0.01,  # V
    "mu_a": 0.37,  # kg/m: the potential-flow theory value
    "L_a": 0.010,  # H: Table 1
}

OWNERS: tuple[str, ...] = ("shared", "air", "vacuum")

#: Parameters of one record (see the module docstring), with their units.
RECORD_PARAMETERS: dict[str, str] = {"delay": "s", "slew_deg": "degrees"}


def record_parameter(name: str) -> tuple[str, str] | None:
    """`(parameter, record key)` of a record parameter's name `<parameter>@<record>`
    (`"delay@air"` -> `("delay", "air")`), else `None`."""
    base, sep, key = name.partition("@")
    if sep and base in RECORD_PARAMETERS and key:
        return base, key
    return None


@dataclasses.dataclass(frozen=True, eq=False)
class Experiment:
    """One measured slew: a trace with its atmosphere, controller and slew.

    **Arguments:**

    - `trace`: the measured `jslew.Trace` (MODEL-SPEC section 8).
    - `atmosphere`, `controller`, `slew_deg`: override the trace's metadata; each must
      be known one way or the other.
    - `t_min`, `t_max`: the fitted window, s (default: every sample at `t >= 0`; the
      slew starts at `t = 0`, so earlier samples are never fitted). Without `t_min` the
      trace must start on the model's clock (`jslew.align_start`'s rule: within a couple
      of sample intervals of t = 0, or before it), unless `jslew.align_start` set its
      clock; else it is refused: a record on another clock was fitted against the
      model's settled tail.
    - `held_out`: simulate and score this experiment, but do not fit it (how
      `air_to_vacuum` predicts the vacuum).
    - `name`: a label for reports; default the trace's file or its atmosphere.
    """

    trace: jslew.Trace
    atmosphere: str | None = None
    controller: str | None = None
    slew_deg: float | None = None
    t_min: float | None = None
    t_max: float | None = None
    held_out: bool = False
    name: str | None = None

    def __post_init__(self):
        if not isinstance(self.trace, jslew.Trace):
            raise InvalidInput(f"Experiment.trace must be a jslew.Trace, got {type(self.trace)}")
        where = self.label
        atm = self.atmosphere if self.atmosphere is not None else self.trace.atmosphere
        ctrl = self.controller if self.controller is not None else self.trace.controller
        slew = self.slew_deg if self.slew_deg is not None else self.trace.slew_deg
        if atm not in jslew.ATMOSPHERES:
            raise InvalidInput(
                f"{where}: atmosphere {atm!r} unknown; the trace must say 'air' or 'vacuum' "
                "(metadata '# atmosphere:') or it must be given"
            )
        if ctrl not in jslew.CONTROLLERS:
            raise InvalidInput(
                f"{where}: controller {ctrl!r} unknown; the trace must name one of "
                f"{', '.join(jslew.CONTROLLERS)} (metadata '# controller:') or it must be given"
            )
        if slew is None or not math.isfinite(float(slew)):
            raise InvalidInput(
                f"{where}: slew_deg is {slew!r}; the trace must give it (metadata "
                "'# slew_deg:') or it must be given, finite"
            )
        object.__setattr__(self, "atmosphere", atm)
        object.__setattr__(self, "controller", ctrl)
        object.__setattr__(self, "slew_deg", float(slew))
        for key in ("t_min", "t_max"):
            value = getattr(self, key)
            if value is not None and not math.isfinite(float(value)):
                raise InvalidInput(f"{where}: {key} = {value!r} must be finite")
        t = np.asarray(self.trace.t, float)
        bad = [c for c, y in self.trace.channels.items() if not np.all(np.isfinite(y))]
        if not np.all(np.isfinite(t)) or bad:
            raise InvalidInput(f"{where}: NaN or inf in {', '.join(bad) or 't'}")
        late = (
            None
            if self.t_min is not None or CLOCK_KEY in self.trace.meta
            else late_start(self.trace)
        )
        if late is not None:
            raise InvalidInput(
                f"{where}: {late}: shift its clock (jslew.align_start(trace, t_zero='auto', "
                "'first' or SECONDS)), or give t_min where the clock is the model's (a record "
                "that begins after the slew)"
            )
        lo = 0.0 if self.t_min is None else max(0.0, float(self.t_min))
        hi = math.inf if self.t_max is None else float(self.t_max)
        keep = (t >= lo) & (t <= hi)
        if np.count_nonzero(keep) < 2:
            span = f"{t[0]:g}..{t[-1]:g} s"
            window = f"[{lo:g}, {hi:g}] s"
            raise InvalidInput(
                f"{where}: no overlapping time: {np.count_nonzero(keep)} sample(s) of the "
                f"trace (which spans {span}) fall in the fitted window {window}; the "
                "simulation starts at t = 0, so a trace must have samples at t >= 0"
            )

    @property
    def label(self) -> str:
        if self.name:
            return self.name
        if self.trace.source:
            return f"trace {self.trace.source!r}"
        atm = self.atmosphere or self.trace.atmosphere or "unknown atmosphere"
        return f"{atm} trace"

    @property
    def key(self) -> str:
        """The record's name in record parameters (`delay@<key>`): `name`, else the
        trace file's stem, else the atmosphere (with the controller when it is not
        output feedback), as the virtual lab names its traces."""
        if self.name:
            return self.name
        if self.trace.source:
            return os.path.splitext(os.path.basename(str(self.trace.source)))[0]
        if self.controller != "output_feedback":
            return f"{self.atmosphere}_{self.controller}"
        return str(self.atmosphere)

    @property
    def window(self) -> np.ndarray:
        """Boolean mask of the trace's fitted samples."""
        t = np.asarray(self.trace.t, float)
        lo = 0.0 if self.t_min is None else max(0.0, float(self.t_min))
        hi = math.inf if self.t_max is None else float(self.t_max)
        return (t >= lo) & (t <= hi)


@dataclasses.dataclass(frozen=True)
class FreeParameter:
    """A parameter to fit.

    **Arguments:**

    - `name`: a `jslew.parameter_names` name (`C1`, `C_v`, `EI`, `1/k_g`, ...).
    - `initial`: the starting value; default the preset's, or `DEFAULT_INITIAL` where
      the preset has 0.
    - `transform`: `"log"` (default for positive quantities), `"bounded"` (default
      when bounds are given), or `"identity"` (default for signed ones).
    - `lower`, `upper`: bounds of the `bounded` transform.
    - `belongs_to`: `"shared"`, `"air"` or `"vacuum"`; default `"air"` for `C1`, `C2`,
      `rho_a`, `mu_a` and `"shared"` for the rest.
    """

    name: str
    initial: float | None = None
    transform: str | None = None
    lower: float | None = None
    upper: float | None = None
    belongs_to: str | None = None

    def resolved_transform(self) -> Transform:
        kind = self.transform
        if kind is None:
            if self.lower is not None or self.upper is not None:
                kind = "bounded"
            elif self.name in POSITIVE_PARAMETERS:
                kind = "log"
            else:
                kind = "identity"
        if kind not in TRANSFORMS:
            raise InvalidInput(
                f"free parameter {self.name!r}: transform {kind!r} must be one of "
                f"{', '.join(TRANSFORMS)}"
            )
        try:
            return make_transform(kind, self.lower, self.upper)
        except ValueError as e:
            raise InvalidInput(f"free parameter {self.name!r}: {e}") from None

    def restarted(self, value: float) -> FreeParameter:
        """This parameter starting at `value`, an earlier fit's estimate, moved just
        inside its bounds where it reached one (`Transform.inside`)."""
        return dataclasses.replace(self, initial=self.resolved_transform().inside(value))

    def owner(self) -> str:
        owner = self.belongs_to
        if record_parameter(self.name) is not None:
            if owner not in (None, "record"):
                raise InvalidInput(
                    f"free parameter {self.name!r}: belongs_to = {owner!r}, but a record "
                    "parameter belongs to its record (the name after '@')"
                )
            return "record"
        if owner is None:
            owner = "air" if self.name in AIR_PARAMETERS else "shared"
        if owner not in OWNERS:
            raise InvalidInput(
                f"free parameter {self.name!r}: belongs_to = {owner!r} must be one of "
                f"{', '.join(OWNERS)}"
            )
        return owner


#: A fit's simulation settings where the caller gives none (`jslew.SolveOptions`).
DEFAULT_OPTIONS = jslew.SolveOptions(max_steps=16_384)


class Problem:
    """A model configuration, experiments, and the free parameters.

    **Arguments:**

    - `experiments`: `Experiment`s (or `jslew.Trace`s whose metadata say everything).
    - `free`: names or `FreeParameter`s.
    - `n_modes`, `drag`, `effects`: the preset `jslew.paper`'s configuration, the same for
      every experiment (its atmosphere and controller come from the experiment).
    - `fixed`: parameter values to set instead of the preset's; air parameters (`C1`,
      ...) are set in air experiments only.
    - `channels`: the channels fitted; default the first experiment's. Every experiment
      must have every fitted channel.
    - `options`: the simulations' solver settings, a `jslew.SolveOptions` (default:
      its defaults, `max_steps` 16 384). A trial point whose simulation needs more than
      `max_steps` steps (an absurd, stiff parameter set) fails fast and is rejected
      rather than stalling every start.
    - `rtol`, `atol`, `solver`, `max_ode_steps` (>= 16): shortcuts for the fields
      `rtol`, `atol`, `solver`, `max_steps` of `options`; one given both ways with two
      values is refused.

    The settings are kept as `options`, and as the attributes `rtol`, `atol`, `solver`
    and `max_ode_steps`.
    """

    def __init__(
        self,
        experiments: Sequence[Experiment | jslew.Trace],
        free: Sequence[str | FreeParameter],
        *,
        n_modes: int = 3,
        drag: str = "full",
        effects: Sequence[jslew.AbstractEffect] = (),
        fixed: Mapping[str, float] | None = None,
        channels: Sequence[str] | None = None,
        options: jslew.SolveOptions | None = None,
        rtol: float | None = None,
        atol: float | None = None,
        solver=None,
        max_ode_steps: int | None = None,
    ):
        experiments = tuple(e if isinstance(e, Experiment) else Experiment(e) for e in experiments)
        if not experiments:
            raise InvalidInput("a Problem needs at least one experiment")
        if not any(not e.held_out for e in experiments):
            raise InvalidInput("every experiment is held out: nothing to fit")
        self.experiments = experiments
        self.n_modes = int(n_modes)
        self.drag = drag
        self.effects = tuple(effects)
        self.fixed = dict(fixed or {})
        options = solve_options(
            "Problem",
            options,
            DEFAULT_OPTIONS,
            {"max_steps": "max_ode_steps"},
            rtol=rtol,
            atol=atol,
            solver=solver,
            max_steps=max_ode_steps,
        )
        for key, value in (("rtol", options.rtol), ("atol", options.atol)):
            if not (math.isfinite(float(value)) and float(value) > 0):
                raise InvalidInput(f"{key} = {value!r}: must be > 0")
        if int(options.max_steps) < 16:
            raise InvalidInput(f"max_ode_steps = {options.max_steps!r}: must be >= 16")
        bound, dt0 = options.divergence_bound, options.dt0
        if not (math.isfinite(float(bound)) and float(bound) > 0):
            raise InvalidInput(f"divergence_bound = {bound!r}: must be > 0")
        if dt0 is not None and not (math.isfinite(float(dt0)) and float(dt0) > 0):
            raise InvalidInput(f"dt0 = {dt0!r}: must be > 0")
        # Python numbers: the options are static in the compiled residuals.
        self.options = jslew.SolveOptions(
            rtol=float(options.rtol),
            atol=float(options.atol),
            solver=options.solver,
            max_steps=int(options.max_steps),
            divergence_bound=float(bound),
            dt0=None if dt0 is None else float(dt0),
        )
        self.rtol, self.atol = self.options.rtol, self.options.atol
        self.solver = self.options.solver
        self.max_ode_steps = self.options.max_steps

        self.models = tuple(self._base_model(e) for e in experiments)
        self.record_keys = _unique_keys([e.key for e in experiments])
        self.channels = self._channels(channels)
        self.free = self._free(free)
        self.names = tuple(p.name for p in self.free)
        self.transforms = tuple(p.resolved_transform() for p in self.free)
        self.owners = tuple(p.owner() for p in self.free)
        self.initial = np.array(
            [self._initial(p, t) for p, t in zip(self.free, self.transforms, strict=True)]
        )
        self._layout = None

    # -- construction -------------------------------------------------------------------

    def _base_model(self, e: Experiment) -> jslew.SlewModel:
        model = jslew.paper(
            e.atmosphere, e.controller, n_modes=self.n_modes, drag=self.drag, effects=self.effects
        )
        values = {}
        known = jslew.parameter_names(model)
        for name, value in self.fixed.items():
            if name not in known:
                raise InvalidInput(
                    f"fixed parameter {name!r} does not exist in this model; known: "
                    + ", ".join(known)
                )
            value = float(value)
            if not math.isfinite(value):
                raise InvalidInput(f"fixed parameter {name!r} = {value!r}: must be finite")
            if name in AIR_PARAMETERS and e.atmosphere != "air":
                continue
            values[name] = value
        return jslew.set_parameters(model, values) if values else model

    def _channels(self, channels) -> tuple[str, ...]:
        if channels is None:
            first = next(e for e in self.experiments if not e.held_out)
            channels = tuple(first.trace.channel_names)
            origin = f"the channels of {first.label}"
        else:
            channels = tuple(channels)
            origin = "the fitted channels"
            if not channels:
                raise InvalidInput("channels: need at least one channel")
        unknown = [c for c in channels if c not in jslew.CHANNELS]
        if unknown:
            raise InvalidInput(f"channels {unknown}: unknown; known: {', '.join(jslew.CHANNELS)}")
        if len(set(channels)) != len(channels):
            raise InvalidInput(f"channels {list(channels)}: each at most once")
        for e in self.experiments:
            missing = [c for c in channels if c not in e.trace.channels]
            if missing:
                raise InvalidInput(
                    f"{e.label} lacks channel(s) {', '.join(missing)} of {origin} "
                    f"({', '.join(channels)}); it has {', '.join(e.trace.channel_names)}. "
                    "Fit a set every trace has (channels=...)"
                )
            window = e.window
            for c in channels:
                y = np.asarray(e.trace.channels[c])[window]
                if np.ptp(y) == 0:
                    raise InvalidInput(
                        f"{e.label}: channel {c} is constant in the fitted window, so its "
                        "scale rms(y - mean y) is 0 and it cannot be weighted (section 9)"
                    )
        return channels

    def _free(self, free) -> tuple[FreeParameter, ...]:
        out = tuple(p if isinstance(p, FreeParameter) else FreeParameter(str(p)) for p in free)
        if not out:
            raise InvalidInput("free: need at least one free parameter")
        names = [p.name for p in out]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise InvalidInput(f"free parameter(s) {', '.join(dup)} given twice")
        for p in out:
            record = record_parameter(p.name)
            if record is not None:
                p.owner()
                if record[1] not in self.record_keys:
                    raise InvalidInput(
                        f"free parameter {p.name!r}: no record {record[1]!r}; the records "
                        f"are {', '.join(self.record_keys)}"
                    )
                # A held-out record's own parameter is allowed: a composite model holds
                # it pinned (a free one has a zero Jacobian column and stays put).
                continue
            for e, model in zip(self.experiments, self.models, strict=True):
                known = jslew.parameter_names(model)
                if p.name not in known:
                    raise InvalidInput(
                        f"free parameter {p.name!r} does not exist in the model of {e.label} "
                        f"({e.controller}); known: " + ", ".join(known)
                    )
            if p.name in self.fixed:
                raise InvalidInput(f"parameter {p.name!r} is both free and fixed")
            owner = p.owner()
            if owner != "shared" and not any(
                e.atmosphere == owner and not e.held_out for e in self.experiments
            ):
                raise InvalidInput(
                    f"free parameter {p.name!r} belongs to the {owner}, but no {owner} "
                    "experiment is fitted: the data cannot determine it"
                )
        return out

    def _initial(self, p: FreeParameter, transform: Transform) -> float:
        if p.initial is not None:
            value = float(p.initial)
            origin = "initial"
        elif record_parameter(p.name) is not None:
            value = self.preset_value(p.name)
            origin = "logged value"
        else:
            owner = p.owner()
            index = next(
                (i for i, e in enumerate(self.experiments) if owner in ("shared", e.atmosphere)),
                0,
            )
            value = float(jslew.get_parameter(self.models[index], p.name))
            origin = "preset value"
            if not transform.admits(value) and p.name in DEFAULT_INITIAL:
                value = DEFAULT_INITIAL[p.name]
                origin = "default initial value"
        if not transform.admits(value):
            raise InvalidInput(
                f"free parameter {p.name!r}: {origin} {value!r} {transform.rule()}; "
                "give an initial value"
            )
        return value

    # -- queries --------------------------------------------------------------------------

    def applies(self, k: int) -> np.ndarray:
        """Which free parameters act in experiment `k`, shape `(p,)`."""
        atm = self.experiments[k].atmosphere
        key = self.record_keys[k]
        return np.array(
            [
                o in ("shared", atm) or (o == "record" and record_parameter(n)[1] == key)
                for n, o in zip(self.names, self.owners, strict=True)
            ],
            dtype=bool,
        )

    @property
    def record_kinds(self) -> tuple[str | None, ...]:
        """Per free parameter, its record parameter's kind (`"delay"`, `"slew_deg"`), or
        `None` for a model parameter."""
        return tuple(r[0] if (r := record_parameter(n)) is not None else None for n in self.names)

    def preset_value(self, name: str) -> float:
        """Parameter `name`'s value where it is not fitted: a record parameter's null
        (delay 0, the logged slew), else the model's (an air parameter's from an air
        experiment)."""
        record = record_parameter(name)
        if record is not None:
            if record[1] not in self.record_keys:
                raise InvalidInput(f"{name!r}: no record {record[1]!r}")
            e = self.experiments[self.record_keys.index(record[1])]
            return 0.0 if record[0] == "delay" else float(e.slew_deg)
        atms = [e.atmosphere for e in self.experiments]
        model = self.models[atms.index("air")] if "air" in atms else self.models[0]
        return float(jslew.get_parameter(model, name))

    def model(
        self, k: int, values: Mapping[str, float] | None = None, *, check: bool = True
    ) -> jslew.SlewModel:
        """Experiment `k`'s model with the free parameters at `values` (default: their
        initial values), each where it applies; a record's own parameters (no
        `SlewModel` parameter) are left out. `check=False`: the construction rules are
        not re-run (`jslew.set_parameters`), for an estimate in a signed coordinate."""
        values = (
            dict(zip(self.names, self.initial, strict=True)) if values is None else dict(values)
        )
        own = {
            n: float(values[n])
            for n, a in zip(self.names, self.applies(k), strict=True)
            if a and record_parameter(n) is None
        }
        return jslew.set_parameters(self.models[k], own, check=check) if own else self.models[k]

    def coordinates(self, values: Mapping[str, float] | Sequence[float]) -> np.ndarray:
        """The fit coordinates $u$ of parameter values (a mapping or a sequence in
        `names` order); refuses values outside a transform's range."""
        if isinstance(values, Mapping):
            missing = [n for n in self.names if n not in values]
            if missing:
                raise InvalidInput(f"values lack free parameter(s) {', '.join(missing)}")
            values = [values[n] for n in self.names]
        values = list(values)
        if len(values) != len(self.names):
            raise InvalidInput(f"{len(values)} values for {len(self.names)} free parameters")
        out = []
        for name, t, v in zip(self.names, self.transforms, values, strict=True):
            if not t.admits(v):
                raise InvalidInput(f"free parameter {name!r} = {v!r}: {t.rule()}")
            out.append(t.coordinate(v))
        return np.array(out)

    def holding_out(self, atmosphere: str) -> Problem:
        """The same problem with the experiments in `atmosphere` held out: simulated and
        scored at every point but not fitted."""
        if atmosphere not in jslew.ATMOSPHERES:
            raise InvalidInput(f"atmosphere {atmosphere!r}: must be 'air' or 'vacuum'")
        experiments = [
            dataclasses.replace(e, held_out=e.held_out or e.atmosphere == atmosphere)
            for e in self.experiments
        ]
        return self.replace(experiments=experiments)

    def replace(self, **changes) -> Problem:
        """A copy with some constructor arguments changed."""
        kwargs = dict(
            experiments=self.experiments,
            free=self.free,
            n_modes=self.n_modes,
            drag=self.drag,
            effects=self.effects,
            fixed=self.fixed,
            channels=self.channels,
            options=self.options,
        )
        changes = dict(changes)
        if "options" not in changes:  # a shortcut changes that field of the options
            fields = {"rtol": "rtol", "atol": "atol", "solver": "solver"}
            fields["max_ode_steps"] = "max_steps"
            moved = {f: changes.pop(k) for k, f in fields.items() if k in changes}
            kwargs["options"] = dataclasses.replace(self.options, **moved)
        kwargs.update(changes)
        return Problem(**kwargs)

    def layout(self) -> Layout:
        """The problem packed for the compiled solver (`fitting.problem._packed`), made
        once."""
        if self._layout is None:
            self._layout = build_layout(self)
        return self._layout

    def describe(self) -> dict:
        """The configuration, JSON-ready."""
        return {
            "n_modes": self.n_modes,
            "drag": self.drag,
            "effects": [jslew.describe_effect(e) for e in self.effects],
            "fixed": dict(self.fixed),
            "channels": list(self.channels),
            "rtol": self.rtol,
            "atol": self.atol,
            "ode_solver": type(self.solver).__name__ if self.solver is not None else "Dopri8",
            "max_ode_steps": self.max_ode_steps,
            "free": [
                {
                    "name": n,
                    "transform": t.kind,
                    "coordinate": t.label(n),
                    "belongs_to": o,
                    "initial": float(v),
                    **(
                        {"lower": float(t.lower), "upper": float(t.upper)}
                        if isinstance(t, Bounded)
                        else {}
                    ),
                }
                for n, t, o, v in zip(
                    self.names, self.transforms, self.owners, self.initial, strict=True
                )
            ],
            "experiments": [
                {
                    "name": e.label,
                    "key": key,
                    "source": e.trace.source,
                    "atmosphere": e.atmosphere,
                    "controller": e.controller,
                    "slew_deg": e.slew_deg,
                    "samples": int(np.count_nonzero(e.window)),
                    "t_min": float(np.asarray(e.trace.t)[e.window][0]),
                    "t_max": float(np.asarray(e.trace.t)[e.window][-1]),
                    "held_out": bool(e.held_out),
                }
                for e, key in zip(self.experiments, self.record_keys, strict=True)
            ],
        }


def _unique_keys(keys: Sequence[str]) -> tuple[str, ...]:
    """`keys` with repeats told apart by their position (`air`, `air_2`, ...)."""
    out = []
    for i, k in enumerate(keys):
        out.append(k if keys.count(k) == 1 else f"{k}_{i + 1}")
    return tuple(out)
