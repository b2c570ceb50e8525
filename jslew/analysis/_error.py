r"""The error figure between measured and model traces (MODEL-SPEC section 9).

For a measured channel $c$ with samples $y_c$ and model $\hat y_c$ at the same
times,

$$\mathrm{nrmse}_c = \frac{\mathrm{rms}(\hat y_c - y_c)}
{\mathrm{rms}(y_c - \bar y_c)},$$

and the error of a trace, or of a set of traces, is

$$E = \sqrt{\operatorname{mean}_c \mathrm{nrmse}_c^2}$$

over every measured channel of every trace in the set, each channel weighing
the same whatever its number of samples. "Error before / after" always means
$E$. Plain numpy: this scores traces, it is not a training loss.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from .._exceptions import InvalidInput
from ..io._traces import Trace

__all__ = ["channel_errors", "error_figure", "nrmse"]

T_RTOL = 1e-9
"""Relative tolerance on sample times when pairing a model trace with a
measured one: `|t_model - t_measured| <= T_RTOL * max|t_measured|`. Loose
enough for times written to a file with 10 significant digits, far tighter
than any sampling interval."""


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def nrmse(measured: ArrayLike, model: ArrayLike, *, channel: str = "") -> float:
    r"""Normalised root-mean-square error of one channel.

    $$\mathrm{nrmse} = \frac{\mathrm{rms}(\hat y - y)}{\mathrm{rms}(y - \bar y)},
    \qquad \mathrm{rms}(x) = \sqrt{\tfrac1T \textstyle\sum_i x_i^2}.$$

    0 is a perfect model; 1 is the error of the best constant (the mean of the
    measurement).

    **Arguments:**

    - `measured`: the measured samples $y$, shape `(T,)`.
    - `model`: the model samples $\hat y$ at the same times, shape `(T,)`.
    - `channel`: the channel's name, used in error messages.

    **Returns:**

    The nrmse, a Python float $\ge 0$.

    **Raises:**

    `ValueError` if the shapes differ or are not `(T,)` with `T >= 1`, if a
    value is not finite, if a root-mean-square overflows a float64, or if the
    measured channel is constant ($\mathrm{rms}(y - \bar y) = 0$): the figure
    is undefined then, and no channel is ever left out of it silently.
    """
    label = f"channel {channel!r}" if channel else "channel"
    y = np.asarray(measured, dtype=np.float64)
    yhat = np.asarray(model, dtype=np.float64)
    if y.ndim != 1 or y.size == 0:
        raise InvalidInput(
            f"{label}: measured samples must have shape (T,) with T >= 1, got shape {y.shape}"
        )
    if yhat.shape != y.shape:
        raise InvalidInput(f"{label}: model samples have shape {yhat.shape}, measured {y.shape}")
    if not np.all(np.isfinite(y)):
        raise InvalidInput(f"{label}: measured samples must be finite")
    if not np.all(np.isfinite(yhat)):
        raise InvalidInput(f"{label}: model samples must be finite")
    with np.errstate(over="ignore", invalid="ignore"):
        scale = _rms(y - np.mean(y))
        miss = _rms(yhat - y)
    if not (math.isfinite(scale) and math.isfinite(miss)):
        raise InvalidInput(
            f"{label}: rms(y - mean(y)) or rms(model - y) overflows a float64 (largest "
            f"|y| = {np.max(np.abs(y)):.3g}, |model| = {np.max(np.abs(yhat)):.3g}); "
            "the channel cannot be scored"
        )
    if np.ptp(y) == 0 or scale == 0:
        raise InvalidInput(
            f"{label}: measured samples are constant ({y[0]!r}), so "
            "rms(y - mean(y)) = 0 and the nrmse is undefined; leave the channel "
            "out of the measured trace"
        )
    return miss / scale


def _name(trace: Trace) -> str:
    return "trace" if trace.source is None else f"trace {trace.source!r}"


def channel_errors(measured: Trace, model: Trace) -> dict[str, float]:
    r"""The nrmse of every measured channel.

    For each channel $c$ of `measured`,
    $\mathrm{nrmse}_c = \mathrm{rms}(\hat y_c - y_c) / \mathrm{rms}(y_c - \bar
    y_c)$ (see [`nrmse`][]). Channels of `model` that were not measured are
    ignored.

    **Arguments:**

    - `measured`: the measured [`Trace`][].
    - `model`: the model [`Trace`][], with every channel of `measured`, sampled
        at the same times (to a relative `T_RTOL = 1e-9`).

    **Returns:**

    Channel name to nrmse, in `measured.channel_names` order.

    **Raises:**

    `ValueError` if `model` lacks a measured channel, if the sample times
    differ, or if a measured channel is constant.
    """
    if not isinstance(measured, Trace) or not isinstance(model, Trace):
        raise InvalidInput(
            "measured and model must be Traces, got "
            f"{type(measured).__name__} and {type(model).__name__}"
        )
    missing = [c for c in measured.channel_names if c not in model.channels]
    if missing:
        raise InvalidInput(
            f"model {_name(model)} lacks measured channel(s) "
            f"{', '.join(map(repr, missing))} of {_name(measured)} (model has "
            f"{', '.join(model.channel_names)})"
        )
    if model.t.shape != measured.t.shape:
        raise InvalidInput(
            f"model {_name(model)} has {model.t.size} samples, measured "
            f"{_name(measured)} has {measured.t.size}; sample the model at the "
            "measured times"
        )
    tol = T_RTOL * float(np.max(np.abs(measured.t)))
    gap = np.abs(model.t - measured.t)
    if np.any(gap > tol):
        i = int(np.argmax(gap > tol))
        raise InvalidInput(
            f"model {_name(model)} is not sampled at the times of measured "
            f"{_name(measured)}: sample {i} is at t = {model.t[i]!r} s, measured "
            f"at t = {measured.t[i]!r} s"
        )
    return {
        c: nrmse(measured.channels[c], model.channels[c], channel=c) for c in measured.channel_names
    }


def error_figure(measured: Trace | Sequence[Trace], model: Trace | Sequence[Trace]) -> float:
    r"""The error figure $E$ of a trace or a set of traces (MODEL-SPEC section 9).

    $$E = \sqrt{\frac1N \sum_{k} \sum_{c \in C_k} \mathrm{nrmse}_{k,c}^2},
    \qquad N = \sum_k |C_k|,$$

    where $C_k$ are the measured channels of trace $k$: the root-mean-square of
    the nrmse of every measured channel of every trace.

    **Arguments:**

    - `measured`: one measured [`Trace`][], or a non-empty sequence of them.
    - `model`: the matching model trace(s): a [`Trace`][] if `measured` is one,
        else a sequence of the same length, paired in order.

    **Returns:**

    $E$, a Python float $\ge 0$.

    **Raises:**

    `ValueError` if the two arguments do not pair up, or as
    [`channel_errors`][].
    """
    if isinstance(measured, Trace) != isinstance(model, Trace):
        raise InvalidInput(
            "measured and model must both be a Trace or both a sequence of "
            f"Traces, got {type(measured).__name__} and {type(model).__name__}"
        )
    if isinstance(measured, Trace):
        pairs = [(measured, model)]
    else:
        measured, model = list(measured), list(model)  # type: ignore[arg-type]
        if not measured:
            raise InvalidInput("measured holds no traces")
        if len(model) != len(measured):
            raise InvalidInput(f"{len(measured)} measured traces but {len(model)} model traces")
        pairs = list(zip(measured, model, strict=True))
    squares: list[float] = []
    for k, (y, yhat) in enumerate(pairs):
        try:
            errors = channel_errors(y, yhat)
        except ValueError as e:
            if len(pairs) == 1:
                raise
            raise InvalidInput(f"trace pair {k}: {e}") from e
        squares.extend(v * v for v in errors.values())
    return math.sqrt(math.fsum(squares) / len(squares))
