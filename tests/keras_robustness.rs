//! Damaged and foreign files given to the Keras importer: errors, never panics, never a
//! model that does not validate.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;

use tflite_rs::convert::MlpModel;
use tflite_rs::keras::{self, KerasError};

fn fixture(name: &str) -> Vec<u8> {
    std::fs::read(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("fixtures/keras")
            .join(name),
    )
    .unwrap()
}

/// Imports without letting a panic escape: a panic is a test failure with the case named.
fn try_import(bytes: Vec<u8>, case: &str) -> Result<MlpModel, KerasError> {
    match catch_unwind(AssertUnwindSafe(|| keras::import_bytes(bytes))) {
        Ok(r) => r.map(|i| i.model),
        Err(_) => panic!("the importer panicked on {case}"),
    }
}

/// Positions spread over the whole file, denser at the start where the headers are.
fn positions(len: usize, count: usize) -> Vec<usize> {
    let mut p: Vec<usize> = (0..len.min(64)).collect();
    p.extend((0..count).map(|i| i * len / count));
    p.push(len.saturating_sub(1));
    p.sort_unstable();
    p.dedup();
    p
}

const FILES: [&str; 4] = [
    "seq_activations.keras",
    "seq_activations.h5",
    "func_dense.keras",
    "authors_keras2.h5",
];

#[test]
fn truncated_files_are_rejected_or_import_unchanged() {
    for name in FILES {
        let full = fixture(name);
        let whole = try_import(full.clone(), name).unwrap();
        let mut rejected = 0;
        let cuts = positions(full.len(), 150);
        for &cut in &cuts {
            let case = format!("{name} cut to {cut} of {} bytes", full.len());
            match try_import(full[..cut].to_vec(), &case) {
                Err(e) => {
                    rejected += 1;
                    assert!(!e.to_string().is_empty());
                    // Past its superblock a cut HDF5 file is named truncated, with both
                    // lengths, whichever object the cut went through.
                    if name.ends_with(".h5") && cut >= 512 {
                        assert!(
                            matches!(e, KerasError::Truncated { len, end, .. }
                                if len == cut as u64 && end == full.len() as u64),
                            "{case}: {e}"
                        );
                    }
                }
                // A zip reader needs only the members it visits: a cut inside data nobody
                // reads may leave the model whole, never altered. (An HDF5 file is refused
                // whole, as the HDF5 library does, by its superblock's end-of-file address.)
                Ok(m) => {
                    assert!(!name.ends_with(".h5"), "{case}: a cut HDF5 file imported");
                    assert_eq!(m, whole, "{case}: imported a different model");
                }
            }
        }
        assert!(
            rejected * 2 > cuts.len(),
            "{name}: only {rejected} of {} truncations rejected",
            cuts.len()
        );
    }
}

#[test]
fn corrupted_bytes_give_errors_or_a_valid_model_never_a_panic() {
    for name in FILES {
        let full = fixture(name);
        for at in positions(full.len(), 400) {
            for mask in [0xFFu8, 0x01, 0x80] {
                let mut bytes = full.clone();
                bytes[at] ^= mask;
                let case = format!("{name} with byte {at} ^ {mask:#04x}");
                if let Ok(m) = try_import(bytes, &case) {
                    // A flipped weight is still a model; it must be one the converter takes.
                    MlpModel::from_json_str(&m.to_json_string())
                        .unwrap_or_else(|e| panic!("{case}: imported an invalid model: {e}"));
                }
            }
        }
    }
}

#[test]
fn foreign_files_are_named_for_what_they_are() {
    let tflite = std::fs::read(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("fixtures/models/reference/authors_2019_v1.tflite"),
    )
    .unwrap();
    let mut empty_zip = Vec::new();
    zip::ZipWriter::new(std::io::Cursor::new(&mut empty_zip))
        .finish()
        .unwrap();
    let mut weights_only_zip = Vec::new();
    {
        let mut z = zip::ZipWriter::new(std::io::Cursor::new(&mut weights_only_zip));
        z.start_file("model.weights.h5", zip::write::SimpleFileOptions::default())
            .unwrap();
        std::io::Write::write_all(&mut z, b"not hdf5").unwrap();
        z.finish().unwrap();
    }
    let cases: Vec<(&str, Vec<u8>)> = vec![
        ("empty file", Vec::new()),
        (
            "model.json text",
            b"{\"format\": \"tflite-rs/mlp@1\"}".to_vec(),
        ),
        ("a .tflite file", tflite),
        ("an empty zip archive", empty_zip),
        ("a zip without config.json", weights_only_zip),
    ];
    let mut out = String::new();
    for (what, bytes) in cases {
        let e = try_import(bytes, what).expect_err(what);
        out.push_str(&format!("{what}: {e}\n"));
    }
    insta::assert_snapshot!(out);
}
