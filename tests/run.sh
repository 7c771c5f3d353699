#!/usr/bin/env bash
# Runs every test of the workspace: creates .venv with the pinned fmpy and libcosimpy on
# first use, or when tests/requirements.txt changes (the cross-checks fail, not skip,
# without them), then the tests in two cargo invocations:
#
#   1. everything that does not run on the wall clock: `cargo test --workspace` without
#      the two real-time test binaries of kitefmu-tests (that is, the other crates, then
#      kitefmu-tests' library and its other test binaries, listed from tests/Cargo.toml,
#      so a new one is included; kitefmu-tests has no doc tests);
#   2. "real-time tests": `--test device_sim --test hardware --test monitor` (a
#      device-simulator thread ticking at 100 Hz over a pty, paced steps, real-time flights,
#      the live monitor's page in headless Chromium), under their own
#      heading, so that a run on a slow or loaded machine is recognisable. They assert no
#      wall-clock timing (the device's clock, the adapter's own ages, counts and orders);
#      `harness bench` measures the timing.
#
# Arguments go to every invocation (e.g. --release, or `-- --nocapture`). Together they run
# the same tests as `cargo test --workspace`.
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

# The test binaries of kitefmu-tests ([[test]] names in tests/Cargo.toml), less the
# real-time ones.
real_time=(device_sim hardware monitor)
others=()
while read -r name; do
    [[ " ${real_time[*]} " == *" $name "* ]] || others+=(--test "$name")
done < <(sed -n '/^\[\[test\]\]/,/^name/ s/^name = "\(.*\)"/\1/p' tests/Cargo.toml)

echo "== tests (not on the wall clock) =="
cargo test --workspace --exclude kitefmu-tests "$@"
cargo test -p kitefmu-tests --lib "${others[@]}" "$@"
echo "== real-time tests (device simulator, hardware adapter, real-time flights, the live monitor) =="
cargo test -p kitefmu-tests --test device_sim --test hardware --test monitor "$@"
