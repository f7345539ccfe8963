//! model.json to .tflite: parsing, scaler folding, quantization and the FlatBuffer writer.
//!
//! Data flows one way: [`MlpModel`] (validated) → `fold` (scalers folded, TFLite layout) →
//! `graph` (tensors, buffers, operators for one [`Quantize`] mode) → `writer` (bytes).
//!
//! ```
//! use tflite_rs::convert::{convert, ConvertOptions, MlpModel};
//! let m = MlpModel::from_json_str(r#"{"format": "tflite-rs/mlp@1",
//!   "inputs": ["x"], "outputs": ["y"],
//!   "layers": [{"type": "dense", "units": 1, "activation": "linear",
//!               "kernel": [[2.0]], "bias": [0.5]}]}"#).unwrap();
//! let bytes = convert(&m, &ConvertOptions::default()).unwrap();
//! assert_eq!(&bytes[4..8], b"TFL3");
//! ```

use std::fmt;

pub mod calibration;
mod fold;
mod graph;
pub mod inspect;
mod json;
mod layer_norm;
pub mod model_json;
mod quant;
mod writer;

pub use calibration::{kinematics_grid_rows, read_calibration_csv, CalibrationError};
pub use fold::{fold, FoldedLayer, FoldedNet};
pub use model_json::{
    Activation, DenseLayer, LayerNorm, MlpModel, ModelJsonError, PredictError, Scaler, FORMAT,
};
pub use quant::{
    activation_quant, fit_bias_range, quantize_bias, quantize_symmetric, quantize_value,
    ActivationQuant, SymmetricWeights,
};
pub use writer::PAYLOAD_ALIGN;

/// Metadata name under which an unfolded input scaler is kept (JSON `{"mean":…,"scale":…}`).
pub const INPUT_SCALER_METADATA: &str = "tflite-rs/input_scaler";
/// Metadata name under which an unfolded output scaler is kept.
pub const OUTPUT_SCALER_METADATA: &str = "tflite-rs/output_scaler";

/// How weights and activations are stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Quantize {
    /// float32 everywhere.
    #[default]
    None,
    /// int8 symmetric weights, float activations: the hybrid FULLY_CONNECTED (TF's
    /// "dynamic range" quantization), with asymmetric input quantization at run time.
    Int8Weights,
    /// float16 weights and biases, each dequantized to float32 by a DEQUANTIZE op.
    Float16,
    /// Full integer: int8 activations and weights, int32 biases, calibrated ranges.
    Int8,
    /// 16x8: int16 activations (symmetric, zero point 0), int8 weights, int64 biases,
    /// calibrated ranges, float I/O (TF's `EXPERIMENTAL_TFLITE_BUILTINS_ACTIVATIONS_INT16_
    /// WEIGHTS_INT8`); TANH and LOGISTIC at TFLite's fixed int16 output scale 2^-15.
    Int16x8,
}

impl Quantize {
    /// The name used on the command line and in fixture file names.
    pub fn name(self) -> &'static str {
        match self {
            Quantize::None => "none",
            Quantize::Int8Weights => "int8-weights",
            Quantize::Float16 => "float16",
            Quantize::Int8 => "int8",
            Quantize::Int16x8 => "int16x8",
        }
    }

    /// Whether the mode calibrates activation ranges (integer activations).
    pub fn is_calibrated(self) -> bool {
        matches!(self, Quantize::Int8 | Quantize::Int16x8)
    }

    /// The mode as fixture file names and descriptions spell it (`float32`,
    /// `int8_weights`, `float16`, `int8`).
    pub fn mode_name(self) -> &'static str {
        match self {
            Quantize::None => "float32",
            Quantize::Int8Weights => "int8_weights",
            Quantize::Float16 => "float16",
            Quantize::Int8 => "int8",
            Quantize::Int16x8 => "int16x8",
        }
    }
}

/// The type of the model's input and output tensors in `Int8` mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum IoType {
    /// float32 I/O: QUANTIZE at the input, DEQUANTIZE at the output.
    #[default]
    Float,
    /// int8 I/O (`--quantize int8`): the caller quantizes with the input tensor's scale and
    /// zero point.
    Int8,
    /// int16 I/O (`--quantize int16x8`): the same with int16 tensors (zero point 0).
    Int16,
}

impl IoType {
    /// The CLI's name (`--io NAME`).
    pub fn name(self) -> &'static str {
        match self {
            IoType::Float => "float",
            IoType::Int8 => "int8",
            IoType::Int16 => "int16",
        }
    }
}

/// Conversion options; the default is float32, per-channel, scalers folded, float I/O.
#[derive(Debug, Clone, PartialEq)]
pub struct ConvertOptions {
    /// The quantization mode.
    pub quantize: Quantize,
    /// One weight scale per tensor instead of per output channel (int8 modes).
    pub per_tensor: bool,
    /// Fold the scalers into the first and last layers (default). `false` keeps
    /// standardised units; the scalers are then stored as metadata, not lost.
    pub fold_scalers: bool,
    /// I/O type in `Int8` mode.
    pub io: IoType,
    /// Calibration input rows for `Int8`, in the model's input units (before its input
    /// scaler): the ranges of every activation come from running them through the network.
    pub calibration: Option<Vec<Vec<f32>>>,
}

impl Default for ConvertOptions {
    /// float32, per-channel, scalers folded, float I/O, no calibration rows.
    fn default() -> ConvertOptions {
        ConvertOptions {
            quantize: Quantize::None,
            per_tensor: false,
            fold_scalers: true,
            io: IoType::Float,
            calibration: None,
        }
    }
}

impl ConvertOptions {
    /// Options for one mode, otherwise the defaults (scalers folded).
    pub fn new(quantize: Quantize) -> ConvertOptions {
        ConvertOptions {
            quantize,
            ..Default::default()
        }
    }
}

/// Why a conversion failed.
#[derive(Debug, Clone, PartialEq)]
pub enum ConvertError {
    /// An option that does not apply to the chosen mode.
    InvalidOptions {
        /// The option, as on the command line.
        option: &'static str,
        /// Why.
        message: String,
    },
    /// `Int8` and `Int16x8` need calibration rows.
    MissingCalibration,
    /// A calibration row is unusable.
    Calibration {
        /// 0-based row index.
        row: usize,
        /// What is wrong.
        message: String,
    },
    /// A weight or bias that is not representable in the chosen storage: infinite after
    /// folding a scaler (a tiny `scale`), or beyond float16's range.
    Unrepresentable {
        /// Which deployed layer (0-based; scaler folding may add one at the end).
        layer: usize,
        /// "weight" or "bias".
        what: &'static str,
        /// The index within the layer's weights (row-major `[unit][input]`) or biases.
        index: usize,
        /// The value (f32; may be infinite).
        value: f32,
        /// Why it cannot be stored.
        reason: &'static str,
    },
    /// A 16x8 layer whose `input scale × weight scale / output scale` is 2^30 or more (a
    /// weight far beyond the layer's calibrated output range), beyond TFLite's int16
    /// requantization, where widening the output range would leave its calibrated values fewer
    /// than 255 steps (int8's resolution) or pass a TANH or LOGISTIC's ±16.
    Int16Requantization {
        /// Which deployed layer (0-based).
        layer: usize,
        /// The largest `s_x · s_w / s_y` of the layer, in f64.
        ratio: f64,
    },
    /// A per-tensor int8 layer whose int32 bias scale, stored as float32, cannot match
    /// input scale × weight scale within the tolerance TFLite's runtime enforces
    /// (2 % of the output scale). It happens when `input × weight / output` is huge (about
    /// 3·10⁵ or more): a weight far larger than the layer's calibrated output range. The
    /// file would be refused by every TFLite runtime, ours included, so none is written.
    BiasScaleMismatch {
        /// Which deployed layer (0-based).
        layer: usize,
        /// `input_scale × weight_scale`, in f64 as the runtimes compute it.
        product: f64,
        /// The bias scale as float32 can store it.
        bias_scale: f32,
        /// The layer's output scale.
        output_scale: f32,
    },
    /// A tensor whose int8 quantization scale is not a positive finite float32: its
    /// calibrated range (or a weight row) is too wide, or degenerate, for one.
    Unquantizable {
        /// The tensor's name in the file.
        tensor: String,
        /// Which scale (the channel, for per-channel weights; 0 otherwise).
        channel: usize,
        /// The scale as computed.
        scale: f32,
        /// The calibrated range, for an activation.
        range: Option<(f32, f32)>,
    },
    /// A layer's activation has no kernel for the chosen mode's tensor type.
    UnsupportedActivation {
        /// Which deployed layer (0-based).
        layer: usize,
        /// The activation's model.json name.
        activation: &'static str,
        /// The mode, as `--quantize` spells it.
        mode: &'static str,
        /// Why, and what to use instead.
        reason: &'static str,
    },
    /// A dimension does not fit the format's int32 fields.
    TooLarge {
        /// What.
        what: String,
    },
    /// The FlatBuffer writer could not produce a valid, aligned file (a bug).
    Writer {
        /// What went wrong.
        message: String,
    },
}

impl fmt::Display for ConvertError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ConvertError::InvalidOptions { option, message } => write!(f, "{option}: {message}"),
            ConvertError::MissingCalibration => {
                write!(
                    f,
                    "--quantize int8 and int16x8 need calibration rows (--calibration FILE.csv)"
                )
            }
            ConvertError::Calibration { row, message } => {
                write!(f, "calibration row {row}: {message}")
            }
            ConvertError::Unrepresentable {
                layer,
                what,
                index,
                value,
                reason,
            } => write!(
                f,
                "deployed layer {layer}, {what} {index} = {value}: {reason}"
            ),
            ConvertError::Int16Requantization { layer, ratio } => write!(
                f,
                "deployed layer {layer} cannot be lowered to --quantize int16x8: input scale × \
                 weight scale / output scale = {ratio:e}, 2^30 or more, beyond TFLite's int16 \
                 requantization (a weight far beyond the layer's output range); use --quantize \
                 int8 or int8-weights"
            ),
            ConvertError::Unquantizable {
                tensor,
                channel,
                scale,
                range,
            } => {
                write!(
                    f,
                    "quantization: tensor \"{tensor}\", scale {channel} = {scale} is not a \
                     positive finite float32"
                )?;
                if let Some((lo, hi)) = range {
                    write!(f, " (calibrated range [{lo}, {hi}])")?;
                }
                f.write_str(
                    "; a range this wide does not fit int8 or int16 (an input scaler with a tiny \
                     scale?)",
                )
            }
            ConvertError::BiasScaleMismatch {
                layer,
                product,
                bias_scale,
                output_scale,
            } => write!(
                f,
                "deployed layer {layer}: per-tensor weights cannot represent it: input scale × \
                 weight scale = {product:e}, but the float32 bias scale {bias_scale:e} differs \
                 from it by {:.2e} output steps (of {output_scale:e}) where TFLite allows 0.02 \
                 (a weight is far beyond the layer's output range); use per-channel weights \
                 (drop --per-tensor) or --quantize int8-weights",
                (product - f64::from(*bias_scale)).abs() / f64::from(*output_scale)
            ),
            ConvertError::UnsupportedActivation {
                layer,
                activation,
                mode,
                reason,
            } => write!(
                f,
                "deployed layer {layer}: activation {activation} cannot be lowered to \
                 --quantize {mode}: {reason}; use --quantize int8 for integer activations"
            ),
            ConvertError::TooLarge { what } => write!(f, "too large for TFLite: {what}"),
            ConvertError::Writer { message } => write!(f, "internal writer error: {message}"),
        }
    }
}

impl std::error::Error for ConvertError {}

/// The checks of the options among themselves (`--per-tensor` and `--io` against
/// `--quantize`), which need no model: the CLI runs them before it looks for calibration data.
pub fn check_mode_options(opts: &ConvertOptions) -> Result<(), ConvertError> {
    if opts.per_tensor
        && !matches!(
            opts.quantize,
            Quantize::Int8Weights | Quantize::Int8 | Quantize::Int16x8
        )
    {
        return Err(ConvertError::InvalidOptions {
            option: "--per-tensor",
            message: format!(
                "applies to --quantize int8-weights, int8 and int16x8, not {}",
                opts.quantize.name()
            ),
        });
    }
    let io_mode = match opts.io {
        IoType::Float => None,
        IoType::Int8 => Some(("--io int8", Quantize::Int8)),
        IoType::Int16 => Some(("--io int16", Quantize::Int16x8)),
    };
    if let Some((option, needs)) = io_mode.filter(|&(_, q)| q != opts.quantize) {
        return Err(ConvertError::InvalidOptions {
            option,
            message: format!(
                "{} inputs and outputs need --quantize {}, not {}",
                opts.io.name(),
                needs.name(),
                opts.quantize.name()
            ),
        });
    }
    Ok(())
}

fn check_options(model: &MlpModel, opts: &ConvertOptions) -> Result<(), ConvertError> {
    check_mode_options(opts)?;
    if !opts.quantize.is_calibrated() && opts.calibration.is_some() {
        return Err(ConvertError::InvalidOptions {
            option: "--calibration",
            message: format!(
                "only --quantize int8 and int16x8 are calibrated, not {}",
                opts.quantize.name()
            ),
        });
    }
    if let Some(rows) = &opts.calibration {
        if rows.is_empty() {
            return Err(ConvertError::Calibration {
                row: 0,
                message: "no rows".into(),
            });
        }
        for (r, row) in rows.iter().enumerate() {
            if row.len() != model.inputs.len() {
                return Err(ConvertError::Calibration {
                    row: r,
                    message: format!(
                        "{} values, the model takes {}",
                        row.len(),
                        model.inputs.len()
                    ),
                });
            }
            if let Some(c) = row.iter().position(|v| !v.is_finite()) {
                return Err(ConvertError::Calibration {
                    row: r,
                    message: format!("{} ({}) is not finite", row[c], model.inputs[c]),
                });
            }
        }
    }
    Ok(())
}

fn scaler_json(s: &Scaler) -> Vec<u8> {
    let list = |v: &[f64]| {
        v.iter()
            .map(|x| format!("{x:?}"))
            .collect::<Vec<_>>()
            .join(",")
    };
    format!(
        "{{\"mean\":[{}],\"scale\":[{}]}}",
        list(&s.mean),
        list(&s.scale)
    )
    .into_bytes()
}

fn check_representable(net: &FoldedNet, quantize: Quantize) -> Result<(), ConvertError> {
    let f16_max = f32::from(half::f16::MAX);
    for (layer, l) in net.layers.iter().enumerate() {
        for (what, values) in [("weight", &l.weights), ("bias", &l.bias)] {
            for (index, &value) in values.iter().enumerate() {
                let reason = if !value.is_finite() {
                    "not finite after folding the scalers (is a scale tiny?); use --no-fold-scalers"
                } else if quantize == Quantize::Float16 && value.abs() > f16_max {
                    "beyond float16's range (±65504); use --quantize none or int8-weights"
                } else {
                    continue;
                };
                return Err(ConvertError::Unrepresentable {
                    layer,
                    what,
                    index,
                    value,
                    reason,
                });
            }
        }
    }
    Ok(())
}

/// Converts a model to a TFLite FlatBuffer. The same model and options always give the
/// same bytes.
pub fn convert(model: &MlpModel, opts: &ConvertOptions) -> Result<Vec<u8>, ConvertError> {
    check_options(model, opts)?;
    let net = fold::fold(model, opts.fold_scalers);
    check_representable(&net, opts.quantize)?;
    let calibration: Vec<Vec<f64>> = match (&opts.calibration, opts.quantize) {
        (Some(rows), q) if q.is_calibrated() => rows
            .iter()
            .map(|r| {
                let mut x: Vec<f64> = r.iter().map(|&v| f64::from(v)).collect();
                if let (false, Some(sc)) = (opts.fold_scalers, &model.input_scaler) {
                    for (v, (m, s)) in x.iter_mut().zip(sc.mean.iter().zip(&sc.scale)) {
                        *v = (*v - m) / s;
                    }
                }
                x
            })
            .collect(),
        (None, q) if q.is_calibrated() => return Err(ConvertError::MissingCalibration),
        _ => Vec::new(),
    };
    let mut g = graph::lower(
        &net,
        &graph::LowerOptions {
            quantize: opts.quantize,
            per_tensor: opts.per_tensor,
            io: opts.io,
            calibration: &calibration,
        },
    )?;
    let widths: Vec<String> = std::iter::once(net.input_width())
        .chain(net.layers.iter().map(|l| l.units))
        .map(|w| w.to_string())
        .collect();
    let mut description = format!(
        "tflite-rs {}: dense {}, {}{}",
        env!("CARGO_PKG_VERSION"),
        widths.join("-"),
        opts.quantize.mode_name(),
        if opts.per_tensor { " per-tensor" } else { "" }
    );
    if opts.io != IoType::Float {
        description.push_str(&format!(", {} I/O", opts.io.name()));
    }
    if !opts.fold_scalers {
        if let Some(sc) = &model.input_scaler {
            description.push_str(", standardised inputs");
            g.metadata
                .push((INPUT_SCALER_METADATA.into(), scaler_json(sc)));
        }
        if let Some(sc) = &model.output_scaler {
            description.push_str(", standardised outputs");
            g.metadata
                .push((OUTPUT_SCALER_METADATA.into(), scaler_json(sc)));
        }
    }
    g.description = description;
    writer::write(&g)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_options_fold_the_scalers() {
        let d = ConvertOptions::default();
        assert!(d.fold_scalers && !d.per_tensor);
        assert_eq!(
            (d.quantize, d.io, d.calibration),
            (Quantize::None, IoType::Float, None)
        );
        assert!(ConvertOptions::new(Quantize::Int8).fold_scalers);
    }

    fn one_layer(w: f32, scale: f64) -> MlpModel {
        MlpModel {
            inputs: vec!["x".into()],
            outputs: vec!["y".into()],
            layers: vec![DenseLayer {
                units: 1,
                activation: Activation::Linear,
                kernel: vec![vec![w]],
                bias: vec![0.0],
                layer_norm: None,
            }],
            input_scaler: Some(Scaler {
                mean: vec![0.0],
                scale: vec![scale],
            }),
            output_scaler: None,
        }
    }

    #[test]
    fn unrepresentable_weights_are_errors() {
        let e = convert(&one_layer(1.0, 1e-40), &ConvertOptions::default()).unwrap_err();
        assert!(
            e.to_string()
                .starts_with("deployed layer 0, weight 0 = inf: not finite"),
            "{e}"
        );
        let mut o = ConvertOptions::new(Quantize::Float16);
        assert!(convert(&one_layer(7e4, 1.0), &o).is_err());
        o.fold_scalers = false;
        assert!(convert(&one_layer(1.0, 1e-40), &o).is_ok());
    }

    #[test]
    fn int8_selu_needs_an_input_scale_below_one() {
        let mut model = one_layer(1.0, 1.0);
        model.layers[0].activation = Activation::Selu;
        let rows = |span: f32| Some(vec![vec![-span], vec![span]]);
        let mut o = ConvertOptions::new(Quantize::Int8);
        // A pre-activation range of 200 is an int8 scale below 1: the file is written.
        o.calibration = rows(100.0);
        assert!(convert(&model, &o).is_ok());
        // 400 is a scale above 1, which TFLite's int8 GREATER cannot take.
        o.calibration = rows(200.0);
        let e = convert(&model, &o).unwrap_err().to_string();
        assert!(
            e.contains("deployed layer 0: activation selu cannot be lowered to --quantize int8")
                && e.contains("scale below 1"),
            "{e}"
        );
        // The hybrid mode (float activations) has no such limit.
        let o = ConvertOptions::new(Quantize::Int8Weights);
        assert!(convert(&model, &o).is_ok());
    }
}
