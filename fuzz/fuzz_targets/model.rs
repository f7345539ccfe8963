//! Arbitrary bytes as a `.tflite`: `Model::from_bytes`, every accessor `inspect` uses,
//! `Interpreter::new` in a fixed arena, and `invoke` with inputs taken from the same bytes.
//!
//! The contract under test: any byte string gives a model or an error, never a panic, an
//! out-of-bounds access or a hang; a model that loads runs in an arena of `arena_size()`
//! bytes and refuses a smaller one with `ArenaTooSmall`.
#![no_main]

use libfuzzer_sys::fuzz_target;
use tflite_rs::micro::{Interpreter, InterpreterError, Model};

/// The arena a board would give the interpreter (the firmware's is of this order).
const ARENA: usize = 64 * 1024;

fuzz_target!(|data: &[u8]| {
    let Ok(model) = Model::from_bytes(data) else {
        return;
    };
    // Everything `inspect` / `info` read must be total on a validated model.
    let _ = model.description();
    for i in 0..model.tensor_count() {
        let t = model.tensor(i).expect("tensor(i) for i < tensor_count()");
        let _ = (t.name(), t.shape(), t.element_type(), t.byte_size());
        let _ = (t.is_constant(), t.constant_data(), t.arena_offset());
        if let Some(q) = t.quantization() {
            let _ = (q.scale(), q.zero_point(), q.quantized_dimension());
            for c in 0..q.channel_count() {
                let _ = (q.channel_scale(c), q.channel_zero_point(c));
            }
        }
    }
    assert!(model.tensor(model.tensor_count()).is_none());
    for i in 0..model.operator_count() {
        let op = model
            .operator(i)
            .expect("operator(i) for i < operator_count()");
        let _ = (
            op.name(),
            op.kernel(),
            op.inputs(),
            op.output(),
            op.version(),
        );
    }
    assert!(model.operator(model.operator_count()).is_none());
    for i in 0..model.input_count() {
        assert!(model.input(i).is_some());
    }
    for i in 0..model.output_count() {
        assert!(model.output(i).is_some());
    }
    let layout = model.arena_layout();
    assert_eq!(
        layout.planned + layout.persistent + layout.alignment_slack,
        model.arena_size()
    );

    let mut arena = vec![0u8; ARENA];
    let needed = model.arena_size();
    if needed > ARENA {
        match Interpreter::new(&model, &mut arena) {
            Err(InterpreterError::ArenaTooSmall { .. }) => return,
            other => panic!("arena of {ARENA} < arena_size {needed} accepted: {other:?}"),
        }
    }
    // One byte less than the plan itself can never suffice, whatever the alignment.
    let plan = needed - ARENA_SLACK;
    if plan > 0 {
        match Interpreter::new(&model, &mut arena[..plan - 1]) {
            Err(InterpreterError::ArenaTooSmall { .. }) => {}
            other => panic!("arena of {} < plan {plan} accepted: {other:?}", plan - 1),
        }
    }
    let mut interp = match Interpreter::new(&model, &mut arena[..needed]) {
        Ok(i) => i,
        Err(e) => panic!("arena_size() = {needed} bytes refused: {e:?}"),
    };
    // Inputs from the file's own bytes: NaN, infinities, extremes and all.
    let mut src = data.iter().rev().copied().cycle();
    for i in 0..model.input_count() {
        let buf = interp.input_bytes_mut(i).expect("input i < input_count()");
        for (b, s) in buf.iter_mut().zip(&mut src) {
            *b = s;
        }
    }
    for _ in 0..2 {
        // Kernels chosen at load time may still report an internal error; they may not panic.
        if interp.invoke().is_err() {
            return;
        }
    }
    for i in 0..model.output_count() {
        let _ = interp.output_bytes(i).expect("output i < output_count()");
    }
});

/// Bytes by which an arena may fall short of `arena_size()` and still work (the start
/// alignment slack, used only for unaligned slices).
const ARENA_SLACK: usize = tflite_rs::micro::ARENA_ALIGN - 1;
