#!/usr/bin/env bash
# Runs every test of the workspace: creates .venv with the pinned fmpy on first use
# (the fmpy cross-checks fail, not skip, without it), then `cargo test --workspace`.
set -euo pipefail
cd "$(dirname "$0")/.."
venv=.venv
if ! "$venv/bin/python" -c "import fmpy" 2>/dev/null; then
    python3 -m venv "$venv"
    "$venv/bin/pip" install --quiet --disable-pip-version-check -r tests/requirements.txt
fi
export KITEFMU_PYTHON="$PWD/$venv/bin/python"
cargo test --workspace "$@"
