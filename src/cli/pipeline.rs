//! `tflite-rs pipeline` (placeholder until its issue lands: it refuses to run).

use super::CliResult;

/// Arguments of `tflite-rs pipeline`.
#[derive(clap::Args)]
pub struct Args {}

/// Runs `tflite-rs pipeline`.
pub fn run(_args: Args) -> CliResult {
    Err("`pipeline` is not implemented yet".into())
}
