# Sourced by run.sh and test.sh: installs what is missing, then activates the venv.
# Usage: source scripts/setup.sh [DEBIAN_PACKAGE ...]   (extra Debian packages to ensure)
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$ROOT/.venv"
PYTHON="${PYTHON:-python3}"

missing=()
# EGL and Mesa's GL driver: the OpenGL backend and the layout comparison (no display needed).
for package in mesa-vulkan-drivers libvulkan1 libegl1 libegl-mesa0 libgl1-mesa-dri "$@"; do
    dpkg-query -W -f='${Status}' "$package" 2>/dev/null | grep -q "install ok installed" \
        || missing+=("$package")
done
if ((${#missing[@]})); then
    if [ "$(id -u)" -eq 0 ]; then
        echo "setup: installing Debian packages: ${missing[*]}"
        export DEBIAN_FRONTEND=noninteractive
        apt-get update -qq
        apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
    else
        echo "setup: missing Debian packages: ${missing[*]}" >&2
        echo "setup: run as root, or: sudo apt-get install ${missing[*]}" >&2
        exit 1
    fi
fi

if [ ! -x "$VENV/bin/python" ]; then
    echo "setup: creating the virtual environment in .venv"
    "$PYTHON" -m venv "$VENV"
fi
# Reinstall only when the project's dependencies (or this script) changed.
stamp="$VENV/.wgshlb-installed"
want="$(cat "$ROOT/pyproject.toml" "${BASH_SOURCE[0]}" | sha256sum | cut -d' ' -f1)"
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
    echo "setup: installing wgshlb and its dependencies into .venv"
    "$VENV/bin/python" -m pip install -q --upgrade pip
    # compat: a plain path in a .pth file. The default editable finder imports modules
    # while the interpreter starts, where a Ctrl-C would print "Fatal Python error".
    "$VENV/bin/python" -m pip install -q -e "$ROOT[test,bench]" \
        --config-settings editable_mode=compat
    echo "$want" > "$stamp"
fi

export PATH="$VENV/bin:$PATH"
cd "$ROOT"
