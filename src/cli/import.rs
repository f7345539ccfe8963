//! `tflite-rs import`: a Keras `.keras` or `.h5` file → model.json.

use std::io::Write;
use std::path::PathBuf;

use tflite_rs::convert::MlpModel;
use tflite_rs::keras;

use super::CliResult;

/// Arguments of `tflite-rs import`.
#[derive(clap::Args)]
pub struct Args {
    /// The Keras model: a Keras 3 `.keras` archive or a legacy `.h5` file (Keras 2, or
    /// Keras 3's legacy format).
    #[arg(value_name = "MODEL")]
    input: PathBuf,
    /// Write model.json to FILE (atomically) instead of standard output.
    #[arg(short = 'o', long, value_name = "FILE")]
    out: Option<PathBuf>,
    /// Names for the input columns, comma-separated (default: input0, input1, ...).
    #[arg(long, value_name = "NAME,...", value_delimiter = ',')]
    inputs: Option<Vec<String>>,
    /// Names for the output columns, comma-separated (default: output0, output1, ...).
    #[arg(long, value_name = "NAME,...", value_delimiter = ',')]
    outputs: Option<Vec<String>>,
}

fn rename(names: &mut Vec<String>, new: Option<Vec<String>>, what: &str) -> Result<(), String> {
    if let Some(new) = new {
        if new.len() != names.len() {
            return Err(format!(
                "--{what} gives {} names but the model has {} {what}",
                new.len(),
                names.len()
            ));
        }
        *names = new.into_iter().map(|n| n.trim().to_string()).collect();
    }
    Ok(())
}

/// One line describing the layers, e.g. `6 → 100 relu → 4 linear`.
pub fn describe(model: &MlpModel) -> String {
    let mut s = model.inputs.len().to_string();
    for l in &model.layers {
        s.push_str(&format!(" → {} {}", l.units, l.activation));
    }
    s
}

/// Runs `tflite-rs import`.
pub fn run(args: Args) -> CliResult {
    let mut imported = keras::import_file(&args.input)?;
    rename(&mut imported.model.inputs, args.inputs, "inputs")?;
    rename(&mut imported.model.outputs, args.outputs, "outputs")?;
    let text = imported.model.to_json_string();
    // What we write must be what `convert` reads: parse it back (names given on the command
    // line are checked here, e.g. for duplicates).
    MlpModel::from_json_str(&text).map_err(|e| format!("the imported model is invalid: {e}"))?;

    let mut summary = format!("imported {} ({}", args.input.display(), imported.format);
    if let Some(v) = &imported.keras_version {
        summary.push_str(&format!(", Keras {v}"));
    }
    if let Some(n) = &imported.model_name {
        summary.push_str(&format!(", model {n:?}"));
    }
    summary.push_str(&format!("): {}", describe(&imported.model)));
    eprintln!("{summary}");
    for note in &imported.notes {
        eprintln!("  note: {note}");
    }
    match &args.out {
        Some(path) => tflite_rs::io::write_atomic(path, text.as_bytes())
            .map_err(|e| format!("writing {}: {e}", path.display()))?,
        None => {
            let mut out = std::io::stdout().lock();
            match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
                Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => {}
                Err(e) => return Err(format!("writing to standard output: {e}").into()),
                Ok(()) => {}
            }
        }
    }
    Ok(())
}
