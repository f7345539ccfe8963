//! The paper's classical baselines, computed here: ordinary least squares, a CART regression
//! tree (the four targets jointly, variance reduction) and gradient boosting of such trees on
//! squared error (no well-kept Rust crate offers regression trees with boosting; linfa-trees
//! is a classifier).

// Index loops over the fixed 7×7 system and the 6 feature columns read as the math does.
#![allow(clippy::needless_range_loop)]

use crate::dataset::Sample;

/// A fitted baseline that predicts the four rotations from the six features.
pub trait Baseline {
    /// Predicted rotations (radians) for one sample.
    fn predict(&self, features: &[f64; 6]) -> [f64; 4];
}

/// Ordinary least squares with an intercept, per target, solved by the normal equations
/// (Gaussian elimination with partial pivoting on the 7×7 system, in f64).
#[derive(Debug, Clone, PartialEq)]
pub struct Linear {
    /// `coef[t][0]` is the intercept of target `t`, `coef[t][1 + i]` the weight of feature `i`.
    pub coef: [[f64; 7]; 4],
}

impl Linear {
    /// Fits on `samples`; `None` when the system is singular (e.g. a constant feature).
    pub fn fit(samples: &[Sample]) -> Option<Linear> {
        let mut ata = [[0.0f64; 7]; 7];
        let mut aty = [[0.0f64; 7]; 4];
        for s in samples {
            let f = s.features();
            let a = [1.0, f[0], f[1], f[2], f[3], f[4], f[5]];
            let y = s.targets();
            for i in 0..7 {
                for j in 0..7 {
                    ata[i][j] += a[i] * a[j];
                }
                for t in 0..4 {
                    aty[t][i] += a[i] * y[t];
                }
            }
        }
        let mut coef = [[0.0; 7]; 4];
        for t in 0..4 {
            coef[t] = solve(ata, aty[t])?;
        }
        Some(Linear { coef })
    }
}

impl Baseline for Linear {
    fn predict(&self, f: &[f64; 6]) -> [f64; 4] {
        self.coef
            .map(|c| c[0] + f.iter().zip(&c[1..]).map(|(x, w)| x * w).sum::<f64>())
    }
}

fn solve(mut a: [[f64; 7]; 7], mut b: [f64; 7]) -> Option<[f64; 7]> {
    for col in 0..7 {
        let pivot = (col..7).max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))?;
        if a[pivot][col].abs() < 1e-12 {
            return None;
        }
        a.swap(col, pivot);
        b.swap(col, pivot);
        for r in col + 1..7 {
            let k = a[r][col] / a[col][col];
            for c in col..7 {
                a[r][c] -= k * a[col][c];
            }
            b[r] -= k * b[col];
        }
    }
    let mut x = [0.0; 7];
    for r in (0..7).rev() {
        let s: f64 = (r + 1..7).map(|c| a[r][c] * x[c]).sum();
        x[r] = (b[r] - s) / a[r][r];
    }
    Some(x)
}

/// A CART regression tree over the four targets jointly: each split minimises the summed
/// squared error of all four (standardised by the training rows' spread, so every θ counts
/// alike); leaves predict the mean rotation of their rows.
#[derive(Debug, Clone, PartialEq)]
pub struct Tree {
    nodes: Vec<Node>,
}

#[derive(Debug, Clone, PartialEq)]
enum Node {
    Leaf([f64; 4]),
    Split {
        feature: usize,
        threshold: f64,
        left: usize,
        right: usize,
    },
}

impl Tree {
    /// Grows a tree to `max_depth`, splitting nodes of at least `2 × min_leaf` rows.
    pub fn fit(samples: &[Sample], max_depth: usize, min_leaf: usize) -> Tree {
        let x: Vec<[f64; 6]> = samples.iter().map(Sample::features).collect();
        let y: Vec<[f64; 4]> = samples.iter().map(Sample::targets).collect();
        Tree::fit_xy(&x, &y, max_depth, min_leaf)
    }

    /// [`Tree::fit`] on feature and target rows.
    pub fn fit_xy(x: &[[f64; 6]], y: &[[f64; 4]], max_depth: usize, min_leaf: usize) -> Tree {
        let n = y.len().max(1) as f64;
        let mut weight = [1.0; 4];
        for (t, w) in weight.iter_mut().enumerate() {
            let m = y.iter().map(|r| r[t]).sum::<f64>() / n;
            let v = y.iter().map(|r| (r[t] - m).powi(2)).sum::<f64>() / n;
            *w = if v > 0.0 { 1.0 / v } else { 1.0 };
        }
        let mut tree = Tree { nodes: Vec::new() };
        let mut idx: Vec<usize> = (0..y.len()).collect();
        tree.grow(x, y, &weight, &mut idx, max_depth, min_leaf.max(1));
        tree
    }

    fn grow(
        &mut self,
        x: &[[f64; 6]],
        y: &[[f64; 4]],
        w: &[f64; 4],
        idx: &mut [usize],
        depth: usize,
        min_leaf: usize,
    ) -> usize {
        let me = self.nodes.len();
        let mut mean = [0.0; 4];
        for &i in idx.iter() {
            for t in 0..4 {
                mean[t] += y[i][t];
            }
        }
        let n = idx.len().max(1) as f64;
        mean.iter_mut().for_each(|m| *m /= n);
        self.nodes.push(Node::Leaf(mean));
        if depth == 0 || idx.len() < 2 * min_leaf {
            return me;
        }
        // Best split: for each feature, sort the rows and scan prefix sums.
        let mut best: Option<(f64, usize, f64)> = None;
        let total: [f64; 4] = mean.map(|m| m * n);
        let total_sq: f64 = idx
            .iter()
            .map(|&i| (0..4).map(|t| w[t] * y[i][t] * y[i][t]).sum::<f64>())
            .sum();
        let parent = total_sq - (0..4).map(|t| w[t] * total[t] * total[t] / n).sum::<f64>();
        for f in 0..6 {
            idx.sort_by(|&a, &b| x[a][f].total_cmp(&x[b][f]));
            let mut left = [0.0; 4];
            for k in 0..idx.len() - 1 {
                let i = idx[k];
                for t in 0..4 {
                    left[t] += y[i][t];
                }
                let (nl, nr) = ((k + 1) as f64, (idx.len() - k - 1) as f64);
                if k + 1 < min_leaf || idx.len() - k - 1 < min_leaf || x[i][f] == x[idx[k + 1]][f] {
                    continue;
                }
                let gain: f64 = (0..4)
                    .map(|t| {
                        let r = total[t] - left[t];
                        w[t] * (left[t] * left[t] / nl + r * r / nr)
                    })
                    .sum::<f64>()
                    - (0..4).map(|t| w[t] * total[t] * total[t] / n).sum::<f64>();
                if best.is_none_or(|b| gain > b.0) {
                    best = Some((gain, f, 0.5 * (x[i][f] + x[idx[k + 1]][f])));
                }
            }
        }
        let Some((gain, feature, threshold)) = best else {
            return me;
        };
        if gain <= 1e-12 * parent.max(1e-300) {
            return me;
        }
        idx.sort_by(|&a, &b| x[a][feature].total_cmp(&x[b][feature]));
        let cut = idx.partition_point(|&i| x[i][feature] <= threshold);
        let (l, r) = idx.split_at_mut(cut);
        let left = self.grow(x, y, w, l, depth - 1, min_leaf);
        let right = self.grow(x, y, w, r, depth - 1, min_leaf);
        self.nodes[me] = Node::Split {
            feature,
            threshold,
            left,
            right,
        };
        me
    }

    /// Number of leaves.
    pub fn leaves(&self) -> usize {
        self.nodes
            .iter()
            .filter(|n| matches!(n, Node::Leaf(_)))
            .count()
    }
}

impl Baseline for Tree {
    fn predict(&self, f: &[f64; 6]) -> [f64; 4] {
        let mut at = 0;
        loop {
            match &self.nodes[at] {
                Node::Leaf(v) => return *v,
                Node::Split {
                    feature,
                    threshold,
                    left,
                    right,
                } => {
                    at = if f[*feature] <= *threshold {
                        *left
                    } else {
                        *right
                    }
                }
            }
        }
    }
}

/// Gradient boosting on squared error: the mean, then `rounds` trees of depth `depth`, each
/// fitted to the residuals and added with the shrinkage `rate`.
#[derive(Debug, Clone, PartialEq)]
pub struct Boosted {
    base: [f64; 4],
    rate: f64,
    trees: Vec<Tree>,
}

impl Boosted {
    /// Fits on `samples`.
    pub fn fit(samples: &[Sample], rounds: usize, depth: usize, rate: f64) -> Boosted {
        let x: Vec<[f64; 6]> = samples.iter().map(Sample::features).collect();
        let y: Vec<[f64; 4]> = samples.iter().map(Sample::targets).collect();
        let n = y.len().max(1) as f64;
        let mut base = [0.0; 4];
        for r in &y {
            for t in 0..4 {
                base[t] += r[t] / n;
            }
        }
        let mut fx: Vec<[f64; 4]> = vec![base; y.len()];
        let mut trees = Vec::with_capacity(rounds);
        for _ in 0..rounds {
            let resid: Vec<[f64; 4]> = y
                .iter()
                .zip(&fx)
                .map(|(a, b)| [0, 1, 2, 3].map(|t| a[t] - b[t]))
                .collect();
            let tree = Tree::fit_xy(&x, &resid, depth, 20);
            for (f, xi) in fx.iter_mut().zip(&x) {
                let p = tree.predict(xi);
                for t in 0..4 {
                    f[t] += rate * p[t];
                }
            }
            trees.push(tree);
        }
        Boosted { base, rate, trees }
    }
}

impl Baseline for Boosted {
    fn predict(&self, f: &[f64; 6]) -> [f64; 4] {
        let mut out = self.base;
        for tree in &self.trees {
            let p = tree.predict(f);
            for t in 0..4 {
                out[t] += self.rate * p[t];
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::{DrumRotations, Frame, Position};

    fn sample(f: [f64; 6], t: [f64; 4]) -> Sample {
        Sample {
            position: Position::new(f[0], f[1], f[2]),
            frame: Frame {
                breadth: f[3],
                depth: f[4],
                height: f[5],
            },
            drum_radius: 0.008,
            rotations: DrumRotations(t),
        }
    }

    #[test]
    fn least_squares_recovers_an_exact_linear_map_and_a_tree_a_step() {
        let mut s = Vec::new();
        for i in 0..200u32 {
            let f = [0, 1, 2, 3, 4, 5].map(|k| f64::from((i * (k + 3) + k * k) % 17) + 1.0);
            let t = [
                2.0 + f[0] - 3.0 * f[5],
                f[1] * 0.5,
                -1.0 + f[2] + f[3],
                if f[4] > 8.0 { 10.0 } else { -10.0 },
            ];
            s.push(sample(f, t));
        }
        let lin = Linear::fit(&s).unwrap();
        assert!((lin.coef[0][0] - 2.0).abs() < 1e-8 && (lin.coef[0][6] + 3.0).abs() < 1e-8);
        assert!((lin.coef[1][2] - 0.5).abs() < 1e-8);
        let tree = Tree::fit(&s, 8, 1);
        for x in &s {
            let p = tree.predict(&x.features());
            assert!((p[3] - x.targets()[3]).abs() < 1e-9);
        }
        // Boosting drives the training error of a smooth target down round by round.
        let sse = |b: &Boosted| -> f64 {
            s.iter()
                .map(|x| (b.predict(&x.features())[0] - x.targets()[0]).powi(2))
                .sum()
        };
        let (few, many) = (Boosted::fit(&s, 2, 3, 0.3), Boosted::fit(&s, 40, 3, 0.3));
        assert!(
            sse(&many) < 0.1 * sse(&few),
            "{} vs {}",
            sse(&many),
            sse(&few)
        );
    }
}
