//! Host benchmark of the micro-interpreter: time per inference of the authors' kinematics
//! network (6→100→50→5→4) in every conversion mode, against a naive Rust f32 loop over the
//! same weights measured in the same run. Prints ratios (the machine is noisy; compare
//! within one run) and the arena each mode needs.
//!
//! Run: `cargo bench --bench micro`

use std::hint::black_box;
use std::path::Path;
use std::time::{Duration, Instant};

use tflite_rs::convert::{self, Activation, ConvertOptions, MlpModel, Quantize};
use tflite_rs::micro::{quant, ElementType, Interpreter, Model};

/// One dense layer for the naive loop: inputs, units, Keras-layout weights, bias, activation.
type NaiveLayer = (usize, usize, Vec<f32>, Vec<f32>, Activation);

/// The plainest correct forward pass: Keras layout weights, f32, no tricks.
struct Naive {
    layers: Vec<NaiveLayer>,
    out_scale: Vec<f32>,
    out_mean: Vec<f32>,
}

impl Naive {
    fn new(m: &MlpModel) -> Naive {
        let layers = m
            .layers
            .iter()
            .map(|l| {
                let n_in = l.kernel.len();
                let w: Vec<f32> = l.kernel.iter().flatten().copied().collect();
                (n_in, l.units, w, l.bias.clone(), l.activation)
            })
            .collect();
        let (out_scale, out_mean) = match &m.output_scaler {
            Some(s) => (
                s.scale.iter().map(|&v| v as f32).collect(),
                s.mean.iter().map(|&v| v as f32).collect(),
            ),
            None => (vec![1.0; 4], vec![0.0; 4]),
        };
        Naive {
            layers,
            out_scale,
            out_mean,
        }
    }

    fn run(&self, x: &[f32], a: &mut Vec<f32>, b: &mut Vec<f32>) {
        a.clear();
        a.extend_from_slice(x);
        for (n_in, units, w, bias, act) in &self.layers {
            b.clear();
            b.extend_from_slice(bias);
            for i in 0..*n_in {
                let xi = a[i];
                for u in 0..*units {
                    b[u] += xi * w[i * units + u];
                }
            }
            for v in b.iter_mut() {
                *v = match act {
                    Activation::Relu => v.max(0.0),
                    Activation::Relu6 => v.clamp(0.0, 6.0),
                    Activation::Tanh => v.tanh(),
                    Activation::Sigmoid => 1.0 / (1.0 + (-*v).exp()),
                    Activation::Linear => *v,
                    // The benchmark's model is the paper's ReLU network; the others in f64.
                    other => other.apply(f64::from(*v)) as f32,
                };
            }
            std::mem::swap(a, b);
        }
        for (k, v) in a.iter_mut().enumerate() {
            *v = *v * self.out_scale[k] + self.out_mean[k];
        }
    }
}

fn inputs() -> Vec<[f32; 6]> {
    let mut out = Vec::new();
    for k in 0..64u32 {
        let f = |s: u32| ((k * s) % 97) as f32 / 97.0;
        let (b, d, h) = (1.0 + 5.5 * f(7), 1.0 + 5.5 * f(11), 1.0 + 5.5 * f(13));
        out.push([f(17) * b, f(19) * d, f(23) * h, b, d, h]);
    }
    out
}

/// Runs `f` over all inputs repeatedly for about `budget`; returns ns per inference.
fn time(budget: Duration, mut f: impl FnMut(&[f32; 6])) -> f64 {
    let xs = inputs();
    for x in &xs {
        f(x);
    }
    let start = Instant::now();
    let mut n = 0u64;
    while start.elapsed() < budget {
        for x in &xs {
            f(black_box(x));
        }
        n += xs.len() as u64;
    }
    start.elapsed().as_nanos() as f64 / n as f64
}

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let model = MlpModel::from_file(&root.join("fixtures/models/kinematics_authors.json")).unwrap();
    let naive = Naive::new(&model);
    let budget = Duration::from_millis(400);
    let (mut a, mut b) = (Vec::with_capacity(128), Vec::with_capacity(128));
    let naive_ns = time(budget, |x| {
        naive.run(x, &mut a, &mut b);
        black_box(&a);
    });
    let calibration: Vec<Vec<f32>> = convert::kinematics_grid_rows(&model.inputs)
        .unwrap()
        .into_iter()
        .step_by(37)
        .collect();
    let modes = [
        ("float32", ConvertOptions::new(Quantize::None)),
        ("float16", ConvertOptions::new(Quantize::Float16)),
        ("int8_weights", ConvertOptions::new(Quantize::Int8Weights)),
        (
            "int8",
            ConvertOptions {
                calibration: Some(calibration),
                ..ConvertOptions::new(Quantize::Int8)
            },
        ),
    ];
    println!("naive f32 loop: {naive_ns:.0} ns/inference");
    println!(
        "{:<14} {:>10} {:>12} {:>11} {:>9}",
        "mode", "ns/inf", "vs naive", "arena B", "file B"
    );
    for (name, opts) in &modes {
        let bytes = convert::convert(&model, opts).unwrap();
        let m = Model::from_bytes(&bytes).unwrap();
        let mut arena = vec![0u8; m.arena_size()];
        let mut interp = Interpreter::new(&m, &mut arena).unwrap();
        let input = m.input(0).unwrap();
        let ns = match input.element_type() {
            ElementType::F32 => time(budget, |x| {
                interp.input_f32_mut(0).unwrap().copy_from_slice(x);
                interp.invoke().unwrap();
                black_box(interp.output_bytes(0).unwrap());
            }),
            _ => {
                let q = input.quantization().unwrap();
                time(budget, |x| {
                    for (d, v) in interp.input_i8_mut(0).unwrap().iter_mut().zip(x) {
                        *d = quant::quantize_i8(*v, q.scale(), q.zero_point());
                    }
                    interp.invoke().unwrap();
                    black_box(interp.output_bytes(0).unwrap());
                })
            }
        };
        println!(
            "{name:<14} {ns:>10.0} {:>11.2}x {:>11} {:>9}",
            ns / naive_ns,
            m.arena_size(),
            bytes.len()
        );
    }
    // Repeat the naive loop at the end: drift between the two naive figures shows the noise.
    let naive_again = time(budget, |x| {
        naive.run(x, &mut a, &mut b);
        black_box(&a);
    });
    println!("naive f32 loop again: {naive_again:.0} ns/inference (noise check)");
}
