#!/usr/bin/env bash
# Smoke test of the real console binary in tmux: it starts on the mock rig,
# shows STOPPED, takes keys (help, reset+confirm, arm, STOP), quits cleanly
# with exit 0 and leaves the terminal usable (cooked mode, echo on). A second
# session is hung up (SIGHUP, as when SSH drops): the motors stop, the STOP
# and its reason are in the run log, and the exit code is 129. A third
# panics (injected with CTRVS_FAULT) while armed: STOP recorded, exit 70.
#
# Usage: scripts/smoke_tmux.sh            (builds the debug binary if needed)
#        CTRVS_BIN=path/to/ctrvs scripts/smoke_tmux.sh
set -euo pipefail
cd "$(dirname "$0")/.."

command -v tmux >/dev/null || { echo "smoke: tmux is not installed" >&2; exit 2; }
# A tmux server of our own: scripts run in parallel (cargo test) must not
# race to start, or stop, the same default server.
tmux() { command tmux -L "ctrvs-smoke-$$" "$@"; }
BIN=${CTRVS_BIN:-target/debug/ctrvs}
if [ ! -x "$BIN" ]; then cargo build --quiet; fi
BIN=$(realpath "$BIN")

WORK=$(mktemp -d)
S="ctrvs-smoke-$$"
cleanup() {
  tmux kill-session -t "$S" 2>/dev/null || true
  tmux kill-session -t "$S-hup" 2>/dev/null || true
  tmux kill-session -t "$S-panic" 2>/dev/null || true
  tmux kill-server 2>/dev/null || true
  rm -rf "$WORK"
}
trap cleanup EXIT

sed "s|^dir = \"runs\"|dir = \"$WORK/runs\"|" config/default.toml > "$WORK/config.toml"

fail() {
  echo "smoke: FAIL: $*" >&2
  echo "---- screen ----" >&2
  tmux capture-pane -p -t "$1" >&2 || true
  for f in "$WORK/$1".err "$WORK/$1".exit; do
    [ -s "$f" ] && { echo "---- $(basename "$f") ----" >&2; cat "$f" >&2; }
  done
  exit 1
}

# wait_for SESSION TEXT [SECONDS]
wait_for() {
  local s=$1 text=$2 secs=${3:-30} i
  for ((i = 0; i < secs * 10; i++)); do
    if tmux capture-pane -p -t "$s" 2>/dev/null | grep -qF -- "$text"; then return 0; fi
    sleep 0.1
  done
  fail "$s" "did not see '$text' within ${secs}s"
}

start() { # start SESSION
  tmux new-session -d -s "$1" -x 100 -y 30 \
    "$BIN --config $WORK/config.toml; echo CTRVS_EXIT=\$? > $WORK/$1.exit; stty -a > $WORK/$1.stty; sleep 120"
}

wait_exit() { # wait_exit SESSION -> prints the exit code
  local i
  for ((i = 0; i < 300; i++)); do
    if [ -s "$WORK/$1.exit" ]; then sed 's/CTRVS_EXIT=//' "$WORK/$1.exit"; return 0; fi
    sleep 0.1
  done
  fail "$1" "the console did not exit"
}

# 1. Start, STOPPED, help, reset + confirm, arm, STOP, quit.
start "$S"
wait_for "$S" "STOPPED" 60
wait_for "$S" "MOCK"
tmux send-keys -t "$S" '?'
wait_for "$S" "help · ? or esc closes"
tmux send-keys -t "$S" Escape
tmux send-keys -t "$S" R
wait_for "$S" "Clear the STOP latch?"
tmux send-keys -t "$S" y
wait_for "$S" "DISARMED"
tmux send-keys -t "$S" a
wait_for "$S" " IDLE "
tmux send-keys -t "$S" Space
wait_for "$S" "operator STOP key"
tmux send-keys -t "$S" q
code=$(wait_exit "$S")
[ "$code" = 0 ] || fail "$S" "quit exited with $code, expected 0"
grep -q -- "-icanon" "$WORK/$S.stty" && fail "$S" "terminal left in raw mode"
grep -qw "echo" "$WORK/$S.stty" || fail "$S" "terminal echo left off"
tmux send-keys -t "$S" C-c
log=$(ls "$WORK"/runs/run-*.csv | head -1)
grep -q "STOP: operator STOP key" "$log" || { echo "smoke: no STOP row in $log" >&2; exit 1; }
echo "smoke: start/STOPPED/help/reset/arm/STOP/quit ok (exit 0, terminal restored)"

# 2. SIGHUP while armed: motors stop, recorded, exit 129.
H="$S-hup"
rm -rf "$WORK/runs"
start "$H"
wait_for "$H" "STOPPED" 60
tmux send-keys -t "$H" R
wait_for "$H" "Clear the STOP latch?"
tmux send-keys -t "$H" y
wait_for "$H" "DISARMED"
tmux send-keys -t "$H" a
wait_for "$H" " IDLE "
pane=$(tmux display-message -p -t "$H" '#{pane_pid}')
pid=$(pgrep -P "$pane" -x ctrvs || true)
[ -n "$pid" ] || fail "$H" "no ctrvs process under pane $pane"
kill -HUP "$pid"
code=$(wait_exit "$H")
[ "$code" = 129 ] || fail "$H" "SIGHUP exited with $code, expected 129"
log=$(ls "$WORK"/runs/run-*.csv | head -1)
grep -q "STOP: signal: SIGHUP" "$log" || { echo "smoke: SIGHUP STOP not recorded in $log" >&2; cat "$log" >&2; exit 1; }
grep -q -- "-icanon" "$WORK/$H.stty" && fail "$H" "terminal left in raw mode after SIGHUP"
echo "smoke: SIGHUP while armed ok (motors stopped, recorded, exit 129)"
# 3. A panic while armed (injected): motors stop first, terminal restored, exit 70.
P="$S-panic"
rm -rf "$WORK/runs"
tmux new-session -d -s "$P" -x 100 -y 30 \
  "CTRVS_FAULT=panic-after-ms:3000 $BIN --config $WORK/config.toml 2>$WORK/$P.err; echo CTRVS_EXIT=\$? > $WORK/$P.exit; stty -a > $WORK/$P.stty; sleep 120"
wait_for "$P" "STOPPED" 60
tmux send-keys -t "$P" R
wait_for "$P" "Clear the STOP latch?"
tmux send-keys -t "$P" y
wait_for "$P" "DISARMED"
tmux send-keys -t "$P" a
wait_for "$P" " IDLE "
code=$(wait_exit "$P")
tmux kill-session -t "$P" 2>/dev/null || true
[ "$code" = 70 ] || { echo "smoke: panic exited with $code, expected 70" >&2; cat "$WORK/$P.err" >&2; exit 1; }
log=$(ls "$WORK"/runs/run-*.csv | head -1)
grep -q "STOP: worker ui panicked" "$log" || { echo "smoke: panic STOP not recorded in $log" >&2; cat "$log" >&2; exit 1; }
grep -q -- "-icanon" "$WORK/$P.stty" && { echo "smoke: terminal left in raw mode after the panic" >&2; exit 1; }
echo "smoke: panic while armed ok (motors stopped, recorded, terminal restored, exit 70)"
echo "smoke: PASS"
