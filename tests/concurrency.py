"""Running a check in several threads at once, for the thread-safety tests."""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence


def run_together(check: Callable[[int], str | None], args: Sequence[int],
                 timeout: float = 60.0) -> None:
    """Start ``check(a)`` for every ``a`` in its own thread, all released at once.

    Each call returns None when all was well, or a message; the test fails with the
    messages, or if a thread is still running after ``timeout`` s.
    """
    start = threading.Barrier(len(args))
    errors: list[str] = []

    def body(a: int) -> None:
        start.wait()
        message = check(a)
        if message is not None:
            errors.append(message)

    threads = [threading.Thread(target=body, args=(a,)) for a in args]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=timeout)
    assert not any(t.is_alive() for t in threads), "a thread did not finish"
    assert not errors, errors[:3]
