"""`python -m wgshlb` and the `wgshlb` command. A light module on purpose: the CLI's
imports (numpy, wgpu) take a while, and Ctrl-C during them must exit 130 quietly, so
they happen inside the try below (wgshlb/interrupts.py; README, "Command line")."""

from __future__ import annotations

import sys


def main() -> int:
    try:
        from wgshlb import interrupts  # in here: a Ctrl-C during any import is caught below

        interrupts.install()
        from wgshlb.cli import main as cli_main

        code = cli_main()
    except BaseException as error:
        from wgshlb.interrupts import ctrl_c  # imported again if a Ctrl-C stopped that

        if not ctrl_c(error):
            raise
        code = 130
    # CPython marks a KeyboardInterrupt that leaves any exec()'d string (dataclasses and
    # namedtuple exec code while modules import) as unhandled, and under `python -m` then
    # dies by SIGINT at exit although it was caught here. One exec() clears the mark.
    exec("pass")
    return code


if __name__ == "__main__":
    sys.exit(main())
