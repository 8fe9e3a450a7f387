"""``canopen-sim``: the ``canopen`` gateway against simulated CiA 402 drives in this process.

The drives are :class:`~armcosim.gateway.drives.sim_drive.SimulatedDrive` (the arm's
physics stepped once per SYNC) on python-can's ``virtual`` bus; the gateway is the
unchanged :class:`~armcosim.gateway.backends.canopen.CanopenBackend`, so everything it
does with real drives (SDO set-up, PDO mapping, SYNC, faults) happens on that bus.
Like python-can's own ``virtual`` interface, the simulator is a backend of its own and
never a fallback of the hardware backend.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from numpy.typing import ArrayLike

from armcosim.models.robot import RobotSpec

from ..can.units import axis_scalings
from ..drives.sim_drive import SimulatedDrive
from ..errors import BackendIOError, ConfigError
from .canopen import CanopenBackend
from .canopen_config import KEY, CanopenConfig

_CHANNELS = itertools.count(1)


class CanopenSimBackend(CanopenBackend):
    """The canopen gateway and six simulated drives on one virtual bus.

    Parameters
    ----------
    spec, period, t0, q0, qd0:
        As for :class:`CanopenBackend`; the simulated arm starts at ``q0``, ``qd0``
        (default: the middle of each joint's range, at rest).
    channel:
        The virtual bus's channel (default: a fresh one per backend, so two backends in
        one process never share a bus).
    plant, plant_options, inner_steps:
        The simulated drives' plant (a backend name: ``sim``, ``fmu``), its options,
        and its inner steps per SYNC.
    drive:
        More :class:`SimulatedDrive` options (``q0``, ``axes``, ``bandwidth``, ``trace``,
        ...), where they differ from the gateway's.
    **options:
        The :class:`CanopenBackend` options; ``interface`` is always ``virtual`` and
        ``pace`` defaults to False (the drives run as fast as the gateway cycles).
    """

    name = "canopen-sim"

    def __init__(self, spec: RobotSpec, *, period: float, t0: float = 0.0,
                 q0: ArrayLike | None = None, qd0: ArrayLike | None = None,
                 channel: Any = None, plant: str = "sim",
                 plant_options: Mapping[str, Any] | None = None, inner_steps: int = 4,
                 drive: Mapping[str, Any] | None = None, **options: Any) -> None:
        _check_interface(options.pop("interface", "virtual"))
        _check_drive_tables(spec, plant, drive or {}, plant_options or {})
        if channel is None:
            channel = f"armcosim-sim-{next(_CHANNELS)}"
        options.setdefault("pace", False)
        # the gateway's options first, so that a mistake is named as the user wrote it
        config = CanopenConfig.from_options(spec, period, options | {"interface": "virtual",
                                                                     "channel": channel})
        sim: dict[str, Any] = {
            "interface": "virtual", "channel": channel, "bitrate": config.bus.bitrate,
            "node_ids": config.cia402.node_ids, "period": period,
            "inner_steps": inner_steps, "plant": plant, "plant_options": plant_options,
            "q0": q0, "qd0": qd0, "axes": options.get("axes"), "eds": config.cia402.eds,
            # the drives watch SYNC in wall-clock time, which only a paced master keeps
            "sync_watchdog": 10 if config.pacing.pace else 0}
        try:
            self._sim: SimulatedDrive | None = SimulatedDrive(spec, **(sim | dict(drive or {})))
        except TypeError as err:
            raise ConfigError(f"{KEY}.drive: {err}") from err
        try:
            super().__init__(spec, period=period, t0=t0, q0=q0, qd0=qd0, config=config)
        except BaseException:
            if self._sim is not None:  # the gateway's own clean-up may have stopped it
                self._sim.shutdown()
                self._sim = None
            raise

    @property
    def drive(self) -> SimulatedDrive:
        """The simulated drives (``BackendIOError`` once shut down)."""
        if self._sim is None:
            raise BackendIOError("canopen-sim: the simulated drives are shut down")
        return self._sim

    def _release(self) -> None:
        try:
            super()._release()
        finally:
            if self._sim is not None:
                self._sim.shutdown()
                self._sim = None


def _check_interface(interface: Any) -> None:
    if interface != "virtual":
        raise ConfigError(f"{KEY}.interface = {interface!r}: canopen-sim runs on "
                          "python-can's 'virtual' bus (for drives on another bus, run "
                          "`armcosim drive-sim` there and use backend 'canopen')")


def check_options(spec: RobotSpec, period: float, options: Mapping[str, Any]) -> None:
    """Check a run's ``[backend_options]`` for ``canopen-sim`` when its file is parsed."""
    gateway = {k: v for k, v in options.items()
               if k not in ("plant", "plant_options", "inner_steps", "drive")}
    _check_interface(gateway.pop("interface", "virtual"))
    inner = options.get("inner_steps", 4)
    if isinstance(inner, bool) or not isinstance(inner, int) or not 1 <= inner <= 100:
        raise ConfigError(f"{KEY}.inner_steps = {inner!r}: expected an integer in 1..100")
    plant = options.get("plant", "sim")
    if plant not in ("sim", "fmu"):
        raise ConfigError(f"{KEY}.plant = {plant!r}: expected 'sim' or 'fmu'")
    for key in ("plant_options", "drive"):
        if not isinstance(options.get(key, {}), dict):
            raise ConfigError(f"{KEY}.{key} = {options[key]!r}: expected a table")
    _check_drive_tables(spec, plant, options.get("drive", {}), options.get("plant_options", {}))
    gateway.setdefault("pace", False)
    CanopenConfig.from_options(spec, period, gateway | {"interface": "virtual",
                                                        "channel": "armcosim-check"})


def _check_drive_tables(spec: RobotSpec, plant: str, drive: Mapping[str, Any],
                        plant_options: Mapping[str, Any]) -> None:
    """The ``drive`` and ``plant_options`` tables against what they declare
    (``SIM_DRIVE_OPTIONS``; the plant backend's ``BACKEND_OPTIONS``), every problem at once
    and named by its path, so that no constructor's signature reaches a message."""
    from ..checks import Checker
    from ..config import check_backend_options
    from . import BACKEND_OPTIONS, SIM_DRIVE_OPTIONS

    c = Checker()
    where = f"{KEY}.drive"
    c.known(where, drive, SIM_DRIVE_OPTIONS)
    for key in ("q0", "qd0"):
        if key in drive:
            c.six(f"{where}.{key}", drive[key])
    if "bandwidth" in drive:
        c.number(f"{where}.bandwidth", drive["bandwidth"], positive=True, unit="Hz")
    if "sync_watchdog" in drive:
        c.integer(f"{where}.sync_watchdog", drive["sync_watchdog"], 0, 100_000)
    if "c_sync" in drive:
        c.boolean(f"{where}.c_sync", drive["c_sync"])
    if "trace" in drive:
        trace = c.string(f"{where}.trace", drive["trace"], "an .asc or .blf file name")
        if trace is not None and not trace.endswith((".asc", ".blf")):
            c.add(f"{where}.trace", trace, "an .asc or .blf file name")
    if "eds" in drive:
        eds = c.string(f"{where}.eds", drive["eds"], "the path of an EDS or DCF file")
        if eds is not None and not Path(eds).is_file():
            c.add(f"{where}.eds", eds, "an existing EDS or DCF file")
    if "axes" in drive:
        try:
            axis_scalings(spec, drive["axes"], key=f"{where}.axes")
        except ConfigError as err:
            c.merge(err, f"{where}.axes")
    # the plant's period, step and start state are the drives' (qd0 above)
    declared = {k for k in BACKEND_OPTIONS[plant] if k != "qd0"}
    c.known(f"{KEY}.plant_options", plant_options, declared)
    check_backend_options(c, plant, {k: v for k, v in plant_options.items() if k in declared},
                          spec, None, where=f"{KEY}.plant_options")
    c.done()
