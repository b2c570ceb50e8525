"""The sweep configuration: a TOML file (or a dict of the same shape), checked key
by key so that every error names the key it is about.

```toml
[model]                      # the preset `jslew.paper(...)`
atmosphere = "vacuum"        # air | vacuum
controller = "output_feedback"
n_modes = 3
drag = "full"                # full | reduced
[model.effects.gear_compliance]   # an effect, its parameters by section-7 name
"1/k_g" = 1e-4

[simulation]
t_end = 20.0                 # s
rate = 50.0                  # Hz: the grid the summaries are computed on
slew_deg = 30.0
rtol = 1e-8
atol = 1e-10
max_steps = 100000
divergence_bound = 1e6
solver = "Dopri8"            # any diffrax explicit solver by class name
batching = "auto"            # auto (lockstep; vmap with sensitivities) | vmap | lockstep

[sampling]
n_samples = 4096
method = "sobol"             # random | latin_hypercube | sobol
seed = 0

[parameters]                 # swept: any name of jslew.parameter_names, or slew_deg
C1 = { dist = "uniform", low = 2.0, high = 3.5 }
C_v = { dist = "loguniform", low = 1e-5, high = 1e-3 }
k_p = { dist = "normal", mean = -43.48, std = 2.0 }
k_1 = { dist = "truncated_normal", mean = 6.5, std = 1.0, low = 5.0, high = 8.0 }
C2 = { dist = "normal", mean = 0.1, std = 0.1, truncate = true }   # within C2 >= 0

[fixed]                      # set once for every sample
k_3 = 0.0

[output]
sensitivities = false        # gradients of the summaries w.r.t. the swept parameters
trace_channels = []          # e.g. ["e_o1", "e_p"]: decimated traces kept
trace_every = 10             # keep every 10th sample of the summary grid

[run]                        # how, not what: changing these keeps results
memory_mb = 512              # per-chunk working-memory budget
chunk_size = 0               # 0: from memory_mb
sharding = "auto"            # auto | shard_map | jit | none
eig = "auto"                 # auto | native | host (first-mode damping)
retries = 2                  # Dask task retries
plots = true
```
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import math
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import diffrax

from .._exceptions import InvalidInput
from ..solve._options import SolveOptions
from ._distributions import (
    DISTRIBUTIONS,
    METHODS,
    AbstractDistribution,
    Truncated,
)

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - the `tomli` dependency is declared for 3.10 only
    import tomli as tomllib

SHARDINGS = ("auto", "shard_map", "jit", "none")
BATCHINGS = ("auto", "vmap", "lockstep")
EIGS = ("auto", "native", "host")
SOLVERS = ("Dopri8", "Dopri5", "Tsit5", "Bosh3", "Ralston", "Heun")  # adaptive

# Sections whose values change the results (the fingerprint of a sweep); `run`
# only says how to compute them.
_RESULT_SECTIONS = ("model", "simulation", "sampling", "parameters", "fixed", "output")


class _Missing:
    pass


_REQUIRED = _Missing()


def _fail(source: str, key: str, msg: str):
    raise InvalidInput(f"{source}: key '{key}': {msg}")


def _number(source, key, value, *, integer=False):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        kind = "an integer" if integer else "a number"
        _fail(source, key, f"= {value!r}: must be {kind}")
    if integer and not isinstance(value, int):
        _fail(source, key, f"= {value!r}: must be an integer")
    if not math.isfinite(value):
        _fail(source, key, f"= {value!r}: must be finite")
    return value


def _positive(source, key, value, *, integer=False):
    value = _number(source, key, value, integer=integer)
    if value <= 0:
        _fail(source, key, f"= {value!r}: must be > 0")
    return value


def _non_negative_int(source, key, value):
    value = _number(source, key, value, integer=True)
    if value < 0:
        _fail(source, key, f"= {value!r}: must be >= 0")
    return value


def _choice(choices):
    def check(source, key, value):
        if value not in choices:
            _fail(source, key, f"= {value!r}: must be one of {', '.join(choices)}")
        return value

    return check


def _bool(source, key, value):
    if not isinstance(value, bool):
        _fail(source, key, f"= {value!r}: must be true or false")
    return value


def _str_list(source, key, value):
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        _fail(source, key, f"= {value!r}: must be a list of strings")
    return tuple(value)


# section -> key -> (field, checker, default)
_SCHEMA: dict[str, dict[str, tuple[str, Any, Any]]] = {
    "model": {
        "atmosphere": ("atmosphere", _choice(("air", "vacuum")), "vacuum"),
        "controller": (
            "controller",
            _choice(("output_feedback", "torque_shaping")),
            "output_feedback",
        ),
        "n_modes": (
            "n_modes",
            lambda s, k, v: _positive(s, k, v, integer=True),
            3,
        ),
        "drag": ("drag", _choice(("full", "reduced")), "full"),
    },
    "simulation": {
        "t_end": ("t_end", _positive, 20.0),
        "rate": ("rate", _positive, 50.0),
        "slew_deg": ("slew_deg", _number, 30.0),
        "rtol": ("rtol", _positive, 1e-8),
        "atol": ("atol", _positive, 1e-10),
        "max_steps": (
            "max_steps",
            lambda s, k, v: _positive(s, k, v, integer=True),
            100_000,
        ),
        "divergence_bound": ("divergence_bound", _positive, 1e6),
        "solver": ("solver", _choice(SOLVERS), "Dopri8"),
        "batching": ("batching", _choice(BATCHINGS), "auto"),
    },
    "sampling": {
        "n_samples": (
            "n_samples",
            lambda s, k, v: _positive(s, k, v, integer=True),
            _REQUIRED,
        ),
        "method": ("method", _choice(METHODS), "sobol"),
        "seed": ("seed", _non_negative_int, 0),
    },
    "output": {
        "sensitivities": ("sensitivities", _bool, False),
        "trace_channels": ("trace_channels", _str_list, ()),
        "trace_every": (
            "trace_every",
            lambda s, k, v: _positive(s, k, v, integer=True),
            10,
        ),
    },
    "run": {
        "memory_mb": ("memory_mb", _positive, 512.0),
        "chunk_size": ("chunk_size", _non_negative_int, 0),
        "sharding": ("sharding", _choice(SHARDINGS), "auto"),
        "eig": ("eig", _choice(EIGS), "auto"),
        "retries": ("retries", _non_negative_int, 2),
        "plots": ("plots", _bool, True),
    },
}

_DIST_KEYS = {
    "uniform": ("low", "high"),
    "loguniform": ("low", "high"),
    "normal": ("mean", "std"),
    "truncated_normal": ("mean", "std", "low", "high"),
}


@dataclasses.dataclass(frozen=True)
class SweepConfig:
    """A Monte Carlo sweep: the model, the simulation, the sampled parameters and
    how to run it. Build it with `SweepConfig.from_toml(path)` or
    `SweepConfig.from_dict(d)` (the TOML's shape, see `jslew.sweeps._config`); the
    fields are the TOML keys.

    **Fields (by TOML section):**

    - `[model]` `atmosphere`, `controller`, `n_modes`, `drag`: the preset
      `jslew.paper`; `effects`: effect name -> {section-7 parameter: value}.
    - `[simulation]` `t_end` (s), `rate` (Hz, the summary grid), `slew_deg`,
      `rtol`, `atol`, `max_steps`, `divergence_bound`, `solver`, `batching`
      (`lockstep`: a chunk is one system, `jslew.simulate_batch`, its members
      sharing steps under a max-norm error control so that each meets its
      tolerance; `vmap`: each sample its own adaptive steps, and the only one with
      sensitivities; `auto`: `lockstep`, or `vmap` with sensitivities. See
      `resolved_batching`).
    - `[sampling]` `n_samples`, `method` (`random | latin_hypercube | sobol`),
      `seed`.
    - `[parameters]`: name -> distribution (`uniform`, `loguniform`, `normal`,
      `truncated_normal`); names are `jslew.parameter_names(model)` or `slew_deg`.
      A support that leaves the parameter's physical range is refused, unless the
      distribution says `truncate = true` (then it is conditioned on the range).
    - `[fixed]`: name -> value set for every sample.
    - `[output]` `sensitivities`, `trace_channels`, `trace_every`.
    - `[run]` `memory_mb`, `chunk_size` (0: from `memory_mb`), `sharding`,
      `eig`, `retries`, `plots`.
    - `source`: where the config came from (named in error messages).

    `options` (a `jslew.SolveOptions`, construction only) gives `rtol`, `atol`,
    `max_steps`, `divergence_bound` and `solver` (one of `SOLVERS`, default settings)
    at once: a field it sets (not `None`) replaces the keyword's value where the
    keyword was left at its default, and is refused where the keyword says otherwise;
    a sweep chooses its first step, so `options.dt0` must be `None`.
    `solve_options` is the config's simulation settings as a `jslew.SolveOptions`.
    """

    parameters: dict[str, AbstractDistribution]
    n_samples: int
    atmosphere: str = "vacuum"
    controller: str = "output_feedback"
    n_modes: int = 3
    drag: str = "full"
    effects: dict[str, dict[str, float]] = dataclasses.field(default_factory=dict)
    t_end: float = 20.0
    rate: float = 50.0
    slew_deg: float = 30.0
    rtol: float = 1e-8
    atol: float = 1e-10
    max_steps: int = 100_000
    divergence_bound: float = 1e6
    solver: str = "Dopri8"
    batching: str = "auto"
    method: str = "sobol"
    seed: int = 0
    fixed: dict[str, float] = dataclasses.field(default_factory=dict)
    sensitivities: bool = False
    trace_channels: tuple[str, ...] = ()
    trace_every: int = 10
    memory_mb: float = 512.0
    chunk_size: int = 0
    sharding: str = "auto"
    eig: str = "auto"
    retries: int = 2
    plots: bool = True
    source: str = dataclasses.field(default="sweep config", compare=False)
    options: dataclasses.InitVar[SolveOptions | None] = None

    def __post_init__(self, options: SolveOptions | None) -> None:
        if options is None:
            return
        if not isinstance(options, SolveOptions):
            raise InvalidInput(f"SweepConfig.options = {options!r}: must be a jslew.SolveOptions")
        if options.dt0 is not None:
            raise InvalidInput(
                f"SweepConfig.options.dt0 = {options.dt0!r}: must be None (a sweep's "
                "solver chooses its first step)"
            )
        given = {
            f: getattr(options, f)
            for f in ("rtol", "atol", "max_steps", "divergence_bound")
            if getattr(options, f) is not None
        }
        if options.solver is not None:
            name = type(options.solver).__name__
            if name not in SOLVERS or options.solver != getattr(diffrax, name)():
                raise InvalidInput(
                    f"SweepConfig.options.solver = {options.solver!r}: must be one of "
                    f"{', '.join(SOLVERS)} with its default settings"
                )
            given["solver"] = name
        defaults = {f.name: f.default for f in dataclasses.fields(self)}
        for name, value in given.items():
            current = getattr(self, name)
            if current != defaults[name] and current != value:
                raise InvalidInput(
                    f"SweepConfig: {name} = {current!r} and options.{name} = {value!r} "
                    "disagree; give one of them"
                )
            object.__setattr__(self, name, value)

    # -- construction -----------------------------------------------------------

    @classmethod
    def from_toml(cls, path: str | Path) -> SweepConfig:
        """Read and check a TOML config file."""
        path = Path(path)
        try:
            text = path.read_text()
        except OSError as e:
            raise OSError(f"{path}: cannot read the sweep config ({e.strerror})") from e
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as e:
            raise InvalidInput(f"{path}: not valid TOML: {e}") from e
        return cls.from_dict(data, source=str(path))

    @classmethod
    def from_dict(cls, data: Mapping, *, source: str = "sweep config") -> SweepConfig:
        """Check a config given as a nested dict of the TOML's shape."""
        if not isinstance(data, Mapping):
            raise InvalidInput(f"{source}: must be a table of sections")
        known = set(_SCHEMA) | {"parameters", "fixed"}
        for section in data:
            if section not in known:
                _fail(
                    source,
                    section,
                    f"unknown section; known: {', '.join(sorted(known))}",
                )
        kwargs: dict[str, Any] = {"source": source}
        for section, keys in _SCHEMA.items():
            table = data.get(section, {})
            if not isinstance(table, Mapping):
                _fail(source, section, "must be a table")
            extra = set(table) - set(keys) - ({"effects"} if section == "model" else set())
            for key in sorted(extra):
                _fail(
                    source,
                    f"{section}.{key}",
                    f"unknown key; known in [{section}]: {', '.join(keys)}",
                )
            for key, (field, check, default) in keys.items():
                if key in table:
                    kwargs[field] = check(source, f"{section}.{key}", table[key])
                elif default is _REQUIRED:
                    _fail(source, f"{section}.{key}", "is required")
        kwargs["effects"] = _effects(source, data.get("model", {}).get("effects", {}))
        kwargs["parameters"] = _parameters(
            source, data.get("parameters", {}), tuple(kwargs["effects"])
        )
        kwargs["fixed"] = _fixed(source, data.get("fixed", {}))
        if kwargs.get("batching") == "lockstep" and kwargs.get("sensitivities"):
            _fail(
                source,
                "simulation.batching",
                "= 'lockstep' has no sensitivities; use 'vmap' with output.sensitivities = true",
            )
        both = set(kwargs["parameters"]) & set(kwargs["fixed"])
        for name in sorted(both):
            _fail(source, f"fixed.{name}", "is also swept in [parameters]")
        return cls(**kwargs)

    # -- views ------------------------------------------------------------------

    def to_dict(self) -> dict:
        """The config as a TOML-shaped dict (`from_dict(to_dict())` round-trips)."""
        out: dict[str, dict] = {}
        for section, keys in _SCHEMA.items():
            out[section] = {}
            for key, (field, _, _) in keys.items():
                value = getattr(self, field)
                out[section][key] = list(value) if isinstance(value, tuple) else value
        out["model"]["effects"] = copy.deepcopy(self.effects)
        out["parameters"] = {k: d.to_dict() for k, d in self.parameters.items()}
        out["fixed"] = dict(self.fixed)
        return out

    def to_toml(self) -> str:
        """The config as TOML text."""
        return _dump_toml(self.to_dict())

    @property
    def resolved_batching(self) -> str:
        """`"vmap"` or `"lockstep"`: `batching`, with `auto` resolved (`lockstep`,
        the faster, unless sensitivities are asked for, which only `vmap` has)."""
        if self.batching != "auto":
            return self.batching
        return "vmap" if self.sensitivities else "lockstep"

    def fingerprint(self) -> str:
        """A hash of everything that changes the results (not `[run]`); `batching`
        enters resolved (`resolved_batching`), so `auto` and what it stands for
        are the same sweep."""
        d = self.to_dict()
        d["simulation"]["batching"] = self.resolved_batching
        blob = json.dumps({k: d[k] for k in _RESULT_SECTIONS}, sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()

    def replace(self, **changes) -> SweepConfig:
        """A copy with fields replaced (re-checked)."""
        d = self.to_dict()
        for field, value in changes.items():
            for section, keys in _SCHEMA.items():
                if field in keys:
                    d[section][field] = list(value) if isinstance(value, tuple) else value
                    break
            else:
                if field in ("parameters", "fixed"):
                    d[field] = {
                        k: (v.to_dict() if isinstance(v, AbstractDistribution) else v)
                        for k, v in value.items()
                    }
                elif field == "effects":
                    d["model"]["effects"] = value
                else:
                    raise InvalidInput(f"SweepConfig has no field {field!r}")
        return SweepConfig.from_dict(d, source=self.source)

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return tuple(self.parameters)

    @property
    def solve_options(self) -> SolveOptions:
        """The simulation settings (`[simulation]`'s `rtol`, `atol`, `max_steps`,
        `divergence_bound`, `solver`) as a `jslew.SolveOptions`."""
        return SolveOptions(
            rtol=self.rtol,
            atol=self.atol,
            solver=getattr(diffrax, self.solver)(),
            max_steps=self.max_steps,
            divergence_bound=self.divergence_bound,
        )


def _effects(source, table) -> dict[str, dict[str, float]]:
    if not isinstance(table, Mapping):
        _fail(source, "model.effects", "must be a table of effect tables")
    out = {}
    for name, params in table.items():
        key = f"model.effects.{name}"
        if not isinstance(params, Mapping):
            _fail(source, key, "must be a table of the effect's parameters")
        out[name] = {p: float(_number(source, f"{key}.{p}", v)) for p, v in params.items()}
    return out


def _physical_range(name: str, effects) -> tuple[str, str, float, bool, float] | None:
    """`(field, rule, low, low_open, high)` of parameter `name` from the model parts'
    rule tables (`jslew.model._validation`), or `None` when it has no bound."""
    from ..model._parameters import parameter_bounds

    field, bounds = parameter_bounds(name, effects)
    bounds = [b for b in bounds if not (math.isinf(b.low) and math.isinf(b.high))]
    if not bounds:
        return None
    low = max(b.low for b in bounds)
    low_open = any(b.low_open and b.low == low for b in bounds)
    high = min(b.high for b in bounds)
    return field, "; ".join(b.rule for b in bounds), low, low_open, high


def _parameters(source, table, effects=()) -> dict[str, AbstractDistribution]:
    if not isinstance(table, Mapping):
        _fail(source, "parameters", "must be a table: name = { dist = ..., ... }")
    out = {}
    for name, spec in table.items():
        key = f"parameters.{name}"
        if isinstance(spec, AbstractDistribution):
            spec = spec.to_dict()
        if not isinstance(spec, Mapping):
            _fail(source, key, f"= {spec!r}: must be a table {{ dist = ..., ... }}")
        kind = spec.get("dist")
        if kind not in DISTRIBUTIONS:
            _fail(
                source,
                f"{key}.dist",
                f"= {kind!r}: must be one of {', '.join(DISTRIBUTIONS)}",
            )
        need = _DIST_KEYS[kind]
        for k in spec:
            if k not in ("dist", "truncate") and k not in need:
                _fail(
                    source,
                    f"{key}.{k}",
                    f"unknown key for dist = {kind!r}; it takes {', '.join(need)} (and truncate)",
                )
        args = {}
        for k in need:
            if k not in spec:
                _fail(source, f"{key}.{k}", f"is required for dist = {kind!r}")
            args[k] = float(_number(source, f"{key}.{k}", spec[k]))
        truncate = _bool(source, f"{key}.truncate", spec.get("truncate", False))
        dist = DISTRIBUTIONS[kind](**args)
        try:
            dist.check(key)
        except ValueError as e:
            raise InvalidInput(f"{source}: {e}") from None
        out[name] = _within_range(source, key, name, dist, truncate, effects)
    return out


def _within_range(source, key, name, dist, truncate, effects) -> AbstractDistribution:
    """`dist`, refused if its support leaves the parameter's physical range, or
    conditioned on that range with `truncate = true`."""
    found = _physical_range(name, effects)
    if found is None:
        return Truncated(dist, -math.inf, math.inf) if truncate else dist
    field, rule, low, low_open, high = found
    a, b = dist.bounds()
    inside = (a > low if low_open else a >= low) and b <= high
    if truncate:
        out = Truncated(dist, low, high)
        if not out.mass() > 0:
            _fail(
                source,
                key,
                f"truncate = true, but dist = {dist.kind!r} puts no probability in the "
                f"physical range of {field} ({rule})",
            )
        return out
    if not inside:
        low_bad = math.isfinite(a) and not (a > low if low_open else a >= low)
        high_bad = math.isfinite(b) and b > high
        _fail(
            source,
            f"{key}.low" if low_bad else (f"{key}.high" if high_bad else key),
            f"dist = {dist.kind!r} has support [{a:g}, {b:g}], outside the physical range of "
            f"{field} ({rule}); narrow it, or add truncate = true to draw within the range",
        )
    return dist


def _fixed(source, table) -> dict[str, float]:
    if not isinstance(table, Mapping):
        _fail(source, "fixed", "must be a table: name = value")
    return {k: float(_number(source, f"fixed.{k}", v)) for k, v in table.items()}


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, Mapping):
        return "{ " + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {v!r} as TOML")


def _toml_key(k: str) -> str:
    bare = k.replace("_", "").replace("-", "").isalnum() and k.isascii()
    return k if bare else json.dumps(k)


def _dump_toml(d: dict) -> str:
    lines = []
    for section, table in d.items():
        lines.append(f"[{section}]")
        nested = {}
        for k, v in table.items():
            if section == "model" and k == "effects":
                nested = v
                continue
            lines.append(f"{_toml_key(k)} = {_toml_value(v)}")
        for name, params in nested.items():
            lines.append(f"[model.effects.{_toml_key(name)}]")
            lines.extend(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in params.items())
        lines.append("")
    return "\n".join(lines)
