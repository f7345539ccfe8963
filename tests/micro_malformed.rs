//! Hostile models: every fixture truncated at every offset and with every byte flipped, and
//! targeted corruptions (huge shapes, indices out of range, short buffers, wrong types) made
//! by editing a real model through the planus object API. All must give errors (or, for a
//! flipped weight byte, a model that still runs), never a panic or an out-of-bounds read.

use std::path::{Path, PathBuf};

use convert_support::{read_owned, write_owned};
use tflite_rs::micro::{ElementType, Interpreter, Model, ModelError};
use tflite_rs::schema;

mod convert_support;

fn fixtures() -> Vec<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/models");
    let mut out = Vec::new();
    for sub in ["official", "reference", "ours", "quantizer"] {
        if let Ok(rd) = std::fs::read_dir(root.join(sub)) {
            for e in rd.flatten() {
                if e.path().extension().is_some_and(|x| x == "tflite") {
                    out.push(e.path());
                }
            }
        }
    }
    out.sort();
    assert!(!out.is_empty(), "no fixtures under {}", root.display());
    out
}

/// Loads and, if it loads, runs the model once; any panic fails the test.
fn load_and_run(bytes: &[u8]) -> Result<(), ModelError> {
    let model = Model::from_bytes(bytes)?;
    let mut arena = vec![0u8; model.arena_size()];
    let mut interp = Interpreter::new(&model, &mut arena).expect("arena_size() is enough");
    for i in 0..model.input_count() {
        match model.input(i).unwrap().element_type() {
            ElementType::F32 => interp.input_f32_mut(i).unwrap().fill(0.25),
            ElementType::I8 => interp.input_i8_mut(i).unwrap().fill(-7),
            _ => {}
        }
    }
    interp.invoke().expect("a validated model invokes");
    Ok(())
}

/// Output bytes of output 0 for a fixed input, if the model loads.
fn outputs_of(bytes: &[u8]) -> Result<Vec<u8>, ModelError> {
    let model = Model::from_bytes(bytes)?;
    let mut arena = vec![0u8; model.arena_size()];
    let mut interp = Interpreter::new(&model, &mut arena).expect("arena_size() is enough");
    match model.input(0).unwrap().element_type() {
        ElementType::F32 => interp.input_f32_mut(0).unwrap().fill(0.25),
        ElementType::I8 => interp.input_i8_mut(0).unwrap().fill(-7),
        _ => {}
    }
    interp.invoke().unwrap();
    Ok(interp.output_bytes(0).unwrap().to_vec())
}

#[test]
fn every_truncation_is_an_error() {
    for path in fixtures() {
        let bytes = std::fs::read(&path).unwrap();
        let Ok(full) = outputs_of(&bytes) else {
            continue;
        };
        let mut loaded = 0;
        for len in 0..bytes.len() {
            // A copy, so that reading past `len` would be a real out-of-bounds access.
            let cut = bytes[..len].to_vec();
            if let Ok(out) = outputs_of(&cut) {
                // Only trailing padding nothing points into may go: the model is unchanged.
                assert_eq!(
                    out,
                    full,
                    "{} cut to {len} bytes runs differently",
                    path.display()
                );
                loaded += 1;
            }
        }
        assert!(
            loaded <= 16,
            "{}: {loaded} truncations loaded",
            path.display()
        );
    }
}

#[test]
fn every_flipped_byte_errors_or_runs() {
    let mut errors = 0usize;
    let mut runs = 0usize;
    for path in fixtures() {
        let bytes = std::fs::read(&path).unwrap();
        let mut b = bytes.clone();
        for i in 0..b.len() {
            for mask in [0xFFu8, 0x80] {
                b[i] ^= mask;
                match load_and_run(&b) {
                    Ok(()) => runs += 1,
                    Err(e) => {
                        // Every error renders a message.
                        assert!(!e.to_string().is_empty());
                        errors += 1;
                    }
                }
                b[i] ^= mask;
            }
        }
    }
    assert!(errors > 0 && runs > 0, "errors {errors}, runs {runs}");
}

fn base() -> schema::Model {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures/models/official/kinematics_float32.tflite");
    read_owned(&std::fs::read(path).unwrap())
}

fn edited(f: impl FnOnce(&mut schema::Model)) -> Result<(), ModelError> {
    let mut m = base();
    f(&mut m);
    load_and_run(&write_owned(&m))
}

fn sg(m: &mut schema::Model) -> &mut schema::SubGraph {
    &mut m.subgraphs.as_mut().unwrap()[0]
}

/// Index of the first FULLY_CONNECTED's weights tensor.
fn weights_tensor(m: &mut schema::Model) -> usize {
    sg(m).operators.as_ref().unwrap()[0]
        .inputs
        .as_ref()
        .unwrap()[1] as usize
}

#[test]
fn round_trip_of_the_base_model_runs() {
    assert_eq!(edited(|_| {}), Ok(()));
}

#[test]
fn huge_shape_is_rejected() {
    let r = edited(|m| {
        let w = weights_tensor(m);
        sg(m).tensors.as_mut().unwrap()[w].shape = Some(vec![1 << 30, 1 << 30]);
    });
    assert!(matches!(r, Err(ModelError::TensorTooLarge { .. })), "{r:?}");
    let r = edited(|m| {
        sg(m).tensors.as_mut().unwrap()[0].shape = Some(vec![1, -1]);
    });
    assert!(
        matches!(r, Err(ModelError::BadShape { tensor: 0, .. })),
        "{r:?}"
    );
    let r = edited(|m| {
        sg(m).tensors.as_mut().unwrap()[0].shape = Some(vec![1; 9]);
    });
    assert!(
        matches!(r, Err(ModelError::BadShape { tensor: 0, .. })),
        "{r:?}"
    );
}

#[test]
fn indices_out_of_range_are_rejected() {
    let r = edited(|m| {
        sg(m).operators.as_mut().unwrap()[1]
            .inputs
            .as_mut()
            .unwrap()[0] = 9999
    });
    assert!(
        matches!(
            r,
            Err(ModelError::IndexOutOfRange {
                field: "Operator.inputs",
                owner: 1,
                index: 9999,
                ..
            })
        ),
        "{r:?}"
    );
    let r = edited(|m| sg(m).operators.as_mut().unwrap()[0].outputs = Some(vec![-5]));
    assert!(
        matches!(
            r,
            Err(ModelError::IndexOutOfRange {
                field: "Operator.outputs",
                ..
            })
        ),
        "{r:?}"
    );
    let r = edited(|m| sg(m).operators.as_mut().unwrap()[0].opcode_index = 77);
    assert!(
        matches!(
            r,
            Err(ModelError::IndexOutOfRange {
                field: "Operator.opcode_index",
                ..
            })
        ),
        "{r:?}"
    );
    let r = edited(|m| sg(m).tensors.as_mut().unwrap()[0].buffer = 12345);
    assert!(
        matches!(
            r,
            Err(ModelError::IndexOutOfRange {
                field: "Tensor.buffer",
                owner: 0,
                ..
            })
        ),
        "{r:?}"
    );
    let r = edited(|m| sg(m).inputs = Some(vec![400]));
    assert!(
        matches!(
            r,
            Err(ModelError::IndexOutOfRange {
                field: "SubGraph.inputs",
                ..
            })
        ),
        "{r:?}"
    );
}

#[test]
fn short_buffer_is_rejected() {
    let r = edited(|m| {
        let w = weights_tensor(m);
        let b = sg(m).tensors.as_ref().unwrap()[w].buffer as usize;
        let data = m.buffers.as_mut().unwrap()[b].data.as_mut().unwrap();
        data.truncate(data.len() - 4);
    });
    match r {
        Err(ModelError::BufferSize {
            expected, found, ..
        }) => assert_eq!(found + 4, expected),
        other => panic!("{other:?}"),
    }
}

#[test]
fn wrong_version_identifier_and_types_are_named() {
    assert_eq!(
        edited(|m| m.version = 2),
        Err(ModelError::UnsupportedVersion { found: 2 })
    );
    let mut bytes = write_owned(&base());
    bytes[4..8].copy_from_slice(b"TFL2");
    assert!(
        matches!(Model::from_bytes(&bytes), Err(ModelError::BadIdentifier { found }) if &found == b"TFL2")
    );
    // Weights as INT16 (sizes adjusted): the message names the op, its code and the types.
    let r = edited(|m| {
        let w = weights_tensor(m);
        let t = &mut sg(m).tensors.as_mut().unwrap()[w];
        t.type_ = schema::TensorType::Int16;
        let b = t.buffer as usize;
        let data = m.buffers.as_mut().unwrap()[b].data.as_mut().unwrap();
        data.truncate(data.len() / 2);
    });
    let e = r.unwrap_err();
    assert!(
        matches!(e, ModelError::UnsupportedTypes { op: 0, code: 9, .. }),
        "{e:?}"
    );
    assert_eq!(
        e.to_string(),
        "op 0 (FULLY_CONNECTED = 9): type combination inputs (FLOAT32, INT16, FLOAT32) → FLOAT32 not supported"
    );
    // A type the interpreter does not know (INT4, as AI Edge Quantizer's weight-only int4
    // recipe writes weights) is named as the schema names it, with its code.
    let r = edited(|m| {
        let w = weights_tensor(m);
        sg(m).tensors.as_mut().unwrap()[w].type_ = schema::TensorType::Int4;
    });
    let e = r.unwrap_err();
    let w = weights_tensor(&mut base());
    assert_eq!(
        e,
        ModelError::UnsupportedTensorType {
            tensor: w,
            type_code: 17
        }
    );
    assert_eq!(
        e.to_string(),
        format!("tensor {w}: TensorType INT4 (17) is not supported")
    );
    // An operator we do not implement.
    let r = edited(|m| {
        let codes = m.operator_codes.as_mut().unwrap();
        codes[0].builtin_code = 48;
        codes[0].deprecated_builtin_code = 48;
    });
    let e = r.unwrap_err();
    assert!(
        matches!(e, ModelError::UnsupportedOperator { op: 0, code: 48 }),
        "{e:?}"
    );
    assert_eq!(e.to_string(), "op 0 (TOPK_V2 = 48): operator not supported");
    // Any operator of the schema is named, also those far from what the interpreter runs
    // (the official converter writes LSTM for Keras' LSTM, SHAPE for a rank-3 Dense); codes past the
    // schema's last are not.
    for (code, text) in [
        (16, "op 0 (LSTM = 16): operator not supported"),
        (77, "op 0 (SHAPE = 77): operator not supported"),
        (209, "op 0 (STABLEHLO_CASE = 209): operator not supported"),
        (4000, "op 0 (UNKNOWN = 4000): operator not supported"),
    ] {
        let r = edited(|m| {
            let codes = m.operator_codes.as_mut().unwrap();
            codes[0].builtin_code = code;
            codes[0].deprecated_builtin_code = code.min(127) as i8;
        });
        assert_eq!(r.unwrap_err().to_string(), text);
    }
}

#[test]
fn dataflow_errors_are_named() {
    // Op 1 reads op 2's output before op 2 runs.
    let r = edited(|m| {
        let ops = sg(m).operators.as_mut().unwrap();
        let later = ops[2].outputs.as_ref().unwrap()[0];
        ops[1].inputs.as_mut().unwrap()[0] = later;
    });
    assert!(
        matches!(r, Err(ModelError::Dataflow { op: 1, .. })),
        "{r:?}"
    );
}

/// `load_unexplained` (the board's loader, zero-sized errors) refuses exactly what `load`
/// refuses and builds the same view otherwise: every fixture truncated at many offsets and
/// with bytes flipped.
#[test]
fn load_unexplained_refuses_exactly_what_load_refuses() {
    let (mut refused, mut loaded) = (0, 0);
    for path in fixtures() {
        let bytes = std::fs::read(&path).unwrap();
        let mut variants: Vec<Vec<u8>> = (0..bytes.len())
            .step_by(13)
            .map(|n| bytes[..n].to_vec())
            .collect();
        for at in (0..bytes.len()).step_by(29) {
            let mut v = bytes.clone();
            v[at] ^= 0x5a;
            variants.push(v);
        }
        variants.push(bytes.clone());
        for v in &variants {
            let mut a: Model<'_> = Model::empty();
            let mut b: Model<'_> = Model::empty();
            let (ra, rb) = (a.load(v), b.load_unexplained(v));
            assert_eq!(
                ra.is_err(),
                rb.is_err(),
                "{}: {ra:?} vs {rb:?}",
                path.display()
            );
            if ra.is_ok() {
                loaded += 1;
                assert_eq!(a.arena_size(), b.arena_size(), "{}", path.display());
                assert_eq!(a.tensor_count(), b.tensor_count());
                assert_eq!(a.operator_count(), b.operator_count());
                for i in 0..a.operator_count() {
                    let (x, y) = (a.operator(i).unwrap(), b.operator(i).unwrap());
                    assert_eq!(x.kernel(), y.kernel(), "{}: op {i}", path.display());
                }
            } else {
                refused += 1;
                assert_eq!(b.tensor_count(), 0, "a refused load leaves the view empty");
            }
        }
    }
    assert!(
        refused > 100 && loaded > 10,
        "refused {refused}, loaded {loaded}"
    );
}
