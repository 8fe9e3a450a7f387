"""The one checker of configuration files (``RUN.toml``, ``SWEEP.toml``).

A :class:`Checker` collects every problem of a file, the way ``models/robot.py``
does for robot files: each one names the field path, the value and what was
expected, an unknown key gets the nearest known one ("did you mean"), and indices
count from 1 like joints (``controller.kp[1]`` is joint 1's gain). At the end
:meth:`Checker.done` raises one :class:`ConfigFileError` listing them all.

:func:`read_config_text` refuses what is not a configuration file before TOML sees
it: an unreadable, oversized, binary or non-UTF-8 file.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from collections.abc import Collection, Iterable, Mapping
from pathlib import Path
from typing import Any

from armcosim.models.errors import Problem
from armcosim.models.robot import N_JOINTS
from armcosim.models.values import as_number

from .errors import ConfigError

#: the largest configuration file read, bytes (a RUN.toml is a few hundred bytes)
MAX_CONFIG_BYTES = 1 << 20


class ConfigFileError(ConfigError):
    """A configuration file failed validation; ``problems`` lists every error found."""

    def __init__(self, source: str, problems: list[Problem]) -> None:
        self.source = source
        self.problems = problems
        if len(problems) == 1:
            p = problems[0]
            text = f"{source}: {p.path} = {p.value}: expected {p.expected}" if source else \
                f"{p.path} = {p.value}: expected {p.expected}"
        else:
            lines = "\n".join(f"  {p}" for p in problems)
            text = f"{source or 'configuration'}: {len(problems)} problems\n{lines}"
        super().__init__(text)


def render(value: Any) -> str:
    """A value as the message shows it (TOML-like, cut at 80 characters)."""
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def did_you_mean(key: str, known: Iterable[str]) -> str:
    """`` (did you mean 'x'?)`` for the nearest known key, or ``""``."""
    near = difflib.get_close_matches(key, list(known), n=1, cutoff=0.6)
    return f" (did you mean {near[0]!r}?)" if near else ""


def read_config_text(path: Path, what: str) -> str:
    """The text of a configuration file, refusing a file that cannot be one.

    Raises
    ------
    ConfigError
        If ``path`` cannot be read, is larger than :data:`MAX_CONFIG_BYTES`, holds
        NUL bytes (binary) or is not UTF-8; the message names the path and the byte.
    """
    try:
        with path.open("rb") as fh:
            raw = fh.read(MAX_CONFIG_BYTES + 1)
    except IsADirectoryError as err:
        raise ConfigError(f"{path}: is a directory, expected {what} (a TOML file)") from err
    except OSError as err:
        raise ConfigError(f"{path}: cannot read {what} ({err.strerror})") from err
    if len(raw) > MAX_CONFIG_BYTES:
        raise ConfigError(f"{path}: larger than {MAX_CONFIG_BYTES} bytes: expected {what}, "
                          "a small TOML file")
    nul = raw.find(b"\0")
    if nul >= 0:
        raise ConfigError(f"{path}: a NUL byte at offset {nul}: a binary file, expected {what} "
                          "(a TOML text file)")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ConfigError(f"{path}: byte 0x{raw[err.start]:02x} at offset {err.start} is not "
                          f"UTF-8: expected {what} as UTF-8 text (TOML)") from err


def parse_toml(text: str, path: Path) -> dict[str, Any]:
    """TOML text to a table; a ``ConfigError`` naming the file, line and column if invalid."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{path}: not valid TOML ({err})") from err


_MISSING = object()


class Checker:
    """Collects the problems of one configuration (see the module docstring).

    Each ``check`` method returns the checked value, or ``None`` when it found a
    problem (recorded; the caller goes on so that later problems are found too).
    """

    def __init__(self, source: str = "") -> None:
        self.source = source
        self.problems: list[Problem] = []

    def add(self, where: str, value: Any, expected: str) -> None:
        """Record one problem: ``where = value: expected ...``."""
        self.problems.append(Problem(where, render(value), expected))

    def note(self, where: str, shown: str, expected: str) -> None:
        """Record one problem whose value is described, not a value (``(unknown key)``)."""
        self.problems.append(Problem(where, shown, expected))

    def missing(self, where: str, expected: str) -> None:
        """Record a missing key."""
        self.note(where, "(missing)", expected)

    def merge(self, err: ConfigError, where: str = "") -> None:
        """Record the problems of an error raised by another check (a backend's, a robot's)."""
        problems = getattr(err, "problems", None)
        if problems:
            for p in problems:
                self.problems.append(Problem(p.path, p.value, p.expected, p.severity))
        else:
            self.note(where or "(file)", "(see below)", str(err))

    def done(self) -> None:
        """Raise a :class:`ConfigFileError` with every problem recorded, if any."""
        if self.problems:
            raise ConfigFileError(self.source, [p for p in self.problems
                                                if p.severity == "error"])

    @staticmethod
    def join(section: str, key: str) -> str:
        return f"{section}.{key}" if section else key

    def known(self, section: str, data: Mapping[str, Any], keys: Collection[str]) -> None:
        """Every key of ``data`` not in ``keys`` is a problem, with "did you mean"."""
        for key in data:
            if key not in keys:
                self.note(self.join(section, key), "(unknown key)",
                         f"one of {', '.join(sorted(keys))}{did_you_mean(key, keys)}")

    def table(self, data: Mapping[str, Any], key: str, *,
              required: bool = True) -> dict[str, Any]:
        """The sub-table ``[key]`` ({} when missing or not a table, with a problem)."""
        value = data.get(key, _MISSING)
        if value is _MISSING:
            if required:
                self.missing(f"[{key}]", f"a table [{key}]")
            return {}
        if not isinstance(value, dict):
            self.add(key, value, f"a table [{key}]")
            return {}
        return value

    def number(self, where: str, value: Any, *, positive: bool = False,
               minimum: float | None = None, maximum: float | None = None,
               unit: str = "") -> float | None:
        """A finite number (> 0 with ``positive``; within ``minimum``..``maximum``)."""
        u = f" {unit}" if unit else ""
        parts = ["a finite number"]
        if positive:
            parts.append("> 0")
        elif minimum is not None:
            parts.append(f">= {minimum:g}")
        if maximum is not None:
            parts.append(f"<= {maximum:g}{u}")
        elif unit:
            parts.append(unit)
        want = " ".join(parts) if len(parts) < 3 else f"{parts[0]} {parts[1]} and {parts[2]}"
        x = as_number(value)
        if x is None:
            self.add(where, value, want)
            return None
        if not math.isfinite(x) or (positive and not x > 0) or \
                (minimum is not None and x < minimum) or (maximum is not None and x > maximum):
            self.add(where, value, want)
            return None
        return x

    def integer(self, where: str, value: Any, low: int, high: int) -> int | None:
        """An integer in ``low..high``."""
        if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
            self.add(where, value, f"an integer in {low}..{high}")
            return None
        return value

    def choice(self, where: str, value: Any, choices: Collection[Any]) -> Any | None:
        """One of ``choices`` (with "did you mean" for a misspelt string)."""
        if isinstance(value, list | dict) or value not in choices:
            hint = did_you_mean(value, [str(c) for c in choices]) if isinstance(value, str) \
                else ""
            self.add(where, value, f"one of {', '.join(repr(c) for c in choices)}{hint}")
            return None
        return value

    def boolean(self, where: str, value: Any) -> bool | None:
        """true or false."""
        if not isinstance(value, bool):
            self.add(where, value, "true or false")
            return None
        return value

    def string(self, where: str, value: Any, expected: str) -> str | None:
        """A non-empty string."""
        if not isinstance(value, str) or not value:
            self.add(where, value, expected)
            return None
        return value

    def six(self, where: str, value: Any, *, positive: bool = False,
            minimum: float | None = None,
            maximum: float | None = None) -> tuple[float, ...] | None:
        """One number for every joint, or a list of 6; ``where[j]`` counts joints from 1."""
        if isinstance(value, int | float) and not isinstance(value, bool):
            x = self.number(where, value, positive=positive, minimum=minimum, maximum=maximum)
            return None if x is None else (x,) * N_JOINTS
        if not isinstance(value, list) or len(value) != N_JOINTS:
            self.add(where, value, f"a number or a list of {N_JOINTS} numbers (one per joint)")
            return None
        out = [self.number(f"{where}[{j + 1}]", v, positive=positive, minimum=minimum,
                           maximum=maximum) for j, v in enumerate(value)]
        if any(v is None for v in out):
            return None
        return tuple(v for v in out if v is not None)
