//! tflite-rs firmware: the kinematics model served over a UART line protocol.
//!
//! The application (line protocol, inference) is `tflite_rs::protocol` with
//! `tflite_rs::micro`; this crate only adds a board (chosen by feature, one module each in
//! `board/`), the embedded model and its arena, and the runtime pieces every board shares:
//! stack measurement, the memory report, an allocator that refuses every request and the panic
//! handler.
#![no_std]
#![no_main]

#[cfg(all(feature = "qemu", feature = "apollo3"))]
compile_error!("choose one board: --features qemu or --features apollo3, not both");
#[cfg(not(any(feature = "qemu", feature = "apollo3")))]
compile_error!("choose a board: --features qemu or --features apollo3");

mod board;
mod memory;
mod noheap;

use core::fmt::Write;
use core::mem::MaybeUninit;
use core::ptr::addr_of_mut;

use cortex_m_rt::entry;
use tflite_rs::micro::{Interpreter, Model};
use tflite_rs::protocol::{MicroSolver, Service};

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

/// Validates the embedded model (build.rs already did, with the same code) into `MODEL_VIEW`.
#[inline(never)]
fn load_model(uart: &mut board::Uart) -> &'static EmbeddedModel {
    // SAFETY: called once, from `main`, before any other use of MODEL_VIEW; the only
    // reference ever made to it is this one, shared from here on.
    let view = unsafe { (*addr_of_mut!(MODEL_VIEW)).write(Model::empty()) };
    match view.load(&MODEL.0) {
        Ok(()) => view,
        // build.rs ran this same validation on these same bytes and printed any error in full,
        // so a failure here means the flash image is damaged. Not rendering the error keeps
        // every validation message (several KB of text) out of the firmware.
        Err(_) => board::fail(
            uart,
            format_args!(
                "embedded model {MODEL_NAME} fails validation on the board although build.rs \
                 accepted it: the flash image is damaged; reflash"
            ),
        ),
    }
}

extern "C" {
    /// cortex-m-rt's handler for any exception or interrupt without one of its own.
    fn DefaultHandler();
}

/// The device-specific part of the vector table (cortex-m-rt's `device` feature). The firmware
/// enables no interrupt (UART and timers are polled), so one entry, the default handler, is
/// enough: cortex-m-rt needs at least one, and the generic 240 would cost 956 B of flash.
#[link_section = ".vector_table.interrupts"]
#[no_mangle]
pub static __INTERRUPTS: [unsafe extern "C" fn(); 1] = [DefaultHandler];

/// What `main` serves: the protocol around the embedded model.
type EmbeddedService = Service<MicroSolver<'static, 'static, MODEL_TENSORS, MODEL_OPERATORS>>;

/// The service (line buffer, interpreter, solver), in `.bss` like the model view: a
/// long-lived value on `main`'s frame would add its size to every stack frame below it.
static mut SERVICE: MaybeUninit<EmbeddedService> = MaybeUninit::uninit();

/// Start-up after [`load_model`]: builds the interpreter and the service into `SERVICE`. Out
/// of line, so its frame and `load_model`'s never add up, and both are gone before serving.
#[inline(never)]
// The `&'static mut` is SERVICE's, not borrowed from `model` or `uart`.
#[allow(clippy::mut_from_ref)]
fn start(model: &'static EmbeddedModel, uart: &mut board::Uart) -> &'static mut EmbeddedService {
    // SAFETY: `start` runs once, from `main`, so this is the only reference to ARENA ever made.
    let arena: &'static mut [u8] = unsafe { &mut (*addr_of_mut!(ARENA)).0 };
    let interpreter = match Interpreter::new(model, arena) {
        Ok(interpreter) => interpreter,
        // build.rs built this same interpreter and solver on these bytes (and printed any
        // error in full), so these failures, too, mean a damaged image; no messages kept.
        Err(_) => board::fail(
            uart,
            format_args!("interpreter: refused although build.rs accepted it; reflash"),
        ),
    };
    let solver = match MicroSolver::new(interpreter, MODEL_NAME) {
        Ok(solver) => solver,
        Err(_) => board::fail(
            uart,
            format_args!("model {MODEL_NAME}: refused although build.rs accepted it; reflash"),
        ),
    };
    // `bench ik` (the measurement's analytic-IK floor) only in builds that ask for it.
    #[cfg(feature = "ik-bench")]
    let service = Service::new(solver);
    #[cfg(not(feature = "ik-bench"))]
    let service = Service::without_ik_bench(solver);
    // SAFETY: `start` runs once, from `main`, before any other use of SERVICE; the only
    // reference ever made to it is this one, which `main` keeps.
    unsafe { (*addr_of_mut!(SERVICE)).write(service) }
}

/// The `ready` line (out of line: its formatting is not on `main`'s frame while serving).
#[inline(never)]
fn announce(uart: &mut board::Uart, calibration: board::Calibration<'_>) {
    let _ = writeln!(
        uart,
        "ready board={} model={MODEL_NAME} {}",
        env!("FIRMWARE_BOARD"),
        calibration
    );
}

#[entry]
fn main() -> ! {
    let (mut uart, mut platform) = board::init();
    let model = load_model(&mut uart);
    let service = start(model, &mut uart);
    memory::start_up_done();

    announce(&mut uart, board::Calibration(&platform));
    loop {
        let byte = uart.read_byte();
        // A failed UART write has nowhere to be reported; the next line starts afresh.
        let _ = service.feed(byte, &mut platform, &mut uart);
    }
}
