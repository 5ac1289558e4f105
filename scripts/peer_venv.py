"""A benchmark's peer (pygfx, Embree) in a virtual environment of its own,
`.bench-venv/NAME`, made and filled with pip the first time it is needed: the project's
venv never holds a peer. `ensure_venv` answers the venv's python, or one sentence saying
why there is none (a benchmark reports it and goes on)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
INSTALL_TIMEOUT_S = 1200


def last_line(text: str) -> str:
    """The last line of a tool's output that says something (pip's WARNINGs do not)."""
    lines = [line.strip() for line in text.splitlines()
             if line.strip() and not line.lstrip().startswith("WARNING:")]
    return lines[-1] if lines else "no output"


def importable(python: Path, modules: str) -> bool:
    """Whether `python` imports `modules` ("a, b.c")."""
    if not python.exists():
        return False
    try:
        done = subprocess.run([str(python), "-c", f"import {modules}"], capture_output=True,
                              timeout=300, check=False)
    except (OSError, subprocess.SubprocessError):
        return False
    return done.returncode == 0


def ensure_venv(name: str, packages: list[str], modules: str,
                log: Callable[[str], None]) -> Path | str:
    """The python of `.bench-venv/NAME`, with `packages` installed the first time, once it
    imports `modules`; or why not."""
    venv = ROOT / ".bench-venv" / name
    python = venv / "bin" / "python"
    if importable(python, modules):
        return python
    base = shutil.which("python3") or sys.executable
    log(f"creating {venv.relative_to(ROOT)} ...")
    try:
        made = subprocess.run([base, "-m", "venv", "--clear", str(venv)], capture_output=True,
                              text=True, timeout=300, check=False)
    except (OSError, subprocess.SubprocessError) as error:
        return f"could not create the {name} venv: {error}."
    if made.returncode != 0:
        return f"could not create the {name} venv: {last_line(made.stderr + made.stdout)}."
    log(f"installing {' and '.join(packages)} with pip (once) ...")
    start = time.perf_counter()
    try:
        pip = subprocess.run([str(python), "-m", "pip", "install", "--quiet", *packages],
                             capture_output=True, text=True, timeout=INSTALL_TIMEOUT_S,
                             check=False)
    except (OSError, subprocess.SubprocessError) as error:
        return f"pip install {' '.join(packages)} failed: {error}."
    if pip.returncode != 0:
        return f"pip install {' '.join(packages)} failed: {last_line(pip.stderr + pip.stdout)}."
    if not importable(python, modules):
        return f"{packages[0]} was installed but cannot be imported in the {name} venv."
    log(f"installed {' and '.join(packages)} in {time.perf_counter() - start:.0f} s")
    return python


def run_worker(name: str, command: list[str], timeout: float) -> dict | str:
    """Run a worker in a peer's venv (the project's PYTHONPATH kept out): the last JSON
    line it printed, when that says `"ok": true`; else why not."""
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)
    try:
        done = subprocess.run(command, capture_output=True, text=True, env=env,
                              timeout=timeout, check=False)
    except subprocess.TimeoutExpired:
        return f"the {name} worker ran past {timeout:g} s."
    lines = [line for line in done.stdout.splitlines() if line.startswith("{")]
    if not lines:
        return (f"the {name} worker exited {done.returncode} without a result: "
                f"{last_line(done.stderr)}.")
    report = json.loads(lines[-1])
    if not report.get("ok"):
        return str(report.get("error", f"the {name} worker failed."))
    return report
