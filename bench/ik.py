"""Speed of the closed-form inverse kinematics, from C and Python, beside IK-Geo and EAIK.

Run from the repository root (not part of CI)::

    python -m bench.ik            # table
    python -m bench.ik --json     # exactly one JSON object on stdout

What it measures, all in one run on the same seeded poses (``T = arm.fkine(q)`` of
random q within puma560's joint limits, so every pose is reachable), so that the
ratios compare like with like on a noisy machine:

* ``ik_ns``: ns per all-solution ``acs_ikine`` call from C (``bench/harness/ik_ours.c``
  dlopens ``build/lib/libarmcosim_RRR.so`` as shipped and loops over the poses);
  ``ik_c_batch_ns``: ns per pose of one ``acs_ikine_batch`` call over all poses;
* ``ik_py_ns``: ns per ``armcosim.models.ik.ikine(lib, k, T)`` call, one pose per call,
  returning the documented ``IKResult`` (every solution, both flag arrays, the reason;
  one ctypes call of ``acs_ikine_ws``), the call ``Arm.ikine_result`` makes;
  ``ik_py_batch_ns``: ns per pose of one ``ikine_batch`` call over all poses;
  ``ik_py_ctypes_ns``: ns per bare ctypes call of ``acs_ikine`` with prebuilt
  arguments (no checks, no result arrays), the floor any Python binding pays;
* ``ikgeo_ns``: ns per ``Robot.get_ik(R, t)`` call of IK-Geo (``ik-geo`` on PyPI);
* ``eaik_ns``: ns per ``Robot.calculate_IK(T)`` call of EAIK (``eaik`` on PyPI), and
  ``eaik_batch_ns`` per pose of one single-threaded ``calculate_IK_batched`` call.

Both peers get the same product-of-exponentials model, converted from our DH
(:func:`poe_model`: base, offsets and tool included; the reference points of the
wrist axes moved to the wrist centre, those of intersecting axes 1 and 2 to their
intersection), and their inputs prebuilt in their own conventions outside the timed
loops. IK-Geo's Python binding reads and returns a 3x3 rotation column-major, i.e.
transposed relative to NumPy (its own ``forward_kinematics`` shows it), and knows no
tool rotation, so it is given ``(R · R6Tᵀ)ᵀ``; EAIK takes the 4x4 pose and R6T.

Before timing, every solution is checked: ours (from C and from Python, which must
be identical) and each peer's reproduce their pose with our ``arm.fkine`` to
``FK_TOL``; each peer's model reproduces ``arm.fkine`` at random q; and each of our
solutions is looked for among the peer's (joint values equal to ``MATCH_TOL`` after
wrapping to a period of 2π). A peer whose solutions do not all verify, or that misses
some of ours, is reported as disagreeing and its time is not quoted as comparable
(``<peer>_ns`` is null, ``<peer>_ns_unverified`` holds the figure).

Timing rounds alternate all methods; every figure is the median over rounds. With
``--callgrind`` (default when valgrind is installed) the instructions per ``acs_ikine``
call are counted as well, a noise-free second opinion on a busy machine.
"""

from __future__ import annotations

import argparse
import ctypes
import gc
import importlib
import importlib.metadata
import math
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from armcosim.gateway import jsonio
from armcosim.models import codegen
from armcosim.models.arm import Arm, cached_arm, load_robot
from armcosim.models.ik import ikine, ikine_batch
from armcosim.models.robot import RobotSpec
from bench._harness import bench_dir, content_key, exit_timed, run_checked

HARNESS = Path(__file__).resolve().parent / "harness"
ROBOT = "puma560"
N_POSES = 1024
SEED = 20240611
FK_TOL = 1e-6  # max |fkine(q) - T| over the 4x4 (m and dimensionless)
MATCH_TOL = 1e-6  # rad, max |q_ours - q_peer| wrapped to (-π, π]
STRUCT_TOL = 1e-12  # |x| below this is 0 in the converted model
TARGET_IK_NS = 2000.0

Array = NDArray[np.float64]





def compile_harness() -> Path:
    """The C harness (product flags, dlopen), cached under ``build/bench/`` by source hash."""
    src = HARNESS / "ik_ours.c"
    header = codegen.CSRC_DIR / "ik.h"
    key = content_key([src.read_bytes(), header.read_bytes(), codegen.CC.encode(),
                       " ".join(codegen.STRICT_FLAGS).encode()])
    exe = bench_dir() / f"ik-{key}" / "ik_ours"
    if exe.exists():
        return exe
    exe.parent.mkdir(parents=True, exist_ok=True)
    run_checked([codegen.CC, *codegen.STRICT_FLAGS, "-I", str(codegen.CSRC_DIR), str(src), "-o",
                 str(exe) + ".tmp", "-ldl"], "compiling ik_ours.c")
    Path(str(exe) + ".tmp").replace(exe)
    return exe


def bench_poses(arm: Arm) -> tuple[Array, Array]:
    """Seeded joint values within the limits and their tool poses: (n, 6), (n, 4, 4)."""
    rng = np.random.default_rng(SEED)
    lo, hi = arm.spec.qlim[:, 0], arm.spec.qlim[:, 1]
    q = lo + (hi - lo) * rng.random((N_POSES, 6))
    return q, arm.fkine(q)


def write_input(path: Path, k: Array, T: Array) -> None:
    """The harness input: n_k, k, n_poses, then each pose column-major (16 values)."""
    lines = [str(k.size), " ".join(f"{x:.17g}" for x in k), str(T.shape[0])]
    for pose in T:
        lines.append(" ".join(f"{x:.17g}" for x in pose.T.ravel()))
    path.write_text("\n".join(lines) + "\n")


def parse_check(text: str) -> list[tuple[Array, list[int], int]]:
    """The harness's ``check`` output: per pose (q (m, 6), flags, reason)."""
    poses: list[tuple[list[list[float]], list[int], int]] = []
    for line in text.splitlines():
        tag, *vals = line.split()
        if tag == "pose":
            poses.append(([], [], int(vals[1])))
        else:
            poses[-1][1].append(int(vals[0]))
            poses[-1][0].append([float(v) for v in vals[1:]])
    return [(np.array(q, dtype=float).reshape(-1, 6), f, r) for q, f, r in poses]


# --------------------------------------------------------------------------- conversion


def _closest_point(points: Array, axes: Array) -> Array:
    """The point nearest (least squares) to the lines ``points[i] + t · axes[i]``."""
    A = np.zeros((3, 3))
    b = np.zeros(3)
    for p, h in zip(points, axes, strict=True):
        M = np.eye(3) - np.outer(h, h)
        A += M
        b += M @ p
    return np.asarray(np.linalg.lstsq(A, b, rcond=None)[0], dtype=float)


def _clean(x: Array) -> Array:
    y = np.array(x, dtype=float)
    y[np.abs(y) < STRUCT_TOL] = 0.0
    return y


@dataclass(frozen=True)
class PoEModel:
    """Product of exponentials: world axes H (6, 3), offsets P (7, 3), R6T (3, 3) at q = 0.

    ``T(q) = [R(q) · R6T, p01 + R01 p12 + ... + R06 p6T]`` with ``R0i = Π rot(h_j, q_j)``,
    every vector in the world frame at q = 0 (the IK-Geo / EAIK convention).
    """

    H: Array
    P: Array
    R6T: Array
    intersect_12: bool  # axes 1 and 2 meet
    parallel_23: bool  # axes 2 and 3 are parallel


def poe_model(spec: RobotSpec) -> PoEModel:
    """Our standard-DH robot (base, offsets, tool) as a product-of-exponentials model."""
    if any(j.type != "R" for j in spec.joints):
        raise SystemExit(f"{spec.name}: IK-Geo and EAIK are compared on 6R arms only")
    F = cached_arm(spec).frames(np.zeros(6))  # the generated chain, (8, 4, 4)
    # Standard DH: joint i turns about z of frame i-1, through that frame's origin.
    H = np.array([F[i][:3, 2] for i in range(6)])
    pts = np.array([F[i][:3, 3] for i in range(6)])
    # Any point of an axis will do; the subproblem solvers want the wrist axes to
    # share one point (p45 = p56 = 0), and intersecting axes 1, 2 to share theirs.
    centre = _closest_point(pts[3:], H[3:])
    if max(np.linalg.norm(np.cross(centre - p, h)) for p, h in zip(pts[3:], H[3:],
                                                                  strict=True)) > 1e-9:
        raise SystemExit(f"{spec.name}: the wrist axes do not meet in one point")
    pts[3:] = centre
    parallel_23 = bool(np.linalg.norm(np.cross(H[1], H[2])) < 1e-9)
    intersect_12 = False
    if np.linalg.norm(np.cross(H[0], H[1])) > 1e-9:
        c12 = _closest_point(pts[:2], H[:2])
        if max(np.linalg.norm(np.cross(c12 - p, h)) for p, h in zip(pts[:2], H[:2],
                                                                   strict=True)) < 1e-9:
            pts[:2] = c12
            intersect_12 = True
    tip = F[-1][:3, 3]
    P = np.vstack([pts[0], np.diff(pts, axis=0), tip - pts[5]])
    return PoEModel(H=_clean(H), P=_clean(P), R6T=_clean(F[-1][:3, :3]),
                    intersect_12=intersect_12, parallel_23=parallel_23)


# --------------------------------------------------------------------------- peers


@dataclass
class Peer:
    """A solver under test: all solutions per pose, a timed pass, its fk for checking."""

    name: str
    version: str
    detail: str
    solve: Callable[[int], list[tuple[Array, bool]]]  # pose index -> [(q, is_least_squares)]
    timed_pass: Callable[[], None]  # one call per pose, over all poses
    fkine: Callable[[Array], Array]  # q (6,) -> 4x4 world <- tool
    batch_pass: Callable[[], None] | None = None
    agreement: dict[str, Any] = field(default_factory=dict)


def _version(dist: str) -> str:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return "?"


def make_ikgeo(model: PoEModel, T: Array) -> Peer | str:
    """IK-Geo's Python binding on the converted model (or why it is unavailable)."""
    try:
        ik_geo: Any = importlib.import_module("ik_geo")
    except ImportError as err:
        return f"ik-geo not installed ({err}); pip install ik-geo"
    if model.parallel_23:
        ctor = "spherical_two_parallel"
    elif model.intersect_12:
        ctor = "spherical_two_intersecting"
    else:
        ctor = "spherical"
    robot = getattr(ik_geo.Robot, ctor)(model.H, model.P)
    # Column-major 3x3 in and out (see the module docstring); no tool rotation.
    Rs = [np.ascontiguousarray((pose[:3, :3] @ model.R6T.T).T) for pose in T]
    ts = [np.ascontiguousarray(pose[:3, 3]) for pose in T]
    pairs = list(zip(Rs, ts, strict=True))
    get_ik = robot.get_ik

    def solve(i: int) -> list[tuple[Array, bool]]:
        return [(np.array(q, dtype=float), bool(ls)) for q, ls in get_ik(Rs[i], ts[i])]

    def timed_pass() -> None:
        for R, t in pairs:
            get_ik(R, t)

    def fkine(q: Array) -> Array:
        R, p = robot.forward_kinematics(q)
        out = np.eye(4)
        out[:3, :3] = np.array(R, dtype=float).T @ model.R6T
        out[:3, 3] = np.array(p, dtype=float)
        return out

    return Peer("IK-Geo", _version("ik-geo"), f"Robot.{ctor}(H, P).get_ik(R, t)", solve,
                timed_pass, fkine)


def make_eaik(model: PoEModel, T: Array) -> Peer | str:
    """EAIK on the converted model (H, P, R6T) (or why it is unavailable)."""
    try:
        eaik_bind: Any = importlib.import_module("eaik.pybindings.EAIK")
    except ImportError as err:
        return f"eaik not installed ({err}); pip install eaik"
    robot = eaik_bind.Robot(model.H.T, model.P.T, model.R6T, [], True)
    poses = [np.ascontiguousarray(pose) for pose in T]
    calc = robot.calculate_IK
    calc_batched = robot.calculate_IK_batched

    def solve(i: int) -> list[tuple[Array, bool]]:
        sol = calc(poses[i])
        Q = np.array(sol.Q, dtype=float).reshape(-1, 6)
        ls = np.array(sol.is_LS, dtype=bool).reshape(-1)
        return [(Q[j], bool(ls[j])) for j in range(Q.shape[0])]

    def timed_pass() -> None:
        for pose in poses:
            calc(pose)

    def batch_pass() -> None:
        calc_batched(poses, 1)

    def fkine(q: Array) -> Array:
        return np.array(robot.fwdkin(q), dtype=float)

    family = str(robot.get_kinematic_family())
    return Peer("EAIK", _version("eaik"), f"Robot(H, P, R6T).calculate_IK(T) [{family}]",
                solve, timed_pass, fkine, batch_pass)


# --------------------------------------------------------------------------- checks


def _fk_err(arm: Arm, q: Array, T: Array) -> Array:
    """max |fkine(q_i) - T| per solution, q (m, 6)."""
    if q.shape[0] == 0:
        return np.zeros(0)
    return np.asarray(np.max(np.abs(arm.fkine(q) - T), axis=(1, 2)), dtype=float)


def _wrapped(d: Array) -> Array:
    return np.asarray((d + math.pi) % (2 * math.pi) - math.pi, dtype=float)


def check_ours(arm: Arm, qs: Array, T: Array, harness_out: list[tuple[Array, list[int], int]]
               ) -> tuple[dict[str, Any], list[Array], NDArray[np.bool_]]:
    """Our solutions: C equals Python, all reproduce the pose, the seed q is among them."""
    res = ikine_batch(arm.lib, arm.k, T)
    sols: list[Array] = []
    c_diff = 0.0
    worst = 0.0
    seed_found = 0
    singular = np.zeros(T.shape[0], dtype=bool)
    for i in range(T.shape[0]):
        r = res[i]
        qc, _, reason = harness_out[i]
        if qc.shape != r.q.shape or reason != int(res.reasons[i]):
            raise SystemExit(f"pose {i}: C harness and ikine_batch disagree on the solutions")
        if qc.size:
            c_diff = max(c_diff, float(np.max(np.abs(qc - r.q))))
        worst = max(worst, float(np.max(_fk_err(arm, r.q, T[i]), initial=0.0)))
        if r.q.shape[0] and np.min(np.max(np.abs(_wrapped(r.q - qs[i])), axis=1)) <= MATCH_TOL:
            seed_found += 1
        singular[i] = bool(np.any(r.wrist_singular))
        sols.append(r.q)
    n_sol = np.array([s.shape[0] for s in sols])
    info = {
        "poses": int(T.shape[0]),
        "solutions": int(n_sol.sum()),
        "poses_by_count": {str(c): int(np.sum(n_sol == c)) for c in np.unique(n_sol)},
        "fk_err_max": worst,
        "c_vs_python_max_diff": c_diff,
        "seed_found": seed_found,
        "wrist_singular_poses": int(singular.sum()),
    }
    if worst > FK_TOL:
        raise SystemExit(f"our own solutions miss their poses by {worst:.3g} > {FK_TOL}")
    return info, sols, singular


def check_peer(peer: Peer, arm: Arm, qs: Array, T: Array, ours: list[Array],
               singular: NDArray[np.bool_]) -> dict[str, Any]:
    """Verify a peer's solutions with our fkine and count how many of ours it finds."""
    fk_model = max(float(np.max(np.abs(peer.fkine(q) - arm.fkine(q)))) for q in qs[:64])
    returned = exact = verified = ls_verified = found = extra = all_found = compared = 0
    worst = 0.0
    for i in range(T.shape[0]):
        sols = peer.solve(i)
        returned += len(sols)
        good = []
        for q, ls in sols:
            err = float(_fk_err(arm, q.reshape(1, 6), T[i])[0])
            if not ls:
                exact += 1
                worst = max(worst, err)
            if err <= FK_TOL:
                if ls:
                    ls_verified += 1
                else:
                    verified += 1
                good.append(q)
        if singular[i]:
            continue  # θ4, θ6 are a one-parameter family there: no unique match
        compared += 1
        theirs = np.array(good).reshape(-1, 6)
        mine = ours[i]
        if theirs.shape[0] and mine.shape[0]:
            d = np.max(np.abs(_wrapped(mine[:, None, :] - theirs[None, :, :])), axis=2)
            hit = d <= MATCH_TOL
            n_found = int(np.sum(np.any(hit, axis=1)))
            extra += int(np.sum(~np.any(hit, axis=0)))
        else:
            n_found = 0
            extra += theirs.shape[0]
        found += n_found
        all_found += int(n_found == mine.shape[0])
    ours_total = int(sum(ours[i].shape[0] for i in range(T.shape[0]) if not singular[i]))
    agrees = fk_model <= FK_TOL and verified == exact and found == ours_total
    return {
        "model_fk_err_max": fk_model,
        "returned": returned,
        "exact": exact,
        "exact_verified": verified,
        "least_squares_verified": ls_verified,
        "fk_err_max": worst,
        "ours_compared": ours_total,
        "ours_found": found,
        "poses_all_found": all_found,
        "poses_compared": compared,
        "extra_solutions": extra,
        "agrees": bool(agrees),
    }


# --------------------------------------------------------------------------- timing


def _time_pass(run: Callable[[], None], n_per_pass: int, ms: float) -> float:
    """ns per pose of ``run`` (one pass over all poses), passes repeated for ≥ ms."""
    gc_was = gc.isenabled()
    gc.disable()
    try:
        passes = 0
        t0 = time.perf_counter_ns()
        while True:
            run()
            passes += 1
            t1 = time.perf_counter_ns()
            if t1 - t0 >= ms * 1e6:
                break
    finally:
        if gc_was:
            gc.enable()
    return (t1 - t0) / (passes * n_per_pass)


def _ctypes_floor(arm: Arm, T: Array) -> Callable[[], None]:
    """Bare ctypes calls of acs_ikine with prebuilt pointers: the binding floor."""
    dp, ip = ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_int)
    fn = arm.lib.function("acs_ikine")  # declared in models/clib.py
    cols = np.ascontiguousarray(np.swapaxes(T, 1, 2))
    k = np.ascontiguousarray(arm.k)
    q = np.empty(48)
    flags = np.zeros(8, dtype=np.int32)
    reason = ctypes.c_int()
    args = [(cols[i].ctypes.data_as(dp), k.ctypes.data_as(dp), q.ctypes.data_as(dp),
             flags.ctypes.data_as(ip), ctypes.byref(reason)) for i in range(T.shape[0])]
    keep = (cols, k, q, flags)

    def run() -> None:
        for a in args:
            fn(*a)
        _ = keep

    return run


def time_rounds(exe: Path, lib: Path, inp: Path, methods: dict[str, Callable[[], None]],
                n: int, repeats: int, ms: float) -> dict[str, list[float]]:
    """``repeats`` rounds, each timing every method once (order rotated per round)."""
    rounds: dict[str, list[float]] = {"ik": [], "ik_c_batch": []}
    rounds.update({name: [] for name in methods})
    names = list(methods)
    for r in range(repeats):
        out = run_checked([str(exe), "time", str(lib), str(inp), str(ms)], "ik_ours time")
        for line in out.splitlines():
            key, val = line.split()
            if key == "ikine":
                rounds["ik"].append(float(val))
            elif key == "batch":
                rounds["ik_c_batch"].append(float(val))
        order = names[r % len(names):] + names[:r % len(names)]
        for name in order:
            rounds[name].append(_time_pass(methods[name], n, ms))
    return rounds


def count_instructions(exe: Path, lib: Path, inp: Path, calls: int) -> float | None:
    """Instructions per acs_ikine call under callgrind (N calls minus 0 calls)."""
    valgrind = shutil.which("valgrind")
    if valgrind is None:
        return None
    totals = []
    with tempfile.TemporaryDirectory(prefix="ik_cg_") as tmp:
        for n in (0, calls):
            out = Path(tmp) / f"cg.{n}"
            res = subprocess.run([valgrind, "--tool=callgrind", f"--callgrind-out-file={out}",
                                  str(exe), "count", str(lib), str(inp), str(n)],
                                 capture_output=True, text=True, check=False)
            if res.returncode != 0:
                return None
            total = None
            for line in out.read_text().splitlines():
                if line.startswith("summary:") or line.startswith("totals:"):
                    total = float(line.split()[1])
            if total is None:
                return None
            totals.append(total)
    return (totals[1] - totals[0]) / calls


# --------------------------------------------------------------------------- main


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; print a table, or one JSON object with ``--json``."""
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object only")
    ap.add_argument("--repeats", type=int, default=7, help="timing rounds (≥ 5)")
    ap.add_argument("--ms", type=float, default=100.0,
                    help="ms per timed loop (Python loops run at least one pass)")
    ap.add_argument("--callgrind", action=argparse.BooleanOptionalAction, default=True,
                    help="count instructions per acs_ikine call (needs valgrind)")
    args = ap.parse_args(argv)
    if args.repeats < 5:
        raise SystemExit("--repeats must be ≥ 5")
    log: Callable[[str], None] = (lambda s: print(s, file=sys.stderr)) if args.json else print

    arm = load_robot(ROBOT)
    if arm.arm_type != "RRR":
        raise SystemExit(f"{ROBOT} is not an RRR arm")
    qs, T = bench_poses(arm)
    n = T.shape[0]
    bench_dir().mkdir(parents=True, exist_ok=True)
    exe = compile_harness()
    inp = bench_dir() / "ik_input.txt"
    write_input(inp, arm.k, T)
    harness_out = parse_check(run_checked([str(exe), "check", str(arm.library), str(inp)],
                                          "ik_ours check"))
    ours_info, ours_sols, singular = check_ours(arm, qs, T, harness_out)
    log(f"ours: {ours_info['solutions']} solutions on {n} poses, fk error ≤ "
        f"{ours_info['fk_err_max']:.1e}, C = Python to {ours_info['c_vs_python_max_diff']:.1e}, "
        f"seed q found on {ours_info['seed_found']}/{n}")

    model = poe_model(arm.spec)
    peers: dict[str, Peer] = {}
    unavailable: dict[str, str] = {}
    for key, make in (("ikgeo", make_ikgeo), ("eaik", make_eaik)):
        made = make(model, T)
        if isinstance(made, str):
            unavailable[key] = made
            log(f"{key}: {made}")
            continue
        made.agreement = check_peer(made, arm, qs, T, ours_sols, singular)
        peers[key] = made
        a = made.agreement
        log(f"{made.name} {made.version}: {a['exact_verified']}/{a['exact']} exact solutions "
            f"verified (fk ≤ {a['fk_err_max']:.1e}), {a['ours_found']}/{a['ours_compared']} of "
            f"ours found, {a['extra_solutions']} extra, model fk error "
            f"{a['model_fk_err_max']:.1e}: {'agrees' if a['agrees'] else 'DISAGREES'}")

    lib, k = arm.lib, arm.k
    poses = [np.ascontiguousarray(pose) for pose in T]

    def py_per_call() -> None:
        for pose in poses:
            ikine(lib, k, pose)

    def py_batch() -> None:
        ikine_batch(lib, k, T)

    methods: dict[str, Callable[[], None]] = {
        "ik_py": py_per_call, "ik_py_batch": py_batch, "ik_py_ctypes": _ctypes_floor(arm, T)}
    for key, peer in peers.items():
        methods[key] = peer.timed_pass
        if peer.batch_pass is not None:
            methods[f"{key}_batch"] = peer.batch_pass
    for run in methods.values():  # warm-up
        run()
    log(f"timing {len(methods) + 2} methods, {args.repeats} rounds of ≥ {args.ms:g} ms …")
    rounds = time_rounds(exe, arm.library, inp, methods, n, args.repeats, args.ms)
    med = {name: statistics.median(v) for name, v in rounds.items()}
    instr = count_instructions(exe, arm.library, inp, 2000) if args.callgrind else None

    result: dict[str, Any] = {
        "robot": ROBOT,
        "n_poses": n,
        "seed": SEED,
        "ik_ns": med["ik"],
        "ik_c_batch_ns": med["ik_c_batch"],
        "ik_py_ns": med["ik_py"],
        "ik_py_batch_ns": med["ik_py_batch"],
        "ik_py_ctypes_ns": med["ik_py_ctypes"],
        "ik_instructions_per_call": instr,
    }
    for key in ("ikgeo", "eaik"):
        found = peers.get(key)
        ok = found is not None and bool(found.agreement["agrees"])
        for suffix in ("", "_batch"):
            name = key + suffix
            if name not in med and suffix:
                continue
            val = med.get(name)
            result[f"{name}_ns"] = val if ok else None
            if not ok:
                result[f"{name}_ns_unverified"] = val
    ratios: dict[str, float] = {}
    for name, val in med.items():
        ratios[f"{name}_over_ik"] = val / med["ik"]
        if name not in ("ik", "ik_c_batch"):
            ratios[f"{name}_over_ik_py"] = val / med["ik_py"]
    result["ratios"] = ratios
    ikgeo_ns = result.get("ikgeo_ns")
    result["targets"] = {
        "ik_ns_le_2000": med["ik"] <= TARGET_IK_NS,
        "ik_py_ns_le_ikgeo_ns": (med["ik_py"] <= ikgeo_ns) if ikgeo_ns is not None else None,
    }
    result["agreement"] = {"ours": ours_info,
                           **{key: peer.agreement for key, peer in peers.items()}}
    result["peers"] = {key: {"name": p.name, "version": p.version, "call": p.detail}
                       for key, p in peers.items()}
    result["unavailable"] = unavailable
    result["model"] = {"H": model.H.tolist(), "P": model.P.tolist(), "R6T": model.R6T.tolist()}
    result["repeats"] = args.repeats
    result["rounds_ns"] = rounds
    result["flags"] = [*codegen.STRICT_FLAGS]
    if args.json:
        print(jsonio.dumps(result))
        return 0

    labels = {
        "ik": "ours, C acs_ikine",
        "ik_c_batch": "ours, C acs_ikine_batch /pose",
        "ik_py": "ours, Python ikine",
        "ik_py_batch": "ours, Python ikine_batch /pose",
        "ik_py_ctypes": "ours, bare ctypes call",
        "ikgeo": "IK-Geo, Python get_ik",
        "eaik": "EAIK, Python calculate_IK",
        "eaik_batch": "EAIK, batched 1 thread /pose",
    }
    print(f"\n{ROBOT}, ns per all-solution IK solve, {n} poses, median of {args.repeats} "
          f"rounds (min–max in brackets)")
    print(f"{'method':<32}{'ns':>10} {'[min–max]':<18}{'÷ C':>8}{'÷ Py':>8}   solutions")
    for name in labels:
        if name not in med:
            continue
        v = rounds[name]
        spread = f"[{min(v):.0f}–{max(v):.0f}]"
        py_ratio = "" if name in ("ik", "ik_c_batch") else f"{med[name] / med['ik_py']:.2f}"
        key = name.removesuffix("_batch")
        if key in peers:
            a = peers[key].agreement
            sol = (f"{a['ours_found']}/{a['ours_compared']} of ours, "
                   f"{a['exact_verified']}/{a['exact']} verified"
                   + ("" if a["agrees"] else "  DISAGREES: not comparable"))
        elif name.startswith("ik"):
            sol = f"{ours_info['solutions']} (fk ≤ {ours_info['fk_err_max']:.0e})"
        print(f"{labels[name]:<32}{med[name]:>10.0f} {spread:<18}"
              f"{med[name] / med['ik']:>8.2f}{py_ratio:>8}   {sol}")
    if instr is not None:
        print(f"\nacs_ikine: {instr:.0f} instructions per call (callgrind)")
    t = result["targets"]
    print(f"targets: ik_ns ≤ {TARGET_IK_NS:.0f}: {t['ik_ns_le_2000']}; "
          f"ik_py_ns ≤ ikgeo_ns: {t['ik_py_ns_le_ikgeo_ns']}")
    return 0


if __name__ == "__main__":
    exit_timed(main)
