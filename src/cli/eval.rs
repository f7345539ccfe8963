//! `tflite-rs eval MODEL --data data.csv [--off-grid N] [--plot DIR] [--baselines]`.

use std::path::PathBuf;

use tflite_rs::dataset::{self, Sample};
use tflite_rs::eval::{self, Evaluable, OffGridSpec};

use super::CliResult;

/// Arguments of `tflite-rs eval`.
#[derive(clap::Args, Debug, Clone)]
pub struct Args {
    /// The model: a model.json (float reference) or any .tflite (run by our interpreter).
    pub model: PathBuf,
    /// The data set CSV to score against (every row). Without it, or with --off-grid, targets
    /// between the grid points are drawn instead.
    #[arg(long, value_name = "FILE")]
    pub data: Option<PathBuf>,
    /// Score on N random targets between the authors' grid points (analytic kinematics).
    #[arg(long, value_name = "N")]
    pub off_grid: Option<usize>,
    /// Seed of the off-grid targets.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Draw the paper's figures (θ distribution, error vs θ, error histogram) as PNG into DIR.
    #[arg(long, value_name = "DIR")]
    pub plot: Option<PathBuf>,
    /// Also fit and score the paper's classical baselines (linear regression, decision tree,
    /// gradient boosting)
    /// on a seeded 70 % of --data, scored on the other 30 % and on the off-grid targets.
    #[arg(long)]
    pub baselines: bool,
}

/// Runs `tflite-rs eval`.
pub fn run(args: Args) -> CliResult {
    let model = Evaluable::load(&args.model)?;
    let mut sets: Vec<(String, Vec<Sample>)> = Vec::new();
    if let Some(data) = &args.data {
        sets.push((data.display().to_string(), dataset::read_csv(data)?));
    }
    if args.off_grid.is_some() || args.data.is_none() {
        let n = args.off_grid.unwrap_or(20_000);
        if n == 0 {
            return Err("--off-grid: need at least one target".into());
        }
        sets.push((
            format!("{n} off-grid targets (seed {})", args.seed),
            eval::off_grid(n, args.seed, &OffGridSpec::default()),
        ));
    }
    let name = args.model.display().to_string();
    for (i, (what, samples)) in sets.iter().enumerate() {
        let pred = model.predict(samples)?;
        let report = eval::evaluate(samples, &pred)?;
        println!("{}", eval::describe(&format!("{name} on {what}"), &report));
        if let Some(dir) = &args.plot {
            let stem = args
                .model
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "model".into());
            let stem = if i == 0 {
                stem
            } else {
                format!("{stem}-off-grid")
            };
            for p in eval::plot::figures(dir, &stem, &stem, samples, &pred)? {
                eprintln!("wrote {}", p.display());
            }
        }
    }
    if args.baselines {
        run_baselines(&args, &sets)?;
    }
    Ok(())
}

fn run_baselines(args: &Args, sets: &[(String, Vec<Sample>)]) -> CliResult {
    use tflite_rs::eval::baselines::{Baseline, Boosted, Linear, Tree};
    let data = args
        .data
        .as_ref()
        .ok_or("--baselines needs --data to fit on")?;
    let all = &sets[0].1;
    let split = dataset::split(all.len(), tflite_rs::train::TEST_FRACTION, args.seed);
    let train: Vec<Sample> = split.train.iter().map(|&i| all[i]).collect();
    let test: Vec<Sample> = split.test.iter().map(|&i| all[i]).collect();
    let mut fitted: Vec<(&str, Box<dyn Baseline>)> = Vec::new();
    match Linear::fit(&train) {
        Some(l) => fitted.push(("linear regression", Box::new(l))),
        None => eprintln!("linear regression: singular normal equations (a constant feature?)"),
    }
    fitted.push((
        "decision tree (depth 20)",
        Box::new(Tree::fit(&train, 20, 1)),
    ));
    fitted.push((
        "gradient boosting (100 trees of depth 5, rate 0.1)",
        Box::new(Boosted::fit(&train, 100, 5, 0.1)),
    ));
    let off: Vec<&(String, Vec<Sample>)> = sets.iter().skip(1).collect();
    for (name, b) in &fitted {
        for (what, samples) in std::iter::once((format!("30 % of {}", data.display()), &test))
            .chain(off.iter().map(|(w, s)| (w.clone(), s)))
        {
            let pred: Vec<[f64; 4]> = samples.iter().map(|s| b.predict(&s.features())).collect();
            let report = eval::evaluate(samples, &pred)?;
            println!(
                "{}",
                eval::describe(&format!("baseline {name} on {what}"), &report)
            );
        }
    }
    Ok(())
}
