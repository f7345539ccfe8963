//! Constant data outside the FlatBuffer (`Buffer.offset` / `Buffer.size`, file-relative, as
//! TF's converter writes models over 2 GB or with `_experimental_use_buffer_offset`): the
//! official converter's files rewritten so that every constant lies after the FlatBuffer run
//! in LiteRT and in `tflite_rs::micro` and give the same outputs as the originals, bit for bit;
//! offsets and sizes that point outside the file, or overlap the FlatBuffer, are refused with
//! the buffer named.

mod convert_support;

use std::path::Path;

use convert_support::{litert_batch, micro_outputs, read_owned, root, write_owned};
use tflite_rs::micro::{ElementType, Model, ModelError};

/// `bytes` with every non-empty `Buffer.data` moved after the FlatBuffer (each payload at a
/// 16-byte aligned file offset, `pad` extra bytes between them), `offset`/`size` set.
fn externalised(bytes: &[u8], pad: usize) -> Vec<u8> {
    let mut m = read_owned(bytes);
    let payloads: Vec<(usize, Vec<u8>)> = m
        .buffers
        .iter_mut()
        .flatten()
        .enumerate()
        .filter_map(|(i, b)| match b.data.take() {
            Some(d) if !d.is_empty() => Some((i, d)),
            other => {
                b.data = other;
                None
            }
        })
        .collect();
    assert!(!payloads.is_empty(), "no constant data to move");
    // Placeholders of the final width first, so that the FlatBuffer's length is fixed.
    for (i, d) in &payloads {
        let b = &mut m.buffers.as_mut().unwrap()[*i];
        b.offset = u64::MAX;
        b.size = d.len() as u64;
    }
    let head = write_owned(&m).len();
    let mut at = head.next_multiple_of(16);
    for (i, d) in &payloads {
        m.buffers.as_mut().unwrap()[*i].offset = at as u64;
        at = (at + d.len() + pad).next_multiple_of(16);
    }
    let mut out = write_owned(&m);
    assert_eq!(out.len(), head, "the FlatBuffer changed length");
    for (i, d) in &payloads {
        let start = m.buffers.as_ref().unwrap()[*i].offset as usize;
        out.resize(start, 0);
        out.extend_from_slice(d);
        out.resize(out.len() + pad, 0xA5);
    }
    out
}

fn fixture(name: &str) -> Vec<u8> {
    std::fs::read(Path::new(&root()).join("fixtures/models").join(name)).unwrap()
}

/// Raw input rows for the model's input type (floats, or int8 values).
fn rows_for(bytes: &[u8]) -> Vec<Vec<f64>> {
    let model = Model::from_bytes(bytes).unwrap();
    let input = model.input(0).unwrap();
    let n = input.element_count();
    (0..6)
        .map(|r| {
            (0..n)
                .map(|k| {
                    let t = (r * 31 + k * 17) % 23;
                    match input.element_type() {
                        ElementType::I8 => t as f64 * 11.0 - 128.0,
                        _ => t as f64 * 0.37 - 3.5,
                    }
                })
                .collect()
        })
        .collect()
}

const FIXTURES: [&str; 6] = [
    "official/kinematics_float32.tflite",
    "official/kinematics_float16.tflite",
    "official/kinematics_int8_weights.tflite",
    "official/kinematics_int8.tflite",
    "official/kinematics_int8_io.tflite",
    "reference/authors_2019_v1.tflite",
];

#[test]
fn external_constants_run_as_in_litert_and_as_the_original() {
    let mut jobs = Vec::new();
    let mut ours = Vec::new();
    for name in FIXTURES {
        let original = fixture(name);
        let rows = rows_for(&original);
        let want = micro_outputs(&original, &rows).unwrap();
        for pad in [0, 5] {
            let moved = externalised(&original, pad);
            let got = micro_outputs(&moved, &rows)
                .unwrap_or_else(|e| panic!("{name} (pad {pad}) externalised: {e}"));
            assert_eq!(
                got, want,
                "{name} (pad {pad}): outputs differ from the original"
            );
            jobs.push((moved, rows.clone()));
            ours.push((name, pad, got));
        }
    }
    let runs = litert_batch(&jobs);
    assert_eq!(runs.len(), ours.len());
    // As f32: serde_json's default float parsing is not correctly rounded in the last f64
    // digit, and every output is an f32 (or an int8) value.
    let as_f32 = |rows: &[Vec<f64>]| -> Vec<Vec<f32>> {
        rows.iter()
            .map(|r| r.iter().map(|&v| v as f32).collect())
            .collect()
    };
    for ((name, pad, got), run) in ours.iter().zip(&runs) {
        assert_eq!(
            as_f32(&run.outputs),
            as_f32(got),
            "{name} (pad {pad}): LiteRT and tflite_rs differ on the externalised file"
        );
    }
}

/// The externalised float32 model with the first moved buffer's `offset`/`size` replaced.
fn with_first_external(offset: u64, size: Option<u64>) -> (Vec<u8>, usize) {
    let moved = externalised(&fixture("official/kinematics_float32.tflite"), 0);
    let mut m = read_owned(&moved);
    let buffers = m.buffers.as_mut().unwrap();
    let i = buffers.iter().position(|b| b.offset > 1).unwrap();
    buffers[i].offset = offset;
    if let Some(size) = size {
        buffers[i].size = size;
    }
    let mut out = write_owned(&m);
    // Keep the payloads after the (same-length) FlatBuffer.
    out.extend_from_slice(&moved[out.len()..]);
    assert_eq!(out.len(), moved.len());
    (out, i)
}

#[test]
fn external_ranges_outside_the_file_are_refused_with_the_buffer_named() {
    let len = externalised(&fixture("official/kinematics_float32.tflite"), 0).len();
    for (offset, size) in [
        (len as u64, None),
        (len as u64 - 3, None),
        (u64::MAX - 2, None),
        (16, Some(u64::MAX)),
        (16, Some(len as u64)),
    ] {
        let (bytes, i) = with_first_external(offset, size);
        let result = Model::from_bytes(&bytes).map(|_| ());
        match result {
            Err(e @ ModelError::ExternalBuffer { buffer, .. }) => {
                assert_eq!(buffer, i);
                let text = e.to_string();
                assert!(
                    text.contains(&format!("buffer {i}"))
                        && text.contains("past the end of the file"),
                    "{text}"
                );
            }
            other => panic!("offset {offset}, size {size:?}: {other:?}"),
        }
    }
}

#[test]
fn offset_zero_or_one_means_no_data_as_in_tflite() {
    // "Only valid if > 1": the weights then have no data, which the FC refuses by name.
    for offset in [0, 1] {
        let (bytes, _) = with_first_external(offset, None);
        let e = Model::from_bytes(&bytes).unwrap_err();
        assert!(!matches!(e, ModelError::ExternalBuffer { .. }), "{e:?}");
    }
}

#[test]
fn every_truncation_of_an_externalised_file_is_an_error() {
    let moved = externalised(&fixture("official/kinematics_int8.tflite"), 0);
    let mut errors = 0;
    for n in 0..moved.len() {
        if Model::from_bytes(&moved[..n]).is_err() {
            errors += 1;
        }
    }
    // The last payload ends the file, so every shorter prefix loses data.
    assert_eq!(errors, moved.len());
}

#[test]
fn inspect_reads_external_constants_and_names_a_bad_range() {
    use tflite_rs::convert::inspect::inspect;
    for name in FIXTURES {
        let original = fixture(name);
        let moved = externalised(&original, 5);
        let (a, b) = (inspect(&original).unwrap(), inspect(&moved).unwrap());
        assert_eq!(a.tensors, b.tensors, "{name}");
        assert_eq!(a.operators, b.operators, "{name}");
        assert_eq!(a.sizes.weight_bytes, b.sizes.weight_bytes, "{name}");
        assert_eq!(a.arena, b.arena, "{name}");
        assert_eq!(a.metadata, b.metadata, "{name}");
    }
    let len = externalised(&fixture("official/kinematics_float32.tflite"), 0).len();
    let (bytes, i) = with_first_external(len as u64 - 3, None);
    let text = inspect(&bytes).unwrap_err().to_string();
    assert!(
        text.contains(&format!("buffers[{i}]")) && text.contains("past the end of the file"),
        "{text}"
    );
}
