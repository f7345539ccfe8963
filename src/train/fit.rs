//! The optimisation loop: seeded shuffles, mini-batches split into fixed chunks that run on
//! every core, gradients summed in chunk order (so the result does not depend on the number of
//! threads), Adam, a learning-rate schedule, dead-unit revival and the best validation epoch.

use super::net::{uniform_pm1, Hidden, Network, Workspace};
use rand::{Rng, RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

/// Rows per parallel work item. Fixed, not derived from the thread count: the partition of a
/// batch, and so the order of every floating-point sum, is the same on any machine.
pub const CHUNK_ROWS: usize = 64;

/// Rows per work item of the validation pass.
const EVAL_CHUNK_ROWS: usize = 1024;

/// Rows used to find dead units after an epoch.
const PROBE_ROWS: usize = 4096;

/// How the learning rate moves over training.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Schedule {
    /// The same rate throughout (the paper's recipe).
    Constant,
    /// Linear warm-up from 0 over `warmup_epochs`, then a cosine decay to
    /// `final_fraction × learning_rate` at the last step.
    WarmupCosine {
        /// Length of the warm-up, in epochs (may be fractional).
        warmup_epochs: f64,
        /// Rate at the end relative to the peak.
        final_fraction: f64,
    },
}

impl Schedule {
    /// Multiplier of the peak learning rate at step `step` of `total`, with `per_epoch` steps
    /// in an epoch.
    pub fn factor(&self, step: usize, total: usize, per_epoch: usize) -> f64 {
        match *self {
            Schedule::Constant => 1.0,
            Schedule::WarmupCosine {
                warmup_epochs,
                final_fraction,
            } => {
                let warm = (warmup_epochs * per_epoch as f64).max(0.0);
                let s = step as f64 + 1.0;
                if s <= warm {
                    return s / warm;
                }
                let span = (total as f64 - warm).max(1.0);
                let t = ((s - warm) / span).clamp(0.0, 1.0);
                final_fraction
                    + (1.0 - final_fraction) * 0.5 * (1.0 + (std::f64::consts::PI * t).cos())
            }
        }
    }
}

/// Optimiser settings for [`fit`].
#[derive(Debug, Clone, PartialEq)]
pub struct FitOptions {
    /// Passes over the training rows.
    pub epochs: usize,
    /// Rows per Adam step.
    pub batch_size: usize,
    /// Peak learning rate.
    pub learning_rate: f64,
    /// Learning-rate schedule.
    pub schedule: Schedule,
    /// Adam's β₁, β₂, ε (Keras' defaults: 0.9, 0.999, 1e-7).
    pub adam: (f64, f64, f64),
    /// After each epoch, re-draw hidden ReLU units that are zero on every probe row.
    pub revive_dead: bool,
    /// Seed of the shuffles and of revival draws.
    pub seed: u64,
}

/// Training rows: row-major features `rows × inputs` and targets `rows × outputs`.
#[derive(Debug, Clone, Copy)]
pub struct Rows<'a> {
    /// Features, row-major.
    pub x: &'a [f32],
    /// Targets, row-major.
    pub y: &'a [f32],
    /// Number of rows.
    pub n: usize,
}

/// What happened in one epoch.
#[derive(Debug, Clone, PartialEq)]
pub struct EpochReport {
    /// 1-based epoch number.
    pub epoch: usize,
    /// Mean squared error over the epoch's batches (as the batches saw it, before each step).
    pub train_loss: f64,
    /// Mean squared error on the validation rows after the epoch.
    pub val_loss: f64,
    /// Learning rate at the epoch's last step.
    pub learning_rate: f64,
    /// Hidden units found dead and re-drawn after this epoch.
    pub revived: usize,
}

/// Receives progress while [`fit`] runs (an indicatif bar in the CLI, nothing in tests).
pub trait Progress {
    /// An epoch of `steps` Adam steps begins.
    fn epoch_start(&mut self, _epoch: usize, _epochs: usize, _steps: usize) {}
    /// One more step of the current epoch is done.
    fn step(&mut self) {}
    /// The epoch ended.
    fn epoch_end(&mut self, _report: &EpochReport) {}
}

/// A [`Progress`] that ignores everything.
pub struct Quiet;
impl Progress for Quiet {}

/// Result of [`fit`]: the per-epoch history and which epoch's parameters were kept.
#[derive(Debug, Clone, PartialEq)]
pub struct FitOutcome {
    /// One report per epoch.
    pub history: Vec<EpochReport>,
    /// 1-based epoch with the lowest validation loss (0: the starting parameters were best).
    pub best_epoch: usize,
    /// Validation loss of the kept parameters.
    pub best_val_loss: f64,
}

/// Trains `net` in place on `train` with Adam, minimising the mean squared error, and leaves it
/// holding the parameters of the epoch with the lowest loss on `val`.
pub fn fit(
    net: &mut Network,
    train: Rows<'_>,
    val: Rows<'_>,
    opts: &FitOptions,
    progress: &mut dyn Progress,
) -> FitOutcome {
    let (ni, no) = (net.inputs(), net.outputs());
    let batch = opts.batch_size.max(1).min(train.n.max(1));
    let steps_per_epoch = train.n.div_ceil(batch);
    let total_steps = steps_per_epoch * opts.epochs;
    let mut shuffle_rng = ChaCha8Rng::seed_from_u64(opts.seed);
    shuffle_rng.set_stream(1);
    let mut revive_rng = ChaCha8Rng::seed_from_u64(opts.seed);
    revive_rng.set_stream(2);

    let chunks = batch.div_ceil(CHUNK_ROWS);
    let mut workers: Vec<(Workspace, Vec<f32>)> = (0..chunks)
        .map(|_| (Workspace::new(net, CHUNK_ROWS), vec![0.0; net.params.len()]))
        .collect();
    let mut grad = vec![0.0f32; net.params.len()];
    let mut m = vec![0.0f32; net.params.len()];
    let mut v = vec![0.0f32; net.params.len()];
    let mut kernels_t = Vec::new();
    let mut xb = vec![0.0f32; batch * ni];
    let mut yb = vec![0.0f32; batch * no];
    let mut order: Vec<usize> = (0..train.n).collect();
    let (b1, b2, eps) = opts.adam;
    let (b1f, b2f, epsf) = (b1 as f32, b2 as f32, eps as f32);
    let mut step = 0usize;

    let mut best = net.params.clone();
    let mut best_val = mse(net, val);
    let mut best_epoch = 0;
    let mut history = Vec::with_capacity(opts.epochs);

    for epoch in 1..=opts.epochs {
        progress.epoch_start(epoch, opts.epochs, steps_per_epoch);
        shuffle(&mut order, &mut shuffle_rng);
        let mut sse_sum = 0.0f64;
        let mut lr = opts.learning_rate;
        for idx in order.chunks(batch) {
            let n = idx.len();
            for (r, &i) in idx.iter().enumerate() {
                xb[r * ni..(r + 1) * ni].copy_from_slice(&train.x[i * ni..(i + 1) * ni]);
                yb[r * no..(r + 1) * no].copy_from_slice(&train.y[i * no..(i + 1) * no]);
            }
            net.transposed_kernels(&mut kernels_t);
            let scale = 1.0 / (n * no) as f32;
            let used = n.div_ceil(CHUNK_ROWS);
            let net_ref = &*net;
            let kt = &kernels_t;
            let sses: Vec<f64> = workers[..used]
                .par_iter_mut()
                .zip(xb[..n * ni].par_chunks(CHUNK_ROWS * ni))
                .zip(yb[..n * no].par_chunks(CHUNK_ROWS * no))
                .map(|(((ws, g), x), y)| {
                    let rows = x.len() / ni;
                    net_ref.gradient(x, y, rows, scale, kt, ws, g)
                })
                .collect();
            grad.copy_from_slice(&workers[0].1);
            for (_, g) in &workers[1..used] {
                for (a, &b) in grad.iter_mut().zip(g) {
                    *a += b;
                }
            }
            sse_sum += sses.iter().sum::<f64>();

            step += 1;
            lr = opts.learning_rate * opts.schedule.factor(step - 1, total_steps, steps_per_epoch);
            let t = step as i32;
            let lr_t = (lr * (1.0 - b2.powi(t)).sqrt() / (1.0 - b1.powi(t))) as f32;
            for (((p, &g), mi), vi) in net.params.iter_mut().zip(&grad).zip(&mut m).zip(&mut v) {
                *mi = b1f * *mi + (1.0 - b1f) * g;
                *vi = b2f * *vi + (1.0 - b2f) * g * g;
                *p -= lr_t * *mi / (vi.sqrt() + epsf);
            }
            progress.step();
        }
        let revived = if opts.revive_dead {
            revive_dead_units(net, train, &mut m, &mut v, &mut revive_rng)
        } else {
            0
        };
        let val_loss = mse(net, val);
        let report = EpochReport {
            epoch,
            train_loss: sse_sum / (train.n * no) as f64,
            val_loss,
            learning_rate: lr,
            revived,
        };
        if val_loss < best_val || (best_epoch == 0 && !best_val.is_finite()) {
            best_val = val_loss;
            best_epoch = epoch;
            best.copy_from_slice(&net.params);
        }
        progress.epoch_end(&report);
        history.push(report);
    }
    net.params.copy_from_slice(&best);
    FitOutcome {
        history,
        best_epoch,
        best_val_loss: best_val,
    }
}

/// Mean squared error of `net` on `rows`, summed in a fixed chunk order.
pub fn mse(net: &Network, rows: Rows<'_>) -> f64 {
    let (ni, no) = (net.inputs(), net.outputs());
    if rows.n == 0 {
        return f64::NAN;
    }
    let parts: Vec<f64> = rows.x[..rows.n * ni]
        .par_chunks(EVAL_CHUNK_ROWS * ni)
        .zip(rows.y[..rows.n * no].par_chunks(EVAL_CHUNK_ROWS * no))
        .map(|(x, y)| {
            let n = x.len() / ni;
            let p = net.predict(x, n);
            p.iter()
                .zip(y)
                .map(|(&a, &b)| f64::from((a - b) * (a - b)))
                .sum::<f64>()
        })
        .collect();
    parts.iter().sum::<f64>() / (rows.n * no) as f64
}

/// Predictions of `net` for every row, computed in parallel chunks.
pub fn predict_all(net: &Network, x: &[f32], n: usize) -> Vec<f32> {
    let ni = net.inputs();
    let parts: Vec<Vec<f32>> = x[..n * ni]
        .par_chunks(EVAL_CHUNK_ROWS * ni)
        .map(|c| net.predict(c, c.len() / ni))
        .collect();
    parts.concat()
}

/// Fisher–Yates with ChaCha draws (`random_range` is portable across platforms).
fn shuffle<R: Rng>(order: &mut [usize], rng: &mut R) {
    for i in (1..order.len()).rev() {
        let j = rng.random_range(0..=i);
        order.swap(i, j);
    }
}

/// Finds hidden ReLU units that output 0 on every probe row and re-draws them: fresh incoming
/// weights (He uniform), a bias that puts the unit's kink at the median of its new
/// pre-activation (so it fires on half the rows), and zero outgoing weights, so that the
/// network's output does not jump. Their Adam moments are reset. Returns how many were revived.
fn revive_dead_units(
    net: &mut Network,
    train: Rows<'_>,
    m: &mut [f32],
    v: &mut [f32],
    rng: &mut ChaCha8Rng,
) -> usize {
    let ni = net.inputs();
    let probe = train.n.min(PROBE_ROWS);
    if probe == 0 {
        return 0;
    }
    // An evenly spaced, fixed subset of the rows.
    let stride = train.n / probe;
    let mut x = Vec::with_capacity(probe * ni);
    for r in 0..probe {
        let i = r * stride;
        x.extend_from_slice(&train.x[i * ni..(i + 1) * ni]);
    }
    let mut revived = 0;
    for l in 0..net.layers.len().saturating_sub(1) {
        let s = net.layers[l];
        if s.activation != Some(Hidden::Relu) {
            continue;
        }
        let mut ws = Workspace::new(net, probe);
        net.forward(&x, probe, &mut ws);
        let act = &ws.acts[l];
        let dead: Vec<usize> = (0..s.units)
            .filter(|&j| (0..probe).all(|r| act[r * s.units + j] <= 0.0))
            .collect();
        if dead.is_empty() {
            continue;
        }
        let input: Vec<f32> = if l == 0 {
            x.clone()
        } else {
            ws.acts[l - 1].clone()
        };
        let limit = (6.0 / s.inputs as f64).sqrt() as f32;
        let next = net.layers[l + 1];
        for &j in &dead {
            for i in 0..s.inputs {
                let at = s.offset + i * s.units + j;
                net.params[at] = limit * uniform_pm1(rng);
                m[at] = 0.0;
                v[at] = 0.0;
            }
            let mut z: Vec<f32> = (0..probe)
                .map(|r| {
                    (0..s.inputs)
                        .map(|i| input[r * s.inputs + i] * net.params[s.offset + i * s.units + j])
                        .sum::<f32>()
                })
                .collect();
            z.sort_by(f32::total_cmp);
            let b_at = s.bias_offset() + j;
            net.params[b_at] = -z[z.len() / 2];
            m[b_at] = 0.0;
            v[b_at] = 0.0;
            for k in 0..next.units {
                let at = next.offset + j * next.units + k;
                net.params[at] = 0.0;
                m[at] = 0.0;
                v[at] = 0.0;
            }
            revived += 1;
        }
    }
    revived
}
