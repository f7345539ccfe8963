//! The interpreter's contract: the arena size is known up front and any slice of that size
//! works, whatever its alignment; a smaller one is refused at `new` with both numbers; the
//! model bytes need no alignment; typed access checks types and indices; the planner reuses
//! memory; and the hand-written reader agrees with the planus-generated one on every fixture.

use std::path::{Path, PathBuf};

use planus::ReadAsRoot;
use tflite_rs::micro::{ElementType, Interpreter, InterpreterError, Model};
use tflite_rs::schema;

fn fixture(name: &str) -> Vec<u8> {
    std::fs::read(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("fixtures/models")
            .join(name),
    )
    .unwrap()
}

fn all_fixtures() -> Vec<PathBuf> {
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
    out
}

fn run_once(model: &Model<'_>, arena: &mut [u8]) -> Vec<f32> {
    let mut interp = Interpreter::new(model, arena).unwrap();
    for (i, v) in interp.input_f32_mut(0).unwrap().iter_mut().enumerate() {
        *v = 0.5 + i as f32;
    }
    interp.invoke().unwrap();
    interp.output_f32(0).unwrap().to_vec()
}

#[test]
fn any_alignment_of_arena_and_model_gives_the_same_result() {
    let bytes = fixture("official/kinematics_float32.tflite");
    let model = Model::from_bytes(&bytes).unwrap();
    let size = model.arena_size();
    let mut big = vec![0u8; size + 16];
    let want = run_once(&model, &mut big[..size]);
    for shift in 1..8 {
        assert_eq!(
            run_once(&model, &mut big[shift..shift + size]),
            want,
            "arena at +{shift}"
        );
    }
    // The model bytes at every offset mod 8: constants are read with unaligned loads.
    let mut shifted = vec![0u8; bytes.len() + 8];
    for shift in 1..8 {
        shifted[shift..shift + bytes.len()].copy_from_slice(&bytes);
        let m = Model::from_bytes(&shifted[shift..shift + bytes.len()]).unwrap();
        let mut arena = vec![0u8; m.arena_size()];
        assert_eq!(run_once(&m, &mut arena), want, "model at +{shift}");
    }
}

#[test]
fn small_arena_is_refused_at_new_with_both_numbers() {
    let bytes = fixture("official/kinematics_float32.tflite");
    let model = Model::from_bytes(&bytes).unwrap();
    let layout = model.arena_layout();
    assert_eq!(
        model.arena_size(),
        layout.planned + layout.persistent + layout.alignment_slack
    );
    let mut arena = vec![0u8; model.arena_size()];
    // Aligned start: the slack is not needed, one byte less than the plan is.
    let start = arena.as_ptr().align_offset(4);
    let plan = layout.planned + layout.persistent;
    let short = &mut arena[start..start + plan - 1];
    match Interpreter::new(&model, short) {
        Err(InterpreterError::ArenaTooSmall { needed, given }) => {
            assert_eq!((needed, given), (plan, plan - 1));
        }
        other => panic!("{other:?}"),
    }
    let e = Interpreter::new(&model, &mut []).unwrap_err();
    assert!(
        e.to_string()
            .starts_with("arena too small: the model needs"),
        "{e}"
    );
}

#[test]
fn typed_access_checks_type_and_index() {
    let bytes = fixture("official/kinematics_int8_io.tflite");
    let model = Model::from_bytes(&bytes).unwrap();
    let mut arena = vec![0u8; model.arena_size()];
    let mut interp = Interpreter::new(&model, &mut arena).unwrap();
    assert!(matches!(
        interp.input_f32_mut(0),
        Err(InterpreterError::WrongType {
            expected: ElementType::F32,
            found: ElementType::I8,
            ..
        })
    ));
    assert_eq!(interp.input_i8_mut(0).unwrap().len(), 6);
    assert_eq!(interp.output_i8(0).unwrap().len(), 4);
    assert_eq!(
        interp.input_i8_mut(1).unwrap_err(),
        InterpreterError::NoSuchInput { index: 1, count: 1 }
    );
    assert_eq!(
        interp.output_f32(3).unwrap_err(),
        InterpreterError::NoSuchOutput { index: 3, count: 1 }
    );
}

#[test]
fn planner_reuses_memory_of_dead_tensors() {
    // 6 → 100 → 50 → 5 → 4 in float32: all activations end to end would be
    // (6 + 100 + 50 + 5 + 4) · 4 = 660 bytes; at most the 100- and 50-wide ones live at once.
    let bytes = fixture("official/kinematics_float32.tflite");
    let model = Model::from_bytes(&bytes).unwrap();
    let planned = model.arena_layout().planned;
    assert!(planned < 660, "planned {planned}");
    assert!(
        planned >= 600,
        "the 100- and 50-wide activations are live together: {planned}"
    );
    // No two tensors live at the same time share bytes: checked by running every fixture
    // against LiteRT (tests/interpreter_fixtures.rs); here, the offsets are in range.
    for i in 0..model.tensor_count() {
        let t = model.tensor(i).unwrap();
        if let Some(off) = t.arena_offset() {
            assert!(off + t.byte_size() <= planned);
        }
    }
}

#[test]
fn own_reader_agrees_with_planus_on_every_fixture() {
    let files = all_fixtures();
    assert!(!files.is_empty());
    let mut compared = 0;
    for path in files {
        let bytes = std::fs::read(&path).unwrap();
        let Ok(ours) = Model::from_bytes(&bytes) else {
            continue;
        };
        let theirs = schema::ModelRef::read_as_root(&bytes).unwrap();
        let name = path.display();
        assert_eq!(ours.description(), theirs.description().unwrap(), "{name}");
        let sg = theirs
            .subgraphs()
            .unwrap()
            .unwrap()
            .get(0)
            .unwrap()
            .unwrap();
        let tensors = sg.tensors().unwrap().unwrap();
        assert_eq!(ours.tensor_count(), tensors.len(), "{name}");
        let buffers = theirs.buffers().unwrap().unwrap();
        for (i, t) in tensors.iter().enumerate() {
            let t = t.unwrap();
            let o = ours.tensor(i).unwrap();
            assert_eq!(
                o.name(),
                t.name().unwrap().unwrap_or(""),
                "{name} tensor {i}"
            );
            let shape: Vec<u32> = t
                .shape()
                .unwrap()
                .map(|s| s.iter().map(|d| d as u32).collect())
                .unwrap_or_default();
            assert_eq!(o.shape(), &shape[..], "{name} tensor {i}");
            assert_eq!(o.buffer() as u32, t.buffer().unwrap(), "{name} tensor {i}");
            let type_code = t.type_().unwrap() as i8;
            assert_eq!(
                Some(o.element_type()),
                ElementType::from_code(type_code),
                "{name} tensor {i}"
            );
            let data = buffers
                .get(o.buffer())
                .unwrap()
                .unwrap()
                .data()
                .unwrap()
                .map(|d| d.to_vec())
                .unwrap_or_default();
            assert_eq!(
                o.constant_data().map(|d| d.to_vec()).unwrap_or_default(),
                data,
                "{name} tensor {i} data"
            );
            let q = t.quantization().unwrap();
            let scales: Vec<f32> = q
                .and_then(|q| q.scale().unwrap())
                .map(|s| s.iter().collect())
                .unwrap_or_default();
            let zps: Vec<i64> = q
                .and_then(|q| q.zero_point().unwrap())
                .map(|s| s.iter().collect())
                .unwrap_or_default();
            match o.quantization() {
                Some(oq) => {
                    let os: Vec<f32> = (0..oq.channel_count())
                        .map(|c| oq.channel_scale(c).unwrap())
                        .collect();
                    assert_eq!(os, scales, "{name} tensor {i} scales");
                    let oz: Vec<i64> = (0..zps.len())
                        .map(|c| oq.channel_zero_point(c).unwrap())
                        .collect();
                    assert_eq!(oz, zps, "{name} tensor {i} zero points");
                    assert_eq!(
                        oq.quantized_dimension() as i32,
                        q.unwrap().quantized_dimension().unwrap()
                    );
                }
                None => assert!(scales.is_empty(), "{name} tensor {i}"),
            }
        }
        let ops = sg.operators().unwrap().unwrap();
        let codes = theirs.operator_codes().unwrap().unwrap();
        assert_eq!(ours.operator_count(), ops.len());
        for (i, op) in ops.iter().enumerate() {
            let op = op.unwrap();
            let o = ours.operator(i).unwrap();
            let code = codes
                .get(op.opcode_index().unwrap() as usize)
                .unwrap()
                .unwrap();
            let want = (code.deprecated_builtin_code().unwrap() as i32)
                .max(code.builtin_code().unwrap() as i32);
            assert_eq!(o.builtin_code(), want, "{name} op {i}");
            assert_eq!(o.version(), code.version().unwrap(), "{name} op {i}");
            let ins: Vec<i32> = op.inputs().unwrap().unwrap().iter().collect();
            assert_eq!(o.inputs(), &ins[..], "{name} op {i}");
            let outs: Vec<i32> = op.outputs().unwrap().unwrap().iter().collect();
            assert_eq!(vec![o.output() as i32], outs, "{name} op {i}");
        }
        let inputs: Vec<i32> = sg.inputs().unwrap().unwrap().iter().collect();
        let got: Vec<i32> = (0..ours.input_count())
            .map(|i| ours.input(i).unwrap().index() as i32)
            .collect();
        assert_eq!(got, inputs, "{name}");
        compared += 1;
    }
    assert!(compared >= 10, "compared only {compared} fixtures");
}
