"""`python -m wgshlb` and the `wgshlb` command. A light module on purpose: the CLI's
imports (numpy, wgpu) take a while, and Ctrl-C during them must exit 130 quietly, so
they happen inside the try below rather than before any code of ours runs."""

from __future__ import annotations

import sys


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


_sigint_received = False


def _on_sigint(signum: int, frame: object) -> None:
    """Python's own handler, which also remembers the signal came: a Ctrl-C inside an
    extension's import can surface as an ImportError that carries no KeyboardInterrupt
    (numpy's PyCapsule_Import of datetime), and that is still the user's Ctrl-C."""
    global _sigint_received
    _sigint_received = True
    raise KeyboardInterrupt


def main() -> int:
    sys.unraisablehook = _unraisable
    try:
        import signal  # in here: a Ctrl-C during this import is caught below too

        signal.signal(signal.SIGINT, _on_sigint)
        from wgshlb.cli import main as cli_main

        code = cli_main()
    except BaseException as error:
        if not (interrupted(error) or _sigint_received):
            raise
        code = 130
    # CPython marks a KeyboardInterrupt that leaves any exec()'d string (dataclasses and
    # namedtuple exec code while modules import) as unhandled, and under `python -m` then
    # dies by SIGINT at exit although it was caught here. One exec() clears the mark.
    exec("pass")
    return code


if __name__ == "__main__":
    sys.exit(main())
