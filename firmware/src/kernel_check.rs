//! Kernel self-check for the QEMU board (`--features qemu,kernel-check --bin kernel-check`; with
//! `int16` also the int16 × int8 FC, 2,472 cases, see the `int16` module at the end):
//! the fully-connected kernels as the Cortex-M4F runs them (the naked assembly behind
//! `cfg(tflite_arm_dsp)`: float FC groups with VLDM/VMLA/VCVTB, int8 SMLAD dot products) against
//! plain reference loops written here, over many shapes and random data from a fixed PRNG.
//!
//! Shapes (twice, with fresh data): `in_dim` 1..=17 and 31, 32, 33, 49, 50, 63, 64, 99, 100, 101; rows 1..=9, 50, 100;
//! batches 1 and 2. Per shape: float FC with every weight placement (native f32, little-endian
//! f32 at byte offsets 0..=3, float16 at byte offsets 0..=2) times every bias (none, native
//! f32, little-endian f32 at an odd offset, float16), the activations rotating; int8 FC with
//! per-tensor and per-channel requantization, with and without bias, random zero points and
//! clamps; the fused per-channel int8 kernel the interpreter uses when every multiplier and
//! shift is in the single-word range (`fully_connected_i8_in_range`: shifts −31..=−1, the
//! extremes often, multipliers up to i32::MAX and down to i32::MIN + 2, with and without
//! bias, from a generator of its own); hybrid FC with per-tensor and per-channel scales,
//! symmetric and asymmetric input quantization: 44 cases per shape, 52,272 in all, and 2,804
//! cases of the hybrid quantization and epilogue (`quantize_checks`): 55,076 (about 5 s in
//! QEMU). Each int8 case with
//! batch 1 also runs on the compiled firmware's stream layout (`stream_words` then the
//! `fully_connected_i8_stream` assembly) against the same reference outputs: 2,835 cases, the
//! other 729 being layers `stream_words` refuses (shift below −23, bound near 2^31); each hybrid
//! case with batch 1 on the hybrid stream layout (`stream_words_hybrid`, then
//! `fully_connected_hybrid_stream`). Values include ±0, subnormals, tiny and huge floats and the int8 extremes.
//!
//! Float outputs must match the reference bit for bit; outputs past the slice must stay as
//! they were. The answer is one UART line, `kernel-check cases=N mismatches=M` (and on a
//! mismatch the first failing case), then the emulation exits with success only when M = 0.
#![no_std]
#![no_main]

#[cfg(not(feature = "qemu"))]
compile_error!("kernel-check runs on the QEMU board: --features qemu,kernel-check");

// The board and memory modules of the firmware, of which the check uses a part (UART, exit,
// panic handler).
#[allow(dead_code, unused_imports)]
mod board;
#[allow(dead_code)]
mod memory;
mod noheap;

use core::fmt::{self, Write};

use cortex_m_rt::entry;
use cortex_m_semihosting::debug;
use tflite_rs::micro::kernels::{
    fully_connected_f32, fully_connected_hybrid, fully_connected_hybrid_at,
    fully_connected_hybrid_stream, fully_connected_i8, fully_connected_i8_in_range,
    fully_connected_i8_stream, quantize_row, quantize_row_offset, relu_bits_bound,
    row_requantization, stream_words, stream_words_hybrid, FloatActivation, FloatData, HybridLayer,
    InputQuantization, Int8FcParams, Requantize, StreamLayer, StreamShape, WeightScales,
};

extern "C" {
    /// cortex-m-rt's handler for any exception or interrupt without one of its own.
    fn DefaultHandler();
}

/// The device part of the vector table (cortex-m-rt's `device` feature), as in main.rs.
#[link_section = ".vector_table.interrupts"]
#[no_mangle]
pub static __INTERRUPTS: [unsafe extern "C" fn(); 1] = [DefaultHandler];

const IN_DIMS: [usize; 27] = [
    1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 31, 32, 33, 49, 50, 63, 64, 99, 100,
    101,
];
const ROWS: [usize; 11] = [1, 2, 3, 4, 5, 6, 7, 8, 9, 50, 100];
/// Sweeps over all shapes, each with fresh random data.
const ROUNDS: usize = 2;
const MAX_IN: usize = 101;
const MAX_ROWS: usize = 100;
const MAX_BATCHES: usize = 2;
const MAX_W: usize = MAX_IN * MAX_ROWS;
const MAX_OUT: usize = MAX_ROWS * MAX_BATCHES;
/// Words of the largest stream layer (the compiled firmware's int8 FC layout).
const STREAM_WORDS: usize = StreamShape::new(MAX_IN, MAX_ROWS).words();
/// Output values past the slice handed to the kernel, which must stay untouched.
const GUARD: usize = 4;
/// The arena of the arena-offset hybrid cases: input, output and scratch row with gaps.
const ARENA_BYTES: usize = 4 * MAX_IN + 4 * MAX_ROWS + MAX_IN + 64;
const ARENA_FILL: u8 = 0xa5;
const SENTINEL_F32: u32 = 0x7fa5_a5a5;
const SENTINEL_I8: i8 = 0x5a;

const ACTIVATIONS: [FloatActivation; 4] = [
    FloatActivation::None,
    FloatActivation::Relu,
    FloatActivation::ReluN1To1,
    FloatActivation::Relu6,
];

/// xorshift32: deterministic, no state beyond one word.
struct Rng(u32);

impl Rng {
    fn next(&mut self) -> u32 {
        let mut x = self.0;
        x ^= x << 13;
        x ^= x >> 17;
        x ^= x << 5;
        self.0 = x;
        x
    }

    fn below(&mut self, n: u32) -> u32 {
        self.next() % n
    }

    fn range(&mut self, lo: i32, hi: i32) -> i32 {
        lo + self.below((hi - lo + 1) as u32) as i32
    }

    /// A finite f32; with `extremes`, a quarter are ±0, subnormals, tiny, large or huge.
    fn float(&mut self, extremes: bool) -> f32 {
        let r = self.next();
        let sign = r & 0x8000_0000;
        let mantissa = self.next() & 0x007f_ffff;
        let kind = if extremes { r & 15 } else { 15 };
        let exponent = |lo: u32, span: u32| (lo + (r >> 8) % span) << 23;
        let bits = match kind {
            0 => 0,
            1 => mantissa | 1,
            2 => exponent(127 + 30, 31) | mantissa,
            3 => exponent(127 - 60, 31) | mantissa,
            4 => exponent(127 + 100, 28) | mantissa,
            _ => exponent(127 - 4, 9) | mantissa,
        };
        f32::from_bits(sign | bits)
    }

    /// Finite float16 bits; with `extremes`, a quarter are ±0, subnormals or near the maximum.
    fn half(&mut self, extremes: bool) -> u16 {
        let r = self.next();
        let sign = (r & 0x8000) as u16;
        let mantissa = ((r >> 16) & 0x3ff) as u16;
        let kind = if extremes { (r >> 26) & 7 } else { 7 };
        let bits = match kind {
            0 => 0,
            1 => mantissa | 1,
            2 => (30 << 10) | mantissa,
            _ => ((10 + (r >> 12) % 11) as u16) << 10 | mantissa,
        };
        sign | bits
    }

    /// An int8 value; with `extremes`, half are -128, 127 or 0.
    fn int8(&mut self, extremes: bool) -> i8 {
        let r = self.next();
        if extremes && r & 1 == 0 {
            [-128, 127, 0, -128][(r >> 1) as usize & 3]
        } else {
            (r >> 8) as u8 as i8
        }
    }
}

/// Float16 bits to f32, written plainly: `m · 2^-24` for subnormals, `(1024 + m) · 2^(e-25)`
/// otherwise (exact in f32; the generator makes no infinities or NaN).
fn half_to_f32(h: u16) -> f32 {
    let e = i32::from((h >> 10) & 0x1f);
    let m = f32::from(h & 0x3ff);
    let pow2 = |k: i32| f32::from_bits(((k + 127) as u32) << 23);
    let magnitude = if e == 0 {
        m * pow2(-24)
    } else {
        (1024.0 + m) * pow2(e - 25)
    };
    if h & 0x8000 != 0 {
        -magnitude
    } else {
        magnitude
    }
}

/// The activation as TFLite's clamp: lower bound first, then upper; NaN passes.
fn activate(act: FloatActivation, v: f32) -> f32 {
    let (lo, hi) = match act {
        FloatActivation::None => return v,
        FloatActivation::Relu => (0.0, f32::INFINITY),
        FloatActivation::ReluN1To1 => (-1.0, 1.0),
        FloatActivation::Relu6 => (0.0, 6.0),
    };
    clamp_ref(v, lo, hi)
}

/// Lower bound first, then upper, by compares (a NaN passes).
fn clamp_ref(v: f32, lo: f32, hi: f32) -> f32 {
    let v = if v < lo { lo } else { v };
    if v > hi {
        hi
    } else {
        v
    }
}

/// The float FULLY_CONNECTED's clamp in TFLite's reference kernel: `CalculateActivationRange`
/// gives NONE and RELU an upper bound of `FLT_MAX` (and NONE a lower one of `−FLT_MAX`), so
/// an overflow to ±∞ comes out as ±`FLT_MAX`; NaN passes. (The hybrid kernel clamps as
/// [`activate`] does, like TFLite's `ApplyActivationToVector`.)
fn activate_fc(act: FloatActivation, v: f32) -> f32 {
    let (lo, hi) = match act {
        FloatActivation::None => (f32::MIN, f32::MAX),
        FloatActivation::Relu => (0.0, f32::MAX),
        FloatActivation::ReluN1To1 => (-1.0, 1.0),
        FloatActivation::Relu6 => (0.0, 6.0),
    };
    clamp_ref(v, lo, hi)
}

/// TFLite's `MultiplyByQuantizedMultiplier` (single rounding), in 64 bits, saturated.
fn requantize_ref(x: i32, multiplier: i32, shift: i32) -> i32 {
    let total = 31 - shift;
    let round = 1i64 << (total - 1);
    let v = (i64::from(x) * i64::from(multiplier) + round) >> total;
    v.clamp(i64::from(i32::MIN), i64::from(i32::MAX)) as i32
}

#[repr(C, align(16))]
struct Aligned<T>(T);

/// All buffers, on the stack (about 120 KB of the 256 KB RAM).
struct Buffers {
    x: [f32; MAX_IN * MAX_BATCHES],
    w32: [f32; MAX_W],
    w16: [u16; MAX_W],
    wbytes: Aligned<[u8; 4 * MAX_W + 8]>,
    bias32: [f32; MAX_ROWS],
    bias16: [u16; MAX_ROWS],
    bbytes: Aligned<[u8; 4 * MAX_ROWS + 8]>,
    out: [f32; MAX_OUT + GUARD],
    xi: [i8; MAX_IN * MAX_BATCHES],
    wi: [i8; MAX_W],
    biasi: [i32; MAX_ROWS],
    multipliers: [i32; MAX_ROWS],
    shifts: [i8; MAX_ROWS],
    outi: [i8; MAX_OUT + GUARD],
    scales: [f32; MAX_ROWS],
    scratch: [i8; MAX_IN + GUARD],
    q: [i8; MAX_IN],
    words: [i32; STREAM_WORDS],
    x16: Aligned<[i16; MAX_IN + 8]>,
    y16: Aligned<[i16; MAX_ROWS + 4 + GUARD]>,
    arena: Aligned<[u8; ARENA_BYTES]>,
}

/// The parameters of one case, for the report of the first mismatch.
#[derive(Clone, Copy)]
struct Case {
    kernel: &'static str,
    in_dim: usize,
    rows: usize,
    batches: usize,
    weights: &'static str,
    bias: &'static str,
    mode: &'static str,
    seed: u32,
}

#[derive(Clone, Copy)]
struct Mismatch {
    case: Case,
    /// Output index (batch · rows + row), or past the end for a clobbered guard.
    index: usize,
    got: u32,
    want: u32,
}

struct Check {
    cases: u32,
    mismatches: u32,
    first: Option<Mismatch>,
    /// Int8 cases also run on the stream layout, and those `stream_words` refused.
    stream_cases: u32,
    stream_refused: u32,
    /// In-range int8 cases the fused kernel took (it leaves an input offset of −128, and
    /// shapes below 4 × 4 or without bias, to the general kernel).
    fused_cases: u32,
    /// Hybrid cases run on arena offsets (`fully_connected_hybrid_at`), and those it
    /// declined (as it must: below 4 × 4, a misaligned output, a row it does not quantize).
    arena_cases: u32,
    arena_declined: u32,
    /// Float FC outputs whose reference sum overflowed (±∞ before the clamp), so that
    /// the clamp to ±`FLT_MAX` decided them.
    fc_overflows: u32,
    /// int16 × int8 FC cases (feature `int16`; 0 without it).
    int16_cases: u32,
}

impl Check {
    fn compare(&mut self, case: &Case, index: usize, got: u32, want: u32) {
        if got != want {
            self.mismatches += 1;
            if self.first.is_none() {
                self.first = Some(Mismatch {
                    case: *case,
                    index,
                    got,
                    want,
                });
            }
        }
    }
}

const WEIGHT_KINDS: [&str; 8] = ["f32", "le0", "le1", "le2", "le3", "f16@0", "f16@1", "f16@2"];
const BIAS_KINDS: [&str; 4] = ["none", "f32", "le", "f16"];

fn float_case(
    check: &mut Check,
    rng: &mut Rng,
    b: &mut Buffers,
    (n, rows, batches): (usize, usize, usize),
    (wk, bk, act): (usize, usize, FloatActivation),
) {
    let seed = rng.0;
    let extremes = rng.below(2) == 0;
    let half = wk >= 5;
    for v in &mut b.x[..n * batches] {
        *v = rng.float(extremes);
    }
    let nw = n * rows;
    if half {
        for v in &mut b.w16[..nw] {
            *v = rng.half(extremes);
        }
        let at = wk - 5;
        for (i, v) in b.w16[..nw].iter().enumerate() {
            b.wbytes.0[at + 2 * i..at + 2 * i + 2].copy_from_slice(&v.to_le_bytes());
        }
    } else {
        for v in &mut b.w32[..nw] {
            *v = rng.float(extremes);
        }
        if wk >= 1 {
            let at = wk - 1;
            for (i, v) in b.w32[..nw].iter().enumerate() {
                b.wbytes.0[at + 4 * i..at + 4 * i + 4].copy_from_slice(&v.to_le_bytes());
            }
        }
    }
    // Little-endian f32: an odd offset; float16: 0 or 2 (aligned halves) or 1.
    let bias_at = if bk == 3 {
        rng.below(3) as usize
    } else {
        (rng.below(4) as usize) | 1
    };
    match bk {
        1 | 2 => {
            for v in &mut b.bias32[..rows] {
                *v = rng.float(extremes);
            }
            for (i, v) in b.bias32[..rows].iter().enumerate() {
                b.bbytes.0[bias_at + 4 * i..bias_at + 4 * i + 4].copy_from_slice(&v.to_le_bytes());
            }
        }
        3 => {
            for v in &mut b.bias16[..rows] {
                *v = rng.half(extremes);
            }
            for (i, v) in b.bias16[..rows].iter().enumerate() {
                b.bbytes.0[bias_at + 2 * i..bias_at + 2 * i + 2].copy_from_slice(&v.to_le_bytes());
            }
        }
        _ => {}
    }
    let weights = match wk {
        0 => FloatData::Native(&b.w32[..nw]),
        1..=4 => FloatData::LittleEndian(&b.wbytes.0[wk - 1..wk - 1 + 4 * nw]),
        _ => FloatData::Half(&b.wbytes.0[wk - 5..wk - 5 + 2 * nw]),
    };
    let bias = match bk {
        1 => Some(FloatData::Native(&b.bias32[..rows])),
        2 => Some(FloatData::LittleEndian(
            &b.bbytes.0[bias_at..bias_at + 4 * rows],
        )),
        3 => Some(FloatData::Half(&b.bbytes.0[bias_at..bias_at + 2 * rows])),
        _ => None,
    };
    let total = rows * batches;
    for v in &mut b.out {
        *v = f32::from_bits(SENTINEL_F32);
    }
    fully_connected_f32(
        &b.x[..n * batches],
        weights,
        bias,
        &mut b.out[..total],
        n,
        rows,
        act,
    );
    check.cases += 1;
    let case = Case {
        kernel: "f32",
        in_dim: n,
        rows,
        batches,
        weights: WEIGHT_KINDS[wk],
        bias: BIAS_KINDS[bk],
        mode: act_name(act),
        seed,
    };
    for batch in 0..batches {
        let x = &b.x[batch * n..batch * n + n];
        for c in 0..rows {
            let mut acc = 0.0f32;
            for (d, &xv) in x.iter().enumerate() {
                let w = if half {
                    half_to_f32(b.w16[c * n + d])
                } else {
                    b.w32[c * n + d]
                };
                acc += xv * w;
            }
            let bias = match bk {
                1 | 2 => b.bias32[c],
                3 => half_to_f32(b.bias16[c]),
                _ => 0.0,
            };
            let want = activate_fc(act, acc + bias);
            if (acc + bias).is_infinite() && want.is_finite() {
                check.fc_overflows += 1;
            }
            let i = batch * rows + c;
            check.compare(&case, i, b.out[i].to_bits(), want.to_bits());
        }
    }
    for i in total..total + GUARD {
        check.compare(&case, i, b.out[i].to_bits(), SENTINEL_F32);
    }
}

fn act_name(act: FloatActivation) -> &'static str {
    match act {
        FloatActivation::None => "none",
        FloatActivation::Relu => "relu",
        FloatActivation::ReluN1To1 => "relu_n1_to_1",
        FloatActivation::Relu6 => "relu6",
    }
}

fn int8_case(
    check: &mut Check,
    rng: &mut Rng,
    b: &mut Buffers,
    (n, rows, batches): (usize, usize, usize),
    (per_channel, with_bias, clamp, in_range): (bool, bool, u32, bool),
) {
    let seed = rng.0;
    let extremes = rng.below(2) == 0;
    for v in &mut b.xi[..n * batches] {
        *v = rng.int8(extremes);
    }
    for v in &mut b.wi[..n * rows] {
        *v = rng.int8(extremes);
    }
    // Aligned as a bias read in place from an aligned model is (the fused kernel needs it).
    let mut bias_bytes = Aligned([0u8; 4 * MAX_ROWS]);
    for (c, v) in b.biasi[..rows].iter_mut().enumerate() {
        *v = match rng.below(16) {
            0 => i32::MAX - rng.range(0, 1000),
            1 => i32::MIN + rng.range(0, 1000),
            _ => rng.range(-(1 << 20), 1 << 20),
        };
        bias_bytes.0[4 * c..4 * c + 4].copy_from_slice(&v.to_le_bytes());
    }
    for (m, s) in b.multipliers[..rows].iter_mut().zip(&mut b.shifts[..rows]) {
        *m = match rng.below(16) {
            0 => 0,
            1 => i32::MAX,
            // The most negative multiplier the single-word range admits.
            2 if in_range => i32::MIN + 2,
            _ => (1 << 30) | (rng.next() >> 2) as i32,
        };
        // In range: every shift −31..=−1, the extremes often.
        *s = if in_range {
            match rng.below(8) {
                0 => -31,
                1 => -1,
                _ => rng.range(-31, -1),
            }
        } else {
            rng.range(-24, 3)
        } as i8;
    }
    let input_offset = match rng.below(8) {
        0 => -128,
        1 => 128,
        2 => 0,
        _ => rng.range(-128, 128),
    };
    let output_offset = rng.range(-128, 127);
    let (act_min, act_max) = match clamp {
        0 => (-128, 127),
        1 => (output_offset, 127),
        _ => {
            let a = rng.range(-128, 127);
            let z = rng.range(-128, 127);
            (a.min(z), a.max(z))
        }
    };
    let params = Int8FcParams {
        input_offset,
        output_offset,
        act_min,
        act_max,
    };
    let requantize = requantization(&b.multipliers, &b.shifts, rows, per_channel);
    let total = rows * batches;
    let mut wants = [0i8; MAX_ROWS];
    b.outi.iter_mut().for_each(|v| *v = SENTINEL_I8);
    let bias: &[u8] = if with_bias {
        &bias_bytes.0[..4 * rows]
    } else {
        &[]
    };
    // The fused kernel takes every case with a bias and at least 4 × 4 (it says whether it
    // did; the others run the general kernel, as in the interpreter).
    let (x, w, y) = (
        &b.xi[..n * batches],
        &b.wi[..n * rows],
        &mut b.outi[..total],
    );
    let per_row = (&b.multipliers[..rows], &b.shifts[..rows]);
    let fused = in_range && fully_connected_i8_in_range(x, w, bias, y, n, rows, params, per_row);
    check.fused_cases += u32::from(fused);
    if !fused {
        fully_connected_i8(x, w, bias, y, n, rows, params, requantize);
    }
    check.cases += 1;
    let case = Case {
        kernel: if in_range { "int8_in_range" } else { "int8" },
        in_dim: n,
        rows,
        batches,
        weights: if per_channel {
            "per_channel"
        } else {
            "per_tensor"
        },
        bias: if with_bias { "i32" } else { "none" },
        mode: ["full", "relu", "random"][clamp as usize],
        seed,
    };
    for batch in 0..batches {
        let x = &b.xi[batch * n..batch * n + n];
        for (c, slot) in wants[..rows].iter_mut().enumerate() {
            let mut acc = 0i32;
            for (d, &xv) in x.iter().enumerate() {
                let w = i32::from(b.wi[c * n + d]);
                acc = acc.wrapping_add(w * (i32::from(xv) + input_offset));
            }
            if with_bias {
                acc = acc.wrapping_add(b.biasi[c]);
            }
            let (m, s) = if per_channel {
                (b.multipliers[c], b.shifts[c])
            } else {
                (b.multipliers[0], b.shifts[0])
            };
            let v = requantize_ref(acc, m, i32::from(s)).saturating_add(output_offset);
            let want = v.max(act_min).min(act_max) as i8;
            let i = batch * rows + c;
            check.compare(&case, i, b.outi[i] as u8 as u32, want as u8 as u32);
            if batch == 0 {
                *slot = want;
            }
        }
    }
    for i in total..total + GUARD {
        check.compare(&case, i, b.outi[i] as u8 as u32, SENTINEL_I8 as u8 as u32);
    }
    if batches == 1 && !in_range {
        stream_case(check, b, (n, rows), bias, params, per_channel, &wants, case);
    }
}

/// The case's requantization: the first `rows` multipliers and shifts, or the first pair for
/// the whole tensor.
fn requantization<'a>(
    multipliers: &'a [i32],
    shifts: &'a [i8],
    rows: usize,
    per_channel: bool,
) -> Requantize<'a> {
    if per_channel {
        Requantize::PerChannel {
            multipliers: &multipliers[..rows],
            shifts: &shifts[..rows],
        }
    } else {
        Requantize::PerTensor {
            multiplier: multipliers[0],
            shift: i32::from(shifts[0]),
        }
    }
}

/// The same int8 layer (batch 1) on the stream layout: `stream_words` folds it (or refuses a
/// multiplier or bound it cannot fold exactly), `fully_connected_i8_stream` (the assembly)
/// must give the reference loop's outputs, write nothing past its lanes and ignore whatever
/// the input lanes past `n` hold.
#[allow(clippy::too_many_arguments)]
fn stream_case(
    check: &mut Check,
    b: &mut Buffers,
    (n, rows): (usize, usize),
    bias: &[u8],
    params: Int8FcParams,
    per_channel: bool,
    wants: &[i8; MAX_ROWS],
    case: Case,
) {
    let Buffers {
        xi,
        wi,
        multipliers,
        shifts,
        words,
        x16,
        y16,
        ..
    } = b;
    let requantize = requantization(multipliers, shifts, rows, per_channel);
    let mut at = 0usize;
    let shape = stream_words(
        &wi[..n * rows],
        bias,
        n,
        rows,
        params,
        &|r| row_requantization(requantize, r),
        &mut |w| {
            if let Some(slot) = words.get_mut(at) {
                *slot = w;
            }
            at += 1;
        },
    );
    let Ok(shape) = shape else {
        check.stream_refused += 1;
        return;
    };
    check.stream_cases += 1;
    let case = Case {
        kernel: "int8_stream",
        ..case
    };
    if at != shape.words() {
        check.compare(&case, usize::MAX, at as u32, shape.words() as u32);
        return;
    }
    for (l, v) in x16.0.iter_mut().enumerate() {
        *v = match xi.get(l) {
            Some(&x) if l < n => i16::from(x),
            _ => 0x5a5a,
        };
    }
    y16.0.iter_mut().for_each(|v| *v = 0x5a5a);
    let clamp = (params.act_min != -128 || params.act_max != 127)
        .then_some((params.act_min, params.act_max));
    let layer = StreamLayer {
        words: &words[..at],
        shape,
        clamp,
    };
    let lanes = shape.output_len();
    fully_connected_i8_stream(&x16.0[..shape.input_len()], &mut y16.0[..lanes], &layer);
    for (c, &want) in wants[..rows].iter().enumerate() {
        check.compare(
            &case,
            c,
            y16.0[c] as u16 as u32,
            i16::from(want) as u16 as u32,
        );
    }
    for i in lanes..lanes + GUARD {
        check.compare(&case, i, y16.0[i] as u16 as u32, 0x5a5a);
    }
}

fn hybrid_case(
    check: &mut Check,
    rng: &mut Rng,
    b: &mut Buffers,
    (n, rows, batches): (usize, usize, usize),
    (per_channel, mode, bk, act): (bool, InputQuantization, usize, FloatActivation),
) {
    let seed = rng.0;
    let profile = rng.below(8);
    let extremes = profile < 3;
    for v in &mut b.x[..n * batches] {
        *v = match profile {
            // Zero everywhere (±0): the kernel's `act(bias)` case.
            0 => [0.0, -0.0][rng.below(2) as usize],
            // One row zero, the other not.
            1 if rng.below(4) != 0 => 0.0,
            _ => rng.float(extremes),
        };
    }
    for v in &mut b.wi[..n * rows] {
        *v = rng.int8(extremes);
    }
    let mut scale_bytes = [0u8; 4 * MAX_ROWS];
    for (c, s) in b.scales[..rows].iter_mut().enumerate() {
        let r = rng.next();
        *s = f32::from_bits(((127 - 12 + (r >> 23) % 10) << 23) | (r & 0x007f_ffff));
        scale_bytes[4 * c..4 * c + 4].copy_from_slice(&s.to_le_bytes());
    }
    match bk {
        1 => {
            for v in &mut b.bias32[..rows] {
                *v = rng.float(extremes);
            }
        }
        2 => {
            for (i, v) in b.bias16[..rows].iter_mut().enumerate() {
                *v = rng.half(extremes);
                b.bbytes.0[2 * i..2 * i + 2].copy_from_slice(&v.to_le_bytes());
            }
        }
        _ => {}
    }
    let bias = match bk {
        1 => Some(FloatData::Native(&b.bias32[..rows])),
        2 => Some(FloatData::Half(&b.bbytes.0[..2 * rows])),
        _ => None,
    };
    let scales = if per_channel {
        WeightScales::PerChannel(&scale_bytes[..4 * rows])
    } else {
        WeightScales::PerTensor(b.scales[0])
    };
    let total = rows * batches;
    let mut wants = [0f32; MAX_ROWS];
    for v in &mut b.out {
        *v = f32::from_bits(SENTINEL_F32);
    }
    fully_connected_hybrid(
        &b.x[..n * batches],
        &b.wi[..n * rows],
        scales,
        bias,
        &mut b.out[..total],
        &mut b.scratch[..n],
        n,
        rows,
        mode,
        act,
    );
    check.cases += 1;
    let case = Case {
        kernel: "hybrid",
        in_dim: n,
        rows,
        batches,
        weights: if per_channel {
            "per_channel"
        } else {
            "per_tensor"
        },
        bias: ["none", "f32", "f16"][bk],
        mode: match mode {
            InputQuantization::Symmetric => "symmetric",
            InputQuantization::Asymmetric => "asymmetric",
        },
        seed,
    };
    // The kernel's documented formula: an input zero everywhere gives act(bias); otherwise
    // each row quantized (the library's quantize_row), out = bias + (f32)(Σ W·(q − zp)) ·
    // (sf · s_w), then the activation.
    let all_zero = b.x[..n * batches].iter().all(|&v| v == 0.0);
    for batch in 0..batches {
        let (sf, zp) = quantize_row(&b.x[batch * n..batch * n + n], &mut b.q[..n], mode);
        for (c, slot) in wants[..rows].iter_mut().enumerate() {
            let bias = match bk {
                1 => b.bias32[c],
                2 => half_to_f32(b.bias16[c]),
                _ => 0.0,
            };
            let want = if all_zero {
                activate(act, bias)
            } else {
                let mut dot = 0i32;
                for d in 0..n {
                    let w = i32::from(b.wi[c * n + d]);
                    dot = dot.wrapping_add(w * (i32::from(b.q[d]) - zp));
                }
                let s = if per_channel {
                    b.scales[c]
                } else {
                    b.scales[0]
                };
                activate(act, bias + dot as f32 * (sf * s))
            };
            let i = batch * rows + c;
            check.compare(&case, i, b.out[i].to_bits(), want.to_bits());
            if batch == 0 {
                *slot = want;
            }
        }
    }
    for i in total..total + GUARD {
        check.compare(&case, i, b.out[i].to_bits(), SENTINEL_F32);
    }
    if batches == 1 {
        if bk == 1 {
            hybrid_arena_case(check, b, (n, rows), (per_channel, mode, act), &wants, case);
        }
        hybrid_stream_case(
            check,
            b,
            (n, rows),
            (per_channel, mode, bk, act),
            &wants,
            case,
        );
    }
}

/// The same hybrid layer (batch 1, per-channel or per-tensor scales, f32 bias) as the
/// interpreter runs it on the Cortex-M4F, from offsets into an arena
/// (`fully_connected_hybrid_at`; a per-tensor layer of more than 32 rows in windows): input,
/// output and scratch row placed in one of three orders, with gaps, the scratch row at any
/// byte offset; the weights, bias and scales in place as a model holds them. When it takes the
/// layer: the reference loop's outputs bit for bit, the input intact, no byte outside the
/// output and the scratch row touched. When it declines (it must for fewer than 4 rows or
/// inputs and for an output 2 bytes off alignment; it may for rows its assembly quantizer does
/// not take): nothing touched at all.
fn hybrid_arena_case(
    check: &mut Check,
    b: &mut Buffers,
    (n, rows): (usize, usize),
    (per_channel, mode, act): (bool, InputQuantization, FloatActivation),
    wants: &[f32; MAX_ROWS],
    case: Case,
) {
    let Buffers {
        x,
        wi,
        scales,
        bias32,
        wbytes,
        bbytes,
        arena,
        ..
    } = b;
    let case = Case {
        kernel: "hybrid_arena",
        ..case
    };
    // The model's constants: int8 weights, then f32 bias and scales, each aligned.
    for (d, &w) in wbytes.0.iter_mut().zip(wi[..n * rows].iter()) {
        *d = w as u8;
    }
    for (c, (&bv, &sv)) in bias32[..rows].iter().zip(scales[..rows].iter()).enumerate() {
        bbytes.0[4 * c..4 * c + 4].copy_from_slice(&bv.to_le_bytes());
        wbytes.0[4 * MAX_W - 4 * MAX_ROWS + 4 * c..][..4].copy_from_slice(&sv.to_le_bytes());
    }
    let (w, bias) = (&wbytes.0[..n * rows], &bbytes.0[..4 * rows]);
    let scale_bytes = &wbytes.0[4 * MAX_W - 4 * MAX_ROWS..][..4 * rows];
    // Per tensor: the one scale's bytes, as the interpreter passes them.
    let scales = if per_channel {
        scale_bytes
    } else {
        &scale_bytes[..4]
    };
    // Offsets: 4-byte gaps, the scratch row at any byte, the regions in one of three orders.
    let (xb, yb, qb) = (4 * n, 4 * rows, n);
    let skew = case.seed as usize % 4;
    let (xa, ya, qa) = match (n + rows + case.seed as usize) % 3 {
        0 => (4, 8 + xb, 12 + xb + yb + skew),
        1 => {
            let ya = 4;
            let xa = 8 + yb;
            (xa, ya, xa + xb + 4 + skew)
        }
        _ => {
            let qa = 4 + skew;
            let ya = (qa + qb + 7) / 4 * 4;
            (ya + yb + 4, ya, qa)
        }
    };
    for misaligned in [false, true] {
        let ya = ya + if misaligned { 2 } else { 0 };
        arena.0.iter_mut().for_each(|v| *v = ARENA_FILL);
        for (d, v) in x[..n].iter().enumerate() {
            arena.0[xa + 4 * d..xa + 4 * d + 4].copy_from_slice(&v.to_le_bytes());
        }
        let at = [xa, ya, qa];
        // The interpreter's two instantiations, per channel or per tensor.
        let kernel = if per_channel {
            fully_connected_hybrid_at::<false>
        } else {
            fully_connected_hybrid_at::<true>
        };
        let took = kernel(&mut arena.0, at, (w, n, rows), (bias, scales), mode, act);
        check.cases += 1;
        let must_decline = misaligned || n < 4 || rows < 4;
        if took {
            check.arena_cases += 1;
            check.compare(&case, usize::MAX - 1, u32::from(must_decline), 0);
            for (c, want) in wants[..rows].iter().enumerate() {
                let got = &arena.0[ya + 4 * c..ya + 4 * c + 4];
                let got = u32::from_le_bytes([got[0], got[1], got[2], got[3]]);
                check.compare(&case, c, got, want.to_bits());
            }
        } else {
            check.arena_declined += 1;
        }
        // Outside the output (when taken) and the scratch row (when taken), every byte as it
        // was: the input intact, the gaps and the rest of the arena untouched.
        for (i, &v) in arena.0.iter().enumerate() {
            let written = took && ((ya..ya + yb).contains(&i) || (qa..qa + qb).contains(&i));
            let want = if (xa..xa + xb).contains(&i) {
                x[(i - xa) / 4].to_le_bytes()[(i - xa) % 4]
            } else {
                ARENA_FILL
            };
            if !written {
                check.compare(&case, ARENA_BYTES + i, u32::from(v), u32::from(want));
            }
        }
    }
}

/// The same hybrid layer (batch 1) on the compiled firmware's hybrid stream layout
/// (`stream_words_hybrid`, then `fully_connected_hybrid_stream`: the shared quantizer into
/// 16-bit lanes and the assembly's float epilogue): the reference loop's outputs bit for bit,
/// nothing written past the rows, whatever the lanes past `n` hold.
fn hybrid_stream_case(
    check: &mut Check,
    b: &mut Buffers,
    (n, rows): (usize, usize),
    (per_channel, mode, bk, act): (bool, InputQuantization, usize, FloatActivation),
    wants: &[f32; MAX_ROWS],
    case: Case,
) {
    let Buffers {
        x,
        wi,
        scales,
        bias32,
        bias16,
        out,
        words,
        x16,
        ..
    } = b;
    let scale = |r: usize| if per_channel { scales[r] } else { scales[0] };
    let bias = |r: usize| match bk {
        1 => bias32[r],
        2 => half_to_f32(bias16[r]),
        _ => 0.0,
    };
    let mut at = 0usize;
    let shape = stream_words_hybrid(&wi[..n * rows], &scale, &bias, n, rows, &mut |w| {
        if let Some(slot) = words.get_mut(at) {
            *slot = w;
        }
        at += 1;
    });
    check.stream_cases += 1;
    let case = Case {
        kernel: "hybrid_stream",
        ..case
    };
    let Ok(shape) = shape else {
        check.compare(&case, usize::MAX, 1, 0);
        return;
    };
    if at != shape.hybrid_words() {
        check.compare(&case, usize::MAX, at as u32, shape.hybrid_words() as u32);
        return;
    }
    x16.0.iter_mut().for_each(|v| *v = 0x5a5a);
    out.iter_mut()
        .for_each(|v| *v = f32::from_bits(SENTINEL_F32));
    let layer = HybridLayer {
        words: &words[..at],
        shape,
        in_dim: n,
        out_dim: rows,
        mode,
        activation: act,
        relu_bits_below: relu_bits_bound(act, rows, &scale, &bias),
    };
    fully_connected_hybrid_stream(
        &x[..n],
        &mut x16.0[..shape.input_len()],
        &mut out[..rows],
        &layer,
    );
    for (c, want) in wants[..rows].iter().enumerate() {
        check.compare(&case, c, out[c].to_bits(), want.to_bits());
    }
    for (i, v) in out.iter().enumerate().skip(rows).take(GUARD) {
        check.compare(&case, i, v.to_bits(), SENTINEL_F32);
    }
}

fn run(check: &mut Check, b: &mut Buffers) {
    let mut rng = Rng(0x2545_f491);
    // The fused in-range int8 cases draw from their own generator, so the other cases (and
    // the stream-layout counts the test expects) are the same with or without them.
    let mut rng_in_range = Rng(0x9e37_79b9);
    let mut k = 0usize;
    for _round in 0..ROUNDS {
        for &n in &IN_DIMS {
            for &rows in &ROWS {
                for batches in 1..=MAX_BATCHES {
                    let shape = (n, rows, batches);
                    k += 1;
                    for wk in 0..WEIGHT_KINDS.len() {
                        for bk in 0..BIAS_KINDS.len() {
                            let act = ACTIVATIONS[(k + wk + bk) % 4];
                            float_case(check, &mut rng, b, shape, (wk, bk, act));
                        }
                    }
                    for v in 0..6u32 {
                        let per_channel = v & 1 == 1;
                        let with_bias = (v >> 1) & 1 == 1 || v == 4;
                        let clamp = (v + k as u32) % 3;
                        int8_case(
                            check,
                            &mut rng,
                            b,
                            shape,
                            (per_channel, with_bias, clamp, false),
                        );
                    }
                    // The fused per-channel kernel for in-range requantization (the
                    // interpreter's usual int8 path), with and without bias.
                    for with_bias in [true, false] {
                        let clamp = (k as u32 + u32::from(with_bias)) % 3;
                        let r = &mut rng_in_range;
                        int8_case(check, r, b, shape, (true, with_bias, clamp, true));
                    }
                    for v in 0..4usize {
                        let per_channel = v & 1 == 1;
                        let mode = if v & 2 == 0 {
                            InputQuantization::Symmetric
                        } else {
                            InputQuantization::Asymmetric
                        };
                        let bk = (v + k) % 3;
                        let act = ACTIVATIONS[(v + 2 * k) % 4];
                        hybrid_case(check, &mut rng, b, shape, (per_channel, mode, bk, act));
                    }
                }
            }
        }
    }
}

fn report(out: &mut impl Write, check: &Check) -> fmt::Result {
    write!(
        out,
        "kernel-check cases={} mismatches={} stream_cases={} stream_refused={} fused_cases={} \
         arena_cases={} arena_declined={} fc_overflows={} int16_cases={}",
        check.cases,
        check.mismatches,
        check.stream_cases,
        check.stream_refused,
        check.fused_cases,
        check.arena_cases,
        check.arena_declined,
        check.fc_overflows,
        check.int16_cases
    )?;
    if let Some(m) = check.first {
        let c = m.case;
        write!(
            out,
            " first: kernel={} in_dim={} rows={} batches={} weights={} bias={} mode={} seed={:#010x} \
             index={} got={:#010x} want={:#010x}",
            c.kernel, c.in_dim, c.rows, c.batches, c.weights, c.bias, c.mode, c.seed, m.index,
            m.got, m.want
        )?;
    }
    out.write_char('\n')
}

#[entry]
fn main() -> ! {
    let (mut uart, _board) = board::init();
    let mut buffers = Buffers {
        x: [0.0; MAX_IN * MAX_BATCHES],
        w32: [0.0; MAX_W],
        w16: [0; MAX_W],
        wbytes: Aligned([0; 4 * MAX_W + 8]),
        bias32: [0.0; MAX_ROWS],
        bias16: [0; MAX_ROWS],
        bbytes: Aligned([0; 4 * MAX_ROWS + 8]),
        out: [0.0; MAX_OUT + GUARD],
        xi: [0; MAX_IN * MAX_BATCHES],
        wi: [0; MAX_W],
        biasi: [0; MAX_ROWS],
        multipliers: [0; MAX_ROWS],
        shifts: [0; MAX_ROWS],
        outi: [0; MAX_OUT + GUARD],
        scales: [0.0; MAX_ROWS],
        scratch: [0; MAX_IN + GUARD],
        q: [0; MAX_IN],
        words: [0; STREAM_WORDS],
        x16: Aligned([0; MAX_IN + 8]),
        y16: Aligned([0; MAX_ROWS + 4 + GUARD]),
        arena: Aligned([0; ARENA_BYTES]),
    };
    let mut check = Check {
        cases: 0,
        mismatches: 0,
        first: None,
        stream_cases: 0,
        stream_refused: 0,
        fused_cases: 0,
        arena_cases: 0,
        arena_declined: 0,
        fc_overflows: 0,
        int16_cases: 0,
    };
    run(&mut check, &mut buffers);
    quantize_checks(&mut check, &mut buffers);
    #[cfg(feature = "int16")]
    int16::checks(&mut check);
    let _ = report(&mut uart, &check);
    debug::exit(if check.mismatches == 0 {
        debug::EXIT_SUCCESS
    } else {
        debug::EXIT_FAILURE
    });
    loop {
        cortex_m::asm::wfi();
    }
}

/// Rounds half away from zero to i32, written plainly: truncate, then step where the exact
/// fraction reaches ±½ (saturating, NaN → 0).
fn round_away_f32(y: f32) -> i32 {
    let t = y as i32;
    let f = y - t as f32;
    if f >= 0.5 {
        t.saturating_add(1)
    } else if f <= -0.5 {
        t.saturating_sub(1)
    } else {
        t
    }
}

/// TFLite's `AsymmetricQuantizeFloats` row quantization written plainly (the zero point in
/// f64, as there): (values, scaling factor, zero point). The library's `+` of zero point and
/// rounded value wraps, as its release build always did.
fn quantize_row_ref(x: &[f32], q: &mut [i8], mode: InputQuantization) -> (f32, i32) {
    let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
    for &v in x {
        if v < lo {
            lo = v;
        }
        if v > hi {
            hi = v;
        }
    }
    if x.is_empty() {
        (lo, hi) = (0.0, 0.0);
    }
    let (inv, sf, zp, qmin) = match mode {
        InputQuantization::Symmetric => {
            let range = lo.abs().max(hi.abs());
            if range == 0.0 {
                q.iter_mut().for_each(|v| *v = 0);
                return (1.0, 0);
            }
            (127.0f32 / range, range / 127.0, 0, -127)
        }
        InputQuantization::Asymmetric => {
            let (rmin, rmax) = (lo.min(0.0), hi.max(0.0));
            if rmin == rmax {
                q.iter_mut().for_each(|v| *v = 0);
                return (1.0, 0);
            }
            let sf = (rmax - rmin) / 255.0f32;
            let scale = (f64::from(rmax) - f64::from(rmin)) / 255.0;
            let (a, b) = (f64::from(rmin) / scale, f64::from(rmax) / scale);
            let zp_real = if 128.0 + a.abs() < 127.0 + b.abs() {
                -128.0 - a
            } else {
                127.0 - b
            };
            let zp = if zp_real <= -128.0 {
                -128
            } else if zp_real >= 127.0 {
                127
            } else if zp_real.is_nan() {
                0
            } else {
                let t = zp_real as i32;
                let f = zp_real - f64::from(t);
                t + i32::from(f >= 0.5) - i32::from(f <= -0.5)
            };
            (1.0f32 / sf, sf, zp, -128)
        }
    };
    for (v, o) in x.iter().zip(q.iter_mut()) {
        *o = zp.wrapping_add(round_away_f32(v * inv)).clamp(qmin, 127) as i8;
    }
    (sf, zp)
}

/// `quantize_row` and `quantize_row_offset` (the Cortex-M4F assembly for the range pass and
/// the rounding) against [`quantize_row_ref`]: rows of 0..=130 values, ordinary and extreme
/// floats with NaN, ±∞ and ±0 mixed in, rows of one repeated value, both modes; the values,
/// the bits of the scaling factor, the zero point and what lies past the row all compared.
fn quantize_rows(check: &mut Check) {
    const N: usize = 130;
    const GUARD_Q: usize = 3;
    let mut rng = Rng(0x9e37_79b9);
    let mut x = [0.0f32; N];
    let (mut got, mut want) = ([0i8; N + GUARD_Q], [0i8; N + GUARD_Q]);
    let mut off = [0i16; N + GUARD_Q];
    for round in 0..6u32 {
        for n in 0..=N {
            let seed = rng.0;
            let style = rng.below(6);
            let one = rng.float(true);
            for v in &mut x[..n] {
                *v = match (style, rng.below(24)) {
                    (0, _) => one,
                    (1, _) => [0.0, -0.0][rng.below(2) as usize],
                    (_, 0) => f32::from_bits(0x7fc0_0000 | rng.next() & 0x803f_ffff),
                    (_, 1) => [f32::INFINITY, f32::NEG_INFINITY][rng.below(2) as usize],
                    (2, _) => rng.float(true),
                    _ => rng.float(false),
                };
            }
            // Rows with NaN or ∞ only in later rounds, so most rows take the fast paths.
            if round < 2 {
                for v in &mut x[..n] {
                    if !v.is_finite() {
                        *v = one;
                    }
                }
            }
            for mode in [InputQuantization::Symmetric, InputQuantization::Asymmetric] {
                let case = Case {
                    kernel: "quantize_row",
                    in_dim: n,
                    rows: 1,
                    batches: 1,
                    weights: "-",
                    bias: "-",
                    mode: match mode {
                        InputQuantization::Symmetric => "symmetric",
                        InputQuantization::Asymmetric => "asymmetric",
                    },
                    seed,
                };
                got.iter_mut().for_each(|v| *v = SENTINEL_I8);
                want.iter_mut().for_each(|v| *v = SENTINEL_I8);
                off.iter_mut().for_each(|v| *v = i16::from(SENTINEL_I8));
                let len = n + (round as usize % (GUARD_Q + 1));
                let (sf, zp) = quantize_row(&x[..n], &mut got[..len], mode);
                let sf_off = quantize_row_offset(&x[..n], &mut off[..len], mode);
                let (sf_ref, zp_ref) = quantize_row_ref(&x[..n], &mut want[..len], mode);
                check.cases += 1;
                for i in 0..N + GUARD_Q {
                    check.compare(&case, i, got[i] as u32, want[i] as u32);
                    // Past the row: 0 where the row quantized to zero, else untouched.
                    let want_off = if i < n {
                        i32::from(want[i]) - zp_ref
                    } else {
                        i32::from(want[i])
                    };
                    check.compare(&case, i, i32::from(off[i]) as u32, want_off as u32);
                }
                check.compare(&case, N + GUARD_Q, sf.to_bits(), sf_ref.to_bits());
                check.compare(&case, N + GUARD_Q, sf_off.to_bits(), sf_ref.to_bits());
                check.compare(&case, N + GUARD_Q + 1, zp as u32, zp_ref as u32);
            }
        }
    }
}

/// The hybrid kernel's inline epilogue (f32 bias and per-channel scales, both aligned: the
/// assembly for passes of four rows and for the rest) against a plain loop over
/// [`quantize_row_ref`]: `act(bias + (f32)Σ W·(q − zp) · (sf · s_w))`, or `act(bias)` for
/// an input zero everywhere. Bias and scales include NaN, ±∞ and ±0; every activation,
/// both modes, one and two batches; output past the slice must stay untouched.
fn hybrid_epilogue_rows(check: &mut Check, b: &mut Buffers) {
    const DIMS: [usize; 7] = [1, 3, 4, 5, 6, 50, 100];
    const OUTS: [usize; 11] = [1, 2, 3, 4, 5, 6, 7, 8, 9, 50, 100];
    let mut rng = Rng(0x7f4a_7c15);
    let special = |rng: &mut Rng| match rng.below(6) {
        0 => f32::from_bits(0x7fc0_0000 | rng.next() & 0x8000_ffff),
        1 => [f32::INFINITY, f32::NEG_INFINITY][rng.below(2) as usize],
        _ => [0.0, -0.0][rng.below(2) as usize],
    };
    let mut k = 0;
    for _round in 0..2 {
        for &n in &DIMS {
            for &rows in &OUTS {
                for batches in 1..=MAX_BATCHES {
                    for (v, &act) in ACTIVATIONS.iter().enumerate() {
                        k += 1;
                        let mode = if k % 2 == 0 {
                            InputQuantization::Symmetric
                        } else {
                            InputQuantization::Asymmetric
                        };
                        let seed = rng.0;
                        let zero = rng.below(10) == 0;
                        for x in &mut b.x[..n * batches] {
                            *x = match rng.below(40) {
                                _ if zero => 0.0,
                                0 => special(&mut rng),
                                1..=3 => 0.0,
                                _ => rng.float(v == 0),
                            };
                        }
                        for w in &mut b.wi[..n * rows] {
                            *w = rng.int8(v == 1);
                        }
                        for c in 0..rows {
                            b.bias32[c] = if rng.below(8) == 0 {
                                special(&mut rng)
                            } else {
                                rng.float(true)
                            };
                            let r = rng.next();
                            b.scales[c] = if rng.below(16) == 0 {
                                special(&mut rng)
                            } else {
                                f32::from_bits(
                                    ((127 - 12 + (r >> 23) % 10) << 23) | (r & 0x7f_ffff),
                                )
                            };
                            b.bbytes.0[4 * c..4 * c + 4]
                                .copy_from_slice(&b.scales[c].to_le_bytes());
                        }
                        let total = rows * batches;
                        for v in &mut b.out {
                            *v = f32::from_bits(SENTINEL_F32);
                        }
                        fully_connected_hybrid(
                            &b.x[..n * batches],
                            &b.wi[..n * rows],
                            WeightScales::PerChannel(&b.bbytes.0[..4 * rows]),
                            Some(FloatData::Native(&b.bias32[..rows])),
                            &mut b.out[..total],
                            &mut b.scratch[..n],
                            n,
                            rows,
                            mode,
                            act,
                        );
                        check.cases += 1;
                        let case = Case {
                            kernel: "hybrid-epilogue",
                            in_dim: n,
                            rows,
                            batches,
                            weights: "per_channel",
                            bias: "f32",
                            mode: match mode {
                                InputQuantization::Symmetric => "symmetric",
                                InputQuantization::Asymmetric => "asymmetric",
                            },
                            seed,
                        };
                        let all_zero = b.x[..n * batches].iter().all(|&v| v == 0.0);
                        for batch in 0..batches {
                            let x = &b.x[batch * n..batch * n + n];
                            let (sf, zp) = quantize_row_ref(x, &mut b.q[..n], mode);
                            for c in 0..rows {
                                let want = if all_zero {
                                    activate(act, b.bias32[c])
                                } else {
                                    let mut dot = 0i32;
                                    for d in 0..n {
                                        let w = i32::from(b.wi[c * n + d]);
                                        dot = dot.wrapping_add(w * (i32::from(b.q[d]) - zp));
                                    }
                                    activate(act, b.bias32[c] + dot as f32 * (sf * b.scales[c]))
                                };
                                let i = batch * rows + c;
                                check.compare(&case, i, b.out[i].to_bits(), want.to_bits());
                            }
                        }
                        for i in total..total + GUARD {
                            check.compare(&case, i, b.out[i].to_bits(), SENTINEL_F32);
                        }
                    }
                }
            }
        }
    }
}

/// This file's checks of the hybrid kernel's quantization and epilogue.
fn quantize_checks(check: &mut Check, b: &mut Buffers) {
    quantize_rows(check);
    hybrid_epilogue_rows(check, b);
}

/// The int16 × int8 FULLY_CONNECTED (`fully_connected_i16`: the four-row SMLAD assembly for
/// rows of up to 511 inputs, i64 term by term beyond) against TFLite's int64 accumulation and
/// 128-bit single-rounding requantization written out here, over every `IN_DIMS` × `ROWS`
/// shape and 511, 512, 520 inputs (across the i32 bound), batches 1 and 2, per channel and
/// per tensor, with and without an int64 bias, the int16 and int8 extremes often, random
/// clamps; outputs past the slice must stay as they were.
#[cfg(feature = "int16")]
mod int16 {
    use super::{requantization, Case, Check, Rng, GUARD, IN_DIMS, MAX_BATCHES, ROWS};
    use tflite_rs::micro::kernels::fully_connected_i16;

    const LONG_DIMS: [usize; 3] = [511, 512, 520];
    const LONG_ROWS: [usize; 4] = [1, 4, 5, 50];
    const MAX_IN: usize = 520;
    const MAX_ROWS: usize = 100;
    const MAX_W: usize = 520 * 50;
    const SENTINEL: i16 = 0x5a5a;

    struct Buffers {
        x: [i16; MAX_IN * MAX_BATCHES],
        w: [i8; MAX_W],
        bias: [u8; 8 * MAX_ROWS],
        multipliers: [i32; MAX_ROWS],
        shifts: [i8; MAX_ROWS],
        out: [i16; MAX_ROWS * MAX_BATCHES + GUARD],
    }

    pub(super) fn checks(check: &mut Check) {
        let mut b = Buffers {
            x: [0; MAX_IN * MAX_BATCHES],
            w: [0; MAX_W],
            bias: [0; 8 * MAX_ROWS],
            multipliers: [0; MAX_ROWS],
            shifts: [0; MAX_ROWS],
            out: [0; MAX_ROWS * MAX_BATCHES + GUARD],
        };
        let mut rng = Rng(0x1616_fc16);
        let short = IN_DIMS
            .iter()
            .flat_map(|&n| ROWS.iter().map(move |&r| (n, r)));
        let long = LONG_DIMS
            .iter()
            .flat_map(|&n| LONG_ROWS.iter().map(move |&r| (n, r)));
        for (n, rows) in short.chain(long) {
            for batches in 1..=MAX_BATCHES {
                for v in 0..4u32 {
                    case(
                        check,
                        &mut rng,
                        &mut b,
                        (n, rows, batches),
                        v & 1 == 1,
                        v & 2 == 2,
                    );
                }
            }
        }
    }

    fn int16(rng: &mut Rng, extremes: bool) -> i16 {
        match (extremes, rng.below(4)) {
            (true, 0) => -32768,
            (true, 1) => 32767,
            _ => rng.next() as i16,
        }
    }

    /// TFLite's `MultiplyByQuantizedMultiplier(int64_t, int32_t, int)`: one rounding of the
    /// exact product, in 128 bits, truncated to 32.
    fn requantize_ref(acc: i64, multiplier: i32, shift: i32) -> i32 {
        let total = 31 - shift;
        let v = (i128::from(acc) * i128::from(multiplier) + (1i128 << (total - 1))) >> total;
        v as i32
    }

    fn case(
        check: &mut Check,
        rng: &mut Rng,
        b: &mut Buffers,
        (n, rows, batches): (usize, usize, usize),
        per_channel: bool,
        with_bias: bool,
    ) {
        let seed = rng.0;
        let extremes = rng.below(3) == 0;
        for v in &mut b.x[..n * batches] {
            *v = int16(rng, extremes);
        }
        for v in &mut b.w[..n * rows] {
            *v = match (extremes, rng.below(4)) {
                (true, 0) => -128,
                (true, 1) => 127,
                _ => rng.next() as i8,
            };
        }
        for c in 0..rows {
            let v: i64 = match rng.below(8) {
                0 => i64::from(rng.next() as i32) << 20,
                _ => i64::from(rng.range(-(1 << 24), 1 << 24)),
            };
            b.bias[8 * c..8 * c + 8].copy_from_slice(&v.to_le_bytes());
        }
        for (m, s) in b.multipliers[..rows].iter_mut().zip(&mut b.shifts[..rows]) {
            *m = match rng.below(8) {
                0 => i32::MAX,
                _ => (1 << 30) | (rng.next() >> 2) as i32,
            };
            // What 16x8 layers get (about −25..−5), and the loader's bounds −63..=30.
            *s = match rng.below(16) {
                0 => -63,
                1 => 2,
                _ => rng.range(-30, -3),
            } as i8;
        }
        let (act_min, act_max) = match rng.below(3) {
            0 => (-32768, 32767),
            1 => (0, 32767),
            _ => {
                let (a, z) = (rng.range(-32768, 32767), rng.range(-32768, 32767));
                (a.min(z), a.max(z))
            }
        };
        let requantize = requantization(&b.multipliers, &b.shifts, rows, per_channel);
        let total = rows * batches;
        b.out.iter_mut().for_each(|v| *v = SENTINEL);
        let bias: &[u8] = if with_bias { &b.bias[..8 * rows] } else { &[] };
        fully_connected_i16(
            &b.x[..n * batches],
            &b.w[..n * rows],
            bias,
            &mut b.out[..total],
            n,
            rows,
            (act_min, act_max),
            requantize,
        );
        check.cases += 1;
        check.int16_cases += 1;
        let case = Case {
            kernel: "int16",
            in_dim: n,
            rows,
            batches,
            weights: if per_channel {
                "per_channel"
            } else {
                "per_tensor"
            },
            bias: if with_bias { "i64" } else { "none" },
            mode: if extremes { "extremes" } else { "random" },
            seed,
        };
        for batch in 0..batches {
            let x = &b.x[batch * n..batch * n + n];
            for c in 0..rows {
                let mut acc = 0i64;
                for (d, &xv) in x.iter().enumerate() {
                    acc += i64::from(b.w[c * n + d]) * i64::from(xv);
                }
                if with_bias {
                    let mut le = [0u8; 8];
                    le.copy_from_slice(&b.bias[8 * c..8 * c + 8]);
                    acc = acc.wrapping_add(i64::from_le_bytes(le));
                }
                let k = if per_channel { c } else { 0 };
                let v = requantize_ref(acc, b.multipliers[k], i32::from(b.shifts[k]));
                let want = v.clamp(act_min, act_max) as i16;
                let i = batch * rows + c;
                check.compare(&case, i, b.out[i] as u16 as u32, want as u16 as u32);
            }
        }
        for i in total..total + GUARD {
            check.compare(&case, i, b.out[i] as u16 as u32, SENTINEL as u16 as u32);
        }
    }
}
