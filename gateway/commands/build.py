"""``armcosim build [--robot NAME|PATH ...] [--fmi 2|3|both]``: build robot FMUs.

Writes ``build/fmu/<robot>.fmu`` (FMI 3) and ``build/fmu/<robot>_fmi2.fmu`` (FMI 2),
each with binaries for this platform, ``sources/`` to rebuild it anywhere, generated
documentation and a reference result. Builds are cached by content hash: an FMU
whose inputs did not change is not rebuilt, and an arm type's generated C is
compiled once for all its robots and both FMI versions. Without ``--robot``, every
shipped robot is built.

``armcosim build --loop RUN.toml [--fmi 2|3|both]`` builds the closed loop of a run
configuration for any FMI master instead: ``build/loop/<name>/{controller.fmu,
controller_fmi2.fmu, <name>.ssp}`` and the container FMU of each asked FMI version,
``<name>_loop.fmu`` (FMI 3) and ``<name>_loop_fmi2.fmu`` (FMI 2), both by default (see
:mod:`armcosim.gateway.fmu_loop.package`).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from armcosim.gateway import jsonio

HELP = "build robot FMUs (FMI 2 and/or 3) into build/fmu, cached by content hash"

EXIT_OK = 0


def add_arguments(p: argparse.ArgumentParser) -> None:
    """``--robot`` (repeatable), ``--fmi`` and ``--json``."""
    p.add_argument("--robot", action="append", metavar="NAME|PATH",
                   help="robot name from models/robots/ or a path to a .toml file "
                        "(repeatable; default: every shipped robot)")
    p.add_argument("--fmi", choices=("2", "3", "both"), default="both",
                   help="FMI version to build (default: both); with --loop, of the "
                        "container FMU")
    p.add_argument("--loop", type=Path, metavar="RUN.toml",
                   help="build the closed loop of a run configuration instead: the controller "
                        "FMUs, the .ssp and the container FMU(s) under build/loop/<name>/")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def run(args: argparse.Namespace) -> int:
    """Build the FMUs; print one line per FMU (built or up to date) and the total time.

    Returns
    -------
    int
        0 on success; errors (a bad robot file, a failed compile) propagate to the CLI.
    """
    if args.loop is not None:
        return _build_loop(args)
    from armcosim.models.fmu_build import WINDOWS_CC, ensure_fmu, fmu_path, windows_compiler
    from armcosim.models.robot import load_robot_spec, robot_names

    versions = (2, 3) if args.fmi == "both" else (int(args.fmi),)
    specs = [load_robot_spec(r) for r in (args.robot or robot_names())]
    rows = []
    t_start = time.perf_counter()
    for spec in specs:
        for version in versions:
            path = fmu_path(spec, version)
            before = path.stat().st_mtime_ns if path.exists() else None
            t0 = time.perf_counter()
            ensure_fmu(spec, fmi_version=version)
            after = path.stat().st_mtime_ns
            rows.append({"robot": spec.name, "arm_type": spec.arm_type, "fmi": version,
                         "path": str(path), "built": before != after,
                         "seconds": round(time.perf_counter() - t0, 3)})
    total = time.perf_counter() - t_start
    windows = windows_compiler() is not None
    if args.json:
        print(jsonio.dumps({"fmus": rows, "seconds": round(total, 3), "windows": windows}))
        return EXIT_OK
    if not windows:
        print(f"no Windows binaries: {WINDOWS_CC} is not installed (Debian: apt install "
              "gcc-mingw-w64-x86-64)")
    for r in rows:
        state = "built" if r["built"] else "up to date"
        print(f"{r['path']}  ({r['robot']}, {r['arm_type']}, FMI {r['fmi']}: {state}, "
              f"{r['seconds']:.1f} s)")
    n_built = sum(1 for r in rows if r["built"])
    print(f"{len(rows)} FMU(s), {n_built} built, in {total:.1f} s")
    return EXIT_OK


def _build_loop(args: argparse.Namespace) -> int:
    """``--loop RUN.toml``: the loop package; a RUN.toml it cannot represent is a usage
    error naming the key (exit 2)."""
    from armcosim.gateway.config import load_run_config
    from armcosim.gateway.errors import ConfigError
    from armcosim.gateway.fmu_loop.package import build_loop

    if args.robot:
        raise ConfigError("--loop: --robot does not apply (the robot comes from the RUN.toml)")
    t0 = time.perf_counter()
    versions = (2, 3) if args.fmi == "both" else (int(args.fmi),)
    pkg = build_loop(load_run_config(args.loop), containers=versions)
    files = {"controller": pkg.controller, "controller_fmi2": pkg.controller_fmi2,
             "ssp": pkg.ssp}
    if pkg.container is not None:
        files["container"] = pkg.container
    if pkg.container_fmi2 is not None:
        files["container_fmi2"] = pkg.container_fmi2
    seconds = time.perf_counter() - t0
    if args.json:
        print(jsonio.dumps({"loop": pkg.plan.name, "directory": str(pkg.directory),
                          "files": {k: str(v) for k, v in files.items()},
                          "seconds": round(seconds, 3)}))
        return EXIT_OK
    for label, path in files.items():
        print(f"{path}  ({label})")
    print(f"loop {pkg.plan.name!r} ({pkg.plan.config.law}, {pkg.plan.config.robot.name}) in "
          f"{seconds:.1f} s; run it with: armcosim simulate {pkg.ssp}")
    return EXIT_OK
