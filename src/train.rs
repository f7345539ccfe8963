//! Training the MLP in Rust: the paper's network and recipe, a better default recipe, and the
//! `accurate` preset, all deterministic for a given seed.
//!
//! The pieces: [`net`] holds the network and its batched forward/backward passes, [`fit`] the
//! optimisation loop (Adam, schedule, dead-unit revival, best validation epoch). This module
//! ties them to the data set: it splits the samples 70/30 with [`dataset::split`], fits the
//! [`Standardiser`]s on the training rows, trains, and returns an [`MlpModel`] that carries its
//! scalers, so it maps metres to radians as it stands.

pub mod fit;
pub mod net;

use std::fmt;

use crate::convert::{Activation, DenseLayer, MlpModel, Scaler};
use crate::dataset::{self, Sample, Standardiser, FEATURES, TARGETS};

pub use fit::{
    fit, mse, predict_all, EpochReport, FitOptions, FitOutcome, Progress, Quiet, Rows, Schedule,
};
pub use net::{Hidden, Init, Network};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Fraction of the rows held out for validation (the paper's 70/30 split).
pub const TEST_FRACTION: f64 = 0.3;

/// The largest number of kernel weights the firmware budget allows: 16 KB of int8 weights.
pub const FIRMWARE_WEIGHT_BUDGET: usize = 16 * 1024;

/// Everything that decides a training run except the data and the seed.
#[derive(Debug, Clone, PartialEq)]
pub struct Recipe {
    /// A short name for reports (`paper`, `default`, `accurate`, or `custom`).
    pub name: String,
    /// Widths of the hidden layers, e.g. `[100, 50, 5]`.
    pub hidden: Vec<usize>,
    /// Activation of every hidden layer.
    pub activation: Hidden,
    /// How the weights start.
    pub init: Init,
    /// Standardise the inputs (the model then carries an input scaler).
    pub scale_inputs: bool,
    /// Optimiser settings (the seed in it is replaced by the run's seed).
    pub fit: FitOptions,
}

impl Recipe {
    /// The paper's network and recipe, as the authors' notebook ran it in Keras: 6→100→50→5→4
    /// ReLU, Glorot-uniform weights and zero biases, Adam at a constant 0.01, batches of 100,
    /// 10 epochs, no input scaling, standardised targets, no dead-unit revival.
    pub fn paper() -> Recipe {
        Recipe {
            name: "paper".into(),
            hidden: vec![100, 50, 5],
            activation: Hidden::Relu,
            init: Init::GlorotUniform,
            scale_inputs: false,
            fit: FitOptions {
                epochs: 10,
                batch_size: 100,
                learning_rate: 0.01,
                schedule: Schedule::Constant,
                adam: (0.9, 0.999, 1e-7),
                revive_dead: false,
                seed: 0,
            },
        }
    }

    /// Our default recipe on the paper's network: standardised inputs, Glorot-uniform weights
    /// (as Keras), Adam peaking at 0.003 after a 2-epoch warm-up and
    /// decaying on a cosine to 0 over 60 epochs, batches of 128, dead ReLU units re-drawn after
    /// each epoch. (The README's "Training and evaluation" section says what each change bought.)
    pub fn default_recipe() -> Recipe {
        Recipe {
            name: "default".into(),
            hidden: vec![100, 50, 5],
            activation: Hidden::Relu,
            init: Init::GlorotUniform,
            scale_inputs: true,
            fit: FitOptions {
                epochs: 60,
                batch_size: 128,
                learning_rate: 0.003,
                schedule: Schedule::WarmupCosine {
                    warmup_epochs: 2.0,
                    final_fraction: 0.0,
                },
                adam: (0.9, 0.999, 1e-7),
                revive_dead: true,
                seed: 0,
            },
        }
    }

    /// The most accurate network we found within the firmware's budget
    /// ([`FIRMWARE_WEIGHT_BUDGET`] int8 weights): 6→64→64→64→4 tanh (8,832 kernel weights),
    /// trained with the default recipe. Tanh interpolates between the grid's points far
    /// better than ReLU's piecewise-linear fit (the README has the measurements).
    pub fn accurate() -> Recipe {
        Recipe {
            name: "accurate".into(),
            hidden: vec![64, 64, 64],
            activation: Hidden::Tanh,
            init: Init::HeUniform { bias: 0.1 },
            ..Recipe::default_recipe()
        }
    }

    /// Number of kernel weights of this recipe's network for `inputs` → `outputs`.
    pub fn kernel_weights(&self, inputs: usize, outputs: usize) -> usize {
        let mut widths = vec![inputs];
        widths.extend(&self.hidden);
        widths.push(outputs);
        widths.windows(2).map(|w| w[0] * w[1]).sum()
    }
}

/// Why training could not run.
#[derive(Debug)]
pub enum TrainError {
    /// Fewer rows than a split into training and validation needs.
    TooFewRows {
        /// Rows given.
        rows: usize,
    },
    /// A hidden layer of width 0, or no batches or epochs.
    BadRecipe {
        /// Which setting, and what is wrong with it.
        what: String,
    },
    /// A value in the data is NaN or infinite.
    NonFinite {
        /// Data row (0-based).
        row: usize,
        /// Column name.
        column: &'static str,
    },
    /// The model given to fine-tune does not fit the data or cannot be trained here.
    InitModel {
        /// What is wrong, naming the layer or field.
        what: String,
    },
}

impl fmt::Display for TrainError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            TrainError::TooFewRows { rows } => write!(
                f,
                "{rows} data rows are too few to split into training and validation rows (need at least 4)"
            ),
            TrainError::BadRecipe { what } => write!(f, "bad training settings: {what}"),
            TrainError::NonFinite { row, column } => {
                write!(f, "data row {row}, column {column}: not a finite number")
            }
            TrainError::InitModel { what } => write!(f, "--init model: {what}"),
        }
    }
}

impl std::error::Error for TrainError {}

/// A trained model and how it got there.
#[derive(Debug, Clone)]
pub struct Trained {
    /// The model.json content: network and scalers.
    pub model: MlpModel,
    /// Per-epoch history and the kept epoch.
    pub outcome: FitOutcome,
    /// Training and validation row indices into the samples.
    pub split: dataset::Split,
}

/// Trains on `samples`: a 70/30 split by `seed`, scalers fitted on the training rows (or taken
/// from `init`), then [`fit`] from `init`'s weights or from a seeded initialisation.
pub fn train(
    samples: &[Sample],
    recipe: &Recipe,
    seed: u64,
    init: Option<&MlpModel>,
    progress: &mut dyn Progress,
) -> Result<Trained, TrainError> {
    if samples.len() < 4 {
        return Err(TrainError::TooFewRows {
            rows: samples.len(),
        });
    }
    check_recipe(recipe)?;
    for (row, s) in samples.iter().enumerate() {
        let f = s.features();
        let t = s.targets();
        for (c, v) in f.iter().enumerate() {
            if !v.is_finite() {
                return Err(TrainError::NonFinite {
                    row,
                    column: FEATURES[c],
                });
            }
        }
        for (c, v) in t.iter().enumerate() {
            if !v.is_finite() {
                return Err(TrainError::NonFinite {
                    row,
                    column: TARGETS[c],
                });
            }
        }
    }
    let split = dataset::split(samples.len(), TEST_FRACTION, seed);
    let feats =
        |idx: &[usize]| -> Vec<[f64; 6]> { idx.iter().map(|&i| samples[i].features()).collect() };
    let targs =
        |idx: &[usize]| -> Vec<[f64; 4]> { idx.iter().map(|&i| samples[i].targets()).collect() };

    let (mut net, input_scaler, output_scaler) = match init {
        Some(model) => {
            let (net, i, o) = network_from_model(model)?;
            (net, i, o)
        }
        None => {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let mut widths = vec![FEATURES.len()];
            widths.extend(&recipe.hidden);
            widths.push(TARGETS.len());
            let net = Network::init(&widths, recipe.activation, recipe.init, &mut rng);
            let input = recipe
                .scale_inputs
                .then(|| scaler(Standardiser::fit(&feats(&split.train))));
            let output = Some(scaler(Standardiser::fit(&targs(&split.train))));
            (net, input, output)
        }
    };

    let (trx, try_) = encode(
        samples,
        &split.train,
        input_scaler.as_ref(),
        output_scaler.as_ref(),
    );
    let (vax, vay) = encode(
        samples,
        &split.test,
        input_scaler.as_ref(),
        output_scaler.as_ref(),
    );
    let mut opts = recipe.fit.clone();
    opts.seed = seed;
    let outcome = fit(
        &mut net,
        Rows {
            x: &trx,
            y: &try_,
            n: split.train.len(),
        },
        Rows {
            x: &vax,
            y: &vay,
            n: split.test.len(),
        },
        &opts,
        progress,
    );
    let model = model_from_network(&net, input_scaler, output_scaler);
    Ok(Trained {
        model,
        outcome,
        split,
    })
}

fn check_recipe(r: &Recipe) -> Result<(), TrainError> {
    let bad = |what: &str| Err(TrainError::BadRecipe { what: what.into() });
    if r.hidden.contains(&0) {
        return bad("a hidden layer has width 0");
    }
    if r.fit.batch_size == 0 {
        return bad("batch size must be at least 1");
    }
    if !(r.fit.learning_rate.is_finite() && r.fit.learning_rate > 0.0) {
        return bad("learning rate must be a positive number");
    }
    Ok(())
}

fn scaler(s: Standardiser) -> Scaler {
    Scaler {
        mean: s.mean,
        scale: s.scale,
    }
}

/// Rows `idx` of `samples` as scaled f32 matrices (features, targets).
pub fn encode(
    samples: &[Sample],
    idx: &[usize],
    input_scaler: Option<&Scaler>,
    output_scaler: Option<&Scaler>,
) -> (Vec<f32>, Vec<f32>) {
    let mut x = Vec::with_capacity(idx.len() * FEATURES.len());
    let mut y = Vec::with_capacity(idx.len() * TARGETS.len());
    for &i in idx {
        let mut f = samples[i].features();
        let mut t = samples[i].targets();
        if let Some(s) = input_scaler {
            scale_in_place(s, &mut f);
        }
        if let Some(s) = output_scaler {
            scale_in_place(s, &mut t);
        }
        x.extend(f.iter().map(|&v| v as f32));
        y.extend(t.iter().map(|&v| v as f32));
    }
    (x, y)
}

fn scale_in_place(s: &Scaler, row: &mut [f64]) {
    for ((v, m), sc) in row.iter_mut().zip(&s.mean).zip(&s.scale) {
        *v = (*v - m) / sc;
    }
}

/// The model.json form of a trained network with its scalers.
pub fn model_from_network(
    net: &Network,
    input_scaler: Option<Scaler>,
    output_scaler: Option<Scaler>,
) -> MlpModel {
    let layers = net
        .layers
        .iter()
        .enumerate()
        .map(|(l, s)| DenseLayer {
            units: s.units,
            activation: match s.activation {
                None => Activation::Linear,
                Some(Hidden::Relu) => Activation::Relu,
                Some(Hidden::Tanh) => Activation::Tanh,
            },
            kernel: net.kernel(l).chunks(s.units).map(<[f32]>::to_vec).collect(),
            bias: net.bias(l).to_vec(),
            layer_norm: None,
        })
        .collect();
    MlpModel {
        inputs: FEATURES.iter().map(|s| s.to_string()).collect(),
        outputs: TARGETS.iter().map(|s| s.to_string()).collect(),
        layers,
        input_scaler,
        output_scaler,
    }
}

/// A model.json's network in trainable form, with its scalers. The hidden layers must share
/// one activation (ReLU or tanh) and the last layer must be linear; the widths must be the
/// data set's 6 features and 4 targets.
#[allow(clippy::type_complexity)]
pub fn network_from_model(
    model: &MlpModel,
) -> Result<(Network, Option<Scaler>, Option<Scaler>), TrainError> {
    let bad = |what: String| Err(TrainError::InitModel { what });
    if model.input_width() != FEATURES.len() || model.output_width() != TARGETS.len() {
        return bad(format!(
            "it maps {} inputs to {} outputs; the data has {} features and {} targets",
            model.input_width(),
            model.output_width(),
            FEATURES.len(),
            TARGETS.len()
        ));
    }
    let n = model.layers.len();
    let mut hidden = None;
    for (i, l) in model.layers.iter().enumerate() {
        let act = match (i + 1 == n, l.activation) {
            (true, Activation::Linear) => continue,
            (true, a) => {
                return bad(format!(
                    "layers[{i}]: the output layer is {a}; only linear can be fine-tuned"
                ))
            }
            (false, Activation::Relu) => Hidden::Relu,
            (false, Activation::Tanh) => Hidden::Tanh,
            (false, a) => {
                return bad(format!(
                    "layers[{i}]: activation {a} cannot be trained here (relu or tanh)"
                ))
            }
        };
        match hidden {
            None => hidden = Some(act),
            Some(h) if h != act => {
                return bad(format!(
                    "layers[{i}]: hidden layers mix activations; training needs one"
                ))
            }
            _ => {}
        }
    }
    let mut widths = vec![model.input_width()];
    widths.extend(model.layers.iter().map(|l| l.units));
    let mut net = Network::zeros(&widths, hidden.unwrap_or(Hidden::Relu));
    for (l, layer) in model.layers.iter().enumerate() {
        let s = net.layers[l];
        for (i, row) in layer.kernel.iter().enumerate() {
            net.params[s.offset + i * s.units..s.offset + (i + 1) * s.units].copy_from_slice(row);
        }
        net.params[s.bias_offset()..s.offset + s.len()].copy_from_slice(&layer.bias);
    }
    Ok((net, model.input_scaler.clone(), model.output_scaler.clone()))
}
