"""Varied inputs of a campaign and the designs that choose their values.

A :class:`Parameter` is one varied key with its distribution, a frozen
``scipy.stats`` distribution (:meth:`Parameter.frozen`). A design is a set of
points ``u`` in the unit cube, shaped (runs, parameters); each coordinate
becomes a value through the inverse CDF of its parameter
(:meth:`Parameter.from_unit`, ``ppf``). Designs (``[sampling] method``):

``grid``
    The Cartesian product of every parameter's list of values (its unit points
    are the centres of the cells, ``(i + 0.5) / k``, for the discrepancy).
``lhs``
    Latin hypercube, ``scipy.stats.qmc.LatinHypercube`` (``optimization =
    "random-cd"`` lowers its centred discrepancy).
``sobol``
    Scrambled Sobol' sequence, ``qmc.Sobol``; ``n`` must be a power of two (its
    balance properties hold only then).
``halton``
    Scrambled Halton sequence, ``qmc.Halton``.
``monte_carlo``
    Independent uniform points from ``numpy.random.Generator(PCG64(seed))``.
``saltelli``
    The design of Sobol' sensitivity indices (``SALib.sample.sobol``, first-order
    and total indices): ``n`` (a power of two) base points give ``n·(d + 2)`` runs.
``morris``
    ``n`` Morris trajectories of ``d + 1`` runs each (``SALib.sample.morris``) on a
    grid of ``levels`` levels (default 4), placed at the centres of ``levels``
    equally likely strata, ``(i + 0.5) / levels``, so that unbounded distributions
    stay finite.

Every design is seeded and reproducible. Extending a ``sobol``, ``halton`` or
``monte_carlo`` campaign (a larger ``n``, the same seed) keeps its first points.

Distributions (keys of a ``[parameters]`` entry) and their ``scipy.stats`` form:

``values = [...]``
    Discrete values, equally likely (``randint(0, k)`` picks the index); a grid
    takes all of them.
``low, high`` (``dist = "uniform"``)
    ``uniform(low, high - low)``; in a grid, ``steps`` evenly spaced values.
``dist = "normal", mean, std`` (optional ``low``, ``high``)
    ``norm(mean, std)``, or ``truncnorm`` to [low, high] when a bound is given.
``dist = "triangular", low, mode, high``
    ``triang`` with its peak at ``mode``.
``dist = "loguniform", low, high``
    ``loguniform(low, high)``: uniform in log(x), 0 < low < high.
``dist = "lognormal", median, sigma``
    ``lognorm(sigma, scale = median)``: ln x is normal with mean ln(median) and
    standard deviation ``sigma`` (tolerances of a positive quantity).
``dist = "beta", alpha, beta, low, high``
    ``beta(alpha, beta)`` stretched onto [low, high] (wear, bounded skewed spread).

``apply`` says how a drawn value ``x`` becomes the input: ``"set"`` (default) uses
``x``; ``"add"`` uses nominal + x (tolerances: ``dist = "normal", mean = 0``);
``"scale"`` uses nominal · x, where nominal is the base configuration's value.
"""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import stats
from scipy.stats import qmc

from armcosim.models.values import as_number, finite_number

from ..errors import ConfigError

METHODS = ("grid", "lhs", "sobol", "halton", "monte_carlo", "saltelli", "morris")
#: designs whose first points stay when n grows (same seed)
EXTENSIBLE = ("sobol", "halton", "monte_carlo")
OPTIMIZATIONS = ("random-cd",)
DISTS = ("values", "uniform", "normal", "triangular", "loguniform", "lognormal", "beta")
APPLY = ("set", "add", "scale")
PARAM_KEYS = {"values", "dist", "low", "high", "steps", "mean", "std", "mode", "median",
              "sigma", "alpha", "beta", "apply"}
_ALLOWED = {"values": {"values"}, "uniform": {"low", "high", "steps"},
            "normal": {"mean", "std", "low", "high"},
            "triangular": {"low", "mode", "high"}, "loguniform": {"low", "high"},
            "lognormal": {"median", "sigma"}, "beta": {"alpha", "beta", "low", "high"}}
_REQUIRED = {"uniform": ("low", "high"), "normal": ("mean", "std"),
             "triangular": ("low", "mode", "high"), "loguniform": ("low", "high"),
             "lognormal": ("median", "sigma"), "beta": ("alpha", "beta", "low", "high")}
_NUMBERS = ("low", "high", "mean", "std", "mode", "median", "sigma", "alpha", "beta")
MAX_RUNS = 1_000_000
#: the centred discrepancy costs O(runs² · d): larger designs report none
MAX_DISCREPANCY_RUNS = 8192
# keep unit points off 0 and 1 exactly (the ppf of an unbounded distribution is infinite)
_EPS = 1e-15


@dataclass(frozen=True)
class Parameter:
    """One varied key and how its values are chosen (see the module docstring)."""

    key: str
    dist: str
    values: tuple[Any, ...] = ()
    low: float = -math.inf
    high: float = math.inf
    mean: float = math.nan
    std: float = math.nan
    mode: float = math.nan
    median: float = math.nan
    sigma: float = math.nan
    alpha: float = math.nan
    beta: float = math.nan
    steps: int = 0
    apply: str = "set"

    @property
    def where(self) -> str:
        """How the parameter is named in messages: ``parameters."plant.m[6]"``."""
        return f'parameters."{self.key}"'

    @cached_property
    def frozen(self) -> Any:
        """The frozen ``scipy.stats`` distribution of ``x`` (of the index for ``values``)."""
        d = self.dist
        if d == "values":
            return stats.randint(0, len(self.values))
        if d == "uniform":
            return stats.uniform(self.low, self.high - self.low)
        if d == "loguniform":
            return stats.loguniform(self.low, self.high)
        if d == "triangular":
            width = self.high - self.low
            return stats.triang((self.mode - self.low) / width, loc=self.low, scale=width)
        if d == "lognormal":
            return stats.lognorm(self.sigma, scale=self.median)
        if d == "beta":
            return stats.beta(self.alpha, self.beta, loc=self.low, scale=self.high - self.low)
        if math.isinf(self.low) and math.isinf(self.high):
            return stats.norm(self.mean, self.std)
        return stats.truncnorm((self.low - self.mean) / self.std,
                               (self.high - self.mean) / self.std, loc=self.mean,
                               scale=self.std)

    def support(self) -> tuple[float, float]:
        """The smallest and largest value ``x`` can take (before ``apply``)."""
        if self.dist == "values":
            nums = [v for v in self.values if _is_number(v)]
            if len(nums) != len(self.values):
                return (math.nan, math.nan)
            return (float(min(nums)), float(max(nums)))
        lo, hi = self.frozen.support()
        return (float(lo), float(hi))

    def grid_values(self) -> list[Any]:
        """The values a grid takes: ``values``, or ``steps`` points from low to high."""
        if self.dist == "values":
            return list(self.values)
        if self.dist == "uniform" and self.steps >= 2:
            return [float(x) for x in np.linspace(self.low, self.high, self.steps)]
        raise ConfigError(
            f"{self.where}: sampling.method = 'grid' needs values = [...] or low, high and "
            f"steps (this parameter has dist = {self.dist!r}"
            + (" without steps)" if self.dist == "uniform" else ")")
        )

    def from_unit(self, u: NDArray[np.float64]) -> list[Any]:
        """Map points of (0, 1) through the inverse CDF (``ppf``): one value per point."""
        x = self.frozen.ppf(np.clip(u, _EPS, 1.0 - _EPS))
        if self.dist == "values":
            return [self.values[int(i)] for i in x]
        return [float(v) for v in x]


def _is_number(v: Any) -> bool:
    return as_number(v) is not None


def _num(where: str, raw: dict[str, Any], key: str) -> float:
    v = raw[key]
    x = finite_number(v)
    if x is None:
        raise ConfigError(f"{where}.{key} = {v!r}: expected a finite number")
    return x


def parse_parameter(key: str, raw: Any) -> Parameter:
    """Validate one ``[parameters]`` entry (a table, or a list as shorthand for values)."""
    where = f'parameters."{key}"'
    if isinstance(raw, list):
        raw = {"values": raw}
    if not isinstance(raw, dict):
        raise ConfigError(f"{where} = {raw!r}: expected a table (values, or low/high, or dist) "
                          "or a list of values")
    for k in sorted(set(raw) - PARAM_KEYS):
        raise ConfigError(f"{where}.{k}: unknown key (expected one of "
                          f"{', '.join(sorted(PARAM_KEYS))})")
    apply = raw.get("apply", "set")
    if apply not in APPLY:
        raise ConfigError(f"{where}.apply = {apply!r}: expected one of {', '.join(APPLY)}")
    dist = raw.get("dist", "values" if "values" in raw else "uniform")
    if dist not in DISTS:
        raise ConfigError(f"{where}.dist = {dist!r}: expected one of {', '.join(DISTS)}")
    allowed = _ALLOWED[dist]
    for k in sorted(set(raw) - allowed - {"dist", "apply"}):
        raise ConfigError(f"{where}.{k}: does not apply to dist = {dist!r} (it takes "
                          f"{', '.join(sorted(allowed))})")
    if dist == "values":
        values = raw.get("values")
        if not isinstance(values, list) or not values:
            raise ConfigError(f"{where}.values = {values!r}: expected a non-empty list")
        seen: set[str] = set()
        for i, v in enumerate(values):
            text = json.dumps(v, sort_keys=True)
            if text in seen:
                raise ConfigError(f"{where}.values[{i}] = {v!r}: listed twice")
            seen.add(text)
            if _is_number(v) and not math.isfinite(float(v)):
                raise ConfigError(f"{where}.values[{i}] = {v!r}: expected a finite number")
            if apply != "set" and not _is_number(v):
                raise ConfigError(f"{where}.values[{i}] = {v!r}: apply = {apply!r} needs numbers")
        return Parameter(key, "values", values=tuple(values), apply=apply)
    required = _REQUIRED[dist]
    for k in required:
        if k not in raw:
            raise ConfigError(f"{where}.{k}: missing (dist = {dist!r} needs "
                              f"{', '.join(required)})")
    nums = {k: _num(where, raw, k) for k in _NUMBERS if k in raw}
    low, high = nums.get("low", -math.inf), nums.get("high", math.inf)
    if not low < high:
        raise ConfigError(f"{where}: low = {low!r} >= high = {high!r}: an empty range")
    steps = 0
    if "steps" in raw:
        steps = raw["steps"]
        if isinstance(steps, bool) or not isinstance(steps, int) or steps < 2:
            raise ConfigError(f"{where}.steps = {steps!r}: expected an integer >= 2")
    for k in ("std", "median", "sigma", "alpha", "beta"):
        if k in nums and not nums[k] > 0:
            what = "a standard deviation" if k in ("std", "sigma") else "a value"
            raise ConfigError(f"{where}.{k} = {nums[k]!r}: expected {what} > 0")
    nan = math.nan
    p = Parameter(key, dist, low=low, high=high, mean=nums.get("mean", nan),
                  std=nums.get("std", nan), mode=nums.get("mode", nan),
                  median=nums.get("median", nan), sigma=nums.get("sigma", nan),
                  alpha=nums.get("alpha", nan), beta=nums.get("beta", nan), steps=steps,
                  apply=apply)
    if dist == "normal":
        norm = stats.norm(p.mean, p.std)
        if not float(norm.cdf(high) - norm.cdf(low)) > 1e-9:
            raise ConfigError(
                f"{where}: [low, high] = [{low!r}, {high!r}] holds no probability of "
                f"normal(mean = {p.mean!r}, std = {p.std!r}): an impossible range"
            )
    elif dist == "triangular" and not low <= p.mode <= high:
        raise ConfigError(f"{where}.mode = {p.mode!r}: expected low <= mode <= high")
    elif dist == "loguniform" and not low > 0:
        raise ConfigError(f"{where}.low = {low!r}: dist = 'loguniform' needs 0 < low")
    return p


# ---------------------------------------------------------------- designs


@dataclass(frozen=True)
class Design:
    """A campaign's design: unit points ``u`` (runs, d) and the drawn values per run."""

    u: NDArray[np.float64]
    values: list[tuple[Any, ...]]

    def discrepancy(self) -> float | None:
        """The centred L2 discrepancy of ``u`` (``qmc.discrepancy``); None if not defined.

        None without varied parameters and for more than ``MAX_DISCREPANCY_RUNS`` runs.
        """
        n, d = self.u.shape
        if d == 0 or n == 0 or n > MAX_DISCREPANCY_RUNS:
            return None
        return float(qmc.discrepancy(np.clip(self.u, 0.0, 1.0), method="CD"))


def _power_of_two(method: str, n: int) -> None:
    if n & (n - 1):
        lower = 1 << (n.bit_length() - 1)
        raise ConfigError(f"sampling.n = {n}: method = {method!r} needs a power of two "
                          f"(its balance properties hold only then), such as {lower} or "
                          f"{2 * lower}")


def unit_points(method: str, n: int, d: int, seed: int, *, optimization: str | None = None,
                levels: int = 4) -> NDArray[np.float64]:
    """The unit points of a random or quasi-random design: (runs, d) in the open cube.

    ``n`` is the number of runs, except for ``saltelli`` (base points; ``n·(d + 2)`` runs)
    and ``morris`` (trajectories; ``n·(d + 1)`` runs).
    """
    rng = np.random.Generator(np.random.PCG64(seed))
    if method == "monte_carlo":
        u: NDArray[np.float64] = rng.random((n, d))
    elif method == "lhs":
        u = qmc.LatinHypercube(d, optimization=optimization, rng=rng).random(n)
    elif method == "sobol":
        _power_of_two(method, n)
        u = qmc.Sobol(d, scramble=True, rng=rng).random(n)
    elif method == "halton":
        u = qmc.Halton(d, scramble=True, rng=rng).random(n)
    elif method == "saltelli":
        _power_of_two(method, n)
        from SALib.sample import sobol as saltelli

        u = saltelli.sample(_unit_problem(d), n, calc_second_order=False, scramble=True,
                            seed=seed)
    elif method == "morris":
        from SALib.sample import morris

        grid = morris.sample(_unit_problem(d), n, num_levels=levels, seed=seed)
        u = (np.rint(grid * (levels - 1)) + 0.5) / levels  # level i -> stratum centre
    else:
        raise ConfigError(f"sampling.method = {method!r}: expected one of "
                          f"{', '.join(m for m in METHODS if m != 'grid')} here")
    return np.asarray(np.clip(u, _EPS, 1.0 - _EPS), dtype=np.float64)


def _unit_problem(d: int) -> dict[str, Any]:
    """SALib's problem of ``d`` inputs on [0, 1]: the design is mapped through the ppfs after."""
    return {"num_vars": d, "names": [f"u{j}" for j in range(d)], "bounds": [[0.0, 1.0]] * d}


def design(method: str, params: Sequence[Parameter], *, n: int = 0, seed: int = 0,
           optimization: str | None = None, levels: int = 4) -> Design:
    """The design of ``method`` and the drawn values ``x`` (before ``apply``), in run order."""
    if method == "grid":
        lists = [p.grid_values() for p in params]
        total = math.prod(len(v) for v in lists)
        if total > MAX_RUNS:
            raise ConfigError(f"sampling.method = 'grid': {total} runs (at most {MAX_RUNS})")
        cells = list(itertools.product(*(range(len(v)) for v in lists)))
        u = (np.array(cells, dtype=float).reshape(total, len(lists)) + 0.5) / \
            np.array([len(v) for v in lists], dtype=float)
        return Design(u, [tuple(lists[j][i] for j, i in enumerate(c)) for c in cells])
    total = runs_of(method, n, len(params))
    if total > MAX_RUNS:
        raise ConfigError(f"sampling.n = {n}: method = {method!r} makes {total} runs "
                          f"(at most {MAX_RUNS})")
    u = unit_points(method, n, len(params), seed, optimization=optimization, levels=levels)
    columns = [p.from_unit(u[:, j]) for j, p in enumerate(params)]
    return Design(u, [tuple(col[i] for col in columns) for i in range(u.shape[0])])


def runs_of(method: str, n: int, d: int) -> int:
    """The number of runs of a random or quasi-random design of size ``n`` in ``d`` inputs."""
    if method == "saltelli":
        return n * (d + 2)
    if method == "morris":
        return n * (d + 1)
    return n
