# Shared by the tmux tests of the real console binary (smoke_tmux.sh,
# bad_input_tmux.sh); sourced, not run. Before sourcing set NAME (the prefix
# of every message). Provides BIN (the binary, built if needed), WORK (a
# scratch folder removed on exit), a tmux server of its own, and:
#   start SESSION CONFIG [ENV=VALUE...]  the console in a 100x30 tmux pane;
#                                        its stderr, exit code and terminal
#                                        state land in $WORK/SESSION.{err,exit,stty}
#   wait_for SESSION TEXT [SECONDS]      until TEXT is on the screen
#   wait_exit SESSION                    prints the console's exit code
#   answer_yes SESSION                   y to the "Clear the STOP latch?" question, as
#                                        a person would (not within the 50 ms in
#                                        which the console takes a y for pasted text)
#   reset_and_arm SESSION                R, y, a: from STOPPED to IDLE (armed)
#   escape SESSION                       Esc (closing a popup), apart from the next key
#   escape_and_quit SESSION              escape, then q: exit code 0
#   cooked SESSION                       the terminal was handed back in cooked mode
#   run_log                              the path of the session's run log ($WORK/runs)
#   fail SESSION MESSAGE                 screen, stderr, exit code; exit 1

command -v tmux >/dev/null || { echo "$NAME: tmux is not installed (scripts/setup.sh installs it)" >&2; exit 2; }
# A tmux server of our own: scripts run in parallel (cargo test) must not
# race to start, or stop, the same default server.
tmux() { command tmux -L "ctrvs-$NAME-$$" "$@"; }
BIN=${CTRVS_BIN:-target/debug/ctrvs}
if [ ! -x "$BIN" ]; then cargo build --quiet; fi
BIN=$(realpath "$BIN")

WORK=$(mktemp -d)
cleanup() {
  tmux kill-server 2>/dev/null || true
  rm -rf "$WORK"
}
trap cleanup EXIT

fail() {
  echo "$NAME: FAIL: $2" >&2
  echo "---- screen ----" >&2
  tmux capture-pane -p -t "$1" >&2 || true
  for f in "$WORK/$1".err "$WORK/$1".exit; do
    [ -s "$f" ] && { echo "---- $(basename "$f") ----" >&2; cat "$f" >&2; }
  done
  exit 1
}

wait_for() {
  local s=$1 text=$2 secs=${3:-30} i
  for ((i = 0; i < secs * 10; i++)); do
    if tmux capture-pane -p -t "$s" 2>/dev/null | grep -qF -- "$text"; then return 0; fi
    sleep 0.1
  done
  fail "$s" "did not see '$text' within ${secs}s"
}

start() {
  local s=$1 config=$2
  shift 2
  tmux new-session -d -s "$s" -x 100 -y 30 \
    "env $* $BIN --config $config 2>$WORK/$s.err; code=\$?; stty -a > $WORK/$s.stty; echo CTRVS_EXIT=\$code > $WORK/$s.exit; sleep 120"
}

wait_exit() {
  local i
  for ((i = 0; i < 300; i++)); do
    if [ -s "$WORK/$1.exit" ]; then sed 's/CTRVS_EXIT=//' "$WORK/$1.exit"; return 0; fi
    sleep 0.1
  done
  fail "$1" "the console did not exit"
}

answer_yes() {
  sleep 0.2
  tmux send-keys -t "$1" y
  # The question's own text says DISARMED; the event log line does not.
  wait_for "$1" "STOP cleared"
}

reset_and_arm() {
  tmux send-keys -t "$1" R
  wait_for "$1" "Clear the STOP latch?"
  answer_yes "$1"
  tmux send-keys -t "$1" a
  wait_for "$1" " IDLE "
}

run_log() { ls "$WORK"/runs/run-*.csv | head -1; }

cooked() {
  [ -s "$WORK/$1.stty" ] || fail "$1" "no terminal state recorded"
  grep -q -- "-icanon" "$WORK/$1.stty" && fail "$1" "terminal left in raw mode"
  grep -qw "echo" "$WORK/$1.stty" || fail "$1" "terminal echo left off"
}

escape() {
  tmux send-keys -t "$1" Escape
  # Then a pause: a key right after Esc reads as alt+key (alt+q, alt+R),
  # and mosh-client sends the two in one packet.
  sleep 0.3
}

escape_and_quit() {
  escape "$1"
  tmux send-keys -t "$1" q
  local code
  code=$(wait_exit "$1")
  [ "$code" = 0 ] || fail "$1" "quit exited with $code, expected 0"
}
