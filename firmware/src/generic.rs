//! The generic solver: the embedded `.tflite`, validated on the board and run by the
//! micro-interpreter.

use core::mem::MaybeUninit;
use core::ptr::addr_of_mut;

use tflite_rs::micro::{Interpreter, Model};
use tflite_rs::protocol::MicroSolver;

use crate::board;

/// Bytes with the alignment the interpreter wants for the model and the arena.
#[repr(C, align(16))]
pub struct Aligned<T: ?Sized>(pub T);

// ARENA_SIZE, MODEL_TENSORS, MODEL_OPERATORS, MODEL_NAME and MODEL, written by build.rs from
// the model file.
include!(concat!(env!("OUT_DIR"), "/model.rs"));

static mut ARENA: Aligned<[u8; ARENA_SIZE]> = Aligned([0; ARENA_SIZE]);

/// The model view, with room for exactly the embedded model's tensors and operators.
type EmbeddedModel = Model<'static, MODEL_TENSORS, MODEL_OPERATORS>;

/// The validated model view, in `.bss` (uninitialised, so no initial image in flash):
/// `Model::load` fills it in place, so it is never built on the stack and copied.
static mut MODEL_VIEW: MaybeUninit<EmbeddedModel> = MaybeUninit::uninit();

/// What `main` hands from [`prepare`] to [`solver`]: the validated model view.
pub type Prepared = &'static EmbeddedModel;

/// Validates the embedded model (build.rs already did, with the same code) into `MODEL_VIEW`.
/// Called once, from `main`, before `start`: the loader's frames lie directly under `main`'s,
/// not under `start`'s too (which holds the solver it builds).
#[inline(never)]
pub fn prepare(uart: &mut board::Uart) -> Prepared {
    // SAFETY: called once, from `main`, before any other use of MODEL_VIEW; the only
    // reference ever made to it is this one, shared from here on.
    let view = unsafe { (*addr_of_mut!(MODEL_VIEW)).write(Model::empty()) };
    match view.load_unexplained(&MODEL.0) {
        Ok(()) => view,
        // build.rs ran this same validation on these same bytes and printed any error in full,
        // so a failure here means the flash image is damaged. Not rendering the error keeps
        // every validation message (several KB of text) out of the firmware.
        Err(_) => board::fail(
            uart,
            &[
                "embedded model ",
                MODEL_NAME,
                " fails validation on the board although build.rs accepted it: the flash \
                 image is damaged; reflash",
            ],
        ),
    }
}

/// This build's solver type.
pub type EmbeddedSolver = MicroSolver<'static, 'static, MODEL_TENSORS, MODEL_OPERATORS>;

/// The interpreter on the validated model, wrapped for the protocol. Called once, from
/// `start`. Validation ([`prepare`]) and the interpreter's set-up are separate out-of-line
/// calls, so their frames never add up.
pub fn solver(uart: &mut board::Uart, model: Prepared) -> EmbeddedSolver {
    build(model, uart)
}

/// The interpreter and solver on the validated model.
#[inline(never)]
fn build(model: &'static EmbeddedModel, uart: &mut board::Uart) -> EmbeddedSolver {
    // SAFETY: `main` calls `solver` (and so this) once and never returns, so this is the only
    // reference to ARENA ever made.
    let arena: &'static mut [u8] = unsafe { &mut (*addr_of_mut!(ARENA)).0 };
    let interpreter = match Interpreter::new(model, arena) {
        Ok(interpreter) => interpreter,
        // build.rs built this same interpreter and solver on these bytes (and printed any
        // error in full), so these failures, too, mean a damaged image; no messages kept.
        Err(_) => board::fail(
            uart,
            &["interpreter: refused although build.rs accepted it; reflash"],
        ),
    };
    match MicroSolver::new(interpreter, MODEL_NAME) {
        Ok(solver) => solver,
        Err(_) => board::fail(
            uart,
            &[
                "model ",
                MODEL_NAME,
                ": refused although build.rs accepted it; reflash",
            ],
        ),
    }
}
