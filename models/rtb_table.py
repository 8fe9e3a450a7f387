"""Robotics Toolbox DH tables in: a JSON or CSV file with the toolbox's field names.

One entry per link, with the fields of the toolbox's ``DHLink`` (SI units, standard DH,
``A = Rz(theta) Tz(d) Tx(a) Rx(alpha)``; revolute ``theta = q + offset``, prismatic
``d = q + offset``): ``sigma`` (0 revolute, 1 prismatic; default 0), ``a``, ``d``,
``alpha``, ``theta``, ``offset``, ``qlim`` ([lower, upper] or absent), ``m``, ``r`` (3),
``I`` (3 for a diagonal, 6 as [Ixx Iyy Izz Ixy Iyz Ixz], or 3x3), ``Jm``, ``G``, ``B``,
``Tc`` (one number c for [c, -c], or [Tc+, Tc-]). Absent fields take the toolbox's
defaults (0, G = 1).

JSON: ``{"name", "mdh", "gravity", "base", "tool", "links": [...]}`` (all but ``links``
optional; ``mdh`` must be 0: modified DH is refused). CSV: a header row of field names and
one row per link; a vector cell holds numbers separated by spaces or semicolons (brackets
allowed). The README shows the three lines that write either file from the toolbox.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
from pathlib import Path
from typing import Any

from .errors import Problem, RobotFileError
from .robot import MAX_FILE_BYTES, N_JOINTS, RobotSpec, name_from, parse_robot

FIELDS = ("sigma", "a", "d", "alpha", "theta", "offset", "qlim", "m", "r", "I", "Jm", "G",
          "B", "Tc")
TOP_FIELDS = ("name", "mdh", "gravity", "base", "tool", "links", "manufacturer", "comment")


class _Table:
    """Collects problems while reading a table; paths are ``links[i].field`` (1-based)."""

    def __init__(self) -> None:
        self.problems: list[Problem] = []

    def fail(self, path: str, value: Any, expected: str) -> None:
        text = repr(value)
        self.problems.append(Problem(path, text if len(text) <= 80 else text[:77] + "...",
                                     expected))

    def number(self, path: str, value: Any) -> float | None:
        if isinstance(value, bool) or not isinstance(value, int | float | str):
            self.fail(path, value, "a number")
            return None
        try:
            x = float(value)
        except (ValueError, OverflowError):
            self.fail(path, value, "a number")
            return None
        if not math.isfinite(x):
            self.fail(path, value, "a finite number")
            return None
        return x

    def numbers(self, path: str, value: Any, sizes: tuple[int, ...]) -> list[float] | None:
        if isinstance(value, str):
            parts = [p for p in value.replace("[", " ").replace("]", " ").replace(";", " ")
                     .replace(",", " ").split() if p]
        elif isinstance(value, list):
            parts = []
            for item in value:
                parts.extend(item if isinstance(item, list) else [item])
        else:
            parts = [value]
        if len(parts) not in sizes:
            shown = " or ".join(str(s) for s in sizes)
            self.fail(path, value, f"{shown} numbers")
            return None
        out = [self.number(f"{path}[{i}]", p) for i, p in enumerate(parts)]
        if any(x is None for x in out):
            return None
        return [float(x) for x in out if x is not None]


def _inertia(t: _Table, path: str, value: Any) -> list[float] | None:
    vals = t.numbers(path, value, (3, 6, 9))
    if vals is None:
        return None
    if len(vals) == 3:
        return [*vals, 0.0, 0.0, 0.0]
    if len(vals) == 6:
        return vals
    m = vals
    if abs(m[1] - m[3]) > 1e-12 * max(1.0, abs(m[1])) or abs(m[2] - m[6]) > 1e-12 * max(
            1.0, abs(m[2])) or abs(m[5] - m[7]) > 1e-12 * max(1.0, abs(m[5])):
        t.fail(path, value, "a symmetric 3x3 inertia tensor")
        return None
    return [m[0], m[4], m[8], m[1], m[5], m[2]]


def _link(t: _Table, i: int, raw: dict[str, Any]) -> dict[str, Any]:
    p = f"links[{i}]"
    for key in sorted(set(raw) - set(FIELDS)):
        t.fail(f"{p}.{key}", raw[key], f"a toolbox DHLink field ({', '.join(FIELDS)})")

    def num(key: str, default: float) -> float:
        if key not in raw or raw[key] in ("", None):
            return default
        x = t.number(f"{p}.{key}", raw[key])
        return default if x is None else x

    sigma = num("sigma", 0.0)
    if sigma not in (0.0, 1.0):
        t.fail(f"{p}.sigma", raw.get("sigma"), "0 (revolute) or 1 (prismatic)")
    prismatic = sigma == 1.0
    a, d, alpha = num("a", 0.0), num("d", 0.0), num("alpha", 0.0)
    theta, offset = num("theta", 0.0), num("offset", 0.0)
    if prismatic and d != 0:
        t.fail(f"{p}.d", raw.get("d"), "0 for a prismatic link (the toolbox ignores it: d is "
               "q + offset; put a constant length in offset)")
    if not prismatic and theta != 0:
        t.fail(f"{p}.theta", raw.get("theta"), "0 for a revolute link (the toolbox ignores it: "
               "theta is q + offset; put a constant angle in offset)")
    entry: dict[str, Any] = {"type": "P" if prismatic else "R", "a": a, "alpha": alpha}
    entry |= {"theta": theta, "offset": offset} if prismatic else {"d": d, "offset": offset}
    if raw.get("qlim") not in (None, "", []):
        qlim = t.numbers(f"{p}.qlim", raw["qlim"], (2,))
        if qlim is not None:
            entry["qlim"] = qlim
    entry["m"] = num("m", 0.0)
    r = t.numbers(f"{p}.r", raw.get("r", [0.0, 0.0, 0.0]) or [0.0, 0.0, 0.0], (3,))
    entry["r"] = r if r is not None else [0.0, 0.0, 0.0]
    inertia = _inertia(t, f"{p}.I", raw.get("I", [0.0] * 6) or [0.0] * 6)
    entry["I"] = inertia if inertia is not None else [0.0] * 6
    entry |= {"Jm": num("Jm", 0.0), "G": num("G", 1.0), "B": num("B", 0.0)}
    tc = t.numbers(f"{p}.Tc", raw.get("Tc", [0.0, 0.0]) or [0.0, 0.0], (1, 2))
    if tc is not None:
        # The toolbox's scalar Tc means symmetric Coulomb friction [Tc, -Tc].
        entry["Tc"] = [abs(tc[0]), -abs(tc[0])] if len(tc) == 1 else tc
    return entry


def _rows(text: str, where: str) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """The top-level fields and the link entries of a JSON or CSV table."""
    stripped = text.lstrip()
    if stripped.startswith(("{", "[")):
        try:
            data = json.loads(text)
        except (ValueError, RecursionError) as err:
            raise RobotFileError(where, [Problem("file", "not valid JSON", f"JSON ({err})")]
                                 ) from err
        if isinstance(data, list):
            data = {"links": data}
        if not isinstance(data, dict) or not isinstance(data.get("links"), list) or not all(
                isinstance(x, dict) for x in data["links"]):
            raise RobotFileError(where, [Problem("links", "(missing or not a list of objects)",
                                                 "a list of DHLink objects")])
        return data, list(data["links"])
    reader = csv.DictReader(io.StringIO(text))
    rows = [r for r in reader if any((v or "").strip() for v in r.values())]
    if reader.fieldnames is None or not rows:
        raise RobotFileError(where, [Problem("file", "no header or no rows",
                                             "a CSV header of toolbox field names and one "
                                             "row per link")])
    if None in reader.fieldnames or any(None in r for r in rows):
        raise RobotFileError(where, [Problem("file", "a row longer than the header",
                                             "one cell per header field (quote cells with "
                                             "commas)")])
    return {}, [{k.strip(): (v or "").strip() for k, v in r.items()} for r in rows]


def rtb_to_document(text: str, *, source: str = "", name: str | None = None) -> tuple[
        dict[str, Any], RobotSpec]:
    """Convert a toolbox DH table (JSON or CSV text) into a validated robot document.

    Parameters
    ----------
    text:
        The file's text.
    source:
        Where it came from (kept in ``source`` with the text's SHA-256).
    name:
        The robot name; default: the table's ``name``, made to fit the name rule, or the
        file's stem.

    Returns
    -------
    tuple
        The document (``tomllib`` shape) and its validated spec.

    Raises
    ------
    RobotFileError
        Naming ``links[i].field`` (1-based) for a bad table, or ``joint[i].field`` for
        what the robot-file validation refuses.
    """
    where = source or "rtb table"
    if len(text.encode("utf-8")) > MAX_FILE_BYTES:
        raise RobotFileError(where, [Problem("file", f"more than {MAX_FILE_BYTES} bytes",
                                             "a table of at most 1 MB")])
    top, links = _rows(text.removeprefix("\ufeff"), where)
    t = _Table()
    for key in sorted(set(top) - set(TOP_FIELDS)):
        t.fail(key, top[key], f"a known field ({', '.join(TOP_FIELDS)})")
    if top.get("mdh") not in (None, 0, False):
        t.fail("mdh", top["mdh"], "0: standard DH (modified DH tables are not supported)")
    if len(links) != N_JOINTS:
        t.fail("links", f"{len(links)} links", f"exactly {N_JOINTS} links")
    joints = [_link(t, i, raw) for i, raw in enumerate(links, start=1)]
    if t.problems:
        raise RobotFileError(where, t.problems)
    digest = hashlib.sha256(text.encode("utf-8")).hexdigest()
    raw_name = name or top.get("name") or Path(where).stem
    doc: dict[str, Any] = {
        "name": name_from(str(raw_name)),
        "source": f"Robotics Toolbox DH table {Path(where).name} (sha256 {digest}); converted "
                  "by armcosim import rtb",
    }
    for key in ("gravity", "base", "tool"):
        if top.get(key) is not None:
            doc[key] = top[key]
    doc["joint"] = joints
    spec, problems = parse_robot(doc, path=where)
    errors = [p for p in problems if p.severity == "error"]
    if spec is None or errors:
        raise RobotFileError(where, errors)
    return doc, spec
