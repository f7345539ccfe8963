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
use tflite_rs::protocol::Service;

// The model's solver for the protocol: the generic interpreter on the embedded .tflite, or
// (feature `compiled`) the plan build.rs compiled from it. Each gives `prepare` (run first, from
// `main`), `solver` and `MODEL_NAME`.
#[cfg(not(feature = "compiled"))]
mod generic;
#[cfg(not(feature = "compiled"))]
use generic::{prepare, solver, EmbeddedSolver, Prepared, MODEL_NAME};

#[cfg(feature = "compiled")]
mod compiled;
#[cfg(feature = "compiled")]
use compiled::{prepare, solver, EmbeddedSolver, Prepared, MODEL_NAME};

/// `ready board=… model=… <calibration>`, written without `core::fmt` (out of line: not on
/// `main`'s frame while serving).
#[inline(never)]
fn banner(uart: &mut board::Uart, platform: &board::Board) -> core::fmt::Result {
    uart.write_str(concat!("ready board=", env!("FIRMWARE_BOARD"), " model="))?;
    uart.write_str(MODEL_NAME)?;
    uart.write_char(' ')?;
    board::Calibration(platform).write(uart)?;
    uart.write_char('\n')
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

/// What `main` serves: the protocol around this build's solver.
type EmbeddedService = Service<EmbeddedSolver>;

/// The service (line buffer, solver and, in the generic build, the interpreter), in `.bss`: a
/// long-lived value on `main`'s frame would add its size under every frame below it.
static mut SERVICE: MaybeUninit<EmbeddedService> = MaybeUninit::uninit();

/// Start-up: builds the solver and the service into `SERVICE`. Out of line, so its frame is
/// gone before serving.
#[inline(never)]
// The `&'static mut` is SERVICE's, not borrowed from `uart`.
#[allow(clippy::mut_from_ref)]
fn start(uart: &mut board::Uart, prepared: Prepared) -> &'static mut EmbeddedService {
    let solver = solver(uart, prepared);
    // SAFETY: `start` runs once, from `main`, before any other use of SERVICE; the only
    // reference ever made to it is this one, which `main` keeps.
    let slot = unsafe { &mut *addr_of_mut!(SERVICE) };
    // `bench ik` (the measurement's analytic-IK floor) only in builds that ask for it. Built
    // in place: the line buffer is never on this frame.
    #[cfg(feature = "ik-bench")]
    let init = Service::init;
    #[cfg(not(feature = "ik-bench"))]
    let init = Service::init_without_ik_bench;
    init(slot, solver)
}

#[entry]
fn main() -> ! {
    let (mut uart, mut platform) = board::init();
    let prepared = prepare(&mut uart);
    let service = start(&mut uart, prepared);
    memory::start_up_done();

    let _ = banner(&mut uart, &platform);
    loop {
        let byte = uart.read_byte();
        // A failed UART write has nowhere to be reported; the next line starts afresh.
        let _ = service.feed(byte, &mut platform, &mut uart);
    }
}
