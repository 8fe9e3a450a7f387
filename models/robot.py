"""Robot files: load and validate ``models/robots/*.toml`` into a :class:`RobotSpec`.

The file format is described in ``ARCHITECTURE.md``; every value is SI (m, rad, kg,
kg·m², N·m·s/rad, N·m). Validation reports every problem at once, each naming the
field path (``joint[3].I``), the value and what was expected.

Errors make the file unusable. Warnings keep the values but say that they look wrong
(inertia tensors that no rigid body has, numbers that look like mm or degrees, centres
of mass outside the arm): published data sometimes has such values and must still load
so that results can be compared with the literature.
"""

from __future__ import annotations

import json
import math
import re
import stat
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import KinematicsOnlyError, Problem, RobotFileError
from .values import as_number

ROBOTS_DIR = Path(__file__).resolve().parent / "robots"

N_JOINTS = 6
TOP_KEYS = frozenset({"name", "source", "notes", "gravity", "base", "tool", "joint"})
JOINT_KEYS = frozenset(
    {"type", "a", "alpha", "d", "theta", "offset", "qlim", "m", "r", "I", "Jm", "G", "B", "Tc",
     "qd_max", "tau_max", "notes"}
)
JOINT_REQUIRED = ("type", "a", "alpha", "m", "r", "I")
# The name becomes file names (build/fmu/<name>_fmi2.fmu.hash and the like) and may become
# an FMI model identifier, which must be a C identifier. 64 characters keep every derived
# file name far below the usual 255-byte limit. check and build use this one rule.
NAME_PATTERN = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
NAME_MAX = 64
NAME_RULE = (f"a name of 1 to {NAME_MAX} letters, digits and '_', not starting with a digit")
# Robot files are a few kB; a cap keeps /dev/zero or a mistaken data file from filling
# memory, and a depth bound keeps tomllib's recursive parser from overflowing the stack
# (robot files nest two deep: base = [[...], ...]).
MAX_FILE_BYTES = 1_000_000
MAX_NESTING = 16
# Tolerance for "exactly" structural conditions such as a4 = 0.
STRUCT_TOL = 1e-12
# alpha4 = ±pi/2 is written as a decimal in TOML; 1e-9 rad accepts any faithful rounding.
ANGLE_TOL = 1e-9
PSD_TOL = 1e-12
# Plausibility limits for warnings: beyond them the number is more likely in the wrong
# unit (mm instead of m, degrees instead of rad, mm/s² instead of m/s²) than meant.
MAX_PLAUSIBLE_LENGTH = 10.0  # m
MAX_PLAUSIBLE_ANGLE = 2 * math.pi  # rad
MAX_PLAUSIBLE_GRAVITY = 30.0  # m/s²
# Beyond these the value is not a robot at all and the numerics fail later, far from the
# field (m = 1e-300 gives qd = nan in the FMU's reference run): errors, not warnings.
# Each is (lowest non-zero magnitude, highest magnitude, unit, what).
ABSURD: dict[str, tuple[float, float, str, str]] = {
    "m": (1e-9, 1e6, "kg", "a link mass"),
    # Lengths and gravity leave room for values in mm (mm/s²), which warn instead.
    "length": (0.0, 1e4, "m", "a length"),
    # Wider than the other lengths: the toolbox's IRB140 ships link 2's centre of mass
    # scaled by 1e3 instead of 1e-3 (198 km); it must still load (with the reach warning)
    # to be compared with the toolbox. m·r² stays far inside double range.
    "r": (0.0, 1e6, "m", "a centre of mass coordinate"),
    "I": (0.0, 1e6, "kg·m²", "an inertia element"),
    "Jm": (1e-15, 1e3, "kg·m²", "a motor inertia"),
    "G": (1e-3, 1e6, "", "a gear ratio"),
    "B": (0.0, 1e3, "N·m·s/rad", "a viscous friction coefficient"),
    "Tc": (0.0, 1e4, "N·m", "a Coulomb friction torque"),
    "gravity": (0.0, 1e5, "m/s²", "gravity"),
    "qd_max": (1e-6, 1e4, "rad/s or m/s", "a speed limit"),
    "tau_max": (1e-6, 1e8, "N·m or N", "a torque or force limit"),
}


@dataclass(frozen=True)
class JointSpec:
    """One joint and the link it moves (standard DH, Corke-style dynamics; SI units)."""

    type: str  # "R" or "P"
    a: float  # m
    alpha: float  # rad
    d: float  # m (constant part for R; must be 0 for P, use offset)
    theta: float  # rad (constant part for P; must be 0 for R, use offset)
    offset: float  # rad or m, added to q
    qlim: tuple[float, float]  # rad or m
    m: float  # kg
    r: tuple[float, float, float]  # m, COG in the link frame
    I: tuple[float, float, float, float, float, float]  # noqa: E741  kg·m², Ixx Iyy Izz Ixy Iyz Ixz
    Jm: float  # kg·m², motor inertia
    G: float  # gear ratio
    B: float  # N·m·s/rad, viscous friction, motor side
    Tc: tuple[float, float]  # N·m, [Tc+, Tc-], Coulomb friction, motor side
    qd_max: float | None = None  # rad/s or m/s
    tau_max: float | None = None  # N·m or N

    def inertia_matrix(self) -> NDArray[np.float64]:
        """The inertia tensor about the COG in the link frame, kg·m², shape (3, 3)."""
        return _tensor(self.I)


@dataclass(frozen=True)
class RobotSpec:
    """A validated robot: six joints, gravity, base and tool transforms (SI units)."""

    name: str
    source: str
    joints: tuple[JointSpec, ...]
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)  # m/s², world frame
    base: tuple[tuple[float, ...], ...] = field(default_factory=lambda: _eye4())
    tool: tuple[tuple[float, ...], ...] = field(default_factory=lambda: _eye4())
    path: str = ""
    warnings: tuple[Problem, ...] = ()
    notes: str = ""

    @property
    def arm_type(self) -> str:
        """The arm type, the letters of joints 1-3 (``"RRR"`` … ``"PPP"``)."""
        return "".join(j.type for j in self.joints[:3])

    @property
    def base_matrix(self) -> NDArray[np.float64]:
        """Base transform, world ← frame 0, shape (4, 4)."""
        return np.array(self.base, dtype=float)

    @property
    def tool_matrix(self) -> NDArray[np.float64]:
        """Tool transform, frame 6 ← tool, shape (4, 4)."""
        return np.array(self.tool, dtype=float)

    @property
    def qlim(self) -> NDArray[np.float64]:
        """Joint limits, shape (6, 2): rows (lower, upper), rad or m."""
        return np.array([j.qlim for j in self.joints], dtype=float)

    @property
    def immobile_joints(self) -> tuple[int, ...]:
        """Joints (1-based) whose acceleration nothing resists: M(q) is singular if any.

        A prismatic joint moves only masses, a revolute one masses or rotational inertia
        of its link and every link outboard; motor inertia G²·Jm resists either. Such a
        robot is kinematics-only: kinematics, rne, inertia, gravload and friction are
        defined, forward dynamics is not (the toolbox refuses it the same way).
        """
        out = []
        for i, js in enumerate(self.joints, start=1):
            outboard = self.joints[i - 1:]
            if js.type == "P":
                moved = any(j.m > 0 for j in outboard)
            else:
                moved = any(j.m > 0 or any(x != 0 for x in j.I) for j in outboard)
            if not moved and js.Jm * js.G**2 == 0:
                out.append(i)
        return tuple(out)

    @property
    def kinematics_only(self) -> bool:
        """True when forward dynamics is undefined (see :attr:`immobile_joints`)."""
        return bool(self.immobile_joints)


def kinematics_only_message(spec: RobotSpec) -> str:
    """The one message for a robot without regular dynamics, naming the joints."""
    joints = spec.immobile_joints
    shown = ", ".join(str(i) for i in joints)
    first = joints[0]
    links = f"link {first}" if first == N_JOINTS else f"links {first}-{N_JOINTS}"
    return (f"robot {spec.name!r} is kinematics-only: nothing resists the acceleration of "
            f"joint(s) {shown} (motor inertia Jm = 0 and no mass or inertia on {links}), so "
            "its mass matrix is singular; fkine, ikine, jacobians, rne, inertia, gravload "
            "and friction work, forward dynamics, the FMU and simulation do not "
            f"(give joint[{first}].Jm > 0 or some mass or inertia on {links})")


def require_dynamics(spec: RobotSpec, what: str) -> None:
    """Refuse ``what`` (forward dynamics, an FMU, a simulation) for a kinematics-only robot.

    Raises
    ------
    KinematicsOnlyError
        If any joint is immobile; the message names the joints.
    """
    if spec.kinematics_only:
        raise KinematicsOnlyError(f"{what}: {kinematics_only_message(spec)}")


def name_problem(name: Any) -> Problem | None:
    """The problem with a robot name, or None if it obeys :data:`NAME_RULE`."""
    if isinstance(name, str) and len(name) <= NAME_MAX and NAME_PATTERN.fullmatch(name):
        return None
    return Problem("name", _show(name), NAME_RULE)


def name_from(text: str) -> str:
    """``text`` (a URDF or toolbox robot name) made to obey :data:`NAME_RULE`."""
    out = "".join(c if c.isascii() and (c.isalnum() or c == "_") else "_" for c in text)
    if not out or out[0].isdigit():
        out = "_" + out
    return out[:NAME_MAX]


def require_valid_name(spec: RobotSpec) -> None:
    """Refuse a spec built in code whose name breaks :data:`NAME_RULE` (as the loader does)."""
    problem = name_problem(spec.name)
    if problem is not None:
        raise RobotFileError(spec.path or spec.name[:40], [problem])


def _eye4() -> tuple[tuple[float, ...], ...]:
    return tuple(tuple(float(i == j) for j in range(4)) for i in range(4))


def _tensor(inertia: Sequence[float]) -> NDArray[np.float64]:
    ixx, iyy, izz, ixy, iyz, ixz = (float(x) for x in inertia)
    return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]], dtype=float)


def robot_names() -> list[str]:
    """Names of the robots shipped in ``models/robots/``, sorted."""
    return sorted(p.stem for p in ROBOTS_DIR.glob("*.toml"))


def resolve_robot_path(name_or_path: str | Path) -> Path:
    """Turn a shipped robot name or a path into the path of its TOML file.

    A plain word (no ``.toml`` suffix, no path separator) names a file in
    ``models/robots/``; anything else is taken as a path.
    """
    text = str(name_or_path)
    if isinstance(name_or_path, Path) or text.endswith(".toml") or "/" in text or "\\" in text:
        return Path(text)
    return ROBOTS_DIR / f"{text}.toml"


def load_robot_spec(name_or_path: str | Path) -> RobotSpec:
    """Read and validate a robot file.

    Parameters
    ----------
    name_or_path:
        A name from ``models/robots/`` (``"puma560"``) or a path to a ``.toml`` file.

    Returns
    -------
    RobotSpec
        The validated robot; ``warnings`` lists what looked wrong but was kept.

    Raises
    ------
    RobotFileError
        If the file is missing or unreadable, is not UTF-8 TOML, or has any validation
        error; the exception's ``problems`` lists all of them.
    """
    path = resolve_robot_path(name_or_path)
    data = _read_document(path)
    spec, problems = parse_robot(data, path=str(path))
    errors = [p for p in problems if p.severity == "error"]
    if errors or spec is None:
        raise RobotFileError(str(path), errors)
    return spec


def _file_error(path: Path, value: str, expected: str) -> RobotFileError:
    return RobotFileError(str(path), [Problem("file", value, expected)])


def read_input_text(path: Path, what: str = "robot file (.toml)") -> str:
    """A robot input file's text: a regular file of at most 1 MB, UTF-8, BOM dropped.

    Raises
    ------
    RobotFileError
        With the field ``file`` for a device, FIFO or directory, an unreadable file, one
        over :data:`MAX_FILE_BYTES`, or one that is not UTF-8.
    """
    try:
        info = path.stat()
        if not stat.S_ISREG(info.st_mode):
            # A device (/dev/zero), a FIFO (blocks forever) or a directory.
            raise _file_error(path, f"{str(path)!r} (not a regular file)",
                              f"a {what}, or the name of a shipped robot")
        with path.open("rb") as fh:
            raw = fh.read(MAX_FILE_BYTES + 1)
    except OSError as err:
        available = ", ".join(robot_names())
        reason = err.strerror or type(err).__name__
        raise _file_error(path, f"{str(path)!r} ({reason})",
                          f"a readable {what}, or the name of a shipped robot "
                          f"({available})") from err
    if len(raw) > MAX_FILE_BYTES:
        raise _file_error(path, _Literal(f"more than {MAX_FILE_BYTES} bytes"),
                          f"a {what} of at most {MAX_FILE_BYTES} bytes (1 MB)")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise _file_error(path, f"byte {err.start} is 0x{raw[err.start]:02X}",
                          "UTF-8 text (TOML files are UTF-8)") from err
    # Editors on Windows write a byte-order mark; TOML forbids it, but it carries nothing.
    return text.removeprefix("\ufeff")


def _read_document(path: Path) -> dict[str, Any]:
    """Read a robot file's TOML document, refusing what could exhaust memory or the stack."""
    text = read_input_text(path)
    depth, line = nesting_depth(text)
    if depth > MAX_NESTING:
        raise _file_error(path, _Literal(f"nested {depth} deep at line {line}"),
                          f"at most {MAX_NESTING} levels of [ ] and {{ }}, and at most "
                          f"{MAX_NESTING} parts in a dotted key")
    try:
        return tomllib.loads(text)
    except ValueError as err:
        # TOMLDecodeError, and the ValueError int() raises beyond 4300 digits.
        raise _file_error(path, _Literal("not valid TOML"), f"TOML syntax ({err})") from err


def nesting_depth(text: str) -> tuple[int, int]:
    """Deepest nesting of TOML text: ``[``/``{`` levels, or parts of one dotted key.

    Strings and comments are skipped. tomllib recurses per bracket level (50 000 levels
    overflow the stack) and takes quadratic time in the parts of a dotted key (50 000
    parts: 80 s), so both are bounded before parsing.

    Returns
    -------
    tuple
        (depth, 1-based line where it is first reached). Table headers count one or two,
        which is below any sensible bound.
    """
    depth = best = dots = 0
    best_line = line = 1
    i, n = 0, len(text)
    while i < n:
        c = text[i]
        if c == "\n":
            line += 1
            dots = 0
        elif c == "#":
            j = text.find("\n", i)
            i = n if j < 0 else j
            continue
        elif c in "\"'":
            triple = text.startswith(c * 3, i)
            quote = c * 3 if triple else c
            j = i + len(quote)
            while j < n:
                if c == '"' and text[j] == "\\":
                    j += 2
                    continue
                if text.startswith(quote, j):
                    break
                if text[j] == "\n" and not triple:
                    break  # an unterminated string: tomllib reports it
                j += 1
            line += text.count("\n", i, j)
            i = j + len(quote)
            continue
        elif c == ".":
            dots += 1
            if dots + 1 > best:
                best, best_line = dots + 1, line
        elif c in "[{":
            depth += 1
            dots = 0
            if depth > best:
                best, best_line = depth, line
        elif c in "]}":
            depth = max(0, depth - 1)
            dots = 0
        elif c in "=,":
            dots = 0
        i += 1
    return best, best_line


class _Checker:
    """Collects problems while reading values of a TOML document."""

    def __init__(self) -> None:
        self.problems: list[Problem] = []

    def n_errors(self) -> int:
        return sum(1 for x in self.problems if x.severity == "error")

    def error(self, path: str, value: Any, expected: str) -> None:
        self.problems.append(Problem(path, _show(value), expected))

    def warn(self, path: str, value: Any, expected: str) -> None:
        self.problems.append(Problem(path, _show(value), expected, "warning"))

    def number(self, path: str, value: Any) -> float | None:
        x = as_number(value)
        if x is None:
            self.error(path, value, "a number")
        elif not math.isfinite(x):
            self.error(path, value, "a finite number")
            return None
        return x

    def in_range(self, path: str, value: Any, x: float | None, kind: str) -> bool:
        """Error unless |x| is 0 or within the plausible range ``ABSURD[kind]``."""
        if x is None:
            return True
        lo, hi, unit, what = ABSURD[kind]
        mag = abs(x)
        if mag == 0 or lo <= mag <= hi:
            return True
        low = f"0 or from {lo:.0e} " if lo > 0 else ""
        unit = f" {unit}" if unit else ""
        self.error(path, value, f"{what} of {low}up to {hi:.0e}{unit} in magnitude (physically "
                                "plausible, SI units)")
        return False

    def text(self, path: str, value: Any) -> None:
        if not isinstance(value, str):
            self.error(path, value, "a string")

    def vector(self, path: str, value: Any, n: int) -> tuple[float, ...] | None:
        if not isinstance(value, list) or len(value) != n:
            self.error(path, value, f"a list of {n} numbers")
            return None
        items = [self.number(f"{path}[{i}]", v) for i, v in enumerate(value)]
        if any(x is None for x in items):
            return None
        return tuple(float(x) for x in items if x is not None)


class _Literal(str):
    """A value description shown as is, not quoted like a string from the file."""


_MISSING = _Literal("(missing)")


def _show(value: Any) -> str:
    text = str(value) if isinstance(value, _Literal) else repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def parse_robot(data: dict[str, Any], path: str = "") -> tuple[RobotSpec | None, list[Problem]]:
    """Validate a parsed robot document.

    Parameters
    ----------
    data:
        The document as ``tomllib`` returns it.
    path:
        Where it came from, stored in the spec.

    Returns
    -------
    tuple
        The spec (``None`` when there are errors) and every problem found, errors and
        warnings alike, in document order.
    """
    chk = _Checker()
    for key in sorted(set(data) - TOP_KEYS):
        chk.error(key, data[key], f"a known key ({', '.join(sorted(TOP_KEYS))})")
    name = data.get("name")
    if name_problem(name) is not None:
        chk.error("name", name if "name" in data else _MISSING, NAME_RULE)
    source = data.get("source", "")
    chk.text("source", source)
    notes = data.get("notes", "")
    chk.text("notes", notes)
    gravity = chk.vector("gravity", data.get("gravity", [0.0, 0.0, -9.81]), 3)
    if gravity is not None and not chk.in_range("gravity", list(gravity), math.hypot(*gravity),
                                                "gravity"):
        gravity = None
    elif gravity is not None and math.hypot(*gravity) > MAX_PLAUSIBLE_GRAVITY:
        chk.warn("gravity", list(gravity),
                 f"a magnitude up to {MAX_PLAUSIBLE_GRAVITY:g} m/s² (SI units; kept as given)")
    base = _transform(chk, "base", data.get("base"))
    tool = _transform(chk, "tool", data.get("tool"))
    for key, T in (("base", base), ("tool", tool)):
        shift = [T[i][3] for i in range(3)] if T is not None else []
        if shift and not chk.in_range(key, _Literal(f"translation {shift}"),
                                      max(abs(x) for x in shift), "length"):
            base, tool = (None, tool) if key == "base" else (base, None)

    raw_joints = data.get("joint")
    joints: list[JointSpec | None] = []
    if not isinstance(raw_joints, list) or not all(isinstance(j, dict) for j in raw_joints):
        chk.error("joint", raw_joints if "joint" in data else _MISSING,
                  f"{N_JOINTS} [[joint]] tables")
    else:
        if len(raw_joints) != N_JOINTS:
            chk.error("joint", _Literal(f"{len(raw_joints)} tables"),
                      f"exactly {N_JOINTS} [[joint]] tables")
        joints = [_joint(chk, i + 1, j) for i, j in enumerate(raw_joints)]
        if len(raw_joints) == N_JOINTS:
            _check_wrist(chk, raw_joints)

    ok_joints = tuple(j for j in joints if j is not None)
    if chk.n_errors() == 0 and len(ok_joints) == N_JOINTS:
        _check_cog(chk, ok_joints)
    if chk.n_errors() or gravity is None or base is None or tool is None \
            or len(ok_joints) != N_JOINTS:
        return None, chk.problems
    spec = RobotSpec(
        name=str(name),
        source=str(source),
        joints=ok_joints,
        gravity=(gravity[0], gravity[1], gravity[2]),
        base=base,
        tool=tool,
        path=path,
        warnings=tuple(p for p in chk.problems if p.severity == "warning"),
        notes=str(notes),
    )
    if spec.kinematics_only:
        # Scope, not a defect: the toolbox ships such robots (IRB140: m = I = Jm = 0 on
        # links 4-6) and gives everything but forward dynamics for them.
        for i in spec.immobile_joints:
            links = f"link {i}" if i == N_JOINTS else f"links {i}-{N_JOINTS}"
            chk.warn(f"joint[{i}].Jm", spec.joints[i - 1].Jm,
                     f"a motor inertia > 0 kg·m², or some mass or inertia on {links}, for "
                     "forward dynamics; loaded as kinematics-only: fkine, ikine, jacobians, "
                     "rne, inertia, gravload and friction work, accel, the FMU and simulation "
                     "refuse it")
        spec = replace(spec, warnings=tuple(p for p in chk.problems if p.severity == "warning"))
    return spec, chk.problems


RIGID_TOLERANCE = 1e-9
"""max |R^T R - I| of a base or tool rotation used as given (the FMU checks the same)."""
RIGID_TYPED_TOLERANCE = 1e-2
"""max |R^T R - I| of a rotation that is re-orthonormalised with a warning: hand-typed
matrices with 3-4 digits are off by ~1e-4; beyond 1e-2 it is more likely a mistake."""


def _transform(chk: _Checker, path: str, value: Any) -> tuple[tuple[float, ...], ...] | None:
    """A 4×4 homogeneous transform, given as a 4×4 list or as ``{xyz, rpy}`` (m, rad)."""
    if value is None:
        return _eye4()
    if isinstance(value, dict):
        for key in sorted(set(value) - {"xyz", "rpy"}):
            chk.error(f"{path}.{key}", value[key], "a known key (xyz, rpy)")
        xyz = chk.vector(f"{path}.xyz", value.get("xyz", [0.0, 0.0, 0.0]), 3)
        rpy = chk.vector(f"{path}.rpy", value.get("rpy", [0.0, 0.0, 0.0]), 3)
        if xyz is None or rpy is None:
            return None
        return pose_xyz_rpy(xyz, rpy)
    if not isinstance(value, list) or len(value) != 4:
        chk.error(path, value, "a 4x4 list of numbers or a table {xyz, rpy}")
        return None
    rows = [chk.vector(f"{path}[{i}]", row, 4) for i, row in enumerate(value)]
    if any(r is None for r in rows):
        return None
    T = np.array(rows, dtype=float)
    R = T[:3, :3].copy()
    if not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0], atol=1e-12):
        chk.error(f"{path}[3]", T[3].tolist(), "[0, 0, 0, 1]")
        return None
    defect = float(np.max(np.abs(R.T @ R - np.eye(3))))
    det = float(np.linalg.det(R))
    if not (defect <= RIGID_TYPED_TOLERANCE and det > 0.0):
        chk.error(path, T[:3, :3].tolist(),
                  f"a rotation in rows 0-2, columns 0-2: orthonormal with det = +1 (this one "
                  f"has max |R^T R - I| = {defect:.3g}, det = {det:.6g}; up to "
                  f"{RIGID_TYPED_TOLERANCE:g} is re-orthonormalised), or the table "
                  f"{{xyz = [x, y, z], rpy = [roll, pitch, yaw]}} in m and rad")
        return None
    if defect > RIGID_TOLERANCE:
        # Hand-typed matrices (0.866 for cos 30°) are off by ~1e-5: use the nearest
        # rotation (the orthogonal polar factor, as the FMU's Björck iteration gives).
        U, _, Vt = np.linalg.svd(R)
        fixed = U @ Vt
        T[:3, :3] = fixed
        chk.warn(path, R.tolist(),
                 f"a rotation orthonormal to {RIGID_TOLERANCE:g}: max |R^T R - I| = "
                 f"{defect:.3g}, so the nearest rotation is used (entries change by up to "
                 f"{np.max(np.abs(fixed - R)):.3g}); write {{xyz, rpy}} to give it exactly")
    return tuple(tuple(float(x) for x in row) for row in T)



def pose_xyz_rpy(xyz: Sequence[float],
                 rpy: Sequence[float]) -> tuple[tuple[float, ...], ...]:
    """The homogeneous transform (4x4, rows as tuples) of a position ``xyz`` (m, (3,))
    and a rotation :func:`rpy_to_matrix` of ``rpy`` (rad, (3,))."""
    T = np.eye(4)
    T[:3, :3] = rpy_to_matrix(rpy)
    T[:3, 3] = [float(x) for x in xyz]
    return tuple(tuple(float(x) for x in row) for row in T)


def rpy_to_matrix(rpy: Sequence[float]) -> NDArray[np.float64]:
    """Rotation Rz(yaw)·Ry(pitch)·Rx(roll), shape (3, 3).

    Parameters
    ----------
    rpy:
        Roll, pitch, yaw in rad, shape (3,).
    """
    r, p, y = (float(x) for x in rpy)
    cr, sr, cp, sp = math.cos(r), math.sin(r), math.cos(p), math.sin(p)
    cy, sy = math.cos(y), math.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def _joint(chk: _Checker, i: int, raw: dict[str, Any]) -> JointSpec | None:
    p = f"joint[{i}]"
    n_before = chk.n_errors()
    for key in sorted(set(raw) - JOINT_KEYS):
        chk.error(f"{p}.{key}", raw[key], f"a known key ({', '.join(sorted(JOINT_KEYS))})")
    for key in JOINT_REQUIRED:
        if key not in raw:
            chk.error(f"{p}.{key}", _MISSING, "a value (required)")
    if "notes" in raw:
        chk.text(f"{p}.notes", raw["notes"])
    jtype = raw.get("type")
    if "type" in raw and jtype not in ("R", "P"):
        chk.error(f"{p}.type", jtype, '"R" or "P"')
    if i > 3 and jtype == "P":
        chk.error(f"{p}.type", jtype, '"R": joints 4-6 form a spherical wrist and must be revolute')

    def num(key: str, default: float | None = None) -> float | None:
        if key not in raw:
            return default
        return chk.number(f"{p}.{key}", raw[key])

    a, alpha = num("a"), num("alpha")
    d, theta, offset = num("d", 0.0), num("theta", 0.0), num("offset", 0.0)
    m = num("m")
    Jm, G, B = num("Jm", 0.0), num("G", 1.0), num("B", 0.0)
    r = chk.vector(f"{p}.r", raw["r"], 3) if "r" in raw else None
    inertia = chk.vector(f"{p}.I", raw["I"], 6) if "I" in raw else None
    Tc = chk.vector(f"{p}.Tc", raw.get("Tc", [0.0, 0.0]), 2)
    qlim: tuple[float, ...] | None
    if "qlim" in raw:
        qlim = chk.vector(f"{p}.qlim", raw["qlim"], 2)
        if qlim is not None and not qlim[0] < qlim[1]:
            chk.error(f"{p}.qlim", list(qlim), "[lower, upper] with lower < upper")
            qlim = None
    elif jtype == "P":
        chk.error(f"{p}.qlim", _MISSING, "[lower, upper] in m (required for a prismatic joint)")
        qlim = None
    else:
        qlim = (-math.pi, math.pi)
    qd_max = num("qd_max")
    tau_max = num("tau_max")

    if jtype == "R" and theta not in (None, 0.0):
        chk.error(f"{p}.theta", theta, "0 for a revolute joint (put a constant angle in offset)")
    if jtype == "P" and d not in (None, 0.0):
        chk.error(f"{p}.d", d, "0 for a prismatic joint (put a constant length in offset)")
    if m is not None and m < 0:
        chk.error(f"{p}.m", m, "a mass >= 0 kg")
    if Jm is not None and Jm < 0:
        chk.error(f"{p}.Jm", Jm, "a motor inertia >= 0 kg·m²")
    if B is not None and B < 0:
        chk.error(f"{p}.B", B, "a viscous friction coefficient >= 0 N·m·s/rad")
    if G is not None and G == 0:
        chk.error(f"{p}.G", G, "a non-zero gear ratio")
    if Tc is not None and (Tc[0] < 0 or Tc[1] > 0):
        chk.error(f"{p}.Tc", list(Tc), "[Tc+ >= 0, Tc- <= 0] N·m (Corke's convention)")
    for key, val in (("qd_max", qd_max), ("tau_max", tau_max)):
        if val is not None and val <= 0:
            chk.error(f"{p}.{key}", val, "a positive limit")
    # Values whose sign was already refused above are not reported twice.
    for key, val, kind in (("m", m, "m"), ("Jm", Jm, "Jm"), ("G", G, "G"), ("B", B, "B"),
                           ("a", a, "length"), ("d", d, "length"), ("qd_max", qd_max, "qd_max"),
                           ("tau_max", tau_max, "tau_max")):
        if val is not None and (val >= 0 or key in ("G", "a", "d")):
            chk.in_range(f"{p}.{key}", val, val, kind)
    if jtype == "P":
        chk.in_range(f"{p}.offset", offset, offset, "length")
        if qlim is not None and not chk.in_range(f"{p}.qlim", list(qlim),
                                                 max(abs(qlim[0]), abs(qlim[1])), "length"):
            qlim = None
    for key, vec, kind in (("r", r, "r"), ("I", inertia, "I"), ("Tc", Tc, "Tc")):
        if vec is not None:
            chk.in_range(f"{p}.{key}", list(vec), max(abs(x) for x in vec), kind)
    if inertia is not None:
        _check_inertia(chk, f"{p}.I", inertia)
    _check_units(chk, p, jtype, a=a, d=d, alpha=alpha, theta=theta, offset=offset, qlim=qlim)

    if chk.n_errors() > n_before:
        return None
    # No new error means every required value was read; the asserts tell mypy so.
    assert a is not None and alpha is not None and d is not None and theta is not None
    assert offset is not None and m is not None and Jm is not None and G is not None
    assert B is not None and r is not None and inertia is not None and Tc is not None
    assert qlim is not None
    return JointSpec(
        type=str(jtype), a=a, alpha=alpha, d=d, theta=theta, offset=offset,
        qlim=(qlim[0], qlim[1]), m=m, r=(r[0], r[1], r[2]),
        I=(inertia[0], inertia[1], inertia[2], inertia[3], inertia[4], inertia[5]),
        Jm=Jm, G=G, B=B, Tc=(Tc[0], Tc[1]), qd_max=qd_max, tau_max=tau_max,
    )


def _check_units(chk: _Checker, p: str, jtype: Any, *, a: float | None, d: float | None,
                 alpha: float | None, theta: float | None, offset: float | None,
                 qlim: tuple[float, ...] | None) -> None:
    """Warn about numbers that look like mm or degrees instead of m and rad."""
    lengths = {"a": a, "d": d}
    angles = {"alpha": alpha, "theta": theta}
    if jtype == "P":
        lengths["offset"] = offset
    elif jtype == "R":
        angles["offset"] = offset
    for key, x in lengths.items():
        if x is not None and abs(x) > MAX_PLAUSIBLE_LENGTH:
            chk.warn(f"{p}.{key}", x,
                     f"a length within ±{MAX_PLAUSIBLE_LENGTH:g} m (mm given? kept as given)")
    for key, x in angles.items():
        if x is not None and abs(x) > MAX_PLAUSIBLE_ANGLE:
            chk.warn(f"{p}.{key}", x, "an angle within ±2·pi rad (degrees given? kept as given)")
    if qlim is not None:
        bound = MAX_PLAUSIBLE_ANGLE if jtype == "R" else MAX_PLAUSIBLE_LENGTH
        unit = "±2·pi rad (degrees given?" if jtype == "R" else f"±{bound:g} m (mm given?"
        if max(abs(qlim[0]), abs(qlim[1])) > bound:
            chk.warn(f"{p}.qlim", list(qlim), f"limits within {unit} kept as given)")


def _check_inertia(chk: _Checker, path: str, inertia: tuple[float, ...]) -> None:
    eig = np.linalg.eigvalsh(_tensor(inertia))
    scale = max(1.0, float(np.max(np.abs(eig))))
    if eig[0] < -PSD_TOL * scale:
        chk.error(path, list(inertia),
                  f"a positive semi-definite tensor (smallest eigenvalue is {eig[0]:.6g} kg·m²)")
        return
    # A physical body satisfies the triangle inequality of its principal moments.
    # The classic published Puma 560 data does not; keep it, but say so.
    e = np.sort(eig)
    if e[0] + e[1] < e[2] * (1 - 1e-9) - PSD_TOL:
        chk.warn(path, list(inertia),
                 "principal moments satisfying the triangle inequality "
                 f"({e[0]:.4g} + {e[1]:.4g} < {e[2]:.4g}); kept as given")


def _raw(joint: dict[str, Any], key: str, default: float | None) -> float | None:
    """A joint value for a structural check; None if it is absent without a default, or bad.

    A missing or bad value was already reported where the joint was read, so this stays
    silent.
    """
    if key not in joint:
        return default
    x = as_number(joint[key])
    return x if x is not None and math.isfinite(x) else None


def _check_wrist(chk: _Checker, raw_joints: list[dict[str, Any]]) -> None:
    """Joints 4-6 must form a spherical wrist as the paper's inverse kinematics assumes.

    a4 = a5 = d5 = 0 and alpha4 = -alpha5 = ±pi/2 make axes 4, 5 and 6 meet in one
    point, the wrist centre; a6 = alpha6 = 0 make the flange sit d6 along z5 from it,
    so that P_c = p - d6·R·k (Sobh et al., eq. 10). A constant Tx(a6)·Rx(alpha6)
    loses nothing: it belongs in ``tool``. The raw values are checked, so a wrist
    problem is reported even when the same joint has other errors.
    """
    j4, j5, j6 = raw_joints[3], raw_joints[4], raw_joints[5]
    why = "for a spherical wrist (axes 4, 5, 6 meet in one point)"
    for path, value in (("joint[4].a", _raw(j4, "a", None)), ("joint[5].a", _raw(j5, "a", None)),
                        ("joint[5].d", _raw(j5, "d", 0.0))):
        if value is not None and abs(value) > STRUCT_TOL:
            chk.error(path, value, f"0 {why}")
    alpha4, alpha5 = _raw(j4, "alpha", None), _raw(j5, "alpha", None)
    right4 = alpha4 is not None and abs(abs(alpha4) - math.pi / 2) <= ANGLE_TOL
    right5 = alpha5 is not None and abs(abs(alpha5) - math.pi / 2) <= ANGLE_TOL
    if alpha4 is not None and not right4:
        chk.error("joint[4].alpha", alpha4, f"+pi/2 or -pi/2 {why}")
    if alpha5 is not None and not right5:
        chk.error("joint[5].alpha", alpha5, f"+pi/2 or -pi/2 {why}")
    if right4 and right5 and alpha4 is not None and alpha5 is not None \
            and abs(alpha4 + alpha5) > ANGLE_TOL:
        chk.error("joint[5].alpha", alpha5,
                  f"{-alpha4!r}, the opposite of joint[4].alpha (patterns (+pi/2, -pi/2) or "
                  "(-pi/2, +pi/2))")
    for key in ("a", "alpha"):
        value = _raw(j6, key, None)
        if value is not None and abs(value) > STRUCT_TOL:
            chk.error(f"joint[6].{key}", value,
                      "0 so that the flange lies d6 along the last wrist axis (put the constant "
                      "Tx(a6)·Rx(alpha6) in `tool`)")


def _check_cog(chk: _Checker, joints: tuple[JointSpec, ...]) -> None:
    """Warn where a centre of mass lies farther from its link frame than the arm reaches.

    The reach bound is the sum of every link's |a| + |d| + |offset| and the largest
    prismatic travel: a centre of mass outside it cannot belong to the arm and usually
    means a unit slip (Corke's Stanford arm data has some).
    """
    reach = sum(abs(j.a) + abs(j.d) + (abs(j.offset) + max(abs(j.qlim[0]), abs(j.qlim[1]))
                                       if j.type == "P" else 0.0) for j in joints)
    for i, js in enumerate(joints, start=1):
        dist = math.hypot(*js.r)
        if js.m > 0 and dist > reach:
            chk.warn(f"joint[{i}].r", list(js.r),
                     f"a centre of mass within the arm's reach ({reach:.4g} m from the link "
                     f"frame; this is {dist:.4g} m; kept as given)")


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float | int):
        return repr(float(v) + 0.0)
    if isinstance(v, str):
        # A JSON string is a TOML basic string (same escapes, \uXXXX included).
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"no TOML form for {type(v).__name__}")


def document_to_toml(doc: dict[str, Any], header: Sequence[str] = ()) -> str:
    """A robot document (``tomllib`` shape) as TOML text; floats written exactly (repr)."""
    lines = [f"# {h}" for h in header]
    for key in ("name", "source", "notes", "gravity"):
        if key in doc:
            lines.append(f"{key} = {_toml_value(doc[key])}")
    for key in ("base", "tool"):
        if key in doc:
            rows = ",\n  ".join(_toml_value(r) for r in doc[key])
            lines.append(f"{key} = [\n  {rows},\n]")
    for joint in doc.get("joint", []):
        lines += ["", "[[joint]]"]
        lines += [f"{k} = {_toml_value(v)}" for k, v in joint.items()]
    return "\n".join(lines) + "\n"
