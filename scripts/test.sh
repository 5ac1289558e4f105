#!/usr/bin/env bash
# Sets up what is missing (plus the layout oracle's compilers and the X server the
# editor's window test runs in), then runs every check.
source "$(dirname "$0")/setup.sh" glslang-tools spirv-tools xvfb

# atheris (coverage-guided fuzzing) where the registry has a build for this machine;
# without it the fuzz tests' atheris pass is skipped with that reason printed.
python -c "import atheris" 2>/dev/null || python -m pip install -q atheris 2>/dev/null \
    || echo "setup: atheris does not install here; its fuzz pass will be skipped"

echo "== ruff"
ruff check wgshlb tests scripts
echo "== lint-imports"
lint-imports
echo "== structure (import cycles counting every import, class and function sizes)"
python scripts/check_structure.py
echo "== pytest"
# One worker a core (pytest-xdist): 7.4 min instead of 11.5 on 2 cores.
python -m pytest -q -rs -p no:cacheprovider -n "$(nproc)" "$@"
