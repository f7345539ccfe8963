#!/usr/bin/env bash
# Runs every cargo-fuzz target for a bounded time and fails if any of them finds a crash,
# a hang (an input slower than 10 s) or an out-of-memory (over 2 GiB).
#
#   bash fuzz/run.sh                 # 30 s per target: the CI setting
#   bash fuzz/run.sh 3600            # one hour per target
#   bash fuzz/run.sh 600 model       # one target
#
# Needs the nightly toolchain and cargo-fuzz (`bash .ci/setup` installs both: `rustup toolchain
# install nightly --profile minimal`, `cargo install cargo-fuzz --version 0.13.2 --locked`);
# tests/all.sh runs `bash fuzz/run.sh 30` as its last step. Seeds: fuzz/seeds/<target>/ (committed, small) plus,
# for `model`, every .tflite under fixtures/ and, for `model_json`, every model.json under
# fixtures/. New inputs the fuzzer keeps go to fuzz/work-corpus/<target>/ (not committed; a
# later run starts from them). A crash input lands in fuzz/artifacts/<target>/; reproduce it
# with `cargo +nightly fuzz run <target> <file>` and turn it into a test in tests/robustness*.rs.
# The executions per target are printed at the end and written to fuzz/last-run.txt.
set -euo pipefail
cd "$(dirname "$0")"
seconds=${1:-30}
shift || true
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(model protocol_line model_json)
target_dir=${CARGO_TARGET_DIR:-$PWD/target}

status=0
summary=""
for t in "${targets[@]}"; do
    work=work-corpus/$t
    mkdir -p "$work" "artifacts/$t"
    cp -n seeds/"$t"/* "$work"/ 2>/dev/null || true
    case $t in
        model) find ../fixtures -name '*.tflite' -exec cp -n {} "$work"/ \; ;;
        model_json) find ../fixtures -name '*.json' -size -64k -exec grep -l '"tflite-rs/mlp@1"' {} + \
                        | xargs -r -I{} cp -n {} "$work"/ ;;
    esac
    log=$(mktemp)
    echo "== fuzz $t for ${seconds}s ($(ls "$work" | wc -l) corpus files)"
    if cargo +nightly fuzz run --target-dir "$target_dir" "$t" "$work" -- \
        -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 -max_len=65536 \
        -print_final_stats=1 -artifact_prefix="artifacts/$t/" >"$log" 2>&1; then
        result=ok
    else
        result=FAILED
        status=1
        tail -60 "$log"
    fi
    execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
    rate=$(sed -n 's/^stat::average_exec_per_sec: *//p' "$log" | tail -1)
    line="$t: $result, ${execs:-?} executions in ${seconds}s (${rate:-?}/s), corpus $(ls "$work" | wc -l)"
    echo "$line"
    summary+="$line"$'\n'
    rm -f "$log"
done
printf '%s' "$summary" > last-run.txt
echo "== summary"; cat last-run.txt
exit $status
