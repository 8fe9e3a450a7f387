"""The project's one exception tree.

Every error armcosim raises derives from :class:`ArmcosimError`. The gateway's
errors (``armcosim.gateway.errors``) hang below it too, so a caller can catch
everything from this project with one ``except ArmcosimError``.
"""

from __future__ import annotations

from dataclasses import dataclass


class ArmcosimError(Exception):
    """Base of every error raised by armcosim."""


@dataclass(frozen=True)
class Problem:
    """One problem found in an input file.

    Attributes
    ----------
    path:
        Where it is, as a field path such as ``joint[3].I``.
    value:
        The offending value, rendered for humans.
    expected:
        What was expected instead.
    severity:
        ``"error"`` or ``"warning"``.
    """

    path: str
    value: str
    expected: str
    severity: str = "error"

    def __str__(self) -> str:
        return f"{self.severity}: {self.path} = {self.value}: expected {self.expected}"


class RobotFileError(ArmcosimError, ValueError):
    """A robot file could not be read or failed validation.

    ``problems`` lists every error found (not only the first).
    """

    def __init__(self, source: str, problems: list[Problem]) -> None:
        self.source = source
        self.problems = problems
        lines = "\n".join(f"  {p}" for p in problems)
        super().__init__(f"{source}: {len(problems)} problem(s)\n{lines}")


class InputError(ArmcosimError, ValueError):
    """A numeric input (q, qd, tau, T, ...) has the wrong shape or is not finite."""


class CodegenError(ArmcosimError, RuntimeError):
    """Generating or compiling the C code of an arm type failed."""


class ModelEvalError(ArmcosimError, RuntimeError):
    """A generated function returned a failure code."""


class KinematicsOnlyError(ArmcosimError, ValueError):
    """Forward dynamics was asked of a robot whose mass matrix is singular.

    The robot's kinematics, inverse dynamics, inertia and gravity load are fine; the
    message names the joints that nothing resists.
    """
