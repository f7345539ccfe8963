//! `tflite-rs eval` (placeholder until its issue lands: it refuses to run).

use super::CliResult;

/// Arguments of `tflite-rs eval`.
#[derive(clap::Args)]
pub struct Args {}

/// Runs `tflite-rs eval`.
pub fn run(_args: Args) -> CliResult {
    Err("`eval` is not implemented yet".into())
}
