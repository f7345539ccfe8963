//! `micro::math`: `exp_f32` and `log_f32` are correctly rounded, `tanh_f32` is the platform's
//! `tanhf`.
//!
//! The reference for `exp` and `log` is the host's `f64` `exp` rounded to `f32`, which is the correctly
//! rounded value wherever it does not lie within a few `f64` units of a halfway point between
//! two `f32`s; the inputs where it does were settled with 80-digit decimal arithmetic (Python's
//! `decimal`) and are checked by value. By default every 251st bit pattern is checked;
//! `TFLITE_RS_EXHAUSTIVE=1` checks all 2^32 (about a minute in release mode, `cargo test
//! --release --test math`), which is how the module's claims were measured.

use tflite_rs::micro::math::{exp_f32, exp_f32_checked, log_f32, log_f32_checked, tanh_f32};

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
    decided(f64::from(x).exp())
}

/// `r` rounded to `f32`, or `None` where it lies within 4 of its units of a halfway point.
fn decided(r: f64) -> Option<f32> {
    let a = r as f32;
    if a.is_infinite() || r == 0.0 {
        return Some(a);
    }
    let ulp = (f64::from_bits(r.to_bits() + 1) - r).abs();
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

/// Holds `checked` (a function and whether its rounding came near a halfway point) to
/// `reference` on every input of `inputs`, to `hard` where the reference cannot decide, and
/// requires every undecided input to be one of `hard`; `name` labels failures.
fn assert_correctly_rounded(
    name: &str,
    inputs: impl Iterator<Item = u32>,
    checked: fn(f32) -> (f32, bool),
    reference: fn(f32) -> Option<f32>,
    hard: &[(u32, u32)],
    at_least: u64,
) {
    let (mut count, mut undecided) = (0u64, Vec::new());
    for bits in inputs {
        let x = f32::from_bits(bits);
        let (ours, near_half) = checked(x);
        assert!(
            !near_half,
            "{name}({x:e}) [{bits:#010x}]: the rounding is within the error bound of a halfway point"
        );
        if x.is_nan() {
            assert!(ours.is_nan());
            continue;
        }
        match reference(x) {
            Some(r) => {
                assert_eq!(
                    ours.to_bits(),
                    r.to_bits(),
                    "{name}({x:e}) [{bits:#010x}]: {ours:e}, correctly rounded {r:e}"
                );
                count += 1;
            }
            None => undecided.push(bits),
        }
    }
    for &(x, want) in hard {
        assert_eq!(
            checked(f32::from_bits(x)).0.to_bits(),
            want,
            "{name} of {x:#010x}"
        );
    }
    // Every input the f64 reference leaves undecided is one of the settled ones.
    for bits in &undecided {
        assert!(
            hard.iter().any(|&(x, _)| x == *bits),
            "{name}: {bits:#010x} not settled"
        );
    }
    assert!(count > at_least, "{name}: {count}");
}

#[test]
fn exp_is_correctly_rounded() {
    let inputs = (0..=u32::MAX).step_by(stride());
    assert_correctly_rounded(
        "exp",
        inputs,
        exp_f32_checked,
        reference_exp,
        &HARD_CASES,
        10_000_000,
    );
    for &(x, want) in &HARD_CASES {
        assert_eq!(
            exp_f32(f32::from_bits(x)).to_bits(),
            want,
            "exp of {x:#010x}"
        );
    }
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

/// Where the `f64` reference cannot decide `ln`, over every positive finite `f32`: (input,
/// correctly rounded `ln`), from 90-digit decimal arithmetic.
const LOG_HARD_CASES: [(u32, u32); 37] = [
    (0x064c_b44b, 0xc29e_7c1a),
    (0x07c0_60fa, 0xc29a_733a),
    (0x0dc8_bba4, 0xc289_bac4),
    (0x0f61_ff63, 0xc285_5565),
    (0x111c_87f8, 0xc280_85df),
    (0x145c_b6d4, 0xc26f_092f),
    (0x16c5_ee7a, 0xc261_9bd4),
    (0x1a84_46cb, 0xc24d_0a45),
    (0x1f11_6ab8, 0xc233_b53e),
    (0x2423_c085, 0xc217_81d1),
    (0x28e3_fa26, 0xc1fa_75e0),
    (0x29e6_126b, 0xc1ef_4c02),
    (0x29fd_22f8, 0xc1ee_8859),
    (0x2c4c_24b7, 0xc1d4_8710),
    (0x2e49_2984, 0xc1be_76ee),
    (0x38dc_be38, 0xc112_8ba4),
    (0x39c3_1348, 0xc0fc_af65),
    (0x3bf8_6ef0, 0xc09c_399e),
    (0x3c41_3d3a, 0xc08e_158f),
    (0x4117_8feb, 0x400f_e5e7),
    (0x464d_5b2b, 0x4117_bcf1),
    (0x4665_a9a6, 0x4119_8725),
    (0x4c5d_65a5, 0x418f_034b),
    (0x4d60_4ebe, 0x419a_352c),
    (0x4e85_f412, 0x41a6_b811),
    (0x54af_989d, 0x41eb_6d3c),
    (0x5d80_0341, 0x4226_5b10),
    (0x5ee8_984e, 0x422e_4a21),
    (0x5f64_c24a, 0x4230_fee2),
    (0x62b4_67ba, 0x4243_7434),
    (0x65d8_90d3, 0x4254_d1f9),
    (0x66a8_c860, 0x4259_5e46),
    (0x66ab_bd63, 0x4259_700e),
    (0x6d1f_23eb, 0x427d_2d35),
    (0x6f31_a8ec, 0x4284_5a89),
    (0x79e7_ec37, 0x42a1_ffb7),
    (0x7d98_b8f4, 0x42ac_40f2),
];

#[test]
fn log_is_correctly_rounded() {
    // Every positive finite f32 (the rest are special values, tested in micro::math).
    let inputs = (1..0x7f80_0000u32).step_by(stride());
    let reference = |x: f32| decided(f64::from(x).ln());
    assert_correctly_rounded(
        "ln",
        inputs,
        log_f32_checked,
        reference,
        &LOG_HARD_CASES,
        5_000_000,
    );
    for &(x, want) in &LOG_HARD_CASES {
        assert_eq!(
            log_f32(f32::from_bits(x)).to_bits(),
            want,
            "ln of {x:#010x}"
        );
    }
}

/// Against glibc's `logf` (what LiteRT's reference LOG calls): over every positive finite
/// input on glibc 2.36 `log_f32` differs on 416,908 of 2,139,095,039 (0.019 %, by one unit:
/// glibc's is within 0.82 units, not correctly rounded), the `libm` crate's `logf` on
/// 13,575,147 (0.63 %).
#[cfg(all(target_os = "linux", target_env = "gnu"))]
#[test]
fn log_agrees_with_glibc() {
    let (mut n, mut differ, mut libm_differ) = (0u64, 0u64, 0u64);
    for bits in (1..0x7f80_0000u32).step_by(stride()) {
        let x = f32::from_bits(bits);
        n += 1;
        let (ours, glibc) = (log_f32(x), x.ln());
        if ours.to_bits() != glibc.to_bits() {
            assert!(
                ours.to_bits().abs_diff(glibc.to_bits()) <= 1,
                "ln({x:e}) [{bits:#010x}]: {:#010x} vs glibc {:#010x}",
                ours.to_bits(),
                glibc.to_bits()
            );
            differ += 1;
        }
        libm_differ += u64::from(libm::logf(x).to_bits() != glibc.to_bits());
    }
    eprintln!("{n} inputs: ln differs from glibc on {differ} (libm crate: {libm_differ})");
    assert!(differ * 2_000 <= n, "ln: {differ} of {n} differ from glibc");
    assert!(libm_differ > 10 * differ.max(1));
}
