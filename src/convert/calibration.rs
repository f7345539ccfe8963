//! Calibration rows for `--quantize int8`: read from a CSV whose header names the columns
//! (any order, extra columns such as targets ignored), or taken from the kinematics grid.

use std::fmt;
use std::path::{Path, PathBuf};

/// Why a calibration file could not be used.
#[derive(Debug)]
pub enum CalibrationError {
    /// The file could not be read.
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The file has no header line.
    Empty {
        /// The file.
        path: PathBuf,
    },
    /// A model input has no column of that name.
    MissingColumn {
        /// The file.
        path: PathBuf,
        /// The input's name.
        column: String,
        /// The header found.
        header: Vec<String>,
    },
    /// A line with the wrong number of fields, or a field that is not a finite number.
    BadValue {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// The column's name.
        column: String,
        /// What is wrong.
        message: String,
    },
    /// A header but no data rows.
    NoRows {
        /// The file.
        path: PathBuf,
    },
}

impl fmt::Display for CalibrationError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CalibrationError::Io { path, source } => write!(f, "{}: {source}", path.display()),
            CalibrationError::Empty { path } => {
                write!(f, "{}: empty file (expected a header line)", path.display())
            }
            CalibrationError::MissingColumn {
                path,
                column,
                header,
            } => write!(
                f,
                "{}: line 1: no column {column:?} for the model input of that name (header: {})",
                path.display(),
                header.join(",")
            ),
            CalibrationError::BadValue {
                path,
                line,
                column,
                message,
            } => write!(
                f,
                "{}: line {line}, column {column:?}: {message}",
                path.display()
            ),
            CalibrationError::NoRows { path } => {
                write!(f, "{}: no data rows after the header", path.display())
            }
        }
    }
}

impl std::error::Error for CalibrationError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            CalibrationError::Io { source, .. } => Some(source),
            _ => None,
        }
    }
}

/// Reads calibration rows: for each line, the values of the columns named `inputs`, in
/// that order. Blank lines are skipped.
pub fn read_calibration_csv(
    path: &Path,
    inputs: &[String],
) -> Result<Vec<Vec<f32>>, CalibrationError> {
    let text = std::fs::read_to_string(path).map_err(|source| CalibrationError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_calibration_csv(&text, path, inputs)
}

/// [`read_calibration_csv`] on text already in memory (`path` names it in errors).
pub fn parse_calibration_csv(
    text: &str,
    path: &Path,
    inputs: &[String],
) -> Result<Vec<Vec<f32>>, CalibrationError> {
    // Spreadsheet exports often start with a byte-order mark and quote the header names.
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let (_, header) = lines.next().ok_or_else(|| CalibrationError::Empty {
        path: path.to_path_buf(),
    })?;
    let header: Vec<String> = header
        .split(',')
        .map(|h| h.trim().trim_matches('"').to_string())
        .collect();
    let columns: Vec<usize> = inputs
        .iter()
        .map(|name| {
            header
                .iter()
                .position(|h| h == name)
                .ok_or_else(|| CalibrationError::MissingColumn {
                    path: path.to_path_buf(),
                    column: name.clone(),
                    header: header.clone(),
                })
        })
        .collect::<Result<_, _>>()?;
    let mut rows = Vec::new();
    for (i, line) in lines {
        let fields: Vec<&str> = line.split(',').collect();
        let bad = |column: &str, message: String| CalibrationError::BadValue {
            path: path.to_path_buf(),
            line: i + 1,
            column: column.to_string(),
            message,
        };
        if fields.len() != header.len() {
            return Err(bad(
                "*",
                format!("{} fields, the header has {}", fields.len(), header.len()),
            ));
        }
        let mut row = Vec::with_capacity(columns.len());
        for (&c, name) in columns.iter().zip(inputs) {
            let field = fields[c].trim();
            match field.parse::<f32>() {
                Ok(v) if v.is_finite() => row.push(v),
                Ok(_) => return Err(bad(name, format!("{field} is not finite"))),
                Err(_) => return Err(bad(name, format!("{field:?} is not a number"))),
            }
        }
        rows.push(row);
    }
    if rows.is_empty() {
        return Err(CalibrationError::NoRows {
            path: path.to_path_buf(),
        });
    }
    Ok(rows)
}

/// The default calibration set for a kinematics model: the feature columns of the authors'
/// whole grid (`tflite_rs::dataset`), or `None` when the model's inputs are not exactly the
/// kinematics features.
pub fn kinematics_grid_rows(inputs: &[String]) -> Option<Vec<Vec<f32>>> {
    if inputs.len() != crate::dataset::FEATURES.len()
        || inputs
            .iter()
            .zip(crate::dataset::FEATURES)
            .any(|(a, b)| a != b)
    {
        return None;
    }
    let samples = crate::dataset::generate(&crate::dataset::GridSpec::default()).ok()?;
    Some(
        samples
            .iter()
            .map(|s| s.features().iter().map(|&v| v as f32).collect())
            .collect(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(v: &[&str]) -> Vec<String> {
        v.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn picks_named_columns_in_model_order() {
        let rows = parse_calibration_csv(
            "t,b,a\n9,2,1\n\n8,4,3\n",
            Path::new("c.csv"),
            &names(&["a", "b"]),
        )
        .unwrap();
        assert_eq!(rows, vec![vec![1.0, 2.0], vec![3.0, 4.0]]);
        let rows = parse_calibration_csv(
            "\u{feff}\"a\",\"b\"\r\n1,2\r\n",
            Path::new("c.csv"),
            &names(&["b", "a"]),
        )
        .unwrap();
        assert_eq!(rows, vec![vec![2.0, 1.0]]);
    }

    #[test]
    fn errors_name_file_line_and_column() {
        let p = Path::new("c.csv");
        let e = parse_calibration_csv("a,b\n1,2\n1,x\n", p, &names(&["a", "b"])).unwrap_err();
        assert_eq!(
            e.to_string(),
            "c.csv: line 3, column \"b\": \"x\" is not a number"
        );
        let e = parse_calibration_csv("a,c\n1,2\n", p, &names(&["a", "b"])).unwrap_err();
        assert!(
            e.to_string().starts_with("c.csv: line 1: no column \"b\""),
            "{e}"
        );
        let e = parse_calibration_csv("a\n1\ninf\n", p, &names(&["a"])).unwrap_err();
        assert_eq!(
            e.to_string(),
            "c.csv: line 3, column \"a\": inf is not finite"
        );
        let e = parse_calibration_csv("a,b\n1\n", p, &names(&["a"])).unwrap_err();
        assert!(e.to_string().contains("line 2"), "{e}");
        assert!(matches!(
            parse_calibration_csv("a\n", p, &names(&["a"])),
            Err(CalibrationError::NoRows { .. })
        ));
    }

    #[test]
    fn kinematics_default_only_for_kinematics_inputs() {
        assert!(kinematics_grid_rows(&names(&["x", "y"])).is_none());
        let rows = kinematics_grid_rows(&names(&["x", "y", "z", "b", "d", "h"])).unwrap();
        assert_eq!(rows.len(), 110_592);
        assert_eq!(rows[0].len(), 6);
    }
}
