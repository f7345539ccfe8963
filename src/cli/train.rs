//! `tflite-rs train`: trains the MLP on a kinematics CSV and writes model.json.

use std::path::PathBuf;
use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};
use tflite_rs::convert::MlpModel;
use tflite_rs::dataset;
use tflite_rs::train::{self, EpochReport, Hidden, Progress, Recipe, FIRMWARE_WEIGHT_BUDGET};

use super::CliResult;

/// Training recipes (`--recipe`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum RecipeName {
    /// The paper's Keras recipe: Adam 0.01, batch 100, 10 epochs, no input scaling.
    Paper,
    /// Ours: input scaling, warm-up + cosine schedule, 60 epochs, dead-unit revival.
    Default,
}

/// Network presets (`--preset`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PresetName {
    /// The paper's 6→100→50→5→4 ReLU network.
    Paper,
    /// The most accurate network within the firmware's 16 KB of int8 weights.
    Accurate,
}

/// Hidden activations (`--activation`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ActivationName {
    /// max(0, x).
    Relu,
    /// tanh(x).
    Tanh,
}

/// Arguments of `tflite-rs train`.
#[derive(clap::Args, Debug, Clone)]
pub struct Args {
    /// The data set CSV (as `tflite-rs dataset` writes it).
    #[arg(long, value_name = "FILE")]
    pub data: PathBuf,
    /// Where to write the trained model.
    #[arg(
        short = 'o',
        long = "out",
        value_name = "FILE",
        default_value = "model.json"
    )]
    pub out: PathBuf,
    /// Training recipe.
    #[arg(long, value_enum, default_value_t = RecipeName::Default)]
    pub recipe: RecipeName,
    /// Network preset (the architecture; `accurate` also sets its initialisation).
    #[arg(long, value_enum, default_value_t = PresetName::Paper)]
    pub preset: PresetName,
    /// Fine-tune this model.json instead of starting from random weights: its architecture
    /// and scalers are kept.
    #[arg(long, value_name = "MODEL")]
    pub init: Option<PathBuf>,
    /// Seed of the split, the initialisation and the shuffles.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Hidden layer widths, comma-separated (overrides the preset), e.g. `100,50,5`.
    #[arg(long, value_name = "W,...", value_delimiter = ',')]
    pub hidden: Option<Vec<usize>>,
    /// Hidden activation (overrides the preset).
    #[arg(long, value_enum)]
    pub activation: Option<ActivationName>,
    /// Epochs (overrides the recipe).
    #[arg(long)]
    pub epochs: Option<usize>,
    /// Rows per Adam step (overrides the recipe).
    #[arg(long)]
    pub batch_size: Option<usize>,
    /// Peak learning rate (overrides the recipe).
    #[arg(long)]
    pub lr: Option<f64>,
    /// No progress bars.
    #[arg(long, short = 'q')]
    pub quiet: bool,
}

impl Args {
    /// The recipe these arguments select.
    pub fn recipe(&self) -> Result<Recipe, String> {
        let mut r = match self.recipe {
            RecipeName::Paper => Recipe::paper(),
            RecipeName::Default => Recipe::default_recipe(),
        };
        if self.preset == PresetName::Accurate {
            let a = Recipe::accurate();
            r.hidden = a.hidden;
            r.activation = a.activation;
            r.init = a.init;
            r.name = if self.recipe == RecipeName::Default {
                "accurate".into()
            } else {
                format!("accurate network, {} recipe", r.name)
            };
        }
        if let Some(h) = &self.hidden {
            if h.contains(&0) {
                return Err("--hidden: a layer width must be at least 1".into());
            }
            r.hidden = h.clone();
        }
        if let Some(a) = self.activation {
            r.activation = match a {
                ActivationName::Relu => Hidden::Relu,
                ActivationName::Tanh => Hidden::Tanh,
            };
        }
        if let Some(e) = self.epochs {
            r.fit.epochs = e;
        }
        if let Some(b) = self.batch_size {
            if b == 0 {
                return Err("--batch-size must be at least 1".into());
            }
            r.fit.batch_size = b;
        }
        if let Some(lr) = self.lr {
            if !(lr.is_finite() && lr > 0.0) {
                return Err(format!("--lr must be a positive number, got {lr}"));
            }
            r.fit.learning_rate = lr;
        }
        Ok(r)
    }
}

/// Runs `tflite-rs train`.
pub fn run(args: Args) -> CliResult {
    let recipe = args.recipe()?;
    let samples = dataset::read_csv(&args.data)?;
    let init = match &args.init {
        Some(p) => Some(MlpModel::from_file(p)?),
        None => None,
    };
    let weights = recipe.kernel_weights(dataset::FEATURES.len(), dataset::TARGETS.len());
    if !args.quiet {
        eprintln!(
            "training {} on {} rows of {} ({} kernel weights{}), seed {}",
            match &init {
                Some(_) => format!(
                    "from {}",
                    args.init
                        .as_ref()
                        .map(|p| p.display().to_string())
                        .unwrap_or_default()
                ),
                None => format!(
                    "the {} recipe, hidden {:?} {:?}",
                    recipe.name, recipe.hidden, recipe.activation
                ),
            },
            samples.len(),
            args.data.display(),
            weights,
            if weights > FIRMWARE_WEIGHT_BUDGET {
                ", over the firmware's 16 KB budget"
            } else {
                ""
            },
            args.seed
        );
    }
    let start = Instant::now();
    let mut progress = EpochBars::new(args.quiet);
    let trained = train::train(&samples, &recipe, args.seed, init.as_ref(), &mut progress)?;
    let secs = start.elapsed().as_secs_f64();
    tflite_rs::io::write_atomic(&args.out, trained.model.to_json_string().as_bytes())
        .map_err(|e| format!("writing {}: {e}", args.out.display()))?;
    eprintln!(
        "wrote {}: best epoch {} of {}, validation MSE {:.3e} (standardised), {:.1} s",
        args.out.display(),
        trained.outcome.best_epoch,
        trained.outcome.history.len(),
        trained.outcome.best_val_loss,
        secs
    );
    Ok(())
}

/// Progress as one indicatif bar per epoch (steps done, then train and validation loss); a
/// plain line per epoch when standard error is not a terminal.
pub struct EpochBars {
    quiet: bool,
    bar: Option<ProgressBar>,
}

impl EpochBars {
    /// Bars on standard error, or nothing at all when `quiet`.
    pub fn new(quiet: bool) -> EpochBars {
        EpochBars { quiet, bar: None }
    }
}

impl Progress for EpochBars {
    fn epoch_start(&mut self, epoch: usize, epochs: usize, steps: usize) {
        if self.quiet {
            return;
        }
        let bar = ProgressBar::new(steps as u64);
        bar.set_style(
            ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} steps {msg}")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        bar.set_prefix(format!("epoch {epoch:>3}/{epochs}"));
        self.bar = Some(bar);
    }

    fn step(&mut self) {
        if let Some(b) = &self.bar {
            b.inc(1);
        }
    }

    fn epoch_end(&mut self, r: &EpochReport) {
        if self.quiet {
            return;
        }
        let msg = format!(
            "train {:.3e}  val {:.3e}  lr {:.1e}{}",
            r.train_loss,
            r.val_loss,
            r.learning_rate,
            if r.revived > 0 {
                format!("  revived {}", r.revived)
            } else {
                String::new()
            }
        );
        match self.bar.take() {
            Some(b) if !b.is_hidden() => b.finish_with_message(msg),
            _ => eprintln!("epoch {:>3}: {msg}", r.epoch),
        }
    }
}
