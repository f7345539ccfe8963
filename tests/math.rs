//! `micro::math`: `exp_f32` is correctly rounded, `tanh_f32` is the platform's `tanhf`.
//!
//! The reference for `exp` is the host's `f64` `exp` rounded to `f32`, which is the correctly
//! rounded value wherever it does not lie within a few `f64` units of a halfway point between
//! two `f32`s; the inputs where it does were settled with 80-digit decimal arithmetic (Python's
//! `decimal`) and are checked by value. By default every 251st bit pattern is checked;
//! `TFLITE_RS_EXHAUSTIVE=1` checks all 2^32 (about a minute in release mode, `cargo test
//! --release --test math`), which is how the module's claims were measured.

use tflite_rs::micro::math::{exp_f32, exp_f32_checked, tanh_f32};

fn stride() -> usize {
    if std::env::var_os("TFLITE_RS_EXHAUSTIVE").is_some() {
        1
    } else {
        251
    }
}

/// The `f64` reference rounded to `f32`, or `None` where it is too near a halfway point to
/// decide the rounding.
fn reference_exp(x: f32) -> Option<f32> {
    let r = f64::from(x).exp();
    let a = r as f32;
    if a.is_infinite() || r == 0.0 {
        return Some(a);
    }
    let ulp = f64::from_bits(r.to_bits() + 1) - r;
    for neighbour in [a.next_up(), a.next_down()] {
        let mid = (f64::from(a) + f64::from(neighbour)) / 2.0;
        if (r - mid).abs() <= 4.0 * ulp {
            return None;
        }
    }
    Some(a)
}

/// Where the `f64` reference cannot decide, over all of `f32`: (input, correctly rounded
/// `exp`), from 80-digit decimal arithmetic.
const HARD_CASES: [(u32, u32); 7] = [
    (0x377e_ff81, 0x3f80_0080),
    (0x38e6_9cc1, 0x3f80_039a),
    (0x39c6_be5b, 0x3f80_0c6d),
    (0xb300_0000, 0x3f80_0000),
    (0xbae0_e25c, 0x3f7f_8fa7),
    (0xbbf0_edf1, 0x3f7e_1fe9),
    (0xc169_12cd, 0x34fd_331b),
];

#[test]
fn exp_is_correctly_rounded() {
    let (mut checked, mut undecided) = (0u64, Vec::new());
    for bits in (0..=u32::MAX).step_by(stride()) {
        let x = f32::from_bits(bits);
        let (ours, near_half) = exp_f32_checked(x);
        assert!(
            !near_half,
            "exp({x:e}) [{bits:#010x}]: the rounding is within the error bound of a halfway point"
        );
        if x.is_nan() {
            assert!(ours.is_nan());
            continue;
        }
        match reference_exp(x) {
            Some(r) => {
                assert_eq!(
                    ours.to_bits(),
                    r.to_bits(),
                    "exp({x:e}) [{bits:#010x}]: {ours:e}, correctly rounded {r:e}"
                );
                checked += 1;
            }
            None => undecided.push(bits),
        }
    }
    for (x, want) in HARD_CASES {
        assert_eq!(
            exp_f32(f32::from_bits(x)).to_bits(),
            want,
            "exp of {x:#010x}"
        );
    }
    // Every input the f64 reference leaves undecided is one of the settled ones.
    for bits in &undecided {
        assert!(
            HARD_CASES.iter().any(|&(x, _)| x == *bits),
            "{bits:#010x}: not settled"
        );
    }
    assert!(checked > 10_000_000, "{checked}");
}

/// Against the host's C library (glibc on the CI machine, what LiteRT's reference kernels
/// call): `exp_f32` and `tanh_f32` differ from `expf`/`tanhf` on a tiny fraction of inputs
/// (over every input on glibc 2.36: `exp` on 0.004 %, by one unit in the last place; `tanh` on
/// 742 of 2^32, 564 by one unit, 172 by two and 6 by three, where the `libm` crate's `expm1f`
/// under it differs from glibc's); the `libm` crate's own `expf` and `tanhf` differ on 0.45 %
/// and 0.40 %.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
#[test]
fn exp_and_tanh_agree_with_glibc() {
    let (mut n, mut exp_differ, mut tanh_differ) = (0u64, 0u64, 0u64);
    let (mut libm_exp_differ, mut libm_tanh_differ) = (0u64, 0u64);
    let one_unit = |a: f32, b: f32| a.to_bits().abs_diff(b.to_bits()) <= 1;
    for bits in (0..=u32::MAX).step_by(stride()) {
        let x = f32::from_bits(bits);
        if !x.is_finite() {
            continue;
        }
        n += 1;
        let (ours, glibc) = (exp_f32(x), x.exp());
        if ours.to_bits() != glibc.to_bits() {
            assert!(
                one_unit(ours, glibc),
                "exp({x:e}) [{bits:#010x}]: {:#010x} vs glibc {:#010x}",
                ours.to_bits(),
                glibc.to_bits()
            );
            exp_differ += 1;
        }
        let (ours, glibc) = (tanh_f32(x), x.tanh());
        if ours.to_bits() != glibc.to_bits() {
            assert!(
                ours.to_bits().abs_diff(glibc.to_bits()) <= 3,
                "tanh({x:e}) [{bits:#010x}]: {:#010x} vs glibc {:#010x}",
                ours.to_bits(),
                glibc.to_bits()
            );
            tanh_differ += 1;
        }
        libm_exp_differ += u64::from(libm::expf(x).to_bits() != x.exp().to_bits());
        libm_tanh_differ += u64::from(libm::tanhf(x).to_bits() != x.tanh().to_bits());
    }
    eprintln!(
        "{n} inputs: exp differs from glibc on {exp_differ} (libm crate: {libm_exp_differ}), \
         tanh on {tanh_differ} (libm crate: {libm_tanh_differ})"
    );
    assert!(
        exp_differ * 10_000 <= n,
        "exp: {exp_differ} of {n} differ from glibc"
    );
    assert!(
        tanh_differ * 1_000_000 <= n,
        "tanh: {tanh_differ} of {n} differ from glibc"
    );
    assert!(libm_exp_differ > 50 * exp_differ.max(1));
    assert!(libm_tanh_differ > 50 * tanh_differ.max(1));
}
