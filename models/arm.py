"""The Python API of a robot: ``load_robot(name) -> Arm``, backed by generated C via ctypes.

Every method runs the arm type's generated CasADi C code through one ctypes call
(``acs_eval_batch``), for a single state or for a whole batch; a CasADi
``Function`` is never called per evaluation. Shapes: joint vectors are (6,) or
(n, 6) for n samples; results gain the same leading n.
"""

from __future__ import annotations

import ctypes
import functools
import threading
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .clib import Library, check
from .codegen import ensure_library
from .errors import InputError, ModelEvalError
from .ik import ikine, ikine_batch
from .params import N_K, N_P, robot_params
from .robot import N_JOINTS, RobotSpec, load_robot_spec, require_dynamics

_DOUBLE_P = ctypes.POINTER(ctypes.c_double)


class GeneratedFunction:
    """One generated ``acs_*`` function of a loaded library, with its work vectors."""

    def __init__(self, lib: Library, name: str) -> None:
        self.name = name
        # unchecked: the one-sample call passes the prebuilt pointer arrays below
        self._fn = lib.function(name, checked=False)
        ci = lib.casadi_int
        self.n_in, self.n_out = int(lib.function(f"{name}_n_in")()), \
            int(lib.function(f"{name}_n_out")())
        sp_in = lib.function(f"{name}_sparsity_in")
        sp_out = lib.function(f"{name}_sparsity_out")
        # CasADi's compact sparsity: nrow, ncol, then 1 for a dense pattern (a real
        # column-pointer array starts with 0). All our inputs and outputs are dense.
        self.in_shapes = [self._shape(sp_in(i)) for i in range(self.n_in)]
        self.out_shapes = [self._shape(sp_out(i)) for i in range(self.n_out)]
        sz = [ci() for _ in range(4)]
        check(lib.function(f"{name}_work")(*(ctypes.byref(s) for s in sz)), f"{name}_work")
        sz_arg, sz_res, sz_iw, sz_w = (max(1, int(s.value)) for s in sz)
        self._arg = (_DOUBLE_P * sz_arg)()
        self._res = (_DOUBLE_P * sz_res)()
        self._iw = (ci * sz_iw)()
        self._w = (ctypes.c_double * sz_w)()
        self._in = (_DOUBLE_P * self.n_in)()
        self._out = (_DOUBLE_P * self.n_out)()
        self._in_stride = (ctypes.c_long * self.n_in)()
        self._out_stride = (ctypes.c_long * self.n_out)()
        self._eval = lib.function("acs_eval_batch")
        self._fn_ptr = ctypes.cast(self._fn, ctypes.c_void_p)
        self._failed = ctypes.c_long()
        self._bufs_in = [np.zeros(r * c) for r, c in self.in_shapes]
        self._bufs_out = [np.zeros(r * c) for r, c in self.out_shapes]
        self._arg1 = (_DOUBLE_P * sz_arg)()
        self._res1 = (_DOUBLE_P * sz_res)()
        for j, buf in enumerate(self._bufs_in):
            self._arg1[j] = buf.ctypes.data_as(_DOUBLE_P)
        for j, buf in enumerate(self._bufs_out):
            self._res1[j] = buf.ctypes.data_as(_DOUBLE_P)
        self._n_varying = self.n_in
        self._lock = threading.Lock()

    @staticmethod
    def _shape(sp: Any) -> tuple[int, int]:
        nrow, ncol = int(sp[0]), int(sp[1])
        dense = int(sp[2]) == 1 or int(sp[2 + ncol]) == nrow * ncol
        if not dense:
            raise ModelEvalError("generated function has a sparse input or output")
        return nrow, ncol

    def __call__(self, inputs: list[NDArray[np.float64]], n: int) -> list[NDArray[np.float64]]:
        """Evaluate for n samples.

        ``inputs[j]`` is a C-contiguous float64 array holding either one block of
        the input's size (shared by all samples) or n blocks. Returns one (n, size)
        array per output (column-major blocks).
        """
        # The prebuilt argument arrays, work vectors and one-sample buffers are shared
        # by all callers, and ctypes releases the GIL during the call: one at a time.
        with self._lock:
            if n == 1:
                return self._single(inputs)
            return self._batch(inputs, n)

    def _batch(self, inputs: list[NDArray[np.float64]], n: int) -> list[NDArray[np.float64]]:
        outs = [np.empty((n, r * c)) for r, c in self.out_shapes]
        for j, (x, (r, c)) in enumerate(zip(inputs, self.in_shapes, strict=True)):
            self._in[j] = x.ctypes.data_as(_DOUBLE_P)
            self._in_stride[j] = 0 if x.size == r * c else r * c
        for j, (y, (r, c)) in enumerate(zip(outs, self.out_shapes, strict=True)):
            self._out[j] = y.ctypes.data_as(_DOUBLE_P)
            self._out_stride[j] = r * c
        rc = self._eval(
            self._fn_ptr, n, self.n_in, self._in, self._in_stride, self.n_out,
            self._out, self._out_stride, self._arg, self._res, self._iw, self._w,
            ctypes.byref(self._failed),
        )
        check(rc, self.name, f" (at sample {self._failed.value})")
        return outs

    def set_constant(self, index: int, value: NDArray[np.float64]) -> None:
        """Fix input ``index`` (the kernel constants k) so single calls need not copy it."""
        with self._lock:
            self._bufs_in[index][:] = value.reshape(-1)
            self._n_varying = index

    def _single(self, inputs: list[NDArray[np.float64]]) -> list[NDArray[np.float64]]:
        # One sample: copy into buffers whose addresses were wired into arg/res once,
        # so the call itself is a single ctypes call with prebuilt arguments. Inputs
        # from _n_varying on are constants already in place (see set_constant).
        for j in range(self._n_varying):
            self._bufs_in[j][:] = inputs[j].reshape(-1)
        check(self._fn(self._arg1, self._res1, self._iw, self._w, 0), self.name)
        return [buf.copy().reshape(1, -1) for buf in self._bufs_out]


_ZEROS = np.zeros(N_JOINTS)
# The generated functions that solve M(q) qdd = ...: undefined for a kinematics-only robot.
FORWARD_DYNAMICS = frozenset({"accel", "accel_sim", "rk4"})


def _zeros(n: int) -> NDArray[np.float64]:
    return _ZEROS if n == N_JOINTS else np.zeros(n)


def _joint_array(name: str, value: ArrayLike) -> tuple[NDArray[np.float64], bool]:
    """Validate a (6,) or (n, 6) joint array; returns (C-contiguous (n, 6), batched)."""
    try:
        x = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise InputError(f"{name}: expected numbers, shape (6,) or (n, 6); got {value!r}") from err
    if x.ndim == 1 and x.shape[0] == N_JOINTS:
        batched = False
        x = x.reshape(1, N_JOINTS)
    elif x.ndim == 2 and x.shape[1] == N_JOINTS:
        batched = True
    else:
        raise InputError(f"{name}: expected shape (6,) or (n, 6); got {x.shape}")
    # x·0 is NaN exactly when some element is NaN or infinite: one cheap reduction.
    with np.errstate(invalid="ignore"):
        finite = bool(np.isfinite(np.dot(x.reshape(-1), _zeros(x.size))))
    if not finite:
        bad = np.argwhere(~np.isfinite(x))[0]
        where = f"[{bad[1]}]" if not batched else f"[{bad[0]}, {bad[1]}]"
        raise InputError(f"{name}{where} = {x[tuple(bad)]}: expected a finite number")
    return np.ascontiguousarray(x), batched


class Arm:
    """A robot with its compiled model. See ARCHITECTURE.md, "Python API".

    Attributes
    ----------
    spec:
        The validated robot description.
    p, k:
        Raw parameter vector (N_P,) and derived kernel constants (N_K,).
    """

    def __init__(self, spec: RobotSpec, library: Path) -> None:
        self.spec = spec
        self.library = library
        self._lib = Library(library)
        self._fns: dict[str, GeneratedFunction] = {}
        self.p = robot_params(spec)
        self.k = self._derive(self.p)

    @property
    def arm_type(self) -> str:
        """``"RRR"`` … ``"PPP"``."""
        return self.spec.arm_type

    @property
    def lib(self) -> Library:
        """The loaded ``libarmcosim_<T>.so`` with its typed entry points (the IK binding,
        the servo, benchmarks)."""
        return self._lib

    def function(self, name: str) -> GeneratedFunction:
        """The generated function ``acs_<name>`` (loaded once, then cached)."""
        fn = self._fns.get(name)
        if fn is None:
            if name in FORWARD_DYNAMICS:
                # Every forward-dynamics caller (accel, rk4, the sim backend) comes here
                # once; without this M⁻¹ of a singular M gives nan or inf silently.
                require_dynamics(self.spec, f"acs_{name} (forward dynamics)")
            fn = self._fns[name] = GeneratedFunction(self._lib, f"acs_{name}")
            if name != "derive":
                fn.set_constant(fn.n_in - 1, self.k)
        return fn

    def _derive(self, p: NDArray[np.float64]) -> NDArray[np.float64]:
        if p.shape != (N_P,):
            raise InputError(f"p: expected shape ({N_P},); got {p.shape}")
        (k,) = self.function("derive")([np.ascontiguousarray(p, dtype=np.float64)], 1)
        return k.reshape(N_K)

    def set_params(self, p: ArrayLike) -> None:
        """Replace the raw parameter vector (N_P,) and re-derive the kernel constants."""
        arr = np.array(p, dtype=np.float64)
        if arr.shape != (N_P,) or not np.all(np.isfinite(arr)):
            raise InputError(f"p: expected {N_P} finite numbers; got shape {arr.shape}")
        self.p = arr
        # In place: the servo and other fast paths hold pointers to this buffer.
        self.k[:] = self._derive(arr)
        for name, fn in self._fns.items():
            if name != "derive":
                fn.set_constant(fn.n_in - 1, self.k)

    def _call(
        self,
        name: str,
        *args: tuple[str, ArrayLike],
        shared: tuple[NDArray[np.float64], ...] = (),
    ) -> list[NDArray[np.float64]]:
        arrays, flags = [], []
        for arg_name, value in args:
            x, batched = _joint_array(arg_name, value)
            arrays.append(x)
            flags.append(batched)
        sizes = {x.shape[0] for x, b in zip(arrays, flags, strict=True) if b}
        if len(sizes) > 1:
            shown = ", ".join(f"{n} {x.shape}" for (n, _), x in zip(args, arrays, strict=True))
            raise InputError(f"{name}: batched inputs disagree in length: {shown}")
        n = sizes.pop() if sizes else 1
        batched = any(flags)
        fn = self.function(name)
        outs = fn([*arrays, *shared, self.k], n)
        result = []
        for y, (r, c) in zip(outs, fn.out_shapes, strict=True):
            shaped = y.reshape(n, c, r).transpose(0, 2, 1) if c > 1 else y.reshape(n, r)
            result.append(shaped if batched else shaped[0])
        return result

    def ikine(self, T: ArrayLike) -> NDArray[np.float64] | list[NDArray[np.float64]]:
        """Every closed-form IK solution of a tool pose T (4, 4): shape (k, 6), k may be 0.

        For poses (n, 4, 4), a list of n such arrays. Flags (within limits, wrist
        singular) and the reason for zero solutions: :meth:`ikine_result`.
        """
        arr = np.asarray(T, dtype=np.float64)
        if arr.ndim == 3:
            batch = self.ikine_result(arr)
            return [batch[i].q for i in range(arr.shape[0])]
        q: NDArray[np.float64] = self.ikine_result(arr).q
        return q

    def ikine_result(self, T: ArrayLike) -> Any:
        """IK with flags: an ``IKResult`` for (4, 4), an ``IKBatchResult`` for (n, 4, 4)."""
        arr = np.asarray(T, dtype=np.float64)
        if arr.ndim == 3:
            return ikine_batch(self._lib, self.k, arr)
        return ikine(self._lib, self.k, arr)

    def fkine(self, q: ArrayLike) -> NDArray[np.float64]:
        """Tool pose in the world frame: (4, 4), or (n, 4, 4) for q of shape (n, 6)."""
        return self._call("fkine", ("q", q))[0]

    def frames(self, q: ArrayLike) -> NDArray[np.float64]:
        """World transforms of the DH frames 0 … 6 and of the tool: (8, 4, 4), or
        (n, 8, 4, 4) for q of shape (n, 6). Frame 0 is the base, frame i is
        ``base · A_1 ⋯ A_i``, the last is ``fkine(q)``."""
        outs = self._call("frames", ("q", q))
        return np.stack(outs, axis=-3)

    def wrist_centre(self, q: ArrayLike) -> NDArray[np.float64]:
        """Wrist centre in the world frame, m: (3,) or (n, 3)."""
        return self._call("wrist", ("q", q))[0]

    def jacob0(self, q: ArrayLike) -> NDArray[np.float64]:
        """Geometric Jacobian, world frame, rows (v, ω): (6, 6) or (n, 6, 6)."""
        return self._call("jacob0", ("q", q))[0]

    def jacob0_dot(self, q: ArrayLike, qd: ArrayLike) -> NDArray[np.float64]:
        """Time derivative of jacob0 along qd (rad/s or m/s): (6, 6) or (n, 6, 6)."""
        return self._call("jacob0_dot", ("q", q), ("qd", qd))[0]

    def rne(self, q: ArrayLike, qd: ArrayLike, qdd: ArrayLike) -> NDArray[np.float64]:
        """Inverse dynamics incl. gravity, motor inertia and friction, N·m/N: (6,) or (n, 6)."""
        return self._call("rne", ("q", q), ("qd", qd), ("qdd", qdd))[0]

    def inertia(self, q: ArrayLike) -> NDArray[np.float64]:
        """Joint-space inertia M(q) incl. G²·Jm: (6, 6) or (n, 6, 6)."""
        return self._call("inertia", ("q", q))[0]

    def coriolis(self, q: ArrayLike, qd: ArrayLike) -> NDArray[np.float64]:
        """Coriolis matrix C(q, qd) (Christoffel form): (6, 6) or (n, 6, 6)."""
        return self._call("coriolis", ("q", q), ("qd", qd))[0]

    def gravload(self, q: ArrayLike) -> NDArray[np.float64]:
        """Gravity load g(q), the torque that holds the arm still: (6,) or (n, 6)."""
        return self._call("gravload", ("q", q))[0]

    def friction(self, qd: ArrayLike) -> NDArray[np.float64]:
        """Friction torque the joints feel, -(G²·B·qd + |G|·Tc±): (6,) or (n, 6)."""
        return self._call("friction", ("qd", qd))[0]

    def accel(self, q: ArrayLike, qd: ArrayLike, tau: ArrayLike) -> NDArray[np.float64]:
        """Forward dynamics, exact friction law: qdd (6,) or (n, 6)."""
        return self._call("accel", ("q", q), ("qd", qd), ("tau", tau))[0]

    def accel_sim(self, q: ArrayLike, qd: ArrayLike, tau: ArrayLike) -> NDArray[np.float64]:
        """Forward dynamics of the FMU's simulation law (regularised friction, joint stops)."""
        return self._call("accel_sim", ("q", q), ("qd", qd), ("tau", tau))[0]

    def rk4(
        self, q: ArrayLike, qd: ArrayLike, tau: ArrayLike, h: float
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """One RK4 step of length h (s) of the simulation law; returns (q_next, qd_next)."""
        if isinstance(h, bool) or not isinstance(h, int | float) or not np.isfinite(h) or h <= 0:
            raise InputError(f"h = {h!r}: expected a finite step > 0 s")
        q1, qd1 = self._call("rk4", ("q", q), ("qd", qd), ("tau", tau),
                             shared=(np.array([float(h)]),))
        return q1, qd1


def arm_from_spec(spec: RobotSpec) -> Arm:
    """An :class:`Arm` for a spec built in code (the arm type's library is built if needed)."""
    info = ensure_library(spec.arm_type)
    return Arm(spec, info.library)


@functools.lru_cache(maxsize=16)
def cached_arm(spec: RobotSpec) -> Arm:
    """One shared :class:`Arm` per spec, for figures and views that draw many runs
    (the report, the monitor); code that changes an arm's parameters makes its own."""
    return arm_from_spec(spec)


def load_robot(name_or_path: str | Path) -> Arm:
    """Load a robot by name (``models/robots/<name>.toml``) or path, with its compiled model.

    Raises
    ------
    RobotFileError
        If the file is missing or invalid.
    CodegenError
        If generating or compiling the arm type's C fails.
    """
    return arm_from_spec(load_robot_spec(name_or_path))


def without_friction(spec: RobotSpec, *, motor: bool = True) -> RobotSpec:
    """A copy of a spec with B = Tc = 0 (and Jm = 0 unless ``motor``)."""
    joints = tuple(
        replace(j, B=0.0, Tc=(0.0, 0.0), Jm=j.Jm if motor else 0.0) for j in spec.joints
    )
    return replace(spec, joints=joints)
