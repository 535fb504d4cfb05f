#!/usr/bin/env bash
# Loop timing on real firmware beside the mock rig: servo steps per second
# while servoing and STOP key event -> first stop byte on the wire (with the
# motor thread waiting on a held reply), from the opt-in grbl-sim tests and
# the mock e2e tests. Debug builds, like the tests; quiet the machine first.
#
# Usage: scripts/bench_grbl_sim.sh PATH/TO/grbl_sim.exe   (docs/grbl.md builds it)
set -euo pipefail
cd "$(dirname "$0")/.."
sim=${1:?usage: scripts/bench_grbl_sim.sh PATH/TO/grbl_sim.exe}
[ -x "$sim" ] || { echo "bench-grbl-sim: $sim is not an executable" >&2; exit 2; }

echo "== mock rig (tests/it/console_e2e.rs)"
cargo test --quiet --test it -- --nocapture console_e2e::arm_init_servo console_e2e::invariant_2_stop_during_servo 2>&1 |
  grep -E "steps/s|latency"
echo "== grbl-sim, hardware in the loop (tests/it/grbl_real.rs)"
CTRVS_GRBL_SIM=$(realpath "$sim") cargo test --quiet --test it -- --ignored --nocapture \
  --test-threads=1 grbl_real::hil_every_law grbl_real::hil_stop_reaches_the_wire_at_once 2>&1 | grep -E "steps/s|first stop byte"
