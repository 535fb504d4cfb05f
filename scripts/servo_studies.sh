#!/usr/bin/env bash
# Regenerates the tables and plots of docs/servo.md (issue #11):
#   scripts/servo_studies.sh [OUT]     (default OUT = target/servo-studies)
# Release build, geometry only, 100 runs per law, default config:
#   - confined, noise, singular3 for seeds 1-5 (one JSON line each, plus
#     the stdout table and wall time);
#   - seed 1 with --out: plots copied to docs/servo/;
#   - +-20 % sweeps of each contact parameter of the confined study, and
#     the channel's width up to 28 mm;
#   - confined with the stick-slip contact (the rigid-wall variant) for
#     seeds 1-3;
#   - confined with the soft-wall contact at 0.5-4x the break-away, seeds 1-3;
#   - singular3 against the inner tube's extension at the start.
# Everything lands in OUT/*.txt and OUT/*.json; docs/servo.md quotes them.
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-target/servo-studies}
mkdir -p "$out" docs/servo
: > "$out/times.txt"  # this run's times only
cargo build --release --quiet
bin=target/release/ctrvs
for study in confined noise singular3; do
  for seed in 1 2 3 4 5; do
    start=$(date +%s.%N)
    "$bin" sim --study "$study" --geometry-only --runs 100 --seed "$seed" --json \
      > "$out/${study}_seed${seed}.txt"
    end=$(date +%s.%N)
    tail -n 1 "$out/${study}_seed${seed}.txt" > "$out/${study}_seed${seed}.json"
    echo "$study seed $seed: $(echo "$end - $start" | bc) s wall" | tee -a "$out/times.txt"
  done
  rm -rf "$out/${study}_plots"
  "$bin" sim --study "$study" --geometry-only --runs 100 --seed 1 --out "$out/${study}_plots" > /dev/null
  for f in bars_max_cond bars_avg_cond bars_distance bars_success trajectory_mfvs trajectory_jo-cn trajectory_jo-robust; do
    [ -f "$out/${study}_plots/$f.png" ] && cp "$out/${study}_plots/$f.png" "docs/servo/${study}_$f.png"
  done
done
# +-20 % around each contact parameter of [study.confined].
sweep() { "$bin" sim --study confined --geometry-only --runs 100 --seed 1 --sweep "$1" --json > "$out/sweep_$2.txt"; }
sweep "study.confined.contact.breakaway[0]=0.8,1,1.2" breakaway_q1
sweep "study.confined.contact.breakaway[1]=0.8,1,1.2" breakaway_q2
sweep "study.confined.contact.breakaway[2]=0.0104,0.013,0.0156" breakaway_q3
sweep "study.confined.backlash_rad[0]=0.032,0.04,0.048" backlash_q1
sweep "study.confined.backlash_rad[2]=0.0072,0.009,0.0108" backlash_q3
sweep "study.confined.width_mm=12.8,16,19.2" width
# Wider channels: where the way opens for the oracle (true-Jacobian servo).
sweep "study.confined.width_mm=16,20,24,28" width_wide
"$bin" sim --study confined --geometry-only --runs 100 --seed 1 \
  --sweep "study.confined.contact.breakaway[0]=0.8,1,1.2" --out "$out/sweep_plots" > /dev/null
cp "$out/sweep_plots/sweep_success.png" docs/servo/sweep_breakaway_q1_success.png
"$bin" sim --study confined --geometry-only --runs 100 --seed 1 \
  --sweep "study.confined.width_mm=16,20,24,28" --out "$out/sweep_width_plots" > /dev/null
cp "$out/sweep_width_plots/sweep_success.png" docs/servo/sweep_width_success.png
# The stick-slip contact (config/confined-stick-slip.toml, the default until
# 2026-12-22): the rigid wall blocks the way even for the oracle.
for seed in 1 2 3; do
  "$bin" sim --study confined --geometry-only --runs 100 --seed "$seed" --json \
    --config config/confined-stick-slip.toml > "$out/confined_stickslip_seed${seed}.txt"
done
# The soft-wall contact (config/confined-soft-wall.toml): a tube stuck for a
# while that catches up, at 0.5, 1, 2 and 4 times the default break-away.
for scale in 0.5 1 2 4; do
  cfg="$out/soft_wall_x$scale.toml"
  awk -v k="$scale" 'BEGIN { printf "[study.confined.contact]\nmodel = \"soft-wall\"\nbreakaway = [%g, %g, %g]\n", k, k, k * 0.013 }' > "$cfg"
  for seed in 1 2 3; do
    "$bin" sim --study confined --geometry-only --runs 100 --seed "$seed" --json \
      --config "$cfg" > "$out/confined_softwall_x${scale}_seed${seed}.txt"
  done
done
# Singular configuration 3 against the inner tube's extension at the start.
"$bin" sim --study singular3 --geometry-only --runs 100 --seed 1 \
  --sweep "study.singular3.inner_extension_mm=0,5,10,20,50" --json > "$out/s3sweep_inner.txt"
echo "done: $out"
