//! Shared by the firmware tests: building the firmware crate for a board, booting the QEMU
//! build with its UART on pipes, and the section sizes of an ELF.
#![allow(dead_code)] // each test binary uses a different part

use std::fs::File;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Output, Stdio};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError};
use std::sync::Mutex;
use std::time::Duration;

/// The repository root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The model the firmware embeds by default (see firmware/build.rs), or `FIRMWARE_MODEL`
/// (which must then also be a conversion of fixtures/models/kinematics_authors.json, the
/// network the accuracy check compares with).
pub fn default_model() -> PathBuf {
    match std::env::var_os("FIRMWARE_MODEL") {
        Some(path) if !path.is_empty() => PathBuf::from(path),
        _ => root().join("fixtures/models/ours/kinematics_int8_weights.tflite"),
    }
}

/// Fails with the fix when a tool CI installs is missing.
pub fn require_tool(tool: &str) {
    let found = Command::new(tool)
        .arg("--version")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok();
    assert!(
        found,
        "`{tool}` is not installed; run `bash .ci/setup` (it installs qemu-system-arm, \
         binutils-arm-none-eabi and the thumbv7em-none-eabihf target)"
    );
}

/// Builds the firmware for `board` with `model` embedded; returns the ELF's path.
pub fn build_firmware(board: &str, model: &Path) -> PathBuf {
    build_firmware_with(board, &[], model)
}

/// [`build_firmware`] with extra firmware features (e.g. `compiled`). The ELF is kept under a
/// name of its own for this board, these features and this model (see [`build_bin`]).
pub fn build_firmware_with(board: &str, extra: &[&str], model: &Path) -> PathBuf {
    let mut features = board.to_string();
    for f in extra {
        features.push(',');
        features.push_str(f);
    }
    // The model's folder and stem: fixtures/models/ours/x and fixtures/models/official/x differ.
    let folder = model.parent().and_then(Path::file_name).unwrap_or_default();
    let name = format!(
        "{}-{}-{}",
        features.replace(',', "-"),
        folder.to_string_lossy(),
        model.file_stem().unwrap_or_default().to_string_lossy()
    );
    build_bin(&name, &features, "firmware", Some(model))
}

/// Builds binary `bin` of the firmware crate with `features` (and `model` as FIRMWARE_MODEL,
/// or build.rs's default); returns the path of a copy of the ELF kept as `name`
/// (firmware/target/test-elves/`name`/`bin`), which no later build overwrites.
pub fn build_bin(name: &str, features: &str, bin: &str, model: Option<&Path>) -> PathBuf {
    let kept = root()
        .join("firmware/target/test-elves")
        .join(name)
        .join(bin);
    let output = firmware_cargo(features, &["--bin", bin], model, |built| {
        std::fs::create_dir_all(kept.parent().unwrap()).expect("create the ELF's folder");
        // Replaced, not rewritten in place: a QEMU still running an earlier copy keeps it.
        let temp = kept.with_extension("part");
        std::fs::copy(built.join(bin), &temp).expect("copy the firmware ELF");
        std::fs::rename(&temp, &kept).expect("keep the firmware ELF");
    });
    assert!(
        output.status.success(),
        "firmware build of `{bin}` with features {features} (model {}) failed:\n{}",
        model.map_or("build.rs's default".into(), |m| m.display().to_string()),
        String::from_utf8_lossy(&output.stderr)
    );
    kept
}

/// Builds the firmware with `features` for `model`, which it must refuse: returns cargo's
/// standard error (the build script's message), failing if the build succeeded.
pub fn build_refused(features: &str, model: &Path) -> String {
    let output = firmware_cargo(features, &[], Some(model), |_| {});
    let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
    assert!(
        !output.status.success(),
        "the firmware build with features {features} accepted {}",
        model.display()
    );
    stderr
}

/// Serialises the firmware builds of this test binary (see [`firmware_cargo`]).
static BUILD_LOCK: Mutex<()> = Mutex::new(());

/// Runs `cargo build --release --locked --features <features> <args>` in the firmware crate
/// with `model` as FIRMWARE_MODEL; on success calls `keep` with the release folder before any
/// other build may start.
///
/// Every test build shares one target directory (firmware/target/test), so the dependencies
/// compile once per feature set and another model only reruns build.rs and relinks (a fresh
/// target directory per build cost about 25 s each, most of the firmware tests' time). Builds
/// are serialised, within this process by a mutex and across processes by a lock on a file in
/// that directory, because they all write the same ELF path.
fn firmware_cargo(
    features: &str,
    args: &[&str],
    model: Option<&Path>,
    keep: impl FnOnce(&Path),
) -> Output {
    let firmware = root().join("firmware");
    let target_dir = firmware.join("target/test");
    std::fs::create_dir_all(&target_dir).expect("create firmware/target/test");
    // A test that failed while holding the mutex does not make the next build unsafe.
    let _guard = BUILD_LOCK
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner());
    let lock = File::create(target_dir.join(".test-build.lock")).expect("create the build lock");
    lock.lock().expect("lock firmware/target/test");
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut command = Command::new(cargo);
    command
        .current_dir(&firmware)
        .args(["build", "--release", "--locked", "--features", features])
        .args(args)
        .env("CARGO_TARGET_DIR", &target_dir)
        // The outer `cargo test` may carry flags for the host; the firmware has its own.
        .env_remove("RUSTFLAGS")
        .env_remove("CARGO_ENCODED_RUSTFLAGS")
        .env_remove("CARGO_BUILD_TARGET")
        .env_remove("CARGO_BUILD_RUSTFLAGS");
    if let Some(model) = model {
        command.env("FIRMWARE_MODEL", model);
    }
    let output = command.output().expect("run cargo for the firmware");
    if output.status.success() {
        keep(&target_dir.join("thumbv7em-none-eabihf/release"));
    }
    output
}

/// Section sizes from `arm-none-eabi-size -A`.
pub fn section_sizes(elf: &Path) -> Vec<(String, u64)> {
    require_tool("arm-none-eabi-size");
    let out = Command::new("arm-none-eabi-size")
        .arg("-A")
        .arg(elf)
        .output()
        .expect("run arm-none-eabi-size");
    assert!(out.status.success(), "arm-none-eabi-size failed");
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| {
            let mut f = l.split_whitespace();
            let name = f.next()?;
            let size = f.next()?.parse().ok()?;
            name.starts_with('.').then(|| (name.to_string(), size))
        })
        .collect()
}

/// Flash (.vector_table + .text + .rodata + .data) and static RAM (.data + .bss + .uninit).
pub fn flash_and_ram(elf: &Path) -> (u64, u64) {
    let sizes = section_sizes(elf);
    let get = |n: &str| sizes.iter().find(|(s, _)| s == n).map_or(0, |(_, v)| *v);
    (
        get(".vector_table") + get(".text") + get(".rodata") + get(".data"),
        get(".data") + get(".bss") + get(".uninit"),
    )
}

/// The QEMU board, booted, with its UART on pipes. Killed when dropped.
pub struct Qemu {
    child: Child,
    stdin: ChildStdin,
    lines: Receiver<String>,
    /// The start-up banner (`ready board=…`).
    pub banner: String,
}

/// How long one answer may take (a `bench 1000` of the float model is ~50 M instructions).
const ANSWER_TIMEOUT: Duration = Duration::from_secs(60);

impl Qemu {
    /// Boots `elf` under `qemu-system-arm -M mps2-an386 -icount shift=0` and waits for the banner.
    pub fn boot(elf: &Path) -> Qemu {
        require_tool("qemu-system-arm");
        let mut child = Command::new("qemu-system-arm")
            .args(["-M", "mps2-an386", "-cpu", "cortex-m4", "-nographic"])
            .args(["-icount", "shift=0"])
            .args(["-semihosting-config", "enable=on,target=native"])
            .arg("-kernel")
            .arg(elf)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("start qemu-system-arm");
        let stdin = child.stdin.take().expect("qemu stdin");
        let stdout = child.stdout.take().expect("qemu stdout");
        let (tx, lines) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines() {
                let Ok(line) = line else { break };
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        let mut qemu = Qemu {
            child,
            stdin,
            lines,
            banner: String::new(),
        };
        let banner = qemu.next_line("the start-up banner");
        assert!(banner.starts_with("ready "), "unexpected banner: {banner}");
        qemu.banner = banner;
        qemu
    }

    fn next_line(&mut self, what: &str) -> String {
        match self.lines.recv_timeout(ANSWER_TIMEOUT) {
            Ok(line) => line.trim_end_matches('\r').to_string(),
            Err(RecvTimeoutError::Timeout) => {
                panic!("qemu gave no answer for {what} within {ANSWER_TIMEOUT:?}")
            }
            Err(RecvTimeoutError::Disconnected) => {
                let status = self.child.try_wait().ok().flatten();
                panic!("qemu closed its UART before answering {what} (exit: {status:?})")
            }
        }
    }

    /// Sends `request` (the terminator is added) and returns the one-line answer.
    pub fn ask(&mut self, request: &str, terminator: &str) -> String {
        self.send(request, terminator);
        self.next_line(request)
    }

    /// Sends raw bytes without waiting for an answer.
    pub fn send(&mut self, request: &str, terminator: &str) {
        self.stdin
            .write_all(format!("{request}{terminator}").as_bytes())
            .and_then(|_| self.stdin.flush())
            .expect("write to qemu");
    }

    /// Reads the next answer line.
    pub fn answer(&mut self, what: &str) -> String {
        self.next_line(what)
    }
}

impl Drop for Qemu {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A `key=value` field of an `info` line.
pub fn field<'a>(line: &'a str, key: &str) -> Option<&'a str> {
    line.split_whitespace()
        .find_map(|w| w.strip_prefix(key).and_then(|r| r.strip_prefix('=')))
}
