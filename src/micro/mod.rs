//! The micro-interpreter: a validated zero-copy model view, a lifetime planner and kernels;
//! `no_std`, no heap.
//!
//! Data flows one way: `&[u8]` → [`Model::from_bytes`] (every index, range, shape, type and
//! operator checked; a kernel chosen per operator; the arena planned) → [`Interpreter::new`]
//! (the caller's arena, nothing else mutable) → [`Interpreter::invoke`] (a straight loop).
//!
//! Constants (weights, biases, scales) are read in place from the model bytes with
//! little-endian loads, so the model needs no particular alignment and is never copied.
//! The arena's start is aligned internally; [`Model::arena_size`] includes that slack.
#![deny(unsafe_code)]

mod flatbuf;
mod interpreter;
mod model;
mod planner;
mod types;

pub mod compile;
pub mod double;
pub mod fixed_point;
pub mod kernels;
pub mod math;
pub mod quant;

pub use interpreter::Interpreter;
pub use model::{
    ArenaLayout, Model, OperatorInfo, Quantization, TensorInfo, ARENA_ALIGN, MAX_OP_INPUTS,
};
pub use types::{
    builtin_name, ElementType, InterpreterError, ModelError, Refused, MAX_GRAPH_IO, MAX_OPERATORS,
    MAX_RANK, MAX_TENSORS, MAX_TENSOR_BYTES,
};
