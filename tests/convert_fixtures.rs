//! The converter's checked-in outputs are current and byte-identical run to run:
//! fixtures/models/json/*.json (generated here from seeded weights),
//! fixtures/models/ours/kinematics_<mode>.tflite (our converter on the authors' network),
//! and SHA-256 snapshots of every fixture model in every mode.
//!
//! Regenerate the files with `TFLITE_RS_REGEN_FIXTURES=1 cargo test --test convert_fixtures`.

mod convert_support;

use std::fmt::Write as _;
use std::path::Path;

use sha2::{Digest, Sha256};
use tflite_rs::convert::{self, ConvertOptions, IoType, MlpModel, Quantize, PAYLOAD_ALIGN};

use convert_support::{fixture_models, root};

fn regen() -> bool {
    std::env::var_os("TFLITE_RS_REGEN_FIXTURES").is_some()
}

/// Compares `bytes` with the checked-in file, or writes it when regenerating.
fn check_current(path: &Path, bytes: &[u8]) {
    if regen() {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(path, bytes).unwrap();
        return;
    }
    let on_disk = std::fs::read(path).unwrap_or_default();
    assert!(
        on_disk == bytes,
        "{} is stale or missing: run `TFLITE_RS_REGEN_FIXTURES=1 cargo test --test convert_fixtures`",
        path.display()
    );
}

#[test]
fn json_fixtures_are_current_and_parse_back_equal() {
    for (name, model) in fixture_models() {
        let text = model.to_json_string();
        let back = MlpModel::from_json_str(&text).unwrap();
        assert_eq!(back, model, "{name} does not round-trip");
        check_current(
            &root().join(format!("fixtures/models/json/{name}.json")),
            text.as_bytes(),
        );
    }
    // Every activation is covered by some fixture.
    for act in convert::Activation::ALL {
        assert!(
            fixture_models()
                .iter()
                .any(|(_, m)| m.layers.iter().any(|l| l.activation == act)),
            "no fixture uses {act}"
        );
    }
}

/// The modes of fixtures/models/ours/ (file suffix, options).
fn ours_modes() -> Vec<(&'static str, ConvertOptions)> {
    vec![
        ("float32", ConvertOptions::new(Quantize::None)),
        ("int8_weights", ConvertOptions::new(Quantize::Int8Weights)),
        ("float16", ConvertOptions::new(Quantize::Float16)),
        ("int8", ConvertOptions::new(Quantize::Int8)),
    ]
}

#[test]
fn ours_kinematics_fixtures_are_current() {
    let model =
        MlpModel::from_file(&root().join("fixtures/models/kinematics_authors.json")).unwrap();
    let grid = convert::kinematics_grid_rows(&model.inputs).expect("kinematics inputs");
    for (mode, mut opts) in ours_modes() {
        if opts.quantize == Quantize::Int8 {
            // What `tflite-rs convert --quantize int8` does by default.
            opts.calibration = Some(grid.clone());
        }
        let bytes = convert::convert(&model, &opts).unwrap();
        check_current(
            &root().join(format!("fixtures/models/ours/kinematics_{mode}.tflite")),
            &bytes,
        );
    }
}

/// Every fixture × mode, with the options that matter.
fn all_modes(model: &MlpModel) -> Vec<(String, ConvertOptions)> {
    let cal = convert_support::input_rows(model, 64, 99);
    let mut v = Vec::new();
    for q in [
        Quantize::None,
        Quantize::Int8Weights,
        Quantize::Float16,
        Quantize::Int8,
    ] {
        for per_tensor in [false, true] {
            if per_tensor && !matches!(q, Quantize::Int8Weights | Quantize::Int8) {
                continue;
            }
            for io in [IoType::Float, IoType::Int8] {
                if io == IoType::Int8 && q != Quantize::Int8 {
                    continue;
                }
                for fold in [true, false] {
                    let mut o = ConvertOptions::new(q);
                    o.per_tensor = per_tensor;
                    o.io = io;
                    o.fold_scalers = fold;
                    if q == Quantize::Int8 {
                        o.calibration = Some(cal.clone());
                    }
                    let name = format!(
                        "{}{}{}{}",
                        q.mode_name(),
                        if per_tensor { "_per_tensor" } else { "" },
                        if io == IoType::Int8 { "_io" } else { "" },
                        if fold { "" } else { "_nofold" }
                    );
                    v.push((name, o));
                }
            }
        }
    }
    v
}

#[test]
fn converter_output_is_byte_identical_and_its_sha256_is_snapshotted() {
    let mut listing = String::new();
    for (name, model) in fixture_models() {
        for (mode, opts) in all_modes(&model) {
            let a = convert::convert(&model, &opts).unwrap();
            let b = convert::convert(&model.clone(), &opts.clone()).unwrap();
            assert_eq!(a, b, "{name} {mode}: two conversions differ");
            assert_eq!(&a[4..8], b"TFL3");
            assert_eq!(a.len() % PAYLOAD_ALIGN, 0);
            let hex: String = Sha256::digest(&a)
                .iter()
                .map(|x| format!("{x:02x}"))
                .collect();
            let _ = writeln!(listing, "{name:<20} {mode:<32} {:>6} {hex}", a.len());
        }
    }
    insta::assert_snapshot!("converter_sha256", listing);
}
