r"""Closed-form inverse kinematics of the 8 arm types: the symbolic half.

Every function here is a CasADi ``Function`` of the kernel constants ``k`` (DH
parameters are run-time inputs, never baked in). The hand-written C kernel
``models/csrc/ik.c`` calls them, solves the one univariate equation of each case
for its real roots and does all branching; this docstring is the derivation both
halves follow.

Notation (standard DH, ``A_i = Rz(θ_i)·Tz(d_i)·Tx(a_i)·Rx(α_i)``): revolute joints
have ``θ_i = q_i + offset_i`` and constant ``d_i``; prismatic ones ``d_i = q_i +
offset_i`` and constant ``θ_i``. ``t_i = (a_i, 0, d_i)``, ``e3 = (0, 0, 1)``,
``c``/``s`` are cosines and sines, ``ca_i, sa_i`` those of ``α_i``.

1. Decoupling (paper §2.2, eqs. 10–11)
---------------------------------------
The world pose ``T`` (world ← tool) gives ``T06 = base⁻¹·T·tool⁻¹``. The last link
``A6 = Rz(θ6)·M6`` with the constant flange ``M6 = Tz(d6)·Tx(a6)·Rx(α6)``, and the
spherical wrist (``a4 = a5 = d5 = 0``) keeps frames 4 and 5 at the wrist centre,
so ``W = T06·M6⁻¹ = T05·Rz(θ6)`` has

    pc = p06 − R06·Rx(α6)ᵀ·(a6, 0, d6)      (wrist centre, frame 0)
    Rw = R06·Rx(α6)ᵀ = R03·Rz(θ4)Rx(α4)Rz(θ5)Rx(α5)Rz(θ6).

``pc`` depends on the arm joints only::

    pc = Rz(θ1)[Rx(α1)·v2 + t1],  v2 = Rz(θ2)·w,  w = Rx(α2)·v3 + t2,
    v3 = Rz(θ3)·u3,               u3 = (a3, −sa3·d4, d3 + ca3·d4).

2. Arm joints from ``pc``
-------------------------
The invariants of a revolute joint about its own z axis remove it: for joint 1,
with ``ρ² = px² + py²`` and ``pz' = pz − d1``,

    (I1)  pz' = sa1·v2y + ca1·v2z                 (height along z0)
    (I2)  2·a1·v2x = ρ² + pz'² − a1² − |v2|²       (distance from the z0 axis)

and for joint 2: ``v2z = wz``, ``v2x² + v2y² = wx² + wy²``. ``|w|²`` and ``wz``
are linear in ``(cθ3, sθ3)`` (``|v3| = |u3|`` is constant), ``wx² + wy² = |w|² −
wz²`` is quadratic. A prismatic joint 1 instead gives the line ``v2 = h − d1·n``
(``h = Rx(α1)ᵀ(Rz(θ1)ᵀpc − (a1, 0, 0))``, ``n = (0, sa1, ca1)``); a prismatic
joint 2 ``v2 = m + d2·e3`` (``m = Rz(θ2)(Rx(α2)·v3 + (a2, 0, 0))``); a prismatic
joint 3 ``v3 = Rz(θ3)·u3`` with ``u3`` affine in ``d3``.

Trigonometric equations in θ3 are written ``F = A0 + A1·cθ + B1·sθ + A2·c2θ +
B2·s2θ``; with ``u = tan(φ/2)``, ``θ = β + φ``, ``(1 + u²)²·F`` is a quartic whose
leading coefficient is ``F(β + π)``. The C kernel picks β among eight samples so
that this is the largest ``|F|``, so no root lies near ``u = ∞`` (θ = π is never
special) and nothing is divided by a small leading coefficient. Degree-1
equations (``A2 = B2 = 0``) are solved in closed form without the half angle.

Per type and case (the case is chosen at run time from the geometry, with a
relative tolerance; a robot *near* a special geometry takes the special case and
the C kernel's Newton step on ``pc`` removes the small modelling error, which is
far better conditioned than the generic quartic's nearly double roots):

=====  ==================  ============================================  ======  =====
type   case                stage-1 equation (unknown)                    degree  arm
=====  ==================  ============================================  ======  =====
RRR    generic             sa1²K² + 4a1²L² = 4a1²sa1²(wx²+wy²)  (θ3)     quartic   4
RRR    a1 = 0              K = 0 (θ3); v2x = ±√(wx²+wy² − v2y²)          linear    4
RRR    sa1 = 0             L = 0 (θ3); v2y = ±√(wx²+wy² − v2x²)          linear    4
RRR    a1 = sa1 = 0        axes 1, 2 coincide: degenerate                  —       —
PRR    generic             ca1²(|h|²−|w|²) − 2ca1(hz−wz)(h·n)            quartic   4
                           + (hz−wz)² = 0 (θ3); d1 = (hz − wz)/ca1
PRR    ca1 = 0             hz = wz (θ3); d1 = h·n ± √((h·n)² − |h|²+|w|²) linear   4
RPR    generic             ca1²(ρ²+pz'²−a1²−2a1mx−mx²−my²)               quartic   4
                           = (pz' − sa1·my)² (θ3); d2 from (I1)
RPR    ca1 = 0             pz' = sa1·my (θ3); mz + d2 = ±√(…)            linear    4
PPR    sa1 ≠ 0             hx = mx (θ3); d1, d2 linear                   linear    2
RRP    generic             as RRR with w affine in d3 (d3)               quartic   4
RRP    a1 = 0              K = 0 (d3)                                    quadr.    4
RRP    sa1 = 0             L = 0 (d3)                                    linear    2
PRP    (ca1, ca2) ≠ 0      line ca1·d1 + ca2·d3 = hz − w0z meets         quadr.    2
                           |h − d1·n|² = |w(d3)|² (line parameter t)
RPP    (ca1, ∂gz/∂d3) ≠ 0  line gz = pz meets gx² + gy² = ρ² (t)         quadr.    2
PPP    det ≠ 0             pc affine in (d1, d2, d3): Cramer             linear    1
=====  ==================  ============================================  ======  =====

("linear"/"quartic" for a trigonometric equation: degree 1 or 2 in (cθ3, sθ3), i.e.
at most 2 or 4 roots; ``|e| <= 1e-6`` selects a special case, relative to the
length scale for a1) with ``K = ρ² + pz'² − a1² − |w|²`` (= 2a1·v2x) and ``L = pz' − ca1·wz`` (=
sa1·v2y). Back-substitution: each root gives the remaining two arm joints in
closed form, one value or the two signs of one square root (column "arm" is the
maximum number of arm solutions). Revolute angles come from ``atan2`` of the dot
and cross products of the vectors before and after the rotation; the generated
functions return those cos/sin pairs and the C kernel takes the atan2 (its own,
accurate to an ulp and several times cheaper than libm's). Every arm
candidate is re-evaluated through the forward chain above, and its residual
``|pc(q) − pc|`` decides whether it is kept.

Numerical safeguards (why each is there):

* In a generic case just above the special-geometry tolerance (e.g. sa1 = 3e-6)
  the quartic's roots come in close pairs, one per sign of the dropped square
  root, and ``v2y = L/sa1`` (or ``d1 = (hz − wz)/ca1``, ``Z = …/ca1``) amplifies the
  root's error by 1/sa1. There the ill-conditioned component is taken from the
  magnitude constraint (``v2x² + v2y² = wx² + wy²``, the quadratic in d1, ``Z² =
  …``) with the sign or root chosen by the division, which stays reliable.
* Two-branch square roots clamp a relative discriminant within ``clamp`` to 0, so
  an exact tangency (stretched elbow, a double root) gives one accurate root.
* The C kernel takes complex roots with a tiny imaginary part as real candidates,
  keeps close real roots apart (a genuine close pair differs in the other joints),
  and deduplicates arm candidates in joint space; the residual check, after at
  most two Newton steps on ``pc(q1..q3) = pc`` with ``acs_ik_arm``, rejects
  spurious candidates. The wrist extraction is exact given q1..q3, so the pose
  error of a solution is its wrist-centre residual.
* Prismatic values beyond 1e4 length scales (nearly parallel prismatic axes) are
  rejected: they are not solutions of a physical arm and carry no digits.

3. Wrist joints (paper step 3)
------------------------------
``R36 = R03ᵀ·Rw = Rz(θ4)·[Rx(α4)Rz(θ5)Rx(−α4)]·Rz(θ6) = Rz(θ4)·Ry(−σθ5)·Rz(θ6)``
with ``σ = sign(sa4)``: for ``α4 = σπ/2`` the middle factor is a rotation about
``Rx(α4)·e3 = (0, −σ, 0)``. This is a z-y-z Euler decomposition ``Rz(a)Ry(b)Rz(c)``
valid for both sign patterns (+90°, −90°) and (−90°, +90°)::

    b = atan2(±√(r13² + r23²), r33),  a = atan2(±r23, ±r13),
    c from M = Ry(b)ᵀRz(a)ᵀR36 = Rz(c):  c = atan2(M10 − M01, M00 + M11)

(``c`` from ``M`` keeps ``a + c`` exact when ``a`` is ill-determined near ``b =
0``). The second branch is ``(a + π, −b, c + π)``. When ``|sin b|`` is below the
C kernel's tolerance the wrist is singular: only ``θ4 ± θ6`` is determined, and
one representative is returned (``q4 = 0`` clamped into its limits, ``θ5`` and
``θ6`` fitted to it), flagged.

Maximum number of solutions (arm × 2 wrist branches): RRR, PRR, RPR, RRP: 8;
PPR, PRP, RPP: 4; PPP: 2.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca

from ..params import N_K, derived_index, global_index, joint_index

ARM_TYPES = ("RRR", "PRR", "RPR", "PPR", "RRP", "PRP", "RPP", "PPP")

# Stage-1 equation kinds, as the C kernel reads them from acs_ik_info.
KIND_TRIG = 0  # trigonometric polynomial of degree <= 2 in theta3
KIND_POLY = 1  # polynomial of degree <= 4 in a scaled length

# Case table sentinel: this combination of special geometry is degenerate.
DEGENERATE = -1
N_CASES = 3
INFO_SIZE = 8

SX = ca.SX
Vec = list[SX]


def _rotz(c: SX, s: SX, v: Vec) -> Vec:
    return [c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]]


def _rotz_t(c: SX, s: SX, v: Vec) -> Vec:
    return [c * v[0] + s * v[1], -s * v[0] + c * v[1], v[2]]


def _rotx(c: SX, s: SX, v: Vec) -> Vec:
    return [v[0], c * v[1] - s * v[2], s * v[1] + c * v[2]]


def _rotx_t(c: SX, s: SX, v: Vec) -> Vec:
    return [v[0], c * v[1] + s * v[2], -s * v[1] + c * v[2]]


def _add(u: Vec, v: Vec) -> Vec:
    return [u[0] + v[0], u[1] + v[1], u[2] + v[2]]


def _sub(u: Vec, v: Vec) -> Vec:
    return [u[0] - v[0], u[1] - v[1], u[2] - v[2]]


def _scale(a: SX, v: Vec) -> Vec:
    return [a * v[0], a * v[1], a * v[2]]


def _dot(u: Vec, v: Vec) -> SX:
    return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]


def _col(v: Vec) -> SX:
    return ca.vertcat(*v)


def _angle_between(a: Vec, b: Vec) -> tuple[SX, SX]:
    """cos, sin of the z rotation taking the xy part of ``a`` onto that of ``b``.

    When either is on the z axis the angle is arbitrary (a continuum of
    solutions); 0 is returned as the representative.
    """
    dot = a[0] * b[0] + a[1] * b[1]
    cross = a[0] * b[1] - a[1] * b[0]
    n = ca.sqrt(dot * dot + cross * cross)
    ok = n > 1e-300
    n_safe = ca.fmax(n, 1e-300)
    return ca.if_else(ok, dot / n_safe, 1.0), ca.if_else(ok, cross / n_safe, 0.0)


def _sqrt_branch(D: SX, norm: SX, clamp: SX) -> tuple[SX, SX]:
    """``√D`` with ``D`` set to 0 when ``|D|/norm <= clamp``; and ``D/norm``.

    Clamping makes an exact tangency (double root, e.g. a stretched elbow) give
    one accurate root instead of two roots √eps apart.
    """
    rel = D / ca.fmax(norm, 1e-300)
    return ca.sqrt(ca.fmax(ca.if_else(rel > clamp, D, 0.0), 0.0)), rel


def _nonzero(x: SX) -> SX:
    """``x`` kept away from 0, for divisors that the case selection keeps non-zero (the
    functions stay finite for any input, e.g. a case called outside its geometry)."""
    return ca.if_else(ca.fabs(x) > 1e-300, x, 1e-300)


@dataclass(frozen=True)
class _ArmSolution:
    """Symbolic arm solution: θ cos/sin and d of joints 1..3."""

    cs: tuple[tuple[SX, SX], tuple[SX, SX], tuple[SX, SX]]
    d: tuple[SX, SX, SX]


class _Robot:
    """Symbolic accessors into ``k`` for one arm type."""

    def __init__(self, arm_type: str) -> None:
        if arm_type not in ARM_TYPES:
            raise ValueError(f"arm type {arm_type!r} is not one of {', '.join(ARM_TYPES)}")
        self.arm_type = arm_type
        self.k = SX.sym("k", N_K)
        self.prismatic = (*(c == "P" for c in arm_type), False, False, False)

    def par(self, j: int, name: str) -> SX:
        return self.k[joint_index(j, name)]

    def glob(self, name: str) -> SX:
        return self.k[global_index(name)]

    def cal(self, j: int) -> SX:
        return self.k[derived_index(j, "ca")]

    def sal(self, j: int) -> SX:
        return self.k[derived_index(j, "sa")]

    def cth(self, j: int) -> SX:
        return self.k[derived_index(j, "ct")]

    def sth(self, j: int) -> SX:
        return self.k[derived_index(j, "st")]

    def a(self, j: int) -> SX:
        return self.par(j, "a")

    def d(self, j: int) -> SX:
        return self.par(j, "d")

    def length_scale(self) -> SX:
        """A length scale of the arm, m: sum of its constant and prismatic lengths."""
        total = SX(0.0)
        for j in (1, 2, 3):
            total += ca.fabs(self.a(j))
            if self.prismatic[j - 1]:
                lo, hi = self.par(j, "qlim_lo"), self.par(j, "qlim_hi")
                total += ca.fabs(self.par(j, "offset")) + ca.fmax(ca.fabs(lo), ca.fabs(hi))
            else:
                total += ca.fabs(self.d(j))
        total += ca.fabs(self.d(4))
        return ca.fmax(total, 1e-6)

    # -- forward chain of the wrist centre ---------------------------------------
    def u3(self, d3: SX) -> Vec:
        d4 = self.d(4)
        return [self.a(3), -self.sal(3) * d4, d3 + self.cal(3) * d4]

    def w_of(self, c3: SX, s3: SX, d2: SX, d3: SX) -> Vec:
        v3 = _rotz(c3, s3, self.u3(d3))
        return _add(_rotx(self.cal(2), self.sal(2), v3), [self.a(2), SX(0.0), d2])

    def g_of(self, v2: Vec, d1: SX) -> Vec:
        return _add(_rotx(self.cal(1), self.sal(1), v2), [self.a(1), SX(0.0), d1])

    def wrist_centre(self, sol: _ArmSolution) -> Vec:
        (c1, s1), (c2, s2), (c3, s3) = sol.cs
        w = self.w_of(c3, s3, sol.d[1], sol.d[2])
        return _rotz(c1, s1, self.g_of(_rotz(c2, s2, w), sol.d[0]))

    def const_cs(self, j: int) -> tuple[SX, SX]:
        return self.cth(j), self.sth(j)

    def q0_of(self, sol: _ArmSolution) -> Vec:
        """Joint values q1..q3 of an arm solution without the revolute angles.

        ``q_j = q0_j + atan2(sθj, cθj)`` for a revolute joint (the C kernel adds the
        angle with its own atan2, several times cheaper than libm's), ``q_j = q0_j`` for
        a prismatic one.
        """
        out = []
        for j in (1, 2, 3):
            value = sol.d[j - 1] if self.prismatic[j - 1] else SX(0.0)
            out.append(value - self.par(j, "offset"))
        return out

    # -- joint-1 quantities ---------------------------------------------------
    def joint1_invariants(self, pc: Vec) -> tuple[SX, SX]:
        """ρ² and pz' of a revolute joint 1."""
        return pc[0] ** 2 + pc[1] ** 2, pc[2] - self.d(1)

    def joint1_line(self, pc: Vec) -> tuple[Vec, Vec]:
        """``h`` and ``n`` of a prismatic joint 1: ``v2 = h − d1·n``."""
        g = _rotz_t(self.cth(1), self.sth(1), pc)
        h = _rotx_t(self.cal(1), self.sal(1), _sub(g, [self.a(1), SX(0.0), SX(0.0)]))
        return h, [SX(0.0), self.sal(1), self.cal(1)]

    def m_of(self, c3: SX, s3: SX, d3: SX) -> Vec:
        """``m`` of a prismatic joint 2: ``v2 = m + d2·e3``."""
        v3 = _rotz(c3, s3, self.u3(d3))
        inner = _add(_rotx(self.cal(2), self.sal(2), v3), [self.a(2), SX(0.0), SX(0.0)])
        return _rotz(self.cth(2), self.sth(2), inner)


# A case: (equation, back-substitution). ``equation(pc) -> (F, x, scale)`` with F
# an expression in the stage-1 symbols x; ``back(pc, x, clamp) -> two solutions
# and their branch discriminants``.
EqFn = Callable[[Vec], tuple[SX, SX]]
BackFn = Callable[[Vec, SX, SX, SX], tuple[list[_ArmSolution], list[SX]]]


@dataclass(frozen=True)
class _Case:
    equation: Callable[[Vec, SX, SX], SX]  # (pc, x0, x1) -> F; x = (c3, s3) or (x̂, -)
    scale_power: int  # F scales like S**scale_power, S = L + |pc|
    back: Callable[[Vec, SX, SX, SX], tuple[list[_ArmSolution], list[SX]]]


class _Types:
    """Cases of each arm type (section 2 of the module docstring)."""

    def __init__(self, r: _Robot) -> None:
        self.r = r
        self.L = r.length_scale()

    # -- RRR / RRP share the revolute-revolute shoulder --------------------------
    def _rr_w(self, x0: SX, x1: SX) -> Vec:
        r = self.r
        if r.prismatic[2]:
            c3, s3 = r.const_cs(3)
            return r.w_of(c3, s3, r.d(2), self.L * x0)
        return r.w_of(x0, x1, r.d(2), r.d(3))

    def _rr_wsq(self, w: Vec, x0: SX, x1: SX) -> SX:
        """|w|², written linear in (c3, s3) for a revolute joint 3."""
        r = self.r
        if r.prismatic[2]:
            return _dot(w, w)
        u3 = r.u3(r.d(3))
        v3 = _rotz(x0, x1, u3)
        return (_dot(u3, u3) + r.a(2) ** 2 + r.d(2) ** 2 + 2 * r.a(2) * v3[0]
                + 2 * r.d(2) * (r.sal(2) * v3[1] + r.cal(2) * v3[2]))

    def _rr_KL(self, pc: Vec, x0: SX, x1: SX) -> tuple[SX, SX, SX, Vec]:
        r = self.r
        rho2, pzp = r.joint1_invariants(pc)
        w = self._rr_w(x0, x1)
        wsq = self._rr_wsq(w, x0, x1)
        K = rho2 + pzp**2 - r.a(1) ** 2 - wsq
        L = pzp - r.cal(1) * w[2]
        Q = wsq - w[2] ** 2
        return K, L, Q, w

    def _rr_eq(self, which: int) -> Callable[[Vec, SX, SX], SX]:
        r = self.r

        def eq(pc: Vec, x0: SX, x1: SX) -> SX:
            K, L, Q, _ = self._rr_KL(pc, x0, x1)
            if which == 0:
                a1, sa1 = r.a(1), r.sal(1)
                return sa1**2 * K**2 + 4 * a1**2 * L**2 - 4 * a1**2 * sa1**2 * Q
            return K if which == 1 else L

        return eq

    def _rr_back(self, which: int) -> Callable[[Vec, SX, SX, SX], tuple[list[_ArmSolution],
                                                                          list[SX]]]:
        r = self.r

        def back(pc: Vec, x0: SX, x1: SX, clamp: SX) -> tuple[list[_ArmSolution], list[SX]]:
            rho2, pzp = r.joint1_invariants(pc)
            w = self._rr_w(x0, x1)
            wsq = _dot(w, w)
            K = rho2 + pzp**2 - r.a(1) ** 2 - wsq
            L = pzp - r.cal(1) * w[2]
            Q = w[0] ** 2 + w[1] ** 2
            a1, sa1 = r.a(1), r.sal(1)
            if which == 0:
                # Both K = 2a1·v2x and L = sa1·v2y hold; dividing by the smaller of
                # 2a1/S and sa1 amplifies the root's error, so that component comes
                # from v2x² + v2y² = Q instead, signed by the division.
                S = self.L + ca.norm_2(_col(pc))
                v2x_div, v2y_div = K / _nonzero(2 * a1), L / _nonzero(sa1)
                x_first = ca.fabs(2 * a1) / S >= ca.fabs(sa1)
                v2y_sq = ca.sqrt(ca.fmax(Q - v2x_div**2, 0.0))
                v2x_sq = ca.sqrt(ca.fmax(Q - v2y_div**2, 0.0))
                v2x = ca.if_else(x_first, v2x_div, ca.sign(v2x_div) * v2x_sq)
                v2y = ca.if_else(x_first, ca.sign(v2y_div) * v2y_sq, v2y_div)
                pairs = [(v2x, v2y)]
                discs = [SX(1.0), SX(-1.0)]
            elif which == 1:
                v2y = L / _nonzero(sa1)
                root, rel = _sqrt_branch(Q - v2y**2, Q + v2y**2, clamp)
                pairs = [(root, v2y), (-root, v2y)]
                discs = [rel, rel]
            else:
                v2x = K / _nonzero(2 * a1)
                root, rel = _sqrt_branch(Q - v2x**2, Q + v2x**2, clamp)
                pairs = [(v2x, root), (v2x, -root)]
                discs = [rel, rel]
            sols = []
            for v2x, v2y in pairs:
                c2, s2 = _angle_between(w, [v2x, v2y, w[2]])
                g = r.g_of(_rotz(c2, s2, w), r.d(1))
                c1, s1 = _angle_between(g, pc)
                if r.prismatic[2]:
                    cs3 = r.const_cs(3)
                    d = (r.d(1), r.d(2), self.L * x0)
                else:
                    cs3 = (x0, x1)
                    d = (r.d(1), r.d(2), r.d(3))
                sols.append(_ArmSolution(((c1, s1), (c2, s2), cs3), d))
            return _pad(sols), discs

        return back

    def rrx(self) -> list[_Case]:
        power = 4
        return [_Case(self._rr_eq(0), power, self._rr_back(0)),
                _Case(self._rr_eq(1), 2, self._rr_back(1)),
                _Case(self._rr_eq(2), 1, self._rr_back(2))]

    # -- PRR -----------------------------------------------------------------------
    def prr(self) -> list[_Case]:
        r = self.r

        def parts(pc: Vec, c3: SX, s3: SX) -> tuple[Vec, Vec, Vec, SX]:
            h, n = r.joint1_line(pc)
            w = r.w_of(c3, s3, r.d(2), r.d(3))
            u3 = r.u3(r.d(3))
            v3 = _rotz(c3, s3, u3)
            wsq_lin = (_dot(u3, u3) + r.a(2) ** 2 + r.d(2) ** 2 + 2 * r.a(2) * v3[0]
                       + 2 * r.d(2) * (r.sal(2) * v3[1] + r.cal(2) * v3[2]))
            return h, n, w, wsq_lin

        def eq0(pc: Vec, c3: SX, s3: SX) -> SX:
            h, n, w, wsq = parts(pc, c3, s3)
            ca1, e = r.cal(1), h[2] - w[2]
            return ca1**2 * (_dot(h, h) - wsq) - 2 * ca1 * e * _dot(h, n) + e**2

        def eq1(pc: Vec, c3: SX, s3: SX) -> SX:
            h, _, w, _ = parts(pc, c3, s3)
            return h[2] - w[2]

        def make_back(which: int) -> BackFn:
            def back(pc: Vec, c3: SX, s3: SX, clamp: SX) -> tuple[list[_ArmSolution], list[SX]]:
                h, n, w, _ = parts(pc, c3, s3)
                if which == 0:
                    # for a small ca1 the division is ill-conditioned: take the root
                    # of |h − d1·n|² = |w|² nearest to it instead
                    hn, hh, ww = _dot(h, n), _dot(h, h), _dot(w, w)
                    est = (h[2] - w[2]) / _nonzero(r.cal(1))
                    root = ca.sqrt(ca.fmax(hn**2 - hh + ww, 0.0))
                    near = ca.if_else(ca.fabs(est - hn - root) <= ca.fabs(est - hn + root),
                                      hn + root, hn - root)
                    d1s = [ca.if_else(ca.fabs(r.cal(1)) >= 0.5, est, near)]
                    discs = [SX(1.0), SX(-1.0)]
                else:
                    hn, hh, ww = _dot(h, n), _dot(h, h), _dot(w, w)
                    root, rel = _sqrt_branch(hn**2 - hh + ww, hn**2 + hh + ww, clamp)
                    d1s = [hn + root, hn - root]
                    discs = [rel, rel]
                sols = []
                for d1 in d1s:
                    v2 = _sub(h, _scale(d1, n))
                    c2, s2 = _angle_between(w, v2)
                    sols.append(_ArmSolution((r.const_cs(1), (c2, s2), (c3, s3)),
                                             (d1, r.d(2), r.d(3))))
                return _pad(sols), discs
            return back

        return [_Case(eq0, 2, make_back(0)), _Case(eq1, 1, make_back(1))]

    # -- RPR -----------------------------------------------------------------------
    def rpr(self) -> list[_Case]:
        r = self.r

        def parts(pc: Vec, c3: SX, s3: SX) -> tuple[SX, SX, Vec, SX]:
            rho2, pzp = r.joint1_invariants(pc)
            m = r.m_of(c3, s3, r.d(3))
            rest = rho2 + pzp**2 - r.a(1) ** 2 - 2 * r.a(1) * m[0] - m[0] ** 2 - m[1] ** 2
            return rho2, pzp, m, rest

        def eq0(pc: Vec, c3: SX, s3: SX) -> SX:
            _, pzp, m, rest = parts(pc, c3, s3)
            return r.cal(1) ** 2 * rest - (pzp - r.sal(1) * m[1]) ** 2

        def eq1(pc: Vec, c3: SX, s3: SX) -> SX:
            _, pzp, m, _ = parts(pc, c3, s3)
            return pzp - r.sal(1) * m[1]

        def make_back(which: int) -> BackFn:
            def back(pc: Vec, c3: SX, s3: SX, clamp: SX) -> tuple[list[_ArmSolution], list[SX]]:
                rho2, pzp, m, rest = parts(pc, c3, s3)
                if which == 0:
                    # as for PRR: a small ca1 makes the division ill-conditioned
                    est = (pzp - r.sal(1) * m[1]) / _nonzero(r.cal(1))
                    root = ca.sqrt(ca.fmax(rest, 0.0))
                    Zs = [ca.if_else(ca.fabs(r.cal(1)) >= 0.5, est, ca.sign(est) * root)]
                    discs = [SX(1.0), SX(-1.0)]
                else:
                    norm = (rho2 + pzp**2 + r.a(1) ** 2 + ca.fabs(2 * r.a(1) * m[0])
                            + m[0] ** 2 + m[1] ** 2)
                    root, rel = _sqrt_branch(rest, norm, clamp)
                    Zs = [root, -root]
                    discs = [rel, rel]
                sols = []
                for Z in Zs:
                    g = r.g_of([m[0], m[1], Z], r.d(1))
                    c1, s1 = _angle_between(g, pc)
                    sols.append(_ArmSolution(((c1, s1), r.const_cs(2), (c3, s3)),
                                             (r.d(1), Z - m[2], r.d(3))))
                return _pad(sols), discs
            return back

        return [_Case(eq0, 2, make_back(0)), _Case(eq1, 1, make_back(1))]

    # -- PPR -----------------------------------------------------------------------
    def ppr(self) -> list[_Case]:
        r = self.r

        def eq0(pc: Vec, c3: SX, s3: SX) -> SX:
            h, _ = r.joint1_line(pc)
            return h[0] - r.m_of(c3, s3, r.d(3))[0]

        def back(pc: Vec, c3: SX, s3: SX, clamp: SX) -> tuple[list[_ArmSolution], list[SX]]:
            h, _ = r.joint1_line(pc)
            m = r.m_of(c3, s3, r.d(3))
            d1 = (h[1] - m[1]) / _nonzero(r.sal(1))
            d2 = h[2] - d1 * r.cal(1) - m[2]
            sol = _ArmSolution((r.const_cs(1), r.const_cs(2), (c3, s3)), (d1, d2, r.d(3)))
            return _pad([sol]), [SX(1.0), SX(-1.0)]

        return [_Case(eq0, 1, back)]

    # -- PRP -----------------------------------------------------------------------
    def _prp_line(self, pc: Vec, t_hat: SX) -> tuple[SX, SX, Vec, Vec]:
        r = self.r
        h, n = r.joint1_line(pc)
        c3, s3 = r.const_cs(3)
        w0 = r.w_of(c3, s3, r.d(2), SX(0.0))
        ca1, ca2 = r.cal(1), r.cal(2)
        nrm2 = ca.fmax(ca1**2 + ca2**2, 1e-300)
        nrm = ca.sqrt(nrm2)
        e = h[2] - w0[2]
        t = self.L * t_hat
        d1 = ca1 * e / nrm2 + t * ca2 / nrm
        d3 = ca2 * e / nrm2 - t * ca1 / nrm
        return d1, d3, h, n

    def prp(self) -> list[_Case]:
        r = self.r

        def eq0(pc: Vec, t_hat: SX, _unused: SX) -> SX:
            d1, d3, h, n = self._prp_line(pc, t_hat)
            c3, s3 = r.const_cs(3)
            w = r.w_of(c3, s3, r.d(2), d3)
            v2 = _sub(h, _scale(d1, n))
            return _dot(v2, v2) - _dot(w, w)

        def back(pc: Vec, t_hat: SX, _unused: SX, clamp: SX) -> tuple[list[_ArmSolution],
                                                                        list[SX]]:
            d1, d3, h, n = self._prp_line(pc, t_hat)
            c3, s3 = r.const_cs(3)
            w = r.w_of(c3, s3, r.d(2), d3)
            c2, s2 = _angle_between(w, _sub(h, _scale(d1, n)))
            sol = _ArmSolution((r.const_cs(1), (c2, s2), (c3, s3)), (d1, r.d(2), d3))
            return _pad([sol]), [SX(1.0), SX(-1.0)]

        return [_Case(eq0, 2, back)]

    # -- RPP -----------------------------------------------------------------------
    def _rpp_g(self, d2: SX, d3: SX) -> Vec:
        r = self.r
        c3, s3 = r.const_cs(3)
        m = r.m_of(c3, s3, d3)
        return r.g_of([m[0], m[1], m[2] + d2], r.d(1))

    def rpp_normal(self) -> tuple[SX, SX]:
        """∂gz/∂d2, ∂gz/∂d3 (constants: gz is affine in the prismatic lengths)."""
        d2, d3 = SX.sym("d2"), SX.sym("d3")
        gz = self._rpp_g(d2, d3)[2]
        z1z = ca.substitute(ca.jacobian(gz, d2), ca.vertcat(d2, d3), ca.DM.zeros(2))
        z2z = ca.substitute(ca.jacobian(gz, d3), ca.vertcat(d2, d3), ca.DM.zeros(2))
        return z1z, z2z

    def _rpp_line(self, pc: Vec, t_hat: SX) -> tuple[SX, SX]:
        z1z, z2z = self.rpp_normal()
        nrm2 = ca.fmax(z1z**2 + z2z**2, 1e-300)
        nrm = ca.sqrt(nrm2)
        e = pc[2] - self._rpp_g(SX(0.0), SX(0.0))[2]
        t = self.L * t_hat
        return z1z * e / nrm2 + t * z2z / nrm, z2z * e / nrm2 - t * z1z / nrm

    def rpp(self) -> list[_Case]:
        r = self.r

        def eq0(pc: Vec, t_hat: SX, _unused: SX) -> SX:
            d2, d3 = self._rpp_line(pc, t_hat)
            g = self._rpp_g(d2, d3)
            return g[0] ** 2 + g[1] ** 2 - pc[0] ** 2 - pc[1] ** 2

        def back(pc: Vec, t_hat: SX, _unused: SX, clamp: SX) -> tuple[list[_ArmSolution],
                                                                        list[SX]]:
            d2, d3 = self._rpp_line(pc, t_hat)
            c1, s1 = _angle_between(self._rpp_g(d2, d3), pc)
            sol = _ArmSolution(((c1, s1), r.const_cs(2), r.const_cs(3)), (r.d(1), d2, d3))
            return _pad([sol]), [SX(1.0), SX(-1.0)]

        return [_Case(eq0, 2, back)]

    # -- PPP -----------------------------------------------------------------------
    def ppp_system(self) -> tuple[SX, Vec]:
        """Matrix A and offset P0 of ``pc = P0 + A·(d1, d2, d3)``."""
        r = self.r
        d = SX.sym("d", 3)
        sol = _ArmSolution((r.const_cs(1), r.const_cs(2), r.const_cs(3)), (d[0], d[1], d[2]))
        pc = _col(r.wrist_centre(sol))
        A = ca.substitute(ca.jacobian(pc, d), d, ca.DM.zeros(3))
        P0 = ca.substitute(pc, d, ca.DM.zeros(3))
        return A, [P0[0], P0[1], P0[2]]

    def ppp(self) -> list[_Case]:
        r = self.r

        def cramer(pc: Vec) -> tuple[SX, list[SX]]:
            A, P0 = self.ppp_system()
            b = _col(_sub(pc, P0))
            det = ca.det(A)
            nums = []
            for i in range(3):
                cols = [A[:, j] if j != i else b for j in range(3)]
                nums.append(ca.det(ca.horzcat(*cols)))
            return det, nums

        def eq0(pc: Vec, x_hat: SX, _unused: SX) -> SX:
            det, nums = cramer(pc)
            return det * self.L * x_hat - nums[2]

        def back(pc: Vec, x_hat: SX, _unused: SX, clamp: SX) -> tuple[list[_ArmSolution],
                                                                        list[SX]]:
            det, nums = cramer(pc)
            sol = _ArmSolution((r.const_cs(1), r.const_cs(2), r.const_cs(3)),
                               (nums[0] / _nonzero(det), nums[1] / _nonzero(det), self.L * x_hat))
            return _pad([sol]), [SX(1.0), SX(-1.0)]

        return [_Case(eq0, 1, back)]

    # -- dispatch ------------------------------------------------------------------
    def cases(self) -> tuple[int, list[_Case], SX, SX, tuple[int, int, int, int]]:
        """Kind, cases, the two case-selecting scalars and the case table."""
        r, t = self.r, self.r.arm_type
        one = SX(1.0)
        generic_only = (0, DEGENERATE, DEGENERATE, DEGENERATE)
        if t in ("RRR", "RRP"):
            kind = KIND_TRIG if t == "RRR" else KIND_POLY
            return kind, self.rrx(), r.a(1) / self.L, r.sal(1), (0, 1, 2, DEGENERATE)
        if t == "PRR":
            return KIND_TRIG, self.prr(), r.cal(1), one, (0, 1, DEGENERATE, DEGENERATE)
        if t == "RPR":
            return KIND_TRIG, self.rpr(), r.cal(1), one, (0, 1, DEGENERATE, DEGENERATE)
        if t == "PPR":
            return KIND_TRIG, self.ppr(), r.sal(1), one, generic_only
        if t == "PRP":
            nrm = ca.sqrt(r.cal(1) ** 2 + r.cal(2) ** 2)
            return KIND_POLY, self.prp(), nrm, one, generic_only
        if t == "RPP":
            z1z, z2z = self.rpp_normal()
            return KIND_POLY, self.rpp(), ca.sqrt(z1z**2 + z2z**2), one, generic_only
        A, _ = self.ppp_system()
        return KIND_POLY, self.ppp(), ca.det(A), one, generic_only


def _pad(sols: list[_ArmSolution]) -> list[_ArmSolution]:
    """Two solution slots per root; a single solution is repeated (its disc says so)."""
    return sols if len(sols) == 2 else [sols[0], sols[0]]


def _trig_coefficients(F: SX, c: SX, s: SX) -> list[SX]:
    """Fourier coefficients (A0, A1, B1, A2, B2) of a quadratic form F(cθ, sθ)."""
    zero = ca.DM.zeros(2)
    cs = ca.vertcat(c, s)
    grad = ca.jacobian(F, cs)
    hess = ca.jacobian(grad, cs)
    f0 = ca.substitute(F, cs, zero)
    fc, fs = ca.substitute(grad[0], cs, zero), ca.substitute(grad[1], cs, zero)
    fcc = ca.substitute(hess[0, 0], cs, zero) / 2
    fss = ca.substitute(hess[1, 1], cs, zero) / 2
    fcs = ca.substitute(hess[0, 1], cs, zero)
    return [f0 + (fcc + fss) / 2, fc, fs, (fcc - fss) / 2, fcs / 2]


def _poly_coefficients(F: SX, x: SX) -> list[SX]:
    """Coefficients (c0 … c4) of a polynomial F(x) of degree <= 4."""
    out = []
    deriv = F
    factorial = 1.0
    for n in range(5):
        if n > 0:
            deriv = ca.jacobian(deriv, x)
            factorial *= n
        out.append(ca.substitute(deriv, x, ca.DM(0.0)) / factorial)
    return out


def _rotation_03(r: _Robot, cs: SX) -> SX:
    """R03 from (cθ1, sθ1, cθ2, sθ2, cθ3, sθ3)."""
    R = ca.SX.eye(3)
    for j in (1, 2, 3):
        c, s = cs[2 * (j - 1)], cs[2 * (j - 1) + 1]
        Rz = ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))
        ca_, sa_ = r.cal(j), r.sal(j)
        Rx = ca.vertcat(ca.horzcat(1, 0, 0), ca.horzcat(0, ca_, -sa_), ca.horzcat(0, sa_, ca_))
        R = ca.mtimes(ca.mtimes(R, Rz), Rx)
    return R


def _wrist_r36(r: _Robot, cs: SX, Rw: SX) -> SX:
    return ca.mtimes(_rotation_03(r, cs).T, Rw)


def _fit_bc_args(R: SX, ca4: SX, sa4: SX) -> tuple[SX, SX, SX, SX]:
    """Given θ4 = a (its cos/sin), fit b and c of ``R = Rz(a)Ry(b)Rz(c)``.

    Returns the atan2 arguments ``(yb, xb, yc, xc)``: ``b = atan2(yb, xb)``,
    ``c = atan2(yc, xc)``.
    """
    N = ca.mtimes(ca.vertcat(ca.horzcat(ca4, sa4, 0), ca.horzcat(-sa4, ca4, 0),
                             ca.horzcat(0, 0, 1)), R)
    nb = ca.fmax(ca.sqrt(N[0, 2] ** 2 + N[2, 2] ** 2), 1e-300)
    cb, sb = N[2, 2] / nb, N[0, 2] / nb
    m00 = cb * N[0, 0] - sb * N[2, 0]
    m01 = cb * N[0, 1] - sb * N[2, 1]
    return N[0, 2], N[2, 2], N[1, 0] - m01, m00 + N[1, 1]


def functions(arm_type: str) -> list[ca.Function]:
    """The CasADi functions of closed-form IK for one arm type.

    All types define the same names and signatures (the C kernel dispatches at
    run time on ``acs_ik_info``); cases a type does not have are zero stubs.

    Parameters
    ----------
    arm_type:
        ``"RRR"`` … ``"PPP"``.

    Returns
    -------
    list of casadi.Function
        ``acs_ik_info(k) -> (info[8], revolute[6], qlim[6x2])``,
        ``acs_ik_target(T[4x4], k) -> (pc[3], Rw[3x3])``,
        ``acs_ik_eq{0,1,2}(pc, k) -> coef[6]``,
        ``acs_ik_back{0,1,2}(pc, x[2], clamp, k) -> (q0[3x2], cs[6x2], res[2], disc[2])``
        (q0: see :meth:`_Robot.q0_of`),
        ``acs_ik_wrist(cs[6], Rw, k) -> (yx[6], q0[3x2], sigma, sb)`` (atan2 arguments),
        ``acs_ik_wrist_sing(cs[6], Rw, k) -> q[3]``,
        ``acs_ik_arm(q[3], k) -> (pc[3], J[3x3], cs[6])``.
        Lengths in m, angles in rad.
    """
    r = _Robot(arm_type)
    types = _Types(r)
    k = r.k
    kind, cases, e1, e2, table = types.cases()
    L = types.L

    fns: list[ca.Function] = []
    revolute = ca.DM([0.0 if p else 1.0 for p in r.prismatic])
    qlim = ca.horzcat(ca.vertcat(*[r.par(j, "qlim_lo") for j in range(1, 7)]),
                      ca.vertcat(*[r.par(j, "qlim_hi") for j in range(1, 7)]))
    info = ca.vertcat(SX(float(kind)), e1, e2, *[SX(float(v)) for v in table], L)
    fns.append(ca.Function("acs_ik_info", [k], [info, SX(revolute), qlim],
                           ["k"], ["info", "revolute", "qlim"]))

    fns.append(_target_function(r))

    pc_sym = SX.sym("pc", 3)
    pc = [pc_sym[0], pc_sym[1], pc_sym[2]]
    S = L + ca.norm_2(pc_sym)
    x_sym = SX.sym("x", 2)
    clamp = SX.sym("clamp")
    for i in range(N_CASES):
        if i < len(cases):
            case = cases[i]
            F = case.equation(pc, x_sym[0], x_sym[1])
            if kind == KIND_TRIG:
                coef = _trig_coefficients(F, x_sym[0], x_sym[1])
            else:
                coef = _poly_coefficients(F, x_sym[0])[:5]
            coef_out = ca.vertcat(*coef, S**case.scale_power)
            sols, discs = case.back(pc, x_sym[0], x_sym[1], clamp)
            q = ca.horzcat(*[_col(r.q0_of(s)) for s in sols])
            cs = ca.horzcat(*[ca.vertcat(*[v for pair in s.cs for v in pair]) for s in sols])
            res = ca.vertcat(*[ca.norm_2(_col(_sub(r.wrist_centre(s), pc))) for s in sols])
            disc = ca.vertcat(*discs)
        else:
            coef_out, q, cs = SX.zeros(6), SX.zeros(3, 2), SX.zeros(6, 2)
            res, disc = SX.zeros(2), SX.zeros(2)
        # x carries a free second entry for polynomial kinds; keep it an input
        # with the same name so every type has one signature.
        fns.append(ca.Function(f"acs_ik_eq{i}", [pc_sym, k], [ca.densify(coef_out)],
                               ["pc", "k"], ["coef"]))
        fns.append(ca.Function(f"acs_ik_back{i}", [pc_sym, x_sym, clamp, k],
                               [ca.densify(q), ca.densify(cs), ca.densify(res),
                                ca.densify(disc)],
                               ["pc", "x", "clamp", "k"], ["q0", "cs", "res", "disc"],
                               {"allow_free": True}))

    fns.extend(_wrist_functions(r))
    fns.append(_arm_function(r))
    return fns


def _target_function(r: _Robot) -> ca.Function:
    """World tool pose -> wrist centre pc (frame 0) and Rw = R06·Rx(α6)ᵀ."""
    T = SX.sym("T", 4, 4)
    B = ca.vertcat(*[ca.horzcat(*[r.glob(f"base_{i}{j}") for j in range(4)]) for i in range(3)])
    Tt = ca.vertcat(*[ca.horzcat(*[r.glob(f"tool_{i}{j}") for j in range(4)]) for i in range(3)])
    RB, pB = B[:, :3], B[:, 3]
    Rt, pt = Tt[:, :3], Tt[:, 3]
    RT, pT = T[:3, :3], T[:3, 3]
    R06 = ca.mtimes(ca.mtimes(RB.T, RT), Rt.T)
    p06 = ca.mtimes(RB.T, pT - pB - ca.mtimes(ca.mtimes(RT, Rt.T), pt))
    ca6, sa6 = r.cal(6), r.sal(6)
    Rx6 = ca.vertcat(ca.horzcat(1, 0, 0), ca.horzcat(0, ca6, -sa6), ca.horzcat(0, sa6, ca6))
    Rw = ca.mtimes(R06, Rx6.T)
    pc = p06 - ca.mtimes(Rw, ca.vertcat(r.a(6), 0, r.d(6)))
    return ca.Function("acs_ik_target", [T, r.k], [ca.densify(pc), ca.densify(Rw)],
                       ["T", "k"], ["pc", "Rw"])


def _wrist_functions(r: _Robot) -> list[ca.Function]:
    cs = SX.sym("cs", 6)
    Rw = SX.sym("Rw", 3, 3)
    R = _wrist_r36(r, cs, Rw)
    sigma = ca.sign(r.sal(4))
    off = [r.par(j, "offset") for j in (4, 5, 6)]

    # The angles themselves are taken by the C kernel (its atan2 is several times
    # cheaper than libm's): θ4 = atan2(yx0, yx1), b = atan2(yx2, yx3), c = atan2(yx4,
    # yx5), and q[:, i] = q0[:, i] + (θ4, ∓σ·b, c) for the branches i = 0, 1. Each
    # pair is that of _fit_bc_args with (ca4, sa4) = (r13, r23)/ρ, ρ = sb, times a
    # positive factor (atan2 does not see it), which saves every division: with Ñ =
    # ρ·Rz(θ4)ᵀ·R (rows 0, 1) and nb = |(ρ, r33)|, b = atan2(ρ, r33) and c =
    # atan2(Ñ10·nb − r33·Ñ01 + ρ²·r32, r33·Ñ00 − ρ²·r31 + Ñ11·nb) (factor ρ·nb). Only a
    # non-singular wrist (ρ >= the C kernel's tolerance) uses them.
    rho2 = R[0, 2] * R[0, 2] + R[1, 2] * R[1, 2]
    sb = ca.sqrt(rho2)
    n00 = R[0, 2] * R[0, 0] + R[1, 2] * R[1, 0]
    n01 = R[0, 2] * R[0, 1] + R[1, 2] * R[1, 1]
    n10 = R[0, 2] * R[1, 0] - R[1, 2] * R[0, 0]
    n11 = R[0, 2] * R[1, 1] - R[1, 2] * R[0, 1]
    nb = ca.sqrt(rho2 + R[2, 2] * R[2, 2])
    yx = ca.vertcat(R[1, 2], R[0, 2], sb, R[2, 2],
                    n10 * nb - R[2, 2] * n01 + rho2 * R[2, 1],
                    R[2, 2] * n00 - rho2 * R[2, 0] + n11 * nb)
    q0 = ca.horzcat(_col([-off[0], -off[1], -off[2]]),
                    _col([ca.pi - off[0], -off[1], ca.pi - off[2]]))
    wrist = ca.Function("acs_ik_wrist", [cs, Rw, r.k],
                        [ca.densify(yx), ca.densify(q0), sigma, sb],
                        ["cs", "Rw", "k"], ["yx", "q0", "sigma", "sb"])

    # Singular wrist: only θ4 ± θ6 is determined. Representative: q4 = 0 moved into
    # its limits; θ5, θ6 are then fitted exactly to the remaining rotation.
    q4 = ca.fmin(ca.fmax(0.0, r.par(4, "qlim_lo")), r.par(4, "qlim_hi"))
    th4 = q4 + off[0]
    yb, xb, yc, xc = _fit_bc_args(R, ca.cos(th4), ca.sin(th4))
    bs, cs_ = ca.atan2(yb, xb), ca.atan2(yc, xc)
    q_sing = ca.vertcat(q4, -sigma * bs - off[1], cs_ - off[2])
    sing = ca.Function("acs_ik_wrist_sing", [cs, Rw, r.k], [ca.densify(q_sing)],
                       ["cs", "Rw", "k"], ["q"])
    return [wrist, sing]


def _arm_function(r: _Robot) -> ca.Function:
    """Wrist centre, its Jacobian J11 = ∂pc/∂q1..3 and θ cos/sin, from q1..q3."""
    q = SX.sym("q", 3)
    cs: list[tuple[SX, SX]] = []
    d: list[SX] = []
    for j in (1, 2, 3):
        value = q[j - 1] + r.par(j, "offset")
        if r.prismatic[j - 1]:
            cs.append(r.const_cs(j))
            d.append(value)
        else:
            cs.append((ca.cos(value), ca.sin(value)))
            d.append(r.d(j))
    sol = _ArmSolution((cs[0], cs[1], cs[2]), (d[0], d[1], d[2]))
    pc = _col(r.wrist_centre(sol))
    J = ca.jacobian(pc, q)
    cs_out = ca.vertcat(*[v for pair in cs for v in pair])
    return ca.Function("acs_ik_arm", [q, r.k], [ca.densify(pc), ca.densify(J),
                                                 ca.densify(cs_out)],
                       ["q", "k"], ["pc", "J", "cs"])
