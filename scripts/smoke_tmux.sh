#!/usr/bin/env bash
# Smoke test of the real console binary in tmux: it starts on the mock rig,
# shows STOPPED, takes keys (help, reset+confirm, arm, STOP), quits cleanly
# with exit 0 and leaves the terminal usable (cooked mode, echo on). A second
# session is hung up (SIGHUP, as when SSH drops): the motors stop, the STOP
# and its reason are in the run log, and the exit code is 129. A third
# panics (injected with CTRVS_FAULT) while armed: STOP recorded, exit 70.
# A fourth loses its terminal (the pty closes, as when SSH drops): STOP
# recorded, no panic, exit 74 or 129. A fifth runs with a Latin-1 locale,
# as from a terminal without UTF-8: every character on the screen is ASCII.
#
# Usage: scripts/smoke_tmux.sh            (builds the debug binary if needed)
#        CTRVS_BIN=path/to/ctrvs scripts/smoke_tmux.sh
set -euo pipefail
cd "$(dirname "$0")/.."

NAME=smoke
. scripts/tmux_console.sh
S="ctrvs-smoke-$$"
sed "s|^dir = \"runs\"|dir = \"$WORK/runs\"|" config/default.toml > "$WORK/config.toml"

# 1. Start, STOPPED, help, reset + confirm, arm, STOP, quit.
start "$S" "$WORK/config.toml"
wait_for "$S" "STOPPED" 60
wait_for "$S" "MOCK"
tmux send-keys -t "$S" '?'
wait_for "$S" "help · ? or esc closes"
escape "$S"
tmux send-keys -t "$S" R
wait_for "$S" "Clear the STOP latch?"
answer_yes "$S"
tmux send-keys -t "$S" a
wait_for "$S" " IDLE "
tmux send-keys -t "$S" Space
wait_for "$S" "operator STOP key"
tmux send-keys -t "$S" q
code=$(wait_exit "$S")
[ "$code" = 0 ] || fail "$S" "quit exited with $code, expected 0"
cooked "$S"
tmux send-keys -t "$S" C-c
log=$(run_log)
grep -q "STOP: operator STOP key" "$log" || { echo "smoke: no STOP row in $log" >&2; exit 1; }
echo "smoke: start/STOPPED/help/reset/arm/STOP/quit ok (exit 0, terminal restored)"

# 2. SIGHUP while armed: motors stop, recorded, exit 129.
H="$S-hup"
rm -rf "$WORK/runs"
start "$H" "$WORK/config.toml"
wait_for "$H" "STOPPED" 60
reset_and_arm "$H"
pane=$(tmux display-message -p -t "$H" '#{pane_pid}')
pid=$(pgrep -P "$pane" -x ctrvs || true)
[ -n "$pid" ] || fail "$H" "no ctrvs process under pane $pane"
kill -HUP "$pid"
code=$(wait_exit "$H")
[ "$code" = 129 ] || fail "$H" "SIGHUP exited with $code, expected 129"
log=$(run_log)
grep -q "STOP: signal: SIGHUP" "$log" || { echo "smoke: SIGHUP STOP not recorded in $log" >&2; cat "$log" >&2; exit 1; }
cooked "$H"
echo "smoke: SIGHUP while armed ok (motors stopped, recorded, exit 129)"
# 3. A panic while armed (injected): motors stop first, terminal restored, exit 70.
P="$S-panic"
rm -rf "$WORK/runs"
start "$P" "$WORK/config.toml" CTRVS_FAULT=panic-after-ms:3000
wait_for "$P" "STOPPED" 60
reset_and_arm "$P"
code=$(wait_exit "$P")
[ "$code" = 70 ] || { echo "smoke: panic exited with $code, expected 70" >&2; cat "$WORK/$P.err" >&2; exit 1; }
log=$(run_log)
grep -q "STOP: worker ui panicked" "$log" || { echo "smoke: panic STOP not recorded in $log" >&2; cat "$log" >&2; exit 1; }
cooked "$P"
echo "smoke: panic while armed ok (motors stopped, recorded, terminal restored, exit 70)"

# 4. The terminal itself goes away while armed, as when SSH drops: the pty
# closes (and SIGHUP follows), so stderr is a dead pty too. Motors stop, the
# run log says why, nothing panics (ratatui's drop and eprintln! did, exit
# 101), exit 74 (terminal lost) or 129 (SIGHUP), whichever came first. The
# wrapper ignores SIGHUP only to outlive the pane and record the exit code.
G="$S-gone"
rm -rf "$WORK/runs"
tmux new-session -d -s "$G" -x 100 -y 30 \
  "bash -c 'trap \"\" HUP; $BIN --config $WORK/config.toml; echo CTRVS_EXIT=\$? > $WORK/$G.exit'"
wait_for "$G" "STOPPED" 60
reset_and_arm "$G"
tmux kill-session -t "$G"
code=$(wait_exit "$G")
log=$(run_log)
case "$code" in
  74 | 129) ;;
  *) echo "smoke: terminal gone exited with $code, expected 74 or 129" >&2; cat "$log" >&2; exit 1 ;;
esac
grep -Eq "STOP: (terminal lost|signal: SIGHUP)" "$log" || { echo "smoke: lost terminal's STOP not recorded in $log" >&2; cat "$log" >&2; exit 1; }
if grep -q "panicked" "$log"; then echo "smoke: the console panicked after the terminal went away" >&2; cat "$log" >&2; exit 1; fi
echo "smoke: terminal gone while armed ok (motors stopped, recorded, no panic, exit $code)"
# 5. A Latin-1 locale (LANG passed on by SSH from a terminal without UTF-8):
# the console draws in ASCII only, help popup included, and quits with 0.
A="$S-latin1"
rm -rf "$WORK/runs"
start "$A" "$WORK/config.toml" LC_ALL= LC_CTYPE= LANG=en_US.ISO-8859-1
wait_for "$A" "+marker-" 60
tmux send-keys -t "$A" '?'
wait_for "$A" "help - ? or esc closes"
if tmux capture-pane -p -t "$A" | LC_ALL=C grep -q '[^ -~]'; then
  fail "$A" "a character outside ASCII on the screen"
fi
escape_and_quit "$A"
echo "smoke: Latin-1 locale ok (ASCII only, help included, exit 0)"
echo "smoke: PASS"
