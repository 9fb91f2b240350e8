#!/usr/bin/env bash
# The Debian packages the project needs. By default the benchmark's: libosmesa6 (headless
# OpenGL for the videos). With --dev also those of the tests and tools: xvfb (a virtual X
# display: the test of render_mode="human"), gcc-avr, avr-libc, binutils-avr and simavr
# (ballbeam export-c's AVR build, its avr-size and cycle checks). Installs the missing ones
# when run as root with apt-get; otherwise prints the command to run and exits 1 if any is
# missing.
set -euo pipefail
PACKAGES=(libosmesa6)
case "${1:-}" in
    "") ;;
    --dev) PACKAGES+=(xvfb gcc-avr avr-libc binutils-avr simavr) ;;
    *) echo "usage: $0 [--dev]  (got '$1'; --dev adds the test and export-c packages)" >&2; exit 2 ;;
esac
if ! command -v dpkg-query >/dev/null; then
    echo "not a Debian system: install OSMesa yourself for headless videos" >&2
    exit 0
fi
missing=()
for pkg in "${PACKAGES[@]}"; do
    dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" \
        || missing+=("$pkg")
done
if [ ${#missing[@]} -eq 0 ]; then
    exit 0
fi
if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo "installing system packages: ${missing[*]}"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${missing[@]}" >/dev/null
else
    echo "missing system packages: ${missing[*]}; run: sudo apt-get install -y ${missing[*]}" >&2
    exit 1
fi
