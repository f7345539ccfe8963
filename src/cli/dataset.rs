//! `tflite-rs dataset` (placeholder until its issue lands: it refuses to run).

use super::CliResult;

/// Arguments of `tflite-rs dataset`.
#[derive(clap::Args)]
pub struct Args {}

/// Runs `tflite-rs dataset`.
pub fn run(_args: Args) -> CliResult {
    Err("`dataset` is not implemented yet".into())
}
