//! Property tests of quantize → dequantize: the error is at most half a step inside the
//! representable range, and values outside it saturate to the nearest end (up to where
//! `x / scale` leaves i32, past which LiteRT's conversion to INT_MIN decides).
//!
//! The truth is the definition `real = scale · (q − zero_point)` with `q ∈ [−128, 127]`;
//! nothing here calls back into the code under test to compute an expected value.

use proptest::prelude::*;
use tflite_rs::convert::{activation_quant, quantize_symmetric, quantize_value};
use tflite_rs::micro::quant::{dequantize_i8, quantize_i8};

/// Scales across the range converters produce (1e-6 … 10), sampled log-uniformly.
fn scale() -> impl Strategy<Value = f32> {
    (-6.0f64..1.0).prop_map(|e| 10f64.powf(e) as f32)
}

/// Slack for the f32 division `x / scale` and the f32 product on the way back.
fn slack(x: f32, scale: f32) -> f64 {
    4.0 * f64::from(f32::EPSILON) * (f64::from(x.abs()) + f64::from(scale) * 256.0)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]

    /// Inside [scale·(−128 − zp), scale·(127 − zp)]: |dequantize(quantize(x)) − x| ≤ scale/2.
    #[test]
    fn round_trip_error_is_at_most_half_a_step_inside_the_range(
        s in scale(),
        zp in -128i32..=127,
        t in 0.0f64..=1.0,
    ) {
        let lo = f64::from(s) * f64::from(-128 - zp);
        let hi = f64::from(s) * f64::from(127 - zp);
        let x = (lo + t * (hi - lo)) as f32;
        let q = quantize_i8(x, s, zp);
        let back = dequantize_i8(q, s, zp);
        let err = (f64::from(back) - f64::from(x)).abs();
        prop_assert!(err <= f64::from(s) / 2.0 + slack(x, s),
            "x={x} s={s} zp={zp} q={q} back={back} err={err}");
    }

    /// Beyond the range the code saturates at −128 or 127 while `x / scale` is within i32
    /// (however far out the int8 range); past i32 (±∞, ±FLT_MAX) the conversion gives
    /// INT_MIN, as LiteRT's on x86 does, and INT_MIN + zp wraps for a negative zero point, so
    /// those give 127 for zp < 0 and −128 otherwise, whatever the sign.
    #[test]
    fn values_outside_the_range_saturate(
        s in scale(),
        zp in -128i32..=127,
        beyond in 1.0f64..1e6,
        negative in any::<bool>(),
    ) {
        let (edge, q_edge) = if negative { (-128 - zp, -128i8) } else { (127 - zp, 127i8) };
        let dir = if negative { -1.0 } else { 1.0 };
        let x = (f64::from(s) * (f64::from(edge) + dir * beyond)) as f32;
        prop_assert_eq!(quantize_i8(x, s, zp), q_edge, "x={} s={} zp={}", x, s, zp);
        let past_i32 = if zp < 0 { 127 } else { -128 };
        prop_assert_eq!(quantize_i8(dir as f32 * f32::INFINITY, s, zp), past_i32);
        prop_assert_eq!(quantize_i8(dir as f32 * f32::MAX, s, zp), past_i32);
        prop_assert_eq!(quantize_i8(f32::NAN, s, zp), past_i32);
    }

    /// Every int8 value survives dequantize → quantize unchanged.
    #[test]
    fn dequantize_then_quantize_is_the_identity(s in scale(), zp in -128i32..=127, q in any::<i8>()) {
        prop_assert_eq!(quantize_i8(dequantize_i8(q, s, zp), s, zp), q);
    }

    /// The converter's symmetric weights: values in ±127, zero point 0, and each weight
    /// within half a step of its original (one scale per row, or one for the tensor).
    #[test]
    fn symmetric_weights_are_within_half_a_step(
        rows in 1usize..6,
        cols in 1usize..8,
        seed in proptest::collection::vec(-1.0f32..1.0, 48),
        magnitude in -4.0f64..3.0,
        per_channel in any::<bool>(),
    ) {
        let m = 10f64.powf(magnitude) as f32;
        let w: Vec<f32> = seed[..rows * cols].iter().map(|&v| v * m).collect();
        let q = quantize_symmetric(&w, rows, per_channel);
        prop_assert_eq!(q.values.len(), w.len());
        prop_assert_eq!(q.scales.len(), if per_channel { rows } else { 1 });
        for (k, (&orig, &v)) in w.iter().zip(&q.values).enumerate() {
            let s = q.scales[if per_channel { k / cols } else { 0 }];
            prop_assert!(s > 0.0 && s.is_finite());
            prop_assert!((-127..=127).contains(&v), "value {}", v);
            let err = (f64::from(v) * f64::from(s) - f64::from(orig)).abs();
            prop_assert!(err <= f64::from(s) / 2.0 * (1.0 + 1e-6), "w={} q={} s={}", orig, v, s);
        }
        // The largest magnitude of each group maps to ±127: no range is wasted.
        let groups: Vec<&[i8]> = if per_channel { q.values.chunks(cols).collect() } else { vec![&q.values] };
        let originals: Vec<&[f32]> = if per_channel { w.chunks(cols).collect() } else { vec![&w] };
        for (g, o) in groups.iter().zip(&originals) {
            if o.iter().any(|&v| v != 0.0) {
                prop_assert_eq!(g.iter().map(|v| v.unsigned_abs()).max(), Some(127));
            }
        }
    }

    /// Activation parameters: the range contains 0, the zero point is an int8, and every
    /// value of the calibrated range quantizes within half a step.
    #[test]
    fn activation_ranges_contain_zero_and_bound_the_error(
        a in -100.0f64..100.0,
        b in -100.0f64..100.0,
        t in 0.0f64..=1.0,
    ) {
        let (min, max) = (a.min(b), a.max(b));
        let q = activation_quant(min, max);
        prop_assert!(q.scale > 0.0 && q.scale.is_finite());
        prop_assert!((-128..=127).contains(&q.zero_point));
        prop_assert!(f64::from(q.min) <= 0.0 && f64::from(q.max) >= 0.0);
        // 0 is exactly representable: dead ReLU units cost nothing.
        prop_assert_eq!(f64::from(q.scale) * f64::from(i32::from(quantize_value(0.0, &q)) - q.zero_point), 0.0);
        let x = min.min(0.0) + t * (max.max(0.0) - min.min(0.0));
        let v = quantize_value(x, &q);
        let back = f64::from(q.scale) * f64::from(i32::from(v) - q.zero_point);
        // Half a step, plus half a step where rounding the zero point shifted the grid.
        prop_assert!((back - x).abs() <= f64::from(q.scale) * (1.0 + 1e-6),
            "x={} back={} scale={} zp={}", x, back, q.scale, q.zero_point);
    }
}
