"""Rigid-body dynamics with motor inertia and friction, as CasADi SX.

Equation of motion (paper eq. 28, Corke's conventions)::

    (M_rb(q) + diag(G²·Jm)) qdd + C(q, qd) qd + g(q) - friction(qd) = tau
    friction(qd) = -(G²·B·qd + |G|·Tc±)   Tc+ for qd > 0, Tc- for qd < 0, 0 at qd = 0

``rne`` is the recursive Newton–Euler algorithm (Luh, Walker and Paul);
``inertia`` is the composite-rigid-body algorithm; ``accel`` solves with an
unrolled LDLᵀ factorisation of the symmetric positive definite M, never a
generic linear solve.

How the kernels stay cheap with every parameter a run-time input:

* **Joint frames.** Link i is handled in its *joint frame*
  ``B_i = T_{i-1}·Rz(theta_i)·Tz(d_i)`` (``T_i = B_i·Tx(a_i)·Rx(alpha_i)``): the
  joint axis is B_i's z axis through its origin, and the link's inertia is a
  constant there. Going from B_i to B_{i+1} is the chain of elementary transforms
  Tx(a_i), Rx(alpha_i), Tz(d_{i+1}), Rz(theta_{i+1}); each rotation touches two
  coordinates with a sine and a cosine, each shift is along one axis, so no 3×3
  product is ever formed.
* **Regrouped inertial parameters.** Of a link behind a revolute joint, the part
  that is invariant under rotation about the joint axis (its mass, its first moment
  along the axis and ``diag(I_yy, I_yy, 0)``) moves with the parent exactly as if
  it were fixed to it, so it is moved to the parent; behind a prismatic joint the
  whole rotational inertia moves to the parent. What moves past joint 1 is carried
  by the fixed base and drops out. This is exact (the energy of every motion is
  unchanged), and it makes 3 of the 10 parameters of a revolute link and 6 of a
  prismatic one structurally zero, which removes their arithmetic. Joint torques
  are unchanged; the internal link forces are not computed.
* **Khalil's U matrix** ``[ω̇]× + [ω]×[ω]×`` of each link serves both the shift of
  the acceleration to the next joint frame and the link's force (W. Khalil and
  E. Dombre, *Modeling, Identification and Control of Robots*, ch. 9).
* Everything that depends on parameters only (regrouped inertias, ``d·sin α``,
  ``G²·Jm``, gravity in frame 0, …) is hoisted into ``acs_derive`` when the
  functions are built, and the generated kernels compute sin/cos of the joint
  angles by :func:`~armcosim.models.symbolic.kinematics.sincos`
  (:mod:`armcosim.models.symbolic.functions`). The expressions here keep
  ``ca.sin``/``ca.cos``, so symbolic derivatives of them are right.

The checked references are ``tests/reference`` (Pinocchio and a NumPy
implementation of the textbook equations in the DH link frames).

The simulation law (``friction_sim``, ``joint_stops``) used by the FMU replaces
the discontinuous Coulomb term by ``|G|·Tc±·tanh(qd/v_friction)`` and adds
one-sided Hunt–Crossley joint stops outside ``[qlim_lo, qlim_hi]`` (continuous
through impact); the Python API keeps the exact law.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca

from ..params import global_index
from ..robot import N_JOINTS
from .kinematics import base_transform, exact_arithmetic, kd, kp

Vec = list[ca.SX]  # three SX scalars
ZERO = ca.SX(0)


def _skew(v: ca.SX) -> ca.SX:
    return ca.vertcat(
        ca.horzcat(0, -v[2], v[1]),
        ca.horzcat(v[2], 0, -v[0]),
        ca.horzcat(-v[1], v[0], 0),
    )


def link_inertia(k: ca.SX, joint: int) -> tuple[ca.SX, ca.SX, ca.SX]:
    """Mass (kg), COG r (3, m, link frame) and inertia about the COG (3×3, kg·m²)."""
    m = kp(k, joint, "m")
    r = ca.vertcat(kp(k, joint, "r_x"), kp(k, joint, "r_y"), kp(k, joint, "r_z"))
    ixx, iyy, izz = kp(k, joint, "I_xx"), kp(k, joint, "I_yy"), kp(k, joint, "I_zz")
    ixy, iyz, ixz = kp(k, joint, "I_xy"), kp(k, joint, "I_yz"), kp(k, joint, "I_xz")
    inertia = ca.vertcat(
        ca.horzcat(ixx, ixy, ixz), ca.horzcat(ixy, iyy, iyz), ca.horzcat(ixz, iyz, izz)
    )
    return m, r, inertia


def gravity_frame0(k: ca.SX) -> ca.SX:
    """Gravity (m/s², 3) expressed in DH frame 0."""
    g_world = ca.vertcat(*(k[global_index(f"gravity_{c}")] for c in "xyz"))
    R0 = base_transform(k)[:3, :3]
    return R0.T @ g_world


# --- 3-vectors as lists of scalars: the arithmetic is spelled out, zeros fold away ---


def _add(a: Vec, b: Vec) -> Vec:
    return [a[0] + b[0], a[1] + b[1], a[2] + b[2]]


def _cross(a: Vec, b: Vec) -> Vec:
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def _rotz_in(v: Vec, c: ca.SX, s: ca.SX) -> Vec:
    """v in the frame turned by Rz (c = cos, s = sin), from its coordinates before."""
    return [c * v[0] + s * v[1], c * v[1] - s * v[0], v[2]]


def _rotz_out(v: Vec, c: ca.SX, s: ca.SX) -> Vec:
    """Inverse of :func:`_rotz_in`: coordinates of the turned frame back in the first."""
    return [c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]]


def _rotx_in(v: Vec, c: ca.SX, s: ca.SX) -> Vec:
    return [v[0], c * v[1] + s * v[2], c * v[2] - s * v[1]]


def _rotx_out(v: Vec, c: ca.SX, s: ca.SX) -> Vec:
    return [v[0], c * v[1] - s * v[2], s * v[1] + c * v[2]]


# --- the chain of joint frames -----------------------------------------------------


@dataclass(frozen=True)
class _Joint:
    """Joint i's pieces: B_i = T_{i-1}·Rz(theta)·Tz(d); T_i = B_i·Tx(a)·Rx(alpha)."""

    revolute: bool
    c: ca.SX  # cos, sin of theta: of q + offset (revolute) or constants (prismatic)
    s: ca.SX
    d: ca.SX  # a constant (revolute) or q + offset (prismatic)
    a: ca.SX
    cos_alpha: ca.SX
    sin_alpha: ca.SX


def _chain(arm_type: str, q: ca.SX, k: ca.SX) -> list[_Joint]:
    out = []
    for j in range(1, N_JOINTS + 1):
        revolute = (arm_type[j - 1] if j <= 3 else "R") == "R"
        off = kp(k, j, "offset")
        if revolute:
            theta = q[j - 1] + off
            c, s, d = ca.cos(theta), ca.sin(theta), kp(k, j, "d")
        else:
            c, s, d = kd(k, j, "ct"), kd(k, j, "st"), q[j - 1] + off
        out.append(_Joint(revolute, c, s, d, kp(k, j, "a"), kd(k, j, "ca"), kd(k, j, "sa")))
    return out


# --- bodies: mass, first moment and inertia about a frame origin ---------------------


@dataclass(frozen=True)
class _Body:
    """Mass m, first moment h = m·c (c the COG) and inertia tensor about the origin.

    ``inertia`` is (xx, yy, zz, xy, xz, yz) of the symmetric tensor.
    """

    m: ca.SX
    h: Vec
    inertia: tuple[ca.SX, ca.SX, ca.SX, ca.SX, ca.SX, ca.SX]

    def inertia_times(self, v: Vec) -> Vec:
        xx, yy, zz, xy, xz, yz = self.inertia
        return [xx * v[0] + xy * v[1] + xz * v[2], xy * v[0] + yy * v[1] + yz * v[2],
                xz * v[0] + yz * v[1] + zz * v[2]]

    def __add__(self, o: _Body) -> _Body:
        return _Body(self.m + o.m, _add(self.h, o.h),
                     tuple(a + b for a, b in zip(self.inertia, o.inertia, strict=True)))  # type: ignore[arg-type]

    def rotz_out(self, c: ca.SX, s: ca.SX, c2: ca.SX, s2: ca.SX, cs: ca.SX, ss: ca.SX) -> _Body:
        """The body in the coordinates before Rz(θ): I -> Rz·I·Rzᵀ, h -> Rz·h.

        c, s are cos θ, sin θ; c2, s2, cs, ss are cos 2θ, sin 2θ, cos θ·sin θ, sin² θ
        (:func:`_double_angle`).
        """
        xx, yy, zz, xy, xz, yz = self.inertia
        u = xx - yy
        t = ss * u + s2 * xy
        return _Body(self.m, _rotz_out(self.h, c, s),
                     (xx - t, yy + t, zz, cs * u + c2 * xy, c * xz - s * yz, s * xz + c * yz))

    def rotx_out(self, c: ca.SX, s: ca.SX, c2: ca.SX, s2: ca.SX, cs: ca.SX, ss: ca.SX) -> _Body:
        """As :meth:`rotz_out` for Rx: (y, z) turn, x stays."""
        xx, yy, zz, xy, xz, yz = self.inertia
        u = yy - zz
        t = ss * u + s2 * yz
        return _Body(self.m, _rotx_out(self.h, c, s),
                     (xx, yy - t, zz + t, c * xy - s * xz, s * xy + c * xz, cs * u + c2 * yz))

    def shift_z(self, d: ca.SX) -> _Body:
        """About the origin of the frame in which this body's origin is at d·z."""
        xx, yy, zz, xy, xz, yz = self.inertia
        md = self.m * d
        t = 2 * d * self.h[2] + md * d
        return _Body(self.m, [self.h[0], self.h[1], self.h[2] + md],
                     (xx + t, yy + t, zz, xy, xz - d * self.h[0], yz - d * self.h[1]))

    def shift_x(self, a: ca.SX) -> _Body:
        """About the origin of the frame in which this body's origin is at a·x."""
        xx, yy, zz, xy, xz, yz = self.inertia
        ma = self.m * a
        t = 2 * a * self.h[0] + ma * a
        return _Body(self.m, [self.h[0] + ma, self.h[1], self.h[2]],
                     (xx, yy + t, zz + t, xy - a * self.h[1], xz - a * self.h[2], yz))


def _double_angle(c: ca.SX, s: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
    """(cos 2θ, sin 2θ, cos θ·sin θ, sin² θ) for rotating inertia tensors."""
    cs = c * s
    return (c - s) * (c + s), cs + cs, cs, s * s


def _transform_body(
    R: ca.SX, p: ca.SX, m: ca.SX, h: ca.SX, inertia_o: ca.SX
) -> tuple[ca.SX, ca.SX]:
    """Move a body (first moment h, inertia about its frame origin) into the parent frame.

    R rotates child-frame vectors into the parent frame; p is the child origin in the
    parent frame. Returns the first moment and the inertia about the parent origin.
    """
    h_rot = R @ h
    S_p, S_h = _skew(p), _skew(h_rot)
    inertia_new = R @ inertia_o @ R.T - S_p @ S_h - S_h @ S_p - m * (S_p @ S_p)
    return h_rot + m * p, inertia_new


def _rx(c: ca.SX, s: ca.SX) -> ca.SX:
    return ca.vertcat(ca.horzcat(1, 0, 0), ca.horzcat(0, c, -s), ca.horzcat(0, s, c))


def _rz(c: ca.SX, s: ca.SX) -> ca.SX:
    return ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))


def _bodies(arm_type: str, k: ca.SX) -> list[_Body]:
    """The links' regrouped inertial parameters, each in its joint frame B_i (k only)."""
    own: list[tuple[ca.SX, ca.SX, ca.SX]] = []
    for j in range(1, N_JOINTS + 1):
        m, r, i_c = link_inertia(k, j)
        Rx = _rx(kd(k, j, "ca"), kd(k, j, "sa"))
        c = ca.vertcat(kp(k, j, "a"), 0, 0) + Rx @ r  # COG in B_j
        i_o = Rx @ i_c @ Rx.T - m * (_skew(c) @ _skew(c))
        own.append((m, m * c, i_o))
    bodies: list[_Body] = [None] * N_JOINTS  # type: ignore[list-item]
    moved: tuple[ca.SX, ca.SX, ca.SX] = (ca.SX(0), ca.SX.zeros(3, 1), ca.SX.zeros(3, 3))
    for j in range(N_JOINTS, 0, -1):
        m, h, i_o = (x + y for x, y in zip(own[j - 1], moved, strict=True))
        revolute = (arm_type[j - 1] if j <= 3 else "R") == "R"
        if revolute:
            # Invariant under Rz: mass, first moment along z, diag(Iyy, Iyy, 0).
            iyy = i_o[1, 1]
            bodies[j - 1] = _Body(ZERO, [h[0], h[1], ZERO],
                                  (i_o[0, 0] - iyy, ZERO, i_o[2, 2], i_o[0, 1], i_o[0, 2],
                                   i_o[1, 2]))
            part = (m, ca.vertcat(0, 0, h[2]), ca.diag(ca.vertcat(iyy, iyy, 0)))
            rot = ca.SX.eye(3)
            shift = ca.vertcat(0, 0, kp(k, j, "d"))
        else:
            bodies[j - 1] = _Body(m, [h[0], h[1], h[2]], (ZERO,) * 6)
            part = (ca.SX(0), ca.SX.zeros(3, 1), i_o)
            rot = _rz(kd(k, j, "ct"), kd(k, j, "st"))
            shift = ca.SX.zeros(3, 1)
        if j > 1:
            # Into B_{j-1}: the part sits at T_{j-1}·Rz·Tz(d); Rz leaves it unchanged
            # (revolute) or is a constant (prismatic, where the part has no mass).
            R = _rx(kd(k, j - 1, "ca"), kd(k, j - 1, "sa")) @ rot
            p = ca.vertcat(kp(k, j - 1, "a"), 0, 0) \
                + _rx(kd(k, j - 1, "ca"), kd(k, j - 1, "sa")) @ shift
            h_new, i_new = _transform_body(R, p, part[0], part[1], part[2])
            moved = (part[0], h_new, i_new)
    return bodies


# --- recursive Newton–Euler ----------------------------------------------------------


def _u_matrix(w: Vec, wd: Vec) -> list[Vec]:
    """Rows of U = [wd]× + [w]×[w]×: U·p = wd × p + w × (w × p) for any point p."""
    xx, yy, zz = w[0] * w[0], w[1] * w[1], w[2] * w[2]
    xy, xz, yz = w[0] * w[1], w[0] * w[2], w[1] * w[2]
    return [[-(yy + zz), xy - wd[2], xz + wd[1]],
            [xy + wd[2], -(xx + zz), yz - wd[0]],
            [xz - wd[1], yz + wd[0], -(xx + yy)]]


def _times(U: list[Vec], p: Vec) -> Vec:
    return [U[0][0] * p[0] + U[0][1] * p[1] + U[0][2] * p[2],
            U[1][0] * p[0] + U[1][1] * p[1] + U[1][2] * p[2],
            U[2][0] * p[0] + U[2][1] * p[1] + U[2][2] * p[2]]


def _rne_chain(chain: list[_Joint], bodies: list[_Body], qd: ca.SX, qdd: ca.SX,
               vd0: Vec) -> list[ca.SX]:
    """Joint torques of the regrouped chain; vd0 is the base's acceleration (-g).

    Khalil's U matrix serves both the shift of the acceleration to the next joint
    frame and the link's force.
    """
    w: Vec = [ZERO, ZERO, ZERO]
    wd: Vec = [ZERO, ZERO, ZERO]
    vd = vd0
    kin: list[tuple[Vec, Vec, Vec, list[Vec]]] = []
    U = _u_matrix(w, wd)
    for i, jt in enumerate(chain):
        # B_{i-1} -> B_i: to B_i's origin (Tx(a) then Tz(d) after Rx(alpha), one shift
        # in B_{i-1}'s coordinates), then Rx, Rz. From the base (i = 0) only Rz acts:
        # w = ω̇ = 0 there, so Tz(d_1) leaves the acceleration unchanged.
        if i > 0:
            prev = chain[i - 1]
            shift = [prev.a, -prev.sin_alpha * jt.d, prev.cos_alpha * jt.d]
            vd = _add(vd, _times(U, shift))
            w, wd, vd = (_rotx_in(v, prev.cos_alpha, prev.sin_alpha) for v in (w, wd, vd))
        w, wd, vd = (_rotz_in(v, jt.c, jt.s) for v in (w, wd, vd))
        v, a = qd[i], qdd[i]
        if jt.revolute:
            wd = [wd[0] + w[1] * v, wd[1] - w[0] * v, wd[2] + a]
            w = [w[0], w[1], w[2] + v]
        else:
            v2 = v + v
            vd = [vd[0] + w[1] * v2, vd[1] - w[0] * v2, vd[2] + a]
        U = _u_matrix(w, wd)
        kin.append((w, wd, vd, U))
    tau: list[ca.SX] = [ZERO] * N_JOINTS
    f: Vec = [ZERO, ZERO, ZERO]
    n: Vec = [ZERO, ZERO, ZERO]
    for i in range(N_JOINTS - 1, -1, -1):
        w, wd, vd, U = kin[i]
        b = bodies[i]
        F = _add([b.m * vd[0], b.m * vd[1], b.m * vd[2]], _times(U, b.h))
        N = _add(_add(b.inertia_times(wd), _cross(w, b.inertia_times(w))), _cross(b.h, vd))
        if i < N_JOINTS - 1:  # the child's force and moment, B_{i+1} -> B_i
            ch, jt = chain[i + 1], chain[i]
            fc, nc = _rotz_out(f, ch.c, ch.s), _rotz_out(n, ch.c, ch.s)
            nc = [nc[0] - ch.d * fc[1], nc[1] + ch.d * fc[0], nc[2]]
            fc = _rotx_out(fc, jt.cos_alpha, jt.sin_alpha)
            nc = _rotx_out(nc, jt.cos_alpha, jt.sin_alpha)
            nc = [nc[0], nc[1] - jt.a * fc[2], nc[2] + jt.a * fc[1]]
            # Child first: CasADi emits code in depth-first order, so this walks down
            # the rotations by the joint angles (and emits their sines and cosines,
            # independent of the recursion) before the recursion itself.
            F, N = _add(fc, F), _add(nc, N)
        f, n = F, N
        tau[i] = n[2] if chain[i].revolute else f[2]
    return tau


def _base_acceleration(k: ca.SX, gravity: bool) -> Vec:
    """The base accelerates upwards at -g: this puts gravity into every link force."""
    if not gravity:
        return [ZERO, ZERO, ZERO]
    g0 = gravity_frame0(k)
    return [-g0[0], -g0[1], -g0[2]]


def rne_rigid(
    arm_type: str, q: ca.SX, qd: ca.SX, qdd: ca.SX, k: ca.SX, *, gravity: bool = True
) -> ca.SX:
    """Rigid-body joint torques (no motor inertia, no friction), (6,). N·m or N."""
    tau = _rne_chain(_chain(arm_type, q, k), _bodies(arm_type, k), qd, qdd,
                     _base_acceleration(k, gravity))
    return ca.vertcat(*tau)


def motor_inertia(k: ca.SX) -> ca.SX:
    """Motor inertia reflected to the joints, G²·Jm, (6,)."""
    return ca.vertcat(*(kp(k, j, "G") ** 2 * kp(k, j, "Jm") for j in range(1, N_JOINTS + 1)))


def friction(qd: ca.SX, k: ca.SX) -> ca.SX:
    """Friction torque the joints feel, exact Corke law, (6,): -(G²·B·qd + |G|·Tc±)."""
    out = []
    for j in range(1, N_JOINTS + 1):
        G, B = kp(k, j, "G"), kp(k, j, "B")
        g_abs = ca.fabs(G)
        tcp, tcn = g_abs * kp(k, j, "Tc_pos"), g_abs * kp(k, j, "Tc_neg")
        v = qd[j - 1]
        # Tc+ for qd > 0, Tc- for qd < 0, 0 at rest (at most one term is non-zero).
        coulomb = ca.if_else(v > 0, tcp, 0) + ca.if_else(v < 0, tcn, 0)
        out.append(-(G**2 * B * v + coulomb))
    return ca.vertcat(*out)


def friction_sim(qd: ca.SX, k: ca.SX) -> ca.SX:
    """Friction for simulation: Coulomb regularised by tanh(qd/v_friction), (6,).

    ``v_friction`` = 0 selects the exact law.
    """
    vs = k[global_index("v_friction")]
    exact = friction(qd, k)
    out = []
    for j in range(1, N_JOINTS + 1):
        G, B = kp(k, j, "G"), kp(k, j, "B")
        g_abs = ca.fabs(G)
        tcp, tcn = g_abs * kp(k, j, "Tc_pos"), g_abs * kp(k, j, "Tc_neg")
        v = qd[j - 1]
        # Continuous at qd = 0 and tends to Tc+ (Tc-) for large positive (negative) qd.
        coulomb = ca.tanh(v / ca.if_else(vs > 0, vs, 1)) \
            * (ca.if_else(v >= 0, tcp, 0) - ca.if_else(v < 0, tcn, 0))
        smooth = -(G**2 * B * v + coulomb)
        out.append(ca.if_else(vs > 0, smooth, exact[j - 1]))
    return ca.vertcat(*out)


def joint_stops(q: ca.SX, qd: ca.SX, k: ca.SX) -> ca.SX:
    """Hunt–Crossley contact torque outside the joint limits, (6,).

    With the penetration ``δ >= 0`` beyond a limit and its rate ``δ'`` (``qd`` at the
    upper limit, ``-qd`` at the lower), the stop pushes back with
    ``δ·(k_stop + d_stop·δ')`` (Hunt & Crossley 1975, exponent 1): the damping is
    proportional to the penetration, so the torque is zero at contact whatever the
    impact velocity and the stop dynamics have no jump (a linear spring–damper jumps
    by ``d_stop·|qd|`` on impact). It never pulls the joint into the stop (a stop
    can only push), so the model does not stick to a limit. Units: k_stop N·m/rad
    (N/m), d_stop N·m·s/rad² (N·s/m²).
    """
    kst, dst = k[global_index("k_stop")], k[global_index("d_stop")]
    out = []
    for j in range(1, N_JOINTS + 1):
        lo, hi = kp(k, j, "qlim_lo"), kp(k, j, "qlim_hi")
        x, v = q[j - 1], qd[j - 1]
        # min(0, ·) and max(0, ·) as selections: CasADi's fmin/fmax are library calls.
        upper = -(x - hi) * (kst + dst * v)  # δ = x - hi, δ' = v
        lower = (lo - x) * (kst - dst * v)  # δ = lo - x, δ' = -v
        out.append(ca.if_else(x > hi, ca.if_else(upper < 0, upper, 0), 0)
                   + ca.if_else(x < lo, ca.if_else(lower > 0, lower, 0), 0))
    return ca.vertcat(*out)


def rne(arm_type: str, q: ca.SX, qd: ca.SX, qdd: ca.SX, k: ca.SX) -> ca.SX:
    """Inverse dynamics: rigid body + G²·Jm·qdd - friction(qd), (6,)."""
    return rne_rigid(arm_type, q, qd, qdd, k) + motor_inertia(k) * qdd - friction(qd, k)


# --- composite rigid bodies ----------------------------------------------------------


def _inertia_chain(chain: list[_Joint], bodies: list[_Body], k: ca.SX) -> ca.SX:
    """M by CRBA: composite bodies from the tip, then each I_c·S carried down the chain."""
    n = N_JOINTS
    comp: list[_Body] = [bodies[n - 1]] * n
    for i in range(n - 2, -1, -1):  # composite of links i+1.. into B_i
        ch, jt = chain[i + 1], chain[i]
        c = comp[i + 1].rotz_out(ch.c, ch.s, *_double_angle(ch.c, ch.s)).shift_z(ch.d)
        c = c.rotx_out(jt.cos_alpha, jt.sin_alpha,
                       *_double_angle(jt.cos_alpha, jt.sin_alpha)).shift_x(jt.a)
        comp[i] = bodies[i] + c
    M = ca.SX.zeros(n, n)
    jm = motor_inertia(k)
    for j in range(n):
        cj = comp[j]
        if chain[j].revolute:  # I·S for S = rotation about z
            f: Vec = [-cj.h[1], cj.h[0], ZERO]
            m_: Vec = [cj.inertia[4], cj.inertia[5], cj.inertia[2]]
        else:  # translation along z
            f, m_ = [ZERO, ZERO, cj.m], [cj.h[1], -cj.h[0], ZERO]
        M[j, j] = (m_[2] if chain[j].revolute else f[2]) + jm[j]
        for i in range(j - 1, -1, -1):  # carry the force down to joint i
            ch, jt = chain[i + 1], chain[i]
            f, m_ = _rotz_out(f, ch.c, ch.s), _rotz_out(m_, ch.c, ch.s)
            m_ = [m_[0] - ch.d * f[1], m_[1] + ch.d * f[0], m_[2]]
            f = _rotx_out(f, jt.cos_alpha, jt.sin_alpha)
            m_ = _rotx_out(m_, jt.cos_alpha, jt.sin_alpha)
            m_ = [m_[0], m_[1] - jt.a * f[2], m_[2] + jt.a * f[1]]
            M[i, j] = M[j, i] = m_[2] if jt.revolute else f[2]
    return M


def inertia(arm_type: str, q: ca.SX, k: ca.SX) -> ca.SX:
    """Joint-space inertia matrix including G²·Jm on the diagonal, (6, 6), by CRBA."""
    return _inertia_chain(_chain(arm_type, q, k), _bodies(arm_type, k), k)


def coriolis(arm_type: str, q: ca.SX, qd: ca.SX, k: ca.SX) -> ca.SX:
    """Coriolis/centripetal matrix in Christoffel form, C(q, qd) qd = velocity torques, (6, 6).

    ``C_ij = sum_k ½ (∂M_ij/∂q_k + ∂M_ik/∂q_j - ∂M_jk/∂q_i) qd_k``; with this choice
    Ṁ - 2C is skew-symmetric.
    """
    M = inertia(arm_type, q, k)
    n = N_JOINTS
    dM = [ca.jacobian(M[:, c], q) for c in range(n)]  # dM[c][r, kk] = ∂M_rc/∂q_kk
    C = ca.SX.zeros(n, n)
    for i in range(n):
        for j in range(n):
            acc = ca.SX(0)
            for kk in range(n):
                acc += 0.5 * (dM[j][i, kk] + dM[kk][i, j] - dM[kk][j, i]) * qd[kk]
            C[i, j] = acc
    return C


def gravload(arm_type: str, q: ca.SX, k: ca.SX) -> ca.SX:
    """Gravity torque g(q): the torque that holds the arm still, (6,)."""
    zero = ca.SX.zeros(N_JOINTS, 1)
    return rne_rigid(arm_type, q, zero, zero, k)


def ldlt_solve(M: ca.SX, b: ca.SX) -> ca.SX:
    """Solve M x = b for symmetric positive definite M (n×n) by unrolled LDLᵀ.

    One division per pivot; the rest multiplies by its reciprocal.
    """
    n = M.shape[0]
    L = [[ca.SX(0)] * n for _ in range(n)]
    D = [ca.SX(0)] * n
    Dinv = [ca.SX(0)] * n
    for j in range(n):
        E = [L[j][kk] * D[kk] for kk in range(j)]  # row j of L·D
        dj = M[j, j]
        for kk in range(j):
            dj = dj - L[j][kk] * E[kk]
        D[j], Dinv[j] = dj, 1 / dj
        for i in range(j + 1, n):
            s = M[i, j]
            for kk in range(j):
                s = s - L[i][kk] * E[kk]
            with exact_arithmetic():  # CasADi would turn s*(1/dj) back into s/dj
                L[i][j] = s * Dinv[j]
    y = [ca.SX(0)] * n
    for i in range(n):
        s = b[i]
        for kk in range(i):
            s = s - L[i][kk] * y[kk]
        y[i] = s
    x = [ca.SX(0)] * n
    for i in range(n - 1, -1, -1):
        with exact_arithmetic():
            s = y[i] * Dinv[i]
        for kk in range(i + 1, n):
            s = s - L[kk][i] * x[kk]
        x[i] = s
    return ca.vertcat(*x)


def _forward(arm_type: str, q: ca.SX, qd: ca.SX, rhs: Callable[[ca.SX], ca.SX],
             k: ca.SX) -> ca.SX:
    """qdd from M qdd = rhs(bias), M and bias sharing one chain (one sin, cos per joint)."""
    chain, bodies = _chain(arm_type, q, k), _bodies(arm_type, k)
    zero = ca.SX.zeros(N_JOINTS, 1)
    bias = ca.vertcat(*_rne_chain(chain, bodies, qd, zero, _base_acceleration(k, True)))
    return ldlt_solve(_inertia_chain(chain, bodies, k), rhs(bias))


def accel(arm_type: str, q: ca.SX, qd: ca.SX, tau: ca.SX, k: ca.SX) -> ca.SX:
    """Forward dynamics, exact friction law: qdd (6,) from q, qd, tau."""
    return _forward(arm_type, q, qd, lambda bias: tau - bias + friction(qd, k), k)


def accel_sim(arm_type: str, q: ca.SX, qd: ca.SX, tau: ca.SX, k: ca.SX) -> ca.SX:
    """Forward dynamics of the simulation law (regularised friction, joint stops), (6,)."""
    return _forward(arm_type, q, qd, lambda bias: tau - bias + friction_sim(qd, k)
                    + joint_stops(q, qd, k), k)
