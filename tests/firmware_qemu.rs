//! The QEMU firmware (`qemu-system-arm -M mps2-an386`, Cortex-M4F) over its UART.
//!
//! Builds firmware/ for the `qemu` board with the default model, boots it, and sends the
//! golden kinematics rows (fixtures/kinematics/golden.csv, computed with numpy), targets
//! between grid points and bad lines. Every answer must equal, byte for byte, what the same
//! protocol and interpreter give on the host for the same model; target answers must also be
//! as close to the analytic IK as the float network itself is (fixtures/models/
//! kinematics_authors.json, evaluated by the converter's float reference) plus a quantization
//! allowance; bad lines get `error: …` and the firmware keeps serving.

mod firmware_support;

use std::fmt::Write as _;
use std::path::Path;

use firmware_support::{
    build_firmware, build_firmware_with, build_refused, default_model, field, root, Qemu,
};
use tflite_rs::convert::MlpModel;
use tflite_rs::kinematics::{Frame, Position, Robot, PAPER_DRUM_RADIUS};
use tflite_rs::micro::{Interpreter, Model};
use tflite_rs::protocol::{serve_bytes, MemoryReport, MicroSolver, Platform, Service, Solver};

/// How far the quantized model may be from the float network, in standard deviations of each
/// rotation over the authors' grid (the output scaler's scale). The official runtime (LiteRT,
/// reference kernels) running the same int8-weights file differs from the float network by up
/// to 0.038 σ on these rows (per-channel int8 weights, inputs quantized per row); 0.05 σ
/// (about 10 rad of a ±400 rad range) still catches a broken kernel, which is off by far more.
const QUANTIZATION_ALLOWANCE_SIGMA: f64 = 0.05;
/// The same for full int8 (activations quantized too, per-tensor scales from calibration):
/// up to 0.50 σ beyond the float network on these rows (at grid corners), which the host
/// interpreter gives too (the answers are compared byte for byte first); 0.6 σ still catches
/// a broken kernel.
const FULL_INT8_ALLOWANCE_SIGMA: f64 = 0.6;
/// The same for int8 weights with one scale per layer (`--per-tensor`): coarser weights, up to
/// 0.053 σ beyond the float network on these rows (the host interpreter's answers, which the
/// device's equal byte for byte); 0.08 σ still catches a broken kernel.
const PER_TENSOR_ALLOWANCE_SIGMA: f64 = 0.08;

/// Issue #7's stack target for the paper's network: the peak since reset (start-up and
/// serving), every build. Measured 496–504 B generic, 376–392 B compiled (README,
/// firmware/measure).
const STACK_PEAK_TARGET: u64 = 512;
/// Issue #7's instruction targets per inference, met by the compiled builds (`bench 200`
/// under `-icount shift=0` counts instructions, the same on every run of the same image).
const INT8_WEIGHTS_INSTRUCTIONS_TARGET: u64 = 9_000;
const FULL_INT8_INSTRUCTIONS_TARGET: u64 = 7_500;

/// The host: no instruction counter, no stack painting, no memory figures.
struct Host;

impl Platform for Host {
    fn name(&self) -> &'static str {
        "host"
    }
    fn count_start(&mut self) -> Option<u32> {
        None
    }
    fn count_since(&mut self, _: u32) -> u64 {
        0
    }
    fn stack_mark(&mut self) -> Option<u32> {
        None
    }
    fn stack_since(&mut self, _: u32) -> u32 {
        0
    }
    fn memory(&mut self) -> MemoryReport {
        MemoryReport {
            flash: 0,
            ram_static: 0,
            stack_peak: 0,
            stack_start_up: 0,
            stack_serving: 0,
        }
    }
}

fn host_answer<S: Solver>(service: &mut Service<S>, line: &str) -> String {
    let mut out = String::new();
    serve_bytes(service, format!("{line}\n").as_bytes(), &mut Host, &mut out).unwrap();
    out.trim_end_matches('\n').to_string()
}

/// One target: the request text and the analytic rotations.
struct Case {
    text: String,
    features: [f32; 6],
    theta: [f64; 4],
}

/// Point-robot rows of the golden file, as written there (so the firmware parses the very
/// text numpy printed).
fn golden_cases() -> Vec<Case> {
    let path = root().join("fixtures/kinematics/golden.csv");
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("{}: {e} (the foundation fixtures)", path.display()));
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .unwrap_or_else(|| panic!("golden.csv has no column {name}"))
    };
    let inputs = ["x", "y", "z", "b", "d", "h"].map(col);
    let thetas = ["theta0", "theta1", "theta2", "theta3"].map(col);
    let (r, bb, bd, bh) = (col("r"), col("bb"), col("bd"), col("bh"));
    let mut cases = Vec::new();
    for line in lines {
        let f: Vec<&str> = line.split(',').collect();
        let num = |i: usize| f[i].parse::<f64>().unwrap();
        // The protocol serves the point robot with the paper's drum.
        if num(r) != PAPER_DRUM_RADIUS || num(bb) != 0.0 || num(bd) != 0.0 || num(bh) != 0.0 {
            continue;
        }
        cases.push(Case {
            text: inputs.map(|i| f[i]).join(","),
            features: inputs.map(|i| f[i].parse::<f32>().unwrap()),
            theta: thetas.map(num),
        });
    }
    assert!(
        cases.len() >= 100,
        "only {} golden point-robot rows",
        cases.len()
    );
    cases
}

/// Targets between grid points in frames between grid sizes, with the analytic IK as truth.
fn off_grid_cases(n: usize) -> Vec<Case> {
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    let mut uniform = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..n)
        .map(|_| {
            let (b, d, h) = (
                1.0 + 5.5 * uniform(),
                1.0 + 5.5 * uniform(),
                1.0 + 5.5 * uniform(),
            );
            // Inside the span the authors' grid covers (x < B, …), as f32 text.
            let f = [
                (b - 1e-3) * uniform(),
                (d - 1e-3) * uniform(),
                (h - 1e-3) * uniform(),
                b,
                d,
                h,
            ]
            .map(|v| v as f32);
            let v = f.map(f64::from);
            let robot =
                Robot::point(Frame::new(v[3], v[4], v[5]).unwrap(), PAPER_DRUM_RADIUS).unwrap();
            let theta = robot
                .inverse(Position {
                    x: v[0],
                    y: v[1],
                    z: v[2],
                })
                .unwrap()
                .0;
            let mut text = String::new();
            for (i, x) in f.iter().enumerate() {
                let _ = write!(text, "{}{x}", if i > 0 { "," } else { "" });
            }
            Case {
                text,
                features: f,
                theta,
            }
        })
        .collect()
}

fn parse_answer(line: &str) -> [f64; 4] {
    let v: Vec<f64> = line
        .split(',')
        .map(|t| {
            t.parse::<f32>()
                .unwrap_or_else(|e| panic!("{line:?}: {e}"))
                .into()
        })
        .collect();
    assert_eq!(v.len(), 4, "{line}");
    [v[0], v[1], v[2], v[3]]
}

#[test]
fn qemu_firmware_serves_the_kinematics_model_like_the_host() {
    let model_path = default_model();
    check(&model_path, false, QUANTIZATION_ALLOWANCE_SIGMA, None);
}

/// A per-tensor int8-weights file (one weight scale per layer, as TensorFlow's dynamic-range
/// quantization made them before per-channel scales, and makes them with those disabled) on
/// the generic firmware: its hybrid layers take the arena path in windows of rows, so it is
/// served like the host, as accurately, and within #7's stack target (720 B for the
/// official converter's such file before that path took it, 496 B now).
#[test]
fn qemu_firmware_serves_a_per_tensor_int8_weights_model_like_the_host() {
    let dir = tempfile::tempdir().unwrap();
    let model_path = dir.path().join("kinematics_int8_weights_per_tensor.tflite");
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_tflite-rs"))
        .arg("convert")
        .arg(root().join("fixtures/models/kinematics_authors.json"))
        .arg("-o")
        .arg(&model_path)
        .args(["--quantize", "int8-weights", "--per-tensor"])
        .status()
        .expect("tflite-rs convert");
    assert!(status.success(), "convert --per-tensor");
    check(&model_path, false, PER_TENSOR_ALLOWANCE_SIGMA, None);
}

/// Another converter's file: AI Edge Quantizer's weight-only int8 recipe on our float32 file
/// of the authors' network (fixtures/make_quantizer.py), its weights behind per-channel
/// DEQUANTIZE operators that the generic firmware runs into its arena (the compiled one into
/// its static buffers); served like the host, as accurately as our own int8-weights file.
#[test]
fn qemu_firmware_serves_the_quantizers_weight_only_file_like_the_host() {
    let path =
        root().join("fixtures/models/quantizer/ours_kinematics_weight_only_wi8_afp32.tflite");
    check(&path, false, QUANTIZATION_ALLOWANCE_SIGMA, None);
    check(&path, true, QUANTIZATION_ALLOWANCE_SIGMA, None);
}

/// Each `(name, features)` of another converter's files (`fixtures/models/<dir>/<name>.tflite`)
/// on the firmware built with `features`: 40 target lines (on and off the grid) and one below
/// the floor (a refusal) answered like the host, and the stack peak within its target.
fn serve_converter_files(dir: &str, files: &[(&str, &[&str])]) {
    let mut cases = target_lines(20, 20);
    cases.push("1.5,0.2,-0.4,2,2,2".into());
    for &(name, features) in files {
        let path = root().join(format!("fixtures/models/{dir}/{name}.tflite"));
        let what = format!("{name} {features:?}");
        let mut qemu = serve_like_the_host(&path, features, &cases, &what);
        let info = qemu.ask("info", "\n");
        let peak: u64 = field(&info, "stack_peak").unwrap().parse().unwrap();
        assert!(peak <= STACK_PEAK_TARGET, "{what}: {info}");
    }
}

/// Another converter's files: onnx2tf's (ONNX → TFLite; fixtures/make_onnx2tf.py) Gemm MLP of
/// the paper's shape in int8-weights and int8-I/O modes on the generic firmware, the int8-I/O
/// one on the compiled firmware too (its stream layout built from onnx2tf's int8 weights), and
/// onnx2tf's int8 LayerNormalization on the `elementwise` firmware: every answer, refusal and
/// `bench` line the host interpreter's, within the stack target.
#[test]
fn qemu_firmware_serves_onnx2tf_files_like_the_host() {
    serve_converter_files(
        "onnx2tf",
        &[
            ("onnx_gemm_relu_int8_weights", &[]),
            ("onnx_gemm_relu_int8_io", &[]),
            ("onnx_gemm_relu_int8_io", &["compiled"]),
            ("onnx_layer_norm_int8_io", &["elementwise"]),
        ],
    );
}

/// A fourth converter's files: litert-torch's (PyTorch → TFLite; fixtures/make_litert_torch.py)
/// `nn.Linear` + ReLU network of the paper's shape in int8-weights mode (symmetric hybrid
/// inputs, which no other converter here writes) on the generic and compiled firmware, in
/// static int8 (int8 I/O) compiled, and its ELU + `nn.LayerNorm` network in static int8 (SELECT,
/// a MEAN over axes [0, 2]) on the `elementwise` firmware: every answer, refusal and `bench`
/// line the host interpreter's, within the stack target.
#[test]
fn qemu_firmware_serves_litert_torch_files_like_the_host() {
    serve_converter_files(
        "litert_torch",
        &[
            ("torch_linear_relu_int8_weights", &[]),
            ("torch_linear_relu_int8_weights", &["compiled"]),
            ("torch_linear_relu_int8", &["compiled"]),
            ("torch_elu_layer_norm_int8", &["elementwise"]),
        ],
    );
}

/// The official mlp_p_int8 (pruned units: TF gives them weight scales near 4·10^-9, so their
/// requantization multipliers have shifts near −25) on the generic board and, compiled, where
/// such a layer cannot take the stream layout and falls back to the plain int8 kernel.
#[test]
fn qemu_firmware_serves_pruned_units_like_the_host() {
    let cases = target_lines(20, 20);
    let path = root().join("fixtures/models/official/mlp_p_int8.tflite");
    for features in [&[][..], &["compiled"][..]] {
        let what = format!("mlp_p_int8 {features:?}");
        let mut qemu = serve_like_the_host(&path, features, &cases, &what);
        let info = qemu.ask("info", "\n");
        let peak: u64 = field(&info, "stack_peak").unwrap().parse().unwrap();
        assert!(peak <= STACK_PEAK_TARGET, "{what}: {info}");
    }
}

/// The `compiled` firmware (the model compiled at build time, no interpreter on the board)
/// answers exactly as the interpreter on the host does, too.
#[test]
fn qemu_compiled_firmware_serves_the_kinematics_model_like_the_host() {
    let model_path = default_model();
    check(
        &model_path,
        true,
        QUANTIZATION_ALLOWANCE_SIGMA,
        Some(INT8_WEIGHTS_INSTRUCTIONS_TARGET),
    );
}

/// The full int8 network compiled: its four FCs run on the stream layout (16-bit weights,
/// folded requantization, the Cortex-M4 assembly), and every answer is the host
/// interpreter's, byte for byte.
#[test]
fn qemu_compiled_full_int8_firmware_serves_like_the_host() {
    check(
        &root().join("fixtures/models/ours/kinematics_int8.tflite"),
        true,
        FULL_INT8_ALLOWANCE_SIGMA,
        Some(FULL_INT8_INSTRUCTIONS_TARGET),
    );
}

/// `allowance`: how far (in output σ) a device answer may be from the analytic IK beyond the
/// float network's own error: the quantization's cost. `instructions`: the most instructions
/// per inference `bench` may report (issue #7's target for this build), where there is one.
fn check(model_path: &Path, compiled: bool, allowance: f64, instructions: Option<u64>) {
    let elf = if compiled {
        build_firmware_with("qemu", &["compiled"], model_path)
    } else {
        build_firmware("qemu", model_path)
    };
    let bytes = std::fs::read(model_path).unwrap();
    let model = Model::from_bytes(&bytes).unwrap();
    let mut arena = vec![0u8; model.arena_size()];
    let interpreter = Interpreter::new(&model, &mut arena).unwrap();
    let name: &'static str = Box::leak(
        model_path
            .file_name()
            .unwrap()
            .to_string_lossy()
            .into_owned()
            .into_boxed_str(),
    );
    let mut host = Service::new(MicroSolver::new(interpreter, name).unwrap());
    let network = MlpModel::from_file(&root().join("fixtures/models/kinematics_authors.json"))
        .expect("the authors' network as model.json");
    let sigma: Vec<f64> = network
        .output_scaler
        .as_ref()
        .expect("output scaler")
        .scale
        .clone();

    let mut qemu = Qemu::boot(&elf);
    println!("{}", qemu.banner);
    assert!(
        qemu.banner.contains("instructions_per_tick=40.000"),
        "calibration under -icount shift=0 must be 40 instructions per tick: {}",
        qemu.banner
    );

    let mut cases = golden_cases();
    cases.extend(off_grid_cases(60));
    let terminators = [";", "\n", ";\n", "\r\n"];
    let (mut sq_device, mut sq_float) = ([0f64; 4], [0f64; 4]);
    let mut worst_excess = f64::NEG_INFINITY;
    for (i, case) in cases.iter().enumerate() {
        let terminator = terminators[i % terminators.len()];
        let got = qemu.ask(&case.text, terminator);
        let expected = host_answer(&mut host, &case.text);
        assert_eq!(got, expected, "request {:?}", case.text);
        let device = parse_answer(&got);
        let float = network.predict(&case.features);
        for k in 0..4 {
            let err_device = (device[k] - case.theta[k]).abs();
            let err_float = (f64::from(float[k]) - case.theta[k]).abs();
            let bound = err_float + allowance * sigma[k];
            assert!(
                err_device <= bound,
                "{:?}: theta{k} = {} on the device, {} analytic: error {err_device} exceeds the \
                 float network's {err_float} + allowance = {bound}",
                case.text,
                device[k],
                case.theta[k]
            );
            worst_excess = worst_excess.max((err_device - err_float) / sigma[k]);
            sq_device[k] += err_device * err_device;
            sq_float[k] += err_float * err_float;
        }
    }
    println!(
        "worst device error beyond the float network's: {worst_excess:.4} σ (allowed {allowance})"
    );
    let n = cases.len() as f64;
    for k in 0..4 {
        let (rms_device, rms_float) = ((sq_device[k] / n).sqrt(), (sq_float[k] / n).sqrt());
        println!("theta{k}: RMS error vs analytic IK {rms_device:.3} rad on the device, {rms_float:.3} rad for the float network ({} cases)", cases.len());
        assert!(
            rms_device <= rms_float + allowance / 5.0 * sigma[k],
            "theta{k}: quantization costs too much accuracy: RMS {rms_device} vs {rms_float}"
        );
    }

    // Bad lines: each gets an error, the same as on the host, and the firmware keeps serving.
    let long = "9".repeat(300);
    let bad = [
        "1,2,3",
        "1,2,3,4,5,6,7",
        "1,1,abc,3,3,3",
        "1,,1,3,3,3",
        "nan,1,1,3,3,3",
        "1,1,inf,3,3,3",
        "1,1,1e39,3,3,3",
        "3.5,1,1,3,3,3",
        "1,-0.5,1,3,3,3",
        "1,1,1,0,3,3",
        "1,1,1,3,-3,3",
        "hello",
        "bench",
        "bench 0",
        "bench 100001",
        "info please",
        &long,
        "1,1,\u{7f}1,3,3,3",
    ];
    for line in bad {
        let got = qemu.ask(line, "\n");
        let expected = host_answer(&mut host, line);
        assert!(got.starts_with("error: "), "{line:?} → {got:?}");
        assert_eq!(got, expected, "{line:?}");
    }
    let again = &cases[0];
    assert_eq!(
        qemu.ask(&again.text, ";"),
        host_answer(&mut host, &again.text),
        "the firmware stopped serving after the bad lines"
    );

    // bench: a real count, repeatable under -icount. The timer is read in ticks of 40
    // instructions, and where the measurement starts within a tick depends on when the line
    // arrived, so two runs of 200 inferences may differ by one tick (0.2 per inference),
    // which the rounding can turn into 1.
    let first = qemu.ask("bench 200", "\n");
    let second = qemu.ask("bench 200", "\n");
    println!("{first}");
    let count = |answer: &str| -> u64 {
        answer
            .strip_prefix("bench n=200 instructions_per_inference=")
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("bench answer: {answer:?}"))
    };
    let (per, again) = (count(&first), count(&second));
    assert!(
        per.abs_diff(again) <= 1,
        "instruction counts under -icount repeat within one tick: {first} vs {second}"
    );
    // 5,870 multiply-accumulates cannot take fewer instructions than that.
    assert!(per > 5_870, "{first}");
    if let Some(target) = instructions {
        assert!(per <= target, "issue #7's target is {target}: {first}");
    }
    // The shipped firmware leaves the f64 analytic IK out (firmware/measure builds it with
    // feature ik-bench for the floor); it says so.
    let ik = qemu.ask("bench ik 200", "\n");
    assert_eq!(
        ik,
        "error: bench ik: this firmware is built without the analytic IK (feature ik-bench)"
    );

    // info: the model and arena the firmware embedded are this model's.
    let info = qemu.ask("info", "\n");
    println!("{info}");
    assert_eq!(
        field(&info, "model_bytes"),
        Some(bytes.len().to_string().as_str())
    );
    if compiled {
        // The compiled plan's static buffers are its arena; it embeds the constant data
        // (weights, biases, scales), less than the whole file.
        assert_eq!(field(&info, "compiled"), Some("yes"), "{info}");
        // Its buffers: every tensor the planner placed in the arena, and one scratch row as
        // long as the longest input of a hybrid kernel. In a full int8 network of FCs every
        // int8 activation is held as 16-bit lanes, rounded up to 4 (the stream layout).
        let kernels = kernel_names(&model);
        let stream = kernels.iter().any(|k| k.starts_with("FcI8"))
            && kernels.iter().all(|k| {
                k.starts_with("FcI8") || k.starts_with("Quantize") || k.starts_with("Dequantize")
            });
        // In a network of hybrid FCs, the float activations between them are rounded up to
        // 4 too (the kernel stores whole groups of four rows).
        let all_hybrid = kernels.iter().all(|k| k.starts_with("FcHybrid"));
        let produced = |t: usize| {
            (0..model.operator_count())
                .filter_map(|i| model.operator(i))
                .any(|op| op.output() == t)
        };
        let activations: usize = (0..model.tensor_count())
            .filter_map(|t| model.tensor(t).map(|info| (t, info)))
            .filter(|(_, t)| t.arena_offset().is_some())
            .map(|(i, t)| {
                if stream && t.byte_size() == t.element_count() {
                    2 * t.element_count().next_multiple_of(4)
                } else if all_hybrid && produced(i) {
                    4 * t.element_count().next_multiple_of(4)
                } else {
                    t.byte_size()
                }
            })
            .sum();
        // The hybrid FCs (batch 1 here) quantize their input into one shared row of 16-bit
        // lanes, rounded up to 4.
        let scratch = (0..model.operator_count())
            .filter_map(|i| model.operator(i))
            .filter(|op| op.kernel().starts_with("FcHybrid"))
            .filter_map(|op| model.tensor(op.inputs()[0] as usize))
            .map(|t| 2 * (t.shape().last().copied().unwrap_or(0) as usize).next_multiple_of(4))
            .max()
            .unwrap_or(0);
        assert_eq!(
            field(&info, "arena"),
            Some((activations + scratch).to_string().as_str()),
            "{info}"
        );
        // The stream layouts store the int8 weights as 16-bit lanes: less than twice the file.
        let constants: usize = field(&info, "constants").unwrap().parse().unwrap();
        let hybrid = kernels.iter().any(|k| k.starts_with("FcHybrid"));
        let most = if stream || hybrid {
            2 * bytes.len()
        } else {
            bytes.len()
        };
        assert!(constants > 5_870 && constants < most, "{info}");
    } else {
        assert_eq!(
            field(&info, "arena"),
            Some(model.arena_size().to_string().as_str())
        );
    }
    let flash: u64 = field(&info, "flash").unwrap().parse().unwrap();
    let (elf_flash, elf_ram) = firmware_support::flash_and_ram(&elf);
    // The firmware reports the span of flash it occupies (vector table start to the end of
    // .data's load image), which includes the alignment padding between output sections;
    // arm-none-eabi-size sums the sections alone. The two may differ by that padding only.
    assert!(
        flash >= elf_flash && flash - elf_flash < 64,
        "info's flash figure {flash} vs arm-none-eabi-size {elf_flash}: more than section padding apart"
    );
    let ram_static: u64 = field(&info, "ram_static").unwrap().parse().unwrap();
    // The firmware measures the RAM span from .data's start to .uninit's end, which also holds
    // the alignment padding between the sections (less than one 16-byte alignment each).
    assert!(
        ram_static >= elf_ram && ram_static - elf_ram < 32,
        "info's static RAM {ram_static} vs arm-none-eabi-size's {elf_ram}"
    );
    let inference_stack: u64 = field(&info, "inference_stack").unwrap().parse().unwrap();
    assert!(inference_stack > 0, "{info}");
    // The peak since reset is the deeper of start-up and serving; serving holds an inference.
    let stack = |key: &str| -> u64 { field(&info, key).unwrap().parse().unwrap() };
    let (peak, start_up, serving) = (
        stack("stack_peak"),
        stack("stack_start_up"),
        stack("stack_serving"),
    );
    assert!(start_up > 0 && serving > inference_stack, "{info}");
    assert_eq!(peak, start_up.max(serving), "{info}");
    assert!(
        peak <= STACK_PEAK_TARGET,
        "issue #7's stack target is {STACK_PEAK_TARGET} B: {info}"
    );
}

/// The compiled firmware's other kernel calls: the authors' network with TANH and LOGISTIC
/// after its first two layers, as float32 (float activations) and full int8 with per-tensor
/// scales (the int8 lookup tables and per-tensor requantization build.rs takes from the host
/// interpreter). Every answer equals the host interpreter's.
#[test]
fn qemu_compiled_firmware_runs_tanh_and_logistic_networks_like_the_host() {
    let json = std::fs::read_to_string(root().join("fixtures/models/kinematics_authors.json"))
        .expect("the authors' network");
    let mut network: serde_json::Value = serde_json::from_str(&json).unwrap();
    network["layers"][0]["activation"] = "tanh".into();
    network["layers"][1]["activation"] = "sigmoid".into();
    let dir = tempfile::tempdir().unwrap();
    let json_path = dir.path().join("activations.json");
    std::fs::write(&json_path, network.to_string()).unwrap();
    let cases = target_lines(40, 20);
    for (name, args) in [
        ("float32", &["--quantize", "none"][..]),
        (
            "int8_per_tensor",
            &["--quantize", "int8", "--per-tensor"][..],
        ),
    ] {
        let model_path = dir.path().join(format!("activations_{name}.tflite"));
        let status = std::process::Command::new(env!("CARGO_BIN_EXE_tflite-rs"))
            .arg("convert")
            .arg(&json_path)
            .arg("-o")
            .arg(&model_path)
            .args(args)
            .status()
            .expect("tflite-rs convert");
        assert!(status.success(), "convert {name}");
        let bytes = std::fs::read(&model_path).unwrap();
        let model = Model::from_bytes(&bytes).unwrap();
        let kernels = kernel_names(&model);
        let expected = if name == "float32" {
            "UnaryF32"
        } else {
            "LutI8"
        };
        assert_eq!(
            kernels.iter().filter(|k| k.starts_with(expected)).count(),
            2,
            "{name}: {kernels:?}"
        );
        serve_like_the_host(&model_path, &["compiled"], &cases, name);
    }
}

/// The official converter's mlp_c files (Rescaling and Normalization on the input, a residual
/// Add with ReLU, a gated Multiply, a Subtract: element-wise ADD, SUB and MUL beside the FCs)
/// on the generic firmware built with its `elementwise` feature, float32 and full int8, and
/// mlp_d's full int8 file (a CONCATENATION of the input and two hidden layers, after a QUANTIZE
/// int8 → int8 that gives them one scale), mlp_f's GELU (float32, and int8 through the table
/// the board builds with the libm crate's `erfcf`), mlp_g's softplus (int8 EXP, ADD, LOG),
/// mlp_h's int8 HARD_SWISH, mlp_j's softsign (int8 ABS, ADD, DIV), mlp_i's ELU (float between DEQUANTIZE and QUANTIZE in TF's int8
/// file: the libm crate's `expm1f` on the board), mlp_k's LOG_SOFTMAX, the bool tensors of
/// mlp_m (selu, ELU(0.5), soft_shrink: int8 GREATER and LESS, SELECT_V2, ZEROS_LIKE) and mlp_n
/// (ReLU(threshold), hard_shrink, sparse_plus, a step: LESS_EQUAL and CAST too), and the
/// paper's network with uint8 I/O (the solver quantizes to and from uint8), and mlp_o's two
/// LayerNormalizations (MEAN, SQUARED_DIFFERENCE, RSQRT: float32, and int8 in TF's full-integer
/// file).
/// Every
/// answer, refusal and `bench` line is the host interpreter's, the stack stays within #7's
/// target, and the same model without the feature fails the build naming it.
#[test]
fn qemu_firmware_with_elementwise_serves_the_official_mlp_c_files_like_the_host() {
    let mut cases = target_lines(30, 30);
    cases.push("1.5,0.2,-0.4,2,2,2".into()); // outside the frame: refused the same way
    for name in [
        "mlp_c_float32",
        "mlp_c_int8",
        "mlp_d_int8",
        "mlp_f_float32",
        "mlp_f_int8",
        "mlp_g_int8",
        "mlp_h_int8",
        "mlp_i_int8",
        "mlp_j_int8",
        "mlp_k_float32",
        "mlp_k_int8",
        "mlp_m_int8",
        "mlp_n_float32",
        "mlp_n_int8",
        "mlp_o_float32",
        "mlp_o_int8",
        "kinematics_uint8_io",
    ] {
        let model_path = root().join(format!("fixtures/models/official/{name}.tflite"));
        let bytes = std::fs::read(&model_path).unwrap();
        let model = Model::from_bytes(&bytes).unwrap();
        let kernels = kernel_names(&model);
        let expected: &[&str] = match &name[..5] {
            "mlp_d" => &["Concatenation", "RequantizeI8ToI8"],
            "mlp_f" if name.ends_with("float32") => &["UnaryF32"],
            "mlp_f" => &["LutI8"],
            "mlp_g" => &["LutI8", "Add"],
            "mlp_h" => &["HardSwishI8"],
            "mlp_i" => &["UnaryF32", "QuantizeF32ToI8"],
            "mlp_j" => &["DivI8", "AbsI8", "AddI8"],
            "mlp_k" if name.ends_with("float32") => &["LogSoftmaxF32"],
            "mlp_k" => &["LogSoftmaxI8 (fixed point)"],
            "mlp_m" => &["GreaterI8", "GreaterF32", "LessI8", "SelectV2", "ZerosLike"],
            "mlp_n" if name.ends_with("float32") => &["GreaterF32", "LessEqualF32", "Cast"],
            "mlp_n" => &["GreaterI8", "LessEqualI8", "SelectV2", "Cast", "ZerosLike"],
            "mlp_o" if name.ends_with("float32") => {
                &["MeanF32", "SquaredDifferenceF32", "UnaryF32", "SubF32"]
            }
            "mlp_o" => &["MeanI8", "SquaredDifferenceI8", "RsqrtI8", "SubI8", "MulI8"],
            "kinem" => &["RequantizeU8ToI8", "RequantizeI8ToU8"],
            _ => &["Add", "Sub", "Mul"],
        };
        for k in expected {
            assert!(
                kernels.iter().any(|n| n.starts_with(k)),
                "{name}: {kernels:?}"
            );
        }
        let mut qemu = serve_like_the_host(&model_path, &["elementwise"], &cases, name);
        let info = qemu.ask("info", "\n");
        println!("{name}: {info}");
        // The board names every operator it runs.
        assert!(!info.contains("UNKNOWN"), "{name}: {info}");
        let peak: u64 = field(&info, "stack_peak").unwrap().parse().unwrap();
        // LOG_SOFTMAX is the deepest operator: the float one takes its logarithm in software
        // `double` (measured 656 B), the int8 one gemmlowp's exponential, their sum and its
        // logarithm (624 B). #7's 512 B is for the paper's four modes; the others here meet it.
        let target = if name.starts_with("mlp_k")
            || name.starts_with("mlp_m")
            || name.starts_with("mlp_n")
        {
            704
        } else {
            STACK_PEAK_TARGET
        };
        assert!(peak <= target, "{name}: {info}");
    }
    // Without the feature the build refuses the model and says which feature runs it.
    refused_without_feature(
        "mlp_c_int8.tflite",
        "op 1 (MUL = 18): element-wise ADD, SUB and MUL are not built in (tflite-rs feature \
         `elementwise`)",
    );
    // LEAKY_RELU comes with the same feature (the fuzz seed, a one-operator model: the loader
    // refuses it before the firmware's shape check).
    let leaky = root().join("fuzz/seeds/model/op_leaky_relu_int8.tflite");
    refused_without_feature(
        leaky.to_str().unwrap(),
        "op 0 (LEAKY_RELU = 98): not built in (tflite-rs feature `elementwise`)",
    );
    // And so do GELU and SOFTMAX (mlp_e's classifier head), named by the build script.
    refused_without_feature(
        "mlp_f_int8.tflite",
        "op 2 (GELU = 150): not built in (tflite-rs feature `elementwise`)",
    );
    refused_without_feature(
        "mlp_e_int8.tflite",
        "op 4 (SOFTMAX = 25): not built in (tflite-rs feature `elementwise`)",
    );
    refused_without_feature(
        "mlp_i_float32.tflite",
        "op 1 (ELU = 111): not built in (tflite-rs feature `elementwise`)",
    );
    refused_without_feature(
        "mlp_n_float32.tflite",
        "op 1 (GREATER = 61): not built in (tflite-rs feature `elementwise`)",
    );
}

/// The official converter's int16x8 files (int16 activations, int8 weights, int64 biases;
/// int16 TANH and LOGISTIC in mlp_a and mlp_b; int16 ADD, SUB and MUL in mlp_c, with the
/// `elementwise` feature too) on the generic firmware built with its `int16` feature: every answer, refusal and `bench` line
/// is the host interpreter's (which tests/interpreter_fixtures.rs holds to LiteRT's); without
/// the feature the build refuses the model, naming it.
#[test]
fn qemu_firmware_with_int16_serves_the_official_int16x8_files_like_the_host() {
    let mut cases = target_lines(30, 30);
    cases.push("1.5,0.2,-0.4,2,2,2".into()); // outside the frame: refused the same way

    // The paper's network; mlp_a's int16 TANH and mlp_b's int16 LOGISTIC (table kernels).
    for (name, fcs, table) in [
        ("kinematics_int16x8", 4, None),
        ("kinematics_int16x8_per_tensor", 4, None),
        // int16 input and output tensors: the firmware quantizes and dequantizes.
        ("kinematics_int16x8_io", 4, None),
        ("mlp_a_int16x8", 3, Some("TanhI16 (table)")),
        ("mlp_b_int16x8_per_tensor", 3, Some("LogisticI16 (table)")),
        // Pruned units: weight channels of scale 0 (requantization multiplier 0).
        ("mlp_p_int16x8", 3, None),
    ] {
        let model_path = root().join(format!("fixtures/models/official/{name}.tflite"));
        let bytes = std::fs::read(&model_path).unwrap();
        let model = Model::from_bytes(&bytes).unwrap();
        let kernels = kernel_names(&model);
        assert!(
            kernels.iter().filter(|n| n.starts_with("FcI16")).count() == fcs
                && table.is_none_or(|t| kernels.contains(&t)),
            "{name}: {kernels:?}"
        );
        let mut qemu = serve_like_the_host(&model_path, &["int16"], &cases, name);
        let info = qemu.ask("info", "\n");
        println!("{name}: {info}");
        // #7's 512 B is for the paper's four modes; this optional one is held to its
        // measured peak (632 B, the loader with the int16 kernels selected) with a margin.
        let peak: u64 = field(&info, "stack_peak").unwrap().parse().unwrap();
        assert!(peak <= 704, "{name}: {info}");
    }
    // mlp_c's int16 ADD, SUB and MUL (Rescaling, Normalization, the residual Add, the gate)
    // and mlp_l's int16 SOFTMAX: both features.
    for (name, expected) in [
        (
            "mlp_c_int16x8",
            &[
                "AddI16",
                "SubI16",
                "MulI16",
                "TanhI16 (table)",
                "LogisticI16 (table)",
            ][..],
        ),
        ("mlp_l_int16x8", &["SoftmaxI16 (tables)"][..]),
    ] {
        let model_path = root().join(format!("fixtures/models/official/{name}.tflite"));
        let bytes = std::fs::read(&model_path).unwrap();
        let model = Model::from_bytes(&bytes).unwrap();
        let kernels = kernel_names(&model);
        for k in expected {
            assert!(kernels.contains(k), "{name}: {kernels:?}");
        }
        let mut qemu = serve_like_the_host(&model_path, &["elementwise", "int16"], &cases, name);
        let info = qemu.ask("info", "\n");
        println!("{name}: {info}");
        let peak: u64 = field(&info, "stack_peak").unwrap().parse().unwrap();
        assert!(peak <= 704, "{name}: {info}");
    }
    refused_without_feature(
        "kinematics_int16x8.tflite",
        "int16 activations (16x8 quantization) are not built in (tflite-rs feature `int16`)",
    );
}

/// The text of the first `golden` rows of golden.csv, then of `off_grid` off-grid targets: the
/// target lines the model tests send.
fn target_lines(golden: usize, off_grid: usize) -> Vec<String> {
    let golden = golden_cases().into_iter().take(golden);
    golden
        .chain(off_grid_cases(off_grid))
        .map(|c| c.text)
        .collect()
}

/// Builds the plain `qemu` firmware for the official `model` (or a model at an absolute path),
/// which needs a feature it lacks: the build must fail, saying `message`.
fn refused_without_feature(model: &str, message: &str) {
    let stderr = build_refused("qemu", &root().join("fixtures/models/official").join(model));
    assert!(stderr.contains(message), "{stderr}");
}

/// The kernel chosen for each operator of `model`, in order.
fn kernel_names(model: &Model<'_>) -> Vec<&'static str> {
    (0..model.operator_count())
        .filter_map(|i| model.operator(i))
        .map(|op| op.kernel())
        .collect()
}

/// Boots the QEMU firmware built with `features` for `model_path`, checks that each of `cases`
/// is answered as the host interpreter answers it and that `bench` answers; returns the board.
fn serve_like_the_host(model_path: &Path, features: &[&str], cases: &[String], name: &str) -> Qemu {
    let bytes = std::fs::read(model_path).unwrap();
    let model = Model::from_bytes(&bytes).unwrap();
    let mut arena = vec![0u8; model.arena_size()];
    let interpreter = Interpreter::new(&model, &mut arena).unwrap();
    let mut host = Service::new(MicroSolver::new(interpreter, "").unwrap());
    let elf = build_firmware_with("qemu", features, model_path);
    let mut qemu = Qemu::boot(&elf);
    for case in cases {
        let got = qemu.ask(case, "\n");
        assert_eq!(got, host_answer(&mut host, case), "{name}: {case:?}");
    }
    let bench = qemu.ask("bench 20", "\n");
    assert!(
        bench.starts_with("bench n=20 instructions_per_inference="),
        "{name}: {bench}"
    );
    println!("{name}: {bench}");
    qemu
}
