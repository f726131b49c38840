#!/usr/bin/env bash
# Fuzz smoke for CI: every cargo-fuzz target for a short while over its kept corpus (docs/fuzzing.md).
#   fuzz/smoke.sh                      each target ~20 s; new inputs go to a temporary directory
#   FUZZ_SECONDS=600 FUZZ_KEEP=1 fuzz/smoke.sh [TARGET...]
#                                      the long runs of docs/fuzzing.md, new inputs kept in fuzz/corpus/TARGET
#   FUZZ_LOG_DIR=DIR                   keep each target's libFuzzer log as DIR/TARGET.log
# Skips (exit 0) where there is no nightly toolchain or no cargo-fuzz. Exits non-zero if a target crashes,
# panics, hangs (> 10 s on one input) or goes beyond 2 GB; the input is then in fuzz/artifacts/TARGET/.
set -euo pipefail
cd "$(dirname "$0")"

if ! cargo +nightly --version >/dev/null 2>&1 || ! cargo +nightly fuzz --version >/dev/null 2>&1; then
    echo "skipped: no nightly toolchain / cargo-fuzz"
    exit 0
fi

seconds="${FUZZ_SECONDS:-20}"
if [ "$#" -gt 0 ]; then
    targets=("$@")
else
    mapfile -t targets < <(cargo +nightly fuzz list)
fi

scratch="$(mktemp -d)"
trap 'rm -rf "$scratch"' EXIT
if ! cargo +nightly fuzz build >"$scratch/build.log" 2>&1; then
    cat "$scratch/build.log"
    exit 1
fi
status=0
for t in "${targets[@]}"; do
    mkdir -p "corpus/$t" "artifacts/$t"
    if [ "${FUZZ_KEEP:-0}" = 1 ]; then
        dirs=("corpus/$t")
    else
        mkdir -p "$scratch/$t"
        dirs=("$scratch/$t" "corpus/$t")
    fi
    log="${FUZZ_LOG_DIR:-$scratch}/$t.log"
    start=$(date +%s)
    # One fuzzing process per target, in-process (no -jobs/-workers: those fork children that log to files).
    if cargo +nightly fuzz run "$t" "${dirs[@]}" -- -max_total_time="$seconds" -rss_limit_mb=2048 -timeout=10 \
        -print_final_stats=1 >"$log" 2>&1; then
        result=ok
    else
        result=FAILED
        status=1
    fi
    last=$(grep -E '^#[0-9]+' "$log" | tail -n 1 || true)
    execs=$(grep -E '^stat::number_of_executed_units' "$log" | awk '{print $2}' || true)
    rate=$(grep -E '^stat::average_exec_per_sec' "$log" | awk '{print $2}' || true)
    echo "$t: $result in $(( $(date +%s) - start )) s, ${execs:-?} executions, ${rate:-?} exec/s; ${last:-no progress line}"
    if [ "$result" = FAILED ]; then
        grep -E 'panicked|ERROR|SUMMARY|Test unit written' "$log" | head -n 20 || true
    fi
done
exit "$status"
