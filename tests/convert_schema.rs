//! The generated schema code is current: its header names the SHA-256 of schema/tflite.fbs,
//! and (where planus-cli is installed) regenerating gives the committed file byte for byte.

use sha2::{Digest, Sha256};
use std::path::Path;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

#[test]
fn generated_code_header_matches_schema_sha256() {
    let schema = std::fs::read(root().join("schema/tflite.fbs")).unwrap();
    let generated = std::fs::read_to_string(root().join("src/schema/tflite_generated.rs")).unwrap();
    let recorded = generated
        .lines()
        .nth(1)
        .and_then(|l| l.strip_prefix("// schema-sha256: "))
        .expect("second line of tflite_generated.rs must be `// schema-sha256: <hex>`");
    let actual = hex(&Sha256::digest(&schema));
    assert_eq!(
        recorded, actual,
        "src/schema/tflite_generated.rs is stale: schema/tflite.fbs changed. Run `bash schema/regen.sh`."
    );
    assert!(generated.contains("check_version_compatibility(\"planus-1.3.0\")"));
}

/// Finds planus-cli: $PLANUS, then PATH, then ~/.cargo/bin.
fn planus() -> Option<std::path::PathBuf> {
    if let Some(p) = std::env::var_os("PLANUS") {
        return Some(p.into());
    }
    let path = std::env::var_os("PATH").unwrap_or_default();
    let mut dirs: Vec<std::path::PathBuf> = std::env::split_paths(&path).collect();
    if let Some(home) = std::env::var_os("HOME") {
        dirs.push(Path::new(&home).join(".cargo/bin"));
    }
    dirs.into_iter()
        .map(|d| d.join("planus"))
        .find(|p| p.is_file())
}

#[test]
fn regenerating_with_planus_reproduces_the_committed_code() {
    let planus = planus().expect(
        "planus-cli 1.3.0 not found (PLANUS, PATH, ~/.cargo/bin): run `bash .ci/setup`, which installs it",
    );
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("gen.rs");
    let status = std::process::Command::new(&planus)
        .current_dir(root().join("schema"))
        .arg("rust")
        .arg("-o")
        .arg(&out)
        .arg("tflite.fbs")
        .status()
        .expect("running planus");
    assert!(status.success(), "planus failed");
    let fresh = std::fs::read_to_string(&out).unwrap();
    let committed = std::fs::read_to_string(root().join("src/schema/tflite_generated.rs")).unwrap();
    let body: String = committed.splitn(3, '\n').nth(2).unwrap().to_string();
    assert!(
        body == fresh,
        "src/schema/tflite_generated.rs differs from planus output: run `bash schema/regen.sh`"
    );
}
