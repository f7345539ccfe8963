//! `inspect` on every fixture .tflite (official converter, the authors' 2019 file, ours, AI Edge
//! Quantizer's, onnx2tf's, litert-torch's):
//! insta snapshots of the text report, and checks of the report against the file itself.

use std::path::{Path, PathBuf};

use tflite_rs::convert::inspect::{inspect, Arena};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn fixtures() -> Vec<PathBuf> {
    let mut files = Vec::new();
    for dir in [
        "fixtures/models/official",
        "fixtures/models/reference",
        "fixtures/models/ours",
        "fixtures/models/quantizer",
        "fixtures/models/onnx2tf",
        "fixtures/models/litert_torch",
    ] {
        let Ok(entries) = std::fs::read_dir(root().join(dir)) else {
            continue;
        };
        for e in entries {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "tflite") {
                files.push(p);
            }
        }
    }
    files.sort();
    files
}

#[test]
fn inspect_snapshots_of_every_fixture() {
    let files = fixtures();
    assert!(files.len() >= 20, "fixtures missing: {files:?}");
    for path in files {
        let bytes = std::fs::read(&path).unwrap();
        let report = inspect(&bytes).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let dir = path
            .parent()
            .unwrap()
            .file_name()
            .unwrap()
            .to_string_lossy();
        let stem = path.file_stem().unwrap().to_string_lossy();
        insta::assert_snapshot!(format!("inspect_{dir}_{stem}"), report.to_text());
    }
}

#[test]
fn report_accounts_for_every_byte_and_every_tensor() {
    for path in fixtures() {
        let bytes = std::fs::read(&path).unwrap();
        let r = inspect(&bytes).unwrap();
        let name = path.display();
        assert_eq!(r.file_bytes, bytes.len(), "{name}");
        assert_eq!(
            r.sizes.weight_bytes + r.sizes.metadata_bytes + r.sizes.overhead_bytes,
            bytes.len(),
            "{name}"
        );
        // Tensors may share a buffer (TF's converter writes equal constants once: the two
        // int8 scalars of mlp_c_int8), so each buffer's data counts once.
        let mut buffers = std::collections::BTreeSet::new();
        let constant: usize = r
            .tensors
            .iter()
            .filter(|t| buffers.insert(t.buffer))
            .map(|t| t.data_bytes)
            .sum();
        assert!(constant <= r.sizes.weight_bytes, "{name}");
        for t in &r.tensors {
            if t.data_bytes > 0 {
                assert_eq!(t.data_bytes, t.bytes, "{name}: tensor {}", t.index);
            }
        }
        // Every file our interpreter runs gets an arena figure; JSON carries the same data.
        if let Arena::Bytes(n) = r.arena {
            assert!(n > 0, "{name}");
        }
        let json: serde_json::Value = serde_json::from_str(&r.to_json()).unwrap();
        assert_eq!(json["tensors"].as_array().unwrap().len(), r.tensors.len());
    }
}

#[test]
fn our_files_read_as_we_wrote_them() {
    let r = inspect(
        &std::fs::read(root().join("fixtures/models/ours/kinematics_int8.tflite")).unwrap(),
    )
    .unwrap();
    let ops: Vec<&str> = r.operators.iter().map(|o| o.op.as_str()).collect();
    assert_eq!(
        ops,
        [
            "QUANTIZE",
            "FULLY_CONNECTED",
            "FULLY_CONNECTED",
            "FULLY_CONNECTED",
            "FULLY_CONNECTED",
            "DEQUANTIZE"
        ]
    );
    assert_eq!(r.min_runtime_version.as_deref(), Some("1.14.0"));
    let w = &r.tensors[r.operators[1].inputs[1] as usize];
    assert_eq!(
        (w.dtype.as_str(), w.shape.as_slice()),
        ("INT8", &[100, 6][..])
    );
    assert_eq!(w.quantization.as_ref().unwrap().scale.len(), 100);
    let b = &r.tensors[r.operators[1].inputs[2] as usize];
    assert_eq!(b.dtype, "INT32");
    let hybrid = inspect(
        &std::fs::read(root().join("fixtures/models/ours/kinematics_int8_weights.tflite")).unwrap(),
    )
    .unwrap();
    assert!(hybrid.operators.iter().all(|o| o
        .options
        .contains(&("asymmetric_quantize_inputs".to_string(), "true".to_string()))));
}
