"""Campaign configuration (``SWEEP.toml``): validate it and expand it into runs.

Example::

    name = "payload"
    base = "demo_computed_torque"      # a RUN.toml: path (relative to this file),
                                       # a name from gateway/configs, or an inline [base]
    controller_model = "nominal"       # the controller's model keeps the base values
                                       # ("plant": it is given the varied ones)
    unset = ["backend_options.fmi"]    # keys removed from the base
    [override]                         # fixed changes to the base, for every run
    backend = "sim"
    duration = 0.4
    [sampling]
    method = "lhs"                     # grid | lhs | sobol | halton | monte_carlo
    n = 200                            #   | saltelli | morris (see sampling.py)
    seed = 7
    optimization = "random-cd"         # lhs only: lower the discrepancy
    [parameters]
    "plant.m[6]" = { low = 0.0, high = 5.0 }        # payload, kg
    "controller.kp" = { values = [200.0, 400.0] }   # 1/s²
    [parameters."plant.a[2]"]                       # a DH tolerance, m
    dist = "normal"
    mean = 0.0
    std = 1e-4
    low = -3e-4
    high = 3e-4
    apply = "add"                                   # to the robot file's a[2]
    [criteria]
    max_error = 1e-3                   # rad: max_error <= 1e-3
    "max_torque[2]" = { max = 150.0 }  # N·m
    settling_time = 0.3                # s
    [metrics]
    settling_band = 1e-3               # rad
    [execution]
    workers = 2                        # LocalCluster on 127.0.0.1 (default: the cores)
    # scheduler = "tcp://10.0.0.5:8786"  # or an existing Dask cluster
    chunk = "auto"                     # runs per Dask task
    run_timeout = "auto"               # wall-clock s per run (auto: 60 + 20 per sim s)
    [output]
    dir = "build/sweeps/payload"
    timeseries = false
    junit = true
    html = true

Varied keys (``[parameters]``):

``plant.<name>``
    A parameter of the simulated arm, by its FMU variable name (``m[6]``,
    ``I_zz[6]``, ``B[1]``, ``Tc_pos[3]``, ``a[2]``, ``d[4]``, ``alpha[3]``,
    ``gravity_z``, ``v_friction`` …, see ``models/params.py`` ``param_table()``;
    joints count from 1). The nominal value is the robot file's, or the base's
    ``backend_options.parameters``.
``<RUN.toml key>``
    Any input of the run configuration as a dotted path, arrays indexed from 1 as
    joints are and as the configuration's own messages count: ``controller.kp`` (all
    joints), ``controller.kd[3]`` (joint 3), ``trajectory.durations[1]`` (the first
    segment), ``trajectory.points[2][4]`` (joint 4 of the second point),
    ``trajectory.points`` (whole paths as values), ``limits.tau_max[2]``, ``robot``,
    ``settle``, ``duration``.

Sensitivity analysis (``[analysis]``, see ``sensitivity.py``)::

    [sampling]
    method = "saltelli"                # or "morris" for sensitivity = "morris"
    n = 256                            # base points: 256·(parameters + 2) runs
    seed = 1
    [analysis]
    sensitivity = "sobol"              # first-order and total Sobol indices
    conf_level = 0.95                  # of the bootstrap confidence intervals
    resamples = 100

An analysis whose design does not match (Sobol indices from a grid or a Latin
hypercube) is refused, naming both.

Everything is checked before a run starts, and the message names the key:
unknown keys, parameters and metrics, empty or impossible ranges, ranges that
reach outside a parameter's physical domain (a negative mass or gain), and every
expanded run's configuration (``parse_run_config``).
"""

from __future__ import annotations

import copy
import functools
import hashlib
import json
import math
import re
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from functools import cached_property
from importlib import metadata
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from armcosim.models.errors import RobotFileError
from armcosim.models.params import param_table, robot_params
from armcosim.models.robot import N_JOINTS, RobotSpec, load_robot_spec

from .. import config as run_config
from ..checks import Checker, ConfigFileError, parse_toml, read_config_text
from ..errors import ConfigError
from .metrics import DEFAULT_SETTLING_BAND, Criterion, parse_criteria
from .sampling import METHODS, OPTIMIZATIONS, Design, Parameter, design, parse_parameter

SWEEP_KEYS = {"name", "base", "override", "unset", "controller_model", "sampling",
              "parameters", "criteria", "metrics", "analysis", "execution", "output"}
SAMPLING_KEYS = {"method", "n", "seed", "optimization", "levels"}
ANALYSIS_KEYS = {"sensitivity", "conf_level", "resamples"}
#: the design each sensitivity method needs
SENSITIVITY_DESIGN = {"sobol": "saltelli", "morris": "morris"}
METRICS_KEYS = {"settling_band"}
EXECUTION_KEYS = {"workers", "scheduler", "chunk", "run_timeout"}
OUTPUT_KEYS = {"dir", "timeseries", "junit", "html"}
CONTROLLER_MODELS = ("nominal", "plant")

#: RUN.toml inputs a campaign may vary: top-level scalars and the tables' keys
#: (None: any key). ``name`` and ``output`` are the campaign's.
RUN_SCHEMA: dict[str, set[str] | None] = {
    "robot": set(), "backend": set(), "duration": set(), "settle": set(),
    "rates": run_config.RATE_KEYS, "trajectory": run_config.TRAJECTORY_KEYS,
    "controller": run_config.CONTROLLER_KEYS, "limits": run_config.LIMIT_KEYS,
    "backend_options": None,
}

_PARAM_NAMES = {info.name: info for info in param_table()}
_PARAM_NAME = re.compile(r"^([A-Za-z_]+)(?:\[\d\])?$")
# physical domains of model parameters, by base name
_PLANT_DOMAIN = {"m": ">=0", "I_xx": ">=0", "I_yy": ">=0", "I_zz": ">=0", "Jm": ">=0",
                 "B": ">=0", "Tc_pos": ">=0", "Tc_neg": "<=0", "G": "!=0", "v_friction": ">=0",
                 "k_stop": ">=0", "d_stop": ">=0"}
# domains of run inputs, by path without indices
_RUN_DOMAIN = {"controller.kp": ">=0", "controller.ki": ">=0", "controller.kd": ">=0",
               "controller.kff": ">=0", "controller.i_max": ">0", "rates.servo_hz": ">0",
               "rates.path_hz": ">0", "trajectory.durations": ">=0", "trajectory.vmax": ">0",
               "trajectory.amax": ">0",
               "settle": ">=0", "duration": ">0", "limits.tau_max": ">0",
               "limits.qd_max": ">0", "limits.stop_deceleration": ">0",
               "limits.tracking_error_max": ">0", "backend_options.h_internal": ">0"}
_SEGMENT = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)$")
_SCHEDULER = re.compile(r"^(tcp|tls)://[^\s/]+:\d+$")
_NAME = re.compile(r"^[A-Za-z0-9_-]+$")
_T = TypeVar("_T")
CONFIGS_DIR = Path(__file__).resolve().parent.parent / "configs"


@dataclass(frozen=True)
class RunSpec:
    """One run of a campaign: everything a worker needs, and nothing else.

    Attributes
    ----------
    run_id:
        Hash of the run's inputs (see :func:`run_hash`): the key of resumption.
    index, name:
        Position in the campaign (from 0) and the run's name (``<campaign>-0007``).
    run:
        The run's complete ``RUN.toml`` data (base, override and varied values).
    config:
        The same, validated (``parse_run_config``), as the worker uses it.
    plant:
        Model parameters of the simulated arm by FMU variable name (absolute values).
    inputs:
        The varied keys and their values in this run (after ``apply``).
    controller_model:
        ``"nominal"`` or ``"plant"`` (see the module docstring).
    settling_band:
        Band of ``settling_time``, rad or m.
    timeseries:
        Whether the worker returns the recorded time series.
    backend_key:
        Runs with the same key share a worker's backend (reset between runs).
    """

    run_id: str
    index: int
    name: str
    run: dict[str, Any]
    config: run_config.RunConfig
    plant: dict[str, float]
    inputs: dict[str, Any]
    controller_model: str
    settling_band: float
    timeseries: bool
    backend_key: str
    run_timeout: float | None = None  # s of wall-clock; None: derived (runner.run_timeout)


@dataclass(frozen=True)
class Campaign:
    """A validated campaign and its expanded runs."""

    name: str
    source: str
    base: dict[str, Any]
    parameters: tuple[Parameter, ...]
    method: str
    n: int
    seed: int
    criteria: tuple[Criterion, ...]
    settling_band: float
    controller_model: str
    workers: int | None
    scheduler: str | None
    chunk: int | None
    output_dir: Path
    timeseries: bool
    junit: bool
    html: bool
    runs: tuple[RunSpec, ...]
    design: Design = field(compare=False, repr=False,
                           default_factory=lambda: Design(np.empty((0, 0)), []))
    optimization: str | None = None
    levels: int = 4
    analysis: Analysis | None = None
    run_timeout: float | None = None  # s of wall-clock per run; None: derived per run
    size: int = 0  # sampling.n as given (saltelli: base points, morris: trajectories)

    @cached_property
    def discrepancy(self) -> float | None:
        """The centred discrepancy of the design's unit points (``qmc.discrepancy``)."""
        return self.design.discrepancy()

    def describe(self) -> dict[str, Any]:
        """The campaign as JSON-able data (stored with the results)."""
        sampling: dict[str, Any] = {"method": self.method, "discrepancy": self.discrepancy,
                                    "discrepancy_kind": "centred L2 (scipy.stats.qmc)"}
        if self.method != "grid":
            sampling |= {"n": self.size, "runs": len(self.runs), "seed": self.seed}
        if self.optimization:
            sampling["optimization"] = self.optimization
        if self.method == "morris":
            sampling["levels"] = self.levels
        return {
            "name": self.name, "source": self.source, "method": self.method, "n": len(self.runs),
            "seed": self.seed, "sampling": sampling, "controller_model": self.controller_model,
            "settling_band": self.settling_band,
            "parameters": [_describe_parameter(p) for p in self.parameters],
            "criteria": [str(c) for c in self.criteria],
            "analysis": None if self.analysis is None else {
                "sensitivity": self.analysis.method, "conf_level": self.analysis.conf_level,
                "resamples": self.analysis.resamples},
            "run_timeout": self.run_timeout, "base": self.base,
        }


@dataclass(frozen=True)
class Analysis:
    """``[analysis]``: a global sensitivity analysis of every metric (SALib)."""

    method: str  # "sobol" (Saltelli design) or "morris" (elementary effects)
    conf_level: float = 0.95
    resamples: int = 100  # bootstrap resamples of the confidence intervals


def _describe_parameter(p: Parameter) -> dict[str, Any]:
    out: dict[str, Any] = {"key": p.key, "dist": p.dist, "apply": p.apply}
    if p.values:
        out["values"] = list(p.values)
    for name in ("low", "high", "mean", "std", "mode", "median", "sigma", "alpha", "beta"):
        v = getattr(p, name)
        if math.isfinite(v):
            out[name] = v
    if p.steps:
        out["steps"] = p.steps
    return out


def load_campaign(path: Path, *, output_dir: Path | None = None,
                  timeseries: bool | None = None) -> Campaign:
    """Read and validate a ``SWEEP.toml`` file and expand its runs."""
    data = parse_toml(read_config_text(path, "a campaign (SWEEP.toml)"), path)
    return parse_campaign(data, default_name=path.stem, source=str(path),
                          directory=path.parent, output_dir=output_dir, timeseries=timeseries)


class _Problems:
    """Every problem of a campaign file: the sections are checked independently and
    each one's first problem is kept, so one pass reports them all."""

    def __init__(self, source: str) -> None:
        self.source = source
        self.messages: list[str] = []

    def check(self, fn: Callable[..., _T], *args: Any) -> _T | None:
        """``fn(*args)``, or ``None`` after noting the :class:`ConfigError` it raised."""
        try:
            return fn(*args)
        except ConfigError as err:
            if isinstance(err, ConfigFileError) and len(err.problems) > 1:
                self.messages.extend(str(p) for p in err.problems)
            else:
                self.messages.append(str(err))
            return None

    def done(self) -> None:
        """Raise one :class:`ConfigError` listing every problem, if there is any."""
        if len(self.messages) == 1:
            raise ConfigError(self.messages[0])
        if self.messages:
            lines = "\n".join(f"  {m}" for m in self.messages)
            raise ConfigError(f"{self.source or 'campaign'}: {len(self.messages)} "
                              f"problems\n{lines}")


def parse_campaign(data: dict[str, Any], *, default_name: str = "sweep", source: str = "",
                   directory: Path = Path(), output_dir: Path | None = None,
                   timeseries: bool | None = None) -> Campaign:
    """Validate a parsed campaign (see the module docstring) and expand its runs.

    Every section is checked before any is used, so a file with several mistakes gets
    them all in one message; the runs are expanded only from a file without one.
    """
    problems = _Problems(source)
    problems.check(_known, "", data, SWEEP_KEYS)
    name = data.get("name", default_name)
    if not isinstance(name, str) or not _NAME.match(name):
        problems.messages.append(f"name = {name!r}: expected letters, digits, '_' or '-'")
        name = default_name
    base = problems.check(_base, data, directory)
    model = data.get("controller_model", "nominal")
    if model not in CONTROLLER_MODELS:
        problems.messages.append(
            f"controller_model = {model!r}: expected 'nominal' or 'plant'")
    sampling = problems.check(_sampling, data)
    analysis = None
    if sampling is not None:
        analysis = problems.check(_analysis, problems.check(_table, data, "analysis") or {},
                                  sampling.method)
    params = tuple(p for k, v in _flatten(problems.check(_table, data, "parameters") or {})
                   if (p := problems.check(_parameter, k, v)) is not None)
    problems.check(_check_overlaps, params)
    criteria = problems.check(parse_criteria, data.get("criteria"))
    band = problems.check(_metrics, data)
    execution = problems.check(_execution, data)
    out = problems.check(_output, data, name, timeseries)
    if analysis is not None:
        problems.check(_analysis_inputs, analysis, params)
    problems.done()
    # done() raised unless every section gave its value
    assert base is not None and sampling is not None and criteria is not None
    assert band is not None and execution is not None and out is not None
    workers, scheduler, run_timeout, chunk = execution
    flags, out_dir = out
    method, n, seed = sampling.method, sampling.n, sampling.seed
    plan = design(method, params, n=n, seed=seed, optimization=sampling.optimization,
                  levels=sampling.levels)
    runs = _expand(name, base, params, plan, 0 if method == "grid" else len(plan.values),
                   model, band, flags["timeseries"], run_timeout)
    return Campaign(
        name=name, source=source, base=base, parameters=params, method=method, n=len(runs),
        seed=seed, criteria=criteria, settling_band=band, controller_model=model,
        workers=workers, scheduler=scheduler, chunk=chunk,
        output_dir=output_dir if output_dir is not None else Path(out_dir),
        timeseries=flags["timeseries"], junit=flags["junit"], html=flags["html"],
        runs=tuple(runs), design=plan, optimization=sampling.optimization,
        levels=sampling.levels, analysis=analysis, run_timeout=run_timeout, size=n,
    )


@dataclass(frozen=True)
class _Sampling:
    method: str
    n: int
    seed: int
    optimization: str | None
    levels: int


def _sampling(data: dict[str, Any]) -> _Sampling:
    """Validate ``[sampling]``."""
    sampling = _table(data, "sampling")
    _known("sampling", sampling, SAMPLING_KEYS)
    method = sampling.get("method", "grid")
    if method not in METHODS:
        raise ConfigError(f"sampling.method = {method!r}: expected one of {', '.join(METHODS)}")
    n, seed = 0, 0
    if method == "grid":
        for key in ("n", "seed", "optimization"):
            if key in sampling:
                raise ConfigError(f"sampling.{key}: a grid has no {key} (its size is the "
                                  "product of the parameters' values)")
    else:
        n_raw = sampling.get("n")
        what = {"saltelli": "the number of base points (runs: n·(parameters + 2))",
                "morris": "the number of trajectories (runs: n·(parameters + 1))"}.get(
                    method, "the number of runs")
        if isinstance(n_raw, bool) or not isinstance(n_raw, int) or not 1 <= n_raw <= 1_000_000:
            raise ConfigError(f"sampling.n = {n_raw!r}: expected {what}, 1..1000000")
        n = n_raw
        seed_raw = sampling.get("seed")
        if isinstance(seed_raw, bool) or not isinstance(seed_raw, int) or seed_raw < 0:
            raise ConfigError(f"sampling.seed = {seed_raw!r}: expected an integer >= 0 "
                              f"(method = {method!r} draws random numbers)")
        seed = seed_raw
    optimization = sampling.get("optimization")
    if optimization is not None:
        if method != "lhs":  # it would reorder a sequence: no extension, no balance
            raise ConfigError(f"sampling.optimization: method = {method!r} has none "
                              "(only lhs does; sobol and halton keep their sequence)")
        if optimization not in OPTIMIZATIONS:
            raise ConfigError(f"sampling.optimization = {optimization!r}: expected one of "
                              f"{', '.join(OPTIMIZATIONS)}")
    levels = sampling.get("levels", 4)
    if "levels" in sampling and method != "morris":
        raise ConfigError(f"sampling.levels: only method = 'morris' has levels (this is "
                          f"{method!r})")
    if isinstance(levels, bool) or not isinstance(levels, int) or not 2 <= levels <= 100 \
            or levels % 2:
        raise ConfigError(f"sampling.levels = {levels!r}: expected an even integer 2..100 "
                          "(Morris grid levels)")
    return _Sampling(method, n, seed, optimization, levels)


def _parameter(key: str, raw: Any) -> Parameter:
    """One validated ``[parameters]`` entry whose key names a run input."""
    p = parse_parameter(key, raw)
    _check_key(p)
    return p


def _metrics(data: dict[str, Any]) -> float:
    """Validate ``[metrics]``; returns the settling band (rad or m)."""
    metrics = _table(data, "metrics")
    _known("metrics", metrics, METRICS_KEYS)
    band = metrics.get("settling_band", DEFAULT_SETTLING_BAND)
    if isinstance(band, bool) or not isinstance(band, int | float) or not 0 < band < math.inf:
        raise ConfigError(f"metrics.settling_band = {band!r}: expected a band > 0 (rad or m)")
    return float(band)


def _execution(data: dict[str, Any]) -> tuple[int | None, str | None, float | None, int | None]:
    """Validate ``[execution]``: workers, scheduler, run timeout (s), chunk (None: auto)."""
    execution = _table(data, "execution")
    _known("execution", execution, EXECUTION_KEYS)
    workers = execution.get("workers")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or workers < 1):
        raise ConfigError(f"execution.workers = {workers!r}: expected an integer >= 1")
    scheduler = execution.get("scheduler")
    if scheduler is not None:
        check_scheduler("execution.scheduler", scheduler)
    run_timeout = execution.get("run_timeout", "auto")
    if run_timeout != "auto" and (isinstance(run_timeout, bool) or
                                  not isinstance(run_timeout, int | float) or
                                  not 0 < run_timeout < math.inf):
        raise ConfigError(f"execution.run_timeout = {run_timeout!r}: expected 'auto' or a "
                          "wall-clock time > 0 per run, s")
    chunk = execution.get("chunk", "auto")
    if chunk != "auto" and (isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1):
        raise ConfigError(f"execution.chunk = {chunk!r}: expected 'auto' or an integer >= 1")
    return (workers, scheduler, None if run_timeout == "auto" else float(run_timeout),
            None if chunk == "auto" else int(chunk))


def _output(data: dict[str, Any], name: str,
            timeseries: bool | None) -> tuple[dict[str, bool], str]:
    """Validate ``[output]``: the flags and the output folder."""
    out = _table(data, "output")
    _known("output", out, OUTPUT_KEYS)
    flags = {}
    for key, default in (("timeseries", False), ("junit", True), ("html", True)):
        v = out.get(key, default)
        if not isinstance(v, bool):
            raise ConfigError(f"output.{key} = {v!r}: expected true or false")
        flags[key] = v
    if timeseries is not None:
        flags["timeseries"] = timeseries
    out_dir = out.get("dir", f"build/sweeps/{name}")
    if not isinstance(out_dir, str) or not out_dir:
        raise ConfigError(f"output.dir = {out_dir!r}: expected a path")
    return flags, out_dir


def _analysis_inputs(analysis: Analysis, params: tuple[Parameter, ...]) -> None:
    """An analysis needs varied parameters, and numbers to vary."""
    if not params:
        raise ConfigError(f"analysis.sensitivity = {analysis.method!r}: the campaign "
                          "varies no parameter")
    for p in params:
        if p.dist == "values" and not all(_is_number(v) for v in p.values):
            raise ConfigError(f"analysis.sensitivity = {analysis.method!r}: {p.where} "
                              "takes values that are not numbers")


def _analysis(table: dict[str, Any], method: str) -> Analysis | None:
    """Validate ``[analysis]``; its sensitivity method must match the design."""
    _known("analysis", table, ANALYSIS_KEYS)
    if not table:
        return None
    how = table.get("sensitivity")
    if how not in SENSITIVITY_DESIGN:
        raise ConfigError(f"analysis.sensitivity = {how!r}: expected one of "
                          f"{', '.join(SENSITIVITY_DESIGN)}")
    needed = SENSITIVITY_DESIGN[how]
    if method != needed:
        what = {"sobol": "Sobol' indices", "morris": "Morris elementary effects"}[how]
        raise ConfigError(f"analysis.sensitivity = {how!r} with sampling.method = {method!r}: "
                          f"{what} need sampling.method = {needed!r} (a design made for them)")
    conf = table.get("conf_level", 0.95)
    if isinstance(conf, bool) or not isinstance(conf, int | float) or not 0 < conf < 1:
        raise ConfigError(f"analysis.conf_level = {conf!r}: expected a probability in (0, 1)")
    resamples = table.get("resamples", 100)
    if isinstance(resamples, bool) or not isinstance(resamples, int) or \
            not 10 <= resamples <= 10_000:
        raise ConfigError(f"analysis.resamples = {resamples!r}: expected an integer "
                          "10..10000 (bootstrap resamples)")
    return Analysis(how, float(conf), resamples)


def check_scheduler(where: str, address: Any) -> str:
    """Validate a Dask scheduler address ``tcp://HOST:PORT`` (or ``tls://``)."""
    if not isinstance(address, str) or not _SCHEDULER.match(address):
        raise ConfigError(f"{where} = {address!r}: expected a scheduler address "
                          "tcp://HOST:PORT")
    return address


# ---------------------------------------------------------------- the base run


def _base(data: dict[str, Any], directory: Path) -> dict[str, Any]:
    raw = data.get("base")
    if isinstance(raw, dict):
        base = copy.deepcopy(raw)
    elif isinstance(raw, str) and raw:
        path = directory / raw
        if not path.exists() and "/" not in raw and not raw.endswith(".toml"):
            path = CONFIGS_DIR / f"{raw}.toml"
        try:
            base = parse_toml(read_config_text(path, "a run configuration"), path)
        except ConfigError as err:
            raise ConfigError(f"base = {raw!r}: {err}") from err
    else:
        raise ConfigError(f"base = {raw!r}: expected the path of a RUN.toml, the name of a "
                          "shipped configuration or an inline [base] table")
    base.pop("output", None)
    base.pop("name", None)
    override = _table(data, "override")
    for key, value in override.items():
        if "." in key or "[" in key:
            _set_path(base, _tokens(f'override."{key}"', key), copy.deepcopy(value),
                      f'override."{key}"')
        else:
            _merge(base, key, copy.deepcopy(value))
    unset = data.get("unset", [])
    if not isinstance(unset, list) or not all(isinstance(u, str) for u in unset):
        raise ConfigError(f"unset = {unset!r}: expected a list of dotted keys")
    for i, key in enumerate(unset, start=1):  # indices in messages count from 1
        tokens = _tokens(f"unset[{i}]", key)
        parent = base
        for tok in tokens[:-1]:
            parent = parent.get(tok) if isinstance(parent, dict) else None  # type: ignore[assignment]
        if not isinstance(parent, dict) or tokens[-1] not in parent:
            raise ConfigError(f"unset[{i}] = {key!r}: the base has no such key")
        del parent[tokens[-1]]
    try:
        run_config.parse_run_config(copy.deepcopy(base), default_name="base")
    except ConfigError as err:
        raise ConfigError(f"base (after override and unset): {err}") from err
    return base


def _merge(target: dict[str, Any], key: str, value: Any) -> None:
    if isinstance(value, dict) and isinstance(target.get(key), dict):
        for k, v in value.items():
            _merge(target[key], k, v)
    else:
        target[key] = value


# ---------------------------------------------------------------- keys and paths


def _tokens(where: str, key: str) -> list[str | int]:
    """``"trajectory.points[2][4]"`` -> ``["trajectory", "points", 1, 3]``.

    Indices in a key count from 1, as joints, the robot's parameter names
    (``plant.m[6]``) and the run configuration's own messages do; the tokens are the
    0-based positions in the parsed TOML arrays.
    """
    out: list[str | int] = []
    for seg in key.split("."):
        m = _SEGMENT.match(seg)
        if m is None:
            raise ConfigError(f"{where}: {key!r} is not a dotted key (like controller.kp[2])")
        out.append(m.group(1))
        for i in re.findall(r"\[(\d+)\]", m.group(2)):
            if int(i) == 0:
                raise ConfigError(f"{where}: index [0] in {key!r}: indices count from 1 "
                                  "(joint 1 is [1]), as in the run configuration's messages")
            out.append(int(i) - 1)
    return out


def _check_key(p: Parameter) -> None:
    if p.key.startswith("plant."):
        name = p.key[len("plant."):]
        if name not in _PARAM_NAMES:
            m = _PARAM_NAME.match(name)
            hint = ""
            if m and any(n.startswith(m.group(1) + "[") for n in _PARAM_NAMES):
                hint = f" (joints count from 1 to {N_JOINTS})"
            raise ConfigError(f"{p.where}: unknown model parameter {name!r}{hint}; expected an "
                              "FMU parameter name like m[6], I_zz[6], B[1], a[2], gravity_z")
        return
    tokens = _tokens(p.where, p.key)
    head = tokens[0]
    if not isinstance(head, str) or head not in RUN_SCHEMA:
        raise ConfigError(f"{p.where}: {head!r} is not a run input (expected plant.<name> or "
                          f"one of {', '.join(sorted(RUN_SCHEMA))})")
    keys = RUN_SCHEMA[head]
    if keys:
        if len(tokens) < 2 or not isinstance(tokens[1], str):
            raise ConfigError(f"{p.where}: name a key of [{head}] ({', '.join(sorted(keys))})")
        if tokens[1] not in keys:
            raise ConfigError(f"{p.where}: {head}.{tokens[1]} is not a key of [{head}] "
                              f"(expected one of {', '.join(sorted(keys))})")
    elif keys is not None and len(tokens) > 1:
        raise ConfigError(f"{p.where}: {head} is a single value")


def _check_overlaps(params: tuple[Parameter, ...]) -> None:
    paths = [(p, _tokens(p.where, p.key) if not p.key.startswith("plant.") else [p.key])
             for p in params]
    for i, (p, a) in enumerate(paths):
        for q, b in paths[i + 1:]:
            k = min(len(a), len(b))
            if a[:k] == b[:k]:
                raise ConfigError(f"{q.where}: overlaps {p.where} (vary each input once)")


def _get_path(data: dict[str, Any], tokens: list[str | int], where: str) -> Any:
    node: Any = data
    for tok in tokens:
        if isinstance(tok, int):
            if _is_number(node):
                node = [node] * N_JOINTS
            if not isinstance(node, list) or tok >= len(node):
                raise ConfigError(f"{where}: index [{tok + 1}] is outside the base value "
                                  f"{node!r} (indices count from 1)")
            node = node[tok]
        else:
            if not isinstance(node, dict) or tok not in node:
                raise ConfigError(f"{where}: the base configuration has no {tok!r} here; "
                                  "set it in [override] to vary it relative to a nominal")
            node = node[tok]
    return node


def _set_path(node: Any, tokens: list[str | int], value: Any, where: str) -> None:
    """Set ``value`` at ``tokens``; create missing tables, expand a number to 6 per joint."""
    tok, rest = tokens[0], tokens[1:]
    if isinstance(tok, int):
        if not isinstance(node, list) or tok >= len(node):
            raise ConfigError(f"{where}: index [{tok + 1}] is outside the base value "
                              f"{node!r} (indices count from 1)")
        if not rest:
            node[tok] = value
            return
        child = node[tok]
    else:
        if not isinstance(node, dict):
            raise ConfigError(f"{where}: {node!r} has no key {tok!r}")
        if not rest:
            node[tok] = value
            return
        child = node.get(tok)
        if child is None and isinstance(rest[0], str):
            child = node[tok] = {}
    if isinstance(rest[0], int):
        if _is_number(child):
            child = [child] * N_JOINTS
            node[tok] = child
        if not isinstance(child, list):
            raise ConfigError(f"{where}: the base has no array at {tok!r} to index "
                              "(set one in [override])")
    elif not isinstance(child, dict):
        raise ConfigError(f"{where}: {tok} = {child!r} is not a table")
    _set_path(child, rest, value, where)


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _domain_ok(rule: str, lo: float, hi: float) -> bool:
    if rule == ">=0":
        return lo >= 0
    if rule == ">0":
        return lo > 0
    if rule == "<=0":
        return hi <= 0
    return not lo <= 0 <= hi  # "!=0"


def _domain_text(rule: str) -> str:
    return {">=0": ">= 0", ">0": "> 0", "<=0": "<= 0", "!=0": "!= 0"}[rule]


def _rule(p: Parameter) -> str | None:
    if p.key.startswith("plant."):
        m = _PARAM_NAME.match(p.key[len("plant."):])
        return _PLANT_DOMAIN.get(m.group(1)) if m else None
    path = ".".join(t for t in _tokens(p.where, p.key) if isinstance(t, str))
    return _RUN_DOMAIN.get(path)


def _applied(p: Parameter, x: Any, nominal: Any) -> Any:
    if p.apply == "set":
        return x
    if not _is_number(nominal):
        raise ConfigError(f"{p.where}: apply = {p.apply!r} needs a numeric nominal value, the "
                          f"base has {nominal!r}")
    return float(nominal) + float(x) if p.apply == "add" else float(nominal) * float(x)


def _check_support(p: Parameter, nominal: Any, checked: set[tuple[str, Any]]) -> None:
    rule = _rule(p)
    if rule is None or (p.key, json.dumps(nominal)) in checked:
        return
    checked.add((p.key, json.dumps(nominal)))
    lo, hi = p.support()
    if math.isnan(lo):
        return
    if p.apply != "set":
        a, b = _applied(p, lo, nominal), _applied(p, hi, nominal)
        lo, hi = min(a, b), max(a, b)
    if not _domain_ok(rule, lo, hi):
        how = "" if p.apply == "set" else f" (apply = {p.apply!r} to the nominal {nominal!r})"
        raise ConfigError(f"{p.where}: the values range over [{lo:.6g}, {hi:.6g}]{how}, but "
                          f"{p.key} must be {_domain_text(rule)}: an impossible range")


# ---------------------------------------------------------------- expansion


@functools.cache  # read once: importlib.metadata parses the package's METADATA (~3 ms)
def _version() -> str:
    try:
        return metadata.version("armcosim")
    except metadata.PackageNotFoundError:
        return "unknown"


def run_hash(run: dict[str, Any], plant: dict[str, float], controller_model: str,
             settling_band: float) -> str:
    """The hash of a run's inputs: same inputs, same hash (resumption skips it)."""
    payload = {"campaign_format": 1, "armcosim": _version(),
               "run": {k: v for k, v in run.items() if k != "name"},
               "plant": plant, "controller_model": controller_model,
               "settling_band": settling_band}
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def _backend_key(run: dict[str, Any]) -> str:
    options = {k: v for k, v in run.get("backend_options", {}).items() if k != "parameters"}
    payload = [run.get("robot"), run.get("backend", "fmu"), run.get("rates", {}), options]
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()[:16]


def _check_resettable(name: str) -> None:
    from ..backends import backend_class
    from ..errors import BackendNotAvailableError

    try:
        cls = backend_class(name)
    except BackendNotAvailableError as err:
        raise ConfigError(f"backend = {name!r}: {err}") from err
    if not callable(getattr(cls, "reset", None)):
        raise ConfigError(f"backend = {name!r}: it cannot be reset between runs (no reset()); "
                          "a campaign runs on a simulated backend (sim, fmu)")


def _expand(name: str, base: dict[str, Any], params: tuple[Parameter, ...], plan: Design,
            n: int, model: str, band: float, timeseries: bool,
            run_timeout: float | None) -> list[RunSpec]:
    run_params = [(i, p) for i, p in enumerate(params) if not p.key.startswith("plant.")]
    plant_params = [(i, p) for i, p in enumerate(params) if p.key.startswith("plant.")]
    nominal_p: dict[str, Any] = {}
    checked: set[tuple[str, Any]] = set()
    runs: list[RunSpec] = []
    seen: dict[str, int] = {}
    parsed: dict[str, run_config.RunConfig] = {}  # runs that differ only in plant values
    robots: dict[RobotSpec, RobotSpec] = {}  # equal robots -> the first (shared)
    resettable: set[str] = set()
    width = max(4, len(str(max(n, 1) - 1)))
    for index, xs in enumerate(plan.values):
        run_name = f"{name}-{index:0{width}d}"
        run = copy.deepcopy(base)
        inputs: dict[str, Any] = {}
        for i, p in run_params:
            tokens = _tokens(p.where, p.key)
            nominal = _get_path(run, tokens, p.where) if p.apply != "set" else None
            _check_support(p, nominal, checked)
            value = _applied(p, xs[i], nominal)
            _set_path(run, tokens, copy.deepcopy(value), p.where)
            inputs[p.key] = value
        run["name"] = run_name
        options = run.get("backend_options")
        plant_base = dict(options.get("parameters", {})) if isinstance(options, dict) else {}
        for key, value in plant_base.items():
            if key not in _PARAM_NAMES or not _is_number(value):
                raise ConfigError(f"backend_options.parameters.{key} = {value!r}: in a campaign, "
                                  "expected a model parameter name (param_table()) and a number")
        plant = {k: float(v) for k, v in plant_base.items()}
        robot = str(run.get("robot"))
        if plant_params and robot not in nominal_p:
            try:
                nominal_p[robot] = robot_params(load_robot_spec(robot))
            except RobotFileError as err:
                raise ConfigError(f"robot = {robot!r}: {err}") from err
        for i, p in plant_params:
            pname = p.key[len("plant."):]
            nominal = plant.get(pname, float(nominal_p[robot][_PARAM_NAMES[pname].index]))
            _check_support(p, nominal, checked)
            value = float(_applied(p, xs[i], nominal))
            plant[pname] = value
            inputs[p.key] = value
        where = ", ".join(f"{k} = {v!r}" for k, v in inputs.items()) or "the base"
        for key, value in plant.items():
            rule = _PLANT_DOMAIN.get(key.split("[")[0])
            if not math.isfinite(value) or (rule and not _domain_ok(rule, value, value)):
                raise ConfigError(f'run {run_name}: parameters."plant.{key}" = {value!r}: '
                                  f"expected a finite value {_domain_text(rule or '>=0')}")
        key = json.dumps({k: v for k, v in run.items() if k != "name"}, sort_keys=True)
        cfg = parsed.get(key)
        if cfg is None:
            try:
                cfg = run_config.parse_run_config(copy.deepcopy(run), default_name=run_name)
            except ConfigError as err:
                raise ConfigError(f"run {run_name} ({where}): {err}") from err
            # one RobotSpec object for the runs of one robot: pickle writes a shared
            # object once per Dask task, and the robot is 2/3 of a run's pickled size
            shared = robots.setdefault(cfg.robot, cfg.robot)
            if shared is not cfg.robot:
                cfg = replace(cfg, robot=shared)
            parsed[key] = cfg
        cfg = replace(cfg, name=run_name)
        if cfg.backend not in resettable:
            _check_resettable(cfg.backend)
            resettable.add(cfg.backend)
        if isinstance(options, dict):
            run["backend_options"] = {k: v for k, v in run["backend_options"].items()
                                      if k != "parameters"}
        rid = run_hash(run, plant, model, band)
        k = seen.get(rid, 0)
        seen[rid] = k + 1
        if k:  # the same inputs drawn again (discrete values): a replica, its own run
            rid = hashlib.sha256(f"{rid}#{k}".encode()).hexdigest()[:20]
        runs.append(RunSpec(run_id=rid, index=index, name=run_name, run=run, config=cfg,
                            plant=plant,
                            inputs=inputs, controller_model=model, settling_band=band,
                            timeseries=timeseries, backend_key=_backend_key(run),
                            run_timeout=run_timeout))
    return runs


# ---------------------------------------------------------------- tables


def _known(section: str, data: dict[str, Any], keys: set[str]) -> None:
    """Every unknown key of ``data`` at once, each with its nearest known key."""
    c = Checker()
    c.known(section, data, keys)
    c.done()


def _table(data: dict[str, Any], key: str) -> dict[str, Any]:
    value = data.get(key, {})
    if not isinstance(value, dict):
        raise ConfigError(f"{key} = {value!r}: expected a table [{key}]")
    return value


def _flatten(table: dict[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    """``[parameters.controller] kp = {...}`` and ``"controller.kp" = {...}`` alike."""
    from .sampling import PARAM_KEYS

    out: list[tuple[str, Any]] = []
    for key, value in table.items():
        full = f"{prefix}.{key}" if prefix else key
        if isinstance(value, dict) and value and not (set(value) & PARAM_KEYS):
            out.extend(_flatten(value, full))
        else:
            out.append((full, value))
    return out
