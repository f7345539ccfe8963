//! The loops of the hybrid kernel's input quantization ([`quantize_row`](super::quantize_row)):
//! the range pass over a row's bit patterns and the rounding of bounded values. On the
//! Cortex-M4F (`thumbv7em-*-eabihf`) they are assembly; elsewhere (and in the host tests)
//! plain Rust with the same results.
//!
//! Rounding half away from zero of a `y` with `|y| < 2^30`: with `F = trunc(2y)` (exact:
//! doubling is exact and `|2y| < 2^31`), `round_half_away(y) = F − trunc(F / 2)`. Writing
//! `y = n + f`, `n = trunc(y)`, `|f| < 1` of the sign of `y`: `F = 2n + trunc(2f)` with
//! `trunc(2f)` = 1 where `f ≥ ½`, −1 where `f ≤ −½`, else 0, and `trunc(F / 2) = n`. NaN
//! converts to 0 and gives 0, as [`round_half_away_to_i32`](super::round_half_away_to_i32)
//! does. (Checked over every f32 below 2^30 in magnitude, and by `bounded_rounding_*`.)

/// `max(bits & 0x7fff_ffff)` over the row (0 when empty): `max |x|`'s bits when no value is
/// NaN, past +∞'s bits when one is.
#[inline(always)]
pub(super) fn abs_max_bits(x: &[f32]) -> u32 {
    x.iter().fold(0, |m, v| m.max(v.to_bits() & 0x7fff_ffff))
}

/// (signed maximum, unsigned maximum) of the row's bit patterns (`(i32::MIN, 0)` when
/// empty): the largest positive value and the most negative one, when no value is NaN.
#[inline(always)]
pub(super) fn signed_unsigned_max(x: &[f32]) -> (i32, u32) {
    x.iter().fold((i32::MIN, 0), |(s, u), v| {
        let b = v.to_bits();
        (s.max(b as i32), u.max(b))
    })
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
                core::arch::asm!(
                    "vmov s4, {inv}",
                    "2:",
                    "vldmia {x}!, {{s0-s3}}",
                    "vmul.f32 s0, s0, s4",
                    "vmul.f32 s1, s1, s4",
                    "vmul.f32 s2, s2, s4",
                    "vmul.f32 s3, s3, s4",
                    "vcvt.s32.f32 s0, s0, #1",
                    "vcvt.s32.f32 s1, s1, #1",
                    "vcvt.s32.f32 s2, s2, #1",
                    "vcvt.s32.f32 s3, s3, #1",
                    "vmov {a}, {b}, s0, s1",
                    "add {t}, {a}, {a}, lsr #31",
                    "sub {a}, {a}, {t}, asr #1",
                    "add {a}, {a}, {zp}",
                    "ssat {a}, #8, {a}",
                    "strb {a}, [{q}], #1",
                    "add {t}, {b}, {b}, lsr #31",
                    "sub {b}, {b}, {t}, asr #1",
                    "add {b}, {b}, {zp}",
                    "ssat {b}, #8, {b}",
                    "strb {b}, [{q}], #1",
                    "vmov {a}, {b}, s2, s3",
                    "add {t}, {a}, {a}, lsr #31",
                    "sub {a}, {a}, {t}, asr #1",
                    "add {a}, {a}, {zp}",
                    "ssat {a}, #8, {a}",
                    "strb {a}, [{q}], #1",
                    "add {t}, {b}, {b}, lsr #31",
                    "sub {b}, {b}, {t}, asr #1",
                    "add {b}, {b}, {zp}",
                    "ssat {b}, #8, {b}",
                    "strb {b}, [{q}], #1",
                    "subs {k}, {k}, #1",
                    "bne 2b",
                    x = inout(reg) x.as_ptr() => _,
                    q = inout(reg) q.as_mut_ptr() => _,
                    k = inout(reg) groups => _,
                    inv = in(reg) inv.to_bits(),
                    zp = in(reg) zp,
                    a = out(reg) _,
                    b = out(reg) _,
                    t = out(reg) _,
                    out("s0") _,
                    out("s1") _,
                    out("s2") _,
                    out("s3") _,
                    out("s4") _,
                    options(nostack),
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
pub(super) fn quantize_i16(x: &[f32], q: &mut [i16], inv: f32, zp: i32) {
    let n = x.len().min(q.len());
    #[cfg(all(tflite_arm_dsp, target_abi = "eabihf"))]
    let done = {
        let groups = n / 4;
        if groups > 0 {
            // As in `quantize_i8`, then less zp, one halfword stored.
            // SAFETY: reads `4 · groups ≤ x.len()` f32 from `x` (aligned) and writes `4 ·
            // groups ≤ q.len()` halfwords of `q` (aligned); only the named registers and the
            // flags change.
            unsafe {
                core::arch::asm!(
                    "vmov s4, {inv}",
                    "2:",
                    "vldmia {x}!, {{s0-s3}}",
                    "vmul.f32 s0, s0, s4",
                    "vmul.f32 s1, s1, s4",
                    "vmul.f32 s2, s2, s4",
                    "vmul.f32 s3, s3, s4",
                    "vcvt.s32.f32 s0, s0, #1",
                    "vcvt.s32.f32 s1, s1, #1",
                    "vcvt.s32.f32 s2, s2, #1",
                    "vcvt.s32.f32 s3, s3, #1",
                    "vmov {a}, {b}, s0, s1",
                    "add {t}, {a}, {a}, lsr #31",
                    "sub {a}, {a}, {t}, asr #1",
                    "add {a}, {a}, {zp}",
                    "ssat {a}, #8, {a}",
                    "sub {a}, {a}, {zp}",
                    "strh {a}, [{q}], #2",
                    "add {t}, {b}, {b}, lsr #31",
                    "sub {b}, {b}, {t}, asr #1",
                    "add {b}, {b}, {zp}",
                    "ssat {b}, #8, {b}",
                    "sub {b}, {b}, {zp}",
                    "strh {b}, [{q}], #2",
                    "vmov {a}, {b}, s2, s3",
                    "add {t}, {a}, {a}, lsr #31",
                    "sub {a}, {a}, {t}, asr #1",
                    "add {a}, {a}, {zp}",
                    "ssat {a}, #8, {a}",
                    "sub {a}, {a}, {zp}",
                    "strh {a}, [{q}], #2",
                    "add {t}, {b}, {b}, lsr #31",
                    "sub {b}, {b}, {t}, asr #1",
                    "add {b}, {b}, {zp}",
                    "ssat {b}, #8, {b}",
                    "sub {b}, {b}, {zp}",
                    "strh {b}, [{q}], #2",
                    "subs {k}, {k}, #1",
                    "bne 2b",
                    x = inout(reg) x.as_ptr() => _,
                    q = inout(reg) q.as_mut_ptr() => _,
                    k = inout(reg) groups => _,
                    inv = in(reg) inv.to_bits(),
                    zp = in(reg) zp,
                    a = out(reg) _,
                    b = out(reg) _,
                    t = out(reg) _,
                    out("s0") _,
                    out("s1") _,
                    out("s2") _,
                    out("s3") _,
                    out("s4") _,
                    options(nostack),
                );
            }
        }
        4 * groups
    };
    #[cfg(not(all(tflite_arm_dsp, target_abi = "eabihf")))]
    let done = 0;
    for (v, o) in x[done..n].iter().zip(q[done..n].iter_mut()) {
        *o = (zp.wrapping_add(round_bounded(v * inv)).clamp(-128, 127) - zp) as i16;
    }
}
