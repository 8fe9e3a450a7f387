"""``armcosim simulate ROBOT|FMU``: run an FMU through FMPy and record its outputs.

``ROBOT`` is a shipped robot name or a robot file (its FMU is built if needed, see
``armcosim build``); ``FMU`` is a path to any ``.fmu`` file or unzipped FMU directory.

Options: ``--fmi 2|3`` (which of the robot's FMUs), ``--interface cs|me``
(Co-Simulation with the FMU's own RK4, or Model Exchange with CVode),
``--stop-time``, ``--step`` (communication step / output interval, s),
``--tolerance`` (CVode relative tolerance), ``--param NAME=VALUE`` (repeatable:
start values of parameters and inputs, e.g. ``--param B[1]=0 --param q0[2]=0.5``),
``--input CSV`` (a ``time`` column and input columns such as ``tau[1]``, linearly
interpolated), ``--output out.csv|out.parquet`` (every output by default).

A ``.ssp`` of ``armcosim build --loop`` runs the closed loop: ``--master gauss-seidel``
(default: the gateway's order, equal to ``armcosim run``) or ``--master fmpy``
(``fmpy.ssp.simulation.simulate_ssp``, whose Jacobi order delays the torque one step);
``--param controller.kp[1]=...`` / ``arm.m[6]=...`` override its parameter sets. The
loop's container FMU (``<name>_loop.fmu``) is an FMU like any other.

Exit codes: 0 success, 1 the simulation failed (the FMU's messages are printed),
2 a usage error, naming the option and the value.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from armcosim.gateway.errors import ConfigError

HELP = "simulate a robot's FMU (or any FMU) through FMPy and write the outputs"

EXIT_OK, EXIT_FAIL = 0, 1
_SETTABLE = ("parameter", "input")


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The target and every option (see the module docstring)."""
    p.add_argument("target", metavar="ROBOT|FMU",
                   help="robot name, robot file (.toml) or FMU (.fmu file or directory)")
    p.add_argument("--fmi", choices=("2", "3"), default="3",
                   help="FMI version of a robot's FMU (default 3; ignored for an FMU path)")
    p.add_argument("--interface", choices=("cs", "me"), default="cs",
                   help="cs: Co-Simulation (the FMU's RK4); me: Model Exchange (CVode)")
    p.add_argument("--stop-time", type=float, metavar="S",
                   help="stop time, s (default: the FMU's default experiment)")
    p.add_argument("--step", type=float, default=1e-3, metavar="S",
                   help="communication step (cs) or output interval (me), s (default 1e-3)")
    p.add_argument("--tolerance", type=float, default=1e-8,
                   help="relative tolerance of CVode (me; default 1e-8)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="start value of a parameter or input (repeatable)")
    p.add_argument("--input", type=Path, metavar="CSV",
                   help="input signals: a 'time' column and one column per input, e.g. tau[1]")
    p.add_argument("--output", type=Path, metavar="FILE",
                   help="write the result to FILE (.csv or .parquet)")
    p.add_argument("--master", choices=("gauss-seidel", "fmpy"), default="gauss-seidel",
                   help="for an .ssp: the gateway's order (default) or FMPy's SSP master")


def _resolve(args: argparse.Namespace) -> Path:
    target = str(args.target)
    path = Path(target)
    if target.endswith(".fmu") or (path.is_dir() and (path / "modelDescription.xml").exists()):
        if not path.exists():
            raise ConfigError(f"ROBOT|FMU = {target!r}: no such FMU")
        return path
    from armcosim.models.fmu_build import ensure_fmu
    from armcosim.models.robot import load_robot_spec

    return ensure_fmu(load_robot_spec(target), fmi_version=int(args.fmi))


def _positive(option: str, value: float | None) -> None:
    if value is not None and not (math.isfinite(value) and value > 0):
        raise ConfigError(f"{option} {value!r}: expected a finite number > 0")


def _parse_params(items: list[str], variables: dict[str, Any]) -> dict[str, float]:
    out: dict[str, float] = {}
    for item in items:
        name, sep, text = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise ConfigError(f"--param {item!r}: expected NAME=VALUE, e.g. --param B[1]=0")
        v = variables.get(name)
        if v is None:
            raise ConfigError(f"--param {item!r}: the FMU has no variable {name!r}")
        if v.causality not in _SETTABLE:
            raise ConfigError(f"--param {item!r}: {name} is {v.causality}, not a parameter or "
                              "input")
        try:
            value = float(text)
        except ValueError as err:
            raise ConfigError(f"--param {item!r}: {text.strip()!r} is not a number") from err
        if not math.isfinite(value):
            raise ConfigError(f"--param {item!r}: expected a finite number")
        lo = -math.inf if v.min is None else float(v.min)
        hi = math.inf if v.max is None else float(v.max)
        if not lo <= value <= hi:
            unit = f" {v.unit}" if v.unit else ""
            raise ConfigError(f"--param {item!r}: {name} must be in [{lo:g}, {hi:g}]{unit}")
        out[name] = value
    return out


def _read_input(path: Path, variables: dict[str, Any]) -> NDArray[Any]:
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            rows = [r for r in csv.reader(fh) if r and not r[0].startswith("#")]
    except (OSError, UnicodeDecodeError) as err:
        raise ConfigError(f"--input {str(path)!r}: cannot read it ({err})") from err
    if len(rows) < 2:
        raise ConfigError(f"--input {str(path)!r}: expected a header and at least one row")
    header = [h.strip().strip('"') for h in rows[0]]
    if "time" not in header:
        raise ConfigError(f"--input {str(path)!r}: no 'time' column (header: {header})")
    for name in header:
        v = variables.get(name)
        if name != "time" and (v is None or v.causality != "input"):
            raise ConfigError(f"--input {str(path)!r}: column {name!r} is not an input of "
                              "the FMU")
    data = np.empty(len(rows) - 1, dtype=[(n, np.float64) for n in header])
    for i, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise ConfigError(f"--input {str(path)!r}: line {i} has {len(row)} values, "
                              f"expected {len(header)}")
        try:
            values = [float(x) for x in row]
        except ValueError as err:
            raise ConfigError(f"--input {str(path)!r}: line {i}: {err}") from err
        if not all(math.isfinite(x) for x in values):
            raise ConfigError(f"--input {str(path)!r}: line {i}: expected finite numbers")
        data[i - 2] = tuple(values)
    if np.any(np.diff(data["time"]) < 0):
        raise ConfigError(f"--input {str(path)!r}: the time column must not decrease")
    return data


def _write(path: Path, result: NDArray[Any]) -> None:
    names = list(result.dtype.names or ())
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix == ".parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq

        pq.write_table(pa.table({n: np.asarray(result[n], dtype=float) for n in names}), path)
        return
    with path.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh, lineterminator="\n")
        writer.writerow(names)
        for row in result:
            writer.writerow([repr(float(x)) for x in row])


def run(args: argparse.Namespace) -> int:
    """Simulate, write ``--output`` if given, print a summary.

    Returns
    -------
    int
        0 on success, 1 if the FMU failed; usage errors raise ``ConfigError`` (exit 2).
    """
    from fmpy import read_model_description, simulate_fmu

    _positive("--stop-time", args.stop_time)
    _positive("--step", args.step)
    _positive("--tolerance", args.tolerance)
    if args.output is not None and args.output.suffix not in (".csv", ".parquet"):
        raise ConfigError(f"--output {str(args.output)!r}: expected a .csv or .parquet file")
    if args.output is not None:  # before the simulation, not after it
        from armcosim.gateway.record import check_output_file

        check_output_file(args.output, "--output")
    if str(args.target).endswith(".ssp"):
        return _simulate_ssp(args)
    path = _resolve(args)
    try:
        md = read_model_description(str(path))
    except Exception as err:
        raise ConfigError(f"ROBOT|FMU = {str(path)!r}: not a readable FMU ({err})") from err
    fmi_type = "CoSimulation" if args.interface == "cs" else "ModelExchange"
    if (md.coSimulation if args.interface == "cs" else md.modelExchange) is None:
        raise ConfigError(f"--interface {args.interface}: {path} does not provide {fmi_type}")
    variables = {v.name: v for v in md.modelVariables}
    start = _parse_params(args.param, variables)
    signals = None if args.input is None else _read_input(args.input, variables)
    experiment = md.defaultExperiment
    stop = args.stop_time
    if stop is None:
        stop = float(experiment.stopTime) if experiment and experiment.stopTime else 1.0
    if args.step > stop:
        raise ConfigError(f"--step {args.step!r}: longer than the simulation ({stop!r} s)")
    messages: list[str] = []
    labels = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")

    def log3(env: object, status: int, category: bytes, message: bytes) -> None:
        messages.append(f"[{labels[status]}] {message.decode(errors='replace')}")

    def log2(env: object, name: bytes, status: int, category: bytes, message: bytes) -> None:
        log3(env, status, category, message)

    try:
        result = simulate_fmu(
            str(path), fmi_type=fmi_type, stop_time=stop, output_interval=args.step,
            relative_tolerance=args.tolerance if args.interface == "me" else None,
            start_values=start, input=signals,
            logger=log3 if md.fmiVersion.startswith("3") else log2,
        )
    except Exception as err:
        for m in messages:
            print(m, file=sys.stderr)
        print(f"armcosim simulate: {path.name} failed: {err}", file=sys.stderr)
        return EXIT_FAIL
    for m in messages:
        print(m, file=sys.stderr)
    if args.output is not None:
        _write(args.output, result)
    names = [n for n in (result.dtype.names or ()) if n != "time"]
    last = result[-1]
    t_end = float(last["time"])
    if t_end < stop - 0.5 * args.step:
        # FMPy ends an FMI 2 run quietly when the FMU reports terminated after a
        # discarded step: the run did not reach the stop time, and that is a failure.
        causes = [m for m in messages if m.startswith(("[Discard]", "[Error]", "[Fatal]"))]
        kept = f"; the result up to then is in {args.output}" if args.output else ""
        print(f"armcosim simulate: {path.name} stopped at t = {t_end:g} s, before the stop "
              f"time {stop:g} s" + (f": {causes[0]}" if causes else " (the FMU said why "
                                    "not)") + kept, file=sys.stderr)
        return EXIT_FAIL
    shown = ", ".join(f"{n} = {float(last[n]):.6g}" for n in names[:6])
    where = f" -> {args.output}" if args.output is not None else ""
    print(f"{path.name}: {fmi_type}, FMI {md.fmiVersion}, t = {float(result['time'][0]):g} .. "
          f"{float(last['time']):g} s, {len(result)} samples{where}")
    print(f"at the end: {shown}")
    return EXIT_OK


def _simulate_ssp(args: argparse.Namespace) -> int:
    """Run a loop ``.ssp`` (``--master``, ``--stop-time``, ``--param``, ``--output``)."""
    from armcosim.gateway.fmu_loop.ssp import simulate_loop_ssp, simulate_with_fmpy

    path = Path(args.target)
    if not path.is_file():
        raise ConfigError(f"ROBOT|FMU = {str(path)!r}: no such .ssp file")
    for option in ("input",):
        if getattr(args, option) is not None:
            raise ConfigError(f"--{option}: not supported for an .ssp (the loop has no free "
                              "inputs)")
    params: dict[str, float] = {}
    for item in args.param:
        name, sep, text = item.partition("=")
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not sep or "." not in name or not math.isfinite(value):
            raise ConfigError(f"--param {item!r}: expected controller.NAME=VALUE or "
                              "arm.NAME=VALUE with a finite number")
        params[name.strip()] = value
    try:
        if args.master == "fmpy":
            raw = simulate_with_fmpy(path, stop_time=args.stop_time, parameters=params)
            result: NDArray[Any] = raw
        else:
            loop = simulate_loop_ssp(path, parameters=params, stop_time=args.stop_time)
            cols = {"time": loop.t}
            for name in ("q", "qd", "tau", "q_ref", "e"):
                arr = getattr(loop, name)
                cols |= {f"{name}[{j + 1}]": arr[:, j] for j in range(arr.shape[1])}
            cols |= {"status": loop.status, "stop": loop.stop}
            result = np.empty(len(loop.t), dtype=[(n, np.float64) for n in cols])
            for n, v in cols.items():
                result[n] = v
    except ConfigError:
        raise
    except Exception as err:  # an FMU's or FMPy's failure: exit 1 with its message
        print(f"armcosim simulate: {path.name} failed: {err}", file=sys.stderr)
        return EXIT_FAIL
    if args.output is not None:
        _write(args.output, result)
    where = f" -> {args.output}" if args.output is not None else ""
    print(f"{path.name}: loop ({args.master}), t = {float(result['time'][0]):g} .. "
          f"{float(result['time'][-1]):g} s, {len(result)} samples{where}")
    return EXIT_OK
