//! SOFTMAX over the last dimension: float32 as TFLite's reference kernel computes it, and
//! int8 → int8 in TFLite's reference fixed point (gemmlowp's `exp_on_negative_values` and
//! Newton–Raphson reciprocal, [`fixed_point`](crate::micro::fixed_point)), bit for bit.

#[cfg(feature = "int16")]
use crate::micro::fixed_point::round_half_away_f32;
use crate::micro::fixed_point::{
    exp_on_negative_values_q5_26, log_x_ge_1, multiply_by_quantized_multiplier_double_rounding,
    reciprocal, rounding_divide_by_pot, saturating_rounding_doubling_high_mul,
};
use crate::micro::math::exp_f32;

/// The longest int8 row: past 511 values the sum of exponentials can reach 2^28, and the
/// final shift of TFLite's reference kernel (`num_bits_over_unit + 23`) would pass 31, where
/// its C arithmetic is undefined.
pub const SOFTMAX_I8_MAX_DEPTH: usize = 511;

/// The longest int16 row: past 65,536 values the int32 sum of Q0.15 exponentials (TFLite's)
/// can overflow.
#[cfg(feature = "int16")]
pub const SOFTMAX_I16_MAX_DEPTH: usize = 65_536;

/// An int8 SOFTMAX's constants, as TFLite's `Prepare` computes them (`PreprocessSoftmaxScaling`
/// with 5 integer bits, `CalculateInputRadius`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SoftmaxParams {
    /// `β · s_in · 2^26` as a Q31 multiplier (at most 2^30 − 1 before quantization)…
    pub multiplier: i32,
    /// … and its left shift (0 to 30).
    pub left_shift: i32,
    /// Differences from the row's maximum below this contribute nothing (their output is
    /// −128): `−⌊31 · 2^26 / 2^left_shift⌋`.
    pub diff_min: i32,
}

/// float32 SOFTMAX of each row of `depth` values: `e_c = exp((x_c − max) · β)` in float (the
/// exponential correctly rounded, [`exp_f32`]), summed in order, each divided by the sum.
/// Rows past the shorter of `x` and `y` are left alone; `depth` 0 does nothing.
#[inline(never)]
pub fn softmax_f32(x: &[f32], y: &mut [f32], depth: usize, beta: f32) {
    if depth == 0 {
        return;
    }
    for (xs, ys) in x.chunks_exact(depth).zip(y.chunks_exact_mut(depth)) {
        let max = xs.iter().fold(f32::MIN, |m, &v| if v > m { v } else { m });
        let mut sum = 0.0f32;
        for (&v, o) in xs.iter().zip(ys.iter_mut()) {
            let e = exp_f32((v - max) * beta);
            *o = e;
            sum += e;
        }
        for o in ys.iter_mut() {
            *o /= sum;
        }
    }
}

/// float32 LOG_SOFTMAX of each row of `depth` values, as TFLite's reference kernel: the row's
/// maximum, the float sum of `exp(x − max)` in order, its logarithm in `double` (C's `log`;
/// measured: a float `logf` differs from LiteRT on 11 of 320 values) rounded to float, and each
/// output `(x − max) − log_sum`.
#[inline(never)]
pub fn log_softmax_f32(x: &[f32], y: &mut [f32], depth: usize) {
    if depth == 0 {
        return;
    }
    for (xs, ys) in x.chunks_exact(depth).zip(y.chunks_exact_mut(depth)) {
        let max = xs.iter().fold(f32::MIN, |m, &v| if v > m { v } else { m });
        let sum = xs.iter().fold(0.0f32, |s, &v| s + exp_f32(v - max));
        let log_sum = libm::log(f64::from(sum)) as f32;
        for (&v, o) in xs.iter().zip(ys.iter_mut()) {
            *o = (v - max) - log_sum;
        }
    }
}

/// A difference from the row's maximum (≤ 0) in Q5.26: `SRDHM(diff · 2^left_shift,
/// multiplier)`, TFLite's `MultiplyByQuantizedMultiplierGreaterThanOne` (the generic
/// `MultiplyByQuantizedMultiplier` LOG_SOFTMAX calls is the same for its left shift).
#[inline(always)]
fn diff_q5_26(diff: i32, p: &SoftmaxParams) -> i32 {
    saturating_rounding_doubling_high_mul(diff << p.left_shift, p.multiplier)
}

/// The Q12.19 sum of `exp` of a row's differences from its maximum `max`, those below
/// `diff_min` left out: the first pass of int8 SOFTMAX and LOG_SOFTMAX. At most 511 terms of
/// at most 2^19 each: no overflow. Inlined: a frame of its own would deepen both kernels' stack.
#[inline(always)]
fn sum_of_exps_q12(xs: &[i8], max: i32, p: &SoftmaxParams) -> i32 {
    let mut sum = 0i32;
    for &v in xs {
        let diff = i32::from(v) - max;
        if diff >= p.diff_min {
            // Rescale<12>: the Q0.31 exponential as Q12.19.
            let e = exp_on_negative_values_q5_26(diff_q5_26(diff, p));
            sum = sum.wrapping_add(rounding_divide_by_pot(e, 12));
        }
    }
    sum
}

/// An int8 LOG_SOFTMAX's constants, as TFLite's `Prepare` computes them
/// (`PreprocessLogSoftmaxScalingExp` with 5 integer bits, `CalculateInputRadius`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LogSoftmaxParams {
    /// The input rescaling to Q5.26 and `diff_min`, as SOFTMAX's with β = 1.
    pub input: SoftmaxParams,
    /// `2^(31 − left_shift) / multiplier` (below 1) as a Q31 multiplier…
    pub reverse_multiplier: i32,
    /// … and its shift (−31 to 0).
    pub reverse_shift: i32,
}

/// int8 LOG_SOFTMAX of each row of `depth` values (at most [`SOFTMAX_I8_MAX_DEPTH`]), the
/// output quantized with scale 16/256 and zero point 127, as TFLite's reference
/// `LogSoftmax`: the differences from the row's maximum at or above `diff_min` rescaled to
/// Q5.26, their exponentials summed in Q12.19, the sum's logarithm in Q5.26
/// ([`log_x_ge_1`]); each output `RDBPOT(d − log_sum, 22) + 127`, or −128 where the
/// difference is at or below the larger of `diff_min − 1` and the log-sum's most negative
/// representable difference scaled back (the double-rounding `MultiplyByQuantizedMultiplier`).
#[inline(never)]
pub fn log_softmax_i8(x: &[i8], y: &mut [i8], depth: usize, p: &LogSoftmaxParams) {
    if depth == 0 || depth > SOFTMAX_I8_MAX_DEPTH {
        return;
    }
    let q = &p.input;
    for (xs, ys) in x.chunks_exact(depth).zip(y.chunks_exact_mut(depth)) {
        let max = i32::from(xs.iter().copied().max().unwrap_or(i8::MIN));
        let sum = sum_of_exps_q12(xs, max, q);
        // The maximum's own term is 2^19 (one in Q12.19): the logarithm's input is ≥ 1.
        let log_sum = log_x_ge_1(sum, 12, 5);
        let reversed = multiply_by_quantized_multiplier_double_rounding(
            log_sum.wrapping_add(i32::MIN),
            p.reverse_multiplier,
            p.reverse_shift,
        );
        let adjusted_diff_min = (q.diff_min - 1).max(reversed);
        for (&v, o) in xs.iter().zip(ys.iter_mut()) {
            let diff = i32::from(v) - max;
            *o = if diff > adjusted_diff_min {
                let out =
                    rounding_divide_by_pot(diff_q5_26(diff, q).wrapping_sub(log_sum), 22) + 127;
                out.clamp(-128, 127) as i8
            } else {
                i8::MIN
            };
        }
    }
}

/// int8 SOFTMAX of each row of `depth` values (at most [`SOFTMAX_I8_MAX_DEPTH`]), the output
/// quantized with scale 1/256 and zero point −128, as TFLite's reference kernel: each
/// difference from the row's maximum rescaled to Q5.26, its exponential in Q0.31, the sum in
/// Q12.19, one reciprocal per row, and each output `RDBPOT(SRDHM(1/sum, e), n + 23) − 128`.
#[inline(never)]
pub fn softmax_i8(x: &[i8], y: &mut [i8], depth: usize, p: &SoftmaxParams) {
    if depth == 0 || depth > SOFTMAX_I8_MAX_DEPTH {
        return;
    }
    let exp_of = |diff: i32| exp_on_negative_values_q5_26(diff_q5_26(diff, p));
    for (xs, ys) in x.chunks_exact(depth).zip(y.chunks_exact_mut(depth)) {
        let max = i32::from(xs.iter().copied().max().unwrap_or(i8::MIN));
        let sum = sum_of_exps_q12(xs, max, p);
        // The maximum's own term is 2^19, so the sum is positive.
        // The Q12.19 sum's reciprocal (`GetReciprocal(sum, 12, …)`).
        let (scale, bits_over_unit) = reciprocal(sum, 12);
        for (&v, o) in xs.iter().zip(ys.iter_mut()) {
            let diff = i32::from(v) - max;
            *o = if diff >= p.diff_min {
                let e = saturating_rounding_doubling_high_mul(scale, exp_of(diff));
                let unsat = rounding_divide_by_pot(e, bits_over_unit + 23);
                (unsat - 128).clamp(-128, 127) as i8
            } else {
                i8::MIN
            };
        }
    }
}

/// TFLite's int16 SOFTMAX table of `exp(x)` for x in [−10, 0] (index 0 at −10, 512 at 0),
/// Q0.15, 512 steps and the end point: `LUTPopulate` in `double` (each entry the sample at
/// its left end less half the interpolation's error at the step's midpoint). A constant, as
/// TFLite's is for every scale; the unit test below recomputes it from `f64::exp`.
#[cfg(feature = "int16")]
pub(crate) static SOFTMAX_EXP_LUT: [i16; 513] = [
    2, 2, 2, 2, 2, 2, 2, 2, 2, 2, 2, 2, 2, 2, 2, 2, 2, 2, 2, 2, 2, 2, 2, 2, 2, 2, 2, 3, 3, 3, 3, 3,
    3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 4, 4, 4, 4, 4, 4, 4, 4, 4, 4, 4, 4, 4, 5, 5, 5, 5, 5, 5, 5,
    5, 5, 5, 6, 6, 6, 6, 6, 6, 6, 6, 7, 7, 7, 7, 7, 7, 7, 7, 8, 8, 8, 8, 8, 8, 9, 9, 9, 9, 9, 9,
    10, 10, 10, 10, 10, 11, 11, 11, 11, 11, 12, 12, 12, 12, 13, 13, 13, 13, 14, 14, 14, 14, 15, 15,
    15, 16, 16, 16, 17, 17, 17, 18, 18, 18, 19, 19, 19, 20, 20, 21, 21, 21, 22, 22, 23, 23, 24, 24,
    25, 25, 26, 26, 27, 27, 28, 28, 29, 29, 30, 30, 31, 32, 32, 33, 34, 34, 35, 36, 36, 37, 37, 38,
    39, 40, 40, 42, 42, 43, 44, 45, 45, 46, 47, 48, 49, 50, 51, 52, 53, 54, 55, 56, 57, 59, 60, 60,
    62, 63, 65, 65, 67, 68, 69, 71, 73, 74, 75, 77, 78, 80, 81, 83, 85, 86, 88, 90, 92, 93, 95, 97,
    99, 101, 103, 105, 107, 109, 112, 114, 116, 118, 121, 123, 126, 128, 131, 133, 135, 139, 141,
    144, 147, 149, 152, 155, 158, 162, 165, 168, 171, 174, 178, 181, 185, 189, 192, 196, 200, 204,
    208, 212, 217, 221, 225, 230, 234, 239, 243, 248, 253, 258, 263, 268, 273, 279, 284, 290, 296,
    302, 308, 314, 320, 327, 333, 340, 346, 353, 360, 366, 374, 381, 389, 397, 404, 413, 421, 429,
    437, 446, 455, 464, 473, 482, 492, 501, 511, 522, 532, 543, 553, 564, 575, 586, 598, 610, 622,
    634, 646, 659, 672, 685, 699, 713, 727, 741, 756, 771, 786, 801, 817, 833, 850, 866, 884, 901,
    919, 937, 955, 974, 993, 1013, 1033, 1053, 1074, 1095, 1117, 1139, 1161, 1184, 1207, 1232,
    1256, 1281, 1306, 1332, 1358, 1385, 1412, 1440, 1468, 1497, 1527, 1557, 1587, 1619, 1651, 1683,
    1716, 1750, 1785, 1820, 1856, 1892, 1930, 1968, 2006, 2046, 2087, 2128, 2170, 2212, 2256, 2300,
    2346, 2392, 2439, 2488, 2537, 2587, 2638, 2690, 2743, 2796, 2852, 2908, 2966, 3024, 3084, 3145,
    3207, 3270, 3334, 3400, 3467, 3535, 3605, 3677, 3749, 3822, 3898, 3975, 4053, 4133, 4214, 4297,
    4383, 4469, 4557, 4647, 4739, 4833, 4927, 5024, 5124, 5225, 5328, 5433, 5541, 5649, 5761, 5875,
    5991, 6109, 6230, 6352, 6477, 6605, 6736, 6868, 7004, 7141, 7282, 7427, 7572, 7722, 7874, 8030,
    8188, 8350, 8514, 8683, 8854, 9028, 9206, 9387, 9572, 9762, 9954, 10151, 10351, 10555, 10763,
    10976, 11191, 11412, 11637, 11867, 12102, 12341, 12583, 12831, 13085, 13342, 13606, 13874,
    14148, 14427, 14711, 15002, 15297, 15599, 15907, 16221, 16541, 16867, 17199, 17539, 17884,
    18237, 18597, 18964, 19338, 19719, 20108, 20505, 20909, 21322, 21742, 22171, 22608, 23054,
    23509, 23973, 24445, 24928, 25419, 25921, 26432, 26953, 27485, 28027, 28580, 29143, 29718,
    30304, 30902, 31512, 32133, 32767,
];

/// TFLite's int16 SOFTMAX table of `1 / (1 + x)` for x in [0, 1], built as
/// [`SOFTMAX_EXP_LUT`] is.
#[cfg(feature = "int16")]
pub(crate) static SOFTMAX_RECIPROCAL_LUT: [i16; 513] = [
    32767, 32704, 32640, 32578, 32514, 32451, 32388, 32326, 32264, 32202, 32141, 32079, 32018,
    31957, 31896, 31835, 31775, 31715, 31655, 31596, 31537, 31476, 31418, 31359, 31301, 31242,
    31184, 31127, 31069, 31011, 30954, 30897, 30840, 30784, 30727, 30671, 30615, 30560, 30504,
    30449, 30394, 30339, 30283, 30229, 30175, 30121, 30067, 30013, 29960, 29906, 29853, 29800,
    29746, 29694, 29642, 29589, 29537, 29486, 29434, 29382, 29331, 29280, 29229, 29177, 29127,
    29076, 29026, 28976, 28926, 28877, 28827, 28777, 28728, 28679, 28630, 28581, 28532, 28484,
    28436, 28388, 28340, 28292, 28244, 28197, 28150, 28103, 28056, 28008, 27962, 27915, 27869,
    27823, 27777, 27731, 27685, 27640, 27594, 27549, 27504, 27459, 27413, 27369, 27324, 27280,
    27236, 27192, 27148, 27104, 27060, 27016, 26973, 26930, 26887, 26844, 26801, 26758, 26715,
    26673, 26630, 26588, 26546, 26504, 26463, 26421, 26380, 26338, 26297, 26255, 26214, 26174,
    26132, 26092, 26051, 26011, 25971, 25931, 25891, 25851, 25811, 25772, 25732, 25693, 25653,
    25614, 25575, 25536, 25497, 25458, 25420, 25381, 25343, 25305, 25267, 25229, 25191, 25153,
    25116, 25078, 25041, 25003, 24967, 24928, 24892, 24855, 24818, 24781, 24745, 24709, 24672,
    24636, 24600, 24564, 24528, 24492, 24457, 24421, 24385, 24350, 24315, 24280, 24245, 24210,
    24175, 24140, 24105, 24070, 24036, 24002, 23967, 23933, 23899, 23865, 23831, 23798, 23764,
    23730, 23697, 23664, 23630, 23597, 23564, 23530, 23498, 23465, 23432, 23399, 23366, 23334,
    23302, 23269, 23237, 23205, 23173, 23141, 23109, 23077, 23046, 23014, 22982, 22951, 22920,
    22888, 22857, 22826, 22795, 22764, 22733, 22703, 22672, 22641, 22611, 22580, 22550, 22520,
    22490, 22459, 22429, 22400, 22370, 22340, 22310, 22281, 22251, 22221, 22192, 22163, 22134,
    22104, 22075, 22046, 22017, 21988, 21959, 21931, 21902, 21874, 21845, 21817, 21788, 21760,
    21732, 21704, 21676, 21648, 21620, 21592, 21565, 21537, 21509, 21482, 21455, 21427, 21400,
    21372, 21345, 21318, 21291, 21264, 21237, 21210, 21183, 21157, 21130, 21103, 21077, 21050,
    21024, 20998, 20971, 20945, 20919, 20893, 20867, 20841, 20815, 20790, 20764, 20738, 20713,
    20687, 20662, 20636, 20611, 20586, 20560, 20535, 20510, 20485, 20460, 20435, 20410, 20385,
    20360, 20336, 20311, 20287, 20262, 20238, 20213, 20189, 20165, 20141, 20117, 20092, 20068,
    20044, 20021, 19997, 19973, 19949, 19926, 19902, 19878, 19855, 19832, 19808, 19784, 19762,
    19738, 19715, 19692, 19668, 19645, 19622, 19600, 19577, 19553, 19531, 19508, 19485, 19463,
    19440, 19418, 19395, 19373, 19351, 19328, 19306, 19284, 19262, 19240, 19218, 19196, 19174,
    19152, 19130, 19109, 19087, 19065, 19044, 19022, 19000, 18979, 18958, 18936, 18915, 18893,
    18872, 18851, 18830, 18809, 18787, 18766, 18745, 18725, 18704, 18682, 18662, 18641, 18620,
    18600, 18579, 18559, 18538, 18518, 18497, 18477, 18457, 18436, 18416, 18396, 18376, 18356,
    18336, 18316, 18296, 18276, 18256, 18236, 18216, 18197, 18177, 18157, 18138, 18118, 18099,
    18079, 18059, 18040, 18021, 18001, 17982, 17963, 17944, 17924, 17905, 17886, 17867, 17848,
    17829, 17810, 17791, 17772, 17754, 17735, 17716, 17697, 17679, 17660, 17641, 17623, 17604,
    17586, 17568, 17549, 17531, 17513, 17494, 17476, 17458, 17440, 17422, 17404, 17386, 17368,
    17350, 17332, 17314, 17296, 17278, 17261, 17243, 17225, 17208, 17190, 17172, 17155, 17137,
    17120, 17102, 17085, 17067, 17050, 17033, 17015, 16999, 16981, 16964, 16947, 16930, 16913,
    16895, 16878, 16862, 16845, 16828, 16810, 16794, 16777, 16760, 16743, 16727, 16710, 16693,
    16677, 16660, 16644, 16627, 16611, 16594, 16578, 16562, 16545, 16529, 16513, 16497, 16480,
    16464, 16448, 16432, 16416, 16400, 16384,
];

/// TFLite's `generic_int16_table_lookup`: a 513-entry Q0.15 table read at `value`'s top 9
/// bits (offset by 256) and linearly interpolated on its low 7, rounded.
#[cfg(feature = "int16")]
#[inline(always)]
fn table_lookup_i16(value: i16, table: &[i16; 513]) -> i16 {
    // 0..=511: value >> 7 lies in −256..=255.
    let index = (256 + (i32::from(value) >> 7)) as usize;
    let offset = i32::from(value) & 0x7f;
    let (base, next) = (table[index], table[index + 1]);
    // The table's int16 difference, wrapping, as TFLite forms it (`int16_t slope`).
    let slope = i32::from(next.wrapping_sub(base));
    (i32::from(base) + ((slope * offset + 64) >> 7)) as i16
}

/// Entries of TFLite's int16 lookup tables: 512 steps over the input's range and its end.
#[cfg(feature = "int16")]
pub const LUT_I16_LEN: usize = 513;

/// The int16 → int16 table of a float function, as LiteRT's int16 EXP, LOG and GELU build it
/// (`LUTPopulate<int16_t>`, in float): over `[s_in · (−32768 − zp_in), s_in · (32767 − zp_in)]`
/// in 512 steps, entry `i` the rounded sample at the step's start, scaled by
/// `65536 / (s_out · 65535)`, less half the rounded error of interpolating at the step's
/// midpoint; the last the end point, all clamped to int16 (no output zero point: TFLite's are
/// 0). Where `f` gives NaN (LOG below zero) the entry is −32768, and a NaN sample takes part
/// in its neighbour's interpolation as −32769, as LiteRT's x86 build gives them; infinities
/// saturate. `table` shorter than [`LUT_I16_LEN`] is left alone.
#[cfg(feature = "int16")]
pub fn build_int16_table(
    table: &mut [i16],
    f: impl Fn(f32) -> f32,
    in_scale: f32,
    in_zero_point: i32,
    out_scale: f32,
    out_zero_point: i32,
) {
    let Some(table) = table.get_mut(..LUT_I16_LEN) else {
        return;
    };
    let at = |scale: f32, zero_point: i32, q: i32| scale * (q - zero_point) as f32;
    let (input_min, input_max) = (
        at(in_scale, in_zero_point, -32768),
        at(in_scale, in_zero_point, 32767),
    );
    let output_range = at(out_scale, out_zero_point, 32767) - at(out_scale, out_zero_point, -32768);
    let step = (input_max - input_min) / 512.0;
    let half_step = step / 2.0;
    let inverse = 65536.0f32 / output_range;
    let round = round_half_away_f32;
    // The clamped value as int16; NaN (which passes TFLite's float clamps) is −32768 in
    // LiteRT's x86 build (its conversion gives `INT_MIN`).
    let entry = |v: f32| {
        if v.is_nan() {
            i16::MIN
        } else {
            v.clamp(-32768.0, 32767.0) as i16
        }
    };
    for (i, slot) in table.iter_mut().take(512).enumerate() {
        let start = input_min + i as f32 * step;
        let val = f(start);
        let midpoint = f(input_min + i as f32 * step + half_step);
        let next = f(input_min + (i + 1) as f32 * step);
        // A NaN sample (LOG below zero) counts as one below the table's least value: what
        // LiteRT's x86 build gives, measured (the entry at −s_in/2, whose midpoint and next
        // sample are finite, is then the same as LiteRT's for every scale pair we tried).
        let scaled = |v: f32| if v.is_nan() { -32769.0 } else { v * inverse };
        let sample = round(scaled(val));
        let interpolated = round((scaled(next) + round(scaled(val))) / 2.0);
        let bias = round((interpolated - round(scaled(midpoint))) / 2.0);
        *slot = entry(sample - bias);
    }
    table[512] = entry(round(f(input_max) * inverse));
}

/// int16 element-wise lookup through a table from [`build_int16_table`], interpolated on each
/// input's low 7 bits (LiteRT's `LUTLookup`); a short table leaves `y` alone.
#[cfg(feature = "int16")]
pub fn lookup_i16(x: &[i16], y: &mut [i16], table: &[i16]) {
    let Some(table) = table.first_chunk::<LUT_I16_LEN>() else {
        return;
    };
    for (a, b) in x.iter().zip(y.iter_mut()) {
        *b = table_lookup_i16(*a, table);
    }
}

/// int16 SOFTMAX of each row of `depth` values (zero points 0, the output at 2^-15), as
/// TFLite's reference `SoftmaxInt16`: each difference from the row's maximum rescaled by
/// `multiplier`/`shift` (`s_in · β / (10 / 65535)`, so that −65535..=0 spans −10..=0; the
/// double-rounding `MultiplyByQuantizedMultiplier` LiteRT's reference kernel uses), moved to
/// −32768..=32767 and read from [`SOFTMAX_EXP_LUT`]; the Q16.15 sum normalised to its leading
/// bit and read from [`SOFTMAX_RECIPROCAL_LUT`] as `1 / (1 + x)`; each output the exponential
/// times that reciprocal, shifted back by the sum's headroom and rounded, within 0..=32767.
/// The exponentials wait in `y` (no scratch row). Rows past the shorter of `x` and `y` are
/// left alone; `depth` 0 does nothing.
#[cfg(feature = "int16")]
#[inline(never)]
pub fn softmax_i16(x: &[i16], y: &mut [i16], depth: usize, multiplier: i32, shift: i32) {
    use crate::micro::fixed_point::multiply_by_quantized_multiplier_double_rounding as rescale;
    if depth == 0 || depth > SOFTMAX_I16_MAX_DEPTH {
        return;
    }
    for (xs, ys) in x.chunks_exact(depth).zip(y.chunks_exact_mut(depth)) {
        let max = i32::from(xs.iter().copied().max().unwrap_or(i16::MIN));
        let mut sum = 0i32;
        for (&v, e) in xs.iter().zip(ys.iter_mut()) {
            let scaled = rescale(i32::from(v) - max, multiplier, shift);
            let symmetric = scaled.saturating_add(32767).clamp(-32768, 32767) as i16;
            *e = table_lookup_i16(symmetric, &SOFTMAX_EXP_LUT);
            // At most 65,536 terms below 2^15 each (a tensor's row): no overflow.
            sum = sum.wrapping_add(i32::from(*e));
        }
        // The maximum's own term is 2^15 − 1, so the sum is positive and its headroom at most
        // 17: the shifts below stay within 14..=30.
        let headroom_plus_one = (sum as u32).leading_zeros();
        let shifted = (((i64::from(sum) << (headroom_plus_one - 1)) + (1 << 13)) >> 14) as i32;
        let symmetric = (shifted - ((1 << 15) + (1 << 16))).clamp(-32768, 32767) as i16;
        let reciprocal = i64::from(table_lookup_i16(symmetric, &SOFTMAX_RECIPROCAL_LUT));
        let right_shift = 31 - headroom_plus_one;
        let round = 1i64 << (right_shift - 1);
        for e in ys.iter_mut() {
            let r = ((i64::from(*e) * reciprocal + round) >> right_shift) as i32;
            *e = r.clamp(0, 32767) as i16;
        }
    }
}

#[cfg(all(test, feature = "int16"))]
mod tests {
    use super::*;

    /// TFLite's `LUTPopulateInt16<double>` for a 16-bit table over the int16 range of the
    /// given input and output quantization: 512 steps, each entry the rounded sample at the
    /// step's start less half the rounded error of interpolating at its midpoint, the last
    /// entry the end point. `f64::round` rounds half away from zero, as C's `round`.
    fn lut_populate(f: fn(f64) -> f64, input: (f64, i32), output: (f64, i32)) -> Vec<i16> {
        let at =
            |(scale, zero_point): (f64, i32), q: i16| scale * f64::from(i32::from(q) - zero_point);
        let (input_min, input_max) = (at(input, i16::MIN), at(input, i16::MAX));
        let (output_min, output_max) = (at(output, i16::MIN), at(output, i16::MAX));
        let step = (input_max - input_min) / 512.0;
        let half_step = step / 2.0;
        let inv = 65536.0 / (output_max - output_min);
        let clamp = |v: f64| v.clamp(-32768.0, 32767.0) as i16;
        let mut table: Vec<i16> = (0..512)
            .map(|i| {
                let val = f(input_min + f64::from(i) * step);
                let midpoint = f(input_min + f64::from(i) * step + half_step);
                let next = f(input_min + f64::from(i + 1) * step);
                let interpolated = ((next * inv + (val * inv).round()) / 2.0).round();
                let bias = ((interpolated - (midpoint * inv).round()) / 2.0).round();
                clamp((val * inv).round() - bias)
            })
            .collect();
        table.push(clamp((f(input_max) * inv).round()));
        table
    }

    #[test]
    fn tables_are_tflites_lut_populate_in_double() {
        let range = 65535.0;
        let exp = lut_populate(f64::exp, (10.0 / range, 32767), (2.0 / range, 0));
        assert_eq!(SOFTMAX_EXP_LUT.to_vec(), exp);
        let reciprocal = lut_populate(|x| 1.0 / (1.0 + x), (1.0 / range, -32768), (2.0 / range, 0));
        assert_eq!(SOFTMAX_RECIPROCAL_LUT.to_vec(), reciprocal);
        // exp(0) saturates at 2^15 − 1; 1/(1 + 0) too, 1/(1 + 1) is half.
        assert_eq!(
            (SOFTMAX_EXP_LUT[512], SOFTMAX_RECIPROCAL_LUT[0]),
            (32767, 32767)
        );
        assert_eq!(SOFTMAX_RECIPROCAL_LUT[512], 16384);
    }

    #[test]
    fn int16_softmax_rows_sum_to_one_and_order_as_their_inputs() {
        // s_in = 1/1024 (inputs −32..32), β = 1: multiplier s_in · 6553.5.
        let (multiplier, shift) =
            crate::micro::fixed_point::quantize_multiplier(65535.0 / 10.0 / 1024.0);
        let x: Vec<i16> = vec![0, 1024, -1024, 2048, 300, 300, -32768, 32767];
        let mut y = vec![0i16; 8];
        softmax_i16(&x, &mut y, 4, multiplier, shift);
        for (xs, ys) in x.chunks(4).zip(y.chunks(4)) {
            let sum: i32 = ys.iter().map(|&v| i32::from(v)).sum();
            assert!((sum - 32768).abs() <= 8, "{ys:?}");
            let want: Vec<f64> = {
                let e: Vec<f64> = xs.iter().map(|&v| (f64::from(v) / 1024.0).exp()).collect();
                let s: f64 = e.iter().sum();
                e.iter().map(|v| v / s * 32768.0).collect()
            };
            for (&got, want) in ys.iter().zip(&want) {
                assert!((f64::from(got) - want).abs() <= 40.0, "{ys:?} vs {want:?}");
            }
        }
        // A row of one value is 1.
        let mut one = [0i16];
        softmax_i16(&[-5], &mut one, 1, multiplier, shift);
        assert!(one[0] >= 32700, "{one:?}");
    }
}
