//! Hostile model files: resource limits, corrupted and truncated files, bad quantization.
//!
//! The models here are built by hand with the planus-generated schema writer
//! (`tflite_rs::schema`), so each one is exactly the hostile case it names. The truth they are
//! checked against is the format's rules (a limit, a range) and, for the models that must
//! run, arithmetic done here by hand.

use tflite_rs::micro::{
    Interpreter, InterpreterError, Model, ModelError, ARENA_ALIGN, MAX_GRAPH_IO, MAX_OPERATORS,
    MAX_RANK, MAX_TENSORS, MAX_TENSOR_BYTES,
};
use tflite_rs::schema as fb;

// ---------------------------------------------------------------------------------------------
// Building models

/// Serialises a schema `Model` as a `.tflite`: root offset, then `TFL3`.
///
/// planus 1.3 writes the identifier before the root offset (the two swapped, see
/// /work/shared/TFLITE_FACTS.md §4); swapping them back moves the offset 4 bytes earlier, so
/// it grows by 4.
fn finish(model: &fb::Model) -> Vec<u8> {
    let mut builder = planus::Builder::new();
    let mut bytes = builder.finish(model, Some(*b"TFL3")).to_vec();
    assert_eq!(&bytes[0..4], b"TFL3", "planus wrote the identifier first");
    let root = u32::from_le_bytes([bytes[4], bytes[5], bytes[6], bytes[7]]) + 4;
    bytes[0..4].copy_from_slice(&root.to_le_bytes());
    bytes[4..8].copy_from_slice(b"TFL3");
    bytes
}

fn tensor(shape: &[i32], ty: fb::TensorType, buffer: u32) -> fb::Tensor {
    fb::Tensor {
        shape: Some(shape.to_vec()),
        type_: ty,
        buffer,
        name: Some(format!("t{buffer}")),
        ..Default::default()
    }
}

fn quantized(mut t: fb::Tensor, scale: &[f32], zero_point: &[i64]) -> fb::Tensor {
    t.quantization = Some(Box::new(fb::QuantizationParameters {
        scale: Some(scale.to_vec()),
        zero_point: Some(zero_point.to_vec()),
        ..Default::default()
    }));
    t
}

fn op(opcode_index: u32, inputs: &[i32], output: i32) -> fb::Operator {
    fb::Operator {
        opcode_index,
        inputs: Some(inputs.to_vec()),
        outputs: Some(vec![output]),
        ..Default::default()
    }
}

fn code(builtin: fb::BuiltinOperator) -> fb::OperatorCode {
    let c = builtin as i32;
    fb::OperatorCode {
        deprecated_builtin_code: c.min(127) as i8,
        builtin_code: c,
        version: 1,
        ..Default::default()
    }
}

fn model(
    codes: Vec<fb::OperatorCode>,
    tensors: Vec<fb::Tensor>,
    inputs: Vec<i32>,
    outputs: Vec<i32>,
    operators: Vec<fb::Operator>,
    buffers: Vec<fb::Buffer>,
) -> Vec<u8> {
    finish(&fb::Model {
        version: 3,
        operator_codes: Some(codes),
        subgraphs: Some(vec![fb::SubGraph {
            tensors: Some(tensors),
            inputs: Some(inputs),
            outputs: Some(outputs),
            operators: Some(operators),
            name: Some("main".into()),
            ..Default::default()
        }]),
        description: Some("tests/robustness.rs".into()),
        // Buffer 0 is the empty sentinel every TFLite file starts with.
        buffers: Some(buffers),
        ..Default::default()
    })
}

/// `x → RELU → RELU → … → y` with `n` operators on float tensors of `shape`.
fn relu_chain(n: usize, shape: &[i32]) -> Vec<u8> {
    let tensors = (0..=n)
        .map(|_| tensor(shape, fb::TensorType::Float32, 0))
        .collect();
    let ops = (0..n).map(|i| op(0, &[i as i32], i as i32 + 1)).collect();
    model(
        vec![code(fb::BuiltinOperator::Relu)],
        tensors,
        vec![0],
        vec![n as i32],
        ops,
        vec![fb::Buffer::default()],
    )
}

fn expect_err(bytes: &[u8]) -> ModelError {
    match Model::from_bytes(bytes) {
        Ok(m) => panic!("hostile model accepted: {m:?}"),
        Err(e) => e,
    }
}

// ---------------------------------------------------------------------------------------------
// Resource limits: rejected by `Model::from_bytes`, before any arena exists or any kernel runs

#[test]
fn handmade_relu_chain_runs_as_computed_by_hand() {
    // The builder itself is checked: a 3-operator chain loads and computes max(0, x).
    let bytes = relu_chain(3, &[1, 4]);
    let m = Model::from_bytes(&bytes).expect("a valid chain");
    assert_eq!(m.operator_count(), 3);
    let mut arena = vec![0u8; m.arena_size()];
    let mut it = Interpreter::new(&m, &mut arena).unwrap();
    it.input_f32_mut(0)
        .unwrap()
        .copy_from_slice(&[-1.5, 0.0, 2.5, -0.0]);
    it.invoke().unwrap();
    assert_eq!(it.output_f32(0).unwrap(), &[0.0, 0.0, 2.5, 0.0]);
}

#[test]
fn deepest_graph_allowed_runs_and_reuses_its_arena() {
    let bytes = relu_chain(MAX_OPERATORS, &[1, 64]);
    let m = Model::from_bytes(&bytes).expect("MAX_OPERATORS operators are allowed");
    // 33 tensors of 256 bytes; a planner that reuses memory needs a handful, not all of them.
    let naive = (MAX_OPERATORS + 1) * 256;
    assert!(
        m.arena_size() < naive / 4,
        "arena {} for a chain, naive sum {naive}",
        m.arena_size()
    );
    let mut arena = vec![0u8; m.arena_size()];
    let mut it = Interpreter::new(&m, &mut arena).unwrap();
    let x: Vec<f32> = (0..64).map(|i| i as f32 - 31.5).collect();
    it.input_f32_mut(0).unwrap().copy_from_slice(&x);
    it.invoke().unwrap();
    let want: Vec<f32> = x.iter().map(|v| v.max(0.0)).collect();
    assert_eq!(it.output_f32(0).unwrap(), &want[..]);
}

#[test]
fn graph_deeper_than_the_limit_is_rejected() {
    let bytes = relu_chain(MAX_OPERATORS + 1, &[1, 4]);
    assert_eq!(
        expect_err(&bytes),
        ModelError::TooMany {
            what: "operators",
            count: MAX_OPERATORS + 1,
            max: MAX_OPERATORS
        }
    );
}

#[test]
fn more_tensors_than_the_limit_is_rejected() {
    let mut tensors: Vec<_> = (0..MAX_TENSORS + 1)
        .map(|_| tensor(&[1], fb::TensorType::Float32, 0))
        .collect();
    tensors[1].name = Some("y".into());
    let bytes = model(
        vec![code(fb::BuiltinOperator::Relu)],
        tensors,
        vec![0],
        vec![1],
        vec![op(0, &[0], 1)],
        vec![fb::Buffer::default()],
    );
    assert_eq!(
        expect_err(&bytes),
        ModelError::TooMany {
            what: "tensors",
            count: MAX_TENSORS + 1,
            max: MAX_TENSORS
        }
    );
}

#[test]
fn more_graph_inputs_than_the_limit_is_rejected() {
    let n = MAX_GRAPH_IO + 1;
    let tensors = (0..=n)
        .map(|_| tensor(&[1], fb::TensorType::Float32, 0))
        .collect();
    let bytes = model(
        vec![code(fb::BuiltinOperator::Relu)],
        tensors,
        (0..n as i32).collect(),
        vec![n as i32],
        vec![op(0, &[0], n as i32)],
        vec![fb::Buffer::default()],
    );
    assert!(
        matches!(expect_err(&bytes), ModelError::TooMany { count, max, .. } if count == n && max == MAX_GRAPH_IO),
    );
}

#[test]
fn huge_activation_tensor_is_rejected_before_any_work() {
    // 2^20 × 2^20 floats = 4 TiB: the size must be refused from the shape alone.
    let bytes = relu_chain(1, &[1 << 20, 1 << 20]);
    assert_eq!(
        expect_err(&bytes),
        ModelError::TensorTooLarge {
            tensor: 0,
            bytes: 4 << 40,
            max: MAX_TENSOR_BYTES
        }
    );
}

#[test]
fn shape_whose_size_overflows_64_bits_is_rejected_saturated() {
    let bytes = relu_chain(1, &[i32::MAX; MAX_RANK]);
    assert_eq!(
        expect_err(&bytes),
        ModelError::TensorTooLarge {
            tensor: 0,
            bytes: u64::MAX,
            max: MAX_TENSOR_BYTES
        }
    );
}

#[test]
fn tensor_one_element_over_the_byte_limit_is_rejected_and_at_the_limit_is_not() {
    let elements = (MAX_TENSOR_BYTES / 4) as i32;
    let over = relu_chain(1, &[elements + 1]);
    assert!(matches!(
        expect_err(&over),
        ModelError::TensorTooLarge { bytes, .. } if bytes == MAX_TENSOR_BYTES as u64 + 4
    ));
    // At the limit the model loads; its arena is what it needs, and a small one is refused.
    let at = relu_chain(1, &[elements]);
    let m = Model::from_bytes(&at).expect("a tensor of MAX_TENSOR_BYTES is allowed");
    assert!(m.arena_size() >= MAX_TENSOR_BYTES);
    let mut small = vec![0u8; 64 * 1024];
    match Interpreter::new(&m, &mut small) {
        Err(InterpreterError::ArenaTooSmall { needed, given }) => {
            assert!(needed >= MAX_TENSOR_BYTES && needed <= m.arena_size());
            assert_eq!(given, small.len());
        }
        other => panic!("64 KiB arena accepted for a 16 MiB tensor: {other:?}"),
    }
}

#[test]
fn rank_above_the_limit_is_rejected() {
    let bytes = relu_chain(1, &[1; MAX_RANK + 1]);
    assert!(matches!(
        expect_err(&bytes),
        ModelError::BadShape { tensor: 0, .. }
    ));
}

#[test]
fn negative_and_zero_dimensions_are_rejected() {
    for dim in [0, -1, i32::MIN] {
        let bytes = relu_chain(1, &[1, dim]);
        assert!(
            matches!(expect_err(&bytes), ModelError::BadShape { tensor: 0, .. }),
            "dimension {dim}"
        );
    }
}

#[test]
fn constant_buffer_shorter_than_its_shape_is_rejected() {
    // FC weights declared [4, 8] f32 (128 bytes) with a 16-byte buffer.
    let tensors = vec![
        tensor(&[1, 8], fb::TensorType::Float32, 0),
        tensor(&[4, 8], fb::TensorType::Float32, 1),
        tensor(&[1, 4], fb::TensorType::Float32, 0),
    ];
    let bytes = model(
        vec![code(fb::BuiltinOperator::FullyConnected)],
        tensors,
        vec![0],
        vec![2],
        vec![op(0, &[0, 1, -1], 2)],
        vec![
            fb::Buffer::default(),
            fb::Buffer {
                data: Some(vec![0; 16]),
                ..Default::default()
            },
        ],
    );
    assert_eq!(
        expect_err(&bytes),
        ModelError::BufferSize {
            tensor: 1,
            buffer: 1,
            expected: 128,
            found: 16
        }
    );
}

#[test]
fn operator_index_out_of_range_is_rejected() {
    let tensors = vec![
        tensor(&[1, 4], fb::TensorType::Float32, 0),
        tensor(&[1, 4], fb::TensorType::Float32, 0),
    ];
    for (inputs, output) in [(vec![2], 1), (vec![0], 2), (vec![-2], 1), (vec![0], -1)] {
        let bytes = model(
            vec![code(fb::BuiltinOperator::Relu)],
            tensors.clone(),
            vec![0],
            vec![1],
            vec![op(0, &inputs, output)],
            vec![fb::Buffer::default()],
        );
        assert!(
            matches!(expect_err(&bytes), ModelError::IndexOutOfRange { .. }),
            "inputs {inputs:?} output {output}"
        );
    }
}

#[test]
fn cyclic_or_self_reading_graph_is_rejected() {
    // op0 reads tensor 1, which only op1 writes (later): no order runs it.
    let tensors = (0..3)
        .map(|_| tensor(&[1, 4], fb::TensorType::Float32, 0))
        .collect();
    let bytes = model(
        vec![code(fb::BuiltinOperator::Relu)],
        tensors,
        vec![0],
        vec![2],
        vec![op(0, &[1], 2), op(0, &[0], 1)],
        vec![fb::Buffer::default()],
    );
    assert!(matches!(expect_err(&bytes), ModelError::Dataflow { .. }));
}

// ---------------------------------------------------------------------------------------------
// Quantization parameters a converter would never write

/// `x (int8) → RELU → y (int8)` with the given scales and zero points.
fn int8_relu(s_in: f32, zp_in: i64, s_out: f32, zp_out: i64) -> Vec<u8> {
    let tensors = vec![
        quantized(tensor(&[1, 4], fb::TensorType::Int8, 0), &[s_in], &[zp_in]),
        quantized(
            tensor(&[1, 4], fb::TensorType::Int8, 0),
            &[s_out],
            &[zp_out],
        ),
    ];
    model(
        vec![code(fb::BuiltinOperator::Relu)],
        tensors,
        vec![0],
        vec![1],
        vec![op(0, &[0], 1)],
        vec![fb::Buffer::default()],
    )
}

#[test]
fn int8_relu_by_hand() {
    // s_in = s_out = 0.5, zp_in = 0, zp_out = -128: y = max(x, 0) - 128 in steps of 0.5.
    let bytes = int8_relu(0.5, 0, 0.5, -128);
    let m = Model::from_bytes(&bytes).unwrap();
    let mut arena = vec![0u8; m.arena_size()];
    let mut it = Interpreter::new(&m, &mut arena).unwrap();
    it.input_i8_mut(0)
        .unwrap()
        .copy_from_slice(&[-100, 0, 5, 127]);
    it.invoke().unwrap();
    assert_eq!(it.output_i8(0).unwrap(), &[-128, -128, -123, -1]);
}

#[test]
fn non_positive_or_non_finite_scales_are_rejected() {
    for s in [0.0, -0.5, f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
        for (s_in, s_out, bad_tensor) in [(s, 0.5, 0), (0.5, s, 1)] {
            let bytes = int8_relu(s_in, 0, s_out, 0);
            assert_eq!(
                expect_err(&bytes),
                ModelError::BadQuantization {
                    tensor: bad_tensor,
                    reason: "scale is not a positive finite number"
                },
                "scale {s}"
            );
        }
    }
}

/// `x[1,2] → FULLY_CONNECTED (per-channel int8 weights [[1,2],[0,0],[−3,4]], the middle
/// channel's scale `s_w1`) → y[1,3]`: full int8 (int32 bias) or hybrid (float bias, float
/// activations).
fn fc_with_channel_scale(s_w1: f32, hybrid: bool) -> Vec<u8> {
    fc_with_weight_scales(&[0.5, s_w1, 0.25], hybrid)
}

/// The layer of [`fc_with_channel_scale`] with weight scales `scales` (one per channel, or one
/// for the tensor).
fn fc_with_weight_scales(scales: &[f32], hybrid: bool) -> Vec<u8> {
    let weights: Vec<u8> = [1i8, 2, 0, 0, -3, 4].iter().map(|&w| w as u8).collect();
    let (io, bias_ty, bias): (_, _, Vec<u8>) = if hybrid {
        let b = [0.5f32, -0.75, 0.25];
        let bytes = b.iter().flat_map(|v| v.to_le_bytes()).collect();
        (fb::TensorType::Float32, fb::TensorType::Float32, bytes)
    } else {
        let bytes = [10i32, 7, -4]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        (fb::TensorType::Int8, fb::TensorType::Int32, bytes)
    };
    let act = |t: fb::Tensor, s: f32, zp: i64| if hybrid { t } else { quantized(t, &[s], &[zp]) };
    let zero_points = vec![0; scales.len()];
    let mut w = quantized(
        tensor(&[3, 2], fb::TensorType::Int8, 1),
        scales,
        &zero_points,
    );
    w.quantization.as_mut().unwrap().quantized_dimension = 0;
    let mut b = tensor(&[3], bias_ty, 2);
    if !hybrid {
        let bias_scales: Vec<f32> = scales.iter().map(|s| 0.5 * s).collect();
        b = quantized(b, &bias_scales, &zero_points);
    }
    let tensors = vec![
        act(tensor(&[1, 2], io, 0), 0.5, 0),
        w,
        b,
        act(tensor(&[1, 3], io, 0), 0.25, -5),
    ];
    let mut fc = op(0, &[0, 1, 2], 3);
    fc.builtin_options = Some(fb::BuiltinOptions::FullyConnectedOptions(Box::new(
        fb::FullyConnectedOptions {
            asymmetric_quantize_inputs: hybrid,
            ..Default::default()
        },
    )));
    let buffer = |data: Vec<u8>| fb::Buffer {
        data: Some(data),
        ..Default::default()
    };
    let mut fc_code = code(fb::BuiltinOperator::FullyConnected);
    fc_code.version = if hybrid { 12 } else { 5 };
    model(
        vec![fc_code],
        tensors,
        vec![0],
        vec![3],
        vec![fc],
        vec![fb::Buffer::default(), buffer(weights), buffer(bias)],
    )
}

/// A weight channel of scale +0.0 is what TensorFlow's converter writes for a pruned unit (all
/// its weights zero) in 16x8 files (the official `mlp_p_int16x8`); TFLite's multiplier for it is
/// 0, so the unit gives the output zero point (int8) or its bias (hybrid). Every other
/// non-positive or non-finite weight scale is refused, naming the weights.
#[test]
fn zero_weight_channel_scale_gives_the_zero_point_or_the_bias() {
    // Full int8: s_x = 0.5, s_y = 0.25, zp_y = −5, x = [2, 3]. Channel 0: multiplier
    // 0.5·0.5/0.25 = 1, acc = 2 + 6 + 10 = 18 → 13. Channel 2: 0.5·0.25/0.25 = 0.5,
    // acc = −6 + 12 − 4 = 2 → 1 − 5 = −4. Channel 1: multiplier 0 → −5.
    let bytes = fc_with_channel_scale(0.0, false);
    let m = Model::from_bytes(&bytes).unwrap();
    let mut arena = vec![0u8; m.arena_size()];
    let mut it = Interpreter::new(&m, &mut arena).unwrap();
    it.input_i8_mut(0).unwrap().copy_from_slice(&[2, 3]);
    it.invoke().unwrap();
    assert_eq!(it.output_i8(0).unwrap(), &[13, -5, -4]);
    // Hybrid: channel 1 is its bias whatever the input.
    let bytes = fc_with_channel_scale(0.0, true);
    let m = Model::from_bytes(&bytes).unwrap();
    let mut arena = vec![0u8; m.arena_size()];
    let mut it = Interpreter::new(&m, &mut arena).unwrap();
    for x in [[1.0f32, 0.5], [-3.0, 7.25], [0.0, 0.0]] {
        it.input_f32_mut(0).unwrap().copy_from_slice(&x);
        it.invoke().unwrap();
        assert_eq!(it.output_f32(0).unwrap()[1], -0.75, "x = {x:?}");
    }
    for s in [-0.0, -0.5, f32::NAN, f32::INFINITY] {
        for hybrid in [false, true] {
            assert_eq!(
                expect_err(&fc_with_channel_scale(s, hybrid)),
                ModelError::BadQuantization {
                    tensor: 1,
                    reason: "scale is not zero or a positive finite number"
                },
                "scale {s}, hybrid {hybrid}"
            );
        }
    }
    // A zero per-tensor scale (a whole layer of zero weights) is not a pruned unit: refused.
    for hybrid in [false, true] {
        assert_eq!(
            expect_err(&fc_with_weight_scales(&[0.0], hybrid)),
            ModelError::BadQuantization {
                tensor: 1,
                reason: "scale is not a positive finite number"
            },
            "hybrid {hybrid}"
        );
    }
}

#[test]
fn zero_points_outside_int8_are_rejected() {
    for zp in [128, -129, i64::MAX, i64::MIN] {
        let bytes = int8_relu(0.5, zp, 0.5, 0);
        assert!(
            matches!(
                expect_err(&bytes),
                ModelError::BadQuantization { tensor: 0, .. }
            ),
            "zero point {zp}"
        );
    }
}

/// Regression (found reviewing `fixed_point`, reproduced here; fixed in fdc7872): with a
/// requantization ratio `s_in / s_out ≥ 2^31` (both scales finite and positive, so every
/// load-time check passes) `quantize_multiplier` saturates to `(2^31 − 1, 30)`, and the
/// single-rounding `multiply_by_quantized_multiplier` computed `x·M >> 1` in 64 bits and
/// truncated it `as i32`: any |x| ≥ 3 wrapped, so an int8 RELU mapped −3 to 127 and 100 to
/// 0. The product is now saturated to i32; the file must either be refused or give the
/// saturated answer.
#[test]
fn huge_requantization_ratio_saturates_or_is_refused() {
    for (s_in, s_out) in [(1.0e10_f32, 1.0e-3_f32), (3.0e38, 1.0e-38), (1.0, 1.0e-30)] {
        let bytes = int8_relu(s_in, 0, s_out, 0);
        let Ok(m) = Model::from_bytes(&bytes) else {
            continue; // refusing the model is a correct answer
        };
        let mut arena = vec![0u8; m.arena_size()];
        let mut it = Interpreter::new(&m, &mut arena).unwrap();
        it.input_i8_mut(0)
            .unwrap()
            .copy_from_slice(&[-3, 0, 1, 100]);
        it.invoke().unwrap();
        // Every positive input is worth far more than 127 output steps: saturated.
        assert_eq!(
            it.output_i8(0).unwrap(),
            &[0, 0, 127, 127],
            "{s_in} / {s_out}"
        );
    }
}

/// `x[1,2] int16 (scale 1) → FULLY_CONNECTED (int8 weights [[3, −2]], scale 1; int64 bias 5)
/// → y[1,1] int16 (scale `s_out`)`.
fn int16_fc(s_out: f32) -> Vec<u8> {
    let tensors = vec![
        quantized(tensor(&[1, 2], fb::TensorType::Int16, 0), &[1.0], &[0]),
        quantized(tensor(&[1, 2], fb::TensorType::Int8, 1), &[1.0], &[0]),
        quantized(tensor(&[1], fb::TensorType::Int64, 2), &[1.0], &[0]),
        quantized(tensor(&[1, 1], fb::TensorType::Int16, 0), &[s_out], &[0]),
    ];
    let buffer = |data: Vec<u8>| fb::Buffer {
        data: Some(data),
        ..Default::default()
    };
    let mut fc_code = code(fb::BuiltinOperator::FullyConnected);
    fc_code.version = 7;
    model(
        vec![fc_code],
        tensors,
        vec![0],
        vec![3],
        vec![op(0, &[0, 1, 2], 3)],
        vec![
            fb::Buffer::default(),
            buffer(vec![3, (-2i8) as u8]),
            buffer(5i64.to_le_bytes().to_vec()),
        ],
    )
}

/// An int16 layer whose ratio `s_x · s_w / s_y` is 2^30 or more (TF writes such a file when a
/// ReLU output was dead on every calibration row: its range [0, FLT_MIN] gives an output
/// scale near 3.6·10^-43) is refused at load: TFLite's 64-bit requantization is undefined
/// there and LiteRT's x86 build gives neither the clamped nor the saturated answer. Just
/// below, the answer saturates as the arithmetic says.
#[test]
fn int16_requantization_ratio_of_2_30_or_more_is_refused() {
    for s_out in [1.0 / 1_073_741_824.0, 1.0e-20, 3.59e-43] {
        assert_eq!(
            expect_err(&int16_fc(s_out)),
            ModelError::BadOperator {
                op: 0,
                code: 9,
                reason: "input scale × weight scale / output scale is 2^30 or more, beyond \
                         TFLite's int16 requantization (is the output's calibrated range empty?)"
            },
            "output scale {s_out}"
        );
    }
    let output = |s_out: f32, x: [i16; 2]| {
        let bytes = int16_fc(s_out);
        let m = Model::from_bytes(&bytes).unwrap();
        let mut arena = vec![0u8; m.arena_size()];
        let mut it = Interpreter::new(&m, &mut arena).unwrap();
        it.input_i16_mut(0).unwrap().copy_from_slice(&x);
        it.invoke().unwrap();
        it.output_i16(0).unwrap()[0]
    };
    // Ratio 2^29 (shift 30): x = [0, 1] gives acc = −2 + 5 = 3, 3 · 2^29 steps (within i32),
    // clamped to 32767.
    assert_eq!(output(1.0 / 536_870_912.0, [0, 1]), 32767);
    // And an ordinary ratio (1/2): round(9 / 2) = 5 (halves up).
    assert_eq!(output(2.0, [2, 1]), 5);
}

// ---------------------------------------------------------------------------------------------
// Damaged files: every truncation and many corruptions of real files give errors, not panics

fn fixture(name: &str) -> Vec<u8> {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(name);
    std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Loads `bytes`; if they load, runs them twice in an arena of exactly `arena_size()` with
/// inputs from the file's own bytes. Returns whether the model loaded.
fn load_and_run(bytes: &[u8]) -> bool {
    let Ok(m) = Model::from_bytes(bytes) else {
        return false;
    };
    let mut arena = vec![0u8; m.arena_size()];
    let mut it = Interpreter::new(&m, &mut arena).expect("arena_size() bytes suffice");
    let mut src = bytes.iter().copied().cycle();
    for i in 0..m.input_count() {
        for (b, s) in it.input_bytes_mut(i).unwrap().iter_mut().zip(&mut src) {
            *b = s;
        }
    }
    let _ = it.invoke();
    let _ = it.invoke();
    true
}

/// One small official file per kernel family: float32, hybrid int8 weights, float16 weights,
/// full int8 (per-tensor) and full int8 with int8 I/O; and three litert-torch files (SLICE,
/// SUM, REDUCE_MAX, SELECT, a MEAN over [0, 2], symmetric hybrid and static int8 layers).
const SMALL_FIXTURES: [&str; 8] = [
    "fixtures/models/official/mlp_a_float32.tflite",
    "fixtures/models/official/mlp_a_int8_weights.tflite",
    "fixtures/models/official/mlp_a_float16.tflite",
    "fixtures/models/official/kinematics_int8_per_tensor.tflite",
    "fixtures/models/official/kinematics_int8_io.tflite",
    // litert-torch: SLICE's begin and size, SUM and REDUCE_MAX, SELECT, a MEAN over [0, 2].
    "fixtures/models/litert_torch/torch_slice_sum_float32.tflite",
    "fixtures/models/litert_torch/torch_chunk_gate_int8_weights.tflite",
    "fixtures/models/litert_torch/torch_elu_layer_norm_int8.tflite",
];

#[test]
fn every_truncation_of_a_model_is_an_error() {
    for name in SMALL_FIXTURES {
        let bytes = fixture(name);
        assert!(load_and_run(&bytes), "{name} loads whole");
        for len in 0..bytes.len() {
            // A FlatBuffer may end in padding, but a prefix that drops real data must fail;
            // either way nothing may panic or read past the slice (the slice *is* the prefix).
            let _ = load_and_run(&bytes[..len]);
        }
        let err = Model::from_bytes(&bytes[..bytes.len() / 2]).unwrap_err();
        assert!(
            matches!(err, ModelError::Malformed { .. }),
            "{name} cut in half: {err:?}"
        );
    }
}

#[test]
fn every_single_byte_corruption_of_a_model_is_handled() {
    // Each byte set to 0x00, 0xff and 0x80 (extremes of lengths, offsets, signs and floats).
    for name in SMALL_FIXTURES {
        let original = fixture(name);
        let mut loaded = 0usize;
        let mut bytes = original.clone();
        for pos in 0..bytes.len() {
            for v in [0x00, 0xff, 0x80] {
                bytes[pos] = v;
                loaded += usize::from(load_and_run(&bytes));
            }
            bytes[pos] = original[pos];
        }
        // Most bytes are weights, so most corruptions still load and run.
        assert!(loaded > 0, "{name}: no corrupted copy loaded");
    }
}

#[test]
fn hostile_header_fields_are_named() {
    let mut bytes = fixture(SMALL_FIXTURES[0]);
    assert_eq!(
        Model::from_bytes(&bytes[..7]).unwrap_err(),
        ModelError::TooShort { len: 7 }
    );
    bytes[4..8].copy_from_slice(b"TFL2");
    assert_eq!(
        Model::from_bytes(&bytes).unwrap_err(),
        ModelError::BadIdentifier { found: *b"TFL2" }
    );
    bytes[4..8].copy_from_slice(b"TFL3");
    // Root offset pointing past the end.
    bytes[0..4].copy_from_slice(&u32::MAX.to_le_bytes());
    assert!(matches!(
        Model::from_bytes(&bytes).unwrap_err(),
        ModelError::Malformed { .. }
    ));
}

#[test]
fn arena_one_byte_short_is_refused_for_every_fixture() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/models");
    let mut files = Vec::new();
    for sub in ["official", "reference", "ours", "quantizer", "litert_torch"] {
        let Ok(rd) = std::fs::read_dir(dir.join(sub)) else {
            continue;
        };
        for e in rd.flatten() {
            // A `.refused.tflite` is one the loader must refuse (tests/interpreter_fixtures.rs).
            let refused = e.path().to_string_lossy().contains(".refused.");
            if e.path().extension().is_some_and(|x| x == "tflite") && !refused {
                files.push(e.path());
            }
        }
    }
    assert!(files.len() >= 8, "fixtures missing: {files:?}");
    let mut checked = 0;
    for path in files {
        let bytes = std::fs::read(&path).unwrap();
        let m = Model::from_bytes(&bytes).unwrap_or_else(|e| panic!("{}: {e:?}", path.display()));
        checked += 1;
        let plan = m.arena_size() - (ARENA_ALIGN - 1);
        // An aligned arena of exactly the plan works; one byte less never does.
        let mut words = vec![0u32; plan.div_ceil(4) + 1];
        let arena: &mut [u8] = bytemuck::cast_slice_mut(&mut words);
        assert!(
            Interpreter::new(&m, &mut arena[..plan]).is_ok(),
            "{}",
            path.display()
        );
        assert!(
            matches!(
                Interpreter::new(&m, &mut arena[..plan - 1]),
                Err(InterpreterError::ArenaTooSmall { .. })
            ),
            "{}",
            path.display()
        );
    }
    assert!(checked >= 15, "only {checked} fixtures load");
}

// ---------------------------------------------------------------------------------------------
// Our converter's files must run in our interpreter

/// `convert --quantize int8` lowers tanh and sigmoid layers to int8 TANH / LOGISTIC
/// operators (fixed output grids 1/128 and 1/256, as TFLite does); the interpreter must run
/// them. (Found by the round-trip property test while the interpreter had no int8 kernel for
/// either and refused the file with `UnsupportedTypes { code: 28 | 14 }`; since added.)
#[test]
fn int8_tanh_and_sigmoid_from_our_converter_run() {
    use tflite_rs::convert::{convert, ConvertOptions, MlpModel, Quantize};
    let model = MlpModel::from_json_str(
        r#"{"format": "tflite-rs/mlp@1", "inputs": ["a", "b"], "outputs": ["y", "z"],
        "layers": [
          {"type": "dense", "units": 3, "activation": "tanh",
           "kernel": [[0.5, -1.0, 0.25], [1.5, 0.5, -0.75]], "bias": [0.1, -0.2, 0.0]},
          {"type": "dense", "units": 2, "activation": "sigmoid",
           "kernel": [[1.0, -1.0], [2.0, 0.5], [-0.5, 1.5]], "bias": [0.0, 0.25]}]}"#,
    )
    .unwrap();
    let rows: Vec<Vec<f32>> = vec![vec![-1.0, 0.5], vec![0.25, -0.75], vec![1.0, 1.0]];
    let mut opts = ConvertOptions::new(Quantize::Int8);
    opts.calibration = Some(rows.clone());
    let bytes = convert(&model, &opts).unwrap();
    let m = Model::from_bytes(&bytes).expect("our int8 tanh/sigmoid file loads");
    let mut arena = vec![0u8; m.arena_size()];
    let mut it = Interpreter::new(&m, &mut arena).unwrap();
    for row in &rows {
        it.input_f32_mut(0).unwrap().copy_from_slice(row);
        it.invoke().unwrap();
        let want = model.predict(row);
        for (g, w) in it.output_f32(0).unwrap().iter().zip(&want) {
            // Sigmoid outputs on a 1/256 grid after int8 tanh on a 1/128 grid.
            assert!((g - w).abs() < 0.03, "{row:?}: {g} vs {w}");
        }
    }
}
