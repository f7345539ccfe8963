//! `tflite-rs run MODEL.tflite --input IN.csv [--output OUT.csv] [--raw]`: one inference per
//! CSV row through the micro-interpreter.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use tflite_rs::micro::{quant, ElementType, Interpreter, Model, TensorInfo};

use super::CliResult;

/// Arguments of `tflite-rs run`.
#[derive(clap::Args)]
pub struct Args {
    /// The .tflite model to run.
    pub model: PathBuf,
    /// CSV with a header row and one column per input element; each row is one inference.
    #[arg(long)]
    pub input: PathBuf,
    /// Where to write the output CSV (stdout when absent).
    #[arg(long)]
    pub output: Option<PathBuf>,
    /// Read and write the tensors' own values (integers for int8) instead of real numbers.
    #[arg(long)]
    pub raw: bool,
}

/// Runs `tflite-rs run`.
pub fn run(args: Args) -> CliResult {
    let bytes = std::fs::read(&args.model)
        .map_err(|e| format!("{}: cannot read: {e}", args.model.display()))?;
    let model = Model::from_bytes(&bytes).map_err(|e| format!("{}: {e}", args.model.display()))?;
    let csv = std::fs::read_to_string(&args.input)
        .map_err(|e| format!("{}: cannot read: {e}", args.input.display()))?;
    let out = run_csv(&model, &csv, &args.input, args.raw)?;
    match &args.output {
        Some(path) => tflite_rs::io::write_atomic(path, out.as_bytes())
            .map_err(|e| format!("{}: cannot write: {e}", path.display()))?,
        None => {
            use std::io::Write;
            let mut stdout = std::io::stdout().lock();
            stdout.write_all(out.as_bytes())?;
            stdout.flush()?;
        }
    }
    Ok(())
}

fn io_tensors<'a>(model: &Model<'a>, outputs: bool) -> Vec<TensorInfo<'a>> {
    if outputs {
        (0..model.output_count())
            .filter_map(|i| model.output(i))
            .collect()
    } else {
        (0..model.input_count())
            .filter_map(|i| model.input(i))
            .collect()
    }
}

fn check_io_type(t: &TensorInfo<'_>, what: &str) -> Result<(), String> {
    match t.element_type() {
        ElementType::F32 => Ok(()),
        ElementType::I8 | ElementType::U8 | ElementType::I16 if t.quantization().is_some() => {
            Ok(())
        }
        ElementType::I8 | ElementType::U8 | ElementType::I16 => Err(format!(
            "{what} tensor {} (\"{}\") is {} without a scale; use --raw",
            t.index(),
            t.name(),
            t.element_type()
        )),
        other => Err(format!(
            "{what} tensor {} (\"{}\") is {other}; run supports FLOAT32, INT8, UINT8 and INT16",
            t.index(),
            t.name()
        )),
    }
}

/// Runs every data row of `csv` and returns the output CSV text.
fn run_csv(model: &Model<'_>, csv: &str, csv_path: &Path, raw: bool) -> Result<String, String> {
    let inputs = io_tensors(model, false);
    let outputs = io_tensors(model, true);
    for t in &inputs {
        if !raw {
            check_io_type(t, "input")?;
        }
    }
    for t in &outputs {
        if !raw {
            check_io_type(t, "output")?;
        }
    }
    let width: usize = inputs.iter().map(|t| t.element_count()).sum();
    let mut arena = vec![0u8; model.arena_size()];
    let mut interp = Interpreter::new(model, &mut arena).map_err(|e| e.to_string())?;

    let at = |line: usize| format!("{} line {line}", csv_path.display());
    let mut lines = csv.lines().enumerate().map(|(i, l)| (i + 1, l));
    let header = loop {
        match lines.next() {
            Some((_, l)) if l.trim().is_empty() => continue,
            Some(h) => break h,
            None => {
                return Err(format!(
                    "{}: empty file, expected a header row",
                    csv_path.display()
                ))
            }
        }
    };
    let header_fields = header.1.split(',').count();
    if header_fields != width {
        return Err(format!(
            "{}: header has {header_fields} columns, the model's inputs have {width} elements",
            at(header.0)
        ));
    }

    let mut out = String::new();
    let mut names = Vec::new();
    for (i, t) in outputs.iter().enumerate() {
        let base = if t.name().is_empty() {
            format!("output{i}")
        } else {
            t.name().replace(',', "_")
        };
        for j in 0..t.element_count() {
            names.push(format!("{base}[{j}]"));
        }
    }
    out.push_str(&names.join(","));
    out.push('\n');

    let mut values = Vec::with_capacity(width);
    for (line, text) in lines {
        if text.trim().is_empty() {
            continue;
        }
        values.clear();
        for (k, field) in text.split(',').enumerate() {
            let f = field.trim();
            let v: f64 = f
                .parse()
                .map_err(|_| format!("{}: field {} \"{f}\" is not a number", at(line), k + 1))?;
            values.push(v);
        }
        if values.len() != width {
            return Err(format!(
                "{}: expected {width} fields, found {}",
                at(line),
                values.len()
            ));
        }
        let mut offset = 0;
        for (i, t) in inputs.iter().enumerate() {
            let n = t.element_count();
            let row = &values[offset..offset + n];
            offset += n;
            fill_input(&mut interp, i, t, row, raw).map_err(|e| format!("{}: {e}", at(line)))?;
        }
        interp.invoke().map_err(|e| format!("{}: {e}", at(line)))?;
        let mut first = true;
        for (i, t) in outputs.iter().enumerate() {
            write_output(&interp, i, t, raw, &mut out, &mut first)?;
        }
        out.push('\n');
    }
    Ok(out)
}

fn fill_input(
    interp: &mut Interpreter<'_, '_>,
    i: usize,
    t: &TensorInfo<'_>,
    row: &[f64],
    raw: bool,
) -> Result<(), String> {
    match t.element_type() {
        ElementType::F32 => {
            let dst = interp.input_f32_mut(i).map_err(|e| e.to_string())?;
            for (d, v) in dst.iter_mut().zip(row) {
                *d = *v as f32;
            }
        }
        ElementType::I8 if raw => {
            let dst = interp.input_i8_mut(i).map_err(|e| e.to_string())?;
            for (k, (d, v)) in dst.iter_mut().zip(row).enumerate() {
                if v.fract() != 0.0 || !(-128.0..=127.0).contains(v) {
                    return Err(format!(
                        "value {v} for INT8 input element {k} is not an integer in -128..=127"
                    ));
                }
                *d = *v as i8;
            }
        }
        ElementType::I8 => {
            let q = t.quantization().ok_or("INT8 input without a scale")?;
            let dst = interp.input_i8_mut(i).map_err(|e| e.to_string())?;
            for (d, v) in dst.iter_mut().zip(row) {
                *d = quant::quantize_i8(*v as f32, q.scale(), q.zero_point());
            }
        }
        // uint8 (the official converter's `inference_input_type = tf.uint8`).
        ElementType::U8 if !raw => {
            let q = t.quantization().ok_or("UINT8 input without a scale")?;
            let dst = interp.input_u8_mut(i).map_err(|e| e.to_string())?;
            for (d, v) in dst.iter_mut().zip(row) {
                *d = quant::quantize_u8(*v as f32, q.scale(), q.zero_point());
            }
        }
        // int16 (a 16x8 file with int16 I/O): QUANTIZE's arithmetic, as for int8.
        ElementType::I16 if !raw => {
            let q = t.quantization().ok_or("INT16 input without a scale")?;
            let dst = interp.input_i16_mut(i).map_err(|e| e.to_string())?;
            for (d, v) in dst.iter_mut().zip(row) {
                *d = quant::quantize_i16(*v as f32, q.scale(), q.zero_point());
            }
        }
        other => {
            let size = other.size();
            let dst = interp.input_bytes_mut(i).map_err(|e| e.to_string())?;
            for (k, (d, v)) in dst.chunks_exact_mut(size).zip(row).enumerate() {
                let bytes: Vec<u8> = match other {
                    ElementType::I32 => (*v as i32).to_ne_bytes().to_vec(),
                    ElementType::U8 => vec![*v as u8],
                    ElementType::I16 => (*v as i16).to_ne_bytes().to_vec(),
                    ElementType::F16 => half::f16::from_f64(*v).to_ne_bytes().to_vec(),
                    _ => return Err(format!("raw input element {k}: {other} is not supported")),
                };
                d.copy_from_slice(&bytes);
            }
        }
    }
    Ok(())
}

fn write_output(
    interp: &Interpreter<'_, '_>,
    i: usize,
    t: &TensorInfo<'_>,
    raw: bool,
    out: &mut String,
    first: &mut bool,
) -> Result<(), String> {
    let mut sep = |out: &mut String| {
        if !*first {
            out.push(',');
        }
        *first = false;
    };
    match t.element_type() {
        ElementType::F32 => {
            for v in interp.output_f32(i).map_err(|e| e.to_string())? {
                sep(out);
                let _ = write!(out, "{v}");
            }
        }
        ElementType::I8 => {
            let q = t.quantization();
            for &v in interp.output_i8(i).map_err(|e| e.to_string())? {
                sep(out);
                match (raw, q) {
                    (false, Some(q)) => {
                        let _ = write!(
                            out,
                            "{}",
                            quant::dequantize_i8(v, q.scale(), q.zero_point())
                        );
                    }
                    _ => {
                        let _ = write!(out, "{v}");
                    }
                }
            }
        }
        ElementType::U8 if !raw => {
            let q = t.quantization().ok_or("UINT8 output without a scale")?;
            for &v in interp.output_u8(i).map_err(|e| e.to_string())? {
                sep(out);
                let _ = write!(
                    out,
                    "{}",
                    quant::dequantize_u8(v, q.scale(), q.zero_point())
                );
            }
        }
        ElementType::I16 if !raw => {
            let q = t.quantization().ok_or("INT16 output without a scale")?;
            for &v in interp.output_i16(i).map_err(|e| e.to_string())? {
                sep(out);
                let _ = write!(
                    out,
                    "{}",
                    quant::dequantize_i16(v, q.scale(), q.zero_point())
                );
            }
        }
        other => {
            let bytes = interp.output_bytes(i).map_err(|e| e.to_string())?;
            for c in bytes.chunks_exact(other.size()) {
                sep(out);
                let _ = match other {
                    ElementType::I32 => {
                        write!(out, "{}", i32::from_ne_bytes([c[0], c[1], c[2], c[3]]))
                    }
                    ElementType::U8 => write!(out, "{}", c[0]),
                    ElementType::I16 => write!(out, "{}", i16::from_ne_bytes([c[0], c[1]])),
                    ElementType::F16 => {
                        write!(out, "{}", half::f16::from_ne_bytes([c[0], c[1]]).to_f32())
                    }
                    _ => return Err(format!("output {i}: {other} is not supported")),
                };
            }
        }
    }
    Ok(())
}
