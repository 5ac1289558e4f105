"""`python -m wgshlb.cli`: the command line without the entry point's Ctrl-C handling
(wgshlb/__main__.py has it)."""

import sys

from wgshlb.cli import main

sys.exit(main())
