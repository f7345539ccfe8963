//! Training: gradients against finite differences, determinism (threads included), loss going
//! down, fine-tuning, and the CLI's errors. Small networks on a small grid: seconds, not minutes.

use std::process::Command;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tflite_rs::convert::MlpModel;
use tflite_rs::dataset::{self, GridSpec, Sample};
use tflite_rs::train::{self, net, Hidden, Init, Network, Quiet, Recipe, Rows};

/// 729 rows: frames of 2, 3 and 4 m on each side, the authors' 1 m step.
fn small_grid() -> Vec<Sample> {
    dataset::generate(&GridSpec {
        sizes: vec![2.0, 3.0, 4.0],
        radii: vec![0.008],
        step: 1.0,
    })
    .unwrap()
}

fn tiny_recipe() -> Recipe {
    let mut r = Recipe::default_recipe();
    r.hidden = vec![12, 6];
    r.fit.epochs = 6;
    r.fit.batch_size = 32;
    r.fit.learning_rate = 0.01;
    r
}

/// Loss `Σ (net(x) − y)² · scale` in f64 from an f32 forward pass.
fn loss(net: &Network, x: &[f32], y: &[f32], n: usize, scale: f64) -> f64 {
    let p = net.predict(x, n);
    p.iter()
        .zip(y)
        .map(|(&a, &b)| (f64::from(a) - f64::from(b)).powi(2))
        .sum::<f64>()
        * scale
}

fn check_gradient(hidden: Hidden) {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut net = Network::init(
        &[3, 7, 5, 2],
        hidden,
        Init::HeUniform { bias: 0.2 },
        &mut rng,
    );
    let n = 9;
    let x: Vec<f32> = (0..n * 3).map(|_| net::uniform_pm1(&mut rng)).collect();
    let y: Vec<f32> = (0..n * 2).map(|_| net::uniform_pm1(&mut rng)).collect();
    let scale = 1.0 / (n * 2) as f32;
    let mut kt = Vec::new();
    net.transposed_kernels(&mut kt);
    let mut ws = net::Workspace::new(&net, n);
    let mut grad = vec![0.0; net.params.len()];
    net.gradient(&x, &y, n, scale, &kt, &mut ws, &mut grad);
    let h = 1e-3f32;
    let mut checked = 0;
    for (i, &g) in grad.iter().enumerate() {
        let orig = net.params[i];
        net.params[i] = orig + h;
        let up = loss(&net, &x, &y, n, f64::from(scale));
        net.params[i] = orig - h;
        let down = loss(&net, &x, &y, n, f64::from(scale));
        net.params[i] = orig;
        let numeric = (up - down) / (2.0 * f64::from(h));
        let analytic = f64::from(g);
        // A ReLU kink inside ±h makes the central difference meaningless for that parameter;
        // the bound below is loose enough for f32 rounding and tight enough for any real bug.
        let tol = 2e-3 + 2e-2 * numeric.abs().max(analytic.abs());
        if hidden == Hidden::Relu && (numeric - analytic).abs() > tol {
            continue;
        }
        assert!(
            (numeric - analytic).abs() <= tol,
            "{hidden:?} parameter {i}: analytic {analytic}, finite difference {numeric}"
        );
        checked += 1;
    }
    // Nearly every parameter is away from a kink.
    assert!(
        checked * 10 >= net.params.len() * 9,
        "only {checked} of {} checked",
        net.params.len()
    );
}

#[test]
fn gradient_matches_finite_differences_tanh() {
    check_gradient(Hidden::Tanh);
}

#[test]
fn gradient_matches_finite_differences_relu() {
    check_gradient(Hidden::Relu);
}

#[test]
fn same_seed_gives_identical_model_bytes_on_any_thread_count() {
    let samples = small_grid();
    let recipe = tiny_recipe();
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| train::train(&samples, &recipe, 3, None, &mut Quiet).unwrap())
            .model
            .to_json_string()
    };
    let one = run(1);
    let again = run(1);
    let three = run(3);
    assert_eq!(one, again, "two runs with one seed differ");
    assert_eq!(one, three, "1 thread and 3 threads differ");
    let other = train::train(&samples, &recipe, 4, None, &mut Quiet).unwrap();
    assert_ne!(
        one,
        other.model.to_json_string(),
        "the seed changes nothing"
    );
}

#[test]
fn loss_decreases_and_best_epoch_is_kept() {
    let samples = small_grid();
    let mut recipe = tiny_recipe();
    recipe.fit.epochs = 12;
    let t = train::train(&samples, &recipe, 1, None, &mut Quiet).unwrap();
    let h = &t.outcome.history;
    assert_eq!(h.len(), 12);
    assert!(
        h.last().unwrap().train_loss < 0.5 * h[0].train_loss,
        "train loss {} → {}",
        h[0].train_loss,
        h.last().unwrap().train_loss
    );
    let best = h
        .iter()
        .min_by(|a, b| a.val_loss.total_cmp(&b.val_loss))
        .unwrap();
    assert_eq!(t.outcome.best_epoch, best.epoch);
    assert_eq!(t.outcome.best_val_loss, best.val_loss);
    // The model holds that epoch's parameters: recompute the validation loss from model.json.
    let model = MlpModel::from_json_str(&t.model.to_json_string()).unwrap();
    let (net, i, o) = train::network_from_model(&model).unwrap();
    let (vx, vy) = train::encode(&samples, &t.split.test, i.as_ref(), o.as_ref());
    let val = train::mse(
        &net,
        Rows {
            x: &vx,
            y: &vy,
            n: t.split.test.len(),
        },
    );
    assert!(
        (val - best.val_loss).abs() <= 1e-6 * best.val_loss.max(1e-12),
        "{val} vs {}",
        best.val_loss
    );
}

#[test]
fn model_maps_metres_to_radians() {
    let samples = small_grid();
    let mut recipe = tiny_recipe();
    recipe.fit.epochs = 80;
    let t = train::train(&samples, &recipe, 0, None, &mut Quiet).unwrap();
    assert!(t.model.input_scaler.is_some() && t.model.output_scaler.is_some());
    // The float reference (scalers included) against the analytic rotations: radians, and
    // far better than predicting the mean.
    let mut sse = 0.0;
    let mut sst = 0.0;
    let mean: Vec<f64> = (0..4)
        .map(|c| samples.iter().map(|s| s.targets()[c]).sum::<f64>() / samples.len() as f64)
        .collect();
    for s in &samples {
        let f: Vec<f32> = s.features().iter().map(|&v| v as f32).collect();
        let p = t.model.predict(&f);
        for c in 0..4 {
            sse += (f64::from(p[c]) - s.targets()[c]).powi(2);
            sst += (s.targets()[c] - mean[c]).powi(2);
        }
    }
    assert!(sse < 0.05 * sst, "R² {}", 1.0 - sse / sst);
}

#[test]
fn paper_recipe_has_no_input_scaler() {
    let samples = small_grid();
    let mut recipe = Recipe::paper();
    recipe.hidden = vec![8, 4];
    recipe.fit.epochs = 1;
    let t = train::train(&samples, &recipe, 0, None, &mut Quiet).unwrap();
    assert!(t.model.input_scaler.is_none());
    assert!(t.model.output_scaler.is_some());
    assert_eq!(t.model.layers.len(), 3);
    assert_eq!(t.model.layers[0].kernel.len(), 6);
    assert_eq!(t.model.layers[2].units, 4);
}

#[test]
fn fine_tuning_starts_from_the_given_model_and_improves_it() {
    let samples = small_grid();
    let mut recipe = tiny_recipe();
    recipe.fit.epochs = 3;
    let first = train::train(&samples, &recipe, 5, None, &mut Quiet).unwrap();
    // New data: the robot in larger frames.
    let new = dataset::generate(&GridSpec {
        sizes: vec![2.5, 3.5, 4.5],
        radii: vec![0.008],
        step: 1.0,
    })
    .unwrap();
    let (net0, i0, o0) = train::network_from_model(&first.model).unwrap();
    let split = dataset::split(new.len(), train::TEST_FRACTION, 5);
    let (vx, vy) = train::encode(&new, &split.test, i0.as_ref(), o0.as_ref());
    let before = train::mse(
        &net0,
        Rows {
            x: &vx,
            y: &vy,
            n: split.test.len(),
        },
    );
    recipe.fit.epochs = 8;
    recipe.hidden = vec![99]; // ignored: the architecture comes from the model
    let tuned = train::train(&new, &recipe, 5, Some(&first.model), &mut Quiet).unwrap();
    assert_eq!(
        tuned.model.input_scaler, first.model.input_scaler,
        "scalers are kept"
    );
    assert_eq!(tuned.model.output_scaler, first.model.output_scaler);
    assert_eq!(tuned.model.layers.len(), first.model.layers.len());
    assert_eq!(tuned.model.layers[0].units, 12);
    assert!(
        tuned.outcome.best_val_loss < before,
        "fine-tuning did not improve: {before} → {}",
        tuned.outcome.best_val_loss
    );
}

#[test]
fn bad_inputs_are_errors_not_panics() {
    let samples = small_grid();
    let mut r = tiny_recipe();
    r.hidden = vec![4, 0];
    let e = train::train(&samples, &r, 0, None, &mut Quiet).unwrap_err();
    assert!(e.to_string().contains("width 0"), "{e}");
    let e = train::train(&samples[..3], &tiny_recipe(), 0, None, &mut Quiet).unwrap_err();
    assert!(e.to_string().contains("too few"), "{e}");
    let mut m = train::train(&samples, &tiny_recipe(), 0, None, &mut Quiet)
        .unwrap()
        .model;
    m.layers[0].activation = tflite_rs::convert::Activation::Sigmoid;
    let e = train::train(&samples, &tiny_recipe(), 0, Some(&m), &mut Quiet).unwrap_err();
    assert!(
        e.to_string().contains("layers[0]") && e.to_string().contains("sigmoid"),
        "{e}"
    );
}

fn cli() -> Command {
    Command::new(env!("CARGO_BIN_EXE_tflite-rs"))
}

#[test]
fn cli_trains_writes_model_and_fine_tunes() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data.csv");
    let mut f = std::fs::File::create(&data).unwrap();
    dataset::write_csv(&small_grid(), &mut f).unwrap();
    let model = dir.path().join("m.json");
    let out = cli()
        .args([
            "train", "--quiet", "--hidden", "8,4", "--epochs", "2", "--data",
        ])
        .arg(&data)
        .arg("-o")
        .arg(&model)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let m = MlpModel::from_file(&model).unwrap();
    assert_eq!(
        m.layers.iter().map(|l| l.units).collect::<Vec<_>>(),
        vec![8, 4, 4]
    );
    let tuned = dir.path().join("t.json");
    let out = cli()
        .args(["train", "--quiet", "--epochs", "1", "--data"])
        .arg(&data)
        .arg("--init")
        .arg(&model)
        .arg("-o")
        .arg(&tuned)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(MlpModel::from_file(&tuned).is_ok());
}

#[test]
fn cli_errors_name_the_problem() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("nope.csv");
    let out = cli()
        .args(["train", "--data"])
        .arg(&missing)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("nope.csv"), "{err}");

    let bad = dir.path().join("bad.csv");
    std::fs::write(&bad, "x,y,z,b,d,h,r,theta0,theta1,theta2,theta3\n1,2,3\n").unwrap();
    let out = cli().args(["train", "--data"]).arg(&bad).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("bad.csv:2"), "{err}");

    let out = cli()
        .args(["train", "--hidden", "4,0", "--data"])
        .arg(&bad)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("--hidden"), "{err}");

    let bad_model = dir.path().join("m.json");
    std::fs::write(&bad_model, "{\"format\": 1}").unwrap();
    let data = dir.path().join("data.csv");
    dataset::write_csv(&small_grid(), std::fs::File::create(&data).unwrap()).unwrap();
    let out = cli()
        .args(["train", "--data"])
        .arg(&data)
        .arg("--init")
        .arg(&bad_model)
        .arg("-o")
        .arg(dir.path().join("out.json"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("m.json"), "{err}");
    assert!(
        !dir.path().join("out.json").exists(),
        "no output on failure"
    );
}
