"""Forward kinematics, geometric Jacobian and its time derivative, as CasADi SX.

Every DH value enters through the kernel-constant vector ``k`` (see
:mod:`armcosim.models.params`), so one generated function serves every robot of
an arm type. Convention: standard DH, ``A_i = Rz(theta)·Tz(d)·Tx(a)·Rx(alpha)``;
revolute ``theta = q + offset``, prismatic ``d = q + offset``;
``T = base · A_1 ⋯ A_6 · tool``.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import casadi as ca

from ..params import derived_index, global_index, joint_index
from ..robot import N_JOINTS


@dataclass(frozen=True)
class Link:
    """Symbolic pieces of ``A_i`` for one joint: rotation R (frame i-1 ← i), origin, p*.

    ``pstar`` is the origin of frame i relative to frame i-1, expressed in frame i:
    ``[a, d·sin(alpha), d·cos(alpha)]``; ``zloc`` is the joint axis z_{i-1}
    expressed in frame i, ``[0, sin(alpha), cos(alpha)]``.
    """

    R: ca.SX
    p: ca.SX
    pstar: ca.SX
    zloc: ca.SX
    revolute: bool


# CasADi's simplification switch is one process-wide flag: whoever turns it off, and
# whoever builds expressions that must be simplified as usual while another thread
# may turn it off (functions.functions, which codegen.build_all runs in threads),
# holds this lock.
SIMPLIFICATION_LOCK = threading.RLock()


@contextmanager
def exact_arithmetic() -> Iterator[None]:
    """Build SX nodes exactly as written: no on-the-fly simplification.

    CasADi rewrites ``x*x`` as ``sq(x)``, ``x*(1/y)`` as ``x/y`` and ``(x+c)-c`` as
    ``x`` when it builds a node; inside this context it does not. The switch is
    global, so the context holds :data:`SIMPLIFICATION_LOCK`.
    """
    with SIMPLIFICATION_LOCK:
        old = ca.GlobalOptions.getSimplificationOnTheFly()
        ca.GlobalOptions.setSimplificationOnTheFly(False)
        try:
            yield
        finally:
            ca.GlobalOptions.setSimplificationOnTheFly(old)


# sincos: sin and cos of a joint angle by arithmetic alone.
_ROUND = 6755399441055744.0  # 1.5·2^52: (x + R) + (-R) is x rounded to an integer
_INV_2PI = 0.15915494309189535
# 2π in two parts of 33 significant bits: n·part is exact for |n| < 2^20, and the
# neglected remainder (8.1e-21) costs n·8.1e-21, below 1e-16 for |angle| < 7·10^4 rad.
_TWO_PI = (6.2831853069365025, 2.4308402025215864e-10)
# Minimax kernels of sin and cos on [-π/4, π/4] (fdlibm, FreeBSD msun k_sin.c, k_cos.c).
_SIN = (-1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04,
        2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10)
_COS = (4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05,
        -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11)


def sincos(x: ca.SX) -> tuple[ca.SX, ca.SX]:
    """(sin x, cos x) by arithmetic only: reduce x to r in [-π, π], evaluate the
    kernels at r/4, double the angle twice.

    A library sin/cos is a call in the middle of a generated kernel (every live value
    spills around it) and differs between C libraries; this is 45 inlined arithmetic
    operations with no branch, the same on every IEEE-754 platform (absolute error
    below 1e-15 for |x| < 7·10^4). Build it inside :func:`exact_arithmetic` and keep
    CasADi's "cse" pass away from it, which would simplify the rounding
    ``(y + R) + (-R)`` away. Its derivative is wrong (the rounded turn count
    differentiates as if it moved with x): it is for generated kernels, never for
    symbolic differentiation.
    """
    n = (x * _INV_2PI + _ROUND) + (-_ROUND)
    r = (x - n * _TWO_PI[0]) - n * _TWO_PI[1]  # in [-π, π]
    t = r * 0.25
    z = t * t
    ps, pc = z * _SIN[5], z * _COS[5]  # Horner: fewer operations than Estrin's scheme
    ps, pc = _SIN[4] + ps, _COS[4] + pc
    for i in range(3, -1, -1):
        ps = _SIN[i] + z * ps
        pc = _COS[i] + z * pc
    s = t + (t * z) * ps
    c = (1 - 0.5 * z) + (z * z) * pc
    for _ in range(2):
        s, c = 2 * s * c, (c - s) * (c + s)
    return s, c


def tanh_expm1(x: ca.SX) -> ca.SX:
    """tanh x as ``-E/(E + 2)`` with ``E = expm1(-2|x|)``, with the sign of x.

    The generated kernels use this for the friction's ``tanh``: glibc's tanh is itself
    expm1 plus a division and branches, and one library call instead of two halves the
    cost of the six per dynamics evaluation. ``fabs`` and ``copysign`` compile to
    bit operations. E lies in (-1, 0], so neither the sum nor the quotient cancels:
    the result is within 3 ulp of glibc's tanh, 0.3 ulp on average and equal in three
    cases out of four (``tests/models/test_codegen.py``); ±0, ±inf and NaN come out
    as tanh's. Build it inside :func:`exact_arithmetic`; for generated kernels only
    (the symbolic model keeps ``ca.tanh``, so its derivatives stay CasADi's).
    """
    e = ca.expm1(-2.0 * ca.fabs(x))
    return ca.copysign(-e / (e + 2.0), x)


def kp(k: ca.SX, joint: int, name: str) -> ca.SX:
    """A per-joint entry of ``k`` (joint counts from 1)."""
    return k[joint_index(joint, name)]


def kd(k: ca.SX, joint: int, which: str) -> ca.SX:
    """A derived entry of ``k``: ``ca``, ``sa`` (alpha) or ``ct``, ``st`` (constant theta)."""
    return k[derived_index(joint, which)]


def _rows3x4(k: ca.SX, prefix: str) -> ca.SX:
    T = ca.SX.eye(4)
    for r in range(3):
        for c in range(4):
            T[r, c] = k[global_index(f"{prefix}_{r}{c}")]
    return T


def base_transform(k: ca.SX) -> ca.SX:
    """Base transform world ← frame 0, (4, 4)."""
    return _rows3x4(k, "base")


def tool_transform(k: ca.SX) -> ca.SX:
    """Tool transform frame 6 ← tool, (4, 4)."""
    return _rows3x4(k, "tool")


def link(arm_type: str, joint: int, qj: ca.SX, k: ca.SX) -> Link:
    """The DH pieces of joint ``joint`` (1..6) at joint value ``qj``."""
    jtype = arm_type[joint - 1] if joint <= 3 else "R"
    a, off = kp(k, joint, "a"), kp(k, joint, "offset")
    c_a, s_a = kd(k, joint, "ca"), kd(k, joint, "sa")
    if jtype == "R":
        theta = qj + off
        ct, st = ca.cos(theta), ca.sin(theta)
        d = kp(k, joint, "d")
    else:
        ct, st = kd(k, joint, "ct"), kd(k, joint, "st")
        d = qj + off
    R = ca.vertcat(
        ca.horzcat(ct, -st * c_a, st * s_a),
        ca.horzcat(st, ct * c_a, -ct * s_a),
        ca.horzcat(0, s_a, c_a),
    )
    p = ca.vertcat(a * ct, a * st, d)
    pstar = ca.vertcat(a, d * s_a, d * c_a)
    zloc = ca.vertcat(0, s_a, c_a)
    return Link(R=R, p=p, pstar=pstar, zloc=zloc, revolute=jtype == "R")


def links(arm_type: str, q: ca.SX, k: ca.SX) -> list[Link]:
    """The six links at joint vector ``q``."""
    return [link(arm_type, j, q[j - 1], k) for j in range(1, N_JOINTS + 1)]


def homogeneous(R: ca.SX, p: ca.SX) -> ca.SX:
    """The 4×4 transform of rotation R (3×3) and translation p (3)."""
    return ca.vertcat(ca.horzcat(R, p), ca.horzcat(ca.SX.zeros(1, 3), ca.SX.ones(1, 1)))


def frames(arm_type: str, q: ca.SX, k: ca.SX) -> list[ca.SX]:
    """World transforms ``[T_0 = base, T_1, …, T_6]`` of the DH frames, each (4, 4)."""
    out = [base_transform(k)]
    for lk in links(arm_type, q, k):
        out.append(out[-1] @ homogeneous(lk.R, lk.p))
    return out


def fkine(arm_type: str, q: ca.SX, k: ca.SX) -> ca.SX:
    """Tool pose in the world frame, (4, 4)."""
    return frames(arm_type, q, k)[-1] @ tool_transform(k)


def wrist_centre(arm_type: str, q: ca.SX, k: ca.SX) -> ca.SX:
    """Wrist centre (origin of DH frame 4, where axes 4, 5, 6 meet), world frame, (3,)."""
    return frames(arm_type, q, k)[4][:3, 3]


def jacob0(arm_type: str, q: ca.SX, k: ca.SX) -> ca.SX:
    """Geometric Jacobian at the tool point, world frame, rows (v, ω), (6, 6). Eqs. 12–14."""
    T = frames(arm_type, q, k)
    pe = (T[-1] @ tool_transform(k))[:3, 3]
    cols = []
    for j in range(1, N_JOINTS + 1):
        z, o = T[j - 1][:3, 2], T[j - 1][:3, 3]
        revolute = (arm_type[j - 1] if j <= 3 else "R") == "R"
        if revolute:
            cols.append(ca.vertcat(ca.cross(z, pe - o), z))
        else:
            cols.append(ca.vertcat(z, ca.SX.zeros(3, 1)))
    return ca.horzcat(*cols)


def jacob0_dot(arm_type: str, q: ca.SX, qd: ca.SX, k: ca.SX) -> ca.SX:
    """dJ0/dt along the joint velocity qd, (6, 6), by forward-mode differentiation."""
    J = jacob0(arm_type, q, k)
    return ca.reshape(ca.jtimes(ca.vec(J), q, qd), 6, 6)
