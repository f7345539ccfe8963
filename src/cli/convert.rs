//! `tflite-rs convert`: model.json → .tflite in one of five quantization modes.

use std::path::PathBuf;

use tflite_rs::convert::{
    self, calibration, ConvertOptions, IoType, MlpModel, Quantize, INPUT_SCALER_METADATA,
    OUTPUT_SCALER_METADATA,
};

use super::CliResult;

/// `--quantize` values.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum QuantizeArg {
    /// float32 weights and activations.
    None,
    /// int8 symmetric weights, float activations (hybrid FULLY_CONNECTED, TF's dynamic range).
    Int8Weights,
    /// float16 weights and biases with DEQUANTIZE ops.
    Float16,
    /// Full integer: int8 activations and weights, int32 biases (calibrated).
    Int8,
    /// 16x8: int16 activations, int8 weights, int64 biases (calibrated).
    Int16x8,
}

/// `--io` values.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum IoArg {
    /// float32 input and output (QUANTIZE/DEQUANTIZE at the edges).
    Float,
    /// int8 input and output tensors (--quantize int8).
    Int8,
    /// int16 input and output tensors (--quantize int16x8).
    Int16,
}

/// Arguments of `tflite-rs convert`.
#[derive(clap::Args)]
pub struct Args {
    /// The model.json to convert (or a Keras .keras/.h5 file, imported as by `import`).
    #[arg(value_name = "MODEL.json")]
    model: PathBuf,
    /// The .tflite file to write (atomically: complete or not at all).
    #[arg(short, long, value_name = "OUT.tflite")]
    output: PathBuf,
    /// How to store weights and activations.
    #[arg(long, value_enum, default_value = "none")]
    quantize: QuantizeArg,
    /// One weight scale per tensor instead of per output channel (int8-weights, int8,
    /// int16x8).
    #[arg(long)]
    per_tensor: bool,
    /// Keep standardised units: do not fold the input/output scalers into the first/last
    /// layer. The scalers are then recorded in the file's metadata.
    #[arg(long)]
    no_fold_scalers: bool,
    /// Calibration rows for --quantize int8 and int16x8: a CSV with a header naming the model's inputs
    /// (other columns are ignored). Default: the kinematics grid, for kinematics models.
    #[arg(long, value_name = "FILE.csv")]
    calibration: Option<PathBuf>,
    /// Input/output tensor type: int8 for --quantize int8, int16 for --quantize int16x8.
    #[arg(long, value_enum, default_value = "float")]
    io: IoArg,
}

/// Runs `tflite-rs convert`.
pub fn run(args: Args) -> CliResult {
    let model = if tflite_rs::keras::is_keras_path(&args.model) {
        tflite_rs::keras::load(&args.model)?
    } else {
        MlpModel::from_file(&args.model)?
    };
    let quantize = match args.quantize {
        QuantizeArg::None => Quantize::None,
        QuantizeArg::Int8Weights => Quantize::Int8Weights,
        QuantizeArg::Float16 => Quantize::Float16,
        QuantizeArg::Int8 => Quantize::Int8,
        QuantizeArg::Int16x8 => Quantize::Int16x8,
    };
    let mut opts = ConvertOptions::new(quantize);
    opts.per_tensor = args.per_tensor;
    opts.fold_scalers = !args.no_fold_scalers;
    opts.io = match args.io {
        IoArg::Float => IoType::Float,
        IoArg::Int8 => IoType::Int8,
        IoArg::Int16 => IoType::Int16,
    };
    convert::check_mode_options(&opts)?;
    let mut calibration_source = None;
    match (&args.calibration, quantize) {
        (Some(path), q) if q.is_calibrated() => {
            opts.calibration = Some(calibration::read_calibration_csv(path, &model.inputs)?);
            calibration_source = Some(path.display().to_string());
        }
        (Some(_), _) => {
            return Err(format!(
                "--calibration: only --quantize int8 and int16x8 are calibrated, not {}",
                quantize.name()
            )
            .into())
        }
        (None, q) if q.is_calibrated() => match calibration::kinematics_grid_rows(&model.inputs) {
            Some(rows) => {
                calibration_source = Some(format!("the kinematics grid ({} rows)", rows.len()));
                opts.calibration = Some(rows);
            }
            None => {
                return Err(format!(
                    "--quantize {} needs --calibration FILE.csv: the model's inputs ({}) are not the kinematics features, so the default grid does not apply",
                    quantize.name(),
                    model.inputs.join(", ")
                )
                .into())
            }
        },
        (None, _) => {}
    }
    let bytes = convert::convert(&model, &opts)
        .map_err(|e| format!("converting {}: {e}", args.model.display()))?;
    tflite_rs::io::write_atomic(&args.output, &bytes)
        .map_err(|e| format!("writing {}: {e}", args.output.display()))?;
    eprintln!(
        "wrote {} ({} bytes, --quantize {}{}{})",
        args.output.display(),
        bytes.len(),
        quantize.name(),
        if opts.per_tensor { " --per-tensor" } else { "" },
        match opts.io {
            IoType::Float => "",
            IoType::Int8 => " --io int8",
            IoType::Int16 => " --io int16",
        }
    );
    if let Some(src) = calibration_source {
        eprintln!("calibrated on {src}");
    }
    if !opts.fold_scalers {
        if model.input_scaler.is_some() {
            eprintln!(
                "note: the model takes standardised inputs, (x - mean) / scale; the scaler is in metadata {INPUT_SCALER_METADATA:?} (see `tflite-rs inspect`)"
            );
        }
        if model.output_scaler.is_some() {
            eprintln!(
                "note: the model returns standardised outputs; recover y = y' * scale + mean with metadata {OUTPUT_SCALER_METADATA:?}"
            );
        }
    }
    Ok(())
}
