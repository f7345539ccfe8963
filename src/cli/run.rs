//! `tflite-rs run` (placeholder until its issue lands: it refuses to run).

use super::CliResult;

/// Arguments of `tflite-rs run`.
#[derive(clap::Args)]
pub struct Args {}

/// Runs `tflite-rs run`.
pub fn run(_args: Args) -> CliResult {
    Err("`run` is not implemented yet".into())
}
