"""The one path planner (models/csrc/planner.c): the gateway's trajectories and the
controller FMU run the same C, and that C agrees with independent references.

References: scipy's BPoly.from_derivatives (the quintic through given positions,
velocities and accelerations, built from Bernstein polynomials, not from our
coefficient formulas), scipy's CubicHermiteSpline and numpy's linear interpolation (the
servo-rate interpolation), exact rational arithmetic (the sample grid), Corke's LSPB
formulas (Robotics, Vision and Control, ``lspb``: the blend time from the cruise speed
and the duration, written here), and the C headers parsed here (the binding).
"""

from __future__ import annotations

import ctypes
import re
from fractions import Fraction
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pytest
from scipy.interpolate import BPoly, CubicHermiteSpline

from armcosim.gateway.trajectory import (
    MultiSegmentPath,
    PathInterpolator,
    TrapezoidalSegment,
    _planner,
)
from armcosim.models import codegen
from armcosim.models.errors import ModelEvalError

Arr = npt.NDArray[np.float64]
REPO = Path(__file__).resolve().parents[2]
_DECL = re.compile(r"^\s*(?:const\s+)?[\w\s\*]+?\b(acs_\w+)\s*\(([^;{]*?)\)\s*;", re.M | re.S)


def test_planner_library_binds_every_function_of_its_header_with_its_arity() -> None:
    header = (codegen.CSRC_DIR / "planner.h").read_text()
    arity = {name: 0 if " ".join(p.split()) in ("", "void") else p.count(",") + 1
             for name, p in _DECL.findall(header)}
    lib = _planner.library()
    assert sorted(arity) == lib.declared()
    for name, n in arity.items():
        assert len(lib.function(name).argtypes) == n == lib.arity(name), name
    assert lib.function("acs_plan_abi")() == int(
        re.search(r"#define ACS_PLAN_ABI (\d+)", header).group(1))  # type: ignore[union-attr]
    with pytest.raises(ModelEvalError, match="acs_rne"):
        lib.function("acs_rne")  # the planner library has no CasADi code


def test_the_planner_is_not_in_the_arm_libraries_but_in_the_controller_fmu() -> None:
    # arm-independent: its own library; the arm libraries' sources and cache key skip it
    assert codegen.PLANNER_SOURCE not in codegen.csrc_files()
    assert codegen.PLANNER_SOURCE.with_suffix(".h") not in codegen.csrc_headers()
    # the FMU compiles the very file (staged as planner.inc by the build) ...
    unit = (REPO / "fmu_src" / "controller" / "planner_unit.c").read_text()
    assert '#include "planner.inc"' in unit
    build = (REPO / "gateway" / "fmu_loop" / "controller.py").read_text()
    assert 'copyfile(codegen.PLANNER_SOURCE, inputs / "planner.inc")' in build
    # ... and its glue calls it instead of re-deriving the formulas
    model = (REPO / "fmu_src" / "controller" / "model.c").read_text()
    for fn in ("acs_plan_via_velocities", "acs_plan_via_accelerations", "acs_plan_pieces",
               "acs_path_eval", "acs_path_grid", "acs_interp_coeffs", "acs_interp_eval",
               "acs_lspb_plan", "acs_lspb_eval"):
        assert fn + "(" in model, fn
    for formula in ("pow(", "20.0 *", "Craig", "-6.0 / h", "sqrt(", "(0.5 * a)"):
        assert formula not in model, formula
    # the gateway's LSPB class checks its arguments and calls the same C: no formulas
    trapezoidal = (REPO / "gateway" / "trajectory" / "trapezoidal.py").read_text()
    assert "_planner.lspb_plan(" in trapezoidal and "_planner.lspb_eval(" in trapezoidal
    for formula in ("np.sqrt", "np.where", "**2", "0.5 *"):
        assert formula not in trapezoidal, formula


@pytest.mark.parametrize("method", ["spline", "heuristic"])
def test_quintic_path_equals_scipy_bpoly_through_its_via_values(
    method: str, rng: np.random.Generator
) -> None:
    pts = rng.uniform(-2, 2, (5, 6))
    times = rng.uniform(0.4, 1.3, 4)
    path = MultiSegmentPath(pts, durations=times, degree=5, via_velocities=method)
    acc = path.via_accelerations
    assert acc is not None
    knots = path.knot_times
    t = np.concatenate([rng.uniform(0.0, knots[-1], 500), knots])
    q, qd, qdd = path.evaluate(t)
    for j in range(6):
        ref = BPoly.from_derivatives(
            knots, [[pts[i, j], path.via_velocities[i, j], acc[i, j]] for i in range(5)])
        np.testing.assert_allclose(q[:, j], ref(t), rtol=0, atol=1e-11)
        np.testing.assert_allclose(qd[:, j], ref(t, 1), rtol=0, atol=1e-10)
        np.testing.assert_allclose(qdd[:, j], ref(t, 2), rtol=0, atol=1e-9)


def test_cubic_piece_equals_scipy_hermite(rng: np.random.Generator) -> None:
    pr = rng.uniform(-2, 2, (2, 3))
    vel = rng.uniform(-1, 1, (2, 3))
    c = _planner.pieces(3, pr, np.array([1.7]), vel, None)
    t = np.linspace(0.0, 1.7, 101)
    q, qd, qdd = _planner.evaluate(np.zeros(1), c, t)
    ref = CubicHermiteSpline([0.0, 1.7], pr, vel)
    np.testing.assert_allclose(q, ref(t), rtol=0, atol=1e-13)
    np.testing.assert_allclose(qd, ref(t, 1), rtol=0, atol=1e-12)
    np.testing.assert_allclose(qdd, ref(t, 2), rtol=0, atol=1e-12)


def test_interpolation_equals_scipy_hermite_and_linear_qdd(rng: np.random.Generator) -> None:
    path = MultiSegmentPath(rng.uniform(-1, 1, (4, 6)), durations=[0.5, 0.7, 0.43], degree=5)
    s = path.sample(20.0, t0=2.0)  # a short last interval too
    interp = PathInterpolator(s)
    t = np.linspace(s.t0, s.t_end, 1001)[:-1]
    got = np.array([np.concatenate(interp.at(float(x))) for x in t]).reshape(t.size, 3, 6)
    hermite = CubicHermiteSpline(s.t, s.q, s.qd)
    np.testing.assert_allclose(got[:, 0], hermite(t), rtol=0, atol=1e-12)
    np.testing.assert_allclose(got[:, 1], hermite(t, 1), rtol=0, atol=1e-10)
    for j in range(6):
        np.testing.assert_allclose(got[:, 2, j], np.interp(t, s.t, s.qdd[:, j]), rtol=0,
                                   atol=1e-12)


@pytest.mark.parametrize(("duration", "rate"), [(0.3, 10.0), (0.25, 10.0), (2.5, 2.0),
                                                 (3.5, 1.0), (1.0, 3.0), (0.0, 50.0),
                                                 (7.0000000000001, 1.0)])
def test_grid_size_and_times_agree_with_exact_arithmetic(duration: float, rate: float) -> None:
    exact_periods = Fraction(duration) * Fraction(rate)
    n, exact = _planner.grid_size(duration, rate)
    whole = round(exact_periods)
    # whole within the grid's tolerance (1e-9 absolute here) counts as whole
    assert exact == (abs(exact_periods - whole) <= Fraction(1, 10**9))
    assert n == (whole + 1 if exact else int(exact_periods) + 2)
    tau = _planner.grid_times(n, duration, rate)
    assert tau[-1] == duration
    for k in range(n - 1):
        assert tau[k] == float(Fraction(k) / Fraction(rate))  # correctly rounded k / rate


def test_bad_method_or_degree_is_a_c_error_not_silence() -> None:
    pr = np.zeros((3, 2))
    h = np.ones(2)
    work = np.empty(2)
    vel = np.zeros((3, 2))
    p = ctypes.POINTER(ctypes.c_double)
    rc = _planner.function("acs_plan_via_velocities")(
        7, 2, 2, pr.ctypes.data_as(p), h.ctypes.data_as(p), vel.ctypes.data_as(p),
        work.ctypes.data_as(p))
    assert rc == -1
    with pytest.raises(ModelEvalError, match="acs_plan_pieces returned -1"):
        _planner.pieces(4, pr, h, vel, None)


def _corke_lspb(q0: float, q1: float, tf: float, V: float,
                t: Arr) -> tuple[Arr, Arr, Arr]:
    """Corke's lspb for one joint: from q0 to q1 in tf s cruising at V (signed); the blend
    time follows from V and tf, the acceleration from V and the blend time."""
    tb = (q0 - q1 + V * tf) / V
    a = V / tb
    p = np.where(t <= tb, q0 + a / 2 * t**2,
                 np.where(t <= tf - tb, (q1 + q0 - V * tf) / 2 + V * t,
                          q1 - a / 2 * tf**2 + a * tf * t - a / 2 * t**2))
    pd = np.where(t <= tb, a * t, np.where(t <= tf - tb, V, a * tf - a * t))
    pdd = np.where(t < tb, a, np.where(t < tf - tb, 0.0, -a))
    return p, pd, pdd


@pytest.mark.parametrize("kind", ["minimum time", "given duration", "unsynchronised"])
def test_lspb_equals_corkes_formulas_and_is_continuous(kind: str,
                                                       rng: np.random.Generator) -> None:
    """Each moving joint's profile is Corke's LSPB of its cruise speed and arrival time,
    its implied acceleration is exactly amax, and q, qd are continuous at the blend ends
    where qdd switches between amax, 0 and -amax."""
    for _ in range(10):
        q0, qf = rng.uniform(-2, 2, 6), rng.uniform(-2, 2, 6)
        qf[1] = q0[1] + 0.05  # a short move: a triangle when alone
        vmax, amax = rng.uniform(0.3, 2.0, 6), rng.uniform(0.5, 4.0, 6)
        seg = TrapezoidalSegment(q0, qf, vmax=vmax, amax=amax,
                                 **({"duration": 30.0} if kind == "given duration" else
                                    {"synchronise": False} if kind == "unsynchronised" else {}))
        v, tb, tj = seg.cruise_velocity, seg.blend_time, seg.joint_durations
        for j in range(6):
            V = float(np.sign(qf[j] - q0[j]) * v[j])
            tf = float(tj[j])
            # switch points excluded for qdd, which jumps there
            t = np.concatenate([rng.uniform(0.0, tf, 400), [0.0, tf]])
            q, qd, qdd = seg.evaluate(t)
            p, pd, pdd = _corke_lspb(float(q0[j]), float(qf[j]), tf, V, t)
            np.testing.assert_allclose(q[:, j], p, rtol=0, atol=1e-12)
            np.testing.assert_allclose(qd[:, j], pd, rtol=0, atol=1e-12)
            np.testing.assert_allclose(qdd[:, j], pdd, rtol=1e-9, atol=1e-12)
            # Corke's tb and a from (V, tf) are ours: the profile is amax's, within vmax
            assert (q0[j] - qf[j] + V * tf) / V == pytest.approx(tb[j], rel=1e-9)
            assert abs(V) / tb[j] == pytest.approx(amax[j], rel=1e-9)
            assert abs(V) <= vmax[j] * (1 + 1e-12)
            for ts in (tb[j], tf - tb[j]):  # blend ends: q and qd continuous
                (ql, qdl, _), (qr, qdr, _) = (seg.evaluate(ts + d) for d in (-1e-9, 1e-9))
                assert abs(qr[0, j] - ql[0, j]) <= 2e-9 * vmax[j] + 1e-15
                assert abs(qdr[0, j] - qdl[0, j]) <= 2e-9 * amax[j] + 1e-15
        if kind != "unsynchronised":
            assert np.all(tj == seg.duration)
        if kind == "given duration":
            assert seg.duration == 30.0


def test_lspb_plan_refuses_a_duration_below_the_minimum_time_in_c() -> None:
    """The C's own refusal (the FMU relies on it): joint 1 (index 0) needs 2.5 s for 2 rad
    at 1 rad/s, 2 rad/s²; 2 s is too short, whatever joint 2 needs."""
    plan = _planner.lspb_plan(np.zeros(2), np.array([2.0, 0.1]), np.ones(2), np.full(2, 2.0),
                              2.0, True)
    assert plan.too_short and plan.slowest == 0
    assert plan.t_min.tolist() == [2.5, 2.0 * np.sqrt(0.1 / 2.0)]
    ok = _planner.lspb_plan(np.zeros(2), np.array([2.0, 0.1]), np.ones(2), np.full(2, 2.0),
                            2.5, True)
    assert not ok.too_short and ok.total == 2.5
