#!/usr/bin/env bash
# The speed ratio of issue 10: ctrvs' intensity+gradient detector against
# the Python+OpenCV peer of the paper's literal pipeline
# (scripts/paper_peer.py), both on one labelled folder, one core, OpenCV on
# one thread.
#
# Usage: scripts/peer_ratio.sh DIR [ROUNDS [PEER_FLAG...]]
#   DIR        a folder with labels.csv (e.g. one built by build_real_corpus.py)
#   ROUNDS     pairs of runs, default 3
#   PEER_FLAG  passed to the peer, e.g. --lean (P by one OpenCV call: the
#              same answers without NumPy's temporaries, whose page faults
#              make the literal peer's time depend on the VM)
#
# Each round runs `ctrvs detect --eval DIR` and then the peer right after
# it, pinned to the same core, and prints both medians (ms per frame,
# detection only, as each tool reports it) and their ratio. A 2-core VM's
# speed drifts by 10-40 % within minutes, so one pair says little: the
# rounds interleave the two and the summary gives the range of the ratios.
# Needs a release build (`cargo build --release`) and python3 with numpy
# and opencv-python-headless (scripts/setup.sh installs both).
set -euo pipefail

die() { echo "peer_ratio.sh: $*" >&2; exit 2; }

[[ $# -ge 1 ]] || die "usage: scripts/peer_ratio.sh DIR [ROUNDS [PEER_FLAG...]]"
dir=$1
rounds=${2:-3}
peer_flags=("${@:3}")
[[ $rounds =~ ^[1-9][0-9]*$ ]] || die "ROUNDS must be a positive whole number, got '$rounds'"
[[ -f $dir/labels.csv ]] || die "$dir: no labels.csv (a labelled folder is needed)"
root=$(cd "$(dirname "$0")/.." && pwd)
ctrvs=$root/target/release/ctrvs
[[ -x $ctrvs ]] || die "$ctrvs missing: run cargo build --release first"
python3 -c 'import cv2, numpy' 2>/dev/null \
    || die "python3 needs numpy and opencv-python-headless (pip install numpy opencv-python-headless)"
# The last core: the first one also serves the machine's interrupts.
core=$(($(nproc) - 1))

# ctrvs' progress lines go here; its last line is the reason if it fails.
log=$(mktemp)
trap 'rm -f "$log"' EXIT

ratios=()
for k in $(seq "$rounds"); do
    ours=$(taskset -c "$core" "$ctrvs" detect --eval "$dir" 2>"$log" \
        | awk '$1 == "intensity-gradient" && $2 ~ /^[0-9.]+$/ { print $3; exit }') || true
    [[ -n $ours ]] || die "ctrvs detect --eval $dir gave no intensity-gradient row: $(tail -n 1 "$log")"
    peer=$(taskset -c "$core" python3 "$root/scripts/paper_peer.py" --eval "$dir" "${peer_flags[@]}" \
        | sed -n 's/.* median \([0-9.]*\) ms.*/\1/p') || true
    [[ -n $peer ]] || die "scripts/paper_peer.py printed no median"
    ratio=$(awk -v a="$peer" -v b="$ours" 'BEGIN { printf "%.2f", a / b }')
    ratios+=("$ratio")
    echo "round $k: ctrvs ${ours} ms, peer ${peer} ms per frame (median), ratio ${ratio}x"
done
printf '%s\n' "${ratios[@]}" | sort -n | awk -v n="$rounds" '
    { r[NR] = $1 }
    END {
        median = n % 2 ? r[(n + 1) / 2] : (r[n / 2] + r[n / 2 + 1]) / 2
        printf "ratio over %d rounds: min %.2fx, median %.2fx, max %.2fx\n", n, r[1], median, r[n]
    }'
