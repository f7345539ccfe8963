//! The kinematics data set: the authors' grid (or any other), its CSV form, the standardiser
//! and the seeded train/test split that training and evaluation share.
//!
//! The authors' grid (PAPER.md): frame sizes B, D, H each in `arange(1, 7, 0.5)` (12 values),
//! drum radius 0.008 m, and for each frame the targets `x ∈ arange(0, B, 1)`,
//! `y ∈ arange(0, D, 1)`, `z ∈ arange(0, H, 1)`: 110,592 rows. Rows come in the authors' loop
//! order: B, D, H, r outermost (in that order), then x, y, z (z fastest).
//!
//! CSV columns: `x,y,z,b,d,h,r,theta0,theta1,theta2,theta3`, where `b, d, h` are the frame's
//! B, D, H (the authors' names; not the box robot's body) and `thetaI` is the rotation of the
//! drum of cable L(I+1) from home, in radians. Floats are printed in the shortest form that
//! parses back to the same `f64`.
//!
//! ```
//! use tflite_rs::dataset::{generate, GridSpec};
//!
//! let rows = generate(&GridSpec::default())?;
//! assert_eq!(rows.len(), 110_592);
//! # Ok::<(), tflite_rs::dataset::DatasetError>(())
//! ```

use std::fmt;
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};

use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::kinematics::{
    DrumRotations, Frame, KinematicsError, Position, Robot, Shown, PAPER_DRUM_RADIUS,
};

/// The network's inputs, in CSV column order: target x, y, z and the frame's B, D, H (the
/// authors call them b, d, h).
pub const FEATURES: [&str; 6] = ["x", "y", "z", "b", "d", "h"];

/// The network's outputs: the four drum rotations from home, cables L1..L4.
pub const TARGETS: [&str; 4] = ["theta0", "theta1", "theta2", "theta3"];

/// Every CSV column, in order: the features, the drum radius `r`, the targets.
pub const COLUMNS: [&str; 11] = [
    "x", "y", "z", "b", "d", "h", "r", "theta0", "theta1", "theta2", "theta3",
];

/// The CSV header line (without the newline).
pub const HEADER: &str = "x,y,z,b,d,h,r,theta0,theta1,theta2,theta3";

/// Why a data set cannot be made or read.
#[derive(Debug)]
pub enum DatasetError {
    /// A grid parameter is unusable.
    InvalidSpec {
        /// Which parameter (`"step"`, `"sizes"`, `"radii"`).
        field: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// A `FROM:TO:STEP` range could not be parsed or is empty.
    InvalidRange {
        /// The text given.
        text: String,
        /// What is wrong with it.
        reason: String,
    },
    /// The grid has more rows than memory can hold.
    TooLarge {
        /// The number of rows it would have.
        rows: u128,
    },
    /// The kinematics refused a grid point (only possible for a grid not made by
    /// [`GridSpec`]'s own rules, kept so no error is ever swallowed).
    Kinematics {
        /// Index of the row in the grid.
        row: usize,
        /// The kinematics' reason.
        source: KinematicsError,
    },
    /// A CSV file could not be opened or read.
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's reason.
        source: std::io::Error,
    },
    /// A CSV file has the wrong content.
    Csv {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// 1-based column number and column name, when the problem is in one field.
        column: Option<(usize, &'static str)>,
        /// What is wrong.
        reason: String,
    },
}

impl fmt::Display for DatasetError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DatasetError::InvalidSpec { field, reason } => write!(f, "grid {field}: {reason}"),
            DatasetError::InvalidRange { text, reason } => {
                write!(f, "range '{text}' (FROM:TO:STEP): {reason}")
            }
            DatasetError::TooLarge { rows } => write!(
                f,
                "the grid would have {rows} rows, more than fit in memory; use a larger step or fewer sizes"
            ),
            DatasetError::Kinematics { row, source } => write!(f, "grid row {row}: {source}"),
            DatasetError::Io { path, source } => write!(f, "{}: {source}", path.display()),
            DatasetError::Csv {
                path,
                line,
                column,
                reason,
            } => match column {
                Some((index, name)) => write!(
                    f,
                    "{}:{line}: column {index} ({name}): {reason}",
                    path.display()
                ),
                None => write!(f, "{}:{line}: {reason}", path.display()),
            },
        }
    }
}

impl std::error::Error for DatasetError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            DatasetError::Kinematics { source, .. } => Some(source),
            DatasetError::Io { source, .. } => Some(source),
            _ => None,
        }
    }
}

/// `numpy.arange(start, stop, step)` for floats, exactly: `ceil((stop − start) / step)` values,
/// the first `start`, the second `start + step`, then `start + i·δ` with
/// `δ = (start + step) − start` (numpy fills from the first two elements, so δ is the step as
/// rounded at `start`, not `step` itself).
///
/// This collects [`Arange`]; iterate that instead for a range too long to hold.
pub fn arange(start: f64, stop: f64, step: f64) -> Vec<f64> {
    Arange::new(start, stop, step).collect()
}

/// The values of `numpy.arange(start, stop, step)`, lazily (see [`arange`] for the exact
/// rule). Cheap to clone; computes each value from its index, so no error accumulates.
#[derive(Debug, Clone, PartialEq)]
pub struct Arange {
    start: f64,
    step: f64,
    delta: f64,
    next: usize,
    len: usize,
}

impl Arange {
    /// The range `numpy.arange(start, stop, step)`.
    pub fn new(start: f64, stop: f64, step: f64) -> Arange {
        Arange {
            start,
            step,
            delta: (start + step) - start,
            next: 0,
            len: arange_len(start, stop, step),
        }
    }

    /// The `i`-th value (whether or not `i` is within the range).
    pub fn value(&self, i: usize) -> f64 {
        match i {
            0 => self.start,
            1 => self.start + self.step,
            _ => self.start + i as f64 * self.delta,
        }
    }
}

impl Iterator for Arange {
    type Item = f64;

    fn next(&mut self) -> Option<f64> {
        (self.next < self.len).then(|| {
            self.next += 1;
            self.value(self.next - 1)
        })
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        let left = self.len - self.next;
        (left, Some(left))
    }
}

impl ExactSizeIterator for Arange {}

/// The number of values `numpy.arange(start, stop, step)` has (0 for an empty, reversed or
/// non-finite range).
pub fn arange_len(start: f64, stop: f64, step: f64) -> usize {
    let n = ((stop - start) / step).ceil();
    if n.is_finite() && n > 0.0 {
        // `as` saturates: an absurd length becomes usize::MAX and fails any allocation check.
        n as usize
    } else {
        0
    }
}

/// The most sizes a [`SizeRange`] may give: B, D and H each take every size, so even this
/// many is 10¹² frames.
pub const MAX_SIZES: usize = 10_000;

/// A `FROM:TO:STEP` range of frame sizes, meaning `numpy.arange(FROM, TO, STEP)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SizeRange {
    /// First value, inclusive.
    pub from: f64,
    /// End, exclusive.
    pub to: f64,
    /// Spacing, positive.
    pub step: f64,
}

impl SizeRange {
    /// The values, exactly as numpy's `arange` gives them.
    pub fn values(&self) -> Vec<f64> {
        arange(self.from, self.to, self.step)
    }
}

impl std::str::FromStr for SizeRange {
    type Err = DatasetError;

    /// Parses `FROM:TO:STEP`; all three finite, `STEP > 0`, `FROM > 0` (a size is a length)
    /// and at least one value.
    fn from_str(text: &str) -> Result<SizeRange, DatasetError> {
        let err = |reason: String| DatasetError::InvalidRange {
            text: text.to_string(),
            reason,
        };
        let parts: Vec<&str> = text.split(':').collect();
        if parts.len() != 3 {
            return Err(err(format!(
                "expected three numbers separated by ':', found {} part{}",
                parts.len(),
                if parts.len() == 1 { "" } else { "s" }
            )));
        }
        let mut values = [0.0; 3];
        for ((name, part), value) in ["FROM", "TO", "STEP"].iter().zip(&parts).zip(&mut values) {
            *value = part
                .trim()
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| err(format!("{name} '{part}' is not a finite number")))?;
        }
        let [from, to, step] = values;
        if step <= 0.0 {
            return Err(err(format!("STEP must be positive, got {}", Shown(step))));
        }
        if from <= 0.0 {
            return Err(err(format!(
                "FROM must be positive (frame sizes are lengths in metres), got {}",
                Shown(from)
            )));
        }
        if to <= from {
            return Err(err(format!(
                "TO ({}) must be greater than FROM ({}): the range is empty (TO is exclusive)",
                Shown(to),
                Shown(from)
            )));
        }
        let count = ((to - from) / step).ceil();
        if count > MAX_SIZES as f64 {
            return Err(err(format!(
                "gives {count:.2e} sizes, more than {MAX_SIZES} (the grid has sizes³ frames)"
            )));
        }
        Ok(SizeRange { from, to, step })
    }
}

/// Which grid to generate. [`Default`] is the authors' grid.
#[derive(Debug, Clone, PartialEq)]
pub struct GridSpec {
    /// Frame sizes; B, D and H each run over all of them (`arange(1, 7, 0.5)` by default).
    pub sizes: Vec<f64>,
    /// Drum radii, metres (`[0.008]` by default).
    pub radii: Vec<f64>,
    /// Spacing of the targets: `x ∈ arange(0, B, step)` and likewise y, z (1 m by default).
    pub step: f64,
}

impl Default for GridSpec {
    fn default() -> GridSpec {
        GridSpec {
            sizes: arange(1.0, 7.0, 0.5),
            radii: vec![PAPER_DRUM_RADIUS],
            step: 1.0,
        }
    }
}

impl GridSpec {
    /// Checks every parameter: at least one size and radius, all positive and finite, and a
    /// positive, finite step.
    pub fn validate(&self) -> Result<(), DatasetError> {
        let invalid = |field, reason| Err(DatasetError::InvalidSpec { field, reason });
        if !(self.step.is_finite() && self.step > 0.0) {
            return invalid(
                "step",
                format!(
                    "must be a positive, finite length in metres, got {}",
                    Shown(self.step)
                ),
            );
        }
        for (field, list, what) in [
            ("sizes", &self.sizes, "frame size"),
            ("radii", &self.radii, "drum radius"),
        ] {
            if list.is_empty() {
                return invalid(field, format!("needs at least one {what}"));
            }
            if let Some((i, v)) = list
                .iter()
                .enumerate()
                .find(|(_, v)| !(v.is_finite() && **v > 0.0))
            {
                return invalid(
                    field,
                    format!(
                        "{what} #{} must be a positive, finite length in metres, got {}",
                        i + 1,
                        Shown(*v)
                    ),
                );
            }
        }
        Ok(())
    }

    /// The number of rows the grid has, after [`GridSpec::validate`]. Counted exactly, without
    /// generating anything.
    pub fn row_count(&self) -> Result<u128, DatasetError> {
        self.validate()?;
        let per_axis: u128 = self
            .sizes
            .iter()
            .map(|&s| arange_len(0.0, s, self.step) as u128)
            .sum();
        // Each factor is far below 2^64, so the product of three and a radius count fits.
        Ok(per_axis
            .saturating_mul(per_axis)
            .saturating_mul(per_axis)
            .saturating_mul(self.radii.len() as u128))
    }

    /// The grid's samples in the authors' order, computed lazily (the CLI streams them).
    pub fn samples(
        &self,
    ) -> Result<impl Iterator<Item = Result<Sample, DatasetError>> + '_, DatasetError> {
        self.validate()?;
        let step = self.step;
        let frames = self.sizes.iter().flat_map(move |&b| {
            self.sizes.iter().flat_map(move |&d| {
                self.sizes.iter().flat_map(move |&h| {
                    self.radii.iter().map(move |&r| {
                        (
                            Frame {
                                breadth: b,
                                depth: d,
                                height: h,
                            },
                            r,
                        )
                    })
                })
            })
        });
        // Lazy all the way down: a grid too large to hold can still be streamed.
        let targets = frames.flat_map(move |(frame, r)| {
            let robot = Robot::point(frame, r);
            let zs = Arange::new(0.0, frame.height, step);
            let ys = Arange::new(0.0, frame.depth, step);
            Arange::new(0.0, frame.breadth, step).flat_map(move |x| {
                let zs = zs.clone();
                ys.clone().flat_map(move |y| {
                    zs.clone()
                        .map(move |z| (robot, frame, r, Position::new(x, y, z)))
                })
            })
        });
        Ok(targets
            .enumerate()
            .map(|(row, (robot, frame, r, position))| {
                let rotations = robot
                    .and_then(|robot| robot.inverse(position))
                    .map_err(|source| DatasetError::Kinematics { row, source })?;
                Ok(Sample {
                    position,
                    frame,
                    drum_radius: r,
                    rotations,
                })
            }))
    }
}

/// One row of the data set.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// The target, metres.
    pub position: Position,
    /// The frame B, D, H, metres.
    pub frame: Frame,
    /// The drum radius r, metres.
    pub drum_radius: f64,
    /// The drum rotations from home that reach the target, radians.
    pub rotations: DrumRotations,
}

impl Sample {
    /// The network's inputs, in [`FEATURES`] order: x, y, z, B, D, H.
    pub fn features(&self) -> [f64; 6] {
        let Position { x, y, z } = self.position;
        let Frame {
            breadth,
            depth,
            height,
        } = self.frame;
        [x, y, z, breadth, depth, height]
    }

    /// The network's outputs, in [`TARGETS`] order: θ0..θ3.
    pub fn targets(&self) -> [f64; 4] {
        self.rotations.0
    }

    /// All eleven CSV fields, in [`COLUMNS`] order.
    pub fn fields(&self) -> [f64; 11] {
        let f = self.features();
        let t = self.targets();
        [
            f[0],
            f[1],
            f[2],
            f[3],
            f[4],
            f[5],
            self.drum_radius,
            t[0],
            t[1],
            t[2],
            t[3],
        ]
    }

    /// The sample whose CSV fields are `fields` ([`COLUMNS`] order), unchecked.
    pub fn from_fields(fields: [f64; 11]) -> Sample {
        let [x, y, z, breadth, depth, height, drum_radius, t0, t1, t2, t3] = fields;
        Sample {
            position: Position::new(x, y, z),
            frame: Frame {
                breadth,
                depth,
                height,
            },
            drum_radius,
            rotations: DrumRotations([t0, t1, t2, t3]),
        }
    }
}

/// The whole grid in memory (110,592 samples, about 10 MB, for the default).
pub fn generate(spec: &GridSpec) -> Result<Vec<Sample>, DatasetError> {
    let rows = spec.row_count()?;
    let mut out = Vec::new();
    usize::try_from(rows)
        .ok()
        .and_then(|n| out.try_reserve_exact(n).ok())
        .ok_or(DatasetError::TooLarge { rows })?;
    for sample in spec.samples()? {
        out.push(sample?);
    }
    Ok(out)
}

/// Writes the header line.
pub fn write_header<W: Write + ?Sized>(w: &mut W) -> std::io::Result<()> {
    writeln!(w, "{HEADER}")
}

/// Writes one sample as a CSV line, floats in shortest round-trip form.
pub fn write_row<W: Write + ?Sized>(w: &mut W, sample: &Sample) -> std::io::Result<()> {
    let [a, b, c, d, e, f, g, h, i, j, k] = sample.fields();
    writeln!(w, "{a},{b},{c},{d},{e},{f},{g},{h},{i},{j},{k}")
}

/// Writes `samples` as CSV: [`HEADER`], then one line per sample. `w` should be buffered.
pub fn write_csv<W: Write>(samples: &[Sample], mut w: W) -> std::io::Result<()> {
    write_header(&mut w)?;
    for s in samples {
        write_row(&mut w, s)?;
    }
    w.flush()
}

/// Reads a data-set CSV file (as [`write_csv`] writes it). Errors name the file, the line and,
/// for a bad field, the column.
pub fn read_csv(path: &Path) -> Result<Vec<Sample>, DatasetError> {
    let file = std::fs::File::open(path).map_err(|source| DatasetError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    read_csv_from(std::io::BufReader::new(file), path)
}

/// Like [`read_csv`], from any reader; `path` is only used in error messages.
///
/// Accepts `\n` or `\r\n` line ends and a missing final newline; rejects a wrong header, a row
/// with the wrong number of fields, a field that is not a finite number, a frame dimension or
/// drum radius that is not positive, and blank lines.
pub fn read_csv_from<R: BufRead>(reader: R, path: &Path) -> Result<Vec<Sample>, DatasetError> {
    let csv_err = |line: usize, column: Option<usize>, reason: String| DatasetError::Csv {
        path: path.to_path_buf(),
        line,
        column: column.map(|c| (c + 1, COLUMNS[c])),
        reason,
    };
    let mut samples = Vec::new();
    let mut saw_header = false;
    for (i, line) in reader.lines().enumerate() {
        let number = i + 1;
        let line = line.map_err(|source| match source.kind() {
            std::io::ErrorKind::InvalidData => {
                csv_err(number, None, "is not valid UTF-8 text".to_string())
            }
            _ => DatasetError::Io {
                path: path.to_path_buf(),
                source,
            },
        })?;
        let line = line.strip_suffix('\r').unwrap_or(&line);
        if !saw_header {
            let header = line.strip_prefix('\u{feff}').unwrap_or(line);
            if header != HEADER {
                return Err(csv_err(
                    number,
                    None,
                    format!(
                        "expected the header '{HEADER}', found '{}'",
                        abbreviate(header)
                    ),
                ));
            }
            saw_header = true;
            continue;
        }
        if line.is_empty() {
            return Err(csv_err(number, None, "blank line".to_string()));
        }
        let mut fields = [0.0; 11];
        let mut count = 0;
        for (c, text) in line.split(',').enumerate() {
            count += 1;
            if c >= fields.len() {
                continue;
            }
            fields[c] = text
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| {
                    csv_err(
                        number,
                        Some(c),
                        format!("'{}' is not a finite number", abbreviate(text)),
                    )
                })?;
        }
        if count != fields.len() {
            return Err(csv_err(
                number,
                None,
                format!("expected {} fields, found {count}", fields.len()),
            ));
        }
        // Frame B, D, H and the drum radius are lengths the kinematics divide by.
        if let Some((c, &v)) = fields
            .iter()
            .enumerate()
            .take(7)
            .skip(3)
            .find(|(_, v)| **v <= 0.0)
        {
            return Err(csv_err(
                number,
                Some(c),
                format!("must be positive (a length in metres), got {}", Shown(v)),
            ));
        }
        samples.push(Sample::from_fields(fields));
    }
    if !saw_header {
        return Err(csv_err(
            1,
            None,
            format!("the file is empty; expected the header '{HEADER}'"),
        ));
    }
    Ok(samples)
}

/// At most 40 characters of `text`, for error messages about arbitrary input.
fn abbreviate(text: &str) -> String {
    const MAX: usize = 40;
    match text.char_indices().nth(MAX) {
        Some((cut, _)) => format!("{}...", &text[..cut]),
        None => text.to_string(),
    }
}

/// Per-column z-score standardisation: `x' = (x − mean) / scale`, where `scale` is the
/// population standard deviation (divide by n, as numpy's `std` and scikit-learn's
/// `StandardScaler` do). A constant column (standard deviation 0, e.g. the drum radius of the
/// authors' grid) gets scale 1, so it is only centred, never divided by zero.
#[derive(Debug, Clone, PartialEq)]
pub struct Standardiser {
    /// Per-column mean.
    pub mean: Vec<f64>,
    /// Per-column population standard deviation (1 for a constant column).
    pub scale: Vec<f64>,
}

/// Why a [`Standardiser`] cannot be fitted.
#[derive(Debug, Clone, PartialEq)]
pub enum StandardiserError {
    /// No rows to fit on.
    Empty,
    /// A row has a different number of columns from the first.
    RaggedRow {
        /// 0-based index of the row.
        row: usize,
        /// Its length.
        len: usize,
        /// The first row's length.
        expected: usize,
    },
    /// A value is infinite or NaN.
    NonFinite {
        /// 0-based row index.
        row: usize,
        /// 0-based column index.
        column: usize,
        /// The value.
        value: f64,
    },
}

impl fmt::Display for StandardiserError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            StandardiserError::Empty => write!(f, "cannot fit a standardiser on no rows"),
            StandardiserError::RaggedRow { row, len, expected } => {
                write!(f, "row {row} has {len} columns but row 0 has {expected}")
            }
            StandardiserError::NonFinite { row, column, value } => write!(
                f,
                "row {row}, column {column}: {value} is not a finite number"
            ),
        }
    }
}

impl std::error::Error for StandardiserError {}

impl Standardiser {
    /// Fits mean and population standard deviation per column (two passes, so no
    /// catastrophic cancellation). An empty slice gives a standardiser with no columns.
    ///
    /// # Panics
    /// If the rows have different lengths or hold a non-finite value; use
    /// [`Standardiser::try_fit`] for data that has not been checked.
    pub fn fit<R: AsRef<[f64]>>(rows: &[R]) -> Standardiser {
        match Standardiser::try_fit(rows) {
            Ok(s) => s,
            Err(StandardiserError::Empty) => Standardiser {
                mean: Vec::new(),
                scale: Vec::new(),
            },
            Err(e) => panic!("Standardiser::fit: {e}"),
        }
    }

    /// Like [`Standardiser::fit`], with an error instead of a panic (and for no rows).
    pub fn try_fit<R: AsRef<[f64]>>(rows: &[R]) -> Result<Standardiser, StandardiserError> {
        let first = rows.first().ok_or(StandardiserError::Empty)?.as_ref();
        let columns = first.len();
        let mut sum = vec![0.0; columns];
        for (row, r) in rows.iter().enumerate() {
            let r = r.as_ref();
            if r.len() != columns {
                return Err(StandardiserError::RaggedRow {
                    row,
                    len: r.len(),
                    expected: columns,
                });
            }
            for (column, (&value, s)) in r.iter().zip(&mut sum).enumerate() {
                if !value.is_finite() {
                    return Err(StandardiserError::NonFinite { row, column, value });
                }
                *s += value;
            }
        }
        let n = rows.len() as f64;
        let mean: Vec<f64> = sum.iter().map(|s| s / n).collect();
        let mut squares = vec![0.0; columns];
        for r in rows {
            for ((&value, &m), q) in r.as_ref().iter().zip(&mean).zip(&mut squares) {
                *q += (value - m) * (value - m);
            }
        }
        let scale = squares
            .iter()
            .map(|q| {
                let std = (q / n).sqrt();
                if std > 0.0 {
                    std
                } else {
                    1.0
                }
            })
            .collect();
        Ok(Standardiser { mean, scale })
    }

    /// The number of columns.
    pub fn columns(&self) -> usize {
        self.mean.len()
    }

    /// Standardises `row` in place: `x' = (x − mean) / scale`.
    ///
    /// # Panics
    /// If `row` does not have [`Standardiser::columns`] values.
    pub fn apply(&self, row: &mut [f64]) {
        self.check_len(row.len());
        for ((x, m), s) in row.iter_mut().zip(&self.mean).zip(&self.scale) {
            *x = (*x - m) / s;
        }
    }

    /// Undoes [`Standardiser::apply`] in place: `x = x'·scale + mean`.
    ///
    /// # Panics
    /// If `row` does not have [`Standardiser::columns`] values.
    pub fn invert(&self, row: &mut [f64]) {
        self.check_len(row.len());
        for ((x, m), s) in row.iter_mut().zip(&self.mean).zip(&self.scale) {
            *x = *x * s + m;
        }
    }

    fn check_len(&self, len: usize) {
        assert_eq!(
            len,
            self.columns(),
            "Standardiser: row has {len} values, the standardiser {} columns",
            self.columns()
        );
    }
}

/// Row indices of a train/test split.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Split {
    /// Training rows, in shuffled order.
    pub train: Vec<usize>,
    /// Test rows, in shuffled order.
    pub test: Vec<usize>,
}

/// Shuffles `0..n` with `ChaCha8Rng::seed_from_u64(seed)` (the same permutation on every
/// platform and every run) and puts the first `round(n · test_fraction)` indices in the test
/// set, the rest in the training set. The authors' grid with 0.3 gives 33,178 test and 77,414
/// training rows.
///
/// # Panics
/// If `test_fraction` is not within `[0, 1]`; use [`try_split`] for unchecked input.
pub fn split(n: usize, test_fraction: f64, seed: u64) -> Split {
    match try_split(n, test_fraction, seed) {
        Ok(s) => s,
        Err(e) => panic!("split: {e}"),
    }
}

/// Like [`split`], with an error for a test fraction outside `[0, 1]` (or NaN).
pub fn try_split(n: usize, test_fraction: f64, seed: u64) -> Result<Split, DatasetError> {
    if !(0.0..=1.0).contains(&test_fraction) {
        return Err(DatasetError::InvalidSpec {
            field: "test_fraction",
            reason: format!("must be within [0, 1], got {test_fraction}"),
        });
    }
    let test_len = ((n as f64) * test_fraction).round() as usize;
    let mut order: Vec<usize> = (0..n).collect();
    order.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
    let train = order.split_off(test_len.min(n));
    Ok(Split { train, test: order })
}
