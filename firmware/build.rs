//! Chooses the board's memory map, embeds the model and sizes the interpreter's arena from it.
//!
//! The model is `FIRMWARE_MODEL` (a path) or, by default, the paper's network in int8-weights
//! mode made by our converter. It is validated here with the same `tflite_rs::micro` code the
//! firmware runs, so a model the firmware could not load fails the build, and the arena is a
//! static of exactly `Model::arena_size()` bytes. The build also fails when the arena and the
//! stack reserve do not fit the board's RAM; the linker checks the final layout again.
//!
//! With feature `compiled`, the model is not embedded: `tflite_rs::micro::compile` turns it into
//! Rust source (`compiled.rs` in OUT_DIR: kernel calls in operator order on static buffers, the
//! constant data as typed statics, the `info` text) that `src/compiled.rs` includes. A model that
//! path cannot compile fails the build with a message naming the operator.

use std::env;
use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};

use tflite_rs::micro::{compile, Interpreter, Model};
use tflite_rs::protocol::{MicroSolver, Solver as _};

/// The model the firmware embeds unless `FIRMWARE_MODEL` names another.
const DEFAULT_MODEL: &str = "../fixtures/models/ours/kinematics_int8_weights.tflite";

/// RAM kept free for the stack. The firmware's measured peak is far below this (see the README);
/// the margin covers other models with deeper kernels and the formatting of long answers.
const STACK_RESERVE: u64 = 8 * 1024;

/// Bytes of `.data`/`.bss` besides the arena (line buffer, board state, calibration), rounded up.
const OTHER_STATICS: u64 = 1024;

struct Board {
    name: &'static str,
    memory_x: &'static str,
}

fn main() {
    if let Err(message) = run() {
        // A build script reports a failure by exiting non-zero; the message is what cargo shows.
        eprintln!("error: firmware build: {message}");
        std::process::exit(1);
    }
}

fn run() -> Result<(), String> {
    let manifest_dir = PathBuf::from(env::var("CARGO_MANIFEST_DIR").map_err(|e| e.to_string())?);
    let out_dir = PathBuf::from(env::var("OUT_DIR").map_err(|e| e.to_string())?);
    let board = board()?;

    let memory_x_path = manifest_dir.join(board.memory_x);
    println!("cargo:rerun-if-changed={}", memory_x_path.display());
    let memory_x = fs::read_to_string(&memory_x_path)
        .map_err(|e| format!("{}: {e}", memory_x_path.display()))?;
    let ram = region_length(&memory_x, "RAM")
        .ok_or_else(|| format!("{}: no RAM region with a LENGTH", memory_x_path.display()))?;

    println!("cargo:rerun-if-env-changed=FIRMWARE_MODEL");
    let model_path = match env::var_os("FIRMWARE_MODEL") {
        Some(path) if !path.is_empty() => PathBuf::from(path),
        _ => manifest_dir.join(DEFAULT_MODEL),
    };
    println!("cargo:rerun-if-changed={}", model_path.display());
    let model_path = model_path.canonicalize().map_err(|e| {
        format!(
            "model {}: {e} (set FIRMWARE_MODEL=/path/model.tflite, or make the default with \
             `tflite-rs convert fixtures/models/kinematics_authors.json --quantize int8-weights`)",
            model_path.display()
        )
    })?;
    let bytes = fs::read(&model_path).map_err(|e| format!("{}: {e}", model_path.display()))?;
    let model = Model::from_bytes(&bytes).map_err(|e| {
        format!(
            "{}: not a model this firmware can run: {e}",
            model_path.display()
        )
    })?;
    check_io(&model).map_err(|e| format!("{}: {e}", model_path.display()))?;
    let name = model_path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let compiled = env::var_os("CARGO_FEATURE_COMPILED").is_some();
    let arena = if compiled {
        // The model known at build time: a plan of kernel calls on static buffers, written
        // by the library's compiler; the board gets neither the flatbuffer nor the interpreter.
        let (source, summary) = compile_model(&model, &name)
            .map_err(|e| format!("{}: compiled firmware: {e}", model_path.display()))?;
        write_if_changed(&out_dir.join("compiled.rs"), &source)?;
        summary.buffer_bytes as u64
    } else {
        model.arena_size() as u64
    };

    let needed = arena + STACK_RESERVE + OTHER_STATICS;
    if needed > ram {
        return Err(format!(
            "{} does not fit the {} board: its arena needs {arena} B, plus {STACK_RESERVE} B of \
             stack and {OTHER_STATICS} B of other statics = {needed} B, but the board has {ram} B \
             of RAM",
            model_path.display(),
            board.name
        ));
    }

    // memory.x as cortex-m-rt's link.x includes it, plus a check of the final layout: after
    // .data, .bss (the arena) and .uninit, the stack reserve must still be free.
    let mut linker = memory_x.clone();
    let _ = write!(
        linker,
        "\n/* Added by build.rs: the stack reserve must fit after the statics. */\n\
         ASSERT(_stack_start - __euninit >= {STACK_RESERVE}, \"firmware: the statics leave less \
         than {STACK_RESERVE} bytes of RAM for the stack\");\n"
    );
    write_if_changed(&out_dir.join("memory.x"), &linker)?;
    // cortex-m-rt's `device` feature includes device.x for the interrupt handlers' names; the
    // firmware's one interrupt vector (main.rs) names none.
    write_if_changed(
        &out_dir.join("device.x"),
        "/* tflite-rs firmware: no device interrupt handlers (see __INTERRUPTS in main.rs). */\n",
    )?;
    println!("cargo:rustc-link-search={}", out_dir.display());

    let generated = if compiled {
        format!("/// The compiled model's file name.\npub const MODEL_NAME: &str = {name:?};\n")
    } else {
        format!(
        "/// Bytes of arena the embedded model needs (`Model::arena_size()`, computed by build.rs).\n\
         pub const ARENA_SIZE: usize = {arena};\n\
         /// Tensors and operators of the embedded model: the capacity of the model view.\n\
         pub const MODEL_TENSORS: usize = {tensors};\n\
         pub const MODEL_OPERATORS: usize = {operators};\n\
         /// The embedded model's file name.\n\
         pub const MODEL_NAME: &str = {name:?};\n\
         /// The embedded model, 16-byte aligned.\n\
         pub static MODEL: &Aligned<[u8]> = &Aligned(*include_bytes!({path:?}));\n",
        path = model_path.display().to_string(),
        tensors = model.tensor_count(),
        operators = model.operator_count(),
    )
    };
    write_if_changed(&out_dir.join("model.rs"), &generated)?;
    println!("cargo:rustc-env=FIRMWARE_BOARD={}", board.name);
    Ok(())
}

fn board() -> Result<Board, String> {
    let qemu = env::var_os("CARGO_FEATURE_QEMU").is_some();
    let apollo3 = env::var_os("CARGO_FEATURE_APOLLO3").is_some();
    match (qemu, apollo3) {
        (true, false) => Ok(Board {
            name: "qemu",
            memory_x: "memory/qemu.x",
        }),
        (false, true) => Ok(Board {
            name: "apollo3",
            memory_x: "memory/apollo3.x",
        }),
        _ => Err("choose exactly one board: --features qemu or --features apollo3".into()),
    }
}

/// The kinematics protocol needs one input of 6 values and one output of 4, FLOAT32 or INT8:
/// checked by building the firmware's own `Interpreter` and `MicroSolver` on the model, so the
/// firmware can trust both (and need not carry their error messages).
fn check_io(model: &Model<'_>) -> Result<(), String> {
    let mut arena = vec![0u8; model.arena_size()];
    let interpreter =
        Interpreter::new(model, &mut arena).map_err(|e| format!("interpreter: {e}"))?;
    MicroSolver::new(interpreter, "")
        .map(|_| ())
        .map_err(|e| e.to_string())
}

/// The compiled plan of `model` (`tflite_rs::micro::compile`) and, as `DESCRIBE`, the model
/// part of its `info` answer: the generic firmware's (by the same `MicroSolver::describe`), with
/// the compiled buffers as the arena and the embedded constant bytes.
fn compile_model(model: &Model<'_>, name: &str) -> Result<(String, compile::Summary), String> {
    let mut arena = vec![0u8; model.arena_size()];
    let mut source = String::new();
    let summary = compile::emit_rust(model, &mut arena, &mut source).map_err(|e| e.to_string())?;

    let mut arena = vec![0u8; model.arena_size()];
    let interpreter =
        Interpreter::new(model, &mut arena).map_err(|e| format!("interpreter: {e}"))?;
    let solver = MicroSolver::new(interpreter, "").map_err(|e| e.to_string())?;
    let mut generic = String::new();
    solver
        .describe(&mut generic)
        .map_err(|_| "describe failed".to_string())?;
    let generic = generic.strip_prefix("model= ").unwrap_or(&generic);
    let generic = generic.split(" arena=").next().unwrap_or(generic);
    let describe = format!(
        "model={name} {generic} arena={} constants={} compiled=yes",
        summary.buffer_bytes, summary.constant_bytes
    );
    let _ = writeln!(
        source,
        "/// The model part of the `info` answer (build.rs).\npub const DESCRIBE: &str = {describe:?};"
    );
    Ok((source, summary))
}

/// The LENGTH of a MEMORY region (`NAME : ORIGIN = …, LENGTH = 384K`), in bytes.
fn region_length(memory_x: &str, region: &str) -> Option<u64> {
    let line = memory_x.lines().find(|l| {
        let l = l.trim_start();
        l.strip_prefix(region)
            .is_some_and(|rest| rest.trim_start().starts_with(':'))
    })?;
    let value = line
        .split("LENGTH")
        .nth(1)?
        .trim_start()
        .strip_prefix('=')?
        .trim();
    let value = value.trim_end_matches(|c: char| c == ',' || c.is_whitespace());
    let (digits, unit) = match value.as_bytes().last()? {
        b'K' => (&value[..value.len() - 1], 1024),
        b'M' => (&value[..value.len() - 1], 1024 * 1024),
        _ => (value, 1),
    };
    let n = match digits.strip_prefix("0x") {
        Some(hex) => u64::from_str_radix(hex, 16).ok()?,
        None => digits.parse().ok()?,
    };
    Some(n * unit)
}

fn write_if_changed(path: &Path, text: &str) -> Result<(), String> {
    if fs::read_to_string(path).ok().as_deref() == Some(text) {
        return Ok(());
    }
    fs::write(path, text).map_err(|e| format!("{}: {e}", path.display()))
}
