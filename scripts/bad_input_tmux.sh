#!/usr/bin/env bash
# Hostile input to the real console binary in tmux (issue #9, rows 1-4):
#  1. a keymap whose STOP is "shift+x" (space unbound): the status bar shows
#     X:STOP and typing X stops in IDLE and in SERVO; ctrl+c always quits;
#     a keymap whose STOP can never arrive ("ctrl+X") is refused in one line.
#  2. pasted text ("Rya2222") as a bracketed paste and as a burst of keys:
#     nothing is cleared, armed or moved.
#  3. each worker failing (injected with CTRVS_FAULT): STOP recorded with the
#     worker's name, exit 70, the terminal restored and not drawn on again.
#
# Usage: scripts/bad_input_tmux.sh            (builds the debug binary if needed)
#        CTRVS_BIN=path/to/ctrvs scripts/bad_input_tmux.sh
set -euo pipefail
cd "$(dirname "$0")/.."

NAME=bad-input
. scripts/tmux_console.sh
S="ctrvs-bad-$$"

config_with() { # config_with NAME RUNS_DIR [KEYMAP] -> path of a config file
  local path="$WORK/$1-config.toml"
  sed -e "s|^dir = \"runs\"|dir = \"$2\"|" -e "s|^keymap = \"\"|keymap = \"${3:-}\"|" \
    config/default.toml > "$path"
  echo "$path"
}

# 1. STOP on shift+x, space unbound.
cat > "$WORK/shiftx.toml" <<'EOF'
global = [
  { key = "space", action = "none" },
  { key = "shift+x", action = "stop", desc = "STOP" },
]
EOF
K="$S-keys"
start "$K" "$(config_with keys "$WORK/runs-keys" "$WORK/shiftx.toml")"
wait_for "$K" "STOPPED" 60
wait_for "$K" "X:STOP"
reset_and_arm "$K"
tmux send-keys -t "$K" X
wait_for "$K" "STOP: operator STOP key"
reset_and_arm "$K"
tmux send-keys -t "$K" i
wait_for "$K" "Jacobian initialised" 60
tmux send-keys -t "$K" left left left left left left left left s
wait_for "$K" " SERVO "
tmux send-keys -t "$K" X
wait_for "$K" " STOPPED "
tmux send-keys -t "$K" C-c
code=$(wait_exit "$K")
[ "$code" = 130 ] || fail "$K" "ctrl+c exited with $code, expected 130"
cooked "$K"
log=$(ls "$WORK"/runs-keys/run-*.csv | head -1)
[ "$(grep -c "STOP: operator STOP key" "$log")" -ge 2 ] || fail "$K" "two X STOPs not recorded in $log"
echo "bad-input: shift+x STOP works in IDLE and SERVO, shown as X:STOP; ctrl+c quits (exit 130)"

cat > "$WORK/never.toml" <<'EOF'
global = [
  { key = "space", action = "none" },
  { key = "ctrl+X", action = "stop", desc = "STOP" },
]
EOF
set +e
out=$("$BIN" --config "$(config_with never "$WORK/runs-never" "$WORK/never.toml")" 2>&1 </dev/null)
code=$?
set -e
[ "$code" = 2 ] || { echo "bad-input: FAIL: ctrl+X keymap exited $code, expected 2: $out" >&2; exit 1; }
[ "$(printf '%s\n' "$out" | wc -l)" = 1 ] || { echo "bad-input: FAIL: not one line: $out" >&2; exit 1; }
printf '%s' "$out" | grep -q "never.toml: \[global\] key \"ctrl+X\" never arrives" ||
  { echo "bad-input: FAIL: unexpected message: $out" >&2; exit 1; }
echo "bad-input: undeliverable STOP key refused in one line (exit 2)"

# 2. Pasted text never acts as keys.
P="$S-paste"
start "$P" "$(config_with paste "$WORK/runs-paste")"
wait_for "$P" "STOPPED" 60
tmux set-buffer -b ctrvs-paste "Rya2222"
tmux paste-buffer -p -b ctrvs-paste -t "$P"
wait_for "$P" "paste ignored (7 characters)"
tmux send-keys -t "$P" "Rya2222"
wait_for "$P" "confirmation ignored"
sleep 0.5
tmux capture-pane -p -t "$P" | grep -qF " STOPPED " || fail "$P" "no longer STOPPED after pasted text"
escape_and_quit "$P"
cooked "$P"
log=$(ls "$WORK"/runs-paste/run-*.csv | head -1)
grep -q "paste ignored" "$log" || fail "$P" "paste not recorded in $log"
if grep -qE "STOP cleared|,armed,|^step," "$log"; then
  cat "$log" >&2
  fail "$P" "pasted text cleared, armed or moved"
fi
echo "bad-input: bracketed paste and a burst of keys neither clear, arm nor move"

# 3. Every worker's failure: STOP with its name, exit 70, terminal restored.
for fault in panic-in:capture panic-in:detect panic-in:control panic-in:motors exit-in:capture exit-in:motors; do
  worker=${fault#*:}
  W="$S-${fault%%:*}-$worker"
  runs="$WORK/runs-$worker-${fault%%:*}"
  start "$W" "$(config_with "w-$worker" "$runs")" "CTRVS_FAULT=$fault"
  code=$(wait_exit "$W")
  [ "$code" = 70 ] || { cat "$WORK/$W.err" >&2; fail "$W" "$fault exited with $code, expected 70"; }
  cooked "$W"
  what="panicked"
  [ "${fault%%:*}" = exit-in ] && what="exited unexpectedly"
  grep -q "worker $worker $what" "$WORK/$W.err" || { cat "$WORK/$W.err" >&2; fail "$W" "no one-line reason on stderr"; }
  log=$(ls "$runs"/run-*.csv | head -1)
  grep -q "worker $worker $what" "$log" || { cat "$log" >&2; fail "$W" "failure not in the run log"; }
  # The UI loop stopped drawing before the terminal was restored: the
  # normal screen shows the shell, not panels drawn after leaving.
  tmux capture-pane -p -t "$W" | grep -q "│" && fail "$W" "console panels drawn on the restored terminal"
done
echo "bad-input: every worker failure latches STOP with its name, exit 70, terminal restored"
echo "bad-input: PASS"
