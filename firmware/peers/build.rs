//! Prepares one peer image: the QEMU memory map, the firmware's bench targets, and per peer
//! what the image needs from its model file.
//!
//! - `naive`: reads the float32 model (`PEERS_FLOAT_MODEL`, default our converter's
//!   `kinematics_float32.tflite`) with `tflite_rs::micro::Model` (weights, biases, shapes) and
//!   `tflite_rs::convert::inspect` (fused activations), checks that it is a chain of float
//!   FULLY_CONNECTED layers, and writes the weights as Rust arrays plus the chain of calls.
//! - `microflow-*`: microflow's proc macro reads the file itself; here the file is checked to
//!   exist (with a hint how to make it), its parameter bytes are counted, and its length and
//!   hash go into the generated code, so a changed file recompiles the image.

use std::env;
use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};

use tflite_rs::convert::inspect;
use tflite_rs::micro::{ElementType, Model};

/// Each microflow feature and the model file its `#[model(..)]` attribute names (relative to
/// this crate, as the proc macro reads it from the package directory).
const MICROFLOW_MODELS: [(&str, &str); 4] = [
    (
        "MICROFLOW_OURS_INT8",
        "../../fixtures/models/ours/kinematics_int8.tflite",
    ),
    (
        "MICROFLOW_OFFICIAL_INT8",
        "../../fixtures/models/official/kinematics_int8.tflite",
    ),
    (
        "MICROFLOW_OFFICIAL_INT8_IO",
        "../../fixtures/models/official/kinematics_int8_io.tflite",
    ),
    (
        "MICROFLOW_OURS_INT8_IO_PER_TENSOR",
        "models/kinematics_int8_io_per_tensor.tflite",
    ),
];

/// Every peer feature, as cargo passes it to build scripts (`CARGO_FEATURE_<name>`).
const PEER_FEATURES: [&str; 7] = [
    "NAIVE",
    "MICROFLOW_OURS_INT8",
    "MICROFLOW_OFFICIAL_INT8",
    "MICROFLOW_OFFICIAL_INT8_IO",
    "MICROFLOW_OURS_INT8_IO_PER_TENSOR",
    "TFLITE_RS_COMPILED",
    "TFLITE_RS_GENERIC",
];

const DEFAULT_FLOAT_MODEL: &str = "../../fixtures/models/ours/kinematics_float32.tflite";

fn main() {
    if let Err(message) = run() {
        eprintln!("error: peers build: {message}");
        std::process::exit(1);
    }
}

fn run() -> Result<(), String> {
    let manifest = PathBuf::from(env::var("CARGO_MANIFEST_DIR").map_err(|e| e.to_string())?);
    let out = PathBuf::from(env::var("OUT_DIR").map_err(|e| e.to_string())?);

    // The firmware's QEMU memory map, so both images are laid out alike.
    let memory_x = manifest.join("../memory/qemu.x");
    println!("cargo:rerun-if-changed={}", memory_x.display());
    let map = fs::read_to_string(&memory_x).map_err(|e| format!("{}: {e}", memory_x.display()))?;
    write_if_changed(&out.join("memory.x"), &map)?;
    println!("cargo:rustc-link-search={}", out.display());

    let mut code = String::new();
    code.push_str("/// The inputs `bench` cycles through: `tflite_rs::protocol::BENCH_TARGETS`.\n");
    let _ = writeln!(
        code,
        "pub const BENCH_TARGETS: [[f32; 6]; {}] = {:?};",
        tflite_rs::protocol::BENCH_TARGETS.len(),
        tflite_rs::protocol::BENCH_TARGETS
    );

    // At most one peer; none is the bare harness (cfg `peer_harness` for src/peer.rs).
    let chosen: Vec<&str> = PEER_FEATURES
        .iter()
        .copied()
        .filter(|f| env::var_os(format!("CARGO_FEATURE_{f}")).is_some())
        .collect();
    println!("cargo::rustc-check-cfg=cfg(peer_harness)");
    match chosen.as_slice() {
        [] => println!("cargo::rustc-cfg=peer_harness"),
        [_] => {}
        more => {
            return Err(format!(
                "choose at most one peer feature, not {}",
                more.iter()
                    .map(|f| f.to_lowercase().replace('_', "-"))
                    .collect::<Vec<_>>()
                    .join(" and ")
            ))
        }
    }
    let tflite_rs = ["TFLITE_RS_COMPILED", "TFLITE_RS_GENERIC"]
        .into_iter()
        .find(|f| chosen.contains(f));
    if let Some(feature) = tflite_rs {
        code.push_str(&tflite_rs_code(feature == "TFLITE_RS_COMPILED", &out)?);
        return write_if_changed(&out.join("peer.rs"), &code);
    }

    let naive = env::var_os("CARGO_FEATURE_NAIVE").is_some();
    let microflow: Vec<_> = MICROFLOW_MODELS
        .iter()
        .filter(|(feature, _)| env::var_os(format!("CARGO_FEATURE_{feature}")).is_some())
        .collect();
    match (naive, microflow.as_slice()) {
        (false, []) => {
            code.push_str(
                "/// The bare harness has no model.\npub const PARAMETER_BYTES: usize = 0;\n",
            );
            code.push_str("/// The image's peer.\npub const PEER: &str = \"harness\";\n");
        }
        (true, []) => {
            println!("cargo:rerun-if-env-changed=PEERS_FLOAT_MODEL");
            let path = match env::var_os("PEERS_FLOAT_MODEL") {
                Some(p) if !p.is_empty() => PathBuf::from(p),
                _ => manifest.join(DEFAULT_FLOAT_MODEL),
            };
            code.push_str(&naive_code(&path)?);
            code.push_str("/// The image's peer.\npub const PEER: &str = \"naive-f32\";\n");
        }
        (false, [(feature, file)]) => {
            let path = manifest.join(file);
            println!("cargo:rerun-if-changed={}", path.display());
            let bytes = fs::read(&path).map_err(|e| {
                format!(
                    "{}: {e} (feature {}; firmware/peers/measure makes \
                     models/kinematics_int8_io_per_tensor.tflite with `tflite-rs convert \
                     fixtures/models/kinematics_authors.json --quantize int8 --per-tensor --io int8`)",
                    path.display(),
                    feature.to_lowercase().replace('_', "-")
                )
            })?;
            let model =
                Model::from_bytes(&bytes).map_err(|e| format!("{}: {e}", path.display()))?;
            let _ = writeln!(
                code,
                "/// Bytes of constant tensors (weights, biases) in the model file.\n\
                 pub const PARAMETER_BYTES: usize = {};\n\
                 /// The image's peer.\npub const PEER: &str = \"microflow\";\n\
                 /// Length and FNV-1a hash of the model file microflow compiled (a changed file \
                 recompiles).\npub const MODEL_FINGERPRINT: (usize, u64) = ({}, {:#x});",
                constant_bytes(&model),
                bytes.len(),
                fnv1a(&bytes)
            );
        }
        _ => return Err("choose at most one peer feature".into()),
    }
    write_if_changed(&out.join("peer.rs"), &code)
}

/// tflite-rs on `PEERS_TFLITE_RS_MODEL`: the compiled plan (`compiled.rs`, as the firmware's
/// build.rs writes it) or the file itself for the generic interpreter (`model.tflite`, with
/// the view's capacity and the arena size). `PARAMETER_BYTES` is the model part of the image:
/// the plan's constant data, or the whole embedded file.
fn tflite_rs_code(compiled: bool, out: &Path) -> Result<String, String> {
    println!("cargo:rerun-if-env-changed=PEERS_TFLITE_RS_MODEL");
    let path = match env::var_os("PEERS_TFLITE_RS_MODEL") {
        Some(p) if !p.is_empty() => PathBuf::from(p),
        _ => {
            return Err(
                "the tflite-rs peers need PEERS_TFLITE_RS_MODEL=<file.tflite> (firmware/peers/measure sets it)"
                    .into(),
            )
        }
    };
    println!("cargo:rerun-if-changed={}", path.display());
    let bytes = fs::read(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    let model = Model::from_bytes(&bytes).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut code = String::new();
    if compiled {
        let mut arena = vec![0u8; model.arena_size()];
        let mut source = String::new();
        let summary = tflite_rs::micro::compile::emit_rust(&model, &mut arena, &mut source)
            .map_err(|e| format!("{}: {e}", path.display()))?;
        write_if_changed(&out.join("compiled.rs"), &source)?;
        let _ = writeln!(
            code,
            "/// Bytes of constant data in the compiled plan.
             pub const PARAMETER_BYTES: usize = {};
             /// The image's peer.
pub const PEER: &str = \"tflite-rs-compiled\";",
            summary.constant_bytes
        );
    } else {
        fs::write(out.join("model.tflite"), &bytes).map_err(|e| e.to_string())?;
        let _ = writeln!(
            code,
            "/// Bytes of the embedded model file.
             pub const PARAMETER_BYTES: usize = {};
             /// The image's peer.
pub const PEER: &str = \"tflite-rs-generic\";
             /// The model view's capacity and the arena, sized to the file.
             pub const MODEL_TENSORS: usize = {};
pub const MODEL_OPERATORS: usize = {};
             pub const ARENA_SIZE: usize = {};",
            bytes.len(),
            model.tensor_count(),
            model.operator_count(),
            model.arena_size()
        );
    }
    Ok(code)
}

/// Bytes of all constant tensors.
fn constant_bytes(model: &Model<'_>) -> usize {
    (0..model.tensor_count())
        .filter_map(|i| model.tensor(i))
        .filter_map(|t| t.constant_data())
        .map(<[u8]>::len)
        .sum()
}

fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// One float dense layer of the chain.
struct Layer {
    inputs: usize,
    units: usize,
    /// TFLite layout: `[units][inputs]`.
    weights: Vec<f32>,
    bias: Vec<f32>,
    activation: &'static str,
}

/// The weights and the forward pass of a chain of float FULLY_CONNECTED layers, as Rust code.
fn naive_code(path: &Path) -> Result<String, String> {
    println!("cargo:rerun-if-changed={}", path.display());
    let bytes = fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let at = |what: String| format!("{}: {what}", path.display());
    let model = Model::from_bytes(&bytes).map_err(|e| at(e.to_string()))?;
    let report = inspect::inspect(&bytes).map_err(|e| at(e.to_string()))?;
    if model.input_count() != 1 || model.output_count() != 1 {
        return Err(at("the naive loop needs one input and one output".into()));
    }
    let mut current = model
        .input(0)
        .ok_or_else(|| at("no input 0".into()))?
        .index();
    let mut layers = Vec::new();
    for (k, op) in report.operators.iter().enumerate() {
        let here = |what: &str| at(format!("operator {k} ({}): {what}", op.op));
        if op.op != "FULLY_CONNECTED" {
            return Err(here("the naive loop runs only FULLY_CONNECTED chains"));
        }
        let tensor = |slot: usize| -> Result<Option<_>, String> {
            match op.inputs.get(slot) {
                Some(&i) if i >= 0 => model
                    .tensor(i as usize)
                    .map(Some)
                    .ok_or_else(|| here(&format!("input {slot} names no tensor"))),
                _ => Ok(None),
            }
        };
        let x = tensor(0)?.ok_or_else(|| here("no input tensor"))?;
        if x.index() != current {
            return Err(here("its input is not the previous layer's output"));
        }
        let w = tensor(1)?.ok_or_else(|| here("no weights"))?;
        let (units, inputs) = match w.shape() {
            [u, i] => (*u as usize, *i as usize),
            other => return Err(here(&format!("weights of shape {other:?}, expected 2-D"))),
        };
        let weights = f32_data(&w).ok_or_else(|| here("weights are not constant FLOAT32"))?;
        let bias = match tensor(2)? {
            Some(b) => f32_data(&b).ok_or_else(|| here("bias is not constant FLOAT32"))?,
            None => vec![0.0; units],
        };
        if bias.len() != units || weights.len() != units * inputs {
            return Err(here("weights and bias sizes disagree"));
        }
        if weights.iter().chain(&bias).any(|v| !v.is_finite()) {
            return Err(here("a weight or bias is not finite"));
        }
        let activation = op
            .options
            .iter()
            .find(|(name, _)| name == "fused_activation")
            .map(|(_, v)| v.as_str())
            .unwrap_or("NONE");
        let activation = match activation {
            "NONE" => "Act::None",
            "RELU" => "Act::Relu",
            "RELU6" => "Act::Relu6",
            "RELU_N1_TO_1" => "Act::ReluN1To1",
            other => return Err(here(&format!("fused activation {other} not supported"))),
        };
        layers.push(Layer {
            inputs,
            units,
            weights,
            bias,
            activation,
        });
        current = op
            .outputs
            .first()
            .map(|&o| o as usize)
            .ok_or_else(|| here("no output"))?;
    }
    let output = model
        .output(0)
        .ok_or_else(|| at("no output 0".into()))?
        .index();
    if layers.is_empty() || current != output {
        return Err(at("the chain does not end at the graph output".into()));
    }
    let (n_in, n_out) = (layers[0].inputs, layers[layers.len() - 1].units);
    if (n_in, n_out) != (6, 4) {
        return Err(at(format!(
            "the harness feeds 6 inputs and reads 4 outputs, the chain is {n_in} → {n_out}"
        )));
    }

    let mut code = String::new();
    let mut params = 0;
    for (k, l) in layers.iter().enumerate() {
        params += 4 * (l.weights.len() + l.bias.len());
        let _ = write!(code, "static W{k}: [[f32; {}]; {}] = [", l.inputs, l.units);
        for row in l.weights.chunks(l.inputs) {
            code.push('[');
            for v in row {
                let _ = write!(code, "{v:?},");
            }
            code.push_str("],");
        }
        let _ = writeln!(code, "];");
        let _ = write!(code, "static B{k}: [f32; {}] = [", l.units);
        for v in &l.bias {
            let _ = write!(code, "{v:?},");
        }
        let _ = writeln!(code, "];");
    }
    let _ = writeln!(
        code,
        "/// Bytes of weights and biases (f32).\npub const PARAMETER_BYTES: usize = {params};"
    );
    code.push_str(
        "/// The network: one `dense` call per layer of the file.\n\
         pub fn forward(x: &[f32; 6]) -> [f32; 4] {\n",
    );
    for (k, l) in layers.iter().enumerate() {
        let src = if k == 0 { "x" } else { "&a" };
        let _ = writeln!(
            code,
            "    let a = dense(&W{k}, &B{k}, {src}, {});",
            l.activation
        );
    }
    code.push_str("    a\n}\n");
    Ok(code)
}

/// The values of a constant FLOAT32 tensor.
fn f32_data(t: &tflite_rs::micro::TensorInfo<'_>) -> Option<Vec<f32>> {
    if t.element_type() != ElementType::F32 {
        return None;
    }
    let data = t.constant_data()?;
    Some(
        data.chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect(),
    )
}

fn write_if_changed(path: &Path, text: &str) -> Result<(), String> {
    if fs::read_to_string(path).ok().as_deref() == Some(text) {
        return Ok(());
    }
    fs::write(path, text).map_err(|e| format!("{}: {e}", path.display()))
}
