"""Arm backends, chosen by name from one registry (like ``can.Bus(interface=...)``).

``open_backend("fmu", spec=..., period=...)`` imports the backend's module only
when it is asked for, so a missing optional dependency affects only that backend.
"""

from __future__ import annotations

import importlib
from typing import Any

from ..errors import BackendNotAvailableError
from .base import ArmBackend, JointState

#: name -> (module, class)
BACKENDS: dict[str, tuple[str, str]] = {
    "sim": ("armcosim.gateway.backends.sim", "SimBackend"),
    "fmu": ("armcosim.gateway.backends.fmu", "FmuBackend"),
    "canopen": ("armcosim.gateway.backends.canopen", "CanopenBackend"),
    "canopen-sim": ("armcosim.gateway.backends.canopen_sim", "CanopenSimBackend"),
}

__all__ = ["BACKENDS", "ArmBackend", "JointState", "backend_class", "open_backend"]


def backend_class(name: str) -> type[ArmBackend]:
    """The class registered under ``name``; ``BackendNotAvailableError`` if none."""
    try:
        module_name, class_name = BACKENDS[name]
    except KeyError as err:
        raise BackendNotAvailableError(
            f"backend {name!r} is not registered (available: {', '.join(sorted(BACKENDS))})"
        ) from err
    try:
        module = importlib.import_module(module_name)
    except ImportError as err:
        raise BackendNotAvailableError(f"backend {name!r} cannot be loaded: {err}") from err
    cls: type[ArmBackend] = getattr(module, class_name)
    return cls


def open_backend(name: str, **config: Any) -> ArmBackend:
    """Open the backend ``name`` with its keyword configuration."""
    return backend_class(name)(**config)
