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
