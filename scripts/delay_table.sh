#!/usr/bin/env bash
# The README's delay tables (like the paper's Fig. 6 comparison): the default closed loop
# at each plant delay, compensation on and off, with the controller told the true delay
# (and no delay search), with tau_hat left at 0.18 s, and with tau_hat left at 0.18 s
# under a Jacobi master.
# Each cell: RMS / max cross-track [deg] after 10 s of 60 s, or the crash time; with
# tau_hat 0.18 s also the delay the controller uses at the end.
cd "$(dirname "$0")/.." && cargo run --release -q -p harness -- package >/dev/null 2>&1
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT

# One run: prints "RMS / max" or "crash at T s", then the final controller.delay.
cell() {
  local text delay
  text=$(./target/release/harness simulate "$@" -o "$out/run.csv" 2>/dev/null)
  delay=$(awk -F, 'NR == 1 { for (i = 1; i <= NF; i++) if ($i == "controller.delay") c = i }
                   END { printf "%.2f", $c }' "$out/run.csv")
  if echo "$text" | grep -q "discarded"; then
    printf "crash at %.2f s|%s" "$(echo "$text" | sed -n 's/.*discarded the step at t = \([0-9.]*\) s.*/\1/p')" "$delay"
  else
    printf "%s / %s|%s" "$(echo "$text" | sed -n 's/.*RMS \([0-9.]*\) deg.*/\1/p')" \
      "$(echo "$text" | sed -n 's/.*max \([0-9.]*\) deg.*/\1/p')" "$delay"
  fi
}

echo "| plant tau [s] | told tau_hat = tau, no search | same, no compensation | tau_hat 0.18 s | delay found [s] | same, no compensation | Jacobi, tau_hat 0.18 s | delay found [s] | same, no compensation |"
echo "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"
for tau in 0 0.09 0.18 0.27 0.36; do
  told=$(cell --param plant.tau=$tau --param controller.tau_hat=$tau --param controller.delay_search=false)
  told_off=$(cell --param plant.tau=$tau --param controller.tau_hat=$tau --param controller.delay_search=false --param controller.delay_compensation=false)
  fixed=$(cell --param plant.tau=$tau)
  fixed_off=$(cell --param plant.tau=$tau --param controller.delay_compensation=false)
  jacobi=$(cell --jacobi --param plant.tau=$tau)
  jacobi_off=$(cell --jacobi --param plant.tau=$tau --param controller.delay_compensation=false)
  echo "| $tau | ${told%|*} | ${told_off%|*} | ${fixed%|*} | ${fixed#*|} | ${fixed_off%|*} | ${jacobi%|*} | ${jacobi#*|} | ${jacobi_off%|*} |"
done
