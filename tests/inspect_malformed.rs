//! Hostile bytes: every truncation and many corruptions of real files give a report or an
//! error naming what and where, never a panic; the classic failures have specific errors.

use std::path::Path;

use tflite_rs::convert::inspect::{inspect, InspectError};
use tflite_rs::convert::{convert, ConvertOptions, MlpModel, Quantize};

fn file(rel: &str) -> Vec<u8> {
    std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)).unwrap()
}

fn small_model() -> Vec<u8> {
    let m = MlpModel::from_file(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/models/json/all_activations.json"),
    )
    .unwrap();
    let mut o = ConvertOptions::new(Quantize::Int8);
    o.calibration = Some(vec![vec![0.5, -1.0, 2.0, 0.0], vec![-0.5, 1.0, -2.0, 1.0]]);
    convert(&m, &o).unwrap()
}

#[test]
fn every_truncation_is_an_error_not_a_panic() {
    for bytes in [
        small_model(),
        file("fixtures/models/reference/authors_2019_v1.tflite"),
    ] {
        for n in 0..bytes.len() {
            let r = std::panic::catch_unwind(|| inspect(&bytes[..n]));
            let r = r.unwrap_or_else(|_| panic!("panic at truncation {n}"));
            // A prefix may still be a valid FlatBuffer only if nothing it references is cut.
            if let Err(e) = r {
                assert!(!e.to_string().is_empty());
            }
        }
    }
}

#[test]
fn corrupted_bytes_never_panic() {
    let bytes = small_model();
    // Deterministic corruption: every position, a few values.
    for pos in 0..bytes.len() {
        for v in [0x00u8, 0xFF, 0x7F, 0x80] {
            let mut b = bytes.clone();
            b[pos] = v;
            let r = std::panic::catch_unwind(|| inspect(&b).map(|r| r.to_text()));
            assert!(r.is_ok(), "panic with byte {pos} = {v:#x}");
        }
    }
}

#[test]
fn classic_failures_have_specific_errors() {
    let good = small_model();
    assert_eq!(inspect(&good[..5]), Err(InspectError::Truncated { len: 5 }));
    let mut bad = good.clone();
    bad[4..8].copy_from_slice(b"TFL2");
    assert_eq!(
        inspect(&bad).unwrap_err().to_string(),
        "bytes 4..8: file identifier \"TFL2\" is not \"TFL3\" (not a TFLite file)"
    );
    // Root offset pointing past the end.
    let mut bad = good.clone();
    bad[0..4].copy_from_slice(&(good.len() as u32 + 64).to_le_bytes());
    let e = inspect(&bad).unwrap_err();
    assert!(matches!(e, InspectError::Malformed { .. }), "{e}");
    assert!(e.to_string().starts_with("Model (root): "), "{e}");
    // Cut in the middle of the weights: the error names the field, the byte (in decimal) and
    // what is wrong there, in the file's terms rather than the reader's.
    let cut = &good[..good.len() / 2];
    let e = inspect(cut).unwrap_err();
    let text = e.to_string();
    let at = text
        .split("malformed FlatBuffer at byte ")
        .nth(1)
        .and_then(|rest| rest.split(':').next())
        .and_then(|n| n.parse::<usize>().ok())
        .unwrap_or_else(|| panic!("no decimal byte offset: {text}"));
    assert!(at < good.len(), "{text}");
    assert!(
        text.ends_with(": an offset points outside the file"),
        "{text}"
    );
    assert!(!text.contains("In <"), "{text}");
}

/// Re-serialises a file after editing its object tree (planus owned API), for files whose
/// structure is valid but whose references are not.
fn edited(bytes: &[u8], edit: impl FnOnce(&mut tflite_rs::schema::Model)) -> Vec<u8> {
    use planus::ReadAsRoot;
    let mut m: tflite_rs::schema::Model = tflite_rs::schema::ModelRef::read_as_root(bytes)
        .unwrap()
        .try_into()
        .unwrap();
    edit(&mut m);
    let mut b = planus::Builder::new();
    let out = b.finish(&m, None).to_vec();
    // Re-insert the identifier: [root offset + 4]["TFL3"][rest].
    let off = u32::from_le_bytes([out[0], out[1], out[2], out[3]]) + 4;
    let mut v = off.to_le_bytes().to_vec();
    v.extend_from_slice(b"TFL3");
    v.extend_from_slice(&out[4..]);
    v
}

#[test]
fn bad_references_are_named_by_table_and_field() {
    let good = small_model();
    let e = inspect(&edited(&good, |m| {
        m.subgraphs.as_mut().unwrap()[0].operators.as_mut().unwrap()[1].opcode_index = 40;
    }))
    .unwrap_err();
    assert!(
        e.to_string()
            .starts_with("subgraphs[0].operators[1].opcode_index: 40 out of range"),
        "{e}"
    );
    let e = inspect(&edited(&good, |m| {
        m.subgraphs.as_mut().unwrap()[0].operators.as_mut().unwrap()[0].inputs = Some(vec![99]);
    }))
    .unwrap_err();
    assert!(
        e.to_string()
            .starts_with("subgraphs[0].operators[0].inputs[0]: tensor 99 out of range"),
        "{e}"
    );
    let e = inspect(&edited(&good, |m| {
        m.subgraphs.as_mut().unwrap()[0].tensors.as_mut().unwrap()[2].buffer = 1000;
    }))
    .unwrap_err();
    assert!(
        e.to_string()
            .starts_with("subgraphs[0].tensors[2].buffer: 1000 out of range"),
        "{e}"
    );
    // A weight tensor whose buffer is shorter than its shape: a wrong vector length.
    let e = inspect(&edited(&good, |m| {
        let t = &m.subgraphs.as_ref().unwrap()[0].tensors.as_ref().unwrap()[2];
        let buf = t.buffer as usize;
        let data = m.buffers.as_mut().unwrap()[buf].data.as_mut().unwrap();
        data.pop();
    }))
    .unwrap_err();
    assert!(
        e.to_string()
            .contains("subgraphs[0].tensors[2].buffer: buffer ")
            && e.to_string().contains(" needs "),
        "{e}"
    );
    // An operator this schema subset does not name is described, not refused.
    let r = inspect(&edited(&good, |m| {
        let c = &mut m.operator_codes.as_mut().unwrap()[0];
        c.builtin_code = 300;
        c.deprecated_builtin_code = 127;
    }))
    .unwrap();
    assert_eq!(r.operators[0].op, "BUILTIN_300");
    assert!(matches!(
        r.arena,
        tflite_rs::convert::inspect::Arena::Unsupported(_)
    ));
}
