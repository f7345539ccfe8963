//! Keras models straight into a [`MlpModel`]: Keras 3 `.keras` archives and legacy Keras 2
//! (and Keras 3 legacy-format) `.h5` files, read without Python and without the HDF5 C library.
//!
//! The data flows one way: file bytes → container (zip archive or HDF5 file) → the model's
//! JSON config → a single chain of layers ([`config`]) → Dense layers with their weights
//! ([`lower`], reading [`weights`]) → a [`MlpModel`].
//!
//! What imports: Sequential and functional models whose layers form one chain from one input
//! to one output, made of `Dense` (activations linear, relu, relu6, tanh, sigmoid, softmax,
//! gelu, silu/swish, hard_silu/hard_swish, exponential, elu, leaky_relu; `use_bias` false gives
//! a zero bias), `InputLayer`, `Activation`, `ReLU`, `LeakyReLU`, `ELU` (alpha 1) and `Softmax`
//! (fused into the Dense before them), `Dropout` and the other inference-time identities (dropped), `Flatten` and `Reshape`
//! (where the values stay in row-major order and every Dense sees a flat vector). Anything else
//! is a [`KerasError::Unsupported`] naming the layer, its class and why.
//!
//! ```no_run
//! let model = tflite_rs::keras::load(std::path::Path::new("model.keras"))?;
//! println!("{} inputs, {} layers", model.inputs.len(), model.layers.len());
//! # Ok::<(), tflite_rs::keras::KerasError>(())
//! ```

mod config;
mod lower;
mod weights;

use std::fmt;
use std::io::Read;
use std::path::{Path, PathBuf};

use crate::convert::MlpModel;

/// The largest `config.json` read from an archive; real ones are kilobytes.
const MAX_CONFIG_BYTES: u64 = 64 << 20;
/// The largest `model.weights.h5` read from an archive (a Dense-only network for a
/// microcontroller is far below this).
const MAX_WEIGHTS_BYTES: u64 = 2 << 30;

/// Which kind of Keras file a model came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KerasFormat {
    /// Keras 3 `.keras`: a zip archive with `config.json` and `model.weights.h5`.
    Keras3Archive,
    /// Legacy HDF5 `.h5` (Keras 1/2, or Keras 3's legacy format): `model_config` attribute
    /// and `model_weights` group.
    LegacyHdf5,
}

impl fmt::Display for KerasFormat {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            KerasFormat::Keras3Archive => "Keras 3 archive (.keras)",
            KerasFormat::LegacyHdf5 => "legacy Keras HDF5 (.h5)",
        })
    }
}

/// An imported model with what the importer did to get it.
#[derive(Debug, Clone, PartialEq)]
pub struct Imported {
    /// The network. Inputs are named `input0..`, outputs `output0..` (Keras files carry no
    /// column names); no scalers (Keras files carry none).
    pub model: MlpModel,
    /// The kind of file read.
    pub format: KerasFormat,
    /// The Keras version that wrote the file, where it says.
    pub keras_version: Option<String>,
    /// The model's name in its config, where it has one.
    pub model_name: Option<String>,
    /// One line per layer that was dropped, fused or filled in (e.g. a Dropout dropped, a
    /// bias-free Dense given zero biases), in layer order.
    pub notes: Vec<String>,
}

/// Where a piece of model config came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ConfigSource {
    /// `config.json` in a `.keras` archive.
    ArchiveConfig,
    /// The `model_config` attribute of a legacy `.h5` file.
    ModelConfigAttr,
}

impl fmt::Display for ConfigSource {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            ConfigSource::ArchiveConfig => "config.json",
            ConfigSource::ModelConfigAttr => "model_config attribute",
        })
    }
}

/// What went wrong reading a Keras file, and where.
#[derive(Debug)]
pub enum KerasError {
    /// The file could not be read.
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The bytes are neither a zip archive nor an HDF5 file.
    UnknownContainer {
        /// Up to the first 8 bytes, for the message.
        head: Vec<u8>,
        /// Total length of the input.
        len: usize,
    },
    /// The `.keras` zip archive is damaged or incomplete.
    Zip {
        /// What was being read (`archive directory`, `config.json`, ...).
        what: String,
        /// The zip reader's error.
        source: zip::result::ZipError,
    },
    /// A member of the `.keras` archive could not be read (bad CRC, truncated data).
    ArchiveRead {
        /// The member.
        entry: String,
        /// The reader's error.
        source: std::io::Error,
    },
    /// A member the format requires is missing from the archive.
    MissingEntry {
        /// The member (`config.json`, `model.weights.h5`).
        entry: &'static str,
        /// The members that are there.
        present: Vec<String>,
    },
    /// An archive member is larger than any real model file.
    EntryTooLarge {
        /// The member.
        entry: String,
        /// Its declared uncompressed size.
        size: u64,
        /// The limit.
        limit: u64,
    },
    /// The HDF5 structure is damaged or not what Keras writes.
    Hdf5 {
        /// Which HDF5 file (`model.h5`, `model.weights.h5 in the archive`).
        file: &'static str,
        /// The HDF5 object being read (`/`, `/model_weights/dense_1`, ...).
        object: String,
        /// The HDF5 reader's error.
        source: hdf5_pure::Error,
    },
    /// An HDF5 file shorter than its superblock says it is (cut short in a copy or a
    /// download): the HDF5 library refuses such a file too ("truncated file").
    Truncated {
        /// Which HDF5 file (`model.h5`, `model.weights.h5 in the archive`).
        file: &'static str,
        /// Its length in bytes.
        len: u64,
        /// Where the superblock says it ends (base address plus end-of-file address).
        end: u64,
    },
    /// A legacy `.h5` file without a `model_config` attribute (a weights-only file written
    /// by `save_weights`, which has no architecture to import).
    NoModelConfig {
        /// The root attributes present.
        attributes: Vec<String>,
    },
    /// The model config is not valid JSON.
    ConfigSyntax {
        /// Where the config came from.
        source: ConfigSource,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// The parser's message.
        message: String,
    },
    /// The model config is JSON but not a Keras model config this importer understands.
    Config {
        /// Where the config came from.
        source: ConfigSource,
        /// JSON path of the offending value, e.g. `config.layers[2].config.units`.
        path: String,
        /// What is wrong.
        message: String,
    },
    /// A layer (or the whole model) that cannot become a chain of dense layers.
    Unsupported {
        /// The layer's name (or the model's).
        layer: String,
        /// Its Keras class (`Conv2D`, `LSTM`, ...).
        class: String,
        /// Why it cannot be imported.
        reason: String,
    },
    /// A layer's weights are missing or do not fit its config.
    Weights {
        /// The layer's name.
        layer: String,
        /// The HDF5 object, e.g. `/model_weights/dense_1/dense_1/kernel:0`.
        object: String,
        /// What is wrong.
        message: String,
    },
    /// The same error, in a named file.
    InFile {
        /// The file.
        path: PathBuf,
        /// The error.
        error: Box<KerasError>,
    },
}

impl KerasError {
    /// The error without the file it happened in.
    pub fn innermost(&self) -> &KerasError {
        match self {
            KerasError::InFile { error, .. } => error.innermost(),
            e => e,
        }
    }
}

impl fmt::Display for KerasError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            KerasError::Io { path, source } => write!(f, "{}: {source}", path.display()),
            KerasError::UnknownContainer { head, len } => {
                f.write_str(
                    "not a Keras file: neither a zip archive (.keras) nor an HDF5 file (.h5)",
                )?;
                if *len == 0 {
                    return f.write_str(": the file is empty");
                }
                write!(f, "; {len} bytes starting with")?;
                for b in head {
                    write!(f, " {b:02x}")?;
                }
                if head.get(4..8) == Some(b"TFL3") {
                    f.write_str(" (a .tflite file)")?;
                } else if head.first() == Some(&b'{') {
                    f.write_str(" (JSON: a model.json goes to `convert` as it is)")?;
                }
                Ok(())
            }
            KerasError::Zip { what, source } => {
                write!(f, "damaged .keras archive ({what}): {source}")
            }
            KerasError::ArchiveRead { entry, source } => {
                write!(f, "damaged .keras archive: reading {entry}: {source}")
            }
            KerasError::MissingEntry { entry, present } => write!(
                f,
                "the .keras archive has no {entry} (it has: {})",
                if present.is_empty() {
                    "nothing".to_string()
                } else {
                    present.join(", ")
                }
            ),
            KerasError::EntryTooLarge { entry, size, limit } => write!(
                f,
                "the .keras archive's {entry} declares {size} bytes, over the {limit}-byte limit"
            ),
            KerasError::Hdf5 {
                file,
                object,
                source,
            } => write!(f, "{file}: HDF5 object {object}: {source}"),
            KerasError::Truncated { file, len, end } => write!(
                f,
                "{file}: truncated: {len} bytes, but its HDF5 superblock says the file ends at \
                 byte {end}"
            ),
            KerasError::NoModelConfig { attributes } => write!(
                f,
                "no model_config attribute at the HDF5 root (attributes: {}): this looks like a \
                 weights-only file (save_weights) with no architecture; save the whole model \
                 with model.save(\"model.keras\") or model.save(\"model.h5\")",
                if attributes.is_empty() {
                    "none".to_string()
                } else {
                    attributes.join(", ")
                }
            ),
            KerasError::ConfigSyntax {
                source,
                line,
                column,
                message,
            } => write!(
                f,
                "{source}: not valid JSON at line {line}, column {column}: {message}"
            ),
            KerasError::Config {
                source,
                path,
                message,
            } => write!(f, "{source}: {path}: {message}"),
            KerasError::Unsupported {
                layer,
                class,
                reason,
            } => write!(f, "layer {layer:?} ({class}) is not supported: {reason}"),
            KerasError::Weights {
                layer,
                object,
                message,
            } => write!(f, "weights of layer {layer:?} ({object}): {message}"),
            KerasError::InFile { path, error } => write!(f, "{}: {error}", path.display()),
        }
    }
}

impl std::error::Error for KerasError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            KerasError::Io { source, .. } | KerasError::ArchiveRead { source, .. } => Some(source),
            KerasError::Zip { source, .. } => Some(source),
            KerasError::Hdf5 { source, .. } => Some(source),
            KerasError::InFile { error, .. } => Some(error.as_ref()),
            _ => None,
        }
    }
}

/// Whether `path` names a Keras file by its extension (`.keras`, `.h5`, `.hdf5`), which is
/// how `convert` decides to import instead of reading model.json.
pub fn is_keras_path(path: &Path) -> bool {
    path.extension().and_then(|e| e.to_str()).is_some_and(|e| {
        e.eq_ignore_ascii_case("keras")
            || e.eq_ignore_ascii_case("h5")
            || e.eq_ignore_ascii_case("hdf5")
    })
}

/// Reads a `.keras` or `.h5` file into a [`MlpModel`]; errors name the file.
pub fn load(path: &Path) -> Result<MlpModel, KerasError> {
    import_file(path).map(|i| i.model)
}

/// [`load`] that also says what kind of file it was and what the importer did.
pub fn import_file(path: &Path) -> Result<Imported, KerasError> {
    let bytes = std::fs::read(path).map_err(|source| KerasError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    import_bytes(bytes).map_err(|e| KerasError::InFile {
        path: path.to_path_buf(),
        error: Box::new(e),
    })
}

/// Imports a Keras model from the bytes of a `.keras` or `.h5` file; the container is told
/// apart by its content, not by a name.
pub fn import_bytes(bytes: Vec<u8>) -> Result<Imported, KerasError> {
    if bytes.starts_with(b"PK\x03\x04") || bytes.starts_with(b"PK\x05\x06") {
        import_archive(bytes)
    } else if hdf5_pure::is_hdf5_bytes(&bytes) {
        import_legacy_h5(bytes)
    } else {
        Err(KerasError::UnknownContainer {
            head: bytes.iter().take(8).copied().collect(),
            len: bytes.len(),
        })
    }
}

fn import_archive(bytes: Vec<u8>) -> Result<Imported, KerasError> {
    let mut zip =
        zip::ZipArchive::new(std::io::Cursor::new(bytes)).map_err(|source| KerasError::Zip {
            what: "archive directory".into(),
            source,
        })?;
    let config_text = String::from_utf8(read_entry(&mut zip, "config.json", MAX_CONFIG_BYTES)?)
        .map_err(|e| KerasError::ConfigSyntax {
            source: ConfigSource::ArchiveConfig,
            line: 1,
            column: 1,
            message: format!("not UTF-8 (byte {})", e.utf8_error().valid_up_to()),
        })?;
    let keras_version = match zip.index_for_name("metadata.json") {
        Some(_) => read_entry(&mut zip, "metadata.json", MAX_CONFIG_BYTES)
            .ok()
            .and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok())
            .and_then(|v| v.get("keras_version")?.as_str().map(str::to_string)),
        None => None,
    };
    let weights_bytes = read_entry(&mut zip, "model.weights.h5", MAX_WEIGHTS_BYTES)?;
    let len = weights_bytes.len();
    let h5 = hdf5_pure::File::from_bytes(weights_bytes).map_err(|source| KerasError::Hdf5 {
        file: weights::ARCHIVE_WEIGHTS,
        object: "/".into(),
        source,
    })?;
    check_complete(&h5, len, weights::ARCHIVE_WEIGHTS)?;
    let root = config::parse_json(&config_text, ConfigSource::ArchiveConfig)?;
    let topology = config::Topology::from_json(&root, ConfigSource::ArchiveConfig)?;
    let store = weights::Store::keras3(h5)?;
    finish(topology, &store, KerasFormat::Keras3Archive, keras_version)
}

fn read_entry(
    zip: &mut zip::ZipArchive<std::io::Cursor<Vec<u8>>>,
    name: &'static str,
    limit: u64,
) -> Result<Vec<u8>, KerasError> {
    let present: Vec<String> = zip
        .file_names()
        .filter_map(|n| n.ok().map(std::borrow::Cow::into_owned))
        .collect();
    let mut entry = match zip.by_name(name) {
        Ok(e) => e,
        Err(zip::result::ZipError::FileNotFound) => {
            let mut present = present;
            present.sort();
            return Err(KerasError::MissingEntry {
                entry: name,
                present,
            });
        }
        Err(source) => {
            return Err(KerasError::Zip {
                what: name.into(),
                source,
            })
        }
    };
    if entry.size() > limit {
        return Err(KerasError::EntryTooLarge {
            entry: name.into(),
            size: entry.size(),
            limit,
        });
    }
    // A header can lie about the size: reserve at most 16 MiB up front, and let `take` bound
    // what it can make us inflate.
    let mut out = Vec::with_capacity(entry.size().min(16 << 20) as usize);
    (&mut entry)
        .take(limit + 1)
        .read_to_end(&mut out)
        .map_err(|source| KerasError::ArchiveRead {
            entry: name.into(),
            source,
        })?;
    if out.len() as u64 > limit {
        return Err(KerasError::EntryTooLarge {
            entry: name.into(),
            size: out.len() as u64,
            limit,
        });
    }
    Ok(out)
}

fn import_legacy_h5(bytes: Vec<u8>) -> Result<Imported, KerasError> {
    let len = bytes.len();
    let h5 = hdf5_pure::File::from_bytes(bytes).map_err(|source| KerasError::Hdf5 {
        file: weights::LEGACY_FILE,
        object: "/".into(),
        source,
    })?;
    check_complete(&h5, len, weights::LEGACY_FILE)?;
    let attrs = h5.root().attrs().map_err(|source| KerasError::Hdf5 {
        file: weights::LEGACY_FILE,
        object: "/ (attributes)".into(),
        source,
    })?;
    let Some(text) = attrs.get("model_config").and_then(weights::attr_string) else {
        let mut attributes: Vec<String> = attrs.keys().cloned().collect();
        attributes.sort();
        return Err(KerasError::NoModelConfig { attributes });
    };
    let keras_version = attrs.get("keras_version").and_then(weights::attr_string);
    let root = config::parse_json(&text, ConfigSource::ModelConfigAttr)?;
    let topology = config::Topology::from_json(&root, ConfigSource::ModelConfigAttr)?;
    let store = weights::Store::legacy(h5)?;
    finish(topology, &store, KerasFormat::LegacyHdf5, keras_version)
}

/// Refuses an HDF5 file shorter than its superblock's end-of-file address (relative to the
/// base address), as the HDF5 library does: a cut file may otherwise read, the objects it
/// still holds, as a different model.
fn check_complete(h5: &hdf5_pure::File, len: usize, file: &'static str) -> Result<(), KerasError> {
    let sb = h5.superblock();
    let end = sb.base_address.get().saturating_add(sb.eof_address);
    let len = len as u64;
    if len < end {
        return Err(KerasError::Truncated { file, len, end });
    }
    Ok(())
}

fn finish(
    topology: config::Topology,
    store: &weights::Store,
    format: KerasFormat,
    keras_version: Option<String>,
) -> Result<Imported, KerasError> {
    let model_name = topology.model_name.clone();
    let (model, notes) = lower::lower(&topology, store)?;
    Ok(Imported {
        model,
        format,
        keras_version,
        model_name,
        notes,
    })
}
