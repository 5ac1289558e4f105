#!/usr/bin/env bash
# Sets up what is missing (plus the layout oracle's compilers), then runs every check.
source "$(dirname "$0")/setup.sh" glslang-tools spirv-tools

echo "== ruff"
ruff check wgshlb tests scripts
echo "== pytest"
python -m pytest -q -p no:cacheprovider "$@"
