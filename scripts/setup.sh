#!/usr/bin/env bash
# One command: system GL packages (and Xvfb + xdotool for the viewer tests) when missing,
# a virtual environment with tlight and its test tools, then a render of the default scene
# (out/cornell.exr + .png).
set -euo pipefail
cd "$(dirname "$0")/.."

need=()
ldconfig -p | grep -q 'libEGL_mesa.so' || need+=(libegl1 libegl-mesa0)
ldconfig -p | grep -q 'libGLX_mesa.so' || need+=(libgl1 libglx-mesa0)
[ -e /usr/lib/x86_64-linux-gnu/dri/swrast_dri.so ] || ls /usr/lib/*/dri/swrast_dri.so >/dev/null 2>&1 \
    || need+=(libgl1-mesa-dri)
ldconfig -p | grep -q 'libOSMesa.so' || need+=(libosmesa6)
command -v Xvfb >/dev/null || need+=(xvfb)
command -v xdotool >/dev/null || need+=(xdotool)
command -v exrheader >/dev/null || need+=(openexr)  # the EXR layout test reads headers with it
if [ ${#need[@]} -gt 0 ]; then
    echo "setup: installing system packages: ${need[*]}"
    sudo=""; [ "$(id -u)" -eq 0 ] || sudo="sudo"
    $sudo apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq "${need[@]}" >/dev/null
fi

python3 -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip
.venv/bin/python -m pip install -q -e ".[test,bench]"
# The OIDN peer of `tlight bench` is optional: the bench reports without it.
.venv/bin/python -m pip install -q -e ".[peer]" || echo "setup: pyoidn unavailable; tlight bench runs without the OIDN peer"

if [ "${1:-}" != "--no-render" ]; then
    .venv/bin/tlight render assets/scenes/cornell.toml -o out/cornell.exr --frames 16
fi
