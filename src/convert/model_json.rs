//! `model.json` (format `tflite-rs/mlp@1`): a dense MLP with optional input and output
//! standardisers, as the trainer writes it and the converter reads it.
//!
//! Parsing validates everything once (shapes chain from layer to layer, every number is a
//! finite float32, names and activations are known) and every error names the JSON path,
//! e.g. `layers[2].kernel[5]: expected 50 values, found 49 (line 412, column 7)`.

use std::fmt;
use std::path::{Path, PathBuf};

use super::json::{self, Node, Value};

/// The value of the `format` member that this version reads and writes.
pub const FORMAT: &str = "tflite-rs/mlp@1";

/// A dense multilayer perceptron with optional standardisers on its inputs and outputs.
#[derive(Debug, Clone, PartialEq)]
pub struct MlpModel {
    /// Input feature names, one per input column (e.g. `x, y, z, b, d, h`).
    pub inputs: Vec<String>,
    /// Output names, one per output column (e.g. `theta0..theta3`).
    pub outputs: Vec<String>,
    /// The layers, applied in order; the first takes `inputs.len()` values.
    pub layers: Vec<DenseLayer>,
    /// Standardiser for the inputs: the network sees `(x - mean) / scale`.
    pub input_scaler: Option<Scaler>,
    /// Standardiser for the outputs: the user gets `y' * scale + mean`.
    pub output_scaler: Option<Scaler>,
}

/// A fully connected layer `y = act(x · kernel + bias)`.
#[derive(Debug, Clone, PartialEq)]
pub struct DenseLayer {
    /// Number of outputs of the layer.
    pub units: usize,
    /// Activation applied after the affine map.
    pub activation: Activation,
    /// Keras layout: `kernel[i][u]` is the weight from input `i` to unit `u`.
    pub kernel: Vec<Vec<f32>>,
    /// One bias per unit.
    pub bias: Vec<f32>,
    /// Keras' `LayerNormalization` over the units, after the activation (a `layer_norm`
    /// entry that follows this layer in the JSON).
    pub layer_norm: Option<LayerNorm>,
}

/// Keras' `LayerNormalization` over a layer's units: `(y − μ) / √(σ² + ε) · γ + β`, with the
/// row's mean `μ` and population variance `σ²`. In model.json, a
/// `{"type": "layer_norm", "gamma": [...], "beta": [...], "epsilon": 0.001}` entry after the
/// dense layer it normalises.
#[derive(Debug, Clone, PartialEq)]
pub struct LayerNorm {
    /// One scale per unit (`γ`; Keras' `scale = False` is all ones).
    pub gamma: Vec<f32>,
    /// One offset per unit (`β`; Keras' `center = False` is all zeros).
    pub beta: Vec<f32>,
    /// Added to the variance, a positive finite float32 (Keras' default is 0.001).
    pub epsilon: f32,
    /// Applied after the normalisation (Keras' Dense → LayerNormalization → activation);
    /// `linear` when the layer's own activation comes first, the usual case.
    pub activation: Activation,
}

impl LayerNorm {
    /// The normalisation of one row, in f64.
    pub fn apply_row(&self, row: &mut [f64]) {
        let n = row.len() as f64;
        let mean = row.iter().sum::<f64>() / n;
        let variance = row.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n;
        let inverse = 1.0 / (variance + f64::from(self.epsilon)).sqrt();
        for (v, (g, b)) in row.iter_mut().zip(self.gamma.iter().zip(&self.beta)) {
            *v = (*v - mean) * inverse * f64::from(*g) + f64::from(*b);
        }
        self.activation.apply_row(row);
    }
}

/// The activations a dense layer may use.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Activation {
    /// Identity.
    Linear,
    /// `max(0, x)`.
    Relu,
    /// `min(max(0, x), 6)`.
    Relu6,
    /// Hyperbolic tangent.
    Tanh,
    /// Logistic sigmoid `1 / (1 + e^-x)`.
    Sigmoid,
    /// `e^x_i / Σ_j e^x_j` over the layer's units (a classifier head): TFLite's SOFTMAX.
    Softmax,
    /// `x_i − ln Σ_j e^x_j` over the layer's units, Keras' `log_softmax`: TFLite's
    /// LOG_SOFTMAX.
    LogSoftmax,
    /// `x · Φ(x) = x/2 · (1 + erf(x/√2))`, Keras' `gelu` (TFLite's GELU, `approximate` false).
    Gelu,
    /// The tanh form `x/2 · (1 + tanh(√(2/π) · (x + 0.044715 x³)))` (GELU, `approximate`
    /// true).
    GeluTanh,
    /// `x · sigmoid(x)`, Keras' `silu` / `swish`: LOGISTIC and MUL, as TensorFlow lowers it.
    Silu,
    /// `x · relu6(x + 3) / 6`, Keras' `hard_silu` / `hard_swish`: TFLite's HARD_SWISH.
    HardSwish,
    /// `e^x`, Keras' `exponential`: TFLite's EXP.
    Exponential,
    /// `x` for `x ≥ 0`, `e^x − 1` below, Keras' `elu` (with its default alpha, 1): TFLite's ELU.
    Elu,
    /// `x` for `x ≥ 0`, `α·x` below (the negative slope `α`, a finite float32): TFLite's
    /// LEAKY_RELU; model.json's `"negative_slope"` member, 0.2 (Keras' `leaky_relu`) if absent.
    LeakyRelu(f32),
    /// `λ·x` for `x > 0`, `λ·α·(e^x − 1)` below, Keras' `selu` (λ ≈ 1.0507, α ≈ 1.6733, the
    /// self-normalising constants): GREATER, MUL, ELU, MUL and SELECT_V2.
    Selu,
}

impl Activation {
    /// Every activation, in the order the docs list them.
    pub const ALL: [Activation; 15] = [
        Activation::Linear,
        Activation::Relu,
        Activation::Relu6,
        Activation::Tanh,
        Activation::Sigmoid,
        Activation::Softmax,
        Activation::LogSoftmax,
        Activation::Gelu,
        Activation::GeluTanh,
        Activation::Silu,
        Activation::HardSwish,
        Activation::Exponential,
        Activation::Elu,
        Activation::LeakyRelu(Activation::LEAKY_RELU_DEFAULT_SLOPE),
        Activation::Selu,
    ];

    /// Keras' `selu` scale λ (the float64 constant of its definition).
    pub const SELU_SCALE: f64 = 1.050_700_987_355_480_5;
    /// Keras' `selu` alpha α.
    pub const SELU_ALPHA: f64 = 1.673_263_242_354_377_3;

    /// The negative slope of `leaky_relu` when model.json gives none (Keras' `leaky_relu`
    /// activation's default).
    pub const LEAKY_RELU_DEFAULT_SLOPE: f32 = 0.2;

    /// The model.json names of every activation, for messages.
    pub const NAMES: &'static str =
        "linear, relu, relu6, tanh, sigmoid, softmax, log_softmax, gelu, gelu_tanh, silu, hard_swish, exponential, elu, leaky_relu, selu";

    /// The name used in model.json.
    pub fn name(self) -> &'static str {
        match self {
            Activation::Linear => "linear",
            Activation::Relu => "relu",
            Activation::Relu6 => "relu6",
            Activation::Tanh => "tanh",
            Activation::Sigmoid => "sigmoid",
            Activation::Softmax => "softmax",
            Activation::LogSoftmax => "log_softmax",
            Activation::Gelu => "gelu",
            Activation::GeluTanh => "gelu_tanh",
            Activation::Silu => "silu",
            Activation::HardSwish => "hard_swish",
            Activation::Exponential => "exponential",
            Activation::Elu => "elu",
            Activation::LeakyRelu(_) => "leaky_relu",
            Activation::Selu => "selu",
        }
    }

    /// Looks an activation up by its model.json name (`leaky_relu` with its default slope).
    pub fn from_name(name: &str) -> Option<Activation> {
        Activation::ALL.into_iter().find(|a| a.name() == name)
    }

    /// Whether each output depends on its own input only (every activation but softmax and
    /// log_softmax).
    pub fn is_elementwise(self) -> bool {
        !matches!(self, Activation::Softmax | Activation::LogSoftmax)
    }

    /// Applies an element-wise activation in f64. `tanh`, `exp` and `erf` come from `libm`
    /// (pure Rust), not the platform's C library, so calibration ranges, and with them the
    /// converter's output bytes, are the same on every platform.
    ///
    /// # Panics
    /// For [`Activation::Softmax`] and [`Activation::LogSoftmax`], which need the whole row:
    /// use [`Activation::apply_row`].
    pub fn apply(self, x: f64) -> f64 {
        match self {
            Activation::Linear => x,
            Activation::Relu => x.max(0.0),
            Activation::Relu6 => x.clamp(0.0, 6.0),
            Activation::Tanh => libm::tanh(x),
            Activation::Sigmoid => 1.0 / (1.0 + libm::exp(-x)),
            Activation::Gelu => 0.5 * x * (1.0 + libm::erf(x * core::f64::consts::FRAC_1_SQRT_2)),
            Activation::GeluTanh => {
                // √(2/π)
                const K: f64 = 0.797_884_560_802_865_4;
                0.5 * x * (1.0 + libm::tanh(K * (x + 0.044_715 * x * x * x)))
            }
            Activation::Silu => x / (1.0 + libm::exp(-x)),
            Activation::HardSwish => x * (x + 3.0).clamp(0.0, 6.0) / 6.0,
            Activation::Exponential => libm::exp(x),
            Activation::Elu => {
                if x < 0.0 {
                    libm::expm1(x)
                } else {
                    x
                }
            }
            Activation::LeakyRelu(alpha) => {
                if x >= 0.0 {
                    x
                } else {
                    x * f64::from(alpha)
                }
            }
            Activation::Selu => {
                if x > 0.0 {
                    Activation::SELU_SCALE * x
                } else {
                    Activation::SELU_SCALE * (Activation::SELU_ALPHA * libm::expm1(x))
                }
            }
            Activation::Softmax | Activation::LogSoftmax => {
                panic!("{} applies to a whole row: use apply_row", self.name())
            }
        }
    }

    /// Applies the activation to one layer's outputs in place (softmax and log_softmax over
    /// the whole row, the others value by value).
    pub fn apply_row(self, row: &mut [f64]) {
        if self.is_elementwise() {
            for v in row.iter_mut() {
                *v = self.apply(*v);
            }
            return;
        }
        // Shifted by the maximum, as every runtime computes it, so no term overflows.
        let max = row.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if self == Activation::LogSoftmax {
            let log_sum = libm::log(row.iter().map(|&v| libm::exp(v - max)).sum::<f64>());
            for v in row.iter_mut() {
                *v = (*v - max) - log_sum;
            }
            return;
        }
        let mut sum = 0.0;
        for v in row.iter_mut() {
            *v = libm::exp(*v - max);
            sum += *v;
        }
        for v in row.iter_mut() {
            *v /= sum;
        }
    }
}

impl fmt::Display for Activation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Activation::LeakyRelu(alpha) => write!(f, "leaky_relu (negative slope {alpha})"),
            a => f.write_str(a.name()),
        }
    }
}

/// A per-column standardiser: `x' = (x - mean) / scale`, inverted as `x = x' * scale + mean`.
#[derive(Debug, Clone, PartialEq)]
pub struct Scaler {
    /// Per-column mean.
    pub mean: Vec<f64>,
    /// Per-column scale (a standard deviation); finite and non-zero.
    pub scale: Vec<f64>,
}

/// What is wrong with a model.json, and where.
#[derive(Debug)]
pub enum ModelJsonError {
    /// The file could not be read.
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The text is not JSON.
    Syntax {
        /// 1-based line.
        line: usize,
        /// 1-based column, in characters.
        column: usize,
        /// What the parser expected.
        message: String,
    },
    /// A required member is absent.
    MissingField {
        /// JSON path of the missing member, e.g. `layers[1].bias`.
        path: String,
    },
    /// A member this format does not define (often a typo).
    UnknownField {
        /// JSON path of the member.
        path: String,
        /// The members allowed at that place.
        allowed: &'static [&'static str],
        /// Where it is.
        line: usize,
        /// Where it is.
        column: usize,
    },
    /// A value of the wrong JSON type.
    WrongType {
        /// JSON path of the value.
        path: String,
        /// What was expected.
        expected: &'static str,
        /// What was found.
        found: &'static str,
        /// Where it is.
        line: usize,
        /// Where it is.
        column: usize,
    },
    /// An array of the wrong length.
    WrongLength {
        /// JSON path of the array.
        path: String,
        /// The length the shapes require.
        expected: usize,
        /// The length found.
        found: usize,
        /// What one element is ("values", "rows").
        items: &'static str,
        /// Why that length is required.
        because: String,
        /// Where it is.
        line: usize,
        /// Where it is.
        column: usize,
    },
    /// A number that is NaN, infinite, or too large for float32.
    NonFinite {
        /// JSON path of the number.
        path: String,
        /// The number as written.
        text: String,
        /// Where it is.
        line: usize,
        /// Where it is.
        column: usize,
    },
    /// An activation name this format does not know.
    UnknownActivation {
        /// JSON path.
        path: String,
        /// The name found.
        found: String,
        /// Where it is.
        line: usize,
        /// Where it is.
        column: usize,
    },
    /// A layer type other than `dense`.
    UnknownLayerType {
        /// JSON path.
        path: String,
        /// The type found.
        found: String,
        /// Where it is.
        line: usize,
        /// Where it is.
        column: usize,
    },
    /// A `format` other than [`FORMAT`].
    UnsupportedFormat {
        /// The format found.
        found: String,
    },
    /// Any other invalid value (zero units, zero scale, empty names...).
    Invalid {
        /// JSON path.
        path: String,
        /// What is wrong.
        message: String,
        /// Where it is.
        line: usize,
        /// Where it is.
        column: usize,
    },
    /// The same error, in a named file.
    InFile {
        /// The file.
        path: PathBuf,
        /// The error.
        error: Box<ModelJsonError>,
    },
}

impl fmt::Display for ModelJsonError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        use ModelJsonError::*;
        match self {
            Io { path, source } => write!(f, "{}: {source}", path.display()),
            Syntax {
                line,
                column,
                message,
            } => write!(f, "line {line}, column {column}: {message}"),
            MissingField { path } => write!(f, "{path}: missing"),
            UnknownField {
                path,
                allowed,
                line,
                column,
            } => write!(
                f,
                "{path}: unknown member (allowed: {}) (line {line}, column {column})",
                allowed.join(", ")
            ),
            WrongType {
                path,
                expected,
                found,
                line,
                column,
            } => write!(
                f,
                "{path}: expected {expected}, found {found} (line {line}, column {column})"
            ),
            WrongLength {
                path,
                expected,
                found,
                items,
                because,
                line,
                column,
            } => write!(
                f,
                "{path}: expected {expected} {items}, found {found} ({because}; line {line}, column {column})"
            ),
            NonFinite {
                path,
                text,
                line,
                column,
            } => write!(
                f,
                "{path}: {text} is not a finite float32 (line {line}, column {column})"
            ),
            UnknownActivation {
                path,
                found,
                line,
                column,
            } => write!(
                f,
                "{path}: unknown activation {found:?} (expected one of {}) (line {line}, column {column})",
                Activation::NAMES
            ),
            UnknownLayerType {
                path,
                found,
                line,
                column,
            } => write!(
                f,
                "{path}: unknown layer type {found:?} (\"dense\" and \"layer_norm\" are) (line {line}, column {column})"
            ),
            UnsupportedFormat { found } => {
                write!(f, "format: {found:?} is not supported (expected {FORMAT:?})")
            }
            Invalid {
                path,
                message,
                line,
                column,
            } => write!(f, "{path}: {message} (line {line}, column {column})"),
            InFile { path, error } => write!(f, "{}: {error}", path.display()),
        }
    }
}

impl std::error::Error for ModelJsonError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            ModelJsonError::Io { source, .. } => Some(source),
            _ => None,
        }
    }
}

impl ModelJsonError {
    /// The JSON path the error is about, when it is about one value.
    pub fn json_path(&self) -> Option<&str> {
        use ModelJsonError::*;
        match self {
            MissingField { path }
            | UnknownField { path, .. }
            | WrongType { path, .. }
            | WrongLength { path, .. }
            | NonFinite { path, .. }
            | UnknownActivation { path, .. }
            | UnknownLayerType { path, .. }
            | Invalid { path, .. } => Some(path),
            UnsupportedFormat { .. } => Some("format"),
            InFile { error, .. } => error.json_path(),
            Io { .. } | Syntax { .. } => None,
        }
    }
}

/// Validation walks the tree with the source text at hand, for line/column positions.
struct Ctx<'t> {
    text: &'t str,
}

type R<T> = Result<T, ModelJsonError>;

impl Ctx<'_> {
    fn pos(&self, node: &Node) -> (usize, usize) {
        json::line_col(self.text, node.offset)
    }

    fn wrong_type(&self, path: &str, expected: &'static str, node: &Node) -> ModelJsonError {
        let (line, column) = self.pos(node);
        ModelJsonError::WrongType {
            path: path.to_string(),
            expected,
            found: node.value.kind(),
            line,
            column,
        }
    }

    fn invalid(&self, path: &str, node: &Node, message: impl Into<String>) -> ModelJsonError {
        let (line, column) = self.pos(node);
        ModelJsonError::Invalid {
            path: path.to_string(),
            message: message.into(),
            line,
            column,
        }
    }

    fn object<'n>(
        &self,
        path: &str,
        node: &'n Node,
        allowed: &'static [&'static str],
    ) -> R<&'n [(String, Node)]> {
        let Value::Object(members) = &node.value else {
            return Err(self.wrong_type(path, "an object", node));
        };
        for (k, v) in members {
            if !allowed.contains(&k.as_str()) {
                let (line, column) = self.pos(v);
                return Err(ModelJsonError::UnknownField {
                    path: join(path, k),
                    allowed,
                    line,
                    column,
                });
            }
        }
        Ok(members)
    }

    fn array<'n>(&self, path: &str, node: &'n Node) -> R<&'n [Node]> {
        match &node.value {
            Value::Array(items) => Ok(items),
            _ => Err(self.wrong_type(path, "an array", node)),
        }
    }

    fn array_of_len<'n>(
        &self,
        path: &str,
        node: &'n Node,
        expected: usize,
        items: &'static str,
        because: impl FnOnce() -> String,
    ) -> R<&'n [Node]> {
        let arr = self.array(path, node)?;
        if arr.len() != expected {
            let (line, column) = self.pos(node);
            return Err(ModelJsonError::WrongLength {
                path: path.to_string(),
                expected,
                found: arr.len(),
                items,
                because: because(),
                line,
                column,
            });
        }
        Ok(arr)
    }

    fn string<'n>(&self, path: &str, node: &'n Node) -> R<&'n str> {
        match &node.value {
            Value::String(s) => Ok(s),
            _ => Err(self.wrong_type(path, "a string", node)),
        }
    }

    fn number_text<'n>(&self, path: &str, node: &'n Node) -> R<&'n str> {
        match &node.value {
            Value::Number(s) => Ok(s),
            _ => Err(self.wrong_type(path, "a number", node)),
        }
    }

    fn non_finite(&self, path: &str, node: &Node, text: &str) -> ModelJsonError {
        let (line, column) = self.pos(node);
        ModelJsonError::NonFinite {
            path: path.to_string(),
            text: text.to_string(),
            line,
            column,
        }
    }

    /// A float32 weight, rounded once from the decimal text.
    fn f32(&self, path: &str, node: &Node) -> R<f32> {
        let text = self.number_text(path, node)?;
        match text.parse::<f32>() {
            Ok(v) if v.is_finite() && !is_non_finite_token(text) => Ok(v),
            _ => Err(self.non_finite(path, node, text)),
        }
    }

    /// A scaler entry; it is applied in f64, but folded into float32 weights, so it must
    /// also be finite as a float32.
    fn f64(&self, path: &str, node: &Node) -> R<f64> {
        let text = self.number_text(path, node)?;
        match text.parse::<f64>() {
            Ok(v) if v.is_finite() && (v as f32).is_finite() && !is_non_finite_token(text) => Ok(v),
            _ => Err(self.non_finite(path, node, text)),
        }
    }

    fn names(&self, path: &str, node: &Node) -> R<Vec<String>> {
        let arr = self.array(path, node)?;
        if arr.is_empty() {
            return Err(self.invalid(path, node, "must name at least one column"));
        }
        let mut names: Vec<String> = Vec::with_capacity(arr.len());
        for (i, n) in arr.iter().enumerate() {
            let p = format!("{path}[{i}]");
            let s = self.string(&p, n)?;
            if s.is_empty() {
                return Err(self.invalid(&p, n, "empty name"));
            }
            if names.iter().any(|x| x == s) {
                return Err(self.invalid(&p, n, format!("duplicate name {s:?}")));
            }
            names.push(s.to_string());
        }
        Ok(names)
    }

    fn scaler(&self, path: &str, node: &Node, width: usize, what: &str) -> R<Scaler> {
        let members = self.object(path, node, &["mean", "scale"])?;
        let mean_p = join(path, "mean");
        let scale_p = join(path, "scale");
        let mean_n = required(members, &mean_p, "mean")?;
        let scale_n = required(members, &scale_p, "scale")?;
        let because = || format!("one per {what}");
        let mut mean = Vec::with_capacity(width);
        for (i, n) in self
            .array_of_len(&mean_p, mean_n, width, "values", because)?
            .iter()
            .enumerate()
        {
            mean.push(self.f64(&format!("{mean_p}[{i}]"), n)?);
        }
        let mut scale = Vec::with_capacity(width);
        for (i, n) in self
            .array_of_len(&scale_p, scale_n, width, "values", because)?
            .iter()
            .enumerate()
        {
            let p = format!("{scale_p}[{i}]");
            let s = self.f64(&p, n)?;
            if s == 0.0 {
                return Err(self.invalid(&p, n, "scale must not be zero"));
            }
            scale.push(s);
        }
        Ok(Scaler { mean, scale })
    }

    fn layer(&self, path: &str, node: &Node, fan_in: usize, index: usize) -> R<DenseLayer> {
        let members = self.object(
            path,
            node,
            &[
                "type",
                "units",
                "activation",
                "negative_slope",
                "kernel",
                "bias",
            ],
        )?;
        let type_p = join(path, "type");
        let type_n = required(members, &type_p, "type")?;
        let ty = self.string(&type_p, type_n)?;
        if ty != "dense" {
            let (line, column) = self.pos(type_n);
            return Err(ModelJsonError::UnknownLayerType {
                path: type_p,
                found: ty.to_string(),
                line,
                column,
            });
        }
        let units_p = join(path, "units");
        let units_n = required(members, &units_p, "units")?;
        let units_text = self.number_text(&units_p, units_n)?;
        let units = match units_text.parse::<usize>() {
            Ok(u) if u > 0 && u <= 1 << 20 => u,
            _ => {
                return Err(self.invalid(
                    &units_p,
                    units_n,
                    format!("expected a whole number from 1 to 1048576, found {units_text}"),
                ))
            }
        };
        let activation = self.activation(path, members, true)?;
        let kernel_p = join(path, "kernel");
        let kernel_n = required(members, &kernel_p, "kernel")?;
        let rows = self.array_of_len(&kernel_p, kernel_n, fan_in, "rows", || {
            if index == 0 {
                "one per model input".to_string()
            } else {
                format!("one per unit of layers[{}]", index - 1)
            }
        })?;
        let mut kernel = Vec::with_capacity(fan_in);
        for (i, row_n) in rows.iter().enumerate() {
            let row_p = format!("{kernel_p}[{i}]");
            let row = self.array_of_len(&row_p, row_n, units, "values", || {
                format!("one per unit, {path}.units = {units}")
            })?;
            let mut out = Vec::with_capacity(units);
            for (j, n) in row.iter().enumerate() {
                out.push(self.f32(&format!("{row_p}[{j}]"), n)?);
            }
            kernel.push(out);
        }
        let bias_p = join(path, "bias");
        let bias_n = required(members, &bias_p, "bias")?;
        let mut bias = Vec::with_capacity(units);
        for (j, n) in self
            .array_of_len(&bias_p, bias_n, units, "values", || {
                format!("one per unit, {path}.units = {units}")
            })?
            .iter()
            .enumerate()
        {
            bias.push(self.f32(&format!("{bias_p}[{j}]"), n)?);
        }
        Ok(DenseLayer {
            units,
            activation,
            kernel,
            bias,
            layer_norm: None,
        })
    }

    /// A layer's `activation` (required, or `linear` where absent) and the `negative_slope`
    /// of a leaky_relu.
    fn activation(&self, path: &str, members: &[(String, Node)], needed: bool) -> R<Activation> {
        let act_p = join(path, "activation");
        let mut activation = match member_of(members, "activation") {
            None if !needed => Activation::Linear,
            _ => {
                let act_n = required(members, &act_p, "activation")?;
                let act_s = self.string(&act_p, act_n)?;
                Activation::from_name(act_s).ok_or_else(|| {
                    let (line, column) = self.pos(act_n);
                    ModelJsonError::UnknownActivation {
                        path: act_p.clone(),
                        found: act_s.to_string(),
                        line,
                        column,
                    }
                })?
            }
        };
        let slope_p = join(path, "negative_slope");
        match (member_of(members, "negative_slope"), &mut activation) {
            (Some(n), Activation::LeakyRelu(alpha)) => *alpha = self.f32(&slope_p, n)?,
            (Some(n), a) => {
                return Err(self.invalid(
                    &slope_p,
                    n,
                    format!("applies to activation leaky_relu only, not {}", a.name()),
                ))
            }
            (None, _) => {}
        }
        Ok(activation)
    }

    fn layer_norm(&self, path: &str, node: &Node, units: usize) -> R<LayerNorm> {
        let members = self.object(
            path,
            node,
            &[
                "type",
                "gamma",
                "beta",
                "epsilon",
                "activation",
                "negative_slope",
            ],
        )?;
        let activation = self.activation(path, members, false)?;
        let mut vectors = [Vec::new(), Vec::new()];
        for (key, out) in ["gamma", "beta"].into_iter().zip(vectors.iter_mut()) {
            let p = join(path, key);
            let n = required(members, &p, key)?;
            for (j, v) in self
                .array_of_len(&p, n, units, "values", || {
                    format!("one per unit of the dense layer before it ({units})")
                })?
                .iter()
                .enumerate()
            {
                out.push(self.f32(&format!("{p}[{j}]"), v)?);
            }
        }
        let eps_p = join(path, "epsilon");
        let epsilon = match member_of(members, "epsilon") {
            None => 1e-3,
            Some(n) => {
                let e = self.f32(&eps_p, n)?;
                if e <= 0.0 {
                    return Err(self.invalid(&eps_p, n, format!("must be positive, found {e}")));
                }
                e
            }
        };
        let [gamma, beta] = vectors;
        Ok(LayerNorm {
            gamma,
            beta,
            epsilon,
            activation,
        })
    }

    fn model(&self, root: &Node) -> R<MlpModel> {
        let members = self.object(
            "",
            root,
            &[
                "format",
                "inputs",
                "outputs",
                "layers",
                "input_scaler",
                "output_scaler",
            ],
        )?;
        let format_n = required(members, "format", "format")?;
        let format = self.string("format", format_n)?;
        if format != FORMAT {
            return Err(ModelJsonError::UnsupportedFormat {
                found: format.to_string(),
            });
        }
        let inputs = self.names("inputs", required(members, "inputs", "inputs")?)?;
        let outputs = self.names("outputs", required(members, "outputs", "outputs")?)?;
        let layers_n = required(members, "layers", "layers")?;
        let layer_nodes = self.array("layers", layers_n)?;
        if layer_nodes.is_empty() {
            return Err(self.invalid("layers", layers_n, "a model needs at least one layer"));
        }
        let mut layers: Vec<DenseLayer> = Vec::with_capacity(layer_nodes.len());
        let mut width = inputs.len();
        for (i, n) in layer_nodes.iter().enumerate() {
            let path = format!("layers[{i}]");
            let norm_type = member(n, "type")
                .filter(|t| matches!(&t.value, Value::String(v) if v.as_str() == "layer_norm"));
            if let Some(norm_n) = norm_type {
                let norm = self.layer_norm(&path, n, width)?;
                match layers.last_mut() {
                    Some(DenseLayer {
                        layer_norm: slot @ None,
                        ..
                    }) => *slot = Some(norm),
                    _ => {
                        return Err(self.invalid(
                            &join(&path, "type"),
                            norm_n,
                            "a layer_norm normalises the units of the dense layer just before \
                             it, and there is none (it is first, or follows another layer_norm)",
                        ))
                    }
                }
                continue;
            }
            let layer = self.layer(&path, n, width, i)?;
            width = layer.units;
            layers.push(layer);
        }
        if width != outputs.len() {
            let last = layer_nodes.len() - 1;
            let units_n = member(&layer_nodes[last], "units").unwrap_or(&layer_nodes[last]);
            return Err(self.invalid(
                &format!("layers[{last}].units"),
                units_n,
                format!(
                    "the last layer has {width} units but `outputs` names {} columns",
                    outputs.len()
                ),
            ));
        }
        let input_scaler = match member_of(members, "input_scaler") {
            None
            | Some(Node {
                value: Value::Null, ..
            }) => None,
            Some(n) => Some(self.scaler("input_scaler", n, inputs.len(), "input")?),
        };
        let output_scaler = match member_of(members, "output_scaler") {
            None
            | Some(Node {
                value: Value::Null, ..
            }) => None,
            Some(n) => Some(self.scaler("output_scaler", n, outputs.len(), "output")?),
        };
        Ok(MlpModel {
            inputs,
            outputs,
            layers,
            input_scaler,
            output_scaler,
        })
    }
}

fn is_non_finite_token(text: &str) -> bool {
    matches!(text, "NaN" | "Infinity" | "-Infinity")
}

fn join(path: &str, key: &str) -> String {
    if path.is_empty() {
        key.to_string()
    } else {
        format!("{path}.{key}")
    }
}

fn member_of<'n>(members: &'n [(String, Node)], key: &str) -> Option<&'n Node> {
    members.iter().find(|(k, _)| k == key).map(|(_, v)| v)
}

fn member<'n>(node: &'n Node, key: &str) -> Option<&'n Node> {
    match &node.value {
        Value::Object(m) => member_of(m, key),
        _ => None,
    }
}

fn required<'n>(members: &'n [(String, Node)], path: &str, key: &str) -> R<&'n Node> {
    member_of(members, key).ok_or_else(|| ModelJsonError::MissingField {
        path: path.to_string(),
    })
}

impl MlpModel {
    /// Parses and validates a model.json text.
    ///
    /// ```
    /// use tflite_rs::convert::MlpModel;
    /// let m = MlpModel::from_json_str(r#"{"format": "tflite-rs/mlp@1",
    ///   "inputs": ["x"], "outputs": ["y"],
    ///   "layers": [{"type": "dense", "units": 1, "activation": "linear",
    ///               "kernel": [[2.0]], "bias": [0.5]}]}"#).unwrap();
    /// assert_eq!(m.predict(&[1.0]), vec![2.5]);
    /// let e = MlpModel::from_json_str(r#"{"format": "tflite-rs/mlp@1",
    ///   "inputs": ["x"], "outputs": ["y"],
    ///   "layers": [{"type": "dense", "units": 1, "activation": "linear",
    ///               "kernel": [[2.0, 1.0]], "bias": [0.5]}]}"#).unwrap_err();
    /// assert!(e.to_string().starts_with("layers[0].kernel[0]: expected 1 values, found 2"));
    /// ```
    pub fn from_json_str(s: &str) -> Result<MlpModel, ModelJsonError> {
        let root = json::parse(s).map_err(|e| {
            let (line, column) = json::line_col(s, e.offset);
            ModelJsonError::Syntax {
                line,
                column,
                message: e.message,
            }
        })?;
        Ctx { text: s }.model(&root)
    }

    /// Reads and validates a model.json file; errors name the file.
    pub fn from_file(path: &Path) -> Result<MlpModel, ModelJsonError> {
        let text = std::fs::read_to_string(path).map_err(|source| ModelJsonError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        MlpModel::from_json_str(&text).map_err(|e| ModelJsonError::InFile {
            path: path.to_path_buf(),
            error: Box::new(e),
        })
    }

    /// Serialises to model.json with the shortest decimal that round-trips each float, one
    /// kernel row per line. The text parses back to an equal model.
    pub fn to_json_string(&self) -> String {
        let mut s = String::new();
        s.push_str("{\n  \"format\": ");
        push_str_lit(&mut s, FORMAT);
        s.push_str(",\n  \"inputs\": ");
        push_names(&mut s, &self.inputs);
        s.push_str(",\n  \"outputs\": ");
        push_names(&mut s, &self.outputs);
        s.push_str(",\n  \"layers\": [");
        for (i, l) in self.layers.iter().enumerate() {
            if i > 0 {
                s.push(',');
            }
            s.push_str("\n    {\n      \"type\": \"dense\",\n      \"units\": ");
            s.push_str(&l.units.to_string());
            s.push_str(",\n      \"activation\": ");
            push_str_lit(&mut s, l.activation.name());
            if let Activation::LeakyRelu(alpha) = l.activation {
                s.push_str(&format!(",\n      \"negative_slope\": {alpha:?}"));
            }
            s.push_str(",\n      \"kernel\": [");
            for (r, row) in l.kernel.iter().enumerate() {
                if r > 0 {
                    s.push(',');
                }
                s.push_str("\n        ");
                push_f32s(&mut s, row);
            }
            s.push_str("\n      ],\n      \"bias\": ");
            push_f32s(&mut s, &l.bias);
            s.push_str("\n    }");
            if let Some(norm) = &l.layer_norm {
                s.push_str(",\n    {\n      \"type\": \"layer_norm\",\n      \"gamma\": ");
                push_f32s(&mut s, &norm.gamma);
                s.push_str(",\n      \"beta\": ");
                push_f32s(&mut s, &norm.beta);
                s.push_str(&format!(",\n      \"epsilon\": {:?}", norm.epsilon));
                if norm.activation != Activation::Linear {
                    s.push_str(",\n      \"activation\": ");
                    push_str_lit(&mut s, norm.activation.name());
                    if let Activation::LeakyRelu(alpha) = norm.activation {
                        s.push_str(&format!(",\n      \"negative_slope\": {alpha:?}"));
                    }
                }
                s.push_str("\n    }");
            }
        }
        s.push_str("\n  ]");
        for (key, scaler) in [
            ("input_scaler", &self.input_scaler),
            ("output_scaler", &self.output_scaler),
        ] {
            if let Some(sc) = scaler {
                s.push_str(",\n  \"");
                s.push_str(key);
                s.push_str("\": {\n    \"mean\": ");
                push_f64s(&mut s, &sc.mean);
                s.push_str(",\n    \"scale\": ");
                push_f64s(&mut s, &sc.scale);
                s.push_str("\n  }");
            }
        }
        s.push_str("\n}\n");
        s
    }

    /// Number of input columns.
    pub fn input_width(&self) -> usize {
        self.inputs.len()
    }

    /// Number of output columns.
    pub fn output_width(&self) -> usize {
        self.outputs.len()
    }

    /// The float reference forward pass, computed in f64 and rounded once at the end:
    /// the input scaler is applied first and the output scaler inverted last, so the
    /// input is in the data's units (metres) and the output too (radians).
    ///
    /// # Panics
    /// If `input.len()` is not the number of inputs; see [`MlpModel::try_predict`].
    pub fn predict(&self, input: &[f32]) -> Vec<f32> {
        match self.try_predict(input) {
            Ok(y) => y,
            Err(e) => panic!("MlpModel::predict: {e}"),
        }
    }

    /// [`MlpModel::predict`] that reports a wrong input length instead of panicking.
    pub fn try_predict(&self, input: &[f32]) -> Result<Vec<f32>, PredictError> {
        let x: Vec<f64> = input.iter().map(|&v| f64::from(v)).collect();
        Ok(self
            .try_predict_f64(&x)?
            .into_iter()
            .map(|v| v as f32)
            .collect())
    }

    /// The forward pass in f64 on f64 inputs (scalers applied as in [`MlpModel::predict`]).
    pub fn try_predict_f64(&self, input: &[f64]) -> Result<Vec<f64>, PredictError> {
        if input.len() != self.inputs.len() {
            return Err(PredictError {
                expected: self.inputs.len(),
                found: input.len(),
            });
        }
        let mut x = input.to_vec();
        if let Some(sc) = &self.input_scaler {
            for (v, (m, s)) in x.iter_mut().zip(sc.mean.iter().zip(&sc.scale)) {
                *v = (*v - m) / s;
            }
        }
        let mut y = self.forward_standardised(&x);
        if let Some(sc) = &self.output_scaler {
            for (v, (m, s)) in y.iter_mut().zip(sc.mean.iter().zip(&sc.scale)) {
                *v = *v * s + m;
            }
        }
        Ok(y)
    }

    /// The layers alone, in f64, on already standardised inputs (no scalers).
    pub fn forward_standardised(&self, input: &[f64]) -> Vec<f64> {
        let mut x = input.to_vec();
        for layer in &self.layers {
            let mut y: Vec<f64> = layer.bias.iter().map(|&b| f64::from(b)).collect();
            for (xi, row) in x.iter().zip(&layer.kernel) {
                for (yu, &w) in y.iter_mut().zip(row) {
                    *yu += xi * f64::from(w);
                }
            }
            layer.activation.apply_row(&mut y);
            if let Some(norm) = &layer.layer_norm {
                norm.apply_row(&mut y);
            }
            x = y;
        }
        x
    }
}

/// [`MlpModel::try_predict`] got an input row of the wrong length.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PredictError {
    /// The model's number of inputs.
    pub expected: usize,
    /// The row's length.
    pub found: usize,
}

impl fmt::Display for PredictError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "input row has {} values, the model takes {}",
            self.found, self.expected
        )
    }
}

impl std::error::Error for PredictError {}

fn push_str_lit(s: &mut String, v: &str) {
    s.push('"');
    for c in v.chars() {
        match c {
            '"' => s.push_str("\\\""),
            '\\' => s.push_str("\\\\"),
            c if (c as u32) < 0x20 => s.push_str(&format!("\\u{:04x}", c as u32)),
            c => s.push(c),
        }
    }
    s.push('"');
}

fn push_names(s: &mut String, names: &[String]) {
    s.push('[');
    for (i, n) in names.iter().enumerate() {
        if i > 0 {
            s.push_str(", ");
        }
        push_str_lit(s, n);
    }
    s.push(']');
}

// `{:?}` prints the shortest decimal that parses back to the same float (with an exponent
// for very large or small magnitudes, and always a `.` or `e`), which is valid JSON for
// finite values; validation guarantees finiteness.
fn push_f32s(s: &mut String, v: &[f32]) {
    s.push('[');
    for (i, x) in v.iter().enumerate() {
        if i > 0 {
            s.push_str(", ");
        }
        s.push_str(&format!("{x:?}"));
    }
    s.push(']');
}

fn push_f64s(s: &mut String, v: &[f64]) {
    s.push('[');
    for (i, x) in v.iter().enumerate() {
        if i > 0 {
            s.push_str(", ");
        }
        s.push_str(&format!("{x:?}"));
    }
    s.push(']');
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tiny() -> MlpModel {
        MlpModel {
            inputs: vec!["a".into(), "b".into()],
            outputs: vec!["y".into()],
            layers: vec![
                DenseLayer {
                    units: 3,
                    activation: Activation::Relu,
                    kernel: vec![vec![0.1, -0.2, 1e-30], vec![3.0e20, 0.5, -1.0]],
                    bias: vec![0.0, 1.0 / 3.0, -0.0],
                    layer_norm: None,
                },
                DenseLayer {
                    units: 1,
                    activation: Activation::Tanh,
                    kernel: vec![vec![1.5], vec![f32::MIN_POSITIVE], vec![-7.25]],
                    bias: vec![0.125],
                    layer_norm: None,
                },
            ],
            input_scaler: Some(Scaler {
                mean: vec![0.5, -0.1],
                scale: vec![2.0, 0.3],
            }),
            output_scaler: Some(Scaler {
                mean: vec![1.0 / 7.0],
                scale: vec![1e-3],
            }),
        }
    }

    #[test]
    fn round_trips_bit_exactly() {
        let m = tiny();
        let text = m.to_json_string();
        let back = MlpModel::from_json_str(&text).unwrap();
        assert_eq!(back, m);
        for (a, b) in back.layers[0].bias.iter().zip(&m.layers[0].bias) {
            assert_eq!(a.to_bits(), b.to_bits());
        }
        assert_eq!(back.to_json_string(), text);
    }

    fn err(text: &str) -> String {
        MlpModel::from_json_str(text).unwrap_err().to_string()
    }

    fn with_layer1(layer: &str) -> String {
        format!(
            r#"{{"format":"tflite-rs/mlp@1","inputs":["a","b"],"outputs":["y"],"layers":[
            {{"type":"dense","units":2,"activation":"relu","kernel":[[1,2],[3,4]],"bias":[0,0]}},
            {layer}]}}"#
        )
    }

    /// A `layer_norm` entry normalises the dense layer before it: parsed, applied after the
    /// activation, written back as its own entry; misplaced or malformed ones are named.
    #[test]
    fn layer_norm_entries_attach_to_the_dense_layer_before_them() {
        let text = with_layer1(
            r#"{"type":"layer_norm","gamma":[1,2],"beta":[0.5,-0.5],"epsilon":0.01},
            {"type":"dense","units":1,"activation":"linear","kernel":[[1],[1]],"bias":[0]}"#,
        );
        let m = MlpModel::from_json_str(&text).unwrap();
        assert_eq!(m.layers.len(), 2);
        let norm = m.layers[0].layer_norm.as_ref().unwrap();
        assert_eq!(
            (norm.gamma.as_slice(), norm.epsilon),
            (&[1.0, 2.0][..], 0.01)
        );
        assert_eq!(MlpModel::from_json_str(&m.to_json_string()).unwrap(), m);
        // relu(1·1 + 3·2, 2·1 + 4·2) = (7, 10): mean 8.5, variance 2.25.
        let y = m.forward_standardised(&[1.0, 2.0]);
        let r = 1.0 / (2.25f64 + f64::from(0.01f32)).sqrt();
        let want = (-1.5 * r + 0.5) + (1.5 * r * 2.0 - 0.5);
        assert!((y[0] - want).abs() < 1e-12, "{y:?} vs {want}");
        // Keras' default ε.
        let text = with_layer1(r#"{"type":"layer_norm","gamma":[1,1],"beta":[0,0]}"#)
            .replace(r#""outputs":["y"]"#, r#""outputs":["y","z"]"#);
        let m = MlpModel::from_json_str(&text).unwrap();
        assert_eq!(m.layers[0].layer_norm.as_ref().unwrap().epsilon, 1e-3);
        let e = err(&with_layer1(
            r#"{"type":"layer_norm","gamma":[1],"beta":[0,0]}"#,
        ));
        assert!(e.starts_with("layers[1].gamma: expected 2 values"), "{e}");
        let e = err(&with_layer1(
            r#"{"type":"layer_norm","gamma":[1,1],"beta":[0,0],"epsilon":0}"#,
        ));
        assert!(e.starts_with("layers[1].epsilon: must be positive"), "{e}");
        let e = err(&with_layer1(
            r#"{"type":"layer_norm","gamma":[1,1],"beta":[0,0],"axis":-1}"#,
        ));
        assert!(e.contains("layers[1]") && e.contains("axis"), "{e}");
        let twice = r#"{"type":"layer_norm","gamma":[1,1],"beta":[0,0]}"#;
        let e = err(&with_layer1(&format!("{twice},{twice}")));
        assert!(
            e.starts_with("layers[2].type:") && e.contains("follows another layer_norm"),
            "{e}"
        );
        // An activation after the normalisation, with a leaky_relu's slope; a slope without
        // leaky_relu is named.
        let text = with_layer1(
            r#"{"type":"layer_norm","gamma":[1,1],"beta":[0,0],"activation":"leaky_relu","negative_slope":0.5}"#,
        )
        .replace(r#""outputs":["y"]"#, r#""outputs":["y","z"]"#);
        let m = MlpModel::from_json_str(&text).unwrap();
        let norm = m.layers[0].layer_norm.as_ref().unwrap();
        assert_eq!(norm.activation, Activation::LeakyRelu(0.5));
        assert_eq!(MlpModel::from_json_str(&m.to_json_string()).unwrap(), m);
        // (7, 10) normalised is (−1, 1)·(1/√(1 + 0.001/2.25)): the slope halves the first.
        let y = m.forward_standardised(&[1.0, 2.0]);
        assert!((y[0] * 2.0 + y[1]).abs() < 1e-12 && y[1] > 0.99, "{y:?}");
        let e = err(&with_layer1(
            r#"{"type":"layer_norm","gamma":[1,1],"beta":[0,0],"negative_slope":0.5}"#,
        ));
        assert!(
            e.starts_with("layers[1].negative_slope: applies to activation leaky_relu only"),
            "{e}"
        );
        let first = r#"{"format":"tflite-rs/mlp@1","inputs":["a","b"],"outputs":["y"],"layers":[
            {"type":"layer_norm","gamma":[1,1],"beta":[0,0]}]}"#;
        let e = err(first);
        assert!(
            e.starts_with("layers[0].type:") && e.contains("it is first"),
            "{e}"
        );
    }

    #[test]
    fn leaky_relu_takes_its_slope_from_negative_slope() {
        let layer = |extra: &str| {
            with_layer1(&format!(
                r#"{{"type":"dense","units":1,"activation":"leaky_relu",{extra}"kernel":[[1],[2]],"bias":[0]}}"#
            ))
        };
        let m = MlpModel::from_json_str(&layer(r#""negative_slope":0.125,"#)).unwrap();
        assert_eq!(m.layers[1].activation, Activation::LeakyRelu(0.125));
        let text = m.to_json_string();
        assert!(text.contains("\"negative_slope\": 0.125"), "{text}");
        assert_eq!(MlpModel::from_json_str(&text).unwrap(), m);
        // Without it: Keras' default, 0.2.
        let m = MlpModel::from_json_str(&layer("")).unwrap();
        assert_eq!(m.layers[1].activation, Activation::LeakyRelu(0.2));
        let e = err(&layer(r#""negative_slope":1e39,"#));
        assert!(
            e.starts_with("layers[1].negative_slope: 1e39 is not a finite float32"),
            "{e}"
        );
        let e = err(&with_layer1(
            r#"{"type":"dense","units":1,"activation":"tanh","negative_slope":0.1,"kernel":[[1],[2]],"bias":[0]}"#,
        ));
        assert!(
            e.starts_with(
                "layers[1].negative_slope: applies to activation leaky_relu only, not tanh"
            ),
            "{e}"
        );
    }

    #[test]
    fn errors_name_the_json_path() {
        let e = err(&with_layer1(
            r#"{"type":"dense","units":1,"activation":"linear","kernel":[[1],[2,3]],"bias":[0]}"#,
        ));
        assert!(
            e.starts_with("layers[1].kernel[1]: expected 1 values, found 2"),
            "{e}"
        );
        let e = err(&with_layer1(
            r#"{"type":"dense","units":1,"activation":"linear","kernel":[[1]],"bias":[0]}"#,
        ));
        assert!(
            e.starts_with("layers[1].kernel: expected 2 rows, found 1 (one per unit of layers[0]"),
            "{e}"
        );
        let e = err(&with_layer1(
            r#"{"type":"dense","units":1,"activation":"swish","kernel":[[1],[2]],"bias":[0]}"#,
        ));
        assert!(
            e.starts_with("layers[1].activation: unknown activation \"swish\""),
            "{e}"
        );
        let e = err(&with_layer1(
            r#"{"type":"conv2d","units":1,"activation":"linear","kernel":[[1],[2]],"bias":[0]}"#,
        ));
        assert!(
            e.starts_with("layers[1].type: unknown layer type \"conv2d\""),
            "{e}"
        );
        let e = err(&with_layer1(
            r#"{"type":"dense","units":1,"activation":"linear","kernel":[[1],[2]]}"#,
        ));
        assert_eq!(e, "layers[1].bias: missing");
        let e = err(&with_layer1(
            r#"{"type":"dense","units":1,"activation":"linear","kernel":[[1],[NaN]],"bias":[0]}"#,
        ));
        assert!(
            e.starts_with("layers[1].kernel[1][0]: NaN is not a finite float32 (line 3"),
            "{e}"
        );
        // Finite in f64 but not in float32: the usual way an infinity arrives.
        let e = err(&with_layer1(
            r#"{"type":"dense","units":1,"activation":"linear","kernel":[[1],[2]],"bias":[1e39]}"#,
        ));
        assert!(
            e.starts_with("layers[1].bias[0]: 1e39 is not a finite float32"),
            "{e}"
        );
        let e = err(&with_layer1(
            r#"{"type":"dense","units":1,"activation":"linear","kernel":[[1],[2]],"bias":[-Infinity]}"#,
        ));
        assert!(e.starts_with("layers[1].bias[0]: -Infinity"), "{e}");
        let e = err(&with_layer1(
            r#"{"type":"dense","units":2,"activation":"linear","kernel":[[1,1],[2,2]],"bias":[0,0]}"#,
        ));
        assert!(
            e.starts_with("layers[1].units: the last layer has 2 units"),
            "{e}"
        );
        let e = err(&with_layer1(
            r#"{"type":"dense","units":1.5,"activation":"linear","kernel":[[1],[2]],"bias":[0]}"#,
        ));
        assert!(
            e.starts_with("layers[1].units: expected a whole number"),
            "{e}"
        );
        let e = err(&with_layer1(
            r#"{"type":"dense","units":1,"activation":"linear","kernel":[[1],[2]],"bias":[0],"bais":[0]}"#,
        ));
        assert!(e.starts_with("layers[1].bais: unknown member"), "{e}");
        let e = err(&with_layer1(
            r#"{"type":"dense","units":1,"activation":"linear","kernel":[[1],["2"]],"bias":[0]}"#,
        ));
        assert!(
            e.starts_with("layers[1].kernel[1][0]: expected a number, found a string"),
            "{e}"
        );
    }

    #[test]
    fn top_level_and_scaler_errors() {
        assert!(err("{").starts_with("line 1, column 2:"));
        assert_eq!(
            err(r#"{"format":"keras","inputs":[],"outputs":[],"layers":[]}"#),
            "format: \"keras\" is not supported (expected \"tflite-rs/mlp@1\")"
        );
        assert_eq!(err(r#"{"inputs":["a"]}"#), "format: missing");
        let base = with_layer1(
            r#"{"type":"dense","units":1,"activation":"linear","kernel":[[1],[2]],"bias":[0]}"#,
        );
        let scaled = |s: &str| format!("{},{s}}}", base.trim_end().trim_end_matches('}'));
        let e = err(&scaled(r#""input_scaler":{"mean":[0],"scale":[1,1]}"#));
        assert!(
            e.starts_with("input_scaler.mean: expected 2 values, found 1 (one per input"),
            "{e}"
        );
        let e = err(&scaled(r#""output_scaler":{"mean":[0],"scale":[0]}"#));
        assert!(
            e.starts_with("output_scaler.scale[0]: scale must not be zero"),
            "{e}"
        );
        let e = err(&scaled(r#""output_scaler":{"mean":[1e400],"scale":[1]}"#));
        assert!(
            e.starts_with("output_scaler.mean[0]: 1e400 is not a finite"),
            "{e}"
        );
        let ok = MlpModel::from_json_str(&scaled(r#""output_scaler":null"#)).unwrap();
        assert!(ok.output_scaler.is_none());
    }

    #[test]
    fn predict_applies_scalers() {
        let m = tiny();
        let x = [1.0f32, 2.0];
        let xs = [(1.0 - 0.5) / 2.0, (2.0 - -0.1f64) / 0.3];
        let h: Vec<f64> = (0..3)
            .map(|u| {
                let v = f64::from(m.layers[0].bias[u])
                    + xs[0] * f64::from(m.layers[0].kernel[0][u])
                    + xs[1] * f64::from(m.layers[0].kernel[1][u]);
                v.max(0.0)
            })
            .collect();
        let o = (0.125 + h[0] * 1.5 + h[1] * f64::from(f32::MIN_POSITIVE) + h[2] * -7.25f64).tanh();
        let want = (o * 1e-3 + 1.0 / 7.0) as f32;
        assert_eq!(m.predict(&x), vec![want]);
        assert_eq!(
            m.try_predict(&[1.0]).unwrap_err().to_string(),
            "input row has 1 values, the model takes 2"
        );
    }

    #[test]
    fn activations_match_their_definitions() {
        assert_eq!(Activation::Relu6.apply(7.0), 6.0);
        assert_eq!(Activation::Relu6.apply(-1.0), 0.0);
        assert_eq!(Activation::Sigmoid.apply(0.0), 0.5);
        assert_eq!(Activation::Linear.apply(-3.0), -3.0);
        assert_eq!(Activation::Gelu.apply(0.0), 0.0);
        assert!((Activation::Gelu.apply(1.0) - 0.841_344_746_068_542_9).abs() < 1e-15);
        assert!((Activation::GeluTanh.apply(1.0) - 0.841_191_990_607_477_2).abs() < 1e-12);
        assert_eq!(Activation::Silu.apply(0.0), 0.0);
        assert!((Activation::Silu.apply(2.0) - 2.0 / (1.0 + (-2.0f64).exp())).abs() < 1e-15);
        assert_eq!(Activation::HardSwish.apply(-3.0), 0.0);
        assert_eq!(Activation::HardSwish.apply(3.0), 3.0);
        assert_eq!(Activation::HardSwish.apply(1.0), 4.0 / 6.0);
        assert_eq!(Activation::Exponential.apply(0.0), 1.0);
        assert_eq!(Activation::LeakyRelu(0.25).apply(-2.0), -0.5);
        assert_eq!(Activation::Elu.apply(2.5), 2.5);
        assert_eq!(Activation::Selu.apply(2.0), 2.0 * Activation::SELU_SCALE);
        // Keras' selu(-1) = scale · alpha · (e^-1 − 1).
        assert!((Activation::Selu.apply(-1.0) - (-1.111_330_737_812_562_2)).abs() < 1e-12);
        assert!((Activation::Elu.apply(-1.0) - (-0.632_120_558_828_557_7)).abs() < 1e-15);
        assert_eq!(Activation::LeakyRelu(0.25).apply(3.0), 3.0);
        assert_eq!(
            Activation::LeakyRelu(0.25).to_string(),
            "leaky_relu (negative slope 0.25)"
        );
        let mut row = [1.0, 2.0, 3.0, 1000.0];
        Activation::Softmax.apply_row(&mut row);
        assert_eq!(row, [0.0, 0.0, 0.0, 1.0]);
        let mut row = [0.5, 0.5];
        Activation::Softmax.apply_row(&mut row);
        assert_eq!(row, [0.5, 0.5]);
        let mut row = [1.0, 2.0, 3.0, 1000.0];
        Activation::LogSoftmax.apply_row(&mut row);
        assert_eq!(row, [-999.0, -998.0, -997.0, 0.0]);
        let mut row = [0.5, 1.5, -2.0];
        let mut soft = row;
        Activation::LogSoftmax.apply_row(&mut row);
        Activation::Softmax.apply_row(&mut soft);
        for (l, p) in row.iter().zip(soft) {
            assert!((l - p.ln()).abs() < 1e-15, "{row:?} {soft:?}");
        }
        let mut row = [-1.0, 7.0];
        Activation::Relu6.apply_row(&mut row);
        assert_eq!(row, [0.0, 6.0]);
        let names: Vec<&str> = Activation::ALL.iter().map(|a| a.name()).collect();
        assert_eq!(names.join(", "), Activation::NAMES);
        for a in Activation::ALL {
            assert_eq!(Activation::from_name(a.name()), Some(a));
        }
    }
}
