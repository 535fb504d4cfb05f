#!/usr/bin/env bash
# The real console binary behind mosh, the SSH replacement that labs use on
# poor links: mosh-server runs the console in its own terminal emulator and
# mosh-client draws that emulator's screen in tmux. Neither is ours, so this
# checks what the console writes and reads (box drawing after the UTF-8
# probe, 256 colours, keys) against a terminal we did not write.
#   1. Starts STOPPED on the mock rig, help, reset + confirm, arm, STOP key
#      (seen on the screen and in the run log), quit: exit 0.
#   2. Armed again, the operator quits mosh (ctrl+^ then .): mosh-server
#      closes the console's terminal and hangs it up; the motors stop, the
#      run log says why, exit 74 (terminal lost) or 129 (SIGHUP), whichever
#      the console saw first.
#
# Usage: scripts/mosh_tmux.sh            (builds the debug binary if needed)
#        CTRVS_BIN=path/to/ctrvs scripts/mosh_tmux.sh
set -euo pipefail
cd "$(dirname "$0")/.."

NAME=mosh
. scripts/tmux_console.sh
command -v mosh-server >/dev/null && command -v mosh-client >/dev/null ||
  { echo "mosh: mosh is not installed (scripts/setup.sh installs it)" >&2; exit 2; }
# mosh refuses to start without a UTF-8 locale; C.UTF-8 is in every glibc.
export LC_ALL=C.UTF-8
SERVERS=()
trap 'for p in "${SERVERS[@]}"; do kill "$p" 2>/dev/null || true; done; cleanup' EXIT
sed "s|^dir = \"runs\"|dir = \"$WORK/runs\"|" config/default.toml > "$WORK/config.toml"

# Starts the console behind a mosh-server on loopback and its client in a
# 100x30 tmux pane. The wrapper ignores SIGHUP only to outlive the console
# and record its exit code; the console itself gets mosh's hang-up.
start_behind_mosh() {
  local s=$1 out port key pid
  out=$(mosh-server new -i 127.0.0.1 -p 60001:60999 -- bash -c \
    "trap '' HUP; $BIN --config $WORK/config.toml 2>$WORK/$s.err; echo CTRVS_EXIT=\$? > $WORK/$s.exit" 2>&1)
  port=$(echo "$out" | awk '/^MOSH CONNECT/ {print $3}')
  key=$(echo "$out" | awk '/^MOSH CONNECT/ {print $4}')
  pid=$(echo "$out" | sed -n 's/.*detached, pid = \([0-9]*\).*/\1/p')
  [ -n "$port" ] && [ -n "$key" ] || { echo "mosh: mosh-server did not start: $out" >&2; exit 1; }
  [ -n "$pid" ] && SERVERS+=("$pid")
  tmux new-session -d -s "$s" -x 100 -y 30 "MOSH_KEY=$key mosh-client 127.0.0.1 $port; sleep 120"
}

# 1. The operator's round trip through mosh's emulator.
S="ctrvs-mosh-$$"
start_behind_mosh "$S"
wait_for "$S" "STOPPED" 60
wait_for "$S" "MOCK"
# Box drawing: the probe found a terminal that decodes UTF-8.
wait_for "$S" "┌marker"
tmux send-keys -t "$S" '?'
wait_for "$S" "help · ? or esc closes"
escape "$S"
reset_and_arm "$S"
tmux send-keys -t "$S" Space
wait_for "$S" "operator STOP key"
tmux send-keys -t "$S" q
code=$(wait_exit "$S")
[ "$code" = 0 ] || fail "$S" "quit exited with $code, expected 0"
grep -q "STOP: operator STOP key" "$(run_log)" || fail "$S" "no STOP row in the run log"
echo "mosh: start/STOPPED/help/reset/arm/STOP/quit ok through mosh (exit 0)"

# 2. Quitting mosh while armed hangs the console up: motors stop, recorded.
Q="$S-quit"
rm -rf "$WORK/runs"
start_behind_mosh "$Q"
wait_for "$Q" "STOPPED" 60
reset_and_arm "$Q"
tmux send-keys -t "$Q" C-^
sleep 0.3
tmux send-keys -t "$Q" .
code=$(wait_exit "$Q")
case "$code" in
  74 | 129) ;;
  *) fail "$Q" "quitting mosh exited with $code, expected 74 or 129" ;;
esac
grep -Eq "STOP: (terminal lost|signal: SIGHUP)" "$(run_log)" || fail "$Q" "the hang-up's STOP is not in the run log"
echo "mosh: quitting mosh while armed ok (motors stopped, recorded, exit $code)"
echo "mosh: PASS"
