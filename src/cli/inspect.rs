//! `tflite-rs inspect` (placeholder until its issue lands: it refuses to run).

use super::CliResult;

/// Arguments of `tflite-rs inspect`.
#[derive(clap::Args)]
pub struct Args {}

/// Runs `tflite-rs inspect`.
pub fn run(_args: Args) -> CliResult {
    Err("`inspect` is not implemented yet".into())
}
