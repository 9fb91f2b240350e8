#!/usr/bin/env bash
# Set up a fresh virtual environment, install the project from a wheel build with every extra,
# and run the checks: ruff, the import layers, the test suite. This is the README's test
# command and what CI runs (.ci/run).
set -euo pipefail
cd "$(dirname "$0")/.."
# System packages: OSMesa, Xvfb, the AVR toolchain and simavr. Installed when missing and we
# may (root).
bash scripts/system_packages.sh --dev
VENV="${BALLBEAM_VENV:-.venv}"
python3 -m venv "$VENV"
# shellcheck disable=SC1091
. "$VENV/bin/activate"
python -m pip install --quiet --upgrade pip
# A regular (non-editable) install: the package and its assets come from the built wheel,
# exactly as users get them. torch is pinned in the "rl" extra (see pyproject.toml).
python -m pip install --quiet ".[all]"
ruff check .
# The layers import only downward (contracts in pyproject.toml), checked on the installed wheel.
lint-imports --no-cache
# The tests must exercise the installed wheel, not the checkout's source folders.
(cd / && python -c "import ballbeam_env, controllers, ballbeam_apps, sys; \
[sys.exit(f'{m.__name__} imported from {m.__file__}, not site-packages') \
 for m in (ballbeam_env, controllers, ballbeam_apps) if 'site-packages' not in m.__file__]")
# `pytest` (not `python -m pytest`) keeps the checkout's root off sys.path.
pytest -p no:cacheprovider "$@"
