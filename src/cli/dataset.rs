//! `tflite-rs dataset`: writes the kinematics data set as CSV (the authors' grid by default).

use std::io::Write;
use std::path::PathBuf;

use tflite_rs::dataset::{self, GridSpec, SizeRange};

use super::CliResult;

/// Arguments of `tflite-rs dataset`.
#[derive(clap::Args)]
pub struct Args {
    /// Write the CSV to FILE (atomically: complete or not at all) instead of standard output.
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
    /// Spacing of the targets x, y, z in metres (the authors' grid: 1).
    #[arg(long, value_name = "M", value_parser = parse_positive)]
    step: Option<f64>,
    /// Drum radii in metres, comma-separated (the authors' grid: 0.008).
    #[arg(long, value_name = "R,...", value_delimiter = ',', value_parser = parse_positive)]
    radii: Option<Vec<f64>>,
    /// Frame sizes B, D, H as numpy.arange(FROM, TO, STEP), TO exclusive (the authors' grid:
    /// 1:7:0.5).
    #[arg(long, value_name = "FROM:TO:STEP", allow_hyphen_values = true, value_parser = parse_sizes)]
    sizes: Option<SizeRange>,
}

fn parse_positive(text: &str) -> Result<f64, String> {
    match text.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        Ok(v) => Err(format!(
            "must be a positive, finite length in metres, got {v}"
        )),
        Err(_) => Err(format!("'{text}' is not a number")),
    }
}

fn parse_sizes(text: &str) -> Result<SizeRange, String> {
    text.parse::<SizeRange>().map_err(|e| e.to_string())
}

/// Runs `tflite-rs dataset`.
pub fn run(args: Args) -> CliResult {
    let mut spec = GridSpec::default();
    if let Some(step) = args.step {
        spec.step = step;
    }
    if let Some(radii) = args.radii {
        spec.radii = radii;
    }
    if let Some(sizes) = args.sizes {
        spec.sizes = sizes.values();
    }
    spec.validate()?;
    match args.out {
        Some(path) => {
            tflite_rs::io::write_atomic_with(&path, |w| write_grid(&spec, w))
                .map_err(|e| format!("writing {}: {e}", path.display()))?;
        }
        None => {
            let stdout = std::io::stdout();
            let mut w = std::io::BufWriter::with_capacity(1 << 16, stdout.lock());
            match write_grid(&spec, &mut w).and_then(|()| w.flush()) {
                // The reader went away (`| head`): what it wanted, it got.
                Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => {}
                Err(e) => return Err(format!("writing to standard output: {e}").into()),
                Ok(()) => {}
            }
        }
    }
    Ok(())
}

/// Streams the grid as CSV, so no grid has to fit in memory.
fn write_grid(spec: &GridSpec, w: &mut dyn Write) -> std::io::Result<()> {
    dataset::write_header(w)?;
    let samples = spec.samples().map_err(std::io::Error::other)?;
    for sample in samples {
        dataset::write_row(w, &sample.map_err(std::io::Error::other)?)?;
    }
    Ok(())
}
