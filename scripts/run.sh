#!/usr/bin/env bash
# Sets up what is missing, then renders the bundled demo scene offscreen.
source "$(dirname "$0")/setup.sh"

mkdir -p out
wgshlb render assets/scenes/demo.toml -o out/demo.png --stats
echo "the picture is at $ROOT/out/demo.png"
