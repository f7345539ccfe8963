//! `tflite-rs train` (placeholder until its issue lands: it refuses to run).

use super::CliResult;

/// Arguments of `tflite-rs train`.
#[derive(clap::Args)]
pub struct Args {}

/// Runs `tflite-rs train`.
pub fn run(_args: Args) -> CliResult {
    Err("`train` is not implemented yet".into())
}
