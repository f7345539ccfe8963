//! The UART line protocol of the firmware: parse a target line, run the model, format the answer.
//!
//! This is the whole application the boards run; a board only moves bytes and supplies an
//! instruction counter, a stack probe and a memory report ([`Platform`]). Everything here is
//! `no_std`, allocation-free and total: any byte sequence gives a response or nothing, never a
//! panic, so it can be fuzzed on the host as the pure function [`serve_bytes`].
//!
//! Requests, one per line, each ended by `;` or `\n` (a `\r` before it and surrounding blanks are
//! ignored; an empty line gets no answer):
//!
//! | request | answer |
//! |---|---|
//! | `x,y,z,B,D,H` (metres: target, then frame breadth, depth, height) | `t0,t1,t2,t3` drum rotations in radians, shortest round-trip `f32` |
//! | `info` | `info board=… model_bytes=… ops=… input=… output=… arena=… flash=… ram=… stack_peak=… stack_start_up=… stack_serving=…` |
//! | `bench N` | `bench n=N instructions_per_inference=V` (the embedded model, N runs) |
//! | `bench ik N` | `bench ik n=N instructions_per_call=V` (the analytic IK, the floor) |
//!
//! A bad line gets `error: <reason>` and the service goes on with the next line.

use core::fmt::{self, Write};
use core::hint::black_box;
use core::mem::MaybeUninit;
use core::ptr::addr_of_mut;

use crate::kinematics::{Axis, Frame, KinematicsError, Position, Robot, PAPER_DRUM_RADIUS};
use crate::micro::double::widen_f32;
use crate::micro::{
    quant, ElementType, Interpreter, InterpreterError, Model, TensorInfo, MAX_OPERATORS,
    MAX_TENSORS,
};

/// Longest line accepted, in bytes, terminator excluded. A target line with six shortest
/// round-trip `f32` values in plain notation is at most about 80 bytes.
pub const MAX_LINE: usize = 128;

/// The fields of a target line, in order: the target x, y, z and the frame B, D, H (metres).
pub const FIELD_NAMES: [&str; 6] = ["x", "y", "z", "B", "D", "H"];

/// Largest `N` accepted by `bench N` (keeps one measurement well inside a 32-bit timer).
pub const MAX_BENCH_RUNS: u32 = 100_000;

/// The inputs `bench` cycles through: targets inside frames of the authors' grid, so the
/// model sees realistic, non-zero activations (the hybrid kernels shortcut all-zero rows).
pub const BENCH_TARGETS: [[f32; 6]; 4] = [
    [1.0, 1.0, 1.0, 3.0, 3.0, 3.0],
    [0.5, 2.0, 0.5, 1.5, 4.0, 2.0],
    [2.0, 0.5, 1.0, 6.5, 1.0, 2.5],
    [0.25, 1.0, 3.0, 1.0, 2.0, 6.5],
];

/// One complete line out of a [`LineBuffer`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Line<'a> {
    /// The bytes before the terminator (at most [`MAX_LINE`]).
    Text(&'a [u8]),
    /// The line had `length` bytes, more than [`MAX_LINE`]; its bytes were dropped.
    TooLong {
        /// How many bytes the line had (saturating).
        length: usize,
    },
}

/// Accumulates received bytes into a fixed buffer until a `;` or `\n` ends the line.
#[derive(Debug, Clone)]
pub struct LineBuffer {
    bytes: [u8; MAX_LINE],
    len: usize,
    dropped: usize,
}

impl Default for LineBuffer {
    fn default() -> Self {
        Self::new()
    }
}

impl LineBuffer {
    /// An empty buffer.
    pub const fn new() -> Self {
        LineBuffer {
            bytes: [0; MAX_LINE],
            len: 0,
            dropped: 0,
        }
    }

    /// Adds one received byte; returns the line it completes, if it is a terminator.
    pub fn push(&mut self, byte: u8) -> Option<Line<'_>> {
        if byte == b';' || byte == b'\n' {
            let len = self.len;
            let dropped = self.dropped;
            self.len = 0;
            self.dropped = 0;
            return Some(if dropped > 0 {
                Line::TooLong {
                    length: len.saturating_add(dropped),
                }
            } else {
                Line::Text(self.bytes.get(..len).unwrap_or_default())
            });
        }
        match self.bytes.get_mut(self.len) {
            Some(slot) => {
                *slot = byte;
                self.len += 1;
            }
            None => self.dropped = self.dropped.saturating_add(1),
        }
        None
    }
}

/// A parsed target line: the model's six inputs, already checked against the kinematics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Target {
    /// x, y, z, B, D, H as the model receives them (`f32`, metres).
    pub features: [f32; 6],
}

impl Target {
    /// The target position (the `f32` inputs widened exactly to `f64`).
    pub fn position(&self) -> Position {
        let f = self.features;
        Position {
            x: f64::from(f[0]),
            y: f64::from(f[1]),
            z: f64::from(f[2]),
        }
    }
}

/// One request line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Request {
    /// `x,y,z,B,D,H`: solve the inverse kinematics with the model.
    Solve(Target),
    /// `info`: describe the model, the arena and the memory use.
    Info,
    /// `bench N`: run the model N times under the instruction counter.
    Bench {
        /// N.
        runs: u32,
    },
    /// `bench ik N`: run the analytic inverse kinematics N times under the instruction counter.
    BenchIk {
        /// N.
        runs: u32,
    },
}

/// Why a line was refused, or why it could not be answered.
#[derive(Debug, Clone, PartialEq)]
pub enum ProtocolError {
    /// The line had more than `max` bytes.
    LineTooLong {
        /// Its length in bytes.
        length: usize,
        /// [`MAX_LINE`].
        max: usize,
    },
    /// A byte that is not printable ASCII (or tab / carriage return), at a 1-based column.
    NotText {
        /// 1-based column.
        column: usize,
        /// The byte.
        byte: u8,
    },
    /// A word that is not a command (`info`, `bench N`, `bench ik N`).
    UnknownCommand,
    /// `info` followed by something.
    InfoArguments,
    /// A target line without exactly six comma-separated fields.
    FieldCount {
        /// How many fields the line had.
        found: usize,
    },
    /// A field that does not parse as a number.
    NotANumber {
        /// 0-based field index (see [`FIELD_NAMES`]).
        field: usize,
    },
    /// A field with more than [`MAX_SIGNIFICANT_DIGITS`] significant digits.
    TooManyDigits {
        /// 0-based field index (see [`FIELD_NAMES`]).
        field: usize,
    },
    /// A field that parses to infinity or NaN (as `f32`).
    NonFinite {
        /// 0-based field index (see [`FIELD_NAMES`]).
        field: usize,
    },
    /// B, D, H do not make a frame.
    Frame(KinematicsError),
    /// The target is not inside the frame.
    Target(KinematicsError),
    /// `bench` without a valid count.
    BenchRuns,
    /// The board cannot count instructions.
    NoInstructionCounter,
    /// `bench ik N` on a service built without the analytic IK ([`Service::without_ik_bench`]).
    NoIkBench,
    /// The model could not be run or gave an unusable answer.
    Solve(SolveError),
}

impl fmt::Display for ProtocolError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write_error(f, self)
    }
}

/// Writes `v` in decimal. With [`write_error`] and [`write_f32`], the service's answers need
/// no `core::fmt` machinery (formatter, padding, integer tables: about 3 KB on a Cortex-M4).
pub fn write_u64<W: Write + ?Sized>(out: &mut W, v: u64) -> fmt::Result {
    // At most 20 digits, filled from the end. `get_mut` and `get` instead of indexing: the
    // index never leaves the buffer, and no panic path (with its `core::fmt`) is linked.
    let mut digits = [0u8; 20];
    let mut i = digits.len();
    let mut put = |d: u8| {
        i -= 1;
        if let Some(slot) = digits.get_mut(i) {
            *slot = d;
        }
    };
    // Nine digits at a time in 32-bit arithmetic (no 64-bit division per digit).
    let split = |v: u64| {
        let (q, r) = div_rem_u64(v, 1_000_000_000);
        (q, r as u32)
    };
    let (mut high, mut low) = split(v);
    loop {
        let mut n = 0;
        while n < 9 && (low != 0 || high != 0 || n == 0) {
            put(b'0' + (low % 10) as u8);
            low /= 10;
            n += 1;
        }
        if high == 0 {
            break;
        }
        while n < 9 {
            put(b'0');
            n += 1;
        }
        (high, low) = split(high);
    }
    // Digit by digit: no UTF-8 validation (and its 256-byte table) for what is ASCII anyway.
    digits
        .get(i..)
        .unwrap_or_default()
        .iter()
        .try_for_each(|&d| out.write_char(char::from(d)))
}

/// `(n / d, n % d)` (`d` = 0 gives `(u64::MAX, n)`), by shift and subtract: a few dozen bytes
/// of code instead of the 64-bit division routine (about 900 bytes on a Cortex-M4), for the
/// few divisions the protocol and the boards make per answer.
#[inline(never)]
pub fn div_rem_u64(n: u64, d: u64) -> (u64, u64) {
    let (mut q, mut r) = (0u64, 0u64);
    for bit in (0..64).rev() {
        // r < d ≤ 2^64 − 1 before the shift, so r < 2^64 after it if d ≤ 2^63; otherwise the
        // bit shifted out means r ≥ d.
        let carry = r >> 63 == 1;
        r = (r << 1) | ((n >> bit) & 1);
        if carry || r >= d {
            r = r.wrapping_sub(d);
            q |= 1 << bit;
        }
    }
    (q, r)
}

fn write_usize<W: Write + ?Sized>(out: &mut W, v: usize) -> fmt::Result {
    write_u64(out, v as u64)
}

/// Writes `e` as its `Display` shows it (the `Display` impl is this function).
pub fn write_error<W: Write + ?Sized>(f: &mut W, e: &ProtocolError) -> fmt::Result {
    let field = |f: &mut W, field: usize, what: &str| -> fmt::Result {
        f.write_str("field ")?;
        write_usize(f, field + 1)?;
        f.write_str(" (")?;
        f.write_str(field_name(field))?;
        f.write_str(") ")?;
        f.write_str(what)
    };
    match e {
        ProtocolError::LineTooLong { length, max } => {
            f.write_str("line too long: ")?;
            write_usize(f, *length)?;
            f.write_str(" bytes, at most ")?;
            write_usize(f, *max)
        }
        ProtocolError::NotText { column, byte } => {
            const HEX: &[u8; 16] = b"0123456789abcdef";
            f.write_str("byte 0x")?;
            f.write_char(char::from(HEX[usize::from(byte >> 4)]))?;
            f.write_char(char::from(HEX[usize::from(byte & 15)]))?;
            f.write_str(" at column ")?;
            write_usize(f, *column)?;
            f.write_str(" is not printable ASCII")
        }
        ProtocolError::UnknownCommand => {
            f.write_str("unknown command (expected x,y,z,B,D,H or info or bench N or bench ik N)")
        }
        ProtocolError::InfoArguments => f.write_str("info takes no arguments"),
        ProtocolError::FieldCount { found } => {
            f.write_str("expected 6 comma-separated fields x,y,z,B,D,H, found ")?;
            write_usize(f, *found)
        }
        ProtocolError::NotANumber { field: i } => field(f, *i, "is not a number"),
        ProtocolError::TooManyDigits { field: i } => {
            field(f, *i, "has more than ")?;
            write_u64(f, u64::from(MAX_SIGNIFICANT_DIGITS))?;
            f.write_str(" significant digits")
        }
        ProtocolError::NonFinite { field: i } => field(f, *i, "is not a finite f32"),
        ProtocolError::Frame(e) => {
            f.write_str("frame B,D,H: ")?;
            write_kinematics(f, e)
        }
        ProtocolError::Target(e) => {
            f.write_str("target x,y,z: ")?;
            write_kinematics(f, e)
        }
        ProtocolError::BenchRuns => {
            f.write_str("bench needs a run count: bench N or bench ik N, N in 1..=")?;
            write_u64(f, u64::from(MAX_BENCH_RUNS))
        }
        ProtocolError::NoInstructionCounter => {
            f.write_str("bench: this board has no instruction counter")
        }
        ProtocolError::NoIkBench => f.write_str(
            "bench ik: this firmware is built without the analytic IK (feature ik-bench)",
        ),
        ProtocolError::Solve(e) => {
            f.write_str("model: ")?;
            write_solve_error(f, e)
        }
    }
}

/// `x as f32` for an `x` that is an `f32` widened to `f64` (what the kinematics errors of a
/// target line carry: line fields, 0 and B), by moving the bits: exact for those values, and
/// without the general `f64` → `f32` rounding routine (about 300 bytes on a Cortex-M4F).
/// Other values lose their low bits (truncated); infinities and NaN stay what they are.
fn widened_f32(x: f64) -> f32 {
    let bits = x.to_bits();
    let sign = ((bits >> 32) as u32) & 0x8000_0000;
    let biased = ((bits >> 52) & 0x7ff) as i32;
    let fraction = bits & ((1 << 52) - 1);
    let e = biased - 1023 + 127;
    let magnitude = if biased == 0x7ff {
        0x7f80_0000 | ((fraction >> 29) as u32) | u32::from(fraction != 0) << 22
    } else if e >= 0xff {
        0x7f80_0000
    } else if e >= 1 {
        ((e as u32) << 23) | (fraction >> 29) as u32
    } else if biased == 0 || 30 - e >= 64 {
        0
    } else {
        // An f32 subnormal: the significand with its leading one, shifted into place.
        ((fraction | 1 << 52) >> (30 - e)) as u32
    };
    f32::from_bits(sign | magnitude)
}

/// The kinematics errors a target line can cause, worded as `KinematicsError` words them but
/// with the values as the `f32`s they came from (they are widened line fields, 0 or B), so the
/// firmware needs no `f64` formatting.
fn write_kinematics<W: Write + ?Sized>(f: &mut W, e: &KinematicsError) -> fmt::Result {
    let v = |f: &mut W, x: f64| write_f32(f, widened_f32(x));
    let axis = |a: Axis| match a {
        Axis::X => "x",
        Axis::Y => "y",
        Axis::Z => "z",
    };
    match *e {
        KinematicsError::InvalidFrame { axis: a, value } => {
            f.write_str("frame ")?;
            f.write_str(a.frame_dimension())?;
            f.write_str(" must be a positive, finite length in metres, got ")?;
            v(f, value)
        }
        KinematicsError::InvalidDrumRadius { value } => {
            f.write_str("drum radius r must be a positive, finite length in metres, got ")?;
            v(f, value)
        }
        KinematicsError::NonFiniteTarget { axis: a, value } => {
            f.write_str("target ")?;
            f.write_str(axis(a))?;
            f.write_str(" must be a finite number, got ")?;
            v(f, value)
        }
        KinematicsError::TargetOutsideFrame {
            axis: a,
            value,
            min,
            max,
        } => {
            f.write_str("target ")?;
            f.write_str(axis(a))?;
            f.write_str(" = ")?;
            v(f, value)?;
            f.write_str(" m is outside the reachable range [")?;
            v(f, min)?;
            f.write_str(", ")?;
            v(f, max)?;
            f.write_str("] m")
        }
        // Forward kinematics and box bodies: not reachable from a target line.
        _ => f.write_str("the analytic kinematics refused it"),
    }
}

fn field_name(field: usize) -> &'static str {
    FIELD_NAMES.get(field).copied().unwrap_or("?")
}

/// Parses one line (terminator already removed). `Ok(None)` for a blank line.
///
/// Out of line (as are the answers of [`Service::answer`]): its frame and an answer's never
/// add up on a board's stack.
#[inline(never)]
pub fn parse_request(line: &[u8]) -> Result<Option<Request>, ProtocolError> {
    let mut features = [0f32; 6];
    Ok(
        parse_request_into(line, &mut features)?.map(|pending| match pending {
            Pending::Solve => Request::Solve(Target { features }),
            Pending::Info => Request::Info,
            Pending::Bench { runs } => Request::Bench { runs },
            Pending::BenchIk { runs } => Request::BenchIk { runs },
        }),
    )
}

/// [`parse_request`] with a target's features written straight into `features` (on a refusal
/// they are unspecified), inlined into the service's parse: one frame for the parse and its
/// result, and no request value holding a copy of the target.
#[inline(always)]
fn parse_request_into(
    line: &[u8],
    features: &mut [f32; 6],
) -> Result<Option<Pending>, ProtocolError> {
    if let Some(column) = line
        .iter()
        .position(|&b| !(b == b'\t' || b == b'\r' || (0x20..0x7f).contains(&b)))
    {
        return Err(ProtocolError::NotText {
            column: column + 1,
            byte: line[column],
        });
    }
    // Printable ASCII only from here on, so ASCII trimming is all the trimming there is.
    let text = line.trim_ascii();
    let Some(&first) = text.first() else {
        return Ok(None);
    };
    if first.is_ascii_alphabetic() && !text.contains(&b',') {
        return parse_command(text).map(|request| Some(Pending::of(&request)));
    }
    parse_fields_into(text, features).map(|()| Some(Pending::Solve))
}

fn parse_command(text: &[u8]) -> Result<Request, ProtocolError> {
    let mut words = text
        .split(|b| b.is_ascii_whitespace())
        .filter(|w| !w.is_empty());
    let request = match words.next() {
        Some(b"info") => Request::Info,
        Some(b"bench") => {
            let mut word = words.next();
            let ik = word == Some(b"ik");
            if ik {
                word = words.next();
            }
            let runs = word
                .and_then(parse_u32)
                .filter(|n| (1..=MAX_BENCH_RUNS).contains(n))
                .ok_or(ProtocolError::BenchRuns)?;
            if ik {
                Request::BenchIk { runs }
            } else {
                Request::Bench { runs }
            }
        }
        _ => return Err(ProtocolError::UnknownCommand),
    };
    if words.next().is_some() {
        return Err(match request {
            Request::Info => ProtocolError::InfoArguments,
            _ => ProtocolError::BenchRuns,
        });
    }
    Ok(request)
}

/// `[+]digits` as `str::parse::<u32>` reads it; `None` on anything else or on overflow.
fn parse_u32(word: &[u8]) -> Option<u32> {
    let digits = word.strip_prefix(b"+").unwrap_or(word);
    if digits.is_empty() {
        return None;
    }
    digits.iter().try_fold(0u32, |n, &b| {
        let d = b.wrapping_sub(b'0');
        if d > 9 {
            return None;
        }
        n.checked_mul(10)?.checked_add(u32::from(d))
    })
}

/// Parses and checks `x,y,z,B,D,H`: six finite numbers, a valid frame, a target inside it.
pub fn parse_target(text: &str) -> Result<Target, ProtocolError> {
    parse_fields(text.trim().as_bytes())
}

fn parse_fields(text: &[u8]) -> Result<Target, ProtocolError> {
    let mut features = [0f32; 6];
    parse_fields_into(text, &mut features)?;
    Ok(Target { features })
}

// Inline into the request parse: the features are written where they are kept.
#[inline(always)]
fn parse_fields_into(text: &[u8], features: &mut [f32; 6]) -> Result<(), ProtocolError> {
    let found = 1 + text.iter().filter(|&&b| b == b',').count();
    if found != 6 {
        return Err(ProtocolError::FieldCount { found });
    }
    // The fields by position (no iterator state kept across the number parser's frames).
    let mut rest = text;
    for (field, slot) in features.iter_mut().enumerate() {
        let end = rest.iter().position(|&b| b == b',').unwrap_or(rest.len());
        let (word, next) = rest.split_at(end);
        rest = next.get(1..).unwrap_or_default();
        let value = parse_f32_bytes(word.trim_ascii()).map_err(|e| match e {
            NumberError::Syntax => ProtocolError::NotANumber { field },
            NumberError::TooManyDigits => ProtocolError::TooManyDigits { field },
        })?;
        if !value.is_finite() {
            return Err(ProtocolError::NonFinite { field });
        }
        *slot = value;
    }
    check_target(features)
}

/// The analytic robot for a target line's frame (point robot, the paper's drum radius).
fn robot_for(target: &Target) -> Result<Robot, ProtocolError> {
    let f = target.features;
    let frame = Frame::new(f64::from(f[3]), f64::from(f[4]), f64::from(f[5]))
        .map_err(ProtocolError::Frame)?;
    Robot::point(frame, PAPER_DRUM_RADIUS).map_err(ProtocolError::Frame)
}

/// The checks `Frame::new`, `Robot::point` and `Robot::inverse` make of a target line, in
/// their order and with their errors, done on the `f32` fields: widening to `f64` changes no
/// comparison, and the firmware needs no `f64` arithmetic to answer a line (the M4F's FPU is
/// single precision; the error's values are widened from the bits). `tests/protocol.rs` checks
/// the two agree.
#[inline(never)]
fn check_target(features: &[f32; 6]) -> Result<(), ProtocolError> {
    let [x, y, z, b, d, h] = *features;
    for (axis, value) in [(Axis::X, b), (Axis::Y, d), (Axis::Z, h)] {
        if !(value.is_finite() && value > 0.0) {
            return Err(ProtocolError::Frame(KinematicsError::InvalidFrame {
                axis,
                value: widen_f32(value),
            }));
        }
    }
    for (axis, value, max) in [(Axis::X, x, b), (Axis::Y, y, d), (Axis::Z, z, h)] {
        if !value.is_finite() {
            return Err(ProtocolError::Target(KinematicsError::NonFiniteTarget {
                axis,
                value: widen_f32(value),
            }));
        }
        if !(0.0..=max).contains(&value) {
            return Err(ProtocolError::Target(KinematicsError::TargetOutsideFrame {
                axis,
                value: widen_f32(value),
                min: 0.0,
                max: widen_f32(max),
            }));
        }
    }
    Ok(())
}

/// The analytic check of a target line, through `tflite_rs::kinematics` in `f64`: what
/// [`parse_target`]'s own `f32` check must agree with.
#[doc(hidden)]
pub fn check_target_analytic(target: &Target) -> Result<(), ProtocolError> {
    robot_for(target)?
        .inverse(target.position())
        .map(|_| ())
        .map_err(ProtocolError::Target)
}

/// Why the model could not answer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SolveError {
    /// The interpreter failed (its error, rendered by the solver).
    Interpreter,
    /// The model's output `index` is infinite or NaN.
    NonFiniteOutput {
        /// 0-based output element.
        index: usize,
    },
}

impl fmt::Display for SolveError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write_solve_error(f, self)
    }
}

fn write_solve_error<W: Write + ?Sized>(f: &mut W, e: &SolveError) -> fmt::Result {
    match e {
        SolveError::Interpreter => f.write_str("the interpreter failed"),
        SolveError::NonFiniteOutput { index } => {
            f.write_str("output t")?;
            write_usize(f, *index)?;
            f.write_str(" is not finite")
        }
    }
}

/// The model behind the protocol: six inputs in, four drum rotations out.
pub trait Solver {
    /// Runs one inference, writing the four outputs to `answer` (on error its contents are
    /// unspecified). The protocol calls this one: its result fits in registers and the answer
    /// lives in the service, so no frame under the inference holds a copy.
    fn solve_into(&mut self, features: &[f32; 6], answer: &mut [f32; 4]) -> Result<(), SolveError>;
    /// Runs one inference and returns the four outputs.
    fn solve(&mut self, features: &[f32; 6]) -> Result<[f32; 4], SolveError> {
        let mut answer = [0.0; 4];
        self.solve_into(features, &mut answer).map(|()| answer)
    }
    /// Writes the model part of the `info` answer (`key=value` pairs separated by spaces).
    fn describe(&self, out: &mut dyn Write) -> fmt::Result;
}

/// Memory figures a board reports for `info`, in bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MemoryReport {
    /// Flash used: vector table, code, read-only data and the initial values of `.data`.
    pub flash: u32,
    /// Statically allocated RAM: `.data` + `.bss` + `.uninit` (the arena included).
    pub ram_static: u32,
    /// Deepest stack use since reset (stack painting), start-up (model validation) included.
    pub stack_peak: u32,
    /// Deepest stack use during start-up (model validation and set-up), before serving.
    pub stack_start_up: u32,
    /// Deepest stack use since start-up finished: what serving requests needs.
    pub stack_serving: u32,
}

/// What the application needs from the board it runs on.
pub trait Platform {
    /// A short board name for `info`.
    fn name(&self) -> &'static str;
    /// Starts an instruction count: the counter's reading now, for
    /// [`count_since`](Self::count_since); `None` where the board has no instruction counter.
    ///
    /// A reading and a mark (below) instead of a closure to run: the measured work is then
    /// called from the measuring frame itself, with no closure frames under it.
    fn count_start(&mut self) -> Option<u32>;
    /// The calibrated number of instructions executed since `start` (a reading from
    /// [`count_start`](Self::count_start)): timer ticks × instructions per tick.
    fn count_since(&mut self, start: u32) -> u64;
    /// Repaints the free stack below the caller's frame and returns the mark
    /// [`stack_since`](Self::stack_since) measures from; `None` where the board cannot paint
    /// its stack.
    fn stack_mark(&mut self) -> Option<u32>;
    /// The bytes of stack used below `mark` (from [`stack_mark`](Self::stack_mark)) since it
    /// was taken.
    fn stack_since(&mut self, mark: u32) -> u32;
    /// Flash, static RAM and the stack high-water mark so far.
    fn memory(&mut self) -> MemoryReport;
}

/// The `bench ik N` measurement: instructions per call of the analytic IK on `platform`.
pub type IkBench = fn(u32, &mut dyn Platform) -> Result<u64, ProtocolError>;

/// The protocol state: the line buffer and the last measured per-inference stack use.
pub struct Service<S: Solver> {
    solver: S,
    lines: LineBuffer,
    /// The last parsed target line's features: kept here, not in the answering frames, which
    /// are on the stack under every inference.
    target: [f32; 6],
    /// The last answer's four outputs, for the same reason.
    answer: [f32; 4],
    /// Why the last refused line was refused, kept here from the parse to the error line, so
    /// that neither the parse's frame nor a `ProtocolError` is on the stack under the write
    /// (the formatting of a refused target's coordinates is the deepest write there is).
    refused: Option<ProtocolError>,
    inference_stack: Option<u32>,
    ik_bench: Option<IkBench>,
}

/// A line [`Service::parse_line`] refused; the reason is in `Service::refused`.
struct Refused;

/// A parsed request as [`Service`] dispatches it: a target's features are in
/// `Service::target`, so this fits in registers.
#[derive(Clone, Copy)]
enum Pending {
    Solve,
    Info,
    Bench { runs: u32 },
    BenchIk { runs: u32 },
}

impl Pending {
    /// The request's kind (its target, if any, kept elsewhere).
    fn of(request: &Request) -> Pending {
        match *request {
            Request::Solve(_) => Pending::Solve,
            Request::Info => Pending::Info,
            Request::Bench { runs } => Pending::Bench { runs },
            Request::BenchIk { runs } => Pending::BenchIk { runs },
        }
    }
}

impl<S: Solver> Service<S> {
    /// A service around a model, answering every request including `bench ik N`.
    pub fn new(solver: S) -> Self {
        Service {
            ik_bench: Some(bench_ik),
            ..Self::without_ik_bench(solver)
        }
    }

    /// A service that answers `bench ik N` with [`ProtocolError::NoIkBench`]: nothing then
    /// links the `f64` analytic IK (software floating point on a Cortex-M4F, about 5 KB), which
    /// only that measurement needs.
    pub fn without_ik_bench(solver: S) -> Self {
        Service {
            solver,
            lines: LineBuffer::new(),
            target: [0.0; 6],
            answer: [0.0; 4],
            refused: None,
            inference_stack: None,
            ik_bench: None,
        }
    }

    /// [`without_ik_bench`](Self::without_ik_bench) built directly in `slot` (a board's
    /// `static`), field by field: the 128-byte line buffer is cleared where it lives instead of
    /// being built on the start-up stack and copied (which put 140 bytes under the loader).
    pub fn init_without_ik_bench(slot: &mut MaybeUninit<Self>, solver: S) -> &mut Self {
        let p = slot.as_mut_ptr();
        // SAFETY: `p` points to `slot`, valid for writes and aligned for `Self`; each field is
        // written exactly once through a raw pointer (no reference to uninitialised memory is
        // made), so after the seven writes the whole value is initialised.
        unsafe {
            addr_of_mut!((*p).solver).write(solver);
            addr_of_mut!((*p).lines).write(LineBuffer::new());
            addr_of_mut!((*p).target).write([0.0; 6]);
            addr_of_mut!((*p).answer).write([0.0; 4]);
            addr_of_mut!((*p).refused).write(None);
            addr_of_mut!((*p).inference_stack).write(None);
            addr_of_mut!((*p).ik_bench).write(None);
            slot.assume_init_mut()
        }
    }

    /// [`new`](Self::new) built directly in `slot`, as
    /// [`init_without_ik_bench`](Self::init_without_ik_bench).
    pub fn init(slot: &mut MaybeUninit<Self>, solver: S) -> &mut Self {
        let service = Self::init_without_ik_bench(slot, solver);
        service.ik_bench = Some(bench_ik);
        service
    }

    /// The model.
    pub fn solver(&mut self) -> &mut S {
        &mut self.solver
    }

    /// Feeds one received byte; when it ends a line, writes that line's answer to `out`.
    pub fn feed<W: Write + ?Sized>(
        &mut self,
        byte: u8,
        platform: &mut dyn Platform,
        out: &mut W,
    ) -> fmt::Result {
        let length = match self.lines.push(byte) {
            None => return Ok(()),
            Some(Line::TooLong { length }) => return write_too_long(out, length),
            Some(Line::Text(text)) => text.len(),
        };
        self.answer_line(length, platform, out)
    }

    /// Parses and answers the line just completed: the first `length` bytes of the line
    /// buffer. Out of line, so the byte loop that calls [`feed`](Self::feed) keeps a small frame.
    #[inline(never)]
    fn answer_line<W: Write + ?Sized>(
        &mut self,
        length: usize,
        platform: &mut dyn Platform,
        out: &mut W,
    ) -> fmt::Result {
        match self.parse_line(length) {
            Ok(Some(pending)) => self.answer_pending(pending, platform, out),
            Ok(None) => Ok(()),
            Err(Refused) => self.answer_refused(out),
        }
    }

    /// The request in the first `length` bytes of the line buffer (a target's features stored
    /// in `self.target`, a refusal's reason in `self.refused`), so the caller never holds a
    /// `ProtocolError`. Out of line, with the parse inlined: the parse's frame is gone before
    /// the request (or the refusal) is answered.
    #[inline(never)]
    fn parse_line(&mut self, length: usize) -> Result<Option<Pending>, Refused> {
        let Service {
            lines,
            target,
            refused,
            ..
        } = self;
        parse_request_into(lines.bytes.get(..length).unwrap_or_default(), target).map_err(|e| {
            *refused = Some(e);
            Refused
        })
    }

    /// The error line of the refusal [`parse_line`](Self::parse_line) stored.
    #[inline(never)]
    fn answer_refused<W: Write + ?Sized>(&mut self, out: &mut W) -> fmt::Result {
        // Written from where it is (a copy would be in this frame).
        match &self.refused {
            Some(e) => write_error_line(out, e),
            None => Ok(()),
        }
    }

    /// Answers one parsed request.
    pub fn answer<W: Write + ?Sized>(
        &mut self,
        request: Request,
        platform: &mut dyn Platform,
        out: &mut W,
    ) -> fmt::Result {
        if let Request::Solve(target) = &request {
            self.target = target.features;
        }
        self.answer_pending(Pending::of(&request), platform, out)
    }

    /// Answers a parsed request whose target, if any, is in `self.target`.
    #[inline(always)]
    fn answer_pending<W: Write + ?Sized>(
        &mut self,
        pending: Pending,
        platform: &mut dyn Platform,
        out: &mut W,
    ) -> fmt::Result {
        match pending {
            Pending::Solve => self.answer_solve(out),
            Pending::Info => self.info(platform, out),
            Pending::Bench { runs } => self.answer_bench(runs, platform, out),
            Pending::BenchIk { runs } => self.answer_bench_ik(runs, platform, out),
        }
    }

    /// Each kind of request is answered out of line, so that only the frame of the one being
    /// answered is on the stack (the inference under `bench` the deepest).
    #[inline(never)]
    fn answer_solve<W: Write + ?Sized>(&mut self, out: &mut W) -> fmt::Result {
        let Service {
            solver,
            target,
            answer,
            ..
        } = self;
        let solved = solver.solve_into(target, answer).and_then(|()| {
            match answer.iter().position(|v| !v.is_finite()) {
                Some(index) => Err(SolveError::NonFiniteOutput { index }),
                None => Ok(()),
            }
        });
        match solved {
            Ok(()) => write_answer(out, answer),
            Err(e) => write_solve_error_line(out, e),
        }
    }

    #[inline(never)]
    fn answer_bench<W: Write + ?Sized>(
        &mut self,
        runs: u32,
        platform: &mut dyn Platform,
        out: &mut W,
    ) -> fmt::Result {
        // The errors are written out of line, so that no `ProtocolError` (40 bytes) is in
        // this frame, which is on the stack under every benchmarked inference.
        match self.bench_model(runs, platform) {
            Ok(Some(per)) => {
                write_bench(out, "bench n=", runs, " instructions_per_inference=", per)
            }
            Ok(None) => write_error_line(out, &ProtocolError::NoInstructionCounter),
            Err(e) => write_solve_error_line(out, e),
        }
    }

    #[inline(never)]
    fn answer_bench_ik<W: Write + ?Sized>(
        &mut self,
        runs: u32,
        platform: &mut dyn Platform,
        out: &mut W,
    ) -> fmt::Result {
        let result = self
            .ik_bench
            .ok_or(ProtocolError::NoIkBench)
            .and_then(|bench| bench(runs, platform));
        match result {
            Ok(per) => write_bench(out, "bench ik n=", runs, " instructions_per_call=", per),
            Err(e) => write_error_line(out, &e),
        }
    }

    #[inline(never)]
    fn info<W: Write + ?Sized>(&mut self, platform: &mut dyn Platform, out: &mut W) -> fmt::Result {
        let memory = platform.memory();
        out.write_str("info board=")?;
        out.write_str(platform.name())?;
        out.write_char(' ')?;
        self.solver.describe(&mut Adapter(out))?;
        for (key, value) in [
            (" flash=", memory.flash),
            (" ram_static=", memory.ram_static),
            (" stack_peak=", memory.stack_peak),
            (" stack_start_up=", memory.stack_start_up),
            (" stack_serving=", memory.stack_serving),
            (" ram=", memory.ram_static.saturating_add(memory.stack_peak)),
        ] {
            out.write_str(key)?;
            write_u64(out, u64::from(value))?;
        }
        out.write_str(" inference_stack=")?;
        match self.inference_stack {
            Some(bytes) => write_u64(out, u64::from(bytes))?,
            None => out.write_str("unmeasured(run bench)")?,
        }
        out.write_char('\n')
    }

    /// Instructions per inference, `None` without an instruction counter.
    fn bench_model(
        &mut self,
        runs: u32,
        platform: &mut dyn Platform,
    ) -> Result<Option<u64>, SolveError> {
        // One inference outside the counter: it must succeed, and it gives the stack probe.
        // Only its error is kept (the answer is not needed, and this frame is above it).
        let Service {
            solver,
            answer,
            inference_stack,
            ..
        } = self;
        let mark = platform.stack_mark();
        solver.solve_into(black_box(&BENCH_TARGETS[0]), answer)?;
        if let Some(mark) = mark {
            *inference_stack = Some(platform.stack_since(mark));
        }
        Ok(per_call(runs, platform, |i| {
            let features = black_box(&BENCH_TARGETS[i as usize % BENCH_TARGETS.len()]);
            black_box(solver.solve_into(features, answer)).is_ok()
        }))
    }
}

/// `error: <e>` and a newline: the answer to a refused request (out of line: one copy of the
/// error formatting).
#[inline(never)]
fn write_error_line<W: Write + ?Sized>(out: &mut W, e: &ProtocolError) -> fmt::Result {
    out.write_str("error: ")?;
    write_error(out, e)?;
    out.write_char('\n')
}

/// A solved target's answer, `t1,t2,t3,t4` and a newline (out of line: not in the frame
/// under the inference).
#[inline(never)]
fn write_answer<W: Write + ?Sized>(out: &mut W, t: &[f32; 4]) -> fmt::Result {
    for (i, &v) in t.iter().enumerate() {
        if i > 0 {
            out.write_char(',')?;
        }
        write_f32(out, v)?;
    }
    out.write_char('\n')
}

/// `<head><runs><key><per>` and a newline.
fn write_bench<W: Write + ?Sized>(
    out: &mut W,
    head: &str,
    runs: u32,
    key: &str,
    per: u64,
) -> fmt::Result {
    out.write_str(head)?;
    write_u64(out, u64::from(runs))?;
    out.write_str(key)?;
    write_u64(out, per)?;
    out.write_char('\n')
}

/// [`write_error_line`] of [`ProtocolError::LineTooLong`], the error built in this frame, not
/// in the byte loop's.
#[inline(never)]
fn write_too_long<W: Write + ?Sized>(out: &mut W, length: usize) -> fmt::Result {
    let e = ProtocolError::LineTooLong {
        length,
        max: MAX_LINE,
    };
    write_error_line(out, &e)
}

/// [`write_error_line`] of [`ProtocolError::Solve`], the error built in this frame, not the
/// caller's.
#[inline(never)]
fn write_solve_error_line<W: Write + ?Sized>(out: &mut W, e: SolveError) -> fmt::Result {
    write_error_line(out, &ProtocolError::Solve(e))
}

/// Instructions per call of `work`, with the cost of the loop itself (timed with a `work`
/// that only touches the same input) subtracted; `None` without an instruction counter.
fn per_call(runs: u32, platform: &mut dyn Platform, work: impl FnMut(u32) -> bool) -> Option<u64> {
    let loop_only = |i: u32| black_box(&BENCH_TARGETS[i as usize % BENCH_TARGETS.len()])[0] > 0.0;
    let total = time_loop(runs, platform, work)?;
    let overhead = time_loop(runs, platform, loop_only)?;
    Some(per_run(total, overhead, runs))
}

/// `(total − overhead) / runs`, rounded. Out of line: the division's 16-byte result is then
/// not in the frame the timed inferences run under.
#[inline(never)]
fn per_run(total: u64, overhead: u64, runs: u32) -> u64 {
    let runs = u64::from(runs);
    div_rem_u64(total.saturating_sub(overhead) + runs / 2, runs).0
}

/// Instructions for `runs` calls of `f` (the loop included), `None` without a counter.
fn time_loop(
    runs: u32,
    platform: &mut dyn Platform,
    mut f: impl FnMut(u32) -> bool,
) -> Option<u64> {
    let start = platform.count_start()?;
    for i in 0..runs {
        black_box(f(black_box(i)));
    }
    Some(platform.count_since(start))
}

fn bench_ik(runs: u32, platform: &mut dyn Platform) -> Result<u64, ProtocolError> {
    let mut robots = [None; BENCH_TARGETS.len()];
    for (slot, features) in robots.iter_mut().zip(BENCH_TARGETS.iter()) {
        *slot = Some((
            robot_for(&Target {
                features: *features,
            })?,
            *features,
        ));
    }
    per_call(runs, platform, |i| {
        match black_box(&robots[i as usize % robots.len()]) {
            Some((robot, f)) => robot
                .inverse(Position {
                    x: f64::from(f[0]),
                    y: f64::from(f[1]),
                    z: f64::from(f[2]),
                })
                .is_ok(),
            None => false,
        }
    })
    .ok_or(ProtocolError::NoInstructionCounter)
}

/// `&mut W` as a `dyn Write` for `W: ?Sized`.
struct Adapter<'w, W: Write + ?Sized>(&'w mut W);

impl<W: Write + ?Sized> Write for Adapter<'_, W> {
    fn write_str(&mut self, s: &str) -> fmt::Result {
        self.0.write_str(s)
    }
}

/// Feeds every byte of `input` to `service` and writes all answers to `out`: the protocol as a
/// pure function from bytes to response text (the fuzzing entry point).
pub fn serve_bytes<S: Solver, W: Write + ?Sized>(
    service: &mut Service<S>,
    input: &[u8],
    platform: &mut dyn Platform,
    out: &mut W,
) -> fmt::Result {
    for &byte in input {
        service.feed(byte, platform, out)?;
    }
    Ok(())
}

/// How the solver moves values in and out of one model tensor.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Io {
    /// `f32` elements, copied.
    F32,
    /// `i8` elements: quantized on the way in, dequantized on the way out.
    I8 { scale: f32, zero_point: i32 },
    /// `i16` elements (a 16x8 file with int16 I/O), the same.
    #[cfg(feature = "int16")]
    I16 { scale: f32, zero_point: i32 },
    /// `u8` elements (a file converted with `inference_input_type = tf.uint8`, whose
    /// requantizations come with `elementwise`), the same.
    #[cfg(feature = "elementwise")]
    U8 { scale: f32, zero_point: i32 },
}

/// Why a model cannot serve the protocol.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SetupError {
    /// The model does not have exactly one input and one output.
    GraphIo {
        /// Its inputs.
        inputs: usize,
        /// Its outputs.
        outputs: usize,
    },
    /// The input or output has the wrong number of elements (6 in, 4 out).
    Elements {
        /// `"input"` or `"output"`.
        which: &'static str,
        /// How many it needs.
        expected: usize,
        /// How many the model has.
        found: usize,
    },
    /// The input or output is neither FLOAT32 nor quantized INT8 (nor, with the features,
    /// UINT8 or INT16).
    ElementType {
        /// `"input"` or `"output"`.
        which: &'static str,
        /// The model's type.
        found: ElementType,
    },
}

impl fmt::Display for SetupError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SetupError::GraphIo { inputs, outputs } => write!(
                f,
                "the protocol needs 1 input and 1 output, the model has {inputs} and {outputs}"
            ),
            SetupError::Elements {
                which,
                expected,
                found,
            } => write!(
                f,
                "the {which} must have {expected} elements, the model's has {found}"
            ),
            SetupError::ElementType { which, found } => write!(
                f,
                "the {which} must be FLOAT32 or quantized INT8{}{}, the model's is {found}",
                if cfg!(feature = "elementwise") {
                    " or UINT8"
                } else {
                    ""
                },
                if cfg!(feature = "int16") {
                    " or INT16"
                } else {
                    ""
                }
            ),
        }
    }
}

fn io_of(tensor: &TensorInfo<'_>, which: &'static str, expected: usize) -> Result<Io, SetupError> {
    if tensor.element_count() != expected {
        return Err(SetupError::Elements {
            which,
            expected,
            found: tensor.element_count(),
        });
    }
    match (tensor.element_type(), tensor.quantization()) {
        (ElementType::F32, _) => Ok(Io::F32),
        (ElementType::I8, Some(q)) if q.channel_count() == 1 => Ok(Io::I8 {
            scale: q.scale(),
            zero_point: q.zero_point(),
        }),
        #[cfg(feature = "int16")]
        (ElementType::I16, Some(q)) if q.channel_count() == 1 => Ok(Io::I16 {
            scale: q.scale(),
            zero_point: q.zero_point(),
        }),
        #[cfg(feature = "elementwise")]
        (ElementType::U8, Some(q)) if q.channel_count() == 1 => Ok(Io::U8 {
            scale: q.scale(),
            zero_point: q.zero_point(),
        }),
        (found, _) => Err(SetupError::ElementType { which, found }),
    }
}

/// The protocol's [`Solver`] on the micro-interpreter: any model with one input of 6 values
/// (x, y, z, B, D, H in metres) and one output of 4 (radians), FLOAT32 or quantized INT8
/// (with the `int16` feature INT16, with `elementwise` UINT8 too) at either end.
///
/// `T` and `O` are the model view's capacity (see [`Model`](crate::micro::Model)).
pub struct MicroSolver<'m, 'a, const T: usize = MAX_TENSORS, const O: usize = MAX_OPERATORS> {
    interpreter: Interpreter<'m, 'a, T, O>,
    input: Io,
    output: Io,
    name: &'static str,
}

impl<'m, 'a, const T: usize, const O: usize> MicroSolver<'m, 'a, T, O> {
    /// Wraps an interpreter; `name` identifies the model in `info`.
    pub fn new(
        interpreter: Interpreter<'m, 'a, T, O>,
        name: &'static str,
    ) -> Result<Self, SetupError> {
        let model = interpreter.model();
        let (inputs, outputs) = (model.input_count(), model.output_count());
        let graph_io = SetupError::GraphIo { inputs, outputs };
        if (inputs, outputs) != (1, 1) {
            return Err(graph_io);
        }
        // One tensor view at a time (each is about 100 bytes of the start-up stack).
        let input = io_of(&model.input(0).ok_or(graph_io)?, "input", 6)?;
        let output = io_of(&model.output(0).ok_or(graph_io)?, "output", 4)?;
        Ok(MicroSolver {
            input,
            output,
            interpreter,
            name,
        })
    }

    fn run(&mut self, features: &[f32; 6], out: &mut [f32; 4]) -> Result<(), InterpreterError> {
        match self.input {
            Io::F32 => self.interpreter.input_f32_mut(0)?.copy_from_slice(features),
            Io::I8 { scale, zero_point } => {
                for (q, &x) in self.interpreter.input_i8_mut(0)?.iter_mut().zip(features) {
                    *q = quant::quantize_i8(x, scale, zero_point);
                }
            }
            #[cfg(feature = "int16")]
            Io::I16 { scale, zero_point } => {
                for (q, &x) in self.interpreter.input_i16_mut(0)?.iter_mut().zip(features) {
                    *q = quant::quantize_i16(x, scale, zero_point);
                }
            }
            #[cfg(feature = "elementwise")]
            Io::U8 { scale, zero_point } => {
                for (q, &x) in self.interpreter.input_u8_mut(0)?.iter_mut().zip(features) {
                    *q = quant::quantize_u8(x, scale, zero_point);
                }
            }
        }
        self.interpreter.invoke()?;
        match self.output {
            Io::F32 => out.copy_from_slice(self.interpreter.output_f32(0)?),
            Io::I8 { scale, zero_point } => {
                for (y, &q) in out.iter_mut().zip(self.interpreter.output_i8(0)?) {
                    *y = quant::dequantize_i8(q, scale, zero_point);
                }
            }
            #[cfg(feature = "int16")]
            Io::I16 { scale, zero_point } => {
                for (y, &q) in out.iter_mut().zip(self.interpreter.output_i16(0)?) {
                    *y = quant::dequantize_i16(q, scale, zero_point);
                }
            }
            #[cfg(feature = "elementwise")]
            Io::U8 { scale, zero_point } => {
                for (y, &q) in out.iter_mut().zip(self.interpreter.output_u8(0)?) {
                    *y = quant::dequantize_u8(q, scale, zero_point);
                }
            }
        }
        Ok(())
    }
}

impl<const T: usize, const O: usize> Solver for MicroSolver<'_, '_, T, O> {
    fn solve_into(&mut self, features: &[f32; 6], answer: &mut [f32; 4]) -> Result<(), SolveError> {
        // Element counts were checked in `new`, so the slices above have the right lengths;
        // any interpreter error is reported, not unwrapped.
        self.run(features, answer)
            .map_err(|_| SolveError::Interpreter)
    }

    #[inline(never)]
    fn describe(&self, out: &mut dyn Write) -> fmt::Result {
        // The lean writers, not `write!`: no `core::fmt` machinery in the firmware.
        let model = self.interpreter.model();
        out.write_str("model=")?;
        out.write_str(self.name)?;
        out.write_str(" model_bytes=")?;
        write_u64(out, model.bytes().len() as u64)?;
        out.write_str(" ops=")?;
        describe_ops(model, out)?;
        // One tensor at a time: a `TensorInfo` is about 100 bytes.
        describe_io(out, "input", model.input(0).as_ref())?;
        describe_io(out, "output", model.output(0).as_ref())?;
        let layout = model.arena_layout();
        for (key, value) in [
            (" arena=", model.arena_size()),
            (" arena_planned=", layout.planned),
            (" arena_persistent=", layout.persistent),
        ] {
            out.write_str(key)?;
            write_u64(out, value as u64)?;
        }
        Ok(())
    }
}

/// The `ops=` value of `info`: runs of the same operator grouped, `FULLY_CONNECTED*4`.
#[inline(never)]
fn describe_ops<const T: usize, const O: usize>(
    model: &Model<'_, T, O>,
    out: &mut dyn Write,
) -> fmt::Result {
    let mut run: Option<(&'static str, usize)> = None;
    let mut first = true;
    let ops = (0..model.operator_count()).filter_map(|i| model.operator(i));
    for name in ops.map(|op| op.name()).chain(core::iter::once("")) {
        match run {
            Some((current, n)) if current == name => run = Some((current, n + 1)),
            _ => {
                if let Some((current, n)) = run {
                    if !first {
                        out.write_char(',')?;
                    }
                    first = false;
                    out.write_str(current)?;
                    if n > 1 {
                        out.write_char('*')?;
                        write_u64(out, n as u64)?;
                    }
                }
                run = Some((name, 1));
            }
        }
    }
    if first {
        out.write_str("none")?;
    }
    Ok(())
}

/// ` input=FLOAT32[1,6]` or ` output=…` (and the quantization of an INT8 tensor) for `info`.
#[inline(never)]
fn describe_io(out: &mut dyn Write, which: &str, tensor: Option<&TensorInfo<'_>>) -> fmt::Result {
    let Some(t) = tensor else {
        return Ok(());
    };
    out.write_char(' ')?;
    out.write_str(which)?;
    out.write_char('=')?;
    out.write_str(t.element_type().name())?;
    let mut sep = '[';
    for &d in t.shape() {
        out.write_char(sep)?;
        write_u64(out, u64::from(d))?;
        sep = ',';
    }
    out.write_str(if sep == '[' { "[]" } else { "]" })?;
    if let (ElementType::I8 | ElementType::I16 | ElementType::U8, Some(q)) =
        (t.element_type(), t.quantization())
    {
        out.write_str("(scale=")?;
        write_f32(out, q.scale())?;
        out.write_str(",zero_point=")?;
        let zp = q.zero_point();
        if zp < 0 {
            out.write_char('-')?;
        }
        write_u64(out, u64::from(zp.unsigned_abs()))?;
        out.write_char(')')?;
    }
    Ok(())
}

/// Most significant digits a number on the wire may have (leading and trailing zeros do not
/// count). Every shortest round-trip `f32` (≤ 9 digits) and `f64` (≤ 17) fits.
pub const MAX_SIGNIFICANT_DIGITS: u32 = 19;

/// Why a field is not a number [`parse_f32`] accepts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NumberError {
    /// Not `[+-]digits[.digits][(e|E)[+-]digits]` (nor `inf`/`infinity`/`nan`).
    Syntax,
    /// More than [`MAX_SIGNIFICANT_DIGITS`] significant digits.
    TooManyDigits,
}

/// Parses a decimal number to the nearest `f32` (ties to even), exactly as `str::parse::<f32>`
/// does for the numbers it accepts, without core's 10 KB table of powers of five: the value
/// `m · 10^e` (`m` < 10^19) is computed exactly with integers and rounded once.
///
/// Overflow gives ±infinity and `inf`/`nan` words give those values (callers reject
/// non-finite input with their own message); underflow gives ±0 or a subnormal.
///
/// ```
/// use tflite_rs::protocol::parse_f32;
/// assert_eq!(parse_f32("0.1"), Ok(0.1f32));
/// assert_eq!(parse_f32("-2.5e-3"), Ok(-2.5e-3f32));
/// assert_eq!(parse_f32("16777217"), Ok(16777216.0)); // a tie, to even
/// assert!(parse_f32("1.2.3").is_err());
/// ```
pub fn parse_f32(text: &str) -> Result<f32, NumberError> {
    parse_f32_bytes(text.as_bytes())
}

/// [`parse_f32`] on bytes.
// Out of line (as `check_target` and `decimal_to_f32`): the frames of the calls a line's
// parse makes one after the other are not stacked on one another.
#[inline(never)]
fn parse_f32_bytes(bytes: &[u8]) -> Result<f32, NumberError> {
    let (negative, rest) = match bytes.first() {
        Some(b'-') => (true, &bytes[1..]),
        Some(b'+') => (false, &bytes[1..]),
        _ => (false, bytes),
    };
    let signed = |v: f32| if negative { -v } else { v };
    if rest.eq_ignore_ascii_case(b"inf") || rest.eq_ignore_ascii_case(b"infinity") {
        return Ok(signed(f32::INFINITY));
    }
    if rest.eq_ignore_ascii_case(b"nan") {
        return Ok(f32::NAN);
    }

    // value = mantissa · 10^exponent, with trailing zeros kept out of the mantissa.
    let mut mantissa: u64 = 0;
    let mut significant: u32 = 0;
    let mut pending_zeros: u32 = 0;
    let mut exponent: i32 = 0;
    let mut digits = 0usize;
    let mut i = 0;
    let mut seen_point = false;
    while let Some(&b) = rest.get(i) {
        match b {
            b'0'..=b'9' => {
                digits += 1;
                let d = u64::from(b - b'0');
                if seen_point {
                    exponent -= 1;
                }
                if d == 0 {
                    if mantissa != 0 {
                        pending_zeros += 1;
                    }
                } else {
                    let needed = significant + pending_zeros + 1;
                    if needed > MAX_SIGNIFICANT_DIGITS {
                        return Err(NumberError::TooManyDigits);
                    }
                    mantissa = mantissa * 10u64.pow(pending_zeros + 1) + d;
                    significant = needed;
                    pending_zeros = 0;
                }
            }
            b'.' if !seen_point => seen_point = true,
            _ => break,
        }
        i += 1;
    }
    if digits == 0 {
        return Err(NumberError::Syntax);
    }
    exponent += pending_zeros as i32;
    if let Some(&(b'e' | b'E')) = rest.get(i) {
        let mut j = i + 1;
        let negative_exponent = match rest.get(j) {
            Some(b'-') => {
                j += 1;
                true
            }
            Some(b'+') => {
                j += 1;
                false
            }
            _ => false,
        };
        let start = j;
        let mut e: i32 = 0;
        while let Some(&b @ b'0'..=b'9') = rest.get(j) {
            // Saturate: any exponent beyond ±10^6 already means infinity or zero.
            e = (e * 10 + i32::from(b - b'0')).min(1_000_000);
            j += 1;
        }
        if j == start {
            return Err(NumberError::Syntax);
        }
        exponent += if negative_exponent { -e } else { e };
        i = j;
    }
    if i != rest.len() {
        return Err(NumberError::Syntax);
    }
    if mantissa == 0 {
        return Ok(signed(0.0));
    }
    Ok(signed(decimal_to_f32(mantissa, significant, exponent)))
}

/// `mantissa · 10^exponent` (`mantissa` ≠ 0 with `significant` digits), correctly rounded:
/// the value is the fraction `n / d` of two exact [`Big`]s, scaled by a power of two so that
/// the quotient has the 24 bits of an `f32` significand, and the remainder rounds it (ties to
/// even). The same big integers as the formatter's, so the parser adds little code.
#[inline(never)]
fn decimal_to_f32(mantissa: u64, significant: u32, exponent: i32) -> f32 {
    // 10^39 > f32::MAX; below 2^−150, half the smallest subnormal, everything rounds to 0.
    if exponent > 38 {
        return f32::INFINITY;
    }
    // value < 10^(significant − k) ≤ 10^−46 < 2^−150.
    if -exponent - significant as i32 >= 46 {
        return 0.0;
    }
    // n < 2^64 · 10^38 < 2^191, d ≤ 10^64 < 2^213. The big integers are updated in place
    // (at most four live at once: the parser's stack frame stays small).
    let (mut n, mut d) = (Big::from_u64(mantissa), Big::from(1));
    for _ in 0..exponent.unsigned_abs() {
        if exponent > 0 {
            n.mul_small_assign(10);
        } else {
            d.mul_small_assign(10);
        }
    }
    // value = q · 2^e2 with q in [2^23, 2^24) (or e2 = −149, the subnormal quantum): the
    // smallest e2 (from an estimate) with n / 2^e2 < d · 2^24.
    let mut e2 = n.bits() as i32 - d.bits() as i32 - 24;
    loop {
        e2 = e2.max(-149);
        // Both stay below 2^238: num / den < 2^25 and den ≤ max(d, n / 2^23).
        let (a, b) = ((-e2).max(0) as u32, e2.max(0) as u32 + 24);
        if Big::less_shifted(&n, a, &d, b) {
            break;
        }
        e2 += 1;
    }
    // num = n · 2^max(0, −e2), den = d · 2^max(0, e2); the quotient's 24 bits by restoring
    // division against den · 2^bit (shifted word by word, never stored).
    n.shl_assign((-e2).max(0) as u32);
    d.shl_assign(e2.max(0) as u32);
    let mut q = 0u32;
    for bit in (0..24).rev() {
        if n.cmp_shifted(&d, bit) != core::cmp::Ordering::Less {
            n.sub_shifted(&d, bit);
            q |= 1 << bit;
        }
    }
    // The remainder n against half the divisor.
    n.shl_assign(1);
    let up = match n.cmp(&d) {
        core::cmp::Ordering::Greater => true,
        core::cmp::Ordering::Equal => q & 1 == 1,
        core::cmp::Ordering::Less => false,
    };
    q += u32::from(up);
    if q == 1 << 24 {
        q = 1 << 23;
        e2 += 1;
    }
    if e2 > 104 {
        return f32::INFINITY;
    }
    if q < 1 << 23 {
        // Subnormal (e2 = −149): the exponent field is 0.
        return f32::from_bits(q);
    }
    f32::from_bits((((e2 + 150) as u32) << 23) | (q & 0x7F_FFFF))
}

/// An `f32` shown exactly as `core`'s `{}` shows it (shortest digits that parse back to the
/// same value, plain notation, `-0`, `inf`, `NaN`), without core's float formatting machinery
/// (Grisu and Dragon for `f32` and `f64`, exact and shortest, about 20 KB on a Cortex-M4).
///
/// The digits come from Steele & White's free-format algorithm on exact big integers, the
/// rules Dragon4 in `core` follows: the shortest digit string inside the rounding interval of
/// the value (its bounds included when the significand is even), and of those the one
/// nearest the value, ties rounded up. Width, precision and other flags are ignored.
///
/// ```
/// use tflite_rs::protocol::ShortestF32;
/// for v in [0.1f32, -2.5e-3, 1e-45, 3.4028235e38, 16777216.0, -0.0] {
///     assert_eq!(ShortestF32(v).to_string(), v.to_string());
/// }
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShortestF32(pub f32);

impl fmt::Display for ShortestF32 {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write_f32(f, self.0)
    }
}

/// Writes `v` as [`ShortestF32`] does.
pub fn write_f32<W: Write + ?Sized>(out: &mut W, v: f32) -> fmt::Result {
    if v.is_nan() {
        return out.write_str("NaN");
    }
    if v.is_sign_negative() {
        out.write_char('-')?;
    }
    if v.is_infinite() {
        return out.write_str("inf");
    }
    let mut digits = [0u8; 9];
    let (len, k) = shortest_digits(v.abs(), &mut digits);
    // value = 0.d1 d2 … dlen × 10^k
    let zeros = |out: &mut W, n: i32| -> fmt::Result {
        for _ in 0..n {
            out.write_char('0')?;
        }
        Ok(())
    };
    let digit = |d: u8| char::from(b'0' + d);
    if k <= 0 {
        out.write_str("0.")?;
        zeros(out, -k)?;
        for &d in digits.iter().take(len) {
            out.write_char(digit(d))?;
        }
    } else {
        for (i, &d) in digits.iter().take(len).enumerate() {
            if i as i32 == k {
                out.write_char('.')?;
            }
            out.write_char(digit(d))?;
        }
        zeros(out, k - len as i32)?;
    }
    Ok(())
}

/// The shortest round-trip digits of a finite `v ≥ 0` into `digits`: returns how many and the
/// decimal exponent `k`, value ≈ 0.d1 d2 … × 10^k. Zero gives the one digit 0 and `k` = 1.
fn shortest_digits(v: f32, digits: &mut [u8; 9]) -> (usize, i32) {
    let bits = v.to_bits();
    let (biased, fraction) = ((bits >> 23) & 0xff, bits & 0x7f_ffff);
    if biased == 0 && fraction == 0 {
        digits[0] = 0;
        return (1, 1);
    }
    let (m, e) = if biased == 0 {
        (fraction, -149)
    } else {
        (fraction | 1 << 23, biased as i32 - 150)
    };
    // Round to nearest, ties to even: an even significand owns the bounds of its interval.
    let inclusive = m & 1 == 0;
    // value = r / s; the interval reaches up to (r + up) / s and down to (r − down) / s. At a
    // power of two (not the smallest normal) the gap below is half the gap above.
    let closer_below = fraction == 0 && biased > 1;
    let shift = u32::from(closer_below);
    let (e_pos, e_neg) = (e.max(0) as u32, (-e).max(0) as u32);
    let mut r = Big::from(m);
    r.shl_assign(e_pos + 1 + shift);
    let mut s = Big::from(1);
    s.shl_assign(e_neg + 1 + shift);
    let mut up = Big::from(1);
    up.shl_assign(e_pos + shift);
    let mut down = Big::from(1);
    down.shl_assign(e_pos);
    // `a` reaches `b` (or passes it, for exclusive bounds).
    let reaches = |a: &Big, b: &Big| match a.cmp(b) {
        core::cmp::Ordering::Greater => true,
        core::cmp::Ordering::Equal => inclusive,
        core::cmp::Ordering::Less => false,
    };
    // k: the smallest power of ten the interval's top does not reach.
    let mut k = 0i32;
    while Big::sum_reaches(&r, &up, 1, &s, inclusive) {
        s.mul_small_assign(10);
        k += 1;
    }
    while !Big::sum_reaches(&r, &up, 10, &s, inclusive) {
        r.mul_small_assign(10);
        up.mul_small_assign(10);
        down.mul_small_assign(10);
        k -= 1;
    }
    // `len` stays below 9 (the loop returns at the ninth digit); `get_mut` instead of
    // indexing links no panic path.
    let mut len = 0;
    loop {
        r.mul_small_assign(10);
        up.mul_small_assign(10);
        down.mul_small_assign(10);
        let mut d = 0u8;
        while r.cmp(&s) != core::cmp::Ordering::Less {
            r.sub_assign(&s);
            d += 1;
        }
        let low = reaches(&down, &r);
        let high = Big::sum_reaches(&r, &up, 1, &s, inclusive);
        if low || high || len + 1 == digits.len() {
            // 2r ≥ s: at least half-way to the next digit.
            let round_up = high && (!low || Big::sum_reaches(&r, &r, 1, &s, true));
            if let Some(slot) = digits.get_mut(len) {
                *slot = d;
            }
            len += 1;
            if round_up {
                // Carry through trailing nines: 0.999 → 1.000 is 0.1 × 10^(k+1).
                let mut i = len;
                while i > 0 && digits.get(i - 1) == Some(&9) {
                    i -= 1;
                }
                if i == 0 {
                    digits[0] = 1;
                    len = 1;
                    k += 1;
                } else {
                    if let Some(last) = digits.get_mut(i - 1) {
                        *last += 1;
                    }
                    len = i;
                }
            }
            return (len, k);
        }
        if let Some(slot) = digits.get_mut(len) {
            *slot = d;
        }
        len += 1;
    }
}

/// An unsigned integer of 256 bits, little-endian 32-bit words: the exact scaled values of
/// [`shortest_digits`] stay below 2^180 (the smallest subnormal times 10^45 and a digit), those of
/// [`decimal_to_f32`] below 2^238.
#[derive(Clone, Copy)]
struct Big([u32; BIG_WORDS]);

const BIG_WORDS: usize = 8;

impl Big {
    fn from(v: u32) -> Big {
        let mut w = [0; BIG_WORDS];
        w[0] = v;
        Big(w)
    }
    fn from_u64(v: u64) -> Big {
        let mut w = [0; BIG_WORDS];
        w[0] = v as u32;
        w[1] = (v >> 32) as u32;
        Big(w)
    }
    /// Word `i` of `self << n` (bits shifted past 256 are lost; the callers stay below).
    #[inline(always)]
    fn shifted_word(&self, n: u32, i: usize) -> u32 {
        let (words, bits) = ((n / 32) as usize, n % 32);
        // `get`: j ≤ i is always in range, and no panic path (with its `core::fmt`) is linked.
        let word = |j: Option<usize>| j.and_then(|j| self.0.get(j)).copied().unwrap_or(0);
        let lo = word(i.checked_sub(words));
        let below = word(i.checked_sub(words + 1));
        if bits == 0 {
            lo
        } else {
            (lo << bits) | (below >> (32 - bits))
        }
    }
    /// `self <<= n` (from the top word down: each word reads only words below it).
    #[inline(never)]
    fn shl_assign(&mut self, n: u32) {
        for i in (0..BIG_WORDS).rev() {
            self.0[i] = self.shifted_word(n, i);
        }
    }
    /// `self` against `other · 2^n`.
    #[inline(never)]
    fn cmp_shifted(&self, other: &Big, n: u32) -> core::cmp::Ordering {
        for i in (0..BIG_WORDS).rev() {
            let o = other.shifted_word(n, i);
            if self.0[i] != o {
                return self.0[i].cmp(&o);
            }
        }
        core::cmp::Ordering::Equal
    }
    /// `self −= other · 2^n` (`self` at least as large).
    #[inline(never)]
    fn sub_shifted(&mut self, other: &Big, n: u32) {
        let mut borrow = 0u32;
        for i in 0..BIG_WORDS {
            let (d1, b1) = self.0[i].overflowing_sub(other.shifted_word(n, i));
            let (d2, b2) = d1.overflowing_sub(borrow);
            self.0[i] = d2;
            borrow = u32::from(b1 || b2);
        }
    }
    #[inline(never)]
    fn mul_small_assign(&mut self, k: u32) {
        let mut carry = 0u64;
        for w in self.0.iter_mut() {
            let p = u64::from(*w) * u64::from(k) + carry;
            *w = p as u32;
            carry = p >> 32;
        }
    }
    #[inline(never)]
    fn add_assign(&mut self, other: &Big) {
        let mut carry = 0u64;
        for (w, &o) in self.0.iter_mut().zip(&other.0) {
            let p = u64::from(*w) + u64::from(o) + carry;
            *w = p as u32;
            carry = p >> 32;
        }
    }
    #[inline(never)]
    fn sub_assign(&mut self, other: &Big) {
        let mut borrow = 0u32;
        for (w, &o) in self.0.iter_mut().zip(&other.0) {
            let (d1, b1) = w.overflowing_sub(o);
            let (d2, b2) = d1.overflowing_sub(borrow);
            *w = d2;
            borrow = u32::from(b1 || b2);
        }
    }
    /// `(a + b) · k > c`, or `= c` too when `inclusive`.
    #[inline(never)]
    fn sum_reaches(a: &Big, b: &Big, k: u32, c: &Big, inclusive: bool) -> bool {
        let mut t = *a;
        t.add_assign(b);
        t.mul_small_assign(k);
        match t.cmp(c) {
            core::cmp::Ordering::Greater => true,
            core::cmp::Ordering::Equal => inclusive,
            core::cmp::Ordering::Less => false,
        }
    }
    /// `x · 2^sx < y · 2^sy` (the smaller shift taken off both, no copy).
    fn less_shifted(x: &Big, sx: u32, y: &Big, sy: u32) -> bool {
        if sx >= sy {
            y.cmp_shifted(x, sx - sy) == core::cmp::Ordering::Greater
        } else {
            x.cmp_shifted(y, sy - sx) == core::cmp::Ordering::Less
        }
    }
    /// Bits up to the highest set one (0 for zero).
    fn bits(&self) -> u32 {
        match self.0.iter().rposition(|&w| w != 0) {
            Some(i) => 32 * i as u32 + 32 - self.0[i].leading_zeros(),
            None => 0,
        }
    }
    #[inline(never)]
    fn cmp(&self, other: &Big) -> core::cmp::Ordering {
        for i in (0..BIG_WORDS).rev() {
            if self.0[i] != other.0[i] {
                return self.0[i].cmp(&other.0[i]);
            }
        }
        core::cmp::Ordering::Equal
    }
}
