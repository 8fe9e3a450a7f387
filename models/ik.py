"""Closed-form inverse kinematics through the compiled library of an arm type.

The solver is C (``models/csrc/ik.c`` plus the generated ``acs_ik_*`` functions of
``models/symbolic/inverse.py``, derivation there); this module checks inputs,
calls it through ctypes and returns NumPy arrays. Every solution of a pose is
returned (at most 8), each flagged as within the joint limits or not and as
wrist-singular or not.

Example
-------
>>> import numpy as np
>>> from armcosim.models import load_robot
>>> arm = load_robot("puma560")                  # builds libarmcosim_RRR.so if needed
>>> q = np.array([0.1, -0.4, 0.3, 0.2, 0.5, -0.1])
>>> result = ikine(arm.lib, arm.k, arm.fkine(q))
>>> result.q.shape, result.reason
((8, 6), 'ok')
>>> bool(np.any(np.all(np.isclose(result.q, q, atol=1e-9), axis=1)))
True
"""

from __future__ import annotations

import ctypes
import threading
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .clib import Library, check
from .errors import InputError, ModelEvalError
from .params import N_K

N_JOINTS = 6
# ACS_IK_MAX_SOLUTIONS of models/csrc/ik.h (checked against the library on binding)
ACS_IK_MAX_SOLUTIONS = 8
# T must be a rigid transform to this tolerance (the C kernel checks the same).
RIGID_TOL = 1e-6

_c_double_p = ctypes.POINTER(ctypes.c_double)
_c_int_p = ctypes.POINTER(ctypes.c_int)


@dataclass(frozen=True)
class IKResult:
    """All inverse-kinematics solutions of one pose.

    Attributes
    ----------
    q:
        Joint values, shape (k, 6), rad (revolute, wrapped to (-π, π]) or m
        (prismatic); sorted lexicographically. ``k`` may be 0.
    within_limits:
        Whether each solution lies within ``qlim`` of every joint, shape (k,).
    wrist_singular:
        Whether each solution has sin θ5 ≈ 0, shape (k,): then only θ4 ± θ6 is
        determined and ``q`` holds one representative (q4 = 0 moved into its limits).
    reason:
        ``"ok"`` when there are solutions, otherwise why not: ``"unreachable"``,
        ``"degenerate"`` (degenerate geometry or infinitely many arm solutions).
    """

    q: NDArray[np.float64]
    within_limits: NDArray[np.bool_]
    wrist_singular: NDArray[np.bool_]
    reason: str

    def __len__(self) -> int:
        return int(self.q.shape[0])


def _ik_result(q: NDArray[np.float64], within_limits: NDArray[np.bool_],
               wrist_singular: NDArray[np.bool_], reason: str) -> IKResult:
    """``IKResult(q, within_limits, wrist_singular, reason)``, built without the frozen
    dataclass's ``__init__`` (its four ``object.__setattr__`` calls cost a tenth of a
    one-pose solve). The instance is the same: same fields (a test compares them with
    the dataclass's), still frozen."""
    r: IKResult = object.__new__(IKResult)
    r.__dict__.update(q=q, within_limits=within_limits, wrist_singular=wrist_singular,
                      reason=reason)
    return r


@dataclass(frozen=True)
class IKBatchResult:
    """Inverse-kinematics solutions of n poses.

    Attributes
    ----------
    q:
        Shape (n, 8, 6); rows past ``n_solutions[i]`` are NaN.
    n_solutions:
        Number of solutions of each pose, shape (n,).
    within_limits, wrist_singular:
        Flags, shape (n, 8) (False past ``n_solutions``).
    reasons:
        Reason code of each pose, shape (n,); ``reason_names[code]`` is its name.
    reason_names:
        Names of the codes (``"ok"``, ``"unreachable"``, ...).
    """

    q: NDArray[np.float64]
    n_solutions: NDArray[np.int32]
    within_limits: NDArray[np.bool_]
    wrist_singular: NDArray[np.bool_]
    reasons: NDArray[np.int32]
    reason_names: tuple[str, ...]

    def __len__(self) -> int:
        return int(self.q.shape[0])

    def __getitem__(self, i: int) -> IKResult:
        """The solutions of pose ``i`` as an :class:`IKResult`."""
        n = int(self.n_solutions[i])
        return IKResult(q=self.q[i, :n].copy(), within_limits=self.within_limits[i, :n].copy(),
                        wrist_singular=self.wrist_singular[i, :n].copy(),
                        reason=self.reason_names[int(self.reasons[i])])


@dataclass(frozen=True)
class _Binding:
    batch: Callable[..., int]  # acs_ikine_batch
    max_solutions: int
    flag_within_limits: int
    flag_wrist_singular: int
    reason_names: tuple[str, ...]
    # One workspace per thread: ctypes releases the GIL during the call, so threads
    # sharing one would overwrite each other's pose and solutions.
    local: threading.local


class _Workspace(ctypes.Structure):
    """``acs_ik_workspace`` of ``models/csrc/ik.h`` (layout checked against the library)."""

    _fields_ = [
        ("T", ctypes.c_double * 16),
        ("k", ctypes.c_void_p),
        ("q", ctypes.c_double * (ACS_IK_MAX_SOLUTIONS * N_JOINTS)),
        ("flags", ctypes.c_ubyte * (2 * ACS_IK_MAX_SOLUTIONS)),
        ("reason", ctypes.c_int),
    ]


class _Single:
    """A prebuilt workspace and its NumPy views for one-pose calls of ``acs_ikine_ws``.

    A single solve is about a µs of C, so the Python around it must not cost more:
    the pose is copied as it is (row-major; the C entry point transposes) into the
    workspace, the call passes one prebuilt pointer, the C kernel writes the flags as
    booleans, and inputs are checked in detail only when the C kernel rejects them.
    The result is one copy of the solution rows and one of the flag rows.
    """

    def __init__(self, lib: Library) -> None:
        self.fn = lib.function("acs_ikine_ws", checked=False)  # one prebuilt c_void_p
        layout = (ctypes.c_long * 6)()
        lib.function("acs_ikine_ws_layout")(layout)
        names = ("T", "k", "q", "flags", "reason")
        ours = [ctypes.sizeof(_Workspace)] + [getattr(_Workspace, f).offset for f in names]
        if list(layout) != ours:
            raise ModelEvalError(f"{lib.path.name}: acs_ik_workspace layout {list(layout)} is "
                                 f"not the binding's {ours} (rebuild the library)")
        self.ws = _Workspace()
        self.pws = ctypes.c_void_p(ctypes.addressof(self.ws))  # self.ws keeps it valid
        self.T = np.ctypeslib.as_array(self.ws.T).reshape(4, 4)  # views into ws
        self.q = np.ctypeslib.as_array(self.ws.q).reshape(ACS_IK_MAX_SOLUTIONS, N_JOINTS)
        # row 0: within limits, row 1: wrist singular (0/1 bytes, i.e. NumPy booleans)
        self.flags = np.ctypeslib.as_array(self.ws.flags).view(np.bool_).reshape(2, -1)
        self.k_ref: NDArray[np.float64] | None = None
        self.k_keep: NDArray[np.float64] | None = None


# The binding of a library is kept on the library object itself: it lives and dies
# with it (no id() reuse by a later library), and finding it is one dict lookup.
_BINDING_KEY = "ik"


def _binding(lib: Library) -> _Binding:
    """The typed entry points of a library (cached on the library object)."""
    cached: _Binding | None = lib.cache.get(_BINDING_KEY)
    if cached is not None:
        return cached
    batch = lib.function("acs_ikine_batch")
    constants = lib.function("acs_ikine_constants")
    reason_name = lib.function("acs_ikine_reason_name")
    first = _Single(lib)  # this thread's workspace; checks the layout against the C
    m, f_lim, f_sing = ctypes.c_int(), ctypes.c_int(), ctypes.c_int()
    constants(ctypes.byref(m), ctypes.byref(f_lim), ctypes.byref(f_sing))
    if m.value != ACS_IK_MAX_SOLUTIONS:
        raise ModelEvalError(f"{lib.path.name}: {m.value} IK solutions at most, this binding "
                             f"expects {ACS_IK_MAX_SOLUTIONS} (rebuild the library)")
    names = []
    code = 0
    while True:
        raw = reason_name(code)
        name = raw.decode() if raw is not None else "unknown"
        if name == "unknown":
            break
        names.append(name)
        code += 1
    local = threading.local()
    local.single = first
    binding = _Binding(batch, m.value, f_lim.value, f_sing.value, tuple(names), local)
    lib.cache[_BINDING_KEY] = binding
    return binding


def _check_k(k: ArrayLike) -> NDArray[np.float64]:
    try:
        kk = np.ascontiguousarray(k, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise InputError(f"k: expected {N_K} numbers, got {k!r}") from err
    if kk.shape != (N_K,):
        raise InputError(f"k: expected shape ({N_K},), got {kk.shape}")
    if not np.all(np.isfinite(kk)):
        raise InputError(f"k: non-finite values at indices {np.flatnonzero(~np.isfinite(kk))}")
    return kk


def _check_poses(T: ArrayLike, batch: bool) -> NDArray[np.float64]:
    """Validate poses; returns them as (n, 4, 4)."""
    expected = "(n, 4, 4)" if batch else "(4, 4)"
    try:
        TT = np.asarray(T, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise InputError(f"T: expected an array of shape {expected}, got {T!r}") from err
    if (batch and (TT.ndim != 3 or TT.shape[1:] != (4, 4))) or (not batch and TT.shape != (4, 4)):
        raise InputError(f"T: expected shape {expected}, got {TT.shape}")
    TT = TT.reshape(-1, 4, 4)
    bad = ~np.all(np.isfinite(TT), axis=(1, 2))
    if np.any(bad):
        raise InputError(f"T: non-finite values in pose(s) {np.flatnonzero(bad).tolist()[:10]}")
    R = TT[:, :3, :3]
    err_orth = np.max(np.abs(np.swapaxes(R, 1, 2) @ R - np.eye(3)), axis=(1, 2))
    err_row = np.max(np.abs(TT[:, 3] - np.array([0.0, 0.0, 0.0, 1.0])), axis=1)
    bad = (err_orth > RIGID_TOL) | (err_row > RIGID_TOL) | (np.linalg.det(R) <= 0)
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        raise InputError(
            f"T: pose {i} is not a rigid transform (|RᵀR − I| = {err_orth[i]:.3g}, "
            f"last row {TT[i, 3].tolist()}, det R = {np.linalg.det(R[i]):.6g}; "
            f"expected an orthonormal R with det +1 and last row [0, 0, 0, 1] to {RIGID_TOL})")
    return TT


def ikine_batch(lib: Library, k: ArrayLike, T: ArrayLike) -> IKBatchResult:
    """All closed-form IK solutions of n poses.

    Parameters
    ----------
    lib:
        A loaded ``libarmcosim_<T>.so`` of the robot's arm type.
    k:
        Kernel constants of the robot, shape (N_K,) (see :mod:`armcosim.models.params`).
    T:
        World poses of the tool, shape (n, 4, 4), m.

    Returns
    -------
    IKBatchResult

    Raises
    ------
    InputError
        If ``k`` or ``T`` has the wrong shape, a non-finite value, or a pose is not rigid.
    ModelEvalError
        If the library has no IK entry points or a generated function failed.
    """
    b = _binding(lib)
    kk = _check_k(k)
    TT = _check_poses(T, batch=True)
    n = TT.shape[0]
    m = b.max_solutions
    T_cols = np.ascontiguousarray(np.swapaxes(TT, 1, 2))  # column-major 4x4 per pose
    q = np.empty((n, m, N_JOINTS))
    flags = np.zeros((n, m), dtype=np.int32)
    nsol = np.zeros(n, dtype=np.int32)
    reasons = np.zeros(n, dtype=np.int32)
    rc = b.batch(n, T_cols.ctypes.data_as(_c_double_p), kk.ctypes.data_as(_c_double_p),
                 q.ctypes.data_as(_c_double_p), flags.ctypes.data_as(_c_int_p),
                 nsol.ctypes.data_as(_c_int_p), reasons.ctypes.data_as(_c_int_p))
    check(rc, "acs_ikine_batch")
    failed = reasons == b.reason_names.index("evaluation failed") \
        if "evaluation failed" in b.reason_names else np.zeros(n, dtype=bool)
    if np.any(failed):
        raise ModelEvalError(f"acs_ikine_batch: a generated function failed for pose(s) "
                             f"{np.flatnonzero(failed).tolist()[:10]}")
    return IKBatchResult(q=q, n_solutions=nsol,
                         within_limits=(flags & b.flag_within_limits) != 0,
                         wrist_singular=(flags & b.flag_wrist_singular) != 0,
                         reasons=reasons, reason_names=b.reason_names)


def ikine(lib: Library, k: ArrayLike, T: ArrayLike) -> IKResult:
    """All closed-form IK solutions of one pose.

    Parameters
    ----------
    lib:
        A loaded ``libarmcosim_<T>.so`` of the robot's arm type.
    k:
        Kernel constants of the robot, shape (N_K,).
    T:
        World pose of the tool, shape (4, 4), m.

    Returns
    -------
    IKResult
        ``q`` of shape (k, 6) with k <= 8, flags, and the reason when k = 0.

    Raises
    ------
    InputError
        If ``k`` or ``T`` has the wrong shape, a non-finite value, or ``T`` is not rigid.
    ModelEvalError
        If the library has no IK entry points or a generated function failed.
    """
    b = lib.cache.get(_BINDING_KEY) or _binding(lib)
    try:
        s: _Single = b.local.single
    except AttributeError:  # the first one-pose call from this thread
        s = b.local.single = _Single(lib)
    TT = T if type(T) is np.ndarray and T.dtype == np.float64 else np.asarray(T, float)
    if TT.shape != (4, 4):
        _check_poses(T, batch=False)  # raises the detailed InputError
    if s.k_ref is not k:
        kk = _check_k(k)
        s.k_ref = kk if kk is k else None
        s.ws.k = kk.ctypes.data
        s.k_keep = kk  # keeps a converted copy alive while its pointer is in use
    s.T[...] = TT
    n = s.fn(s.pws)
    if n <= 0:
        code = s.ws.reason
        reason = b.reason_names[code] if 0 <= code < len(b.reason_names) else f"code {code}"
        if reason == "bad input":
            _check_k(k)
            _check_poses(T, batch=False)
        if reason == "evaluation failed":
            raise ModelEvalError("acs_ikine: a generated function failed")
        empty = np.zeros((0, N_JOINTS))
        return IKResult(q=empty, within_limits=np.zeros(0, bool),
                        wrist_singular=np.zeros(0, bool), reason=reason)
    f = s.flags[:, :n].copy()  # one copy; the two rows are views of it
    return _ik_result(s.q[:n].copy(), f[0], f[1], "ok")
