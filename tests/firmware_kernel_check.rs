//! The kernels' on-device self-check: firmware/src/kernel_check.rs, built for the QEMU board
//! (`--features qemu,kernel-check,int16 --bin kernel-check`) and run under `qemu-system-arm -M
//! mps2-an386`. It runs the fully-connected kernels as the Cortex-M4F executes them (the naked
//! assembly of src/micro/kernels/simd.rs, which the host tests never reach) against plain
//! reference loops over tens of thousands of shapes and data, and must report no mismatch.

mod firmware_support;

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use firmware_support::{build_bin, field, require_tool};

/// The check covers 44 cases per shape over 594 shapes, twice (2 of them the fused in-range
/// int8 kernel), 792 hybrid cases on arena offsets and 2,804 cases of the hybrid quantization
/// and epilogue: fewer means a part was lost.
const MIN_CASES: u64 = 55_868;
/// Cases on the compiled firmware's stream layouts: of the int8 cases with batch 1 (3,564),
/// the 2,835 that `stream_words` folds (the others have a shift below −23 or a bias near 2^31
/// with a left shift, which it refuses), and every hybrid case with batch 1 (2,376).
const MIN_STREAM_CASES: u64 = 2_835 + 2_376;

/// In-range int8 cases the fused kernel takes: those with a bias, at least 4 inputs and 4
/// rows and an input offset other than −128 (the others go to the general kernel).
const MIN_FUSED_CASES: u64 = 662;

/// Hybrid cases the arena-offset kernel (`fully_connected_hybrid_at`, the interpreter's usual
/// hybrid path) takes: of the 792 batch-1 cases with an f32 bias (per-channel and per-tensor
/// scales, each run with an aligned and a misaligned output), the aligned ones of at least 4
/// inputs and 4 rows.
const MIN_ARENA_CASES: u64 = 512;

/// int16 × int8 FC cases (the firmware's `int16` feature): every shape of the int8 sweep and
/// three rows of 511 to 520 inputs, batches 1 and 2, per channel or per tensor, with or
/// without bias.
const MIN_INT16_CASES: u64 = 2_472;

/// QEMU needs about 5 s; a hang fails the test rather than blocking it.
const TIMEOUT: Duration = Duration::from_secs(180);

#[test]
fn kernels_match_the_reference_loops_on_the_cortex_m4f() {
    require_tool("qemu-system-arm");
    let elf = build_bin(
        "kernel-check",
        "qemu,kernel-check,int16",
        "kernel-check",
        None,
    );

    let start = Instant::now();
    let mut child = Command::new("qemu-system-arm")
        .args(["-M", "mps2-an386", "-cpu", "cortex-m4", "-nographic"])
        .args(["-icount", "shift=0"])
        .args(["-semihosting-config", "enable=on,target=native"])
        .arg("-kernel")
        .arg(&elf)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("start qemu-system-arm");
    // The report is one short line: the pipe cannot fill before QEMU exits.
    let status = loop {
        if let Some(status) = child.try_wait().expect("wait for qemu") {
            break status;
        }
        if start.elapsed() > TIMEOUT {
            let _ = child.kill();
            let _ = child.wait();
            panic!("the kernel check did not finish within {TIMEOUT:?}");
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let elapsed = start.elapsed();
    let stdout = child.wait_with_output().expect("qemu output").stdout;
    let text = String::from_utf8_lossy(&stdout);
    println!("{} ({elapsed:.1?} in QEMU)", text.trim_end());

    let line = text
        .lines()
        .find(|l| l.starts_with("kernel-check "))
        .unwrap_or_else(|| panic!("no kernel-check report in the output:\n{text}"));
    let number = |key: &str| -> u64 {
        field(line, key)
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("no {key}= in {line:?}"))
    };
    assert_eq!(
        number("mismatches"),
        0,
        "the kernels differ from the reference loops: {line}"
    );
    let cases = number("cases");
    assert!(
        cases >= MIN_CASES,
        "only {cases} cases ran (expected ≥ {MIN_CASES}): {line}"
    );
    let stream = number("stream_cases");
    assert!(
        stream >= MIN_STREAM_CASES,
        "only {stream} stream-layout cases ran (expected ≥ {MIN_STREAM_CASES}): {line}"
    );
    let fused = number("fused_cases");
    assert!(
        fused >= MIN_FUSED_CASES,
        "only {fused} cases ran on the fused int8 kernel (expected ≥ {MIN_FUSED_CASES}): {line}"
    );
    let int16 = number("int16_cases");
    assert!(
        int16 >= MIN_INT16_CASES,
        "only {int16} int16 FC cases ran (expected ≥ {MIN_INT16_CASES}): {line}"
    );
    let arena = number("arena_cases");
    assert!(
        arena >= MIN_ARENA_CASES,
        "only {arena} hybrid cases ran on arena offsets (expected ≥ {MIN_ARENA_CASES}): {line}"
    );
    // Huge inputs and weights overflow some float sums: the kernels clamp those to
    // ±FLT_MAX as TFLite's float FC does (checked above, bit for bit), so some must occur.
    let overflows = number("fc_overflows");
    assert!(
        overflows > 0,
        "no float FC sum overflowed, so the ±FLT_MAX clamp went unchecked: {line}"
    );
    assert!(status.success(), "QEMU exited with {status} after: {line}");
}
