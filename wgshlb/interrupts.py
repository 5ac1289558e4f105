"""Ctrl-C ends a command quietly with exit 130 wherever it lands, start-up included: the
SIGINT handler, the hook for an interrupt Python cannot raise, and the test for one that
another exception carries (README, "Command line"). Imports nothing of wgshlb's, so the
entry point (`__main__.py`) installs it before the heavy imports."""

from __future__ import annotations

import signal
import sys

_sigint_received = False


def interrupted(error: BaseException) -> bool:
    """Whether Ctrl-C caused `error`: extension modules (numpy's) turn a KeyboardInterrupt
    during their import into an ImportError whose cause or context it is."""
    seen: set[int] = set()
    current: BaseException | None = error
    while current is not None and id(current) not in seen:
        if isinstance(current, KeyboardInterrupt):
            return True
        seen.add(id(current))
        current = current.__cause__ or current.__context__
    return False


def ctrl_c(error: BaseException) -> bool:
    """Whether `error` ends the command as a Ctrl-C: caused by one, or raised after a SIGINT
    came (an ImportError that carries none: numpy's PyCapsule_Import of datetime)."""
    return interrupted(error) or _sigint_received


def _unraisable(info: sys.UnraisableHookArgs) -> None:
    """A Ctrl-C that lands in code Python cannot raise from (a weakref callback, a cffi
    callback of wgpu's) would be printed as a traceback and lost: deliver it to the main
    thread again instead, once this hook has returned (from another thread, a moment
    later: raised in the hook it would be lost again), where it ends the command quietly."""
    if isinstance(info.exc_value, KeyboardInterrupt):
        import _thread
        import threading

        threading.Timer(0.01, _thread.interrupt_main).start()
    else:
        sys.__unraisablehook__(info)


def _on_sigint(signum: int, frame: object) -> None:
    """Python's own handler, which also remembers the signal came (see `ctrl_c`)."""
    global _sigint_received
    _sigint_received = True
    raise KeyboardInterrupt


def install() -> None:
    """The hook and the handler, for the rest of the process."""
    sys.unraisablehook = _unraisable
    signal.signal(signal.SIGINT, _on_sigint)
