//! Quantization parameters as the TFLite converter chooses them: symmetric int8 weights
//! (per channel or per tensor, zero point 0, range ±127), asymmetric int8 activations from a
//! calibrated range that always contains 0, and int32 biases at scale `s_x · s_w[c]`; for
//! 16x8 (int16 activations), symmetric int16 activations and int64 biases.

/// Round half away from zero, in f64 (C's `round`).
fn round_away(x: f64) -> f64 {
    x.round()
}

/// Symmetric int8 weights for a row-major `[rows][cols]` matrix: one scale per row
/// (`per_channel`, TFLite's quantized_dimension 0) or one for the whole tensor.
#[derive(Debug, Clone, PartialEq)]
pub struct SymmetricWeights {
    /// The quantized values, same layout as the input.
    pub values: Vec<i8>,
    /// One scale per row, or a single scale.
    pub scales: Vec<f32>,
}

/// Quantizes weights symmetrically: `s = max|w| / 127`, `q = round(w / s)` clamped to ±127.
/// An all-zero row (or tensor) gets scale 1 so that no scale is zero.
pub fn quantize_symmetric(weights: &[f32], rows: usize, per_channel: bool) -> SymmetricWeights {
    let cols = weights.len().checked_div(rows).unwrap_or(0);
    let scale_of = |vals: &[f32]| -> f32 {
        let max = vals.iter().fold(0.0f64, |m, &v| m.max(f64::from(v).abs()));
        if max == 0.0 {
            1.0
        } else {
            (max / 127.0) as f32
        }
    };
    let scales: Vec<f32> = if per_channel {
        weights.chunks(cols.max(1)).map(scale_of).collect()
    } else {
        vec![scale_of(weights)]
    };
    let values = weights
        .iter()
        .enumerate()
        .map(|(k, &w)| {
            let s = if per_channel {
                scales[k / cols.max(1)]
            } else {
                scales[0]
            };
            round_away(f64::from(w) / f64::from(s)).clamp(-127.0, 127.0) as i8
        })
        .collect();
    SymmetricWeights { values, scales }
}

/// Widens the weight scales of a full-int8 layer where an int32 bias would otherwise
/// saturate (`|b| / (s_x · s_w) > 2^31 − 1`: a bias far larger than the products it is added
/// to, e.g. after a tiny calibrated input range), and requantizes those rows. The scale
/// becomes `max|b| / (s_x · (2^31 − 1))` with a 10⁻⁴ margin, so every bias is stored exactly
/// to its step and the weights keep their sign and ratio with fewer levels; TFLite's
/// converter adjusts weight scales for the same reason. Returns whether any scale changed.
pub fn fit_bias_range(
    q: &mut SymmetricWeights,
    weights: &[f32],
    bias: &[f32],
    input_scale: f32,
) -> bool {
    let groups = q.scales.len();
    if groups == 0 || bias.is_empty() {
        return false;
    }
    let rows = bias.len();
    let cols = weights.len() / rows;
    let rows_per_group = rows / groups;
    let mut changed = false;
    for g in 0..groups {
        let channels = g * rows_per_group..(g + 1) * rows_per_group;
        let bmax = bias[channels.clone()]
            .iter()
            .fold(0.0f64, |m, &b| m.max(f64::from(b).abs()));
        let need = bmax / (f64::from(input_scale) * f64::from(i32::MAX)) * 1.0001;
        let s = need as f32;
        // A scale beyond f32 (an absurd bias) is left to the runtimes' own checks.
        if !s.is_finite() || f64::from(q.scales[g]) >= need {
            continue;
        }
        q.scales[g] = s;
        let span = channels.start * cols..channels.end * cols;
        for (v, &w) in q.values[span.clone()].iter_mut().zip(&weights[span]) {
            *v = round_away(f64::from(w) / f64::from(s)).clamp(-127.0, 127.0) as i8;
        }
        changed = true;
    }
    changed
}

/// Asymmetric int8 parameters for an activation tensor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActivationQuant {
    /// Scale.
    pub scale: f32,
    /// Zero point in [−128, 127].
    pub zero_point: i32,
    /// The calibrated minimum (after including 0).
    pub min: f32,
    /// The calibrated maximum (after including 0).
    pub max: f32,
}

/// Chooses scale and zero point for a calibrated range the way TFLite's converter does:
/// the range is widened to contain 0, `scale = (max − min) / 255`, and the zero point
/// `−128 − min/scale` is clamped to [−128, 127] and rounded.
pub fn activation_quant(min: f64, max: f64) -> ActivationQuant {
    let mut lo = min.min(0.0);
    let mut hi = max.max(0.0);
    if hi - lo <= f64::from(f32::MIN_POSITIVE) * 255.0 {
        // A tensor that is always 0 (a dead layer): any scale represents it exactly.
        lo = 0.0;
        hi = 1.0;
    }
    let scale = ((hi - lo) / 255.0) as f32;
    let zp = -128.0 - lo / f64::from(scale);
    let zero_point = if zp < -128.0 {
        -128
    } else if zp > 127.0 {
        127
    } else {
        round_away(zp) as i32
    };
    ActivationQuant {
        scale,
        zero_point,
        min: lo as f32,
        max: hi as f32,
    }
}

/// [`activation_quant`] with a scale of at least `min_scale`: where the calibrated range gives
/// a finer step, the range is widened about 0 (so the zero point keeps its place) until the
/// step is `min_scale` or coarser. For operators whose kernels bound the ratio of their input
/// and output scales (TFLite's int8 HARD_SWISH needs `s_out > s_in / 128`, SOFTMAX
/// `s_in > 2^-26`).
pub fn activation_quant_min_scale(min: f64, max: f64, min_scale: f64) -> ActivationQuant {
    let mut q = activation_quant(min, max);
    let (lo, hi) = (f64::from(q.min), f64::from(q.max));
    let mut widen = min_scale * 255.0 / (hi - lo);
    for _ in 0..8 {
        if f64::from(q.scale) >= min_scale {
            break;
        }
        q = activation_quant(lo * widen, hi * widen);
        widen *= 1.0 + 1e-6;
    }
    q
}

/// The bias scales `s_x · s_w[c]` as stored in the file (one per channel, or one for
/// per-tensor weights) and each bias as a rounded (half away from zero) number of steps.
fn bias_steps(bias: &[f32], input_scale: f32, weight_scales: &[f32]) -> (Vec<f64>, Vec<f32>) {
    let scales: Vec<f32> = weight_scales.iter().map(|&sw| input_scale * sw).collect();
    let steps = bias
        .iter()
        .enumerate()
        .map(|(c, &b)| {
            let s = scales[if scales.len() == 1 { 0 } else { c }];
            round_away(f64::from(b) / f64::from(s))
        })
        .collect();
    (steps, scales)
}

/// int32 biases: `q[c] = round(b[c] / (s_x · s_w[c]))`, saturated. Returns the values and
/// their scales as stored in the file (one per channel, or one for per-tensor weights).
pub fn quantize_bias(
    bias: &[f32],
    input_scale: f32,
    weight_scales: &[f32],
) -> (Vec<i32>, Vec<f32>) {
    let (steps, scales) = bias_steps(bias, input_scale, weight_scales);
    let values = steps
        .iter()
        .map(|&q| q.clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32)
        .collect();
    (values, scales)
}

/// Symmetric int16 parameters for an activation of the 16x8 mode, as TFLite's converter
/// chooses them (TFLite's int16 kernels require zero point 0): `scale = max(|min|, |max|) /
/// 32767`, the recorded range widened to contain 0. A tensor that is always 0 gets the range
/// [0, 1], like [`activation_quant`]'s.
pub fn activation_quant_i16(min: f64, max: f64) -> ActivationQuant {
    let mut lo = min.min(0.0);
    let mut hi = max.max(0.0);
    let mut bound = (-lo).max(hi);
    if bound <= f64::from(f32::MIN_POSITIVE) * 32767.0 {
        (lo, hi, bound) = (0.0, 1.0, 1.0);
    }
    ActivationQuant {
        scale: (bound / 32767.0) as f32,
        zero_point: 0,
        min: lo as f32,
        max: hi as f32,
    }
}

/// int64 biases of a 16x8 layer: `q[c] = round(b[c] / (s_x · s_w[c]))`, the scales as for
/// [`quantize_bias`]. A quotient beyond ±2^63 (a bias some 10^13 times its layer's products:
/// not a trained network) saturates (`as` does; NaN cannot occur, scales are checked finite
/// and positive before any file is written).
pub fn quantize_bias_i64(
    bias: &[f32],
    input_scale: f32,
    weight_scales: &[f32],
) -> (Vec<i64>, Vec<f32>) {
    let (steps, scales) = bias_steps(bias, input_scale, weight_scales);
    (steps.iter().map(|&q| q as i64).collect(), scales)
}

/// Quantizes one value with an activation's parameters (round half away, saturate).
pub fn quantize_value(x: f64, q: &ActivationQuant) -> i8 {
    (round_away(x / f64::from(q.scale)) + f64::from(q.zero_point)).clamp(-128.0, 127.0) as i8
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn symmetric_weights_use_127_and_one_scale_per_row() {
        let w = [1.27, -0.635, 0.0, 0.0, 2.54, 1.0];
        let q = quantize_symmetric(&w, 3, true);
        assert_eq!(q.scales, vec![0.01, 1.0, 0.02]);
        assert_eq!(q.values, vec![127, -64, 0, 0, 127, 50]);
        let t = quantize_symmetric(&w, 3, false);
        assert_eq!(t.scales, vec![0.02]);
        assert_eq!(t.values, vec![64, -32, 0, 0, 127, 50]);
    }

    #[test]
    fn activation_range_contains_zero_and_maps_min_to_minus_128() {
        let q = activation_quant(0.0, 6.5);
        assert_eq!(q.zero_point, -128);
        assert_eq!(q.scale, (6.5f64 / 255.0) as f32);
        let q = activation_quant(1.0, 2.0);
        assert_eq!((q.min, q.zero_point), (0.0, -128));
        // −128 − (−1)/(2/255) = −0.5 rounds half away from zero, like C's round.
        let q = activation_quant(-1.0, 1.0);
        assert_eq!(q.zero_point, -1);
        assert_eq!(quantize_value(-1.0, &q), -128);
        let back = (i32::from(quantize_value(1.0, &q)) - q.zero_point) as f32 * q.scale;
        assert!((back - 1.0).abs() <= q.scale, "{back}");
        let q = activation_quant(-2.0, -1.0);
        assert_eq!(q.zero_point, 127);
        let dead = activation_quant(0.0, 0.0);
        assert!(dead.scale > 0.0);
    }

    #[test]
    fn weight_scale_widens_only_where_a_bias_would_saturate() {
        // Row 0: bias 0.5 at s_x = 1e-6, s_w = 1/127 gives 6.4e7 steps: fits, unchanged.
        // Row 1: bias 0.5 at s_w = 1e-4/127 gives 6.4e11 steps: widened to fit.
        let w = [1.0, -1.0, 1e-4, -0.5e-4];
        let mut q = quantize_symmetric(&w, 2, true);
        let before = q.clone();
        assert!(fit_bias_range(&mut q, &w, &[0.5, 0.5], 1e-6));
        assert_eq!(
            (q.scales[0], &q.values[..2]),
            (before.scales[0], &before.values[..2])
        );
        let s1 = f64::from(q.scales[1]);
        assert!(s1 > f64::from(before.scales[1]));
        let steps = 0.5 / (1e-6f64 * s1);
        assert!(steps <= f64::from(i32::MAX) && steps > 0.999 * f64::from(i32::MAX));
        assert_eq!(
            q.values[2..],
            [(1e-4 / s1).round() as i8, (-0.5e-4 / s1).round() as i8]
        );
        let (v, _) = quantize_bias(&[0.5, 0.5], 1e-6, &q.scales);
        assert!(v[1] < i32::MAX, "{v:?}");
        // Nothing to do: unchanged.
        let mut t = quantize_symmetric(&w, 2, false);
        assert!(!fit_bias_range(&mut t, &w, &[0.0, 0.0], 1e-6));
    }

    #[test]
    fn int16_activations_are_symmetric_over_32767_steps() {
        let q = activation_quant_i16(0.0, 6.5);
        assert_eq!((q.scale, q.zero_point), ((6.5f64 / 32767.0) as f32, 0));
        let q = activation_quant_i16(-2.875, 2.5);
        assert_eq!(
            (q.scale, q.min, q.max),
            ((2.875f64 / 32767.0) as f32, -2.875, 2.5)
        );
        let q = activation_quant_i16(1.0, 2.0);
        assert_eq!((q.min, q.max), (0.0, 2.0));
        let dead = activation_quant_i16(0.0, 0.0);
        assert_eq!((dead.scale, dead.max), ((1.0f64 / 32767.0) as f32, 1.0));
        // Scales 2^-20 · 2^-20 = 2^-40: 0.5 is 2^39 steps, beyond int32 and exact in int64.
        let tiny = 1.0 / 1_048_576.0;
        let (v, s) = quantize_bias_i64(&[0.5, -0.25, 1e30], tiny, &[tiny]);
        assert_eq!(s, vec![tiny * tiny]);
        assert_eq!(&v[..2], &[1i64 << 39, -(1i64 << 38)]);
        assert_eq!(v[2], i64::MAX);
    }

    #[test]
    fn bias_scale_is_input_times_weight_scale() {
        let (v, s) = quantize_bias(&[0.5, -0.25], 0.5, &[0.01, 0.1]);
        assert_eq!(s, vec![0.005, 0.05]);
        assert_eq!(v, vec![100, -5]);
        let (v, _) = quantize_bias(&[1e30], 1e-3, &[1e-3]);
        assert_eq!(v, vec![i32::MAX]);
    }
}
