#!/usr/bin/env bash
# All tests: formatting, lints, the library without std for the Cortex-M4F, the test suite
# (unit, integration, insta snapshots, LiteRT interop, firmware in QEMU), then each cargo-fuzz
# target for 30 s (fuzz/run.sh; fails on any crash, hang or out-of-memory). Every step runs even
# when an earlier one fails, so one run shows every problem; the exit status is non-zero if any
# step failed.
set -uo pipefail
cd "$(dirname "$0")/.."
bash .ci/setup || exit 1
failed=()
step() {
  local name=$1; shift
  echo "== $name"
  if ! "$@"; then failed+=("$name"); echo "!! step failed: $name"; fi
}
step "cargo fmt --check" cargo fmt --all -- --check
step "cargo clippy" cargo clippy --locked --all-targets -- -D warnings
step "no_std library for thumbv7em-none-eabihf" \
  cargo build --locked --lib --no-default-features --target thumbv7em-none-eabihf
# The Cortex-M4F code paths (inline and naked assembly under cfg(tflite_arm_dsp)) are only
# compiled for the thumbv7em target, so they are linted there, and so is the firmware crate in
# each of its builds.
step "cargo clippy, library for thumbv7em-none-eabihf" \
  cargo clippy --locked --lib --no-default-features --target thumbv7em-none-eabihf -- -D warnings
step "cargo clippy, library for thumbv7em-none-eabihf with elementwise and int16" \
  cargo clippy --locked --lib --no-default-features --features elementwise,int16 \
  --target thumbv7em-none-eabihf -- -D warnings
step "firmware cargo fmt --check" bash -c 'cd firmware && cargo fmt -- --check'
for features in qemu apollo3 qemu,compiled apollo3,compiled qemu,ik-bench qemu,kernel-check qemu,kernel-check,int16 qemu,elementwise qemu,int16 qemu,elementwise,int16; do
  step "firmware cargo clippy --features $features" bash -c "cd firmware && \
    cargo clippy --locked --features $features --target thumbv7em-none-eabihf --all-targets -- -D warnings"
done
step "cargo test" cargo test --locked --no-fail-fast
step "fuzz, 30 s per target" bash fuzz/run.sh 30
if [ ${#failed[@]} -gt 0 ]; then
  echo "FAILED steps: ${failed[*]}"
  exit 1
fi
echo "all steps passed"
