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
    #[arg(long, value_name = "M", allow_negative_numbers = true, value_parser = parse_positive)]
    step: Option<f64>,
    /// Drum radii in metres, comma-separated (the authors' grid: 0.008).
    #[arg(long, value_name = "R,...", value_delimiter = ',', allow_negative_numbers = true, value_parser = parse_positive)]
    radii: Option<Vec<f64>>,
    /// Frame sizes B, D, H as numpy.arange(FROM, TO, STEP), TO exclusive (the authors' grid:
    /// 1:7:0.5).
    #[arg(long, value_name = "FROM:TO:STEP", allow_hyphen_values = true, value_parser = parse_sizes)]
    sizes: Option<SizeRange>,
}

/// A grid beyond this is a typo (≈1 TB of CSV), not a data set.
const MAX_ROWS: u128 = 10_000_000_000;

/// Roughly what one row of the authors' grid takes in CSV.
const BYTES_PER_ROW: f64 = 95.0;

fn parse_positive(text: &str) -> Result<f64, String> {
    match text.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        // Echo the user's text: `{v}` would spell out 1e300 in 301 digits.
        Ok(_) => Err(format!(
            "must be a positive, finite length in metres, got {}",
            text.trim()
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
    let rows = spec.row_count()?;
    if rows > MAX_ROWS {
        // (row_count saturates; an f64 says "about" honestly for any size)
        return Err(format!(
            "the grid would have about {:.2e} rows ({:.1e} bytes of CSV), more than {MAX_ROWS:.0e}: use a larger --step or fewer --sizes",
            rows as f64,
            rows as f64 * BYTES_PER_ROW
        )
        .into());
    }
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
