#!/bin/sh
# run_oclgrind.sh OCLGRIND TEST [ARGS...]: runs TEST under the oclgrind
# simulator with API, bounds and data-race checks; fails when the test fails
# or oclgrind wrote any report.  --uninitialized is left out: oclgrind 21.10
# keeps a buffer's shadow memory at its first size when a released buffer's id
# is reused by a larger allocation, so kernel writes past the old size read
# back as uninitialised (reproduced with a plain iota + sort; docs/testing.md).
set -u
oclgrind=$1
shift
log=$(mktemp)
"$oclgrind" --check-api --data-races --log "$log" "$@"
rc=$?
if [ -s "$log" ]; then
  echo "oclgrind reported:" >&2
  head -c 20000 "$log" >&2
  rm -f "$log"
  exit 1
fi
rm -f "$log"
exit $rc
