"""The one binding module of the generated libraries: every C prototype, declared once.

In the manner of FMPy's ``fmi2``/``fmi3`` modules, each C function the Python side
calls is written down once, as its return type and argument types (:func:`prototypes`);
:class:`Library` loads ``libarmcosim_<T>.so``, reads CasADi's integer size from the
library itself (``acs_casadi_int_size``, so a CasADi built with 32-bit ``casadi_int``
is bound correctly) and hands out function objects with ``restype`` and ``argtypes``
set. :func:`check` turns a non-zero return code into a :class:`ModelEvalError` that
names the function. Nothing else in the package declares a ctypes prototype.

C sources of the functions: the generated ``armcosim_gen.c`` (``acs_<name>`` and CasADi's
``_n_in``, ``_n_out``, ``_sparsity_in``, ``_sparsity_out``, ``_work`` helpers),
``models/csrc/acs_eval.c``, ``ik.c``, ``cartesian.c``, ``servo.c``, ``plant.c`` and
``drive.c``; and, in its own arm-independent ``libarmcosim_planner.so``
(:func:`planner_prototypes`), ``planner.c``.
"""

from __future__ import annotations

import ctypes
import re
from pathlib import Path
from typing import Any

from .errors import ModelEvalError

CType = Any  # a ctypes type (c_int, POINTER(c_double), ...) or None for void

_DOUBLE_P = ctypes.POINTER(ctypes.c_double)
_DOUBLE_PP = ctypes.POINTER(_DOUBLE_P)
_INT_P = ctypes.POINTER(ctypes.c_int)
_LONG_P = ctypes.POINTER(ctypes.c_long)
_VOID_P = ctypes.c_void_p

_CASADI_INT = {4: ctypes.c_int32, 8: ctypes.c_int64}

# acs_<name>_<helper>: CasADi's companions of every generated function
_HELPER = re.compile(r"^(acs_\w+?)(_n_in|_n_out|_sparsity_in|_sparsity_out|_work)?$")


def prototypes(casadi_int: CType) -> dict[str, tuple[CType, list[CType]]]:
    """``{name: (restype, argtypes)}`` of the hand-written C entry points, for a library
    whose ``casadi_int`` is ``casadi_int``.

    Pointers the hot loops pass as prebuilt ``c_void_p`` (the servo's struct and NumPy
    buffers, the IK workspace) are declared ``c_void_p``: the C side's types are in the
    comments of ``models/csrc/*.h``.
    """
    ci_p = ctypes.POINTER(casadi_int)
    return {
        "acs_casadi_int_size": (ctypes.c_int, []),
        # int acs_eval_batch(acs_fn f, long n, int n_in, const double *const *in,
        #   const long *in_stride, int n_out, double *const *out, const long *out_stride,
        #   const double **arg, double **res, casadi_int *iw, double *w, long *failed)
        "acs_eval_batch": (ctypes.c_int, [_VOID_P, ctypes.c_long, ctypes.c_int, _DOUBLE_PP,
                                          _LONG_P, ctypes.c_int, _DOUBLE_PP, _LONG_P,
                                          _DOUBLE_PP, _DOUBLE_PP, ci_p, _DOUBLE_P, _LONG_P]),
        # IK (ik.h)
        "acs_ikine": (ctypes.c_int, [_DOUBLE_P, _DOUBLE_P, _DOUBLE_P, _INT_P, _INT_P]),
        "acs_ikine_ws": (ctypes.c_int, [_VOID_P]),
        "acs_ikine_ws_layout": (None, [_LONG_P]),
        "acs_ikine_batch": (ctypes.c_int, [ctypes.c_long, _DOUBLE_P, _DOUBLE_P, _DOUBLE_P,
                                           _INT_P, _INT_P, _INT_P]),
        "acs_ikine_constants": (None, [_INT_P, _INT_P, _INT_P]),
        "acs_ikine_reason_name": (ctypes.c_char_p, [ctypes.c_int]),
        # Cartesian lines (cartesian.h): the line is an acs_cart_line, passed as c_void_p
        # int acs_cart_plan(acs_cart_line *line, const double *k, const double *q_start,
        #   const double *T1, double duration, double sigma_min, const double *revolute,
        #   double *s_fail, double *detail)
        "acs_cart_plan": (ctypes.c_int, [_VOID_P, _DOUBLE_P, _DOUBLE_P, _DOUBLE_P,
                                         ctypes.c_double, ctypes.c_double, _DOUBLE_P,
                                         _DOUBLE_P, _DOUBLE_P]),
        # void acs_cart_pose(const acs_cart_line *line, double s, double *T)
        "acs_cart_pose": (None, [_VOID_P, ctypes.c_double, _DOUBLE_P]),
        # void acs_cart_scaling(const acs_cart_line *line, double t, double *out)
        "acs_cart_scaling": (None, [_VOID_P, ctypes.c_double, _DOUBLE_P]),
        # int acs_cart_eval(const acs_cart_line *line, const double *k, long n_t,
        #   const double *t, double *q, double *qd, double *qdd, double *s_fail)
        "acs_cart_eval": (ctypes.c_int, [_VOID_P, _DOUBLE_P, ctypes.c_long, _DOUBLE_P,
                                         _DOUBLE_P, _DOUBLE_P, _DOUBLE_P, _DOUBLE_P]),
        "acs_cart_line_size": (ctypes.c_long, []),
        # servo (servo.h)
        "acs_servo_abi": (ctypes.c_int, []),
        "acs_servo_reset": (None, [_VOID_P]),
        "acs_servo_step": (ctypes.c_int, [_VOID_P] * 8),
        "acs_servo_limits": (ctypes.c_int, [_VOID_P] * 4),
        # plant (plant.h): int acs_plant_step(const double *k, double *x,
        #   const double *tau, const double *h, int n, double *qdd)
        "acs_plant_step": (ctypes.c_int, [_VOID_P, _VOID_P, _VOID_P, _VOID_P, ctypes.c_int,
                                          _VOID_P]),
        # int acs_plant_period(const acs_plant *p): acs_plant_step's arguments in a struct
        "acs_plant_period": (ctypes.c_int, [_VOID_P]),
        # a simulated drive's SYNC (drive.h): int acs_drive_sync(acs_drive *d,
        #   long long sync_count, int periods, int *sent, unsigned int *due_mask)
        "acs_drive_abi": (ctypes.c_int, []),
        "acs_drive_layout": (None, [_LONG_P]),
        "acs_drive_sync": (ctypes.c_int, [_VOID_P, ctypes.c_longlong, ctypes.c_int, _VOID_P,
                                          _VOID_P]),
    }


def planner_prototypes() -> dict[str, tuple[CType, list[CType]]]:
    """``{name: (restype, argtypes)}`` of the path planner (``models/csrc/planner.h``),
    the entry points of ``libarmcosim_planner.so``. Planning and sampling take a whole
    path or grid per call; the interpolator's two take addresses (``c_void_p``), one call
    per path interval and one per servo step (unchecked, prebuilt arguments)."""
    c_int, c_long, c_double = ctypes.c_int, ctypes.c_long, ctypes.c_double
    return {
        "acs_plan_abi": (c_int, []),
        # int acs_plan_via_velocities(int method, long p, int n, const double *pr,
        #   const double *h, double *vel, double *work)
        "acs_plan_via_velocities": (c_int, [c_int, c_long, c_int, _DOUBLE_P, _DOUBLE_P,
                                            _DOUBLE_P, _DOUBLE_P]),
        # void acs_plan_via_accelerations(long p, int n, const double *vel, const double *h,
        #   double *acc)
        "acs_plan_via_accelerations": (None, [c_long, c_int, _DOUBLE_P, _DOUBLE_P, _DOUBLE_P]),
        # int acs_plan_pieces(int degree, long p, int n, const double *pr, const double *h,
        #   const double *vel, const double *acc, double *c)
        "acs_plan_pieces": (c_int, [c_int, c_long, c_int, _DOUBLE_P, _DOUBLE_P, _DOUBLE_P,
                                    _DOUBLE_P, _DOUBLE_P]),
        # void acs_path_eval(long n_pieces, int n_coef, int n, const double *starts,
        #   const double *c, long n_t, const double *t, double *q, double *qd, double *qdd)
        "acs_path_eval": (None, [c_long, c_int, c_int, _DOUBLE_P, _DOUBLE_P, c_long,
                                 _DOUBLE_P, _DOUBLE_P, _DOUBLE_P, _DOUBLE_P]),
        # double acs_path_grid(double duration, double rate, int *exact)
        "acs_path_grid": (c_double, [c_double, c_double, _INT_P]),
        # double acs_path_grid_time(double n_samples, double rate, double duration, double k)
        "acs_path_grid_time": (c_double, [c_double, c_double, c_double, c_double]),
        # void acs_path_grid_times(long n_samples, double rate, double duration, double *t)
        "acs_path_grid_times": (None, [c_long, c_double, c_double, _DOUBLE_P]),
        # int acs_lspb_plan(int n, const double *q0, const double *qf, const double *vmax,
        #   const double *amax, double duration, int synchronise, double *t_min, double *v,
        #   double *tb, double *tj, double *total, int *slowest)
        "acs_lspb_plan": (c_int, [c_int, *[_DOUBLE_P] * 4, c_double, c_int, *[_DOUBLE_P] * 5,
                                  _INT_P]),
        # void acs_lspb_eval(int n, const double *q0, const double *qf, const double *amax,
        #   const double *v, const double *tb, const double *tj, long n_t, const double *t,
        #   double *q, double *qd, double *qdd)
        "acs_lspb_eval": (None, [c_int, *[_DOUBLE_P] * 6, c_long, *[_DOUBLE_P] * 4]),
        # the interpolator's, at the path and the servo rate: addresses as c_void_p
        # void acs_interp_coeffs(int n, double h, const double *node, double *coef)
        "acs_interp_coeffs": (None, [c_int, c_double, _VOID_P, _VOID_P]),
        # void acs_interp_eval(int n, const double *coef, double s, double *out)
        "acs_interp_eval": (None, [c_int, _VOID_P, c_double, _VOID_P]),
    }


def generated_prototype(helper: str | None, casadi_int: CType) -> tuple[CType, list[CType]]:
    """Prototype of a CasADi-generated ``acs_<name>`` (``helper`` None) or of one of its
    helpers (``"_n_in"``, ``"_n_out"``, ``"_sparsity_in"``, ``"_sparsity_out"``,
    ``"_work"``), as CasADi's code generator writes them."""
    ci_p = ctypes.POINTER(casadi_int)
    return {
        # int f(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w,
        #       int mem)
        None: (ctypes.c_int, [_DOUBLE_PP, _DOUBLE_PP, ci_p, _DOUBLE_P, ctypes.c_int]),
        "_n_in": (casadi_int, []),
        "_n_out": (casadi_int, []),
        "_sparsity_in": (ci_p, [casadi_int]),
        "_sparsity_out": (ci_p, [casadi_int]),
        # int f_work(casadi_int *sz_arg, casadi_int* sz_res, casadi_int *sz_iw,
        #            casadi_int *sz_w)
        "_work": (ctypes.c_int, [ci_p, ci_p, ci_p, ci_p]),
    }[helper]


class Library:
    """A loaded ``libarmcosim_<T>.so`` (or, with ``planner=True``, the arm-independent
    ``libarmcosim_planner.so``) with typed entry points.

    Attributes
    ----------
    path:
        The shared library.
    casadi_int:
        The ctypes type of the library's ``casadi_int`` (read from the library; ``None``
        for the planner library, which has no CasADi code).
    """

    def __init__(self, path: Path | str, *, planner: bool = False) -> None:
        self.path = Path(path)
        try:
            self.cdll = ctypes.CDLL(str(self.path))
        except OSError as err:
            raise ModelEvalError(f"cannot load {self.path}: {err}") from err
        self.planner = planner
        #: per-library caches of the bindings built on it (e.g. the IK workspace)
        self.cache: dict[str, Any] = {}
        if planner:
            self.casadi_int: CType = None
            self._table = planner_prototypes()
            return
        size = self._raw("acs_casadi_int_size")
        size.restype, size.argtypes = ctypes.c_int, []
        n = int(size())
        if n not in _CASADI_INT:
            raise ModelEvalError(f"{self.path}: casadi_int has {n} bytes, expected 4 or 8")
        self.casadi_int = _CASADI_INT[n]
        self._table = prototypes(self.casadi_int)

    def _raw(self, name: str) -> Any:
        try:
            # a function object of our own (cdll[...] is not cached): types set here
            # cannot be changed by other code that binds the same symbol
            return self.cdll[name]
        except AttributeError as err:
            raise ModelEvalError(f"{self.path.name} has no function {name} (rebuild the "
                                 f"library)") from err

    def declared(self) -> list[str]:
        """The hand-written entry points this module declares (for the binding test)."""
        return sorted(self._table)

    def function(self, name: str, *, checked: bool = True) -> Any:
        """The C function ``name`` with its declared ``restype`` and ``argtypes``.

        With ``checked=False`` the declared ``argtypes`` are left off: for the per-step
        calls (servo, one-pose IK, one-sample evaluation) whose callers pass prebuilt
        ``c_void_p`` and pointer arrays, where ctypes' per-argument conversion would
        cost more than the C (8 arguments: +0.95 µs on a 3.4 µs servo step, measured).
        The prototype is still the one declared here, and tested against the headers.

        Raises
        ------
        ModelEvalError
            If the library lacks it, or it is not declared in this module.
        """
        restype, argtypes = self._prototype(name)
        fn = self._raw(name)
        fn.restype = restype
        if checked:
            fn.argtypes = argtypes
        return fn

    def arity(self, name: str) -> int:
        """The number of arguments declared for ``name``."""
        return len(self._prototype(name)[1])

    def _prototype(self, name: str) -> tuple[CType, list[CType]]:
        """``(restype, argtypes)`` declared for ``name``: a hand-written entry point of
        :func:`prototypes`, or a generated function or one of its CasADi helpers."""
        if name in self._table:
            return self._table[name]
        m = _HELPER.match(name)
        if m is None or self.planner:
            raise ModelEvalError(f"{name} is not a function of the generated libraries")
        return generated_prototype(m.group(2), self.casadi_int)


def doubles(a: Any) -> Any:
    """``double *`` to the data of the C-contiguous float64 NumPy array ``a`` (the caller
    keeps ``a`` alive for the call)."""
    return a.ctypes.data_as(_DOUBLE_P)


def pointer_arg(address: int) -> Any:
    """The pointer ``address`` as a prebuilt argument of an unchecked per-step call.

    A ``byref`` of a ``c_char`` placed at ``address``: ctypes hands a ``byref`` to the
    call as it is, while a ``c_void_p`` argument goes through its type's conversion
    on every call (about twice the cost per argument, measured on an 8-pointer call).
    Nothing is read or written through the ``c_char``; the caller keeps the memory
    alive as long as the argument.
    """
    return ctypes.byref(ctypes.c_char.from_address(address))


def check(rc: int, name: str, detail: str = "") -> None:
    """Raise :class:`ModelEvalError` naming ``name`` if its return code ``rc`` is not 0."""
    if rc != 0:
        raise ModelEvalError(f"{name} returned {rc}, expected 0{detail}")
