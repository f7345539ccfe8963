//! Host benchmark: tflite-rs's micro-interpreter (what `tflite-rs run` does per row:
//! `micro::Model` + `Interpreter`, fill the input, `invoke`, read the output) against
//! tract-tflite on the same `.tflite` files, in one run.
//!
//! For each file both engines first answer the firmware's check targets and their outputs are
//! compared (float: relative difference; int8 output tensors: raw values). Then batches of
//! inferences alternate between the engines (ours first in even batches, tract first in odd
//! ones, so drift hits both), and the table gives each engine's median time per inference and
//! the median of the per-batch ratios: on a noisy machine only the ratio within one run means
//! something. A file tract cannot load gets its error, verbatim.
//!
//!   peers-host [--batches B] [--reps R] FILE.tflite...

use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::time::Instant;

use tflite_rs::micro::{quant, ElementType, Interpreter, Model, TensorInfo};
use tract_tflite::prelude::*;

/// The firmware's check targets (firmware/measure): inside frames of the authors' grid and
/// between grid points.
const CHECKS: [[f32; 6]; 8] = [
    [0.0, 0.0, 0.0, 1.0, 1.0, 1.0],
    [1.0, 1.0, 1.0, 3.0, 3.0, 3.0],
    [0.5, 2.0, 0.5, 1.5, 4.0, 2.0],
    [2.25, 0.75, 1.5, 6.5, 1.0, 2.5],
    [0.1, 0.2, 0.3, 1.1, 1.2, 1.3],
    [4.0, 3.0, 2.0, 5.0, 4.0, 3.0],
    [5.5, 6.0, 0.5, 6.5, 6.5, 6.5],
    [1.234, 0.567, 2.89, 2.5, 1.5, 3.25],
];

/// The tract-tflite version, pinned in Cargo.toml (`=0.23.9`).
const TRACT_VERSION: &str = "0.23.9";

/// Relative tolerance for float outputs.
const FLOAT_TOLERANCE: f64 = 1e-5;

/// One inference's output: real numbers, or the raw values of an int8 output tensor.
#[derive(Debug, Clone, PartialEq)]
enum Output {
    Float(Vec<f32>),
    Int8(Vec<i8>),
}

/// How an int8 input tensor maps real numbers.
#[derive(Debug, Clone, Copy)]
enum InputKind {
    F32,
    I8 { scale: f32, zero_point: i32 },
}

fn input_kind(t: &TensorInfo<'_>) -> Result<InputKind, String> {
    match t.element_type() {
        ElementType::F32 => Ok(InputKind::F32),
        ElementType::I8 => {
            let q = t
                .quantization()
                .ok_or("int8 input without a scale".to_string())?;
            Ok(InputKind::I8 {
                scale: q.scale(),
                zero_point: q.zero_point(),
            })
        }
        other => Err(format!("input of type {other} (FLOAT32 or INT8 expected)")),
    }
}

/// The input as both engines see it: int8 inputs are quantized once, with our rounding, and
/// tract gets the dequantized values of those same integers (which it quantizes back exactly).
fn real_input(kind: InputKind, x: &[f32; 6]) -> [f32; 6] {
    match kind {
        InputKind::F32 => *x,
        InputKind::I8 { scale, zero_point } => x.map(|v| {
            quant::dequantize_i8(quant::quantize_i8(v, scale, zero_point), scale, zero_point)
        }),
    }
}

/// Ours: the model view, its arena and an interpreter over them.
fn ours_infer(
    interpreter: &mut Interpreter<'_, '_>,
    kind: InputKind,
    x: &[f32; 6],
) -> Result<Output, String> {
    match kind {
        InputKind::F32 => interpreter
            .input_f32_mut(0)
            .map_err(|e| e.to_string())?
            .copy_from_slice(x),
        InputKind::I8 { scale, zero_point } => {
            let input = interpreter.input_i8_mut(0).map_err(|e| e.to_string())?;
            for (q, &v) in input.iter_mut().zip(x) {
                *q = quant::quantize_i8(v, scale, zero_point);
            }
        }
    }
    interpreter.invoke().map_err(|e| e.to_string())?;
    match interpreter.output_f32(0) {
        Ok(y) => Ok(Output::Float(y.to_vec())),
        Err(_) => interpreter
            .output_i8(0)
            .map(|y| Output::Int8(y.to_vec()))
            .map_err(|e| e.to_string()),
    }
}

type Tract = std::sync::Arc<TypedRunnableModel>;

fn tract_load(path: &Path) -> TractResult<Tract> {
    tract_tflite::tflite()
        .model_for_path(path)?
        .into_optimized()?
        .into_runnable()
}

fn tract_infer(model: &Tract, input_dt: DatumType, x: &[f32; 6]) -> TractResult<Output> {
    let t = Tensor::from_shape::<f32>(&[1, 6], x)?;
    let t = if input_dt == f32::datum_type() {
        t
    } else {
        t.cast_to_dt(input_dt)?.into_owned()
    };
    let out = model.run(tvec!(t.into_tvalue()))?;
    let y = &out[0];
    if y.datum_type() == f32::datum_type() {
        Ok(Output::Float(
            y.to_plain_array_view::<f32>()?.iter().copied().collect(),
        ))
    } else {
        Ok(Output::Int8(
            y.to_plain_array_view::<i8>()?.iter().copied().collect(),
        ))
    }
}

/// Gives our batch the machine state of a process that runs only tflite-rs. tract-linalg's
/// hand-written AVX/AVX-512 kernels return without `vzeroupper` (none of its x86-64 assembly has
/// one), and while the upper vector halves stay dirty every legacy-SSE instruction on this core
/// is slower: our float kernel (SSE2, the baseline x86-64 target) took 5.4 µs per inference
/// after a tract batch instead of 1.3 µs. Clearing the state after every tract call instead
/// would cost tract about 1.3 µs per call (its next AVX-512 instruction waits again), so it is
/// cleared once before each of our batches: each engine then runs in its own steady state.
fn clear_upper_vector_state() {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx") {
        // SAFETY: `vzeroupper` needs AVX, checked on this CPU just above; it only zeroes the
        // upper halves of the vector registers, which hold nothing live between two calls.
        unsafe { std::arch::x86_64::_mm256_zeroupper() };
    }
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Agreement of tract's outputs with ours over the check targets, as a table cell.
fn agreement(ours: &[Output], tract: &[Output]) -> (String, bool) {
    let (mut max_rel, mut max_lsb, mut exact, mut kinds_differ) = (0f64, 0i32, 0, false);
    for (a, b) in ours.iter().zip(tract) {
        match (a, b) {
            (Output::Float(a), Output::Float(b)) => {
                exact += usize::from(a == b);
                for (&p, &q) in a.iter().zip(b) {
                    let (p, q) = (f64::from(p), f64::from(q));
                    let scale = p.abs().max(q.abs());
                    if scale > 0.0 {
                        max_rel = max_rel.max((p - q).abs() / scale);
                    }
                }
            }
            (Output::Int8(a), Output::Int8(b)) => {
                exact += usize::from(a == b);
                for (&p, &q) in a.iter().zip(b) {
                    max_lsb = max_lsb.max((i32::from(p) - i32::from(q)).abs());
                }
            }
            _ => kinds_differ = true,
        }
    }
    let n = ours.len();
    if kinds_differ {
        return ("output types differ".into(), false);
    }
    match ours.first() {
        Some(Output::Float(_)) => (
            format!(
                "{exact}/{n} identical, max relative difference {max_rel:.2e} (tolerance {FLOAT_TOLERANCE:e})"
            ),
            max_rel <= FLOAT_TOLERANCE,
        ),
        _ => (
            format!("{exact}/{n} identical int8 outputs, max difference {max_lsb} LSB"),
            max_lsb == 0,
        ),
    }
}

struct Settings {
    batches: usize,
    reps: usize,
    files: Vec<PathBuf>,
}

fn settings() -> Result<Settings, String> {
    let mut s = Settings {
        batches: 21,
        reps: 2000,
        files: Vec::new(),
    };
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut number = |name: &str| -> Result<usize, String> {
            args.next()
                .and_then(|v| v.parse().ok())
                .filter(|&v| v > 0)
                .ok_or(format!("{name} needs a positive whole number"))
        };
        match a.as_str() {
            "--batches" => s.batches = number("--batches")?,
            "--reps" => s.reps = number("--reps")?,
            "-h" | "--help" => {
                return Err("usage: peers-host [--batches B] [--reps R] FILE.tflite...".into())
            }
            _ => s.files.push(PathBuf::from(a)),
        }
    }
    if s.files.is_empty() {
        return Err("usage: peers-host [--batches B] [--reps R] FILE.tflite...".into());
    }
    Ok(s)
}

fn main() {
    let result = settings().and_then(|s| run(&s));
    match result {
        Ok(true) => {}
        Ok(false) => {
            eprintln!("peers-host: tract's outputs differ from ours beyond the tolerance (table)");
            std::process::exit(1)
        }
        Err(e) => {
            eprintln!("peers-host: {e}");
            std::process::exit(2);
        }
    }
}

/// Prints the table; `Ok(false)` when some outputs disagree beyond the tolerance.
fn run(s: &Settings) -> Result<bool, String> {
    println!(
        "Host: tflite-rs micro-interpreter vs tract-tflite {}, {} batches × {} inferences each, cycling over the firmware's 4 bench targets",
        TRACT_VERSION,
        s.batches,
        s.reps
    );
    println!();
    println!("| model | ours, ns/inference (median) | tract, ns/inference (median) | tract / ours (median of batch ratios; min–max) | outputs, tract vs ours (8 check targets) |");
    println!("|---|---|---|---|---|");
    let mut all_agree = true;
    let mut refused = Vec::new();
    for path in &s.files {
        // The directory names the converter (ours/, official/, or where `run` wrote it).
        let name: Vec<_> = path
            .components()
            .rev()
            .take(2)
            .map(|c| c.as_os_str().to_string_lossy().into_owned())
            .collect();
        let name = name.into_iter().rev().collect::<Vec<_>>().join("/");
        let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let model = Model::from_bytes(&bytes).map_err(|e| format!("{}: {e}", path.display()))?;
        let kind = model
            .input(0)
            .ok_or("no input".to_string())
            .and_then(|t| input_kind(&t))
            .map_err(|e| format!("{}: {e}", path.display()))?;
        let mut arena = vec![0u8; model.arena_size()];
        let mut interpreter =
            Interpreter::new(&model, &mut arena).map_err(|e| format!("{}: {e}", path.display()))?;

        let tract = match tract_load(path).and_then(|m| {
            let dt = m.model().input_fact(0)?.datum_type;
            Ok((m, dt))
        }) {
            Ok(t) => t,
            Err(e) => {
                let message = format!("{e:#}")
                    .split_whitespace()
                    .collect::<Vec<_>>()
                    .join(" ");
                println!("| `{name}` | | | tract cannot load it (error below) | |");
                refused.push((name, message));
                continue;
            }
        };
        let inputs: Vec<[f32; 6]> = CHECKS.iter().map(|x| real_input(kind, x)).collect();
        let mut ours_out = Vec::new();
        let mut tract_out = Vec::new();
        for x in &inputs {
            ours_out.push(ours_infer(&mut interpreter, kind, x)?);
            tract_out.push(
                tract_infer(&tract.0, tract.1, x)
                    .map_err(|e| format!("{}: tract run: {e:#}", path.display()))?,
            );
        }
        let (agree_text, agree) = agreement(&ours_out, &tract_out);
        all_agree &= agree;

        let bench: Vec<[f32; 6]> = tflite_rs::protocol::BENCH_TARGETS
            .iter()
            .map(|x| real_input(kind, x))
            .collect();
        let time_ours = |interpreter: &mut Interpreter<'_, '_>| -> Result<f64, String> {
            clear_upper_vector_state();
            let start = Instant::now();
            for i in 0..s.reps {
                black_box(ours_infer(
                    interpreter,
                    kind,
                    black_box(&bench[i % bench.len()]),
                )?);
            }
            Ok(start.elapsed().as_nanos() as f64 / s.reps as f64)
        };
        let time_tract = || -> Result<f64, String> {
            let start = Instant::now();
            for i in 0..s.reps {
                black_box(
                    tract_infer(&tract.0, tract.1, black_box(&bench[i % bench.len()]))
                        .map_err(|e| format!("tract run: {e:#}"))?,
                );
            }
            Ok(start.elapsed().as_nanos() as f64 / s.reps as f64)
        };
        // One warm-up batch each, not counted.
        time_ours(&mut interpreter)?;
        time_tract()?;
        let (mut ours_ns, mut tract_ns, mut ratios) = (Vec::new(), Vec::new(), Vec::new());
        for batch in 0..s.batches {
            let (o, t) = if batch % 2 == 0 {
                let o = time_ours(&mut interpreter)?;
                (o, time_tract()?)
            } else {
                let t = time_tract()?;
                (time_ours(&mut interpreter)?, t)
            };
            ours_ns.push(o);
            tract_ns.push(t);
            ratios.push(t / o);
        }
        let (lo, hi) = ratios
            .iter()
            .fold((f64::MAX, 0f64), |(lo, hi), &r| (lo.min(r), hi.max(r)));
        println!(
            "| `{name}` | {:.0} | {:.0} | {:.2} ({lo:.2}–{hi:.2}) | {agree_text} |",
            median(&mut ours_ns),
            median(&mut tract_ns),
            median(&mut ratios),
        );
    }
    for (name, message) in refused {
        println!();
        println!("tract-tflite on `{name}`: `{message}`");
    }
    Ok(all_agree)
}
