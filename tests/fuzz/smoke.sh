#!/bin/sh
# tests/fuzz/smoke.sh — run every libFuzzer target for a fixed time (docs/reliability.md).
#
#   tests/fuzz/smoke.sh BUILD_DIR [SECONDS_PER_TARGET] [WORK_DIR]
#
# BUILD_DIR holds fuzz_<target> (a CUMULUS_FUZZ=ON build). Each target starts from its seed
# corpus tests/fuzz/corpus/<target>/ plus tests/fuzz/regressions/<target>/ (read, never written),
# with the dictionary tests/fuzz/<target>.dict when there is one;
# new inputs go to WORK_DIR/corpus/<target>/ and crash files to WORK_DIR/crashes/. One line per
# target reports the executions run. Exit 0 when no target crashed, 1 otherwise (the crash file
# is named; copy it into tests/fuzz/regressions/<target>/ so test_fuzz_regressions replays it).
# `make test` runs it with 12 s per target (60 s in all); `make fuzz` with 300 s.
set -u
BUILD=${1:?usage: smoke.sh BUILD_DIR [SECONDS_PER_TARGET] [WORK_DIR]}
SECS=${2:-12}
HERE=$(cd "$(dirname "$0")" && pwd)
WORK=${3:-$BUILD/fuzz-work}
mkdir -p "$WORK/crashes"
status=0
total=0
for t in scene pfm png cache_record script edit_script; do
  bin="$BUILD/fuzz_$t"
  if [ ! -x "$bin" ]; then
    echo "fuzz $t: not built (skipped)"
    continue
  fi
  mkdir -p "$WORK/corpus/$t" "$HERE/corpus/$t"
  seeds="$HERE/corpus/$t"
  [ -d "$HERE/regressions/$t" ] && seeds="$seeds $HERE/regressions/$t"
  dict=""
  [ -f "$HERE/$t.dict" ] && dict="-dict=$HERE/$t.dict"
  log="$WORK/fuzz_$t.log"
  # shellcheck disable=SC2086
  ASAN_OPTIONS=detect_leaks=1:allocator_may_return_null=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
    "$bin" $dict -max_total_time="$SECS" -timeout=10 -rss_limit_mb=2048 -max_len=65536 -print_final_stats=1 \
    -artifact_prefix="$WORK/crashes/$t-" "$WORK/corpus/$t" $seeds >"$log" 2>&1
  rc=$?
  runs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
  [ -n "$runs" ] || runs=$(sed -n 's/^Done \([0-9]*\) runs.*/\1/p' "$log" | tail -1)
  [ -n "$runs" ] || runs=0
  total=$((total + runs))
  if [ $rc -ne 0 ]; then
    status=1
    echo "fuzz $t: CRASH after $runs executions (exit $rc); log $log"
    for a in "$WORK/crashes/$t-"*; do [ -e "$a" ] && echo "  artifact: $a"; done
    grep -m 3 -E "ERROR: |runtime error|SUMMARY" "$log" | sed 's/^/  /'
  else
    echo "fuzz $t: $runs executions in ${SECS} s, 0 crashes"
  fi
done
echo "fuzz: $total executions in all"
exit $status
