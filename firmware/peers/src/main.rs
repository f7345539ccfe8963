//! One peer of the tflite-rs firmware on QEMU `mps2-an386` (Cortex-M4F), measured the way the
//! firmware is: timer0 calibrated against a loop of known length under `-icount shift=0`, the
//! loop's own cost subtracted, the firmware's bench targets.
//!
//! The peer is chosen by feature (see Cargo.toml); without one the image is the bare harness,
//! whose flash `measure` subtracts. UART0 requests, one per line:
//!
//! | request | answer |
//! |---|---|
//! | `x,y,z,B,D,H` | `t0,t1,t2,t3`, shortest round-trip `f32` |
//! | `bench N` | `bench n=N instructions_per_inference=V inference_stack=S` |
//!
//! Nothing here is part of the product firmware; this crate exists to measure others' code,
//! and tflite-rs's own runtime in the same harness (features `tflite-rs-*`).
#![no_std]
#![no_main]

// At most one peer feature: build.rs refuses more.
mod harness;
mod peer;

use core::fmt::Write;
use core::hint::black_box;

use cortex_m_rt::entry;

use harness::Uart;
use peer::generated::{BENCH_TARGETS, PARAMETER_BYTES, PEER};

/// Longest request line, in bytes.
const MAX_LINE: usize = 128;
/// Largest `N` for `bench N` (as the firmware's protocol).
const MAX_RUNS: u32 = 100_000;

#[entry]
fn main() -> ! {
    let (mut uart, board) = harness::init();
    peer::setup();
    let _ = writeln!(
        uart,
        "ready peer={PEER} parameter_bytes={PARAMETER_BYTES} {}",
        harness::Calibration(&board)
    );
    let mut line = [0u8; MAX_LINE];
    let mut len = 0usize;
    let mut overflow = false;
    loop {
        let byte = uart.read_byte();
        if byte != b'\n' && byte != b';' {
            if len < MAX_LINE {
                line[len] = byte;
                len += 1;
            } else {
                overflow = true;
            }
            continue;
        }
        let text = core::str::from_utf8(&line[..len]).map(str::trim);
        let _ = match (overflow, text) {
            (true, _) => writeln!(uart, "error: line longer than {MAX_LINE} bytes"),
            (false, Err(_)) => writeln!(uart, "error: not UTF-8"),
            (false, Ok("")) => Ok(()),
            (false, Ok(text)) => answer(text, &board, &mut uart),
        };
        len = 0;
        overflow = false;
    }
}

fn answer(text: &str, board: &harness::Board, uart: &mut Uart) -> core::fmt::Result {
    if let Some(n) = text.strip_prefix("bench ") {
        return match n.trim().parse::<u32>() {
            Ok(runs) if (1..=MAX_RUNS).contains(&runs) => {
                let stack = harness::stack_use(&mut || {
                    black_box(peer::infer(black_box(&BENCH_TARGETS[0])));
                });
                let per = per_inference(runs, board);
                writeln!(
                    uart,
                    "bench n={runs} instructions_per_inference={per} inference_stack={stack}"
                )
            }
            _ => writeln!(uart, "error: bench needs a run count in 1..={MAX_RUNS}"),
        };
    }
    let mut x = [0f32; 6];
    let mut fields = text.split(',');
    for (k, slot) in x.iter_mut().enumerate() {
        match fields.next().map(|f| f.trim().parse::<f32>()) {
            Some(Ok(v)) if v.is_finite() => *slot = v,
            _ => {
                return writeln!(
                    uart,
                    "error: field {k}: expected six finite numbers x,y,z,B,D,H"
                )
            }
        }
    }
    if fields.next().is_some() {
        return writeln!(uart, "error: more than six fields");
    }
    let t = peer::infer(&x);
    writeln!(uart, "{},{},{},{}", t[0], t[1], t[2], t[3])
}

/// Instructions per inference over `runs` inferences cycling through the bench targets, minus
/// the same loop with a body that only touches the input (as the firmware's `bench N`).
fn per_inference(runs: u32, board: &harness::Board) -> u64 {
    let n = BENCH_TARGETS.len();
    let total = board.count_instructions(&mut || {
        for i in 0..runs {
            black_box(peer::infer(black_box(&BENCH_TARGETS[i as usize % n])));
        }
    });
    let overhead = board.count_instructions(&mut || {
        for i in 0..runs {
            black_box(black_box(&BENCH_TARGETS[i as usize % n])[0] > 0.0);
        }
    });
    let runs = u64::from(runs);
    (total.saturating_sub(overhead) + runs / 2) / runs
}
