//! The loops of the hybrid kernel: its input quantization ([`quantize_row`](super::quantize_row):
//! the range pass over a row's bit patterns, the rounding of bounded values) and its float
//! epilogue. On the Cortex-M4F (`thumbv7em-*-eabihf`) they are assembly; elsewhere (and in
//! the host tests) plain Rust with the same results.
//!
//! Rounding half away from zero of a `y` with `|y| < 2^30`: with `F = trunc(2y)` (exact:
//! doubling is exact and `|2y| < 2^31`), `round_half_away(y) = F − trunc(F / 2)`. Writing
//! `y = n + f`, `n = trunc(y)`, `|f| < 1` of the sign of `y`: `F = 2n + trunc(2f)` with
//! `trunc(2f)` = 1 where `f ≥ ½`, −1 where `f ≤ −½`, else 0, and `trunc(F / 2) = n`. NaN
//! converts to 0 and gives 0, as [`round_half_away_to_i32`](super::round_half_away_to_i32)
//! does. (Checked over every f32 below 2^30 in magnitude, and by `bounded_rounding_*`.)
//!
//! The assembly takes the FPU as the firmware leaves it (IEEE defaults: round to nearest,
//! no flush-to-zero, no default NaN), as the Rust it replaces did; the on-device kernel
//! check compares it with plain loops there, subnormals, NaN and ±∞ included.

/// (signed maximum, unsigned maximum) of the row's bit patterns (`(i32::MIN, 0)` when
/// empty): the largest positive value and the most negative one, when no value is NaN.
#[inline(always)]
pub(super) fn signed_unsigned_max(x: &[f32]) -> (i32, u32) {
    #[cfg(all(tflite_arm_dsp, target_abi = "eabihf"))]
    let (done, start) = {
        let pairs = x.len() / 2;
        let (mut smax, mut umax) = (i32::MIN, 0u32);
        if pairs > 0 {
            // Two values a turn (LDRD), each compared once as i32 (`gt`) and once as u32
            // (`hi`): one CMP sets both.
            // SAFETY: reads `2 · pairs ≤ x.len()` words of `x` (aligned); only the named
            // registers and the flags change.
            unsafe {
                core::arch::asm!(
                    "2:",
                    "ldrd {a}, {b}, [{x}], #8",
                    "cmp {a}, {s}",
                    "it gt",
                    "movgt {s}, {a}",
                    "cmp {a}, {u}",
                    "it hi",
                    "movhi {u}, {a}",
                    "cmp {b}, {s}",
                    "it gt",
                    "movgt {s}, {b}",
                    "cmp {b}, {u}",
                    "it hi",
                    "movhi {u}, {b}",
                    "subs {k}, {k}, #1",
                    "bne 2b",
                    x = inout(reg) x.as_ptr() => _,
                    k = inout(reg) pairs => _,
                    s = inout(reg) smax,
                    u = inout(reg) umax,
                    a = out(reg) _,
                    b = out(reg) _,
                    options(nostack, readonly),
                );
            }
        }
        (2 * pairs, (smax, umax))
    };
    #[cfg(not(all(tflite_arm_dsp, target_abi = "eabihf")))]
    let (done, start) = (0, (i32::MIN, 0));
    x[done..].iter().fold(start, |(s, u), v| {
        let b = v.to_bits();
        (s.max(b as i32), u.max(b))
    })
}

/// The head of the quantizers' loops (label 2): `inv` into s4, four values into s0-s3 by
/// VLDM, times `inv`, and VCVT to fixed point with one fraction bit (`F = trunc(2y)`,
/// saturating, NaN → 0).
#[cfg(all(tflite_arm_dsp, target_abi = "eabihf"))]
macro_rules! scaled_four {
    () => {
        concat!(
            "vmov s4, {inv}\n",
            "2:\n",
            "vldmia {x}!, {{s0-s3}}\n",
            "vmul.f32 s0, s0, s4\n",
            "vmul.f32 s1, s1, s4\n",
            "vmul.f32 s2, s2, s4\n",
            "vmul.f32 s3, s3, s4\n",
            "vcvt.s32.f32 s0, s0, #1\n",
            "vcvt.s32.f32 s1, s1, #1\n",
            "vcvt.s32.f32 s2, s2, #1\n",
            "vcvt.s32.f32 s3, s3, #1\n",
        )
    };
}

/// One value of [`quantize_loop`], in register `$r` (an operand such as `"{a}"`) holding
/// `F = trunc(2y)`: `F − trunc(F / 2)` (round half away), plus `{zp}`, saturated to int8;
/// `{t}` is scratch.
#[cfg(all(tflite_arm_dsp, target_abi = "eabihf"))]
// One instruction a line (rustfmt would put each piece of the `concat!` on its own).
#[rustfmt::skip]
macro_rules! round_offset_sat8 {
    ($r:literal) => {
        concat!(
            "add {t}, ", $r, ", ", $r, ", lsr #31\n",
            "sub ", $r, ", ", $r, ", {t}, asr #1\n",
            "add ", $r, ", ", $r, ", {zp}\n",
            "ssat ", $r, ", #8, ", $r,
        )
    };
}

/// The loop of [`quantize_i8`] and [`quantize_i16`]'s word-by-word path: four values a pass
/// (VLDM, VMUL by `inv`, VCVT to fixed point with one fraction bit: `F = trunc(2y)`,
/// saturating, NaN → 0), then per value in integers `F − trunc(F / 2)`, plus zp, SSAT to
/// [-128, 127] and the store (`$store_a` / `$store_b` for the values in `a` / `b`).
#[cfg(all(tflite_arm_dsp, target_abi = "eabihf"))]
macro_rules! quantize_loop {
    ($x:ident, $q:ident, $groups:ident, $inv:ident, $zp:ident, $store_a:literal, $store_b:literal) => {
        core::arch::asm!(
            scaled_four!(),
            "vmov {a}, {b}, s0, s1",
            round_offset_sat8!("{a}"),
            $store_a,
            round_offset_sat8!("{b}"),
            $store_b,
            "vmov {a}, {b}, s2, s3",
            round_offset_sat8!("{a}"),
            $store_a,
            round_offset_sat8!("{b}"),
            $store_b,
            "subs {k}, {k}, #1",
            "bne 2b",
            x = inout(reg) $x.as_ptr() => _,
            q = inout(reg) $q.as_mut_ptr() => _,
            k = inout(reg) $groups => _,
            inv = in(reg) $inv.to_bits(),
            zp = in(reg) $zp,
            a = out(reg) _,
            b = out(reg) _,
            t = out(reg) _,
            out("s0") _,
            out("s1") _,
            out("s2") _,
            out("s3") _,
            out("s4") _,
            options(nostack),
        )
    };
}

/// `round_half_away(y)` for `|y| < 2^30` (or NaN: 0), as the module header derives.
#[inline(always)]
pub(super) fn round_bounded(y: f32) -> i32 {
    let f = (y + y) as i32;
    f.wrapping_sub(f.wrapping_add((f as u32 >> 31) as i32) >> 1)
}

/// `q[i] = clamp(zp + round_half_away(x[i] · inv), -128, 127)` for each pair, every
/// `|x[i] · inv|` below 2^30 or NaN.
#[inline(never)]
pub(super) fn quantize_i8(x: &[f32], q: &mut [i8], inv: f32, zp: i32) {
    let n = x.len().min(q.len());
    #[cfg(all(tflite_arm_dsp, target_abi = "eabihf"))]
    let done = {
        let groups = n / 4;
        if groups > 0 {
            // Four values a pass: VLDM, VMUL, VCVT to fixed point with one fraction bit
            // (`F = trunc(2y)`, saturating; NaN → 0), then in integers `F − trunc(F / 2)`,
            // plus zp, SSAT to [-128, 127], one byte stored.
            // SAFETY: reads `4 · groups ≤ x.len()` f32 from `x` (aligned, VLDM's need) and
            // writes `4 · groups ≤ q.len()` bytes of `q`; only the named registers and the
            // flags change (SSAT may set the sticky Q flag, which nothing reads).
            unsafe {
                quantize_loop!(
                    x,
                    q,
                    groups,
                    inv,
                    zp,
                    "strb {a}, [{q}], #1",
                    "strb {b}, [{q}], #1"
                );
            }
        }
        4 * groups
    };
    #[cfg(not(all(tflite_arm_dsp, target_abi = "eabihf")))]
    let done = 0;
    for (v, o) in x[done..n].iter().zip(q[done..n].iter_mut()) {
        *o = zp.wrapping_add(round_bounded(v * inv)).clamp(-128, 127) as i8;
    }
}

/// [`quantize_i8`]'s value minus `zp`, as i16.
#[inline(never)]
pub(super) fn quantize_i16(x: &[f32], q: &mut [i16], inv: f32, zp: i32, small: bool) {
    let n = x.len().min(q.len());
    #[cfg(all(tflite_arm_dsp, target_abi = "eabihf"))]
    let done = {
        let groups = n / 4;
        if groups > 0 && small && (q.as_ptr() as usize).is_multiple_of(4) {
            // `F = trunc(2y)` fits a 16-bit lane (|y| < 16,000): two values per word from
            // there. `F − trunc(F/2)` is F halved rounding away from zero, SHADD16 of F and
            // 1 − sign(F); then + zp, SSAT16 to int8 and − zp, lane by lane.
            // SAFETY: reads `4 · groups ≤ x.len()` f32 from `x` (aligned) and writes `4 ·
            // groups ≤ q.len()` halfwords of `q` (word-aligned: STRD); only the named
            // registers and the flags change.
            unsafe {
                core::arch::asm!(
                    scaled_four!(),
                    "vmov {a}, {t}, s0, s1",
                    "pkhbt {a}, {a}, {t}, lsl #16",
                    "vmov {c}, {t}, s2, s3",
                    "pkhbt {c}, {c}, {t}, lsl #16",
                    "and {t}, {one}, {a}, lsr #15",
                    "sub {t}, {one}, {t}",
                    "shadd16 {a}, {a}, {t}",
                    "and {t}, {one}, {c}, lsr #15",
                    "sub {t}, {one}, {t}",
                    "shadd16 {c}, {c}, {t}",
                    "sadd16 {a}, {a}, {zp}",
                    "ssat16 {a}, #8, {a}",
                    "ssub16 {a}, {a}, {zp}",
                    "sadd16 {c}, {c}, {zp}",
                    "ssat16 {c}, #8, {c}",
                    "ssub16 {c}, {c}, {zp}",
                    "strd {a}, {c}, [{q}], #8",
                    "subs {k}, {k}, #1",
                    "bne 2b",
                    x = inout(reg) x.as_ptr() => _,
                    q = inout(reg) q.as_mut_ptr() => _,
                    k = inout(reg) groups => _,
                    inv = in(reg) inv.to_bits(),
                    zp = in(reg) super::simd::pack2(zp),
                    one = in(reg) 0x0001_0001u32,
                    a = out(reg) _,
                    c = out(reg) _,
                    t = out(reg) _,
                    out("s0") _,
                    out("s1") _,
                    out("s2") _,
                    out("s3") _,
                    out("s4") _,
                    options(nostack),
                );
            }
        } else if groups > 0 {
            // As in `quantize_i8`, then less zp, one halfword stored.
            // SAFETY: reads `4 · groups ≤ x.len()` f32 from `x` (aligned) and writes `4 ·
            // groups ≤ q.len()` halfwords of `q` (aligned); only the named registers and the
            // flags change.
            unsafe {
                quantize_loop!(
                    x,
                    q,
                    groups,
                    inv,
                    zp,
                    "sub {a}, {a}, {zp}\nstrh {a}, [{q}], #2",
                    "sub {b}, {b}, {zp}\nstrh {b}, [{q}], #2"
                );
            }
        }
        4 * groups
    };
    #[cfg(not(all(tflite_arm_dsp, target_abi = "eabihf")))]
    let done = {
        let _ = small;
        0
    };
    for (v, o) in x[done..n].iter().zip(q[done..n].iter_mut()) {
        *o = (zp.wrapping_add(round_bounded(v * inv)).clamp(-128, 127) - zp) as i16;
    }
}

/// The hybrid epilogue on four rows, first part: the sums s0-s3 to f32 (VCVT), each times
/// (sf · s_w) (s8 = sf, s4-s7 the rows' weight scales; two VMULs, no fused multiply-add).
#[cfg(all(tflite_arm_dsp, target_abi = "eabihf"))]
macro_rules! scale4 {
    () => {
        concat!(
            "vcvt.f32.s32 s0, s0\n",
            "vcvt.f32.s32 s1, s1\n",
            "vcvt.f32.s32 s2, s2\n",
            "vcvt.f32.s32 s3, s3\n",
            "vmul.f32 s4, s8, s4\n",
            "vmul.f32 s5, s8, s5\n",
            "vmul.f32 s6, s8, s6\n",
            "vmul.f32 s7, s8, s7\n",
            "vmul.f32 s0, s0, s4\n",
            "vmul.f32 s1, s1, s5\n",
            "vmul.f32 s2, s2, s6\n",
            "vmul.f32 s3, s3, s7\n",
        )
    };
}

/// Second part: plus the bias (s4-s7), then the lower clamp `v < lo → lo` (s9; `mi` is
/// ordered less, so NaN passes and −0.0 equals 0).
#[cfg(all(tflite_arm_dsp, target_abi = "eabihf"))]
macro_rules! add_lower4 {
    () => {
        concat!(
            "vadd.f32 s0, s4, s0\n",
            "vadd.f32 s1, s5, s1\n",
            "vadd.f32 s2, s6, s2\n",
            "vadd.f32 s3, s7, s3\n",
            "vcmp.f32 s0, s9\n",
            "vmrs APSR_nzcv, fpscr\n",
            "it mi\n",
            "vmovmi.f32 s0, s9\n",
            "vcmp.f32 s1, s9\n",
            "vmrs APSR_nzcv, fpscr\n",
            "it mi\n",
            "vmovmi.f32 s1, s9\n",
            "vcmp.f32 s2, s9\n",
            "vmrs APSR_nzcv, fpscr\n",
            "it mi\n",
            "vmovmi.f32 s2, s9\n",
            "vcmp.f32 s3, s9\n",
            "vmrs APSR_nzcv, fpscr\n",
            "it mi\n",
            "vmovmi.f32 s3, s9\n",
        )
    };
}

/// The upper clamp `v > hi → hi` (s10; `gt` is ordered greater) of the four rows.
#[cfg(all(tflite_arm_dsp, target_abi = "eabihf"))]
macro_rules! upper4 {
    () => {
        concat!(
            "vcmp.f32 s0, s10\n",
            "vmrs APSR_nzcv, fpscr\n",
            "it gt\n",
            "vmovgt.f32 s0, s10\n",
            "vcmp.f32 s1, s10\n",
            "vmrs APSR_nzcv, fpscr\n",
            "it gt\n",
            "vmovgt.f32 s1, s10\n",
            "vcmp.f32 s2, s10\n",
            "vmrs APSR_nzcv, fpscr\n",
            "it gt\n",
            "vmovgt.f32 s2, s10\n",
            "vcmp.f32 s3, s10\n",
            "vmrs APSR_nzcv, fpscr\n",
            "it gt\n",
            "vmovgt.f32 s3, s10\n",
        )
    };
}

/// Arguments of [`fc_hybrid_layer`]: a hybrid FULLY_CONNECTED layer for one quantized input
/// row, the int8 dot products of [`fc_i8_layer`](super::simd) and the float epilogue after
/// each four-row pass.
#[cfg(all(tflite_arm_dsp, target_abi = "eabihf"))]
#[repr(C)]
struct FcHybridLayer {
    /// Row 0's first weight; row r at `w + r · stride`.
    w: *const u8,
    /// Bytes per row (`n`).
    stride: usize,
    /// The quantized input row.
    x: *const u8,
    /// `n / 4`.
    words: usize,
    /// The input offset (−zero point) in both 16-bit lanes.
    off: u32,
    /// The tail word.
    tail: u32,
    /// 0, or `4 − n mod 4`.
    back: usize,
    /// Rows, at least 4.
    rows: usize,
    /// One f32 bias per row.
    bias: *const f32,
    /// One f32 weight scale per row.
    scales: *const f32,
    /// One f32 output per row.
    y: *mut f32,
    /// The input row's scaling factor, then the clamp's bounds (`[sf, lo, hi]`).
    params: [f32; 3],
    /// Whether the upper bound applies.
    upper: u32,
}

/// The hybrid layer for one quantized input row: four-row passes as in `fc_i8_layer`
/// (`layer_passes`, `layer_next`; the last pass overlapping the one before when `rows` is not
/// a multiple of 4, its shared rows written again with the same values), each followed by
/// the float epilogue on its four rows ([`scale4`], the bias, [`add_lower4`], [`upper4`]:
/// TFLite's `bias + (f32)acc · (sf · s_w)`, one rounding each, then the clamp; NaN passes,
/// −0.0 stays) and one VSTM.
///
/// # Safety
/// For every r < `a.rows` (at least 4): row r's `n = a.stride` weights at `a.w + r · n`
/// readable (`n ≥ 4`, `a.words = n / 4`, `a.back` 0 or `4 − n mod 4`), `a.bias` and
/// `a.scales` readable and `a.y` writable for `a.rows` f32 (aligned), `a.x` readable for
/// `4 · a.words` bytes.
#[cfg(all(tflite_arm_dsp, target_abi = "eabihf"))]
#[unsafe(naked)]
unsafe extern "C" fn fc_hybrid_layer(a: *const FcHybridLayer) {
    core::arch::naked_asm!(
        ".fpu fpv4-sp-d16",
        layer_passes!(),
        "add r0, r12, #44",
        "vldmia r0, {{s8-s10}}",
        "vmov s0, s1, r6, r7",
        "vmov s2, s3, r8, r9",
        "ldr r2, [r12, #36]",
        "add r2, r2, r1, lsl #2",
        "vldmia r2, {{s4-s7}}",
        scale4!(),
        "ldr r2, [r12, #32]",
        "add r2, r2, r1, lsl #2",
        "vldmia r2, {{s4-s7}}",
        add_lower4!(),
        "ldr r0, [r12, #56]",
        "cmp r0, #0",
        "beq 4f",
        upper4!(),
        "4:",
        "ldr r2, [r12, #40]",
        "add r2, r2, r1, lsl #2",
        "vstmia r2, {{s0-s3}}",
        layer_next!(),
    )
}

/// The usual hybrid FULLY_CONNECTED layer (int8 weights, float activations, one input row)
/// on operands given as byte offsets into an arena, as the interpreter holds them (Cortex-M4F
/// only): the f32 input (`n` values at `at[0]`), the f32 output (`rows` at `at[1]`) and the
/// scratch row for the quantized input (`n` bytes at `at[2]`); the `[rows, n]` weights, the
/// f32 bias (`rows`, little-endian in place, aligned) and the weight scales from the model:
/// per channel (`rows` f32, the same), or with `PER_TENSOR` the tensor's one scale (its 4
/// bytes, any alignment). The result is [`fully_connected_hybrid`]'s bit for bit (the row
/// quantized as TFLite does, `bias + (f32)(Σ W·(q − zp)) · (sf · s_w)`, the activation; an
/// input of ±0 only gives the activation of the bias).
///
/// A per-tensor layer runs as per-channel scales of 1.0 with the scaling factor `sf · s_w`
/// (TFLite's per-tensor product, rounded once; times 1.0 it stays exact), on windows of at
/// most 32 rows. Two instantiations, so that the usual per-channel one has no code of it.
///
/// Every range is checked with a few compares and no slices are cut but the input's and the
/// scratch row's, which is what makes it cheaper than resolving the operands as slices.
/// Returns `false`, with nothing written, for any other layer: fewer than 4 rows or inputs,
/// a range outside the arena, misaligned f32 data, an output overlapping the input or the
/// scratch row, an input and a scratch row that overlap, or a row the assembly quantizer
/// does not take (no range, or values beyond 2^30 quantization steps); run
/// [`fully_connected_hybrid`] then.
///
/// [`fully_connected_hybrid`]: super::fully_connected_hybrid
#[cfg(all(tflite_arm_dsp, target_abi = "eabihf"))]
#[inline(always)]
pub fn fully_connected_hybrid_at<const PER_TENSOR: bool>(
    arena: &mut [u8],
    [x, y, q]: [usize; 3],
    (w, n, rows): (&[u8], usize, usize),
    (bias, scales): (&[u8], &[u8]),
    mode: super::InputQuantization,
    activation: super::FloatActivation,
) -> bool {
    use super::simd::{fits, tail_word};
    let len = arena.len();
    let base = arena.as_ptr() as usize;
    let aligned4 = |b: &[u8]| b.len() / 4 >= rows && (b.as_ptr() as usize).is_multiple_of(4);
    if rows < 4
        || n < 4
        || w.len() / n < rows
        || !aligned4(bias)
        || !(if PER_TENSOR {
            scales.len() == 4
        } else {
            aligned4(scales)
        })
        || !fits(len, x, 4 * n)
        || !fits(len, y, 4 * rows)
        || !base.wrapping_add(y).is_multiple_of(4)
        || !fits(len, q, n)
        || !(y + 4 * rows <= x || x + 4 * n <= y)
        || !(y + 4 * rows <= q || q + n <= y)
    {
        return false;
    }
    // The input and the scratch row, apart (checked here).
    let (input, row) = if x + 4 * n <= q {
        let (lo, hi) = arena.split_at_mut(q);
        (&lo[x..x + 4 * n], &mut hi[..n])
    } else if q + n <= x {
        let (lo, hi) = arena.split_at_mut(x);
        (&hi[..4 * n], &mut lo[q..q + n])
    } else {
        return false;
    };
    let Ok(input) = bytemuck::try_cast_slice::<u8, f32>(input) else {
        return false;
    };
    let quant = super::RowQuant::new(input, mode);
    if quant.all_zero {
        // TFLite's shortcut: every output is the activation of its bias.
        let Ok(out) = bytemuck::try_cast_slice_mut::<u8, f32>(&mut arena[y..y + 4 * rows]) else {
            return false;
        };
        for (o, b) in out.iter_mut().zip(bias.chunks_exact(4)) {
            *o = activation.apply(f32::from_le_bytes([b[0], b[1], b[2], b[3]]));
        }
        return true;
    }
    // A row without range, or with values beyond 2^30 steps (infinities, huge ratios), takes
    // the general path's exact loop; the usual one the assembly quantizer.
    if quant.zero || !quant.bounded {
        return false;
    }
    let row: &mut [i8] = bytemuck::cast_slice_mut(row);
    quantize_i8(input, row, quant.inv, quant.zp);
    let (sf, offset) = (quant.sf, quant.zp.wrapping_neg());
    let Some(tail) = tail_word(bytemuck::cast_slice(&*row), offset) else {
        return false;
    };
    let (flags, lo, hi) = activation.clamp();
    let p = arena.as_mut_ptr();
    let mut a = FcHybridLayer {
        w: w.as_ptr(),
        stride: n,
        x: p.wrapping_add(q).cast_const(),
        words: n / 4,
        off: super::simd::pack2(offset),
        tail,
        back: if n.is_multiple_of(4) { 0 } else { 4 - n % 4 },
        rows,
        bias: bias.as_ptr().cast(),
        scales: scales.as_ptr().cast(),
        y: p.wrapping_add(y).cast(),
        params: [sf, lo, hi],
        upper: u32::from(flags & 2 != 0),
    };
    if PER_TENSOR {
        a.params[0] = sf * f32::from_le_bytes([scales[0], scales[1], scales[2], scales[3]]);
        a.scales = ONES.as_ptr();
        // Windows of rows: half of ONES while more than ONES remain, then the rest (more
        // than half of ONES, or all rows when there are no more than ONES): each ≥ 4 rows.
        let mut done = 0;
        while done < rows {
            let left = rows - done;
            let k = if left > ONES.len() {
                ONES.len() / 2
            } else {
                left
            };
            a.w = w.as_ptr().wrapping_add(done * n);
            a.bias = bias.as_ptr().wrapping_add(4 * done).cast();
            a.y = p.wrapping_add(y + 4 * done).cast();
            a.rows = k;
            // SAFETY: as below, for rows done .. done + k of the layer (k ≥ 4: see the
            // windows), the scales ONES (k ≤ ONES.len() aligned f32).
            unsafe { fc_hybrid_layer(&a) };
            done += k;
        }
        return true;
    }
    // SAFETY: rows ≥ 4, n ≥ 4 and rows·n ≤ w.len() (checked), so every row r < rows spans
    // w[r·n .. (r + 1)·n] (the words read its first 4·(n/4) bytes, the tail word its last 4);
    // the bias and scales hold ≥ rows aligned f32 (checked); in the arena, borrowed
    // exclusively for the call and not otherwise touched during it, the scratch row spans n
    // bytes and the output 4·rows aligned bytes apart from it and from the input, each
    // checked to lie inside it; the call writes only the output.
    unsafe { fc_hybrid_layer(&a) };
    true
}

/// The per-channel scales of a per-tensor layer's row window (see
/// [`fully_connected_hybrid_at`]).
#[cfg(all(tflite_arm_dsp, target_abi = "eabihf"))]
static ONES: [f32; 32] = [1.0; 32];

/// One hybrid layer for [`fc_hybrid_layer`], its shapes checked once: `y[r] = clamp(b[r] +
/// (f32)(Σ_d W[r, d] · (q[d] − zp)) · (sf · s[r]))` for every row r of the `[rows, n]` int8
/// matrix, quantized input row by row ([`Self::run`]).
#[cfg(all(tflite_arm_dsp, target_abi = "eabihf"))]
pub(super) struct FcHybridRows<'a> {
    a: FcHybridLayer,
    /// The weights, bias and scales `a` points into.
    _borrows: core::marker::PhantomData<&'a [u8]>,
}

#[cfg(all(tflite_arm_dsp, target_abi = "eabihf"))]
impl<'a> FcHybridRows<'a> {
    /// `None` unless rows ≥ 4, n ≥ 4, `w` holds `rows · n` bytes and `bias` and `scales`
    /// `rows` values. `(lo, hi, upper)`: the clamp `v < lo → lo`, then (when `upper`) `v >
    /// hi → hi`.
    #[inline(always)]
    pub(super) fn new(
        (w, n, rows): (&'a [u8], usize, usize),
        (bias, scales): (&'a [f32], &'a [f32]),
        (lo, hi, upper): (f32, f32, bool),
    ) -> Option<Self> {
        if rows < 4 || n < 4 || w.len() / n < rows || bias.len() < rows || scales.len() < rows {
            return None;
        }
        Some(FcHybridRows {
            a: FcHybridLayer {
                w: w.as_ptr(),
                stride: n,
                x: core::ptr::null(),
                words: n / 4,
                off: 0,
                tail: 0,
                back: if n.is_multiple_of(4) { 0 } else { 4 - n % 4 },
                rows,
                bias: bias.as_ptr(),
                scales: scales.as_ptr(),
                y: core::ptr::null_mut(),
                params: [0.0, lo, hi],
                upper: u32::from(upper),
            },
            _borrows: core::marker::PhantomData,
        })
    }

    /// One quantized input row `q` (n bytes, zero point `zp`, scaling factor `sf`) into `y`
    /// (rows outputs); `false`, nothing written, for other lengths or a zero point outside
    /// the int8 range.
    #[inline(always)]
    pub(super) fn run(&mut self, q: &[u8], y: &mut [f32], sf: f32, zp: i32) -> bool {
        let offset = zp.wrapping_neg();
        let Some(tail) = super::simd::tail_word(q, offset) else {
            return false;
        };
        if q.len() != self.a.stride || y.len() != self.a.rows {
            return false;
        }
        self.a.x = q.as_ptr();
        self.a.y = y.as_mut_ptr();
        self.a.off = super::simd::pack2(offset);
        self.a.tail = tail;
        self.a.params[0] = sf;
        // SAFETY: `new` checked rows ≥ 4, n ≥ 4 and rows·n ≤ w.len(), so each row r < rows
        // spans w[r·n .. (r + 1)·n] (the words read its first 4·(n/4) bytes, the tail word
        // its last 4); bias and scales hold ≥ rows f32, borrowed for 'a; q holds n bytes and
        // y exactly rows f32 (checked here); the call writes only y.
        unsafe { fc_hybrid_layer(&self.a) };
        true
    }
}
