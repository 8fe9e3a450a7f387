"""FMU variables as one table, and everything generated from it.

A :class:`VariableTable` lists every FMU variable once (name, value reference,
causality, variability, start value, unit, bounds, dependencies). From it, and from a
:class:`ModelInfo` (identifier, default experiment, capabilities), this module renders

- ``modelDescription.xml`` for FMI 2.0 (:func:`render_fmi2_xml`) and FMI 3.0
  (:func:`render_fmi3_xml`),
- ``sources/buildDescription.xml`` for FMI 3.0 (:func:`render_build_description`),
- ``model_config.h`` (:func:`render_model_config_h`), the C header that gives the
  generic wrapper in ``fmu_src/`` the instantiation token, sizes, value references
  and the per-variable facts (causality, variability, start, min, max, unit) it
  checks every ``fmi*Set*`` call against.

The instantiation token is a name-based UUID of the table and the model information,
so the XML and the binary agree exactly when they come from the same table, and every
output is byte-identical when rendered again. Nothing here knows what the model is.

Only Float64 (FMI 2 ``Real``) scalar variables are supported; names follow the
structured naming convention (``q[1]``, ``der(phi)``, ``tool.x``).
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import uuid
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Literal
from xml.sax.saxutils import escape, quoteattr

from .errors import ArmcosimError

Causality = Literal["parameter", "calculatedParameter", "input", "output", "local", "independent"]
Variability = Literal["constant", "fixed", "tunable", "discrete", "continuous"]
Initial = Literal["exact", "approx", "calculated"]

GENERATOR = "armcosim.models.fmu_interface"
GENERATOR_VERSION = "1"
MAX_VALUE_REFERENCE = 65535
BASE_UNIT_NAMES = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")

LOG_CATEGORIES: tuple[tuple[str, str], ...] = (
    ("logEvents", "Mode changes, resets and restored FMU states"),
    ("logStatusWarning", "Messages with status Warning (on unless switched off)"),
    ("logStatusDiscard", "Messages with status Discard (on unless switched off)"),
    ("logStatusError", "Messages with status Error (on unless switched off)"),
    ("logStatusFatal", "Messages with status Fatal (on unless switched off)"),
    ("logAll", "All of the above, plus one line per FMI call"),
)
"""Log categories of the generic wrapper (``fmu_src/wrapper/fmu_core.c``)."""

_TOKEN_NAMESPACE = uuid.uuid5(uuid.NAMESPACE_URL, "urn:armcosim:fmu:instantiation-token")
_IDENTIFIER = r"[A-Za-z_][A-Za-z0-9_]*(?:\[[0-9]+(?:,[0-9]+)*\])?"
_DOTTED = rf"{_IDENTIFIER}(?:\.{_IDENTIFIER})*"
_NAME_PATTERN = re.compile(rf"{_DOTTED}|der\({_DOTTED}\)")
_C_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")

# FMI 2.0.4 / 3.0 tables of legal causality, variability and initial combinations.
_LEGAL_VARIABILITY: Mapping[str, frozenset[str]] = {
    "parameter": frozenset({"fixed", "tunable"}),
    "calculatedParameter": frozenset({"fixed", "tunable"}),
    "input": frozenset({"discrete", "continuous"}),
    "output": frozenset({"constant", "discrete", "continuous"}),
    "local": frozenset({"constant", "fixed", "tunable", "discrete", "continuous"}),
    "independent": frozenset({"continuous"}),
}


def vr_blocks(*groups: tuple[int, Sequence[tuple[str, int]]]) -> dict[str, int]:
    """Value-reference blocks laid out in groups: block name -> value reference of its
    element 1.

    Each group is ``(first, ((name, size), ...))``: its blocks follow one another from
    ``first`` (a block of ``size`` elements takes ``size`` value references). The one
    layout both the variable table and a model glue's generated header are made from.

    Raises
    ------
    VariableTableError
        If a name repeats or two blocks overlap.
    """
    out: dict[str, int] = {}
    taken: list[tuple[int, int, str]] = []
    problems: list[str] = []
    for first, blocks in groups:
        vr = first
        for name, size in blocks:
            if name in out:
                problems.append(f"block {name!r} is laid out twice")
            problems += [f"block {name!r} ({vr}..{vr + size - 1}) overlaps {other!r}"
                         for lo, hi, other in taken if vr < hi and lo < vr + size]
            out.setdefault(name, vr)
            taken.append((vr, vr + size, name))
            vr += size
    if problems:
        raise VariableTableError("value-reference layout", problems)
    return out


def render_vr_defines(prefix: str, blocks: Mapping[str, int]) -> list[str]:
    """``#define <prefix>_VR_<NAME> <vr>`` of each block of :func:`vr_blocks`."""
    return [f"#define {prefix}_VR_{name} {vr}" for name, vr in blocks.items()]


class VariableTableError(ArmcosimError, ValueError):
    """A variable table or model information is inconsistent.

    ``problems`` lists every problem found, not only the first.
    """

    def __init__(self, table_name: str, problems: Sequence[str]) -> None:
        self.problems = list(problems)
        lines = "\n".join(f"  {p}" for p in self.problems)
        super().__init__(f"variable table {table_name!r}: {len(self.problems)} problem(s)\n{lines}")


@dataclass(frozen=True)
class DisplayUnit:
    """A display unit: ``display_value = factor * value + offset``.

    Attributes
    ----------
    name:
        Unit string shown to users, e.g. ``"deg"``.
    factor, offset:
        Conversion from the unit it belongs to (dimensionless).
    """

    name: str
    factor: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True)
class Unit:
    """A unit with its SI base-unit exponents, as FMI ``<Unit>`` declares it.

    Attributes
    ----------
    name:
        Unit string used in variables, e.g. ``"N.m"``.
    base_units:
        ``(base, exponent)`` pairs over :data:`BASE_UNIT_NAMES`; ``N.m`` is
        ``(("kg", 1), ("m", 2), ("s", -2))``.
    factor, offset:
        ``value_in_base_units = factor * value + offset``.
    display_units:
        Alternative units for display, e.g. ``deg`` for ``rad``.
    """

    name: str
    base_units: tuple[tuple[str, int], ...] = ()
    factor: float = 1.0
    offset: float = 0.0
    display_units: tuple[DisplayUnit, ...] = ()


_DEG = math.degrees(1.0)

STANDARD_UNITS: Mapping[str, Unit] = {
    u.name: u
    for u in (
        Unit("1"),
        Unit("s", (("s", 1),), display_units=(DisplayUnit("ms", 1e3),)),
        Unit("m", (("m", 1),), display_units=(DisplayUnit("mm", 1e3),)),
        Unit("m/s", (("m", 1), ("s", -1))),
        Unit("m/s2", (("m", 1), ("s", -2))),
        Unit("rad", (("rad", 1),), display_units=(DisplayUnit("deg", _DEG),)),
        Unit("rad/s", (("rad", 1), ("s", -1)),
             display_units=(DisplayUnit("deg/s", _DEG), DisplayUnit("rpm", 30.0 / math.pi))),
        Unit("rad/s2", (("rad", 1), ("s", -2)), display_units=(DisplayUnit("deg/s2", _DEG),)),
        Unit("kg", (("kg", 1),)),
        Unit("kg.m2", (("kg", 1), ("m", 2))),
        Unit("N", (("kg", 1), ("m", 1), ("s", -2))),
        Unit("N.m", (("kg", 1), ("m", 2), ("s", -2))),
        Unit("N.s/m", (("kg", 1), ("s", -1))),
        Unit("N.m.s/rad", (("kg", 1), ("m", 2), ("s", -1), ("rad", -1))),
        Unit("J", (("kg", 1), ("m", 2), ("s", -2))),
    )
}
"""Units any table may use without declaring them: SI with radians as a base unit."""


@dataclass(frozen=True)
class Variable:
    """One scalar Float64 FMU variable.

    Attributes
    ----------
    name:
        Structured name: ``phi``, ``q[1]``, ``tool.x``, ``der(phi)``.
    value_reference:
        Unique in the table, 0 .. :data:`MAX_VALUE_REFERENCE`.
    causality, variability:
        As in the FMI standard.
    initial:
        ``None`` means the standard's default for the causality and variability.
    start:
        Start value in ``unit``; required for parameters, inputs and ``initial``
        exact or approx, forbidden for calculated variables.
    unit, display_unit:
        Unit names, from :data:`STANDARD_UNITS` or the table's own units.
    min_value, max_value:
        Declared bounds; the FMU rejects values outside them (never clamps).
        ``None``: unbounded.
    description:
        One line for users of the FMU.
    derivative_of:
        Name of the continuous state this variable is the time derivative of.
    dependencies:
        For outputs and derivatives: the inputs and states the value depends on in
        continuous time. ``None``: not known (the importer assumes all).
    initial_dependencies:
        For initial unknowns: the inputs and ``initial="exact"`` variables the value
        depends on when leaving Initialization Mode. ``None``: not known.
    """

    name: str
    value_reference: int
    causality: Causality
    variability: Variability = "continuous"
    initial: Initial | None = None
    start: float | None = None
    unit: str | None = None
    display_unit: str | None = None
    min_value: float | None = None
    max_value: float | None = None
    description: str = ""
    derivative_of: str | None = None
    dependencies: tuple[str, ...] | None = None
    initial_dependencies: tuple[str, ...] | None = None

    @property
    def effective_initial(self) -> Initial | None:
        """The ``initial`` attribute with the FMI default filled in (``None`` if none applies)."""
        if self.initial is not None:
            return self.initial
        if self.causality in ("input", "independent"):
            return None
        if self.causality == "parameter" or self.variability == "constant":
            return "exact"
        return "calculated"

    @property
    def c_name(self) -> str:
        """C identifier of the value reference, e.g. ``vr_der_phi`` for ``der(phi)``."""
        body = self.name.replace("der(", "der_").replace(")", "")
        body = re.sub(r"[\[\].,]+", "_", body).strip("_")
        return f"vr_{body}"


@dataclass(frozen=True)
class DefaultExperiment:
    """The ``<DefaultExperiment>`` of the model description (s; tolerance is relative)."""

    start_time: float = 0.0
    stop_time: float | None = None
    tolerance: float | None = None
    step_size: float | None = None


@dataclass(frozen=True)
class ModelInfo:
    """Model-level facts of an FMU that are not variables.

    Attributes
    ----------
    model_name:
        Human-readable name (``modelName``).
    model_identifier:
        C identifier; names the binary and, in source FMUs, prefixes functions.
    internal_step_size:
        Default fixed internal step of co-simulation, s (``FMU_DEFAULT_INTERNAL_STEP``
        in ``model_config.h``; not declared as FMI 3 ``fixedInternalStepSize``, since a
        parameter may change it).
    provides_directional_derivatives:
        The model implements ``fmu_model_get_directional_derivative`` (Model Exchange).
    """

    model_name: str
    model_identifier: str
    internal_step_size: float
    description: str = ""
    author: str = ""
    version: str = ""
    copyright_notice: str = ""
    license_name: str = ""
    generation_tool: str = "armcosim"
    default_experiment: DefaultExperiment = field(default_factory=DefaultExperiment)
    model_exchange: bool = True
    co_simulation: bool = True
    provides_directional_derivatives: bool = False


@dataclass(frozen=True)
class VariableTable:
    """All variables of one FMU; validated on construction.

    Attributes
    ----------
    name:
        Names the table in banners and messages.
    variables:
        In ``ModelVariables`` order. Exactly one must be ``independent`` (time).
    units:
        Units beyond :data:`STANDARD_UNITS` (a unit of the same name replaces the
        standard one).

    Raises
    ------
    VariableTableError
        Listing every problem found.

    Examples
    --------
    >>> t = VariableTable("demo", (
    ...     Variable("time", 0, "independent", unit="s"),
    ...     Variable("k", 1, "parameter", "fixed", start=2.0, min_value=0.0),
    ... ))
    >>> [v.c_name for v in t.variables]
    ['vr_time', 'vr_k']
    """

    name: str
    variables: tuple[Variable, ...]
    units: tuple[Unit, ...] = ()

    def __post_init__(self) -> None:
        problems = _table_problems(self)
        if problems:
            raise VariableTableError(self.name, problems)

    def by_name(self, name: str) -> Variable:
        """Return the variable called ``name``.

        Raises
        ------
        KeyError
            If there is none.
        """
        for v in self.variables:
            if v.name == name:
                return v
        raise KeyError(f"variable table {self.name!r} has no variable {name!r}")

    @property
    def derivatives(self) -> tuple[Variable, ...]:
        """Derivative variables, in table order: this order defines the state vector."""
        return tuple(v for v in self.variables if v.derivative_of is not None)

    @property
    def states(self) -> tuple[Variable, ...]:
        """Continuous states, in state-vector order."""
        return tuple(self.by_name(d.derivative_of) for d in self.derivatives if d.derivative_of)

    @property
    def outputs(self) -> tuple[Variable, ...]:
        """Variables with causality output, in table order."""
        return tuple(v for v in self.variables if v.causality == "output")

    @property
    def initial_unknowns(self) -> tuple[Variable, ...]:
        """What ``ModelStructure/InitialUnknowns`` must list, in table order."""
        state_names = {s.name for s in self.states}
        result = []
        for v in self.variables:
            calculated = v.effective_initial in ("approx", "calculated")
            if (
                (v.causality == "output" and calculated)
                or v.causality == "calculatedParameter"
                or ((v.name in state_names or v.derivative_of is not None) and calculated)
            ):
                result.append(v)
        return tuple(result)

    def unit(self, name: str) -> Unit:
        """The definition of unit ``name`` (own units first, then the standard ones)."""
        for u in self.units:
            if u.name == name:
                return u
        return STANDARD_UNITS[name]

    def used_units(self) -> tuple[Unit, ...]:
        """Definitions of the units the variables use, sorted by name."""
        names = sorted({v.unit for v in self.variables if v.unit is not None})
        return tuple(self.unit(n) for n in names)


def _table_problems(table: VariableTable) -> list[str]:
    problems: list[str] = []
    names: dict[str, Variable] = {}
    refs: dict[int, str] = {}
    c_names: dict[str, str] = {}
    unit_names = {u.name for u in table.units} | set(STANDARD_UNITS)
    for v in table.variables:
        where = f"variable {v.name!r}"
        if v.name in names:
            problems.append(f"{where}: the name is used twice")
        names[v.name] = v
        if not _NAME_PATTERN.fullmatch(v.name):
            problems.append(f"{where}: not a structured FMI name such as q[1] or der(phi)")
        elif v.c_name in c_names:
            problems.append(f"{where}: C name {v.c_name} clashes with {c_names[v.c_name]!r}")
        c_names.setdefault(v.c_name, v.name)
        if not 0 <= v.value_reference <= MAX_VALUE_REFERENCE:
            problems.append(
                f"{where}: value reference {v.value_reference} outside 0..{MAX_VALUE_REFERENCE}"
            )
        elif v.value_reference in refs:
            problems.append(
                f"{where}: value reference {v.value_reference} is also {refs[v.value_reference]!r}"
            )
        refs.setdefault(v.value_reference, v.name)
        problems += _variable_problems(v, where, unit_names, table)
    independents = [v.name for v in table.variables if v.causality == "independent"]
    if len(independents) != 1:
        problems.append(f"exactly one independent variable (time) expected, found {independents}")
    problems += _structure_problems(table, names)
    return problems


def _variable_problems(
    v: Variable, where: str, unit_names: set[str], table: VariableTable
) -> list[str]:
    problems: list[str] = []
    if v.variability not in _LEGAL_VARIABILITY.get(v.causality, frozenset()):
        problems.append(f"{where}: causality {v.causality} with variability {v.variability}")
    initial = v.effective_initial
    if v.initial is not None and v.causality in ("input", "independent"):
        problems.append(f"{where}: initial must not be given for causality {v.causality}")
    if v.causality == "parameter" and initial != "exact":
        problems.append(f"{where}: a parameter must have initial=\"exact\", not {initial!r}")
    if v.causality == "calculatedParameter" and initial == "exact":
        problems.append(f"{where}: a calculatedParameter cannot have initial=\"exact\"")
    if v.variability == "constant" and initial != "exact":
        problems.append(f"{where}: a constant must have initial=\"exact\"")
    needs_start = initial in ("exact", "approx") or v.causality == "input"
    for label, number in (("start", v.start), ("min", v.min_value), ("max", v.max_value)):
        if number is not None and not math.isfinite(number):
            problems.append(f"{where}: {label} = {number} is not finite (use None for no bound)")
    if needs_start and v.start is None:
        problems.append(f"{where}: a start value is required")
    if not needs_start and v.start is not None:
        problems.append(f"{where}: a start value is not allowed (initial={initial!r})")
    lo = -math.inf if v.min_value is None else v.min_value
    hi = math.inf if v.max_value is None else v.max_value
    if lo > hi:
        problems.append(f"{where}: min {lo} > max {hi}")
    elif v.start is not None and not lo <= v.start <= hi:
        problems.append(f"{where}: start {v.start} outside [{lo}, {hi}]")
    if v.unit is not None and v.unit not in unit_names:
        problems.append(f"{where}: unit {v.unit!r} is not defined")
    if v.display_unit is not None:
        if v.unit is None or v.unit not in unit_names:
            problems.append(f"{where}: display unit {v.display_unit!r} needs a defined unit")
        elif v.display_unit not in {d.name for d in table.unit(v.unit).display_units}:
            problems.append(f"{where}: display unit {v.display_unit!r} is not one of {v.unit!r}")
    return problems


def _structure_problems(table: VariableTable, names: Mapping[str, Variable]) -> list[str]:
    problems: list[str] = []
    states: set[str] = set()
    for v in table.variables:
        if v.derivative_of is None:
            continue
        state = names.get(v.derivative_of)
        if state is None:
            problems.append(f"variable {v.name!r}: derivative_of {v.derivative_of!r} is unknown")
        elif state.variability != "continuous" or v.variability != "continuous":
            problems.append(f"variable {v.name!r}: state and derivative must be continuous")
        elif state.name in states:
            problems.append(f"variable {v.name!r}: {state.name!r} has two derivatives")
        else:
            states.add(state.name)
    if problems:
        return problems
    initial_unknowns = set(table.initial_unknowns)
    for v in table.variables:
        where = f"variable {v.name!r}"
        if v.dependencies is not None:
            if v.causality != "output" and v.derivative_of is None:
                problems.append(f"{where}: dependencies are only for outputs and derivatives")
            for d in v.dependencies:
                known = names.get(d)
                if known is None or not (
                    known.causality in ("input", "independent") or known.name in states
                ):
                    problems.append(f"{where}: dependency {d!r} is not an input or a state")
        if v.initial_dependencies is not None:
            if v not in initial_unknowns:
                problems.append(f"{where}: initial_dependencies are only for initial unknowns")
            for d in v.initial_dependencies:
                known = names.get(d)
                if known is None or not (
                    known.causality in ("input", "independent")
                    or known.effective_initial == "exact"
                ):
                    problems.append(
                        f"{where}: initial dependency {d!r} is not an input or initial=exact"
                    )
    return problems


def _info_problems(info: ModelInfo) -> list[str]:
    problems: list[str] = []
    if not _C_IDENTIFIER.fullmatch(info.model_identifier):
        problems.append(f"model_identifier {info.model_identifier!r} is not a C identifier")
    if not (math.isfinite(info.internal_step_size) and info.internal_step_size > 0):
        problems.append(f"internal_step_size = {info.internal_step_size}, expected a number > 0")
    if not (info.model_exchange or info.co_simulation):
        problems.append("neither model_exchange nor co_simulation is provided")
    return problems


def check_model_info(info: ModelInfo) -> None:
    """Validate ``info``.

    Raises
    ------
    VariableTableError
        Listing every problem found.
    """
    problems = _info_problems(info)
    if problems:
        raise VariableTableError(info.model_identifier, problems)


def instantiation_token(table: VariableTable, info: ModelInfo) -> str:
    """The FMI instantiation token (FMI 2 ``guid``) of ``table`` and ``info``.

    A uuid5 of the SHA-256 of their canonical JSON and the generator version: the
    same inputs always give the same token, any change gives another.

    Examples
    --------
    >>> t = VariableTable("demo", (Variable("time", 0, "independent"),))
    >>> i = ModelInfo("demo", "demo", 1e-3)
    >>> instantiation_token(t, i) == instantiation_token(t, i)
    True
    """
    canonical = json.dumps(
        {"generator": [GENERATOR, GENERATOR_VERSION], "table": asdict(table), "info": asdict(info)},
        sort_keys=True,
        allow_nan=False,
        separators=(",", ":"),
    )
    digest = hashlib.sha256(canonical.encode("utf-8")).hexdigest()
    return "{" + str(uuid.uuid5(_TOKEN_NAMESPACE, digest)) + "}"


# ---------------------------------------------------------------------------
# XML rendering
# ---------------------------------------------------------------------------


def _number(x: float) -> str:
    """Shortest round-trip decimal of a double, valid in XML and C."""
    return repr(float(x))


def _attrs(pairs: Iterable[tuple[str, str | None]]) -> str:
    return "".join(f" {k}={quoteattr(v)}" for k, v in pairs if v is not None)


def _banner(table: VariableTable) -> str:
    return f"GENERATED by {GENERATOR} from variable table {table.name!r}; do not edit"


def _header_lines(table: VariableTable, info: ModelInfo, fmi_version: str) -> list[str]:
    check_model_info(info)
    token_name = "guid" if fmi_version == "2.0" else "instantiationToken"
    root = _attrs(
        [
            ("fmiVersion", fmi_version),
            ("modelName", info.model_name),
            (token_name, instantiation_token(table, info)),
            ("description", info.description or None),
            ("author", info.author or None),
            ("version", info.version or None),
            ("copyright", info.copyright_notice or None),
            ("license", info.license_name or None),
            ("generationTool", info.generation_tool),
            ("variableNamingConvention", "structured"),
            ("numberOfEventIndicators", "0" if fmi_version == "2.0" else None),
        ]
    )
    return [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f"<!-- {escape(_banner(table))} -->",
        f"<fmiModelDescription{root}>",
    ]


def _common_lines(table: VariableTable, info: ModelInfo) -> list[str]:
    lines = ["  <UnitDefinitions>"]
    for u in table.used_units():
        exps = dict(u.base_units)
        base = [(b, str(exps[b]) if b in exps else None) for b in BASE_UNIT_NAMES]
        base += [("factor", _number(u.factor) if u.factor != 1.0 else None),
                 ("offset", _number(u.offset) if u.offset != 0.0 else None)]
        lines.append(f"    <Unit{_attrs([('name', u.name)])}>")
        lines.append(f"      <BaseUnit{_attrs(base)}/>")
        for d in u.display_units:
            attrs = [("name", d.name), ("factor", _number(d.factor)),
                     ("offset", _number(d.offset) if d.offset != 0.0 else None)]
            lines.append(f"      <DisplayUnit{_attrs(attrs)}/>")
        lines.append("    </Unit>")
    lines.append("  </UnitDefinitions>")
    lines.append("  <LogCategories>")
    for name, description in LOG_CATEGORIES:
        lines.append(f"    <Category{_attrs([('name', name), ('description', description)])}/>")
    lines.append("  </LogCategories>")
    e = info.default_experiment
    experiment = [
        ("startTime", _number(e.start_time)),
        ("stopTime", None if e.stop_time is None else _number(e.stop_time)),
        ("tolerance", None if e.tolerance is None else _number(e.tolerance)),
        ("stepSize", None if e.step_size is None else _number(e.step_size)),
    ]
    lines.append(f"  <DefaultExperiment{_attrs(experiment)}/>")
    return lines


def _value_attrs(v: Variable) -> list[tuple[str, str | None]]:
    return [
        ("unit", v.unit),
        ("displayUnit", v.display_unit),
        ("min", None if v.min_value is None else _number(v.min_value)),
        ("max", None if v.max_value is None else _number(v.max_value)),
        ("start", None if v.start is None else _number(v.start)),
    ]


def _initial_attr(v: Variable) -> str | None:
    return None if v.causality in ("input", "independent") else v.effective_initial


def _deps(names: tuple[str, ...] | None, key: Mapping[str, int]) -> str | None:
    if names is None:
        return None
    return " ".join(str(k) for k in sorted(key[n] for n in names))


def render_fmi2_xml(
    table: VariableTable, info: ModelInfo, *, source_files: Sequence[str] = ()
) -> str:
    """Render the FMI 2.0 ``modelDescription.xml``.

    Parameters
    ----------
    table, info:
        The FMU's variables and model information.
    source_files:
        C files in ``sources/`` to list in ``<SourceFiles>`` (names relative to it).

    Returns
    -------
    str
        The document; identical for identical inputs.

    Raises
    ------
    VariableTableError
        If ``info`` is invalid.
    """
    lines = _header_lines(table, info, "2.0")
    files = [f"      <File{_attrs([('name', f)])}/>" for f in source_files]
    sources = ["    <SourceFiles>", *files, "    </SourceFiles>"] if files else []
    caps = [("canGetAndSetFMUstate", "true"), ("canSerializeFMUstate", "true")]
    if info.model_exchange:
        me = _attrs([("modelIdentifier", info.model_identifier),
                     ("completedIntegratorStepNotNeeded", "true"), *caps,
                     ("providesDirectionalDerivative",
                      "true" if info.provides_directional_derivatives else None)])
        lines += [f"  <ModelExchange{me}>", *sources, "  </ModelExchange>"] if sources else [
            f"  <ModelExchange{me}/>"]
    if info.co_simulation:
        cs = _attrs([("modelIdentifier", info.model_identifier),
                     ("canHandleVariableCommunicationStepSize", "true"),
                     ("canInterpolateInputs", "false"), ("maxOutputDerivativeOrder", "0"), *caps])
        lines += [f"  <CoSimulation{cs}>", *sources, "  </CoSimulation>"] if sources else [
            f"  <CoSimulation{cs}/>"]
    lines += _common_lines(table, info)
    index = {v.name: i + 1 for i, v in enumerate(table.variables)}
    lines.append("  <ModelVariables>")
    for i, v in enumerate(table.variables, start=1):
        head = _attrs([("name", v.name), ("valueReference", str(v.value_reference)),
                       ("description", v.description or None), ("causality", v.causality),
                       ("variability", v.variability), ("initial", _initial_attr(v))])
        derivative = None if v.derivative_of is None else str(index[v.derivative_of])
        real = _attrs([*_value_attrs(v), ("derivative", derivative)])
        lines += [f"    <!-- {i} -->", f"    <ScalarVariable{head}>", f"      <Real{real}/>",
                  "    </ScalarVariable>"]
    lines.append("  </ModelVariables>")
    lines.append("  <ModelStructure>")
    for group, members, initial in (
        ("Outputs", table.outputs, False),
        ("Derivatives", table.derivatives, False),
        ("InitialUnknowns", table.initial_unknowns, True),
    ):
        if not members:
            continue
        lines.append(f"    <{group}>")
        for v in members:
            deps = _deps(v.initial_dependencies if initial else v.dependencies, index)
            attrs = _attrs([("index", str(index[v.name])), ("dependencies", deps)])
            lines.append(f"      <Unknown{attrs}/>")
        lines.append(f"    </{group}>")
    lines += ["  </ModelStructure>", "</fmiModelDescription>", ""]
    return "\n".join(lines)


def render_fmi3_xml(table: VariableTable, info: ModelInfo) -> str:
    """Render the FMI 3.0 ``modelDescription.xml``.

    Parameters
    ----------
    table, info:
        The FMU's variables and model information.

    Returns
    -------
    str
        The document; identical for identical inputs.

    Raises
    ------
    VariableTableError
        If ``info`` is invalid.
    """
    lines = _header_lines(table, info, "3.0")
    caps = [("canGetAndSetFMUState", "true"), ("canSerializeFMUState", "true")]
    if info.model_exchange:
        me = _attrs([("modelIdentifier", info.model_identifier),
                     ("needsCompletedIntegratorStep", "false"), *caps,
                     ("providesDirectionalDerivatives",
                      "true" if info.provides_directional_derivatives else None)])
        lines.append(f"  <ModelExchange{me}/>")
    if info.co_simulation:
        cs = _attrs([("modelIdentifier", info.model_identifier),
                     ("canHandleVariableCommunicationStepSize", "true"),
                     # no fixedInternalStepSize: the internal step is a parameter
                     # (h_internal), so declaring it fixed would tell importers a falsehood
                     ("maxOutputDerivativeOrder", "0"), ("hasEventMode", "false"), *caps])
        lines.append(f"  <CoSimulation{cs}/>")
    lines += _common_lines(table, info)
    vrs = {v.name: v.value_reference for v in table.variables}
    lines.append("  <ModelVariables>")
    for v in table.variables:
        derivative = None if v.derivative_of is None else str(vrs[v.derivative_of])
        attrs = _attrs([("name", v.name), ("valueReference", str(v.value_reference)),
                        ("description", v.description or None), ("causality", v.causality),
                        ("variability", v.variability), ("initial", _initial_attr(v)),
                        *_value_attrs(v), ("derivative", derivative)])
        lines.append(f"    <Float64{attrs}/>")
    lines.append("  </ModelVariables>")
    lines.append("  <ModelStructure>")
    for element, members, initial in (
        ("Output", table.outputs, False),
        ("ContinuousStateDerivative", table.derivatives, False),
        ("InitialUnknown", table.initial_unknowns, True),
    ):
        for v in members:
            deps = _deps(v.initial_dependencies if initial else v.dependencies, vrs)
            attrs = _attrs([("valueReference", str(v.value_reference)), ("dependencies", deps)])
            lines.append(f"    <{element}{attrs}/>")
    lines += ["  </ModelStructure>", "</fmiModelDescription>", ""]
    return "\n".join(lines)


def render_build_description(
    info: ModelInfo,
    *,
    source_files: Sequence[str],
    definitions: Mapping[str, str] | None = None,
) -> str:
    """Render the FMI 3.0 ``sources/buildDescription.xml``.

    Parameters
    ----------
    info:
        Model information (for the model identifier).
    source_files:
        C files in ``sources/``, relative to it, compiled together into one binary.
    definitions:
        Preprocessor definitions the build needs, ``name -> value``.

    Returns
    -------
    str
        The document; identical for identical inputs.
    """
    check_model_info(info)
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f"<!-- GENERATED by {GENERATOR} for {escape(info.model_identifier)}; do not edit -->",
        '<fmiBuildDescription fmiVersion="3.0">',
        f"  <BuildConfiguration{_attrs([('modelIdentifier', info.model_identifier)])}>",
        '    <SourceFileSet language="C99">',
    ]
    lines += [f"      <SourceFile{_attrs([('name', f)])}/>" for f in source_files]
    for name, value in sorted((definitions or {}).items()):
        lines.append(f"      <PreprocessorDefinition{_attrs([('name', name), ('value', value)])}/>")
    lines += [
        '      <IncludeDirectory name="."/>',
        "    </SourceFileSet>",
        "  </BuildConfiguration>",
        "</fmiBuildDescription>",
        "",
    ]
    return "\n".join(lines)


# ---------------------------------------------------------------------------
# C header
# ---------------------------------------------------------------------------

_C_CAUSALITY = {
    "parameter": "FMU_CAUSALITY_PARAMETER",
    "calculatedParameter": "FMU_CAUSALITY_CALCULATED_PARAMETER",
    "input": "FMU_CAUSALITY_INPUT",
    "output": "FMU_CAUSALITY_OUTPUT",
    "local": "FMU_CAUSALITY_LOCAL",
    "independent": "FMU_CAUSALITY_INDEPENDENT",
}


def _c_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _c_number(x: float | None, unbounded: str) -> str:
    return unbounded if x is None else f"({_number(x)})"


def render_model_config_h(table: VariableTable, info: ModelInfo) -> str:
    """Render ``model_config.h``, the generated half of the wrapper-model interface.

    It defines the identifier, instantiation token, capability flags, sizes, the
    ``vr_<name>`` value references, the state and derivative orders, and
    ``FMU_VARIABLES(X)``, an X-macro with one row per variable that the wrapper
    expands into its table of per-variable checks.

    Parameters
    ----------
    table, info:
        The FMU's variables and model information.

    Returns
    -------
    str
        The header; identical for identical inputs.

    Raises
    ------
    VariableTableError
        If ``info`` is invalid.
    """
    check_model_info(info)
    n_states = len(table.states)
    time = next(v for v in table.variables if v.causality == "independent")
    rows = []
    for i, v in enumerate(table.variables):
        initial = _initial_attr(v)
        c_initial = "FMU_INITIAL_NONE" if initial is None else f"FMU_INITIAL_{initial.upper()}"
        start = "0.0" if v.start is None else f"({_number(v.start)})"
        rows.append(
            f"    X({i}, {v.c_name}, {_c_string(v.name)}, {_c_string(v.unit or '')}, "
            f"{_C_CAUSALITY[v.causality]}, FMU_VARIABILITY_{v.variability.upper()}, {c_initial}, "
            f"{int(v.start is not None)}, {start}, {_c_number(v.min_value, '(-INFINITY)')}, "
            f"{_c_number(v.max_value, 'INFINITY')})"
        )
    enum = [f"    {v.c_name} = {v.value_reference}," for v in table.variables]
    lines = [
        f"/* {_banner(table)}. */",
        "#ifndef FMU_MODEL_CONFIG_H",
        "#define FMU_MODEL_CONFIG_H",
        "",
        "#include <math.h>",
        "",
        f"#define FMU_MODEL_IDENTIFIER {info.model_identifier}",
        f"#define FMU_MODEL_IDENTIFIER_STRING {_c_string(info.model_identifier)}",
        f"#define FMU_INSTANTIATION_TOKEN {_c_string(instantiation_token(table, info))}",
        f"#define FMU_HAS_MODEL_EXCHANGE {int(info.model_exchange)}",
        f"#define FMU_HAS_CO_SIMULATION {int(info.co_simulation)}",
        "#define FMU_PROVIDES_DIRECTIONAL_DERIVATIVES "
        f"{int(info.provides_directional_derivatives)}",
        f"#define FMU_DEFAULT_INTERNAL_STEP ({_number(info.internal_step_size)})",
        f"#define FMU_N_VARIABLES {len(table.variables)}",
        f"#define FMU_N_STATES {n_states}",
        "#define FMU_N_EVENT_INDICATORS 0",
        f"#define FMU_VR_MAX {max(v.value_reference for v in table.variables)}",
        f"#define FMU_VR_TIME {time.c_name}",
        "",
        "enum {",
        *enum,
        "};",
        "",
    ]
    if n_states:
        lines += [
            "/* Continuous states and their derivatives, in state-vector order. */",
            "#define FMU_STATE_VRS {" + ", ".join(s.c_name for s in table.states) + "}",
            "#define FMU_DERIVATIVE_VRS {" + ", ".join(d.c_name for d in table.derivatives) + "}",
            "",
        ]
    lines += [
        "/* X(index, vr, name, unit, causality, variability, initial, has_start, start, min,"
        " max) */",
        "#define FMU_VARIABLES(X) \\",
        " \\\n".join(rows),
        "",
        "#endif /* FMU_MODEL_CONFIG_H */",
        "",
    ]
    return "\n".join(lines)
