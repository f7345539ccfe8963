//! tflite-rs: the robot's kinematics, its data set, a TensorFlow Lite converter and a
//! `no_std`, allocation-free micro-interpreter, in one crate.
//!
//! Without the default `std` feature only the embedded parts build: [`kinematics`],
//! [`micro`] and [`protocol`].
#![cfg_attr(not(feature = "std"), no_std)]
#![forbid(unsafe_op_in_unsafe_fn)]

pub mod kinematics;
pub mod micro;
pub mod protocol;

#[cfg(feature = "std")]
pub mod convert;
#[cfg(feature = "std")]
pub mod dataset;
#[cfg(feature = "std")]
pub mod eval;
#[cfg(feature = "std")]
pub mod io;
#[cfg(feature = "std")]
pub mod keras;
#[cfg(feature = "std")]
pub mod schema;
#[cfg(feature = "std")]
pub mod train;
