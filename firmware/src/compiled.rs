//! The compiled solver (feature `compiled`): the plan build.rs wrote with
//! `tflite_rs::micro::compile`, kernel calls in operator order on static buffers. The board
//! carries the model's constant data and the kernels it uses, nothing of the flatbuffer.

use core::fmt::{self, Write};
use core::ptr::addr_of_mut;

use tflite_rs::protocol::{SolveError, Solver};

use crate::board;

/// The generated plan: `Buffers`, `run`, `DESCRIBE`, the constant statics.
#[allow(dead_code, clippy::all)]
mod plan {
    include!(concat!(env!("OUT_DIR"), "/compiled.rs"));
}

// MODEL_NAME, written by build.rs.
include!(concat!(env!("OUT_DIR"), "/model.rs"));

/// The activations and scratch rows, in `.bss`.
static mut BUFFERS: plan::Buffers = plan::Buffers::new();

/// The protocol's solver on the compiled plan.
pub struct CompiledSolver {
    buffers: &'static mut plan::Buffers,
}

impl Solver for CompiledSolver {
    fn solve_into(&mut self, features: &[f32; 6], answer: &mut [f32; 4]) -> Result<(), SolveError> {
        *answer = plan::run(self.buffers, features);
        Ok(())
    }

    fn describe(&self, out: &mut dyn Write) -> fmt::Result {
        out.write_str(plan::DESCRIBE)
    }
}

/// This build's solver type.
pub type EmbeddedSolver = CompiledSolver;

/// Nothing to validate on the board: build.rs compiled the model.
#[derive(Clone, Copy)]
pub struct Prepared;

/// Nothing to do before `start` (the generic build validates its model here).
pub fn prepare(_uart: &mut board::Uart) -> Prepared {
    Prepared
}

/// The compiled plan, wrapped for the protocol. Called once, from `start`.
pub fn solver(_uart: &mut board::Uart, _prepared: Prepared) -> CompiledSolver {
    // SAFETY: `main` calls this once and never returns, so this is the only reference to
    // BUFFERS ever made.
    let buffers = unsafe { &mut *addr_of_mut!(BUFFERS) };
    CompiledSolver { buffers }
}
