//! The board, chosen by feature. Each board module provides the same few items:
//! `init() -> (Uart, Board)`, a `Uart` (`read_byte` + `core::fmt::Write`), a `Board` that
//! implements `tflite_rs::protocol::Platform`, `Calibration` (its `write` gives the instruction
//! counter's calibration for the start-up banner), `fail` (report and stop) and the panic
//! handler.

#[cfg(feature = "apollo3")]
mod apollo3;
#[cfg(feature = "apollo3")]
#[cfg_attr(feature = "compiled", allow(unused_imports))] // `fail`: the generic solver's
pub use apollo3::{fail, init, Board, Calibration, Uart};

#[cfg(feature = "qemu")]
mod qemu;
#[cfg(feature = "qemu")]
#[cfg_attr(feature = "compiled", allow(unused_imports))] // `fail`: the generic solver's
pub use qemu::{fail, init, Board, Calibration, Uart};

use core::fmt::Write;

/// `error: panic at FILE:LINE:COLUMN`, the firmware's panic report (without the message, so
/// that `core::fmt` stays out of the image).
fn write_panic(out: &mut Uart, info: &core::panic::PanicInfo<'_>) -> core::fmt::Result {
    out.write_str("error: panic")?;
    if let Some(at) = info.location() {
        out.write_str(" at ")?;
        out.write_str(at.file())?;
        for n in [at.line(), at.column()] {
            out.write_char(':')?;
            tflite_rs::protocol::write_u64(out, u64::from(n))?;
        }
    }
    out.write_char('\n')
}

/// `error: ` and the parts of a message, then a newline: each board's `fail` report.
#[cfg_attr(feature = "compiled", allow(dead_code))]
fn write_error(out: &mut Uart, message: &[&str]) -> core::fmt::Result {
    out.write_str("error: ")?;
    for part in message {
        out.write_str(part)?;
    }
    out.write_char('\n')
}
