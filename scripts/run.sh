#!/usr/bin/env bash
# Sets up what is missing, then checks the shipped shaders and prints their layouts.
source "$(dirname "$0")/setup.sh"

wgshlb check assets/shaders
for shader in assets/shaders/*.shlb; do
    echo
    wgshlb layout "$shader"
done
