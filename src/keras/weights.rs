//! Finding a Dense layer's kernel and bias in the two HDF5 layouts Keras writes.
//!
//! - Legacy `.h5`: group `/model_weights/<layer name>` whose `weight_names` attribute lists the
//!   datasets, relative to that group (`dense_1/kernel:0` in Keras 2,
//!   `<model>/<layer>/kernel` in Keras 3's legacy writer). Keras 2 writes those names as
//!   fixed-length strings, Keras 3 as variable-length ones; an attribute too large for an
//!   object header is split into `weight_names0`, `weight_names1`, ...
//! - Keras 3 `model.weights.h5`: `/layers/<auto path>/vars/0` (kernel) and `/1` (bias), where
//!   the auto path comes from the class name, not the layer's name (see
//!   [`super::config::LayerSpec::keras3_path`]). Keras 3.x also stores the layer name as the
//!   `name` attribute of `vars`; where it is there it is used to find the layer, the auto
//!   path otherwise.

use std::collections::HashMap;

use hdf5_pure::{AttrValue, DType};

use super::config::LayerSpec;
use super::KerasError;

/// How errors name the legacy file.
pub(crate) const LEGACY_FILE: &str = "HDF5 model file";
/// How errors name the weights inside a `.keras` archive.
pub(crate) const ARCHIVE_WEIGHTS: &str = "model.weights.h5 in the archive";

/// A Dense layer's weights as stored: the kernel `[inputs][units]` flattened row-major.
#[derive(Debug, Clone)]
pub(crate) struct DenseWeights {
    /// Kernel values, row-major over `kernel_shape`.
    pub kernel: Vec<f32>,
    /// `[inputs, units]`.
    pub kernel_shape: [usize; 2],
    /// The HDF5 path of the kernel, for messages.
    pub kernel_object: String,
    /// The bias, if the layer has one, with its HDF5 path.
    pub bias: Option<(Vec<f32>, String)>,
}

/// The weights of one file, in whichever layout it has.
pub(crate) enum Store {
    Legacy {
        file: hdf5_pure::File,
        /// `/model_weights`, or `/` for the oldest files that kept weights at the root.
        root: String,
    },
    Keras3 {
        file: hdf5_pure::File,
        /// Layer name → `layers/...` group, from the `vars` groups' `name` attributes.
        by_name: HashMap<String, String>,
    },
}

/// A string attribute's text, whatever string encoding HDF5 used for it.
pub(crate) fn attr_string(v: &AttrValue) -> Option<String> {
    match v {
        AttrValue::String(s)
        | AttrValue::AsciiString(s)
        | AttrValue::VarLenString(s)
        | AttrValue::VarLenAsciiString(s) => Some(s.clone()),
        AttrValue::StringSized { value, .. } | AttrValue::AsciiStringSized { value, .. } => {
            Some(value.clone())
        }
        // numpy bytes saved by h5py can come back as a one-element array.
        _ => match attr_strings(v) {
            Some(mut a) if a.len() == 1 => a.pop(),
            _ => None,
        },
    }
}

/// A string-array attribute's elements (`Some(vec![])` for the empty float array h5py writes
/// for an empty Python list).
pub(crate) fn attr_strings(v: &AttrValue) -> Option<Vec<String>> {
    match v {
        AttrValue::StringArray(a)
        | AttrValue::AsciiStringArray(a)
        | AttrValue::VarLenStringArray(a)
        | AttrValue::VarLenAsciiStringArray(a)
        | AttrValue::VarLenAsciiCharArray(a) => Some(a.clone()),
        AttrValue::StringArraySized { values, .. }
        | AttrValue::AsciiStringArraySized { values, .. } => Some(values.clone()),
        AttrValue::F64Array(a) if a.is_empty() => Some(Vec::new()),
        AttrValue::F32Array(a) if a.is_empty() => Some(Vec::new()),
        _ => None,
    }
}

fn h5err(file: &'static str, object: &str, source: hdf5_pure::Error) -> KerasError {
    KerasError::Hdf5 {
        file,
        object: object.to_string(),
        source,
    }
}

fn weights_err(layer: &LayerSpec, object: &str, message: impl Into<String>) -> KerasError {
    KerasError::Weights {
        layer: layer.name.clone(),
        object: object.to_string(),
        message: message.into(),
    }
}

impl Store {
    /// The legacy layout of a whole-model `.h5`.
    pub(crate) fn legacy(file: hdf5_pure::File) -> Result<Store, KerasError> {
        let root = file
            .root()
            .groups()
            .map_err(|e| h5err(LEGACY_FILE, "/", e))?;
        let root = if root.iter().any(|g| g == "model_weights") {
            "model_weights".to_string()
        } else {
            String::new()
        };
        Ok(Store::Legacy { file, root })
    }

    /// The Keras 3 layout of `model.weights.h5`, indexed by the layer names it records.
    pub(crate) fn keras3(file: hdf5_pure::File) -> Result<Store, KerasError> {
        let mut by_name = HashMap::new();
        let root = file.root();
        let names = root.groups().map_err(|e| h5err(ARCHIVE_WEIGHTS, "/", e))?;
        if names.iter().any(|g| g == "layers") {
            let layers = root
                .group("layers")
                .map_err(|e| h5err(ARCHIVE_WEIGHTS, "/layers", e))?;
            let groups = layers
                .groups()
                .map_err(|e| h5err(ARCHIVE_WEIGHTS, "/layers", e))?;
            for g in groups {
                let path = format!("layers/{g}");
                let Ok(vars) = layers.group(&format!("{g}/vars")) else {
                    continue;
                };
                let attrs = vars
                    .attrs()
                    .map_err(|e| h5err(ARCHIVE_WEIGHTS, &format!("/{path}/vars"), e))?;
                if let Some(name) = attrs.get("name").and_then(attr_string) {
                    by_name.insert(name, path);
                }
            }
        }
        Ok(Store::Keras3 { file, by_name })
    }

    /// The Keras 3 group a layer's variables are in: by recorded name, else by auto path.
    pub(crate) fn keras3_group_of(&self, layer: &LayerSpec) -> Option<String> {
        match self {
            Store::Keras3 { by_name, .. } => Some(
                by_name
                    .get(&layer.name)
                    .cloned()
                    .unwrap_or_else(|| layer.keras3_path.clone()),
            ),
            Store::Legacy { .. } => None,
        }
    }

    /// A layer's vector weights named `names` (in the order the layer creates them), each
    /// with its HDF5 path: the legacy layout's weights by their last name component, Keras 3's
    /// `vars/0`, `vars/1`, ... by position. An adapted Normalization has `mean`, `variance`
    /// (Keras 3's `vars/2` is the sample count, not read); a BatchNormalization `gamma` (if
    /// `scale`), `beta` (if `center`), `moving_mean`, `moving_variance`.
    pub(crate) fn vectors(
        &self,
        layer: &LayerSpec,
        names: &[&str],
    ) -> Result<Vec<(Vec<f32>, String)>, KerasError> {
        match self {
            Store::Legacy { file, root } => {
                let (group, obj, stored) = legacy_group(file, root, layer)?;
                let read = |want: &str| {
                    let name = stored.iter().find(|n| leaf(n) == want).ok_or_else(|| {
                        weights_err(
                            layer,
                            &obj,
                            format!("no weight named {want} among [{}]", stored.join(", ")),
                        )
                    })?;
                    let object = format!("{obj}/{name}");
                    let ds = group.dataset(name).map_err(|e| {
                        weights_err(layer, &object, format!("listed in weight_names but {e}"))
                    })?;
                    read_float(&ds, LEGACY_FILE, &object, layer, 1).map(|(v, _)| (v, object))
                };
                names.iter().map(|n| read(n)).collect()
            }
            Store::Keras3 { file, .. } => {
                let group = self
                    .keras3_group_of(layer)
                    .unwrap_or_else(|| layer.keras3_path.clone());
                let obj = format!("/{group}/vars");
                let vars = file.group(&format!("{group}/vars")).map_err(|e| {
                    weights_err(layer, &obj, format!("no variables for this layer ({e})"))
                })?;
                let read = |index: usize| {
                    let object = format!("{obj}/{index}");
                    let ds = vars
                        .dataset(&index.to_string())
                        .map_err(|e| weights_err(layer, &object, e.to_string()))?;
                    read_float(&ds, ARCHIVE_WEIGHTS, &object, layer, 1).map(|(v, _)| (v, object))
                };
                (0..names.len()).map(read).collect()
            }
        }
    }

    pub(crate) fn dense(&self, layer: &LayerSpec) -> Result<DenseWeights, KerasError> {
        match self {
            Store::Legacy { file, root } => legacy_dense(file, root, layer),
            Store::Keras3 { file, .. } => {
                let group = self
                    .keras3_group_of(layer)
                    .unwrap_or_else(|| layer.keras3_path.clone());
                keras3_dense(file, &group, layer)
            }
        }
    }
}

/// A legacy layer group, its path for messages and the names its `weight_names` attribute
/// lists (or `weight_names0`, `weight_names1`, ... when split).
fn legacy_group(
    file: &hdf5_pure::File,
    root: &str,
    layer: &LayerSpec,
) -> Result<(hdf5_pure::Group, String, Vec<String>), KerasError> {
    let gpath = if root.is_empty() {
        layer.name.clone()
    } else {
        format!("{root}/{}", layer.name)
    };
    let obj = format!("/{gpath}");
    let group = file
        .group(&gpath)
        .map_err(|e| weights_err(layer, &obj, format!("no weight group for this layer ({e})")))?;
    let attrs = group.attrs().map_err(|e| h5err(LEGACY_FILE, &obj, e))?;
    let names = match attrs.get("weight_names") {
        Some(v) => attr_strings(v).ok_or_else(|| {
            weights_err(
                layer,
                &obj,
                "attribute weight_names is not a list of strings",
            )
        })?,
        None => {
            // Split attributes: weight_names0, weight_names1, ...
            let mut all = Vec::new();
            let mut k = 0;
            while let Some(v) = attrs.get(&format!("weight_names{k}")) {
                all.extend(attr_strings(v).ok_or_else(|| {
                    weights_err(
                        layer,
                        &obj,
                        format!("attribute weight_names{k} is not a list of strings"),
                    )
                })?);
                k += 1;
            }
            if k == 0 {
                return Err(weights_err(layer, &obj, "no weight_names attribute"));
            }
            all
        }
    };
    Ok((group, obj, names))
}

/// The last component of a legacy weight name without its `:0` suffix (`dense_1/kernel:0` →
/// `kernel`).
fn leaf(n: &str) -> String {
    let last = n.rsplit('/').next().unwrap_or(n);
    last.split(':').next().unwrap_or(last).to_string()
}

fn legacy_dense(
    file: &hdf5_pure::File,
    root: &str,
    layer: &LayerSpec,
) -> Result<DenseWeights, KerasError> {
    let (group, obj, names) = legacy_group(file, root, layer)?;
    // Keras names them `.../kernel:0`, `.../bias:0` (Keras 1: `dense_1_W`, `dense_1_b`, in
    // that order); anything else is not a plain Dense.
    let (mut kernel, mut bias) = (None, None);
    for n in &names {
        match leaf(n).as_str() {
            "kernel" if kernel.is_none() => kernel = Some(n.clone()),
            "bias" if bias.is_none() => bias = Some(n.clone()),
            _ => {}
        }
    }
    let named = kernel.is_some() && names.len() == 1 + usize::from(bias.is_some());
    if !named {
        if names.len() > 2 || names.is_empty() {
            return Err(weights_err(
                layer,
                &obj,
                format!(
                    "{} weights ({}), a Dense layer has a kernel and at most a bias (is it \
                     quantized?)",
                    names.len(),
                    names.join(", ")
                ),
            ));
        }
        kernel = Some(names[0].clone());
        bias = names.get(1).cloned();
    }
    let kernel = kernel.unwrap_or_default();
    let read = |name: &str, rank: usize| -> Result<(Vec<f32>, Vec<usize>, String), KerasError> {
        let object = format!("{obj}/{name}");
        let ds = group
            .dataset(name)
            .map_err(|e| weights_err(layer, &object, format!("listed in weight_names but {e}")))?;
        read_float(&ds, LEGACY_FILE, &object, layer, rank).map(|(v, s)| (v, s, object))
    };
    let (k, kshape, kobj) = read(&kernel, 2)?;
    let bias = match bias {
        Some(b) => {
            let (v, _, o) = read(&b, 1)?;
            Some((v, o))
        }
        None => None,
    };
    Ok(DenseWeights {
        kernel: k,
        kernel_shape: [kshape[0], kshape[1]],
        kernel_object: kobj,
        bias,
    })
}

fn keras3_dense(
    file: &hdf5_pure::File,
    group: &str,
    layer: &LayerSpec,
) -> Result<DenseWeights, KerasError> {
    let vpath = format!("{group}/vars");
    let obj = format!("/{vpath}");
    let vars = file
        .group(&vpath)
        .map_err(|e| weights_err(layer, &obj, format!("no variables for this layer ({e})")))?;
    let mut names = vars
        .datasets()
        .map_err(|e| h5err(ARCHIVE_WEIGHTS, &obj, e))?;
    names.sort_by_key(|n| n.parse::<u64>().unwrap_or(u64::MAX));
    let expected: Vec<String> = (0..names.len()).map(|i| i.to_string()).collect();
    if names != expected || names.is_empty() || names.len() > 2 {
        return Err(weights_err(
            layer,
            &obj,
            format!(
                "variables [{}]; a Dense layer has 0 (kernel) and 1 (bias) only (is it \
                 quantized?)",
                names.join(", ")
            ),
        ));
    }
    let read = |name: &str, rank: usize| -> Result<(Vec<f32>, Vec<usize>, String), KerasError> {
        let object = format!("{obj}/{name}");
        let ds = vars
            .dataset(name)
            .map_err(|e| h5err(ARCHIVE_WEIGHTS, &object, e))?;
        read_float(&ds, ARCHIVE_WEIGHTS, &object, layer, rank).map(|(v, s)| (v, s, object))
    };
    let (k, kshape, kobj) = read("0", 2)?;
    let bias = if names.len() == 2 {
        let (v, _, o) = read("1", 1)?;
        Some((v, o))
    } else {
        None
    };
    Ok(DenseWeights {
        kernel: k,
        kernel_shape: [kshape[0], kshape[1]],
        kernel_object: kobj,
        bias,
    })
}

/// Reads a float dataset of the given rank, checking its type and size before allocating.
fn read_float(
    ds: &hdf5_pure::Dataset,
    file: &'static str,
    object: &str,
    layer: &LayerSpec,
    rank: usize,
) -> Result<(Vec<f32>, Vec<usize>), KerasError> {
    let dtype = ds.dtype().map_err(|e| h5err(file, object, e))?;
    if !matches!(dtype, DType::F32 | DType::F64) {
        return Err(weights_err(
            layer,
            object,
            format!("element type {dtype}, expected float32"),
        ));
    }
    let shape = ds.shape().map_err(|e| h5err(file, object, e))?;
    if shape.len() != rank {
        return Err(weights_err(
            layer,
            object,
            format!(
                "shape {shape:?}, expected {}",
                if rank == 2 {
                    "a matrix [inputs, units]"
                } else {
                    "a vector [units]"
                }
            ),
        ));
    }
    let dims: Vec<usize> = shape
        .iter()
        .map(|&d| usize::try_from(d).unwrap_or(usize::MAX))
        .collect();
    // A Dense layer small enough for any real model: refuse absurd declared sizes before the
    // reader allocates for them.
    const MAX_ELEMENTS: usize = 1 << 28;
    let count = dims
        .iter()
        .try_fold(1usize, |a, &d| a.checked_mul(d))
        .filter(|&c| c <= MAX_ELEMENTS)
        .ok_or_else(|| {
            weights_err(
                layer,
                object,
                format!("shape {shape:?} is larger than any Dense layer this imports"),
            )
        })?;
    let values = ds.read_f32().map_err(|e| h5err(file, object, e))?;
    if values.len() != count {
        return Err(weights_err(
            layer,
            object,
            format!(
                "shape {shape:?} holds {count} values but {} were read",
                values.len()
            ),
        ));
    }
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        return Err(weights_err(
            layer,
            object,
            format!(
                "value {} at flat index {i} is not finite (a diverged training?)",
                values[i]
            ),
        ));
    }
    Ok((values, dims))
}

#[cfg(test)]
mod tests {
    use std::io::Read;

    use super::Store;
    use crate::keras::config::{parse_json, Topology};
    use crate::keras::ConfigSource;

    /// Keras 3.16 records each layer's name on its `vars` group; where an older Keras 3 does
    /// not, the importer falls back to the auto path. Both must name the same group for every
    /// layer of every fixture archive.
    #[test]
    fn auto_paths_agree_with_the_names_keras_recorded() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/keras");
        let mut checked = 0;
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().and_then(|e| e.to_str()) != Some("keras") {
                continue;
            }
            let mut zip = zip::ZipArchive::new(std::fs::File::open(&path).unwrap()).unwrap();
            let mut config = String::new();
            zip.by_name("config.json")
                .unwrap()
                .read_to_string(&mut config)
                .unwrap();
            let mut weights = Vec::new();
            zip.by_name("model.weights.h5")
                .unwrap()
                .read_to_end(&mut weights)
                .unwrap();
            let root = parse_json(&config, ConfigSource::ArchiveConfig).unwrap();
            let Ok(t) = Topology::from_json(&root, ConfigSource::ArchiveConfig) else {
                continue; // a refused topology (a merge) has no chain to check
            };
            let store = Store::keras3(hdf5_pure::File::from_bytes(weights).unwrap()).unwrap();
            let Store::Keras3 { by_name, .. } = &store else {
                unreachable!()
            };
            for layer in t.chain.iter().filter(|l| !l.keras3_path.is_empty()) {
                assert_eq!(
                    by_name.get(&layer.name),
                    Some(&layer.keras3_path),
                    "{}: layer {:?}",
                    path.display(),
                    layer.name
                );
                checked += 1;
            }
        }
        assert!(checked >= 30, "only {checked} layers checked");
    }
}
