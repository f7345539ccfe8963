//! `tflite-rs pipeline [--out DIR]`: data set → training → conversion in every mode →
//! evaluation of each → the firmware's model, with the paper's results table and report.md.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use tflite_rs::convert::{self, ConvertOptions, Quantize};
use tflite_rs::dataset::{self, GridSpec, Sample, SizeRange};
use tflite_rs::eval::{self, Evaluable, OffGridSpec, Report};
use tflite_rs::train::{self, FIRMWARE_WEIGHT_BUDGET};

use super::train::{EpochBars, PresetName, RecipeName};
use super::CliResult;

/// Arguments of `tflite-rs pipeline`.
#[derive(clap::Args, Debug, Clone)]
pub struct Args {
    /// Output directory (data.csv, model.json, the .tflite files, report.md, plots/).
    #[arg(long, value_name = "DIR", default_value = "out")]
    pub out: PathBuf,
    /// Network preset to train.
    #[arg(long, value_enum, default_value_t = PresetName::Accurate)]
    pub preset: PresetName,
    /// Training recipe.
    #[arg(long, value_enum, default_value_t = RecipeName::Default)]
    pub recipe: RecipeName,
    /// Seed of split, initialisation and shuffles.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Epochs (overrides the recipe).
    #[arg(long)]
    pub epochs: Option<usize>,
    /// Hidden layer widths (overrides the preset).
    #[arg(long, value_name = "W,...", value_delimiter = ',')]
    pub hidden: Option<Vec<usize>>,
    /// Frame sizes of the data grid as FROM:TO:STEP (default: the authors' 1:7:0.5).
    #[arg(long, value_name = "FROM:TO:STEP", value_parser = parse_sizes)]
    pub sizes: Option<SizeRange>,
    /// Off-grid targets (between grid points) to evaluate on.
    #[arg(long, default_value_t = 20_000)]
    pub off_grid: usize,
    /// Skip building the firmware with the new model.
    #[arg(long)]
    pub no_firmware: bool,
    /// No plots.
    #[arg(long)]
    pub no_plots: bool,
    /// No progress bars.
    #[arg(long, short = 'q')]
    pub quiet: bool,
}

fn parse_sizes(text: &str) -> Result<SizeRange, String> {
    text.parse::<SizeRange>().map_err(|e| e.to_string())
}

struct Row {
    name: String,
    bytes: Option<usize>,
    mcu: bool,
    test: Report,
    off: Report,
}

/// Runs `tflite-rs pipeline`.
pub fn run(args: Args) -> CliResult {
    let start = Instant::now();
    let out = &args.out;
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let step = |n: usize, what: &str| {
        if !args.quiet {
            eprintln!("[{n}/6 {:>5.1} s] {what}", start.elapsed().as_secs_f64());
        }
    };

    step(1, "data set");
    let mut spec = GridSpec::default();
    if let Some(s) = &args.sizes {
        spec.sizes = s.values();
    }
    let samples = dataset::generate(&spec)?;
    let data_path = out.join("data.csv");
    tflite_rs::io::write_atomic_with(&data_path, |w| dataset::write_csv(&samples, w))
        .map_err(|e| format!("writing {}: {e}", data_path.display()))?;

    step(2, "training");
    let train_args = super::train::Args {
        data: data_path.clone(),
        out: out.join("model.json"),
        recipe: args.recipe,
        preset: args.preset,
        init: None,
        seed: args.seed,
        hidden: args.hidden.clone(),
        activation: None,
        epochs: args.epochs,
        batch_size: None,
        lr: None,
        quiet: args.quiet,
    };
    let recipe = train_args.recipe()?;
    let t0 = Instant::now();
    let trained = train::train(
        &samples,
        &recipe,
        args.seed,
        None,
        &mut EpochBars::new(args.quiet),
    )?;
    let train_secs = t0.elapsed().as_secs_f64();
    let model_path = out.join("model.json");
    tflite_rs::io::write_atomic(&model_path, trained.model.to_json_string().as_bytes())
        .map_err(|e| format!("writing {}: {e}", model_path.display()))?;

    step(
        3,
        "conversion (float32, int8 weights, float16, int8, int16x8)",
    );
    let calibration: Vec<Vec<f32>> = trained
        .split
        .train
        .iter()
        .step_by((trained.split.train.len() / 2000).max(1))
        .map(|&i| samples[i].features().iter().map(|&v| v as f32).collect())
        .collect();
    let mut files = Vec::new();
    // A mode our converter or interpreter cannot do for this network is reported, not
    // fatal: the other rows still count.
    let mut unrunnable: Vec<(String, String)> = Vec::new();
    for q in [
        Quantize::None,
        Quantize::Int8Weights,
        Quantize::Float16,
        Quantize::Int8,
        Quantize::Int16x8,
    ] {
        let mut opts = ConvertOptions::new(q);
        if q.is_calibrated() {
            opts.calibration = Some(calibration.clone());
        }
        let bytes = match convert::convert(&trained.model, &opts) {
            Ok(b) => b,
            Err(e) if q != Quantize::None => {
                unrunnable.push((row_name(q).into(), format!("no file written: {e}")));
                continue;
            }
            Err(e) => return Err(e.into()),
        };
        let path = out.join(format!("model_{}.tflite", q.mode_name()));
        tflite_rs::io::write_atomic(&path, &bytes)
            .map_err(|e| format!("writing {}: {e}", path.display()))?;
        files.push((q, path, bytes));
    }

    step(4, "evaluation (test split and off-grid targets)");
    let test: Vec<Sample> = trained.split.test.iter().map(|&i| samples[i]).collect();
    let off = eval::off_grid(args.off_grid.max(1), args.seed + 1, &OffGridSpec::default());
    let plots = out.join("plots");
    let mut rows = Vec::new();
    let exact = |s: &[Sample]| -> Vec<[f64; 4]> { s.iter().map(|s| s.targets()).collect() };
    rows.push(Row {
        name: "analytic IK (exact reference)".into(),
        bytes: None,
        mcu: true,
        test: eval::evaluate(&test, &exact(&test))?,
        off: eval::evaluate(&off, &exact(&off))?,
    });
    let mut models: Vec<(String, Option<String>, Option<usize>, Evaluable)> = vec![(
        "NN float (model.json, Rust f64 reference)".into(),
        Some("model.json".into()),
        None,
        Evaluable::Json(trained.model.clone()),
    )];
    for (q, path, bytes) in &files {
        models.push((
            row_name(*q).into(),
            path.file_name().map(|f| f.to_string_lossy().into_owned()),
            Some(bytes.len()),
            Evaluable::Tflite {
                bytes: bytes.clone(),
                name: path.display().to_string(),
            },
        ));
    }
    let mut plotted: Vec<String> = Vec::new();
    for (name, file, bytes, m) in models {
        let (pt, po) = match m.predict(&test).and_then(|pt| Ok((pt, m.predict(&off)?))) {
            Ok(p) => p,
            Err(e) => {
                unrunnable.push((name, e.to_string()));
                continue;
            }
        };
        if !args.no_plots {
            let stem = file
                .as_deref()
                .and_then(|f| f.split('.').next())
                .unwrap_or("model")
                .to_string();
            eval::plot::figures(&plots, &stem, &name, &test, &pt)?;
            eval::plot::figures(
                &plots,
                &format!("{stem}-off-grid"),
                &format!("{name}, off-grid"),
                &off,
                &po,
            )?;
            plotted.push(stem);
        }
        rows.push(Row {
            name,
            bytes,
            mcu: true,
            test: eval::evaluate(&test, &pt)?,
            off: eval::evaluate(&off, &po)?,
        });
    }

    step(5, "firmware model");
    let fw_model = out.join("firmware_model.tflite");
    let int8w = files
        .iter()
        .find(|f| f.0 == Quantize::Int8Weights)
        .map(|f| f.2.clone())
        .unwrap_or_default();
    tflite_rs::io::write_atomic(&fw_model, &int8w)
        .map_err(|e| format!("writing {}: {e}", fw_model.display()))?;
    let firmware = if args.no_firmware {
        "skipped (--no-firmware)".to_string()
    } else {
        build_firmware(&fw_model)
    };

    step(6, "report");
    let weights = recipe.kernel_weights(6, 4);
    let mut md = String::new();
    let _ = writeln!(md, "# tflite-rs pipeline report\n");
    let _ = writeln!(
        md,
        "Data: {} rows ({}), split 70/30 by seed {} → {} training / {} test rows. Off-grid: {} random targets between the grid points (seed {}).\n",
        samples.len(),
        data_path.display(),
        args.seed,
        trained.split.train.len(),
        trained.split.test.len(),
        off.len(),
        args.seed + 1
    );
    let _ = writeln!(
        md,
        "Network: {} recipe, hidden {:?} {:?}, {} kernel weights ({} the firmware's {} int8-weight budget); best epoch {} of {}, trained in {:.1} s.\n",
        recipe.name,
        recipe.hidden,
        recipe.activation,
        weights,
        if weights <= FIRMWARE_WEIGHT_BUDGET { "within" } else { "over" },
        FIRMWARE_WEIGHT_BUDGET,
        trained.outcome.best_epoch,
        trained.outcome.history.len(),
        train_secs
    );
    let _ = writeln!(
        md,
        "## The paper's table (test R², standardised targets), with our rows\n"
    );
    let _ = writeln!(md, "| model | θ0 | θ1 | θ2 | θ3 | runs on MCU | file size (bytes) |\n|---|---|---|---|---|---|---|");
    for (name, r2) in [
        ("paper: NN float (GPU)", [0.9985, 0.9972, 0.9990, 0.9989]),
        (
            "paper: NN weight-quantized (MCU)",
            [0.9742, 0.9733, 0.9761, 0.9756],
        ),
    ] {
        let _ = writeln!(
            md,
            "| {name} | {:.4} | {:.4} | {:.4} | {:.4} | yes | |",
            r2[0], r2[1], r2[2], r2[3]
        );
    }
    for r in &rows {
        let _ = writeln!(
            md,
            "| {} | {:.5} | {:.5} | {:.5} | {:.5} | {} | {} |",
            r.name,
            r.test.r2[0],
            r.test.r2[1],
            r.test.r2[2],
            r.test.r2[3],
            if r.mcu { "yes" } else { "no" },
            r.bytes.map(|b| b.to_string()).unwrap_or_default()
        );
    }
    for (title, pick) in [
        ("Test split (held-out grid points)", 0),
        ("Off-grid targets (between the grid points)", 1),
    ] {
        let _ = writeln!(
            md,
            "\n## {title}: every measure\n\n{}",
            eval::MARKDOWN_HEADER
        );
        for r in &rows {
            let rep = if pick == 0 { &r.test } else { &r.off };
            let _ = writeln!(md, "{}", eval::markdown_row(&r.name, rep));
        }
    }
    for (name, why) in &unrunnable {
        let _ = writeln!(md, "\n{name}: not evaluated: {why}");
    }
    let _ = writeln!(
        md,
        "\nEnd-effector errors come from forward kinematics of the predicted rotations; where the four predicted cable lengths cannot meet in a point (negative square-root argument), the root is clamped to 0 and the row counted in \"FK clamped\" and in the errors.\n"
    );
    let _ = writeln!(
        md,
        "## Firmware\n\n{} (int8 weights, {} bytes): {firmware}\n",
        fw_model.display(),
        int8w.len()
    );
    if !args.no_plots {
        let _ = writeln!(md, "## Figures\n");
        for stem in &plotted {
            for kind in ["theta-distribution", "error-vs-theta", "error-histogram"] {
                let _ = writeln!(md, "![{stem} {kind}](plots/{stem}-{kind}.png)");
            }
        }
    }
    let report = out.join("report.md");
    tflite_rs::io::write_atomic(&report, md.as_bytes())
        .map_err(|e| format!("writing {}: {e}", report.display()))?;

    println!("{}", table(&rows));
    for (name, why) in &unrunnable {
        println!("{name}: not evaluated: {why}");
    }
    println!("firmware: {firmware}");
    println!(
        "wrote {} (and data.csv, model.json, model_*.tflite{}) in {:.1} s",
        report.display(),
        if args.no_plots { "" } else { ", plots/" },
        start.elapsed().as_secs_f64()
    );
    Ok(())
}

fn table(rows: &[Row]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:<44} {:>8} {:>8} {:>8} {:>8} {:>9} {:>11} {:>11} {:>8}",
        "model (test R², paper's measure)",
        "θ0",
        "θ1",
        "θ2",
        "θ3",
        "off-grid",
        "EE med mm",
        "EE p99 mm",
        "bytes"
    );
    for r in rows {
        let _ = writeln!(
            s,
            "{:<44} {:>8.5} {:>8.5} {:>8.5} {:>8.5} {:>9.5} {:>11.1} {:>11.1} {:>8}",
            r.name,
            r.test.r2[0],
            r.test.r2[1],
            r.test.r2[2],
            r.test.r2[3],
            r.off.mean_r2(),
            r.off.ee_median_mm,
            r.off.ee_p99_mm,
            r.bytes.map(|b| b.to_string()).unwrap_or_default()
        );
    }
    s
}

/// Builds the Apollo3 firmware with `model` embedded (FIRMWARE_MODEL), when the firmware's
/// sources and the Cortex-M4F target are present; says what happened.
fn build_firmware(model: &Path) -> String {
    // The checkout we run in, else the one this binary was built from.
    let dir = [
        Path::new("firmware").to_path_buf(),
        Path::new(env!("CARGO_MANIFEST_DIR")).join("firmware"),
    ]
    .into_iter()
    .find(|d| d.join("Cargo.toml").exists())
    .unwrap_or_else(|| Path::new("firmware").to_path_buf());
    if !dir.join("Cargo.toml").exists() {
        return format!("not built: no firmware sources at {}", dir.display());
    }
    let installed = std::process::Command::new("rustup")
        .args(["target", "list", "--installed"])
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).contains("thumbv7em-none-eabihf"))
        .unwrap_or(false);
    if !installed {
        return "not built: the thumbv7em-none-eabihf target is not installed (bash .ci/setup installs it)".into();
    }
    let model = model.canonicalize().unwrap_or_else(|_| model.to_path_buf());
    let t = Instant::now();
    let res =
        std::process::Command::new(std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into()))
            .args(["build", "--release", "--features", "apollo3"])
            .current_dir(&dir)
            .env("FIRMWARE_MODEL", &model)
            .env_remove("CARGO_TARGET_DIR")
            .output();
    match res {
        Ok(o) if o.status.success() => format!(
            "built the Apollo3 firmware with it embedded (cargo build --release --features apollo3 in firmware/, FIRMWARE_MODEL={}, {:.0} s)",
            model.display(),
            t.elapsed().as_secs_f64()
        ),
        Ok(o) => {
            let err = String::from_utf8_lossy(&o.stderr);
            let last: Vec<&str> = err.lines().filter(|l| l.contains("error")).take(3).collect();
            format!("firmware build FAILED: {}", last.join(" / "))
        }
        Err(e) => format!("not built: cannot run cargo: {e}"),
    }
}

/// The report's row for a converted file.
fn row_name(q: Quantize) -> &'static str {
    match q {
        Quantize::None => "NN float32 .tflite (our interpreter)",
        Quantize::Int8Weights => "NN int8 weights .tflite (firmware's mode)",
        Quantize::Float16 => "NN float16 .tflite",
        Quantize::Int8 => "NN full int8 .tflite",
        Quantize::Int16x8 => "NN 16x8 .tflite (int16 activations)",
    }
}
