r"""The virtual lab: "measured" traces from a known truth, to close the loop on.

A **truth** (`LabTruth`) is the paper preset with any section 7 effects, any
parameters changed by name, full drag and more modes than a fit model uses. The lab
simulates each **experiment** (`LabExperiment`: atmosphere, controller, slew, length,
sample rate, channels; and where a record departs from its log, MODEL-SPEC section 7a,
the recorder's trigger delay and the slew the panel really made), adds **measurement
noise** (`LabNoise`) drawn from a seeded
`numpy.random.Generator`, and returns the traces with a record of the truth
(`lab_traces`). `write_lab` writes the traces as section 8 CSV files, which name only
what a lab notebook would (atmosphere, controller, slew), and the truth to a separate
JSON file that a fitter never reads; `read_lab_truth` reads it back for scoring.

Noise, per channel $c$ with clean samples $y_c$ at times $t$:
$\tilde y_c = Q(y_c + \sigma_c n + h_c \sin(2\pi f_h t + \varphi_c))$, $n$ a
stationary AR(1) sequence of unit variance, $n_0 = w_0$,
$n_k = \phi n_{k-1} + \sqrt{1 - \phi^2}\, w_k$, $w \sim N(0, 1)$ white ($\phi$ =
`ar1`; 0: white), $\sigma_c^2 = (r\,\mathrm{rms}(y_c - \bar y_c))^2 + a^2$ (`relative`
$r$, `absolute` $a$ V), mains hum of amplitude $h_c = $ `hum` $\mathrm{rms}(y_c - \bar
y_c)$ at `hum_hz` $f_h$ with a uniform random phase $\varphi_c$ (sampled at the record's
times, so it appears at its alias: 60 Hz sampled at 50 Hz is a 10 Hz line), $Q$ rounding
to multiples of the ADC step `quantum` (0: none). The relative parts are scaled by the
same rms as the error figure's normaliser (MODEL-SPEC section 9), so a perfect model
scores $\approx \sqrt{r^2 + h^2/2 + \dots}$ against the noisy trace: the **noise
floor** of the error figure (`noise_floor`).

Experiment $k$ of a run with seed $s$ draws from `numpy.random.default_rng([s, k])`:
the same seed gives the same traces, and adding an experiment leaves the others as
they were.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import scipy.signal

from .._exceptions import InvalidInput
from ..model._atmosphere import AtmosphereName
from ..model._model import SlewModel
from ..model._parameters import get_parameter, parameter_names, set_parameters
from ..model._presets import CONTROLLER_NAMES, paper
from ..model.effects._base import AbstractEffect
from ..model.effects._registry import describe_effect, make_effect
from ..solve._solve import simulate
from ..solve._status import OK, STATUS
from ._atomic import write_text
from ._traces import ATMOSPHERES, CHANNELS, Trace, write_trace

#: Truth parameters of the atmosphere itself, applied in air only (vacuum has none).
AIR_ONLY_PARAMETERS = ("rho_a", "C1", "C2")

LAB_FORMAT = 1
"""Version of the truth file written by `write_lab` (`"jslew-lab": 1`)."""


def _number(owner: str, name: str, value, *, minimum: float = 0.0) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise InvalidInput(f"{owner}.{name} = {value!r}: must be a number") from None
    if not math.isfinite(out) or out < minimum:
        raise InvalidInput(f"{owner}.{name} = {value!r}: must be finite and >= {minimum}")
    return out


@dataclasses.dataclass(frozen=True)
class LabNoise:
    r"""Measurement noise of the virtual lab's recorder (see the module docstring).

    **Fields:**

    - `relative`: white-noise standard deviation as a fraction of each channel's
      rms about its mean (0.005: 0.5 %).
    - `absolute`: white-noise standard deviation added to every channel, V.
    - `quantum`: ADC step, V: samples are rounded to multiples of it (0: none).
    - `ar1`: the Gaussian noise's lag-one autocorrelation per sample, in $[0, 1)$
      (0: white); its variance stays $\sigma_c^2$.
    - `hum`: mains hum amplitude as a fraction of each channel's rms about its mean
      (0: none).
    - `hum_hz`: the mains frequency, Hz (> 0; 50 or 60).

    With `ar1` and `hum` at 0 the draws are those of white noise alone: the same seed
    gives the same traces as before these fields existed.
    """

    relative: float = 0.0
    absolute: float = 0.0
    quantum: float = 0.0
    ar1: float = 0.0
    hum: float = 0.0
    hum_hz: float = 50.0

    def __post_init__(self):
        for name in ("relative", "absolute", "quantum", "ar1", "hum", "hum_hz"):
            object.__setattr__(self, name, _number("LabNoise", name, getattr(self, name)))
        if not self.ar1 < 1:
            raise InvalidInput(f"LabNoise.ar1 = {self.ar1!r}: must be in [0, 1)")
        if not self.hum_hz > 0:
            raise InvalidInput(f"LabNoise.hum_hz = {self.hum_hz!r}: must be > 0")

    def sigma(self, clean: np.ndarray) -> float:
        """The white-noise standard deviation for a channel with samples `clean`, V."""
        rms = float(np.sqrt(np.mean((clean - np.mean(clean)) ** 2)))
        return math.hypot(self.relative * rms, self.absolute)

    def apply(
        self, clean: np.ndarray, rng: np.random.Generator, t: np.ndarray | None = None
    ) -> np.ndarray:
        """`clean` with this noise drawn from `rng` (then quantised); `t`, the sample
        times (s), is needed for hum."""
        clean = np.asarray(clean, dtype=float)
        w = rng.standard_normal(clean.shape)
        if self.ar1 > 0 and w.size > 1:
            w = np.concatenate(
                [
                    w[:1],
                    scipy.signal.lfilter(
                        [math.sqrt(1 - self.ar1**2)], [1.0, -self.ar1], w[1:], zi=[self.ar1 * w[0]]
                    )[0],
                ]
            )
        out = clean + self.sigma(clean) * w
        if self.hum > 0:
            if t is None or np.shape(t) != clean.shape:
                raise InvalidInput("LabNoise.apply: hum needs the sample times t (one per sample)")
            rms = float(np.sqrt(np.mean((clean - np.mean(clean)) ** 2)))
            phase = rng.uniform(0.0, 2 * math.pi)
            out = out + self.hum * rms * np.sin(2 * math.pi * self.hum_hz * np.asarray(t) + phase)
        if self.quantum > 0:
            out = self.quantum * np.round(out / self.quantum)
        return out

    def noise_floor(self, clean: np.ndarray) -> float:
        """The expected `nrmse` of the clean signal against the noisy one: the rms of
        the noise (Gaussian, the hum's $h^2/2$ and the quantisation's $q^2/12$) over
        the channel's rms about its mean."""
        clean = np.asarray(clean, dtype=float)
        rms = float(np.sqrt(np.mean((clean - np.mean(clean)) ** 2)))
        hum = self.hum * rms
        total = math.sqrt(self.sigma(clean) ** 2 + hum**2 / 2 + self.quantum**2 / 12)
        return total / rms if rms > 0 else math.inf


@dataclasses.dataclass(frozen=True)
class LabExperiment:
    """One recorded slew.

    **Fields:**

    - `atmosphere`: `"air"` or `"vacuum"`.
    - `controller`: `"output_feedback"` or `"torque_shaping"`.
    - `slew_deg`: the slew, degrees.
    - `duration`: recording length, s (samples at `0, 1/rate, ..., duration`).
    - `rate`: sample rate, Hz.
    - `channels`: the recorded channels (a subset of `jslew.CHANNELS`).
    - `name`: the trace's name (its file is `<name>.csv`); default the atmosphere,
      or `<atmosphere>_<controller>` with torque shaping.
    - `delay`: the recorder's trigger delay $d$, s (either sign): the record is the
      slew shifted by $d$, $y_\\mathrm{rec}(t) = y(\\max(t - d, 0))$, the rest values
      before the slew starts (MODEL-SPEC section 7a; default 0).
    - `actual_slew_deg`: the slew the panel really made, degrees, where it is not the
      logged `slew_deg` (default: the logged one). The trace's metadata say
      `slew_deg`.
    """

    atmosphere: AtmosphereName = "air"
    controller: str = "output_feedback"
    slew_deg: float = 30.0
    duration: float = 20.0
    rate: float = 100.0
    channels: tuple[str, ...] = ("e_p", "e_o1", "e_o2", "e_a")
    name: str | None = None
    delay: float = 0.0
    actual_slew_deg: float | None = None

    def __post_init__(self):
        if self.atmosphere not in ATMOSPHERES:
            raise InvalidInput(
                f"LabExperiment.atmosphere = {self.atmosphere!r}: must be one of "
                f"{', '.join(ATMOSPHERES)}"
            )
        if self.controller not in CONTROLLER_NAMES:
            raise InvalidInput(
                f"LabExperiment.controller = {self.controller!r}: must be one of "
                f"{', '.join(CONTROLLER_NAMES)}"
            )
        object.__setattr__(
            self, "slew_deg", _number("LabExperiment", "slew_deg", self.slew_deg, minimum=-math.inf)
        )
        object.__setattr__(
            self, "delay", _number("LabExperiment", "delay", self.delay, minimum=-math.inf)
        )
        if self.actual_slew_deg is not None:
            object.__setattr__(
                self,
                "actual_slew_deg",
                _number(
                    "LabExperiment", "actual_slew_deg", self.actual_slew_deg, minimum=-math.inf
                ),
            )
        for name in ("duration", "rate"):
            value = _number("LabExperiment", name, getattr(self, name))
            if value <= 0:
                raise InvalidInput(f"LabExperiment.{name} = {value!r}: must be > 0")
            object.__setattr__(self, name, value)
        channels = (self.channels,) if isinstance(self.channels, str) else self.channels
        channels = tuple(channels)
        bad = [c for c in channels if c not in CHANNELS]
        if not channels or bad or len(set(channels)) != len(channels):
            raise InvalidInput(
                f"LabExperiment.channels = {channels!r}: must be distinct names "
                f"from {', '.join(CHANNELS)}"
            )
        object.__setattr__(self, "channels", channels)
        if self.name is None:
            name = self.atmosphere
            if self.controller != "output_feedback":
                name = f"{name}_{self.controller}"
            object.__setattr__(self, "name", name)
        elif not self.name or not all(ch.isalnum() or ch in "_-." for ch in self.name):
            raise InvalidInput(
                f"LabExperiment.name = {self.name!r}: must be non-empty letters, "
                "digits, '_', '-' or '.' (it names a file)"
            )

    @property
    def times(self) -> np.ndarray:
        """Sample times, s: `0, 1/rate, ...` up to `duration`."""
        n = int(math.floor(self.duration * self.rate + 1e-9)) + 1
        return np.arange(n) / self.rate

    @property
    def slew_made(self) -> float:
        """The slew the panel made, degrees: `actual_slew_deg`, else the logged one."""
        return self.slew_deg if self.actual_slew_deg is None else self.actual_slew_deg

    def to_dict(self) -> dict:
        out = dataclasses.asdict(self)
        out["channels"] = list(self.channels)
        return out


@dataclasses.dataclass(frozen=True)
class LabTruth:
    """What the virtual lab's panel really is.

    **Fields:**

    - `effects`: section 7 effects (`jslew.make_effect` builds them by name).
    - `parameters`: parameters changed from the paper preset, by name
      (`jslew.parameter_names`: e.g. `{"C_v": 1e-5}`). The atmosphere's own
      (`rho_a`, `C1`, `C2`) apply in air only: vacuum has none; a controller's own
      (torque shaping's `a`) under that controller only. A name that neither
      controller's model has is refused.
    - `n_modes`: clamped-free modes of the truth (more than a fit model's 3).
    - `drag`: `"full"` (the truth) or `"reduced"`.
    """

    effects: tuple[AbstractEffect, ...] = ()
    parameters: Mapping[str, float] = dataclasses.field(default_factory=dict)
    n_modes: int = 5
    drag: str = "full"

    def __post_init__(self):
        object.__setattr__(self, "effects", tuple(self.effects))
        object.__setattr__(
            self,
            "parameters",
            {
                str(k): _number("LabTruth.parameters", str(k), v, minimum=-math.inf)
                for k, v in dict(self.parameters).items()
            },
        )
        known = set()
        for controller in CONTROLLER_NAMES:  # every check of each controller's model, now
            known |= set(parameter_names(self.model("air", controller)))
        unknown = sorted(set(self.parameters) - known)
        if unknown:
            raise InvalidInput(
                f"LabTruth.parameters: parameter {unknown[0]!r} does not exist in either "
                f"controller's model; known: {', '.join(sorted(known))}"
            )

    def model(self, atmosphere: AtmosphereName, controller: str) -> SlewModel:
        """The truth as a `SlewModel` for one atmosphere and controller (the
        parameters that apply to them: `parameters`' rule)."""
        m = self._preset(atmosphere, controller)
        own = set(parameter_names(m))
        values = {
            k: v
            for k, v in self.parameters.items()
            if (atmosphere == "air" or k not in AIR_ONLY_PARAMETERS) and k in own
        }
        return set_parameters(m, values) if values else m

    def _preset(self, atmosphere: AtmosphereName, controller: str) -> SlewModel:
        return paper(
            atmosphere,
            controller,
            n_modes=self.n_modes,
            drag=self.drag,
            effects=self.effects,
        )

    def to_dict(self) -> dict:
        """JSON-ready: effects as `jslew.describe_effect` records, and every named
        parameter's value in the truth (air, output feedback)."""
        m = self.model("air", "output_feedback")
        return {
            "n_modes": self.n_modes,
            "drag": self.drag,
            "effects": [describe_effect(e) for e in self.effects],
            "parameters": dict(self.parameters),
            "values": {
                "air": _values(m),
                "vacuum": _values(self.model("vacuum", "output_feedback")),
            },
        }

    @classmethod
    def from_dict(cls, record: Mapping[str, Any]) -> LabTruth:
        """The inverse of `to_dict` (the `values` are a record only)."""
        effects = tuple(
            make_effect(e["name"], **e.get("parameters", {}), **e.get("settings", {}))
            for e in record.get("effects", ())
        )
        return cls(
            effects=effects,
            parameters=dict(record.get("parameters", {})),
            n_modes=int(record.get("n_modes", 5)),
            drag=str(record.get("drag", "full")),
        )


def _values(model: SlewModel) -> dict[str, float]:
    out = {}
    for name in parameter_names(model):
        value = np.asarray(get_parameter(model, name), dtype=float)
        out[name] = value.item() if value.ndim == 0 else value.tolist()
    return out


@dataclasses.dataclass(frozen=True)
class LabRun:
    """The result of `lab_traces`.

    **Fields:**

    - `traces`: name -> the measured (noisy) `Trace`.
    - `clean`: name -> the same trace without noise (what the truth model gives).
    - `truth`: the JSON-ready record of the truth, the noise, the seed and the
      experiments; `write_lab` writes it to its own file.
    """

    traces: dict[str, Trace]
    clean: dict[str, Trace]
    truth: dict


def lab_traces(
    experiments: Sequence[LabExperiment],
    truth: LabTruth | None = None,
    *,
    noise: LabNoise | None = None,
    seed: int = 0,
    rtol: float = 1e-9,
    atol: float = 1e-11,
    small_products: str | None = None,
) -> LabRun:
    """Measure `experiments` on the virtual lab's panel `truth`.

    **Arguments:**

    - `experiments`: the slews to record (distinct names).
    - `truth`: the panel; default the canonical preset with 5 modes and full drag.
    - `noise`: the recorder's noise; default none.
    - `seed`: seed of the noise (`numpy.random.default_rng([seed, k])` for
      experiment `k`).
    - `rtol`, `atol`: tolerances of the simulation.
    - `small_products`: `"dot"` or `"fused"` (`SlewModel.small_products`) for the
      truth's simulation; default the model's own. The traces then differ by rounding
      only: a method that is right gives the same answer on either.

    **Returns:** a `LabRun`.

    **Raises:** `ValueError` for repeated names, a negative seed, or a simulation
    that fails (its status named).
    """
    truth = LabTruth() if truth is None else truth
    noise = LabNoise() if noise is None else noise
    experiments = tuple(experiments)
    if not experiments:
        raise InvalidInput("lab_traces: experiments is empty")
    names = [e.name for e in experiments]
    if len(set(names)) != len(names):
        raise InvalidInput(f"lab_traces: experiment names {names} must be distinct")
    if isinstance(seed, bool) or int(seed) != seed or seed < 0:
        raise InvalidInput(f"lab_traces: seed = {seed!r}: must be an integer >= 0")
    traces, clean = {}, {}
    for k, exp in enumerate(experiments):
        model = truth.model(exp.atmosphere, exp.controller)
        if small_products is not None:
            model = dataclasses.replace(model, small_products=small_products)
        ts = exp.times
        slew = np.asarray(exp.slew_made, dtype=float)  # traced: one compilation
        # The recorder's trigger delay: sample the slew at t - d, at rest before it.
        sim = simulate(
            model,
            np.maximum(ts - exp.delay, 0.0),
            slew_deg=slew,
            rtol=rtol,
            atol=atol,
            throw=False,
        )
        outputs, status = sim.outputs, sim.status
        if int(status) != OK:
            raise InvalidInput(
                f"lab_traces: experiment {exp.name!r} failed to simulate ({STATUS[int(status)]})"
            )
        missing = [c for c in exp.channels if c not in outputs]
        if missing:
            raise InvalidInput(
                f"lab_traces: experiment {exp.name!r} records {missing}, which the "
                f"truth model does not have (it has {', '.join(outputs)})"
            )
        rng = np.random.default_rng([int(seed), k])
        ys = {c: np.asarray(outputs[c], dtype=float) for c in exp.channels}
        noisy = {c: noise.apply(ys[c], rng, ts) for c in exp.channels}
        meta = {"origin": "jslew virtual lab"}
        common = dict(
            atmosphere=exp.atmosphere,
            controller=exp.controller,
            slew_deg=exp.slew_deg,
            meta=meta,
        )
        traces[exp.name] = Trace(t=ts, channels=noisy, **common)
        clean[exp.name] = Trace(t=ts, channels=ys, **common)
    record = {
        "jslew-lab": LAB_FORMAT,
        "note": "the truth of a virtual-lab run: for scoring a fit, never for fitting",
        "truth": truth.to_dict(),
        "noise": dataclasses.asdict(noise),
        "seed": int(seed),
        "rtol": float(rtol),
        "atol": float(atol),
        "experiments": [{**exp.to_dict(), "file": f"{exp.name}.csv"} for exp in experiments],
    }
    return LabRun(traces=traces, clean=clean, truth=record)


def write_lab(
    directory: str | os.PathLike[str],
    run: LabRun,
    *,
    precision: int = 8,
    truth_file: str = "truth.json",
) -> dict[str, Path]:
    """Write a `LabRun`: `<name>.csv` per trace (MODEL-SPEC section 8, `precision`
    significant digits) and the truth to `truth_file`, a separate JSON file.

    **Returns:** name -> path written, the truth under `"truth"`.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    if not truth_file.endswith(".json") or truth_file[:-5] in run.traces:
        raise InvalidInput(
            f"write_lab: truth_file = {truth_file!r}: must be a .json name apart from the traces"
        )
    paths: dict[str, Path] = {}
    for name, trace in run.traces.items():
        path = directory / f"{name}.csv"
        write_trace(path, trace, precision=precision)
        paths[name] = path
    path = directory / truth_file
    write_text(path, json.dumps(run.truth, indent=2) + "\n")
    paths["truth"] = path
    return paths


def read_lab_truth(path: str | os.PathLike[str]) -> tuple[LabTruth, dict]:
    """Read a truth file of `write_lab`: the `LabTruth` and the whole record (noise,
    seed, experiments). For scoring a fit against the truth, never for fitting."""
    record = json.loads(Path(path).read_text(encoding="utf-8"))
    if record.get("jslew-lab") != LAB_FORMAT:
        raise InvalidInput(
            f"{os.fspath(path)}: not a jslew virtual-lab truth file (expected "
            f'"jslew-lab": {LAB_FORMAT})'
        )
    return LabTruth.from_dict(record["truth"]), record
