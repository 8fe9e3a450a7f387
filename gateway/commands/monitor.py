"""``armcosim monitor``: a live web page that runs, watches and tunes the controller.

Serves the page on http://127.0.0.1:PORT (``--port 0``: any free port) and prints
its address with the session's control token. The page starts runs of the
configuration (``--config RUN.toml`` or ``--demo``, the demo's PID run), shows the
arm in 3-D, the joints' reference, error and torque, the events and the drives,
and edits the PID window: controller and rates between runs, gains during a run
(bumpless). Each run is recorded in ``--out``/run-NNN like ``armcosim run``.
Ctrl-C stops a run in progress under control, waits for its recording and exits.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import tomllib
from importlib import resources
from pathlib import Path
from types import FrameType
from typing import Any

HELP = "serve the live monitor page: run, watch and tune the controller in a browser"
DEMO_CONFIG = "demo_pid.toml"


def add_arguments(p: argparse.ArgumentParser) -> None:
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--config", type=Path, help="the run configuration (RUN.toml)")
    src.add_argument("--demo", action="store_true",
                     help=f"the demo's PID run ({DEMO_CONFIG}: puma560, 1 kHz)")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to listen on (default 127.0.0.1; others need --allow-remote)")
    p.add_argument("--port", type=int, default=0, help="TCP port (default 0: any free port)")
    p.add_argument("--allow-remote", action="store_true",
                   help="allow a non-loopback --host (anyone who can reach it can watch; "
                        "the token guards control)")
    p.add_argument("--backend", help="run on this backend instead of the configured one")
    p.add_argument("--out", type=Path, help="where runs are recorded "
                                            "(default build/monitor/<name>/run-NNN)")
    p.add_argument("--fast", action="store_true",
                   help="run as fast as possible instead of in real time")
    # gateway.can.realtime.POLICIES, spelled out: importing it loads python-can (0.3 s)
    # for every command's --help
    p.add_argument("--sched", choices=("default", "fifo", "rr", "nice"), default="default",
                   help="scheduling of the control loop's thread: fifo keeps its core from "
                        "every default-policy thread, a browser's too (needs root or "
                        "CAP_SYS_NICE; refused: the run says so and goes on)")
    p.add_argument("--priority", type=int,
                   help="with --sched: real-time priority 1..99 (fifo, rr; 50) or nice "
                        "value -20..19 (nice; -10)")
    p.add_argument("--start", action="store_true", help="start a run at once")
    p.add_argument("--once", action="store_true",
                   help="start a run at once and exit when it has ended (exit code 0 if it "
                        "completed)")


def _config_data(args: argparse.Namespace) -> tuple[dict[str, Any], str, str]:
    from armcosim.gateway.errors import ConfigError

    if args.demo:
        text = resources.files("armcosim.gateway.configs").joinpath(DEMO_CONFIG).read_text()
        name, source = DEMO_CONFIG.removesuffix(".toml"), DEMO_CONFIG
    else:
        path: Path = args.config
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as err:
            raise ConfigError(f"{path}: cannot read the run configuration ({err.strerror})") \
                from err
        name, source = path.stem, str(path)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{source}: not valid TOML ({err})") from err
    if args.backend:
        if args.backend != data.get("backend", "fmu"):
            data.pop("backend_options", None)  # options belong to the configured backend
        data["backend"] = args.backend
    return data, name, source


def run(args: argparse.Namespace) -> int:
    from armcosim.gateway.monitor.server import MonitorServer, is_loopback
    from armcosim.gateway.monitor.session import RunManager

    if args.priority is not None and args.sched == "default":
        from armcosim.gateway.errors import ConfigError

        raise ConfigError(f"--priority {args.priority}: needs --sched fifo, rr or nice")
    data, name, source = _config_data(args)
    manager = RunManager(data, default_name=name, source=source, out_dir=args.out,
                         pace=not args.fast, sched=args.sched, sched_priority=args.priority)
    from armcosim.gateway.record import check_output_dir

    check_output_dir(manager.out_root, "--out")  # before the server starts
    server = MonitorServer(manager, host=args.host, port=args.port,
                           allow_remote=args.allow_remote)
    if not is_loopback(args.host):
        print(f"WARNING: the monitor listens on {args.host}, not only on this machine: anyone "
              "who reaches it can watch the arm; control needs the token below.",
              file=sys.stderr)
    server.start()
    print(f"armcosim monitor: {server.url}", flush=True)
    print(f"control token: {server.token} (without it the page is view only)", flush=True)
    print(f"runs are recorded in {manager.out_root}/run-NNN; Ctrl-C to quit", flush=True)

    quit_now = threading.Event()

    def on_term(signum: int, frame: FrameType | None) -> None:
        quit_now.set()

    previous = signal.signal(signal.SIGTERM, on_term)
    code = 0
    try:
        if args.start or args.once:
            first = manager.start()
            print(f"run {first.number} started", flush=True)
        while not quit_now.wait(0.2):
            if not server.alive:
                print("armcosim monitor: the web server stopped; quitting", file=sys.stderr,
                      flush=True)
                code = 1
                break
            if args.once and manager.active is None:
                last = manager.current
                if last is not None:
                    print(f"run {last.number}: {last.state}"
                          + (f" ({last.reason})" if last.reason else "")
                          + (f", recorded in {last.data_file}" if last.data_file else ""),
                          flush=True)
                    code = 0 if last.state == "completed" else 1
                break
    except KeyboardInterrupt:
        # the README's exit code of an interrupt; a run still going ends under control
        # and keeps its recording (the manager's shutdown below)
        print("armcosim monitor: interrupted; stopping", file=sys.stderr, flush=True)
        code = 130
    finally:
        signal.signal(signal.SIGTERM, previous)
        manager.shutdown()
        server.close()
    return code
