#!/usr/bin/env bash
# Runs every test of the workspace: creates .venv with the pinned fmpy and libcosimpy on
# first use, or when tests/requirements.txt changes (the cross-checks fail, not skip,
# without them), then `cargo test --workspace`.
set -euo pipefail
cd "$(dirname "$0")/.."
venv=.venv
# (Re)install when the pinned requirements changed since the venv was made.
if ! cmp -s tests/requirements.txt "$venv/requirements.txt"; then
    [ -x "$venv/bin/python" ] || python3 -m venv "$venv"
    "$venv/bin/pip" install --quiet --disable-pip-version-check -r tests/requirements.txt
    cp tests/requirements.txt "$venv/requirements.txt"
fi
export KITEFMU_PYTHON="$PWD/$venv/bin/python"
cargo test --workspace "$@"
