//! No command leaves a truncated output file: outputs are written to a temporary file and
//! renamed (`tflite_rs::io::write_atomic`), so a kill or a failure leaves either the old file
//! or the complete new one.
//!
//! The kill test runs the real binary on a model big enough that a conversion takes a
//! noticeable time, kills it (SIGKILL) at spread-out moments, and checks the output path
//! after each kill against the two allowed states.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Instant;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_tflite-rs"))
}

/// A dense 6 → 400 → 400 → 400 → 4 model.json (~330k weights, a few MB of JSON) with
/// deterministic weights.
fn big_model_json() -> String {
    let widths = [6usize, 400, 400, 400, 4];
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut next = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        ((state >> 40) as f64 / (1u64 << 24) as f64 - 0.5) as f32 * 0.2
    };
    let mut s = String::from(
        r#"{"format": "tflite-rs/mlp@1", "inputs": ["x","y","z","b","d","h"],
        "outputs": ["t0","t1","t2","t3"], "layers": ["#,
    );
    for l in 0..widths.len() - 1 {
        let (fan_in, units) = (widths[l], widths[l + 1]);
        if l > 0 {
            s.push(',');
        }
        let act = if l + 2 == widths.len() {
            "linear"
        } else {
            "relu"
        };
        s.push_str(&format!(
            r#"{{"type": "dense", "units": {units}, "activation": "{act}", "kernel": ["#
        ));
        for i in 0..fan_in {
            if i > 0 {
                s.push(',');
            }
            let row: Vec<String> = (0..units).map(|_| format!("{}", next())).collect();
            s.push('[');
            s.push_str(&row.join(","));
            s.push(']');
        }
        let bias: Vec<String> = (0..units).map(|_| format!("{}", next())).collect();
        s.push_str(&format!(r#"], "bias": [{}]}}"#, bias.join(",")));
    }
    s.push_str("]}");
    s
}

fn convert_cmd(model: &Path, out: &Path) -> Command {
    let mut c = bin();
    c.arg("convert")
        .arg(model)
        .arg("-o")
        .arg(out)
        .args(["--quantize", "int8-weights"])
        .stdout(Stdio::null())
        .stderr(Stdio::null());
    c
}

fn others_in(dir: &Path, keep: &[&Path]) -> Vec<PathBuf> {
    std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| !keep.contains(&p.as_path()))
        .collect()
}

#[test]
fn killed_conversion_never_leaves_a_truncated_output() {
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("big.json");
    std::fs::write(&model, big_model_json()).unwrap();
    let out = dir.path().join("out.tflite");

    // The complete output, and how long a conversion takes here.
    let start = Instant::now();
    let status = convert_cmd(&model, &out).status().unwrap();
    let full = start.elapsed();
    assert!(status.success(), "the big model converts");
    let complete = std::fs::read(&out).unwrap();
    tflite_rs::micro::Model::from_bytes(&complete).expect("the complete output is a model");

    // Kill at moments spread over 0 … 1.1 × the run time (deterministic sequence), each time
    // over an older file: afterwards the path holds the old file or the complete new one.
    let old = b"an older output that must survive an interrupted conversion".to_vec();
    let (mut kept_old, mut finished) = (0, 0);
    let kills = 12u32;
    for k in 0..kills {
        std::fs::write(&out, &old).unwrap();
        let at = full.mul_f64(1.1 * f64::from(k) / f64::from(kills - 1));
        let mut child = convert_cmd(&model, &out).spawn().unwrap();
        std::thread::sleep(at);
        let _ = child.kill(); // SIGKILL: no destructor, no cleanup runs
        let _ = child.wait();
        let now = std::fs::read(&out).unwrap();
        if now == old {
            kept_old += 1;
        } else if now == complete {
            finished += 1;
        } else {
            panic!(
                "kill {k} at {at:?} of {full:?} left {} bytes at the output path ({} complete)",
                now.len(),
                complete.len()
            );
        }
    }
    // Some kills must have landed mid-conversion, or the test proved nothing.
    assert!(
        kept_old > 0,
        "no kill interrupted a conversion ({finished} finished)"
    );
    // A kill can leave the hidden temporary file; never anything at a visible name.
    for p in others_in(dir.path(), &[&model, &out]) {
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        assert!(
            name.starts_with(".out.tflite.") && name.ends_with(".tmp"),
            "unexpected file {name}"
        );
    }
}

#[test]
fn failed_conversion_leaves_the_old_output_and_no_temporary_file() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out.tflite");
    std::fs::write(&out, b"old").unwrap();
    // A model.json that fails validation half-way through its layers.
    let model = dir.path().join("bad.json");
    std::fs::write(
        &model,
        r#"{"format": "tflite-rs/mlp@1", "inputs": ["x"], "outputs": ["y"],
           "layers": [{"type": "dense", "units": 2, "activation": "relu",
                       "kernel": [[1.0, 2.0]], "bias": [0.0, 0.0]},
                      {"type": "dense", "units": 1, "activation": "linear",
                       "kernel": [[1.0], [2.0], [3.0]], "bias": [0.0]}]}"#,
    )
    .unwrap();
    let o = convert_cmd(&model, &out)
        .stderr(Stdio::piped())
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("layers[1].kernel"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert_eq!(std::fs::read(&out).unwrap(), b"old");
    assert_eq!(
        others_in(dir.path(), &[&model, &out]),
        Vec::<PathBuf>::new()
    );
}

#[test]
fn unwritable_output_path_is_an_error_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("m.json");
    std::fs::write(
        &model,
        r#"{"format": "tflite-rs/mlp@1", "inputs": ["x"], "outputs": ["y"],
           "layers": [{"type": "dense", "units": 1, "activation": "linear",
                       "kernel": [[2.0]], "bias": [0.5]}]}"#,
    )
    .unwrap();
    // The output is an existing directory: the rename fails, the directory is untouched.
    let as_dir = dir.path().join("taken");
    std::fs::create_dir(&as_dir).unwrap();
    let o = convert_cmd(&model, &as_dir).output().unwrap();
    assert!(!o.status.success());
    assert!(as_dir.is_dir());
    assert_eq!(std::fs::read_dir(&as_dir).unwrap().count(), 0);
    // The output's directory does not exist.
    let missing = dir.path().join("no/such/dir/out.tflite");
    assert!(!convert_cmd(&model, &missing).status().unwrap().success());
    assert!(!missing.exists());
    assert_eq!(
        others_in(dir.path(), &[&model, &as_dir]),
        Vec::<PathBuf>::new()
    );
}

/// Every place in the source that creates an output file goes through `tflite_rs::io`
/// (or, for the figures that plotters writes itself, a temporary name and a rename).
#[test]
fn no_command_writes_a_file_in_place() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut stack = vec![root.clone()];
    let mut offenders = Vec::new();
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
                continue;
            }
            if p.extension().is_none_or(|x| x != "rs") || p.ends_with("io.rs") {
                continue;
            }
            let text = std::fs::read_to_string(&p).unwrap();
            for (n, line) in text.lines().enumerate() {
                let code = line.split("//").next().unwrap_or("");
                if ["fs::write(", "File::create(", "OpenOptions::new("]
                    .iter()
                    .any(|pat| code.contains(pat))
                {
                    offenders.push(format!("{}:{}: {}", p.display(), n + 1, line.trim()));
                }
            }
        }
    }
    assert!(
        offenders.is_empty(),
        "writes that bypass tflite_rs::io:\n{}",
        offenders.join("\n")
    );
    // The one writer that cannot take a `Write`: plotters' bitmap backend gets a temporary
    // path and the figure is renamed into place.
    let plot = std::fs::read_to_string(root.join("eval/plot.rs")).unwrap_or_default();
    if plot.contains("BitMapBackend::new") {
        assert!(
            plot.contains("std::fs::rename(&tmp, &path)"),
            "figures must be renamed into place"
        );
    }
}
