#!/usr/bin/env bash
# Every sub-command listed by `keylift --help` answers --help with exit 0 and a
# usage text; unknown commands and a bare `keylift` fail with a message.
set -u
keylift="$1"
fail=0
commands=$("$keylift" --help | awk '/^commands:/ {on = 1; next} on && NF {print $1}')
[ -n "$commands" ] || { echo "no commands listed by keylift --help"; exit 1; }
for c in $commands; do
  out=$("$keylift" "$c" --help 2>&1); rc=$?
  if [ $rc -ne 0 ] || ! grep -qi "usage" <<<"$out"; then
    echo "FAIL: keylift $c --help (exit $rc)"; echo "$out" | head -5; fail=1
  else
    echo "ok: keylift $c --help"
  fi
done
"$keylift" no-such-command >/dev/null 2>&1; [ $? -eq 2 ] || { echo "FAIL: unknown command exit code"; fail=1; }
"$keylift" >/dev/null 2>&1; [ $? -eq 2 ] || { echo "FAIL: bare keylift exit code (usage: 2)"; fail=1; }
# CLI11 errors are usage errors (2), not CLI11's own 105/106/109.
for c in $commands; do
  "$keylift" "$c" --no-such-flag >/dev/null 2>&1; rc=$?
  [ $rc -eq 2 ] || { echo "FAIL: keylift $c --no-such-flag exit $rc, expected 2"; fail=1; }
done
exit $fail
