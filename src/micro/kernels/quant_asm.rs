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

/// The hybrid kernel's epilogue for a few rows: `y[r] = clamp(b[r] + (f32)acc[r] · (sf ·
/// s[r]))` with `p = [sf, lo, hi]`, the clamp `v < lo → lo`, then (when `upper`) `v > hi
/// → hi`; NaN passes, −0.0 stays. The f32 operations of TFLite's, one rounding each
/// (VMUL, VMUL, VADD: no fused multiply-add). Rows up to the shortest slice.
#[inline(always)]
pub(super) fn hybrid_epilogue(
    acc: &[i32],
    y: &mut [f32],
    b: &[f32],
    s: &[f32],
    p: &[f32; 3],
    upper: bool,
) {
    let n = acc.len().min(y.len()).min(b.len()).min(s.len());
    #[cfg(all(tflite_arm_dsp, target_abi = "eabihf"))]
    if n == 4 {
        // A whole pass of four rows: three VLDM of four words, then each step on the four:
        // VCVT, VMUL (sf · s), VMUL, VADD, the clamp (VCMP; `mi` is ordered less, `gt`
        // ordered greater: NaN takes neither, −0.0 equals 0), VSTM.
        // SAFETY: reads four words from each of `acc`, `s` and `b` and three from `p`,
        // writes four of `y` (all f32/i32 aligned, each slice at least four long); only the
        // named registers and the flags change.
        unsafe {
            core::arch::asm!(
                "vldmia {p}, {{s8-s10}}",
                "vldmia {acc}, {{s0-s3}}",
                "vldmia {s}, {{s4-s7}}",
                "vcvt.f32.s32 s0, s0",
                "vcvt.f32.s32 s1, s1",
                "vcvt.f32.s32 s2, s2",
                "vcvt.f32.s32 s3, s3",
                "vmul.f32 s4, s8, s4",
                "vmul.f32 s5, s8, s5",
                "vmul.f32 s6, s8, s6",
                "vmul.f32 s7, s8, s7",
                "vmul.f32 s0, s0, s4",
                "vmul.f32 s1, s1, s5",
                "vmul.f32 s2, s2, s6",
                "vmul.f32 s3, s3, s7",
                "vldmia {b}, {{s4-s7}}",
                "vadd.f32 s0, s4, s0",
                "vadd.f32 s1, s5, s1",
                "vadd.f32 s2, s6, s2",
                "vadd.f32 s3, s7, s3",
                "vcmp.f32 s0, s9",
                "vmrs APSR_nzcv, fpscr",
                "it mi",
                "vmovmi.f32 s0, s9",
                "vcmp.f32 s1, s9",
                "vmrs APSR_nzcv, fpscr",
                "it mi",
                "vmovmi.f32 s1, s9",
                "vcmp.f32 s2, s9",
                "vmrs APSR_nzcv, fpscr",
                "it mi",
                "vmovmi.f32 s2, s9",
                "vcmp.f32 s3, s9",
                "vmrs APSR_nzcv, fpscr",
                "it mi",
                "vmovmi.f32 s3, s9",
                "cmp {upper}, #0",
                "beq 3f",
                "vcmp.f32 s0, s10",
                "vmrs APSR_nzcv, fpscr",
                "it gt",
                "vmovgt.f32 s0, s10",
                "vcmp.f32 s1, s10",
                "vmrs APSR_nzcv, fpscr",
                "it gt",
                "vmovgt.f32 s1, s10",
                "vcmp.f32 s2, s10",
                "vmrs APSR_nzcv, fpscr",
                "it gt",
                "vmovgt.f32 s2, s10",
                "vcmp.f32 s3, s10",
                "vmrs APSR_nzcv, fpscr",
                "it gt",
                "vmovgt.f32 s3, s10",
                "3:",
                "vstmia {y}, {{s0-s3}}",
                p = in(reg) p.as_ptr(),
                acc = in(reg) acc.as_ptr(),
                s = in(reg) s.as_ptr(),
                b = in(reg) b.as_ptr(),
                y = in(reg) y.as_mut_ptr(),
                upper = in(reg) u32::from(upper),
                out("s0") _, out("s1") _, out("s2") _, out("s3") _,
                out("s4") _, out("s5") _, out("s6") _, out("s7") _,
                out("s8") _, out("s9") _, out("s10") _,
                options(nostack),
            );
        }
    } else if n > 0 {
        // One row a turn, the same steps.
        // SAFETY: reads `n` words from each of `acc`, `s` and `b` and three from `p`,
        // writes `n` of `y` (all f32/i32 aligned, `n` no longer than any slice); only the
        // named registers and the flags change.
        unsafe {
            core::arch::asm!(
                "vldmia {p}, {{s4-s6}}",
                "2:",
                "vldmia {acc}!, {{s0}}",
                "vldmia {s}!, {{s1}}",
                "vldmia {b}!, {{s2}}",
                "vcvt.f32.s32 s0, s0",
                "vmul.f32 s1, s4, s1",
                "vmul.f32 s0, s0, s1",
                "vadd.f32 s0, s2, s0",
                "vcmp.f32 s0, s5",
                "vmrs APSR_nzcv, fpscr",
                "it mi",
                "vmovmi.f32 s0, s5",
                "cmp {upper}, #0",
                "beq 3f",
                "vcmp.f32 s0, s6",
                "vmrs APSR_nzcv, fpscr",
                "it gt",
                "vmovgt.f32 s0, s6",
                "3:",
                "vstmia {y}!, {{s0}}",
                "subs {n}, {n}, #1",
                "bne 2b",
                p = in(reg) p.as_ptr(),
                acc = inout(reg) acc.as_ptr() => _,
                s = inout(reg) s.as_ptr() => _,
                b = inout(reg) b.as_ptr() => _,
                y = inout(reg) y.as_mut_ptr() => _,
                n = inout(reg) n => _,
                upper = in(reg) u32::from(upper),
                out("s0") _, out("s1") _, out("s2") _, out("s4") _, out("s5") _, out("s6") _,
                options(nostack),
            );
        }
    }
    #[cfg(not(all(tflite_arm_dsp, target_abi = "eabihf")))]
    {
        let [sf, lo, hi] = *p;
        for (((y, &a), &b), &s) in y[..n].iter_mut().zip(acc).zip(b).zip(s) {
            let v = b + a as f32 * (sf * s);
            *y = if v < lo {
                lo
            } else if upper && v > hi {
                hi
            } else {
                v
            };
        }
    }
}
