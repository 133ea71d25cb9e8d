#!/usr/bin/env bash
# Runs every libFuzzer target of a fuzz build for SECONDS each (two at a time), starting from the
# seed corpus in the tree; new inputs go to a scratch corpus, never into the tree. A crash, leak,
# timeout or sanitizer report fails the run; its input is kept under BUILD/fuzz-artifacts/ and
# the command to reproduce it is printed.
#   tests/fuzz/run_fuzzers.sh [BUILD_DIR (build/fuzz)] [SECONDS (60)] [FUZZER...]
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
build="${1:-${root}/build/fuzz}"
seconds="${2:-60}"
shift $(( $# > 2 ? 2 : $# ))
fuzzers=("$@")
if [ ${#fuzzers[@]} -eq 0 ]; then
  for d in "${root}"/tests/fuzz/corpus/*/; do fuzzers+=("$(basename "${d}")"); done
fi
artifacts="${build}/fuzz-artifacts"
scratch="$(mktemp -d)"
trap 'rm -rf "${scratch}"' EXIT
mkdir -p "${artifacts}"

run_one() {
  local name="$1" bin="${build}/tests/fuzz/fuzz_$1"
  local log="${scratch}/${name}.log"
  mkdir -p "${scratch}/${name}" "${scratch}/tmp-${name}"
  if [ ! -x "${bin}" ]; then
    echo "run_fuzzers: ${bin} is missing (cmake --preset fuzz && cmake --build --preset fuzz)" >&2
    return 1
  fi
  # Inputs up to 64 KiB (checkpoints are the largest seeds), 10 s per input, 2 GiB of memory;
  # third-party leaks on error paths suppressed (lsan_suppressions.txt says which and why).
  if TMPDIR="${scratch}/tmp-${name}" \
      LSAN_OPTIONS="suppressions=${root}/tests/fuzz/lsan_suppressions.txt${LSAN_OPTIONS:+:${LSAN_OPTIONS}}" \
      "${bin}" -max_total_time="${seconds}" -max_len=65536 \
      -timeout=10 -rss_limit_mb=2048 -print_final_stats=1 \
      -artifact_prefix="${artifacts}/${name}-" \
      "${scratch}/${name}" "${root}/tests/fuzz/corpus/${name}" >"${log}" 2>&1; then
    local execs cov
    execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "${log}" | grep -o '[0-9]*$' || echo "?")
    cov=$(grep -o 'cov: [0-9]*' "${log}" | tail -1 | grep -o '[0-9]*' || echo "?")
    printf '%-24s ok     %10s runs  cov %6s  %3s s\n' "${name}" "${execs}" "${cov}" "${seconds}"
  else
    printf '%-24s FAILED (log below)\n' "${name}"
    tail -60 "${log}"
    echo "reproduce: ${bin} ${artifacts}/${name}-*"
    return 1
  fi
}

status=0
running=0
for name in "${fuzzers[@]}"; do
  run_one "${name}" &
  running=$((running + 1))
  if [ "${running}" -ge 2 ]; then
    wait -n || status=1
    running=$((running - 1))
  fi
done
while [ "${running}" -gt 0 ]; do
  wait -n || status=1
  running=$((running - 1))
done
exit "${status}"
