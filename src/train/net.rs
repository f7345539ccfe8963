//! The trainable multilayer perceptron: parameters in one flat buffer, batched forward and
//! backward passes built from one register-tiled matrix kernel.
//!
//! Layout: each layer stores its kernel in Keras order `[inputs][units]`, then its bias
//! `[units]`, one layer after the other in [`Network::params`]. Gradients and Adam moments use
//! the same layout, so the optimiser is a single loop over flat slices.

use rand::Rng;

/// Activation of a hidden layer (the output layer is always linear).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Hidden {
    /// `max(0, x)`.
    Relu,
    /// `tanh(x)`.
    Tanh,
}

/// How the weights are drawn at the start of training.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Init {
    /// Keras' default: Glorot (Xavier) uniform weights, zero biases.
    GlorotUniform,
    /// He (Kaiming) uniform weights, suited to ReLU, with every hidden bias set to `bias`
    /// (a small positive bias keeps narrow ReLU layers alive at the start).
    HeUniform {
        /// Initial bias of the hidden layers; the output layer's bias starts at 0.
        bias: f32,
    },
}

/// One dense layer's shape and activation; its numbers live in [`Network::params`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LayerShape {
    /// Width of the layer's input.
    pub inputs: usize,
    /// Number of units (width of the output).
    pub units: usize,
    /// `None` for the linear output layer.
    pub activation: Option<Hidden>,
    /// Offset of the kernel `[inputs][units]` in the parameter buffer; the bias follows it.
    pub offset: usize,
}

impl LayerShape {
    /// Offset of the bias in the parameter buffer.
    pub fn bias_offset(&self) -> usize {
        self.offset + self.inputs * self.units
    }
    /// Number of parameters (kernel and bias).
    pub fn len(&self) -> usize {
        (self.inputs + 1) * self.units
    }
    /// True for a layer without parameters (never the case for a valid network).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// A multilayer perceptron: dense layers, hidden ones with an activation, the last linear.
#[derive(Debug, Clone, PartialEq)]
pub struct Network {
    /// The layers, first to last.
    pub layers: Vec<LayerShape>,
    /// All kernels and biases (see the module documentation for the layout).
    pub params: Vec<f32>,
}

impl Network {
    /// A network of the given widths (`[inputs, hidden.., outputs]`, at least two entries, all
    /// nonzero) with zero parameters.
    pub fn zeros(widths: &[usize], hidden: Hidden) -> Network {
        let mut layers = Vec::with_capacity(widths.len().saturating_sub(1));
        let mut offset = 0;
        for (i, w) in widths.windows(2).enumerate() {
            let last = i + 2 == widths.len();
            let shape = LayerShape {
                inputs: w[0],
                units: w[1],
                activation: if last { None } else { Some(hidden) },
                offset,
            };
            offset += shape.len();
            layers.push(shape);
        }
        Network {
            layers,
            params: vec![0.0; offset],
        }
    }

    /// A network with weights drawn by `init` from `rng`.
    pub fn init<R: Rng>(widths: &[usize], hidden: Hidden, init: Init, rng: &mut R) -> Network {
        let mut net = Network::zeros(widths, hidden);
        for l in 0..net.layers.len() {
            net.init_layer(l, init, rng);
        }
        net
    }

    /// Redraws the kernel and bias of layer `l`.
    pub fn init_layer<R: Rng>(&mut self, l: usize, init: Init, rng: &mut R) {
        let s = self.layers[l];
        let (limit, bias) = match init {
            Init::GlorotUniform => ((6.0 / (s.inputs + s.units) as f64).sqrt() as f32, 0.0),
            Init::HeUniform { bias } => (
                (6.0 / s.inputs as f64).sqrt() as f32,
                if s.activation.is_some() { bias } else { 0.0 },
            ),
        };
        for w in &mut self.params[s.offset..s.bias_offset()] {
            *w = limit * uniform_pm1(rng);
        }
        self.params[s.bias_offset()..s.offset + s.len()].fill(bias);
    }

    /// Widths `[inputs, hidden.., outputs]`.
    pub fn widths(&self) -> Vec<usize> {
        let mut w: Vec<usize> = self.layers.iter().map(|l| l.inputs).collect();
        w.extend(self.layers.last().map(|l| l.units));
        w
    }

    /// Input width.
    pub fn inputs(&self) -> usize {
        self.layers.first().map_or(0, |l| l.inputs)
    }

    /// Output width.
    pub fn outputs(&self) -> usize {
        self.layers.last().map_or(0, |l| l.units)
    }

    /// Kernel `[inputs][units]` of layer `l`.
    pub fn kernel(&self, l: usize) -> &[f32] {
        let s = &self.layers[l];
        &self.params[s.offset..s.bias_offset()]
    }

    /// Bias of layer `l`.
    pub fn bias(&self, l: usize) -> &[f32] {
        let s = &self.layers[l];
        &self.params[s.bias_offset()..s.offset + s.len()]
    }

    /// Outputs for `n` rows of `x` (row-major `n × inputs`), row-major `n × outputs`.
    pub fn predict(&self, x: &[f32], n: usize) -> Vec<f32> {
        let mut ws = Workspace::new(self, n);
        self.forward(x, n, &mut ws);
        ws.acts.pop().unwrap_or_default()
    }

    /// Forward pass of `n` rows, keeping every layer's activations in `ws.acts`.
    pub fn forward(&self, x: &[f32], n: usize, ws: &mut Workspace) {
        ws.ensure(self, n);
        for (l, s) in self.layers.iter().enumerate() {
            let (prev, rest) = ws.acts.split_at_mut(l);
            let input = if l == 0 {
                x
            } else {
                &prev[l - 1][..n * s.inputs]
            };
            let out = &mut rest[0][..n * s.units];
            matmul(
                input,
                n,
                s.inputs,
                (s.inputs, 1),
                self.kernel(l),
                s.units,
                Some(self.bias(l)),
                out,
            );
            match s.activation {
                Some(Hidden::Relu) => out.iter_mut().for_each(|v| *v = v.max(0.0)),
                Some(Hidden::Tanh) => out.iter_mut().for_each(|v| *v = fast_tanh(*v)),
                None => {}
            }
        }
    }

    /// Forward and backward pass over `n` rows: writes the gradient of
    /// `grad_scale · Σ (prediction − y)²` into `grad` (same layout as `params`), and returns the
    /// plain sum of squared errors. `kernels_t` holds every kernel transposed (see
    /// [`Network::transposed_kernels`]).
    #[allow(clippy::too_many_arguments)]
    pub fn gradient(
        &self,
        x: &[f32],
        y: &[f32],
        n: usize,
        grad_scale: f32,
        kernels_t: &[Vec<f32>],
        ws: &mut Workspace,
        grad: &mut [f32],
    ) -> f64 {
        self.forward(x, n, ws);
        let last = self.layers.len() - 1;
        let outs = self.outputs();
        let mut sse = 0.0f64;
        {
            let pred = &ws.acts[last][..n * outs];
            let delta = &mut ws.delta[..n * outs];
            for ((d, &p), &t) in delta.iter_mut().zip(pred).zip(&y[..n * outs]) {
                let e = p - t;
                sse += f64::from(e * e);
                *d = grad_scale * 2.0 * e;
            }
        }
        for l in (0..self.layers.len()).rev() {
            let s = self.layers[l];
            let input = if l == 0 {
                x
            } else {
                &ws.acts[l - 1][..n * s.inputs]
            };
            let delta = &ws.delta[..n * s.units];
            let (gk, gb) = grad[s.offset..s.offset + s.len()].split_at_mut(s.inputs * s.units);
            // dK = inputᵀ · delta: the input read column-wise through its strides.
            matmul(input, s.inputs, n, (1, s.inputs), delta, s.units, None, gk);
            gb.fill(0.0);
            for row in delta.chunks_exact(s.units) {
                for (g, &d) in gb.iter_mut().zip(row) {
                    *g += d;
                }
            }
            if l > 0 {
                let prev = &mut ws.delta_prev[..n * s.inputs];
                matmul(
                    delta,
                    n,
                    s.units,
                    (s.units, 1),
                    &kernels_t[l],
                    s.inputs,
                    None,
                    prev,
                );
                let act = &ws.acts[l - 1][..n * s.inputs];
                match self.layers[l - 1].activation {
                    Some(Hidden::Relu) => {
                        for (d, &a) in prev.iter_mut().zip(act) {
                            if a <= 0.0 {
                                *d = 0.0;
                            }
                        }
                    }
                    Some(Hidden::Tanh) => {
                        for (d, &a) in prev.iter_mut().zip(act) {
                            *d *= 1.0 - a * a;
                        }
                    }
                    None => {}
                }
                std::mem::swap(&mut ws.delta, &mut ws.delta_prev);
            }
        }
        sse
    }

    /// Every layer's kernel transposed to `[units][inputs]` (the backward pass reads it row by
    /// row).
    pub fn transposed_kernels(&self, out: &mut Vec<Vec<f32>>) {
        out.resize(self.layers.len(), Vec::new());
        for (l, s) in self.layers.iter().enumerate() {
            let k = self.kernel(l);
            let t = &mut out[l];
            t.resize(k.len(), 0.0);
            for i in 0..s.inputs {
                for j in 0..s.units {
                    t[j * s.inputs + i] = k[i * s.units + j];
                }
            }
        }
    }
}

/// Scratch buffers for forward and backward passes over up to `rows` rows.
#[derive(Debug, Clone, Default)]
pub struct Workspace {
    rows: usize,
    /// Activations of each layer, `rows × units`.
    pub acts: Vec<Vec<f32>>,
    delta: Vec<f32>,
    delta_prev: Vec<f32>,
}

impl Workspace {
    /// Buffers for `rows` rows of `net`.
    pub fn new(net: &Network, rows: usize) -> Workspace {
        let mut ws = Workspace::default();
        ws.ensure(net, rows);
        ws
    }

    fn ensure(&mut self, net: &Network, rows: usize) {
        if rows <= self.rows && self.acts.len() == net.layers.len() {
            return;
        }
        let rows = rows.max(self.rows);
        let widest = net.widths().into_iter().max().unwrap_or(0);
        self.acts = net
            .layers
            .iter()
            .map(|s| vec![0.0; rows * s.units])
            .collect();
        self.delta = vec![0.0; rows * widest];
        self.delta_prev = vec![0.0; rows * widest];
        self.rows = rows;
    }
}

/// `tanh` in a form the compiler vectorises (plain `f32::tanh` is a libm call per element and
/// made tanh networks three times slower to train): `tanh x = (1 − e)/(1 + e)` with
/// `e = exp(−2|x|) = 2^t`, `t` split into an integer part (exponent bits) and a fraction in
/// (−1, 0] (a degree-7 polynomial). Absolute error below 2e-6 over the whole line (1.2e-6
/// measured); the trained network is deployed with the runtime's own tanh, and this
/// difference is far below its accuracy.
#[inline(always)]
pub fn fast_tanh(x: f32) -> f32 {
    let ax = x.abs().min(9.0);
    let t = ax * (-2.0 * std::f32::consts::LOG2_E);
    let k = t as i32; // truncation toward zero: k = ceil(t) for t ≤ 0
    let f = t - k as f32; // in (-1, 0]
    let f2 = f * std::f32::consts::LN_2;
    // exp(f2) for f2 in (-ln 2, 0]: Taylor to degree 7 (error < 2e-7 there).
    let p = 1.0
        + f2 * (1.0
            + f2 * (0.5
                + f2 * (1.0 / 6.0
                    + f2 * (1.0 / 24.0
                        + f2 * (1.0 / 120.0 + f2 * (1.0 / 720.0 + f2 * (1.0 / 5040.0)))))));
    let e = p * f32::from_bits(((k + 127) as u32) << 23);
    let r = (1.0 - e) / (1.0 + e);
    r.copysign(x)
}

/// A uniform draw in [-1, 1) from 24 random bits: the same value on every platform.
pub fn uniform_pm1<R: Rng>(rng: &mut R) -> f32 {
    ((rng.next_u32() >> 8) as f32) * (2.0 / (1u32 << 24) as f32) - 1.0
}

/// `out (m × o) = A (m × p) · B (p × o) [+ bias]`, with `A[i][k] = a[i·rs + k·cs]` so that the
/// same kernel multiplies by a transposed `A`. Columns are processed in register-held tiles of
/// 16, 8, 4 and 1 so the inner loop has no loads or stores of `out`; the summation order over
/// `k` is fixed, which keeps results bit-identical on every run.
#[allow(clippy::too_many_arguments)]
pub fn matmul(
    a: &[f32],
    m: usize,
    p: usize,
    (rs, cs): (usize, usize),
    b: &[f32],
    o: usize,
    bias: Option<&[f32]>,
    out: &mut [f32],
) {
    debug_assert!(b.len() >= p * o && out.len() >= m * o);
    for i in 0..m {
        let row = &mut out[i * o..(i + 1) * o];
        let mut j = 0;
        while j + 16 <= o {
            tile::<16>(a, i, p, rs, cs, b, o, j, bias, row);
            j += 16;
        }
        if j + 8 <= o {
            tile::<8>(a, i, p, rs, cs, b, o, j, bias, row);
            j += 8;
        }
        if j + 4 <= o {
            tile::<4>(a, i, p, rs, cs, b, o, j, bias, row);
            j += 4;
        }
        while j < o {
            tile::<1>(a, i, p, rs, cs, b, o, j, bias, row);
            j += 1;
        }
    }
}

#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn tile<const W: usize>(
    a: &[f32],
    i: usize,
    p: usize,
    rs: usize,
    cs: usize,
    b: &[f32],
    o: usize,
    j: usize,
    bias: Option<&[f32]>,
    row: &mut [f32],
) {
    let mut acc = [0.0f32; W];
    if let Some(bias) = bias {
        acc.copy_from_slice(&bias[j..j + W]);
    }
    for k in 0..p {
        let aik = a[i * rs + k * cs];
        let brow: &[f32; W] = b[k * o + j..k * o + j + W].try_into().expect("tile width");
        for t in 0..W {
            acc[t] += aik * brow[t];
        }
    }
    row[j..j + W].copy_from_slice(&acc);
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn naive(a: &[f32], m: usize, p: usize, b: &[f32], o: usize) -> Vec<f32> {
        let mut out = vec![0.0; m * o];
        for i in 0..m {
            for j in 0..o {
                let mut s = 0.0f64;
                for k in 0..p {
                    s += f64::from(a[i * p + k]) * f64::from(b[k * o + j]);
                }
                out[i * o + j] = s as f32;
            }
        }
        out
    }

    #[test]
    fn fast_tanh_is_within_2e6_of_tanh() {
        let mut worst = 0.0f64;
        for i in -200_000..=200_000 {
            let x = i as f32 * 1e-4;
            worst = worst.max((f64::from(fast_tanh(x)) - f64::from(x).tanh()).abs());
        }
        for &x in &[-1e30f32, -50.0, 50.0, 1e30, 0.0, -0.0] {
            worst = worst.max((f64::from(fast_tanh(x)) - f64::from(x).tanh()).abs());
        }
        assert!(worst < 2e-6, "worst error {worst}");
    }

    #[test]
    fn matmul_matches_naive_for_every_tile_width() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for &(m, p, o) in &[(3, 7, 1), (2, 5, 4), (4, 6, 29), (5, 50, 100), (1, 1, 16)] {
            let a: Vec<f32> = (0..m * p).map(|_| uniform_pm1(&mut rng)).collect();
            let b: Vec<f32> = (0..p * o).map(|_| uniform_pm1(&mut rng)).collect();
            let mut out = vec![0.0; m * o];
            matmul(&a, m, p, (p, 1), &b, o, None, &mut out);
            for (x, y) in out.iter().zip(naive(&a, m, p, &b, o)) {
                assert!((x - y).abs() < 1e-4, "{m}x{p}x{o}: {x} vs {y}");
            }
            // The transposed view: Aᵀ·C where A is p × m.
            let at: Vec<f32> = (0..p * m).map(|_| uniform_pm1(&mut rng)).collect();
            let mut out_t = vec![0.0; m * o];
            matmul(&at, m, p, (1, m), &b, o, None, &mut out_t);
            let mut explicit = vec![0.0; m * p];
            for i in 0..m {
                for k in 0..p {
                    explicit[i * p + k] = at[k * m + i];
                }
            }
            for (x, y) in out_t.iter().zip(naive(&explicit, m, p, &b, o)) {
                assert!((x - y).abs() < 1e-4);
            }
        }
    }
}
