#!/usr/bin/env bash
# Starts grbl-sim (real GRBL 1.1h firmware compiled for the host) behind a
# pseudo-terminal and prints the port, for `ctrvs hw`, the console in
# hardware-in-the-loop mode and the opt-in tests (CTRVS_GRBL_PORT).
# docs/grbl.md says how to build grbl_sim.exe outside this repository.
#
# Usage: scripts/grbl-sim-pty.sh PATH/TO/grbl_sim.exe [PORT]
#   PORT defaults to /tmp/ctrvs-grbl-sim/ttyGRBL (config/grbl-sim.toml uses
#   it). The simulator runs in PORT's folder (it writes EEPROM.DAT there,
#   never in the repository), pinned to one core (it can freeze when it
#   competes for a core). One simulator per folder; starting again restarts
#   it. Stop it with: kill "$(cat "$(dirname PORT)/socat.pid")"
set -euo pipefail

sim=${1:?usage: scripts/grbl-sim-pty.sh PATH/TO/grbl_sim.exe [PORT]}
[ -x "$sim" ] || { echo "grbl-sim-pty: $sim is not an executable" >&2; exit 2; }
sim=$(realpath "$sim")
command -v socat >/dev/null || { echo "grbl-sim-pty: socat is not installed (apt-get install socat)" >&2; exit 2; }
port=${2:-/tmp/ctrvs-grbl-sim/ttyGRBL}
scratch=$(dirname "$port")
mkdir -p "$scratch"
cd "$scratch"

if [ -f "$scratch/socat.pid" ] && kill -0 "$(cat "$scratch/socat.pid")" 2>/dev/null; then
  kill "$(cat "$scratch/socat.pid")" 2>/dev/null || true
  sleep 0.3
fi
rm -f "$port"

# The last core, so that a build on the others does not starve it.
core=$(( $(nproc) - 1 ))
setsid taskset -c "$core" socat PTY,raw,echo=0,link="$port" \
  EXEC:"stdbuf -i0 -o0 $sim -n -s /dev/null -b /dev/null",pty,raw,echo=0 \
  >"$scratch/socat.log" 2>&1 < /dev/null &
echo $! > "$scratch/socat.pid"

for _ in $(seq 50); do
  [ -e "$port" ] && { echo "$port"; exit 0; }
  sleep 0.1
done
echo "grbl-sim-pty: the port $port did not appear; see $scratch/socat.log" >&2
exit 1
