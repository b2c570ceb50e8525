r"""Distributions of swept parameters and the designs that sample them.

Every distribution is the image of a uniform variable $u \in (0, 1)$ under its
inverse CDF, so one design on the unit hypercube (independent draws, a Latin
hypercube, a scrambled Sobol sequence) serves every mix of distributions.
"""

from __future__ import annotations

import abc
import dataclasses
import math
import warnings

import numpy as np

from .._exceptions import InvalidInput

#: Names of the sampling designs.
METHODS = ("random", "latin_hypercube", "sobol")

# Keep u away from 0 and 1 so that unbounded inverse CDFs stay finite.
_U_EPS = 1e-12


class AbstractDistribution(abc.ABC):
    """A 1-d distribution given by its inverse CDF."""

    #: The `dist` name in a config.
    kind: str

    @abc.abstractmethod
    def ppf(self, u: np.ndarray) -> np.ndarray:
        """Inverse CDF at `u` in (0, 1)."""

    @abc.abstractmethod
    def cdf(self, x: np.ndarray) -> np.ndarray:
        """CDF at `x` (infinite `x` allowed)."""

    @abc.abstractmethod
    def bounds(self) -> tuple[float, float]:
        """Support `(low, high)`, possibly infinite."""

    def to_dict(self) -> dict:
        return {"dist": self.kind, **dataclasses.asdict(self)}


def _check(cond: bool, key: str, msg: str) -> None:
    if not cond:
        raise InvalidInput(f"key '{key}': {msg}")


@dataclasses.dataclass(frozen=True)
class Uniform(AbstractDistribution):
    """$U(\\mathrm{low}, \\mathrm{high})$."""

    low: float
    high: float
    kind = "uniform"

    def check(self, key: str) -> None:
        _check(math.isfinite(self.low), f"{key}.low", f"= {self.low}: must be finite")
        _check(
            math.isfinite(self.high) and self.high > self.low,
            f"{key}.high",
            f"= {self.high}: must be finite and > low = {self.low}",
        )

    def ppf(self, u):
        return self.low + (self.high - self.low) * u

    def cdf(self, x):
        return np.clip((np.asarray(x, float) - self.low) / (self.high - self.low), 0.0, 1.0)

    def bounds(self):
        return self.low, self.high


@dataclasses.dataclass(frozen=True)
class LogUniform(AbstractDistribution):
    """$\\log x \\sim U(\\log\\mathrm{low}, \\log\\mathrm{high})$, `0 < low < high`."""

    low: float
    high: float
    kind = "loguniform"

    def check(self, key: str) -> None:
        _check(
            math.isfinite(self.low) and self.low > 0,
            f"{key}.low",
            f"= {self.low}: must be finite and > 0",
        )
        _check(
            math.isfinite(self.high) and self.high > self.low,
            f"{key}.high",
            f"= {self.high}: must be finite and > low = {self.low}",
        )

    def ppf(self, u):
        a, b = math.log(self.low), math.log(self.high)
        return np.exp(a + (b - a) * u)

    def cdf(self, x):
        a, b = math.log(self.low), math.log(self.high)
        with np.errstate(divide="ignore", invalid="ignore"):
            z = (np.log(np.maximum(np.asarray(x, float), 0.0)) - a) / (b - a)
        return np.clip(z, 0.0, 1.0)

    def bounds(self):
        return self.low, self.high


@dataclasses.dataclass(frozen=True)
class Normal(AbstractDistribution):
    """$N(\\mathrm{mean}, \\mathrm{std}^2)$."""

    mean: float
    std: float
    kind = "normal"

    def check(self, key: str) -> None:
        _check(math.isfinite(self.mean), f"{key}.mean", f"= {self.mean}: not finite")
        _check(
            math.isfinite(self.std) and self.std > 0,
            f"{key}.std",
            f"= {self.std}: must be finite and > 0",
        )

    def ppf(self, u):
        from scipy.special import ndtri

        return self.mean + self.std * ndtri(u)

    def cdf(self, x):
        from scipy.special import ndtr

        return ndtr((np.asarray(x, float) - self.mean) / self.std)

    def bounds(self):
        return -math.inf, math.inf


@dataclasses.dataclass(frozen=True)
class TruncatedNormal(AbstractDistribution):
    """$N(\\mathrm{mean}, \\mathrm{std}^2)$ conditioned on `low <= x <= high`."""

    mean: float
    std: float
    low: float
    high: float
    kind = "truncated_normal"

    def check(self, key: str) -> None:
        Normal(self.mean, self.std).check(key)
        _check(not math.isnan(self.low), f"{key}.low", "is NaN")
        _check(
            self.high > self.low,
            f"{key}.high",
            f"= {self.high}: must be > low = {self.low}",
        )
        pa, pb = self._cdf_bounds()
        _check(
            pb > pa,
            f"{key}",
            f"[low, high] = [{self.low}, {self.high}] holds no probability of "
            f"N({self.mean}, {self.std}^2)",
        )

    def _cdf_bounds(self):
        za = (self.low - self.mean) / self.std
        zb = (self.high - self.mean) / self.std
        from scipy.special import ndtr

        return float(ndtr(za)), float(ndtr(zb))

    def ppf(self, u):
        pa, pb = self._cdf_bounds()
        from scipy.special import ndtri

        x = self.mean + self.std * ndtri(pa + (pb - pa) * u)
        return np.clip(x, self.low, self.high)

    def cdf(self, x):
        from scipy.special import ndtr

        pa, pb = self._cdf_bounds()
        x = np.clip(np.asarray(x, float), self.low, self.high)
        return np.clip((ndtr((x - self.mean) / self.std) - pa) / (pb - pa), 0.0, 1.0)

    def bounds(self):
        return self.low, self.high


@dataclasses.dataclass(frozen=True)
class Truncated(AbstractDistribution):
    r"""`base` conditioned on `low <= x <= high`: a swept parameter's distribution kept
    inside its physical range (`truncate = true` in a config). Its inverse CDF is
    `base`'s at $F(\mathrm{low}) + (F(\mathrm{high}) - F(\mathrm{low}))\,u$, so it
    is `base` itself where `base` lies inside the range."""

    base: AbstractDistribution
    low: float
    high: float

    @property
    def kind(self) -> str:
        return self.base.kind

    def to_dict(self) -> dict:
        return {**self.base.to_dict(), "truncate": True}

    def mass(self) -> float:
        """The probability of `base` inside the range."""
        return float(self.base.cdf(self.high) - self.base.cdf(self.low))

    def ppf(self, u):
        fa, fb = float(self.base.cdf(self.low)), float(self.base.cdf(self.high))
        lo, hi = self.bounds()
        return np.clip(self.base.ppf(fa + (fb - fa) * np.asarray(u, float)), lo, hi)

    def cdf(self, x):
        fa, fb = float(self.base.cdf(self.low)), float(self.base.cdf(self.high))
        return np.clip((self.base.cdf(x) - fa) / (fb - fa), 0.0, 1.0)

    def bounds(self):
        lo, hi = self.base.bounds()
        return max(lo, self.low), min(hi, self.high)


DISTRIBUTIONS: dict[str, type[AbstractDistribution]] = {
    c.kind: c for c in (Uniform, LogUniform, Normal, TruncatedNormal)
}


def unit_design(n: int, d: int, method: str, seed: int) -> np.ndarray:
    """`n` points in $(0, 1)^d$.

    **Arguments:**

    - `n`, `d`: number of points and dimension.
    - `method`: `"random"` (independent uniform draws), `"latin_hypercube"` (one
      point in each of the `n` strata of every axis) or `"sobol"` (scrambled
      Sobol; best balanced when `n` is a power of 2).
    - `seed`: seed of numpy's `default_rng`; the same seed gives the same design.
    """
    rng = np.random.default_rng(seed)
    if method == "random":
        u = rng.random((n, d))
    elif method == "latin_hypercube":
        strata = np.stack([rng.permutation(n) for _ in range(d)], axis=1)
        u = (strata + rng.random((n, d))) / n
    elif method == "sobol":
        import scipy.stats.qmc

        try:
            sobol = scipy.stats.qmc.Sobol(d=d, scramble=True, rng=rng)
        except TypeError:  # scipy < 1.15
            sobol = scipy.stats.qmc.Sobol(d=d, scramble=True, seed=rng)
        with warnings.catch_warnings():
            # Balance properties need n = 2^m; any n is still a valid design.
            warnings.simplefilter("ignore", UserWarning)
            u = sobol.random(n)
    else:
        raise InvalidInput(f"method = {method!r}: must be one of {', '.join(METHODS)}")
    return np.clip(u, _U_EPS, 1 - _U_EPS)


def draw_samples(
    distributions: dict[str, AbstractDistribution],
    n: int,
    *,
    method: str = "sobol",
    seed: int = 0,
) -> np.ndarray:
    """`(n, len(distributions))` samples, columns in the order of `distributions`.

    **Arguments:**

    - `distributions`: parameter name -> distribution.
    - `n`: number of samples.
    - `method`, `seed`: the design on the unit hypercube (see `unit_design`).
    """
    if not distributions:
        return np.zeros((n, 0))
    u = unit_design(n, len(distributions), method, seed)
    cols = [dist.ppf(u[:, j]) for j, dist in enumerate(distributions.values())]
    return np.stack(cols, axis=1).astype(np.float64)
