#!/usr/bin/env bash
# The README's delay table (like the paper's Fig. 6 comparison): the default closed
# loop at each delay, with the controller told the true delay, compensation on and off.
cd "$(dirname "$0")/.." && cargo run --release -q -p harness -- package >/dev/null
echo "| tau [s] | compensation | RMS [deg] | max [deg] | crash |"
echo "| --- | --- | --- | --- | --- |"
for tau in 0 0.09 0.18 0.27 0.36; do for comp in true false; do
  out=$(./target/release/harness simulate --param plant.tau=$tau --param controller.tau_hat=$tau --param controller.delay_compensation=$comp -o /tmp/t.csv 2>/dev/null)
  if echo "$out" | grep -q "discarded"; then
    t=$(echo "$out" | sed -n 's/.*discarded the step at t = \([0-9.]*\) s.*/\1/p')
    printf "| %s | %s | - | - | at %.2f s |\n" $tau $([ $comp = true ] && echo on || echo off) $t
  else
    rms=$(echo "$out" | sed -n 's/.*RMS \([0-9.]*\) deg.*/\1/p'); max=$(echo "$out" | sed -n 's/.*max \([0-9.]*\) deg.*/\1/p')
    printf "| %s | %s | %s | %s | no |\n" $tau $([ $comp = true ] && echo on || echo off) $rms $max
  fi
done; done
