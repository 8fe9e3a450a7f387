"""The CasADi Functions of one arm type, with named inputs and outputs.

This is the list the code generator compiles (plus those of
:mod:`armcosim.models.symbolic.inverse`, when present). Every function takes the
kernel constants ``k`` as its last input; ``acs_derive`` maps the raw parameters
``p`` to ``k``.

The dynamics kernels are written for readability, in terms of the parameters;
building them here then moves every subexpression that depends on the parameters
only (``d·sin α``, ``G²·Jm``, inertias moved into the joint frames, …) out of the
per-call code into ``acs_derive`` (:class:`_Hoister`), so that a kernel call does
arithmetic on the state only. The move repeats each operation exactly (same
operands, same order, no simplification), so it does not change a bit of the
results; the changes of arithmetic are the polynomial sin/cos of the joint angles
(absolute difference below 1e-15 from libm's) and the friction's tanh by expm1
(within 3 ulp of libm's tanh).
"""

from __future__ import annotations

import importlib
import struct
from typing import cast

import casadi as ca

from ..params import N_HOISTED, N_K, N_K_BASE, N_P, derived_index, joint_index
from ..robot import N_JOINTS
from . import differential as diff
from . import dynamics as dyn
from . import kinematics as kin
from .integrator import rk4_step

ARM_TYPES = tuple(a + b + c for a in "RP" for b in "RP" for c in "RP")
FUNCTION_OPTIONS = {"cse": True}
# The dynamics kernels, rewritten by _Hoister. The kinematics and inverse-kinematics
# functions read only the base entries of k (their callers may build k by hand).
_FAST = frozenset(f"acs_{n}" for n in ("rne", "rne_sim", "inertia", "coriolis", "gravload",
                                       "friction", "accel", "accel_sim"))


def _check_arm_type(arm_type: str) -> None:
    if arm_type not in ARM_TYPES:
        raise ValueError(f"arm type {arm_type!r} is not one of {', '.join(ARM_TYPES)}")


class _Hoister:
    """Moves parameter-only subexpressions of kernels into new entries of ``k``.

    :meth:`rewrite` copies a function instruction by instruction. An operation whose
    operands all depend on ``k`` alone is not emitted; it is interned (equal
    operations on equal operands share one entry, across all kernels of the arm
    type) as an expression of the base constants ``k[:N_K_BASE]``. Where such a
    value feeds an operation on the state, or an output, the kernel reads it from
    ``k[N_K_BASE + i]`` instead, and :meth:`derived` gives ``acs_derive`` the
    expressions to compute once.

    Three replacements avoid calls in the kernels, where a call makes every live
    value spill: ``sq(x)`` becomes ``x*x`` (CasADi emits ``sq`` as a call to a
    global helper, which gcc may not inline in position-independent code),
    ``sin``/``cos`` of a state-dependent angle become
    :func:`~armcosim.models.symbolic.kinematics.sincos` (one shared reduction and
    polynomial per angle, no libm call), and ``tanh`` becomes
    :func:`~armcosim.models.symbolic.kinematics.tanh_expm1` (one libm call instead of
    glibc tanh's two). The symbolic model itself keeps ``ca.sin``/``ca.cos``/``ca.tanh``,
    so CasADi's derivatives of it stay right.
    """

    def __init__(self) -> None:
        self.k0 = ca.SX.sym("k0", N_K_BASE)
        self._k0 = ca.vertsplit(self.k0)
        self._ids: dict[tuple[object, ...], int] = {}
        self._exprs: list[ca.SX] = []  # interned parameter-only values, by id
        self._kind: list[str] = []  # "k" (an entry of k), "c" (a constant), "op"
        self._slot: dict[int, int] = {}  # id -> index among the hoisted constants
        self._order: list[int] = []  # ids of the hoisted constants, in k order
        self._k_index: dict[int, int] = {}  # id of an entry of k -> its index

    def _intern(self, key: tuple[object, ...], kind: str, make: ca.SX | None = None) -> int:
        cid = self._ids.get(key)
        if cid is None:
            cid = self._ids[key] = len(self._exprs)
            self._exprs.append(make if make is not None else self._build(key))
            self._kind.append(kind)
        return cid

    def _build(self, key: tuple[object, ...]) -> ca.SX:
        """The expression of an operation key ``(op, id, …)`` on interned operands."""
        op = cast(int, key[0])
        es = [self._exprs[cast(int, d)] for d in key[1:]]
        return ca.SX.binary(op, es[0], es[1]) if len(es) == 2 else ca.SX.unary(op, es[0])

    def _use(self, cid: int, k: list[ca.SX]) -> ca.SX:
        """The kernel-side value of an interned parameter-only value."""
        kind = self._kind[cid]
        if kind == "k":
            return k[self._k_index[cid]]
        if kind == "c":
            return self._exprs[cid]
        slot = self._slot.get(cid)
        if slot is None:
            slot = self._slot[cid] = len(self._order)
            self._order.append(cid)
            if slot >= N_HOISTED:
                raise ValueError(f"more than N_HOISTED = {N_HOISTED} hoisted constants")
        return k[N_K_BASE + slot]

    def rewrite(self, f: ca.Function) -> ca.Function:
        """``f`` (last input ``k``, of which it reads only the base entries) with hoisting."""
        n_in = f.n_in()
        k_in = n_in - 1
        ins = [ca.SX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(k_in)]
        k_sym = ca.SX.sym("k", N_K)
        k = ca.vertsplit(k_sym)
        in_nz = [ca.vertsplit(x.nz[:]) if x.nnz() else [] for x in ins]
        work: dict[int, tuple[bool, object]] = {}  # slot -> (parameter-only?, id | SX)
        trig: dict[int, tuple[ca.SX, ca.SX]] = {}  # node of an angle -> (sin, cos)
        # (op, operand nodes) -> result; the values keep their operands alive, so the
        # node addresses in the keys stay unique
        cse: dict[tuple[int, ...], ca.SX] = {}
        outs: list[list[ca.SX]] = [[ca.SX(0)] * f.sparsity_out(i).nnz() for i in range(f.n_out())]

        def value(slot: int) -> ca.SX:
            konly, v = work[slot]
            return self._use(v, k) if konly else v  # type: ignore[arg-type,return-value]

        with kin.exact_arithmetic():
            for i in range(f.n_instructions()):
                op = f.instruction_id(i)
                o = f.instruction_output(i)
                a = f.instruction_input(i)
                if op == ca.OP_INPUT:
                    if a[0] == k_in:
                        if a[1] >= N_K_BASE:
                            raise ValueError(f"{f.name()} reads a hoisted entry of k")
                        cid = self._intern(("k", a[1]), "k", self._k0[a[1]])
                        self._k_index[cid] = a[1]
                        work[o[0]] = (True, cid)
                    else:
                        work[o[0]] = (False, in_nz[a[0]][a[1]])
                elif op == ca.OP_CONST:
                    c = f.instruction_constant(i)
                    cid = self._intern(("c", struct.pack("<d", c)), "c", ca.SX(c))
                    work[o[0]] = (True, cid)
                elif op == ca.OP_OUTPUT:
                    outs[o[0]][o[1]] = value(a[0])
                else:
                    deps = [work[s] for s in a]
                    if all(konly for konly, _ in deps):
                        work[o[0]] = (True, self._intern((op, *(d for _, d in deps)), "op"))
                        continue
                    xs = [value(s) for s in a]
                    # Common subexpressions: the kernels are built without CasADi's
                    # "cse" pass, which would undo x*x and sincos' rounding.
                    ckey = (op, *(x.element_hash() for x in xs))
                    val = cse.get(ckey)
                    if val is not None:
                        work[o[0]] = (False, val)
                        continue
                    if op in (ca.OP_SIN, ca.OP_COS):
                        key = xs[0].element_hash()
                        pair = trig.get(key)
                        if pair is None:
                            pair = trig[key] = kin.sincos(xs[0])
                        val = pair[0] if op == ca.OP_SIN else pair[1]
                    elif op == ca.OP_TANH:
                        val = kin.tanh_expm1(xs[0])
                    elif op == ca.OP_SQ:
                        val = xs[0] * xs[0]
                    elif len(xs) == 2:
                        val = ca.SX.binary(op, xs[0], xs[1])
                    else:
                        val = ca.SX.unary(op, xs[0])
                    cse[ckey] = val
                    work[o[0]] = (False, val)
        res = [ca.SX(f.sparsity_out(i), ca.vertcat(*col)) if col else ca.SX(f.sparsity_out(i))
               for i, col in enumerate(outs)]
        # No "cse" here: f is already free of common subexpressions, and CasADi's pass
        # would turn x*x back into sq(x) and simplify sincos' rounding away.
        return ca.Function(f.name(), [*ins, k_sym], res, f.name_in(), f.name_out())

    def derived(self, k0: ca.SX) -> list[ca.SX]:
        """The hoisted constants, in their order in ``k``, as expressions of ``k0``."""
        if not self._order:
            return []
        with kin.exact_arithmetic():
            fn = ca.Function("hoisted", [self.k0], [ca.vertcat(*(self._exprs[c]
                                                                 for c in self._order))])
            return ca.vertsplit(fn(k0))


def _derive(hoister: _Hoister | None) -> ca.Function:
    p = ca.SX.sym("p", N_P)
    extra = [ca.SX(0)] * (N_K_BASE - N_P)
    for j in range(1, N_JOINTS + 1):
        alpha, theta = p[joint_index(j, "alpha")], p[joint_index(j, "theta")]
        extra[derived_index(j, "ca") - N_P] = ca.cos(alpha)
        extra[derived_index(j, "sa") - N_P] = ca.sin(alpha)
        extra[derived_index(j, "ct") - N_P] = ca.cos(theta)
        extra[derived_index(j, "st") - N_P] = ca.sin(theta)
    k0 = ca.vertcat(p, *extra)
    hoisted = hoister.derived(k0) if hoister is not None else []
    pad = [ca.SX(0)] * (N_K - N_K_BASE - len(hoisted))
    k = ca.vertcat(k0, *hoisted, *pad)
    # No "cse": the hoisted expressions share their common parts already, and the pass
    # would re-simplify them (x*(1/y) -> x/y), changing a kernel's last bits.
    return ca.Function("acs_derive", [p], [k], ["p"], ["k"])


def derive_function(arm_type: str | None = None) -> ca.Function:
    """``acs_derive(p) -> k``: the kernel constants, computed once per parameter change.

    Parameters
    ----------
    arm_type : str, optional
        With an arm type, ``k`` includes the constants hoisted out of that type's
        kernels (the function :func:`functions` puts first). Without, only the base
        constants (cos, sin of alpha and theta) are filled in, zeros after them.
    """
    if arm_type is not None:
        return functions(arm_type)[0]
    return _derive(None)


def functions(arm_type: str) -> list[ca.Function]:
    """Every generated function of an arm type (names ``acs_*``, identical across types)."""
    _check_arm_type(arm_type)
    # Another thread's exact_arithmetic() must not switch simplification off while
    # this builds the kernels (their structural zeros would not fold).
    with kin.SIMPLIFICATION_LOCK:
        return _functions(arm_type)


def _functions(arm_type: str) -> list[ca.Function]:
    n = N_JOINTS
    q, qd = ca.SX.sym("q", n), ca.SX.sym("qd", n)
    qdd, tau = ca.SX.sym("qdd", n), ca.SX.sym("tau", n)
    k = ca.SX.sym("k", N_K)
    t = arm_type

    def fn(name: str, ins: list[tuple[str, ca.SX]], outs: list[tuple[str, ca.SX]]) -> ca.Function:
        fname = f"acs_{name}"
        return ca.Function(
            fname,
            [x for _, x in ins],
            [ca.densify(x) for _, x in outs],
            [s for s, _ in ins],
            [s for s, _ in outs],
            {} if fname in _FAST else FUNCTION_OPTIONS,  # _Hoister does the cse
        )

    kernels = [
        fn("fkine", [("q", q), ("k", k)], [("T", kin.fkine(t, q, k))]),
        # T_0 = base, T_1 … T_6, and the tool: the one DH chain for every figure
        fn("frames", [("q", q), ("k", k)],
           [*((f"T{i}", T) for i, T in enumerate(kin.frames(t, q, k))),
            ("T_tool", kin.fkine(t, q, k))]),
        fn("wrist", [("q", q), ("k", k)], [("pc", kin.wrist_centre(t, q, k))]),
        fn("jacob0", [("q", q), ("k", k)], [("J", kin.jacob0(t, q, k))]),
        fn("jacob0_dot", [("q", q), ("qd", qd), ("k", k)], [("Jd", kin.jacob0_dot(t, q, qd, k))]),
        fn("jacob_wrist", [("q", q), ("k", k)], [("Jw", diff.jacob_wrist(t, q, k))]),
        fn("singular", [("q", q), ("k", k)],
           [("det_J11", diff.singular_dets(t, q, k)[0]),
            ("det_J22", diff.singular_dets(t, q, k)[1])]),
        fn("rne", [("q", q), ("qd", qd), ("qdd", qdd), ("k", k)],
           [("tau", dyn.rne(t, q, qd, qdd, k))]),
        # Inverse dynamics with the simulation's regularised friction: what a model-based
        # controller uses, so that it compensates the friction the FMU applies.
        fn("rne_sim", [("q", q), ("qd", qd), ("qdd", qdd), ("k", k)],
           [("tau", dyn.rne_rigid(t, q, qd, qdd, k) + dyn.motor_inertia(k) * qdd
             - dyn.friction_sim(qd, k))]),
        fn("inertia", [("q", q), ("k", k)], [("M", dyn.inertia(t, q, k))]),
        fn("coriolis", [("q", q), ("qd", qd), ("k", k)], [("C", dyn.coriolis(t, q, qd, k))]),
        fn("gravload", [("q", q), ("k", k)], [("g", dyn.gravload(t, q, k))]),
        fn("friction", [("qd", qd), ("k", k)], [("tau_f", dyn.friction(qd, k))]),
        fn("accel", [("q", q), ("qd", qd), ("tau", tau), ("k", k)],
           [("qdd", dyn.accel(t, q, qd, tau, k))]),
        fn("accel_sim", [("q", q), ("qd", qd), ("tau", tau), ("k", k)],
           [("qdd", dyn.accel_sim(t, q, qd, tau, k))]),
    ]
    try:
        inverse = importlib.import_module("armcosim.models.symbolic.inverse")
    except ModuleNotFoundError as err:
        if err.name != "armcosim.models.symbolic.inverse":
            raise
    else:
        kernels.extend(inverse.functions(arm_type))
    hoister = _Hoister()
    out = [hoister.rewrite(f) if f.name() in _FAST else f for f in kernels]
    at = next(i for i, f in enumerate(out) if f.name() == "acs_accel_sim")
    out.insert(at + 1, _rk4_function(t, out[at]))
    return [_derive(hoister), *out]


def _rk4_function(arm_type: str, accel_sim: ca.Function) -> ca.Function:
    """``acs_rk4``: four calls of the generated ``acs_accel_sim`` (MX), not four copies.

    The stages share nothing but parameter-only values, which live in ``k``; calling
    one compiled accel_sim keeps the generated C (and its compile time) a quarter
    of an inlined RK4 step.
    """
    n = N_JOINTS
    q, qd, tau = ca.MX.sym("q", n), ca.MX.sym("qd", n), ca.MX.sym("tau", n)
    h, k = ca.MX.sym("h"), ca.MX.sym("k", N_K)
    q_next, qd_next = rk4_step(arm_type, q, qd, tau, h, k,
                               accel=lambda x, v: accel_sim(x, v, tau, k))
    return ca.Function("acs_rk4", [q, qd, tau, h, k], [q_next, qd_next],
                       ["q", "qd", "tau", "h", "k"], ["q_next", "qd_next"])
