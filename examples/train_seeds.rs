//! Reproduces the README's 5-seed tables: trains on the authors' grid with each recipe and
//! seed, and scores every model on targets BETWEEN the grid points (analytic kinematics).
//!
//! ```sh
//! cargo run --release --example train_seeds                  # default recipe and accurate preset
//! cargo run --release --example train_seeds -- --ablation    # what each change of the default bought
//! cargo run --release --example train_seeds -- --seeds 0,1 --only accurate
//! ```
//! Prints one markdown row per run: R² per θ (off-grid), mean and worst R², end-effector
//! error (median, p99, max, mm), best epoch, training seconds and the load average at the
//! start (the machine is shared; times are only comparable within one run).

use std::time::Instant;

use tflite_rs::dataset::{self, GridSpec};
use tflite_rs::eval::{self, Evaluable, OffGridSpec};
use tflite_rs::train::{self, Hidden, Init, Quiet, Recipe, Schedule};

fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|s| s.split_whitespace().next().map(str::to_string))
        .unwrap_or_else(|| "?".into())
}

fn variants(ablation: bool) -> Vec<Recipe> {
    if !ablation {
        return vec![Recipe::default_recipe(), Recipe::accurate()];
    }
    // The first version of the default (He-uniform, hidden bias 0.1): the README's ablation
    // varies one thing at a time from it; "default with Glorot init, zero bias" is the
    // default as it ships.
    let mut base = Recipe::default_recipe();
    base.init = Init::HeUniform { bias: 0.1 };
    let mut out = vec![Recipe::paper()];
    let mut v = base.clone();
    v.name = "default without revival".into();
    v.fit.revive_dead = false;
    out.push(v);
    let mut v = base.clone();
    v.name = "default with Glorot init, zero bias".into();
    v.init = Init::GlorotUniform;
    out.push(v);
    let mut v = base.clone();
    v.name = "default with Glorot init, zero bias, no revival".into();
    v.init = Init::GlorotUniform;
    v.fit.revive_dead = false;
    out.push(v);
    let mut v = base.clone();
    v.name = "default with constant lr".into();
    v.fit.schedule = Schedule::Constant;
    out.push(v);
    let mut v = base.clone();
    v.name = "default without input scaling".into();
    v.scale_inputs = false;
    out.push(v);
    let mut v = base.clone();
    v.name = "paper network, tanh".into();
    v.activation = Hidden::Tanh;
    out.push(v);
    out.push(base);
    out
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let ablation = args.iter().any(|a| a == "--ablation");
    let value = |flag: &str| {
        args.iter()
            .position(|a| a == flag)
            .and_then(|i| args.get(i + 1).cloned())
    };
    let seeds: Vec<u64> = value("--seeds")
        .map(|s| s.split(',').filter_map(|v| v.parse().ok()).collect())
        .unwrap_or_else(|| (0..5).collect());
    let only = value("--only");
    let samples = dataset::generate(&GridSpec::default()).expect("the authors' grid");
    let off = eval::off_grid(20_000, 1000, &OffGridSpec::default());
    println!(
        "{} grid rows; {} off-grid targets (seed 1000); {} threads",
        samples.len(),
        off.len(),
        rayon::current_num_threads()
    );
    println!("\n| recipe | seed | R² θ0 | R² θ1 | R² θ2 | R² θ3 | mean R² | min R² | EE median mm | EE p99 mm | EE max mm | best epoch | train s | load |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for recipe in variants(ablation) {
        if only.as_deref().is_some_and(|o| o != recipe.name) {
            continue;
        }
        let mut mean = Vec::new();
        for &seed in &seeds {
            let load = load_average();
            let t = Instant::now();
            let trained =
                train::train(&samples, &recipe, seed, None, &mut Quiet).expect("training");
            let secs = t.elapsed().as_secs_f64();
            let pred = Evaluable::Json(trained.model.clone())
                .predict(&off)
                .expect("prediction");
            let r = eval::evaluate(&off, &pred).expect("evaluation");
            mean.push(r.mean_r2());
            println!(
                "| {} | {seed} | {:.5} | {:.5} | {:.5} | {:.5} | {:.5} | {:.5} | {:.1} | {:.1} | {:.0} | {} | {secs:.1} | {load} |",
                recipe.name,
                r.r2[0],
                r.r2[1],
                r.r2[2],
                r.r2[3],
                r.mean_r2(),
                r.min_r2(),
                r.ee_median_mm,
                r.ee_p99_mm,
                r.ee_max_mm,
                trained.outcome.best_epoch,
            );
        }
        eprintln!(
            "{}: mean R² over seeds {:.5}",
            recipe.name,
            mean.iter().sum::<f64>() / mean.len().max(1) as f64
        );
    }
}
