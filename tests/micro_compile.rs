//! `tflite_rs::micro::compile`: the compiled plan of a model, as the `compiled` firmware
//! embeds it (its answers are checked against the host in tests/firmware_qemu.rs).

use std::path::PathBuf;

use tflite_rs::micro::compile::{emit_rust, CompileError};
use tflite_rs::micro::Model;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn compile(
    path: &str,
) -> (
    Result<tflite_rs::micro::compile::Summary, CompileError>,
    String,
) {
    let bytes = std::fs::read(root().join(path)).unwrap();
    let model = Model::from_bytes(&bytes).unwrap();
    let mut arena = vec![0u8; model.arena_size()];
    let mut source = String::new();
    let summary = emit_rust(&model, &mut arena, &mut source);
    (summary, source)
}

/// Our converter's four modes of the paper's network compile, with one kernel call per
/// operator that computes and exactly the constant data the operators read.
#[test]
fn the_paper_network_compiles_in_every_mode() {
    // (mode, kernel called, calls, constant bytes)
    let weights = 600 + 5000 + 250 + 20;
    let outputs = 100 + 50 + 5 + 4;
    let cases = [
        // int8 weights as 16-bit lanes with one f32 scale and bias per row, in groups of 4
        // rows (4 zero words, 2 words per row and 4 inputs, 8 constants).
        (
            "int8_weights",
            "fully_connected_hybrid_stream_ranged",
            4,
            [(6, 100), (100, 50), (50, 5), (5, 4)]
                .iter()
                .map(|&(i, o): &(usize, usize)| 4 * o.div_ceil(4) * (12 + 8 * i.div_ceil(4)))
                .sum(),
        ),
        // Float layers with constant weights and bias: one static `FloatLayer` each.
        (
            "float32",
            "fully_connected_f32_layer",
            4,
            4 * weights + 4 * outputs,
        ),
        // float16 weights and biases, read as float16 (the DEQUANTIZEs are folded).
        (
            "float16",
            "fully_connected_f32_layer",
            4,
            2 * weights + 2 * outputs,
        ),
    ];
    for (mode, kernel, calls, constants) in cases {
        let (summary, source) = compile(&format!("fixtures/models/ours/kinematics_{mode}.tflite"));
        let summary = summary.unwrap_or_else(|e| panic!("{mode}: {e}"));
        assert_eq!(
            source.matches(&format!("kernels::{kernel}(")).count(),
            calls,
            "{mode}"
        );
        assert_eq!(summary.kernel_calls, calls, "{mode}");
        assert_eq!(summary.constant_bytes, constants, "{mode}");
        assert!(source.contains("pub fn run(b: &mut Buffers, features: &[f32; 6]) -> [f32; 4]"));
        if kernel == "fully_connected_f32_layer" {
            assert_eq!(
                source.matches(": kernels::FloatLayer<'static> = ").count(),
                calls,
                "{mode}"
            );
            assert_eq!(source.matches("kernels::fully_connected_f32(").count(), 0);
        }
    }
    // Full int8: quantize in, four int8 FCs with per-channel multipliers, dequantize out.
    // Full int8: quantize in, four int8 FCs on the stream layout (16-bit weights, folded
    // per-channel requantization), dequantize out; every activation in 16-bit lanes.
    let (summary, source) = compile("fixtures/models/ours/kinematics_int8.tflite");
    let summary = summary.unwrap();
    assert_eq!(
        source
            .matches("kernels::fully_connected_i8_stream(")
            .count(),
        4,
        "{source}"
    );
    assert_eq!(source.matches("kernels::fully_connected_i8(").count(), 0);
    // Per group of 4 rows: 16 constants and 2 words per row per chunk of 4 inputs.
    let words: usize = [(6, 100), (100, 50), (50, 5), (5, 4)]
        .iter()
        .map(|&(i, o): &(usize, usize)| o.div_ceil(4) * (16 + 8 * i.div_ceil(4)))
        .sum();
    assert_eq!(summary.constant_bytes, 4 * words);
    assert_eq!(source.matches(": A4<[i16; ").count(), 5, "{source}");
    assert!(source.contains("*q = i16::from(quant::quantize_i8("));
    assert!(source.contains("quant::dequantize_i8(q as i8, "));
    // Per-tensor requantization and clamps narrower than int8 (RELU with a zero point above
    // -128) are folded too, as the library's tests check kernel by kernel.
}

/// Every fixture model either compiles or is refused with an error naming the operator;
/// nothing panics. The official converter's kinematics files compile too.
#[test]
fn fixture_models_compile_or_are_refused_by_operator() {
    let mut compiled = 0;
    for dir in [
        "fixtures/models/ours",
        "fixtures/models/official",
        "fixtures/models/quantizer",
    ] {
        for entry in std::fs::read_dir(root().join(dir)).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().and_then(|e| e.to_str()) != Some("tflite") {
                continue;
            }
            let bytes = std::fs::read(&path).unwrap();
            let Ok(model) = Model::from_bytes(&bytes) else {
                continue;
            };
            let mut arena = vec![0u8; model.arena_size()];
            let mut source = String::new();
            match emit_rust(&model, &mut arena, &mut source) {
                Ok(_) => compiled += 1,
                Err(e @ CompileError::Unsupported { .. }) => {
                    assert!(
                        e.to_string().starts_with("operator "),
                        "{}: {e}",
                        path.display()
                    )
                }
                Err(CompileError::Io(why)) => println!("{}: {why}", path.display()),
                Err(e) => panic!("{}: {e}", path.display()),
            }
            let name = path.file_name().unwrap().to_string_lossy();
            if name.contains("int16x8") {
                // int16 activations run on the generic interpreter only.
                assert!(!source.contains("pub fn run("), "{name} compiled");
            } else if name.starts_with("kinematics_") && !name.contains("_io") {
                assert!(source.contains("pub fn run("), "{name} did not compile");
            }
        }
    }
    assert!(compiled >= 8, "{compiled}");
}
