//! `tflite-rs inspect`: describes a .tflite file (ours, the official converter's, anyone's).

use std::path::PathBuf;

use tflite_rs::convert::inspect;

use super::CliResult;

/// Arguments of `tflite-rs inspect`.
#[derive(clap::Args)]
pub struct Args {
    /// The .tflite file.
    #[arg(value_name = "FILE.tflite")]
    file: PathBuf,
    /// Print the report as JSON (every scale and zero point in full).
    #[arg(long)]
    json: bool,
}

/// Runs `tflite-rs inspect`.
pub fn run(args: Args) -> CliResult {
    let bytes = std::fs::read(&args.file).map_err(|e| format!("{}: {e}", args.file.display()))?;
    let report = inspect::inspect(&bytes).map_err(|e| format!("{}: {e}", args.file.display()))?;
    if args.json {
        println!("{}", report.to_json());
    } else {
        print!("{}", report.to_text());
    }
    Ok(())
}
