#!/usr/bin/env bash
# All tests: formatting, lints, the library without std for the Cortex-M4F, the test suite
# (unit, integration, insta snapshots, LiteRT interop, firmware in QEMU).
set -euo pipefail
cd "$(dirname "$0")/.."
bash .ci/setup
echo "== cargo fmt --check"; cargo fmt --all -- --check
echo "== cargo clippy"; cargo clippy --locked --all-targets -- -D warnings
echo "== no_std library for thumbv7em-none-eabihf"
cargo build --locked --lib --no-default-features --target thumbv7em-none-eabihf
echo "== cargo test"; cargo test --locked
