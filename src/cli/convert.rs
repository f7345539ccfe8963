//! `tflite-rs convert` (placeholder until its issue lands: it refuses to run).

use super::CliResult;

/// Arguments of `tflite-rs convert`.
#[derive(clap::Args)]
pub struct Args {}

/// Runs `tflite-rs convert`.
pub fn run(_args: Args) -> CliResult {
    Err("`convert` is not implemented yet".into())
}
