//! Scaler folding: the input standardiser folds into the first layer and the output
//! standardiser into the last, so the deployed network takes and returns the data's units.
//!
//! The algebra is exact; the folded weights are computed in f64 and rounded to f32 once.
//! A LayerNormalization's β folds into the next layer's bias the same way.
//! An output scaler after a non-linear last activation cannot fold into that layer
//! (`tanh(z)·s + m` is not `tanh(z')`), so it becomes one extra diagonal linear layer.

use super::model_json::{Activation, LayerNorm, MlpModel};

/// A dense layer in TFLite's layout, ready to lower.
#[derive(Debug, Clone, PartialEq)]
pub struct FoldedLayer {
    /// Number of inputs.
    pub fan_in: usize,
    /// Number of outputs.
    pub units: usize,
    /// Row-major `[units][fan_in]` (TFLite FULLY_CONNECTED weights: one row per output).
    pub weights: Vec<f32>,
    /// One bias per unit.
    pub bias: Vec<f32>,
    /// Activation after the affine map.
    pub activation: Activation,
    /// `LayerNormalization` of the units after the activation.
    pub layer_norm: Option<LayerNorm>,
}

impl FoldedLayer {
    /// The affine part `W·x + b` in f64, without the activation.
    pub fn affine(&self, x: &[f64]) -> Vec<f64> {
        (0..self.units)
            .map(|u| {
                let row = &self.weights[u * self.fan_in..(u + 1) * self.fan_in];
                row.iter()
                    .zip(x)
                    .map(|(&w, &xi)| f64::from(w) * xi)
                    .sum::<f64>()
                    + f64::from(self.bias[u])
            })
            .collect()
    }

    /// The layer in f64 on one row.
    pub fn forward(&self, x: &[f64]) -> Vec<f64> {
        let mut y = self.affine(x);
        self.activation.apply_row(&mut y);
        if let Some(norm) = &self.layer_norm {
            norm.apply_row(&mut y);
        }
        y
    }
}

/// The network as it will be deployed.
#[derive(Debug, Clone, PartialEq)]
pub struct FoldedNet {
    /// The layers in order.
    pub layers: Vec<FoldedLayer>,
    /// Whether the scalers were folded in (false: the network works in standardised units).
    pub folded: bool,
}

impl FoldedNet {
    /// Number of inputs.
    pub fn input_width(&self) -> usize {
        self.layers.first().map_or(0, |l| l.fan_in)
    }

    /// Number of outputs.
    pub fn output_width(&self) -> usize {
        self.layers.last().map_or(0, |l| l.units)
    }

    /// Forward pass in f64 (inputs in the deployed network's units).
    pub fn forward(&self, x: &[f64]) -> Vec<f64> {
        let mut v = x.to_vec();
        for l in &self.layers {
            v = l.forward(&v);
        }
        v
    }
}

/// (fan_in, units, Keras-layout kernel, bias, activation, layer norm) in f64 while folding.
type WorkLayer = (
    usize,
    usize,
    Vec<Vec<f64>>,
    Vec<f64>,
    Activation,
    Option<LayerNorm>,
);

/// Folds (or, with `fold = false`, only transposes) the model's layers.
pub fn fold(model: &MlpModel, fold: bool) -> FoldedNet {
    // Work in f64, Keras layout w[i][u], then transpose and round once.
    let mut layers: Vec<WorkLayer> = model
        .layers
        .iter()
        .map(|l| {
            let w: Vec<Vec<f64>> = l
                .kernel
                .iter()
                .map(|row| row.iter().map(|&v| f64::from(v)).collect())
                .collect();
            let b: Vec<f64> = l.bias.iter().map(|&v| f64::from(v)).collect();
            (
                l.kernel.len(),
                l.units,
                w,
                b,
                l.activation,
                l.layer_norm.clone(),
            )
        })
        .collect();
    // A normalised layer's β goes into the next layer's bias, as TF's converter folds it:
    // W·(y + β) + b = W·y + (W·β + b). The last layer keeps it (one more ADD), and so does a
    // normalisation with an activation after it.
    for k in 1..layers.len() {
        let (done, rest) = layers.split_at_mut(k);
        let Some(norm) = done[k - 1]
            .5
            .as_mut()
            .filter(|n| n.activation == Activation::Linear)
        else {
            continue;
        };
        let (_, _, w, b, ..) = &mut rest[0];
        for (beta, row) in norm.beta.iter_mut().zip(w.iter()) {
            for (bu, wiu) in b.iter_mut().zip(row) {
                *bu += f64::from(*beta) * wiu;
            }
            *beta = 0.0;
        }
    }
    if fold {
        if let (Some(sc), Some(first)) = (&model.input_scaler, layers.first_mut()) {
            // y_u = Σ_i ((x_i − m_i)/s_i)·w_iu + b_u = Σ_i x_i·(w_iu/s_i) + (b_u − Σ_i m_i·w_iu/s_i)
            let (_, units, w, b, ..) = first;
            for (i, row) in w.iter_mut().enumerate() {
                for (u, wiu) in row.iter_mut().enumerate().take(*units) {
                    *wiu /= sc.scale[i];
                    b[u] -= sc.mean[i] * *wiu;
                }
            }
        }
        if let Some(sc) = &model.output_scaler {
            // A normalised last layer is not linear either: the scaler follows it.
            let last_linear = layers
                .last()
                .is_some_and(|l| l.4 == Activation::Linear && l.5.is_none());
            if last_linear {
                // y_u·s_u + m_u = Σ_i h_i·(w_iu·s_u) + (b_u·s_u + m_u)
                if let Some((_, _, w, b, ..)) = layers.last_mut() {
                    for row in w.iter_mut() {
                        for (wiu, s) in row.iter_mut().zip(&sc.scale) {
                            *wiu *= s;
                        }
                    }
                    for (bu, (s, m)) in b.iter_mut().zip(sc.scale.iter().zip(&sc.mean)) {
                        *bu = *bu * s + m;
                    }
                }
            } else {
                let n = sc.scale.len();
                let mut w = vec![vec![0.0; n]; n];
                for (u, s) in sc.scale.iter().enumerate() {
                    w[u][u] = *s;
                }
                layers.push((n, n, w, sc.mean.clone(), Activation::Linear, None));
            }
        }
    }
    let layers = layers
        .into_iter()
        .map(|(fan_in, units, w, b, activation, layer_norm)| {
            let mut weights = Vec::with_capacity(fan_in * units);
            for u in 0..units {
                for row in &w {
                    weights.push(row[u] as f32);
                }
            }
            FoldedLayer {
                fan_in,
                units,
                weights,
                bias: b.into_iter().map(|v| v as f32).collect(),
                activation,
                layer_norm,
            }
        })
        .collect();
    FoldedNet {
        layers,
        folded: fold,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::convert::model_json::{DenseLayer, LayerNorm, Scaler};

    fn model(last: Activation) -> MlpModel {
        MlpModel {
            inputs: vec!["a".into(), "b".into()],
            outputs: vec!["p".into(), "q".into()],
            layers: vec![
                DenseLayer {
                    units: 3,
                    activation: Activation::Relu,
                    kernel: vec![vec![0.5, -1.0, 2.0], vec![1.5, 0.25, -0.75]],
                    bias: vec![0.1, 0.2, -0.3],
                    layer_norm: None,
                },
                DenseLayer {
                    units: 2,
                    activation: last,
                    kernel: vec![vec![1.0, -2.0], vec![0.5, 0.5], vec![-1.0, 3.0]],
                    bias: vec![0.0, 0.25],
                    layer_norm: None,
                },
            ],
            input_scaler: Some(Scaler {
                mean: vec![2.0, -1.0],
                scale: vec![0.5, 4.0],
            }),
            output_scaler: Some(Scaler {
                mean: vec![10.0, -3.0],
                scale: vec![2.0, 0.125],
            }),
        }
    }

    #[test]
    fn folded_network_in_raw_units_matches_the_scaled_model() {
        for act in [Activation::Linear, Activation::Tanh, Activation::Sigmoid] {
            let m = model(act);
            let net = fold(&m, true);
            let extra = usize::from(act != Activation::Linear);
            assert_eq!(net.layers.len(), 2 + extra);
            for x in [[0.0, 0.0], [2.5, -3.0], [-1.0, 7.5]] {
                let want = m.try_predict_f64(&x).unwrap();
                let got = net.forward(&x);
                for (g, w) in got.iter().zip(&want) {
                    assert!(
                        (g - w).abs() <= 1e-6 * w.abs().max(1.0),
                        "{act}: {got:?} vs {want:?}"
                    );
                }
            }
        }
    }

    /// A LayerNormalization's β folded into the next layer's bias, and one on the last
    /// layer under an output scaler (the scaler's diagonal layer after it): the same function.
    #[test]
    fn layer_norm_folds_its_beta_forward_and_keeps_the_output_scaler_after_it() {
        let mut m = model(Activation::Linear);
        let norm = |n: usize, k: f32| LayerNorm {
            gamma: (0..n).map(|i| 0.5 + k * i as f32).collect(),
            beta: (0..n).map(|i| 0.25 - k * i as f32).collect(),
            epsilon: 1e-3,
            activation: Activation::Linear,
        };
        let (n0, n1) = (m.layers[0].units, m.layers[1].units);
        m.layers[0].layer_norm = Some(norm(n0, 0.3));
        m.layers[1].layer_norm = Some(norm(n1, 0.1));
        let net = fold(&m, true);
        assert_eq!(
            net.layers.len(),
            3,
            "the output scaler follows the normalised layer"
        );
        let beta0 = &net.layers[0].layer_norm.as_ref().unwrap().beta;
        assert!(beta0.iter().all(|&b| b == 0.0), "{beta0:?}");
        let beta1 = &net.layers[1].layer_norm.as_ref().unwrap().beta;
        assert!(
            beta1.iter().any(|&b| b != 0.0),
            "the last layer keeps its β"
        );
        for x in [[0.0, 0.0], [2.5, -3.0], [-1.0, 7.5]] {
            let want = m.try_predict_f64(&x).unwrap();
            let got = net.forward(&x);
            for (g, w) in got.iter().zip(&want) {
                assert!(
                    (g - w).abs() <= 1e-5 * w.abs().max(1.0),
                    "{got:?} vs {want:?}"
                );
            }
        }
    }

    #[test]
    fn unfolded_network_works_in_standardised_units() {
        let m = model(Activation::Linear);
        let net = fold(&m, false);
        assert!(!net.folded);
        // Transposed to [units][fan_in].
        assert_eq!(net.layers[0].weights[..2], [0.5, 1.5]);
        let x = [0.3, -0.7];
        let want = m.forward_standardised(&x);
        for (g, w) in net.forward(&x).iter().zip(&want) {
            assert!((g - w).abs() <= 1e-12 * w.abs().max(1.0), "{g} vs {w}");
        }
    }
}
