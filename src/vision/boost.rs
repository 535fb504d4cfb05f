//! Gradient-boosted decision trees with logistic loss: the second stage of
//! the spot score ([`super::spot`]).
//!
//! Why trees and not a second logistic model: the stage-2 features interact.
//! The halo's red share means little on red tissue, whose own red channel
//! clips under the laser; a white core is a laser spot when a red halo
//! surrounds it and a specular highlight when none does. A sum of weighted
//! features cannot say "this only if that"; depth-4 trees can. On the tune
//! half of the real-photograph corpus the forest, against the logistic model
//! on the same features, found more spots and fewer wrong places at every
//! threshold (docs/vision.md).
//!
//! Everything is deterministic: quantile bins per feature, greedy
//! depth-wise splits on gradient/hessian histograms (Newton steps, L2
//! regularised leaves), no sampling. A forest is stored as text
//! ([`Forest::to_text`], [`Forest::parse`]) so a refit rewrites one data
//! file, not source code.

use std::fmt::Write as _;

/// Depth of every tree: 15 inner nodes, 16 leaves.
pub const DEPTH: usize = 4;
const INNER: usize = (1 << DEPTH) - 1;
const LEAVES: usize = 1 << DEPTH;

/// One complete binary tree of depth [`DEPTH`], nodes in breadth-first
/// order: node `i` has children `2i + 1` (x <= threshold) and `2i + 2`.
#[derive(Debug, Clone, PartialEq)]
pub struct Tree {
    feature: [u8; INNER],
    threshold: [f32; INNER],
    leaf: [f32; LEAVES],
}

impl Tree {
    /// The leaf `x` falls in. Branch-free: the next node is computed from
    /// the comparison, so descents of several samples overlap instead of
    /// each level waiting on a mispredicted branch.
    fn value(&self, x: &[f64]) -> f64 {
        let mut i = 0;
        for _ in 0..DEPTH {
            let f = usize::from(self.feature[i]);
            let v = x.get(f).copied().unwrap_or(f64::NAN);
            i = 2 * i + 2 - usize::from(v <= f64::from(self.threshold[i]));
        }
        f64::from(self.leaf[i - INNER])
    }
}

/// A boosted forest: logit = base + sum of the trees' leaves.
#[derive(Debug, Clone, PartialEq)]
pub struct Forest {
    features: usize,
    base: f64,
    trees: Vec<Tree>,
}

/// How a forest is fitted.
#[derive(Debug, Clone, Copy)]
pub struct FitParams {
    pub rounds: usize,
    pub learning_rate: f64,
    /// L2 penalty on a leaf's value (in hessian units).
    pub l2: f64,
    /// A child with less hessian than this is not split off.
    pub min_child_hessian: f64,
    /// Quantile bins per feature (at most 256).
    pub bins: usize,
}

impl Default for FitParams {
    fn default() -> Self {
        Self {
            rounds: 300,
            learning_rate: 0.05,
            l2: 1.0,
            min_child_hessian: 5.0,
            bins: 64,
        }
    }
}

impl Forest {
    /// Number of features a sample must have.
    pub fn features(&self) -> usize {
        self.features
    }

    /// The log-odds that `x` is positive. A missing or NaN feature takes
    /// the right branch; nothing panics.
    pub fn logit(&self, x: &[f64]) -> f64 {
        self.base + self.trees.iter().map(|t| t.value(x)).sum::<f64>()
    }

    /// [`Self::logit`] of each of `xs`, tree by tree over all samples (the
    /// same sums, in the same order, as one call per sample).
    pub fn logits(&self, xs: &[&[f64]]) -> Vec<f64> {
        let mut sums = vec![-0.0; xs.len()];
        for t in &self.trees {
            for (s, x) in sums.iter_mut().zip(xs) {
                *s += t.value(x);
            }
        }
        sums.iter().map(|s| self.base + s).collect()
    }

    /// The text form: a header line `forest FEATURES BASE TREES`, then one
    /// line per tree: 15 `feature:threshold` pairs, `|`, 16 leaf values.
    pub fn to_text(&self) -> String {
        let mut s = format!(
            "forest {} {:e} {}\n",
            self.features,
            self.base,
            self.trees.len()
        );
        for t in &self.trees {
            let inner: Vec<String> = (0..INNER)
                .map(|i| format!("{}:{:e}", t.feature[i], t.threshold[i]))
                .collect();
            let leaves: Vec<String> = t.leaf.iter().map(|v| format!("{v:e}")).collect();
            let _ = writeln!(s, "{} | {}", inner.join(" "), leaves.join(" "));
        }
        s
    }

    /// Reads [`Forest::to_text`]'s form; the error names the line.
    pub fn parse(text: &str) -> Result<Forest, String> {
        let mut lines = text.lines().filter(|l| !l.trim().is_empty());
        let header = lines.next().ok_or("empty forest")?;
        let h: Vec<&str> = header.split_whitespace().collect();
        let [tag, features, base, count] = h[..] else {
            return Err(format!(
                "line 1: expected `forest FEATURES BASE TREES`, got `{header}`"
            ));
        };
        if tag != "forest" {
            return Err(format!("line 1: expected `forest`, got `{tag}`"));
        }
        let bad = |what: &str| format!("line 1: bad {what}");
        let features: usize = features.parse().map_err(|_| bad("feature count"))?;
        let base: f64 = base.parse().map_err(|_| bad("base"))?;
        let count: usize = count.parse().map_err(|_| bad("tree count"))?;
        if features == 0 || features > 256 {
            return Err(bad("feature count"));
        }
        let mut trees = Vec::with_capacity(count.min(10_000));
        for (k, line) in lines.enumerate() {
            let at = |e: &str| format!("line {}: {e}", k + 2);
            let (inner, leaves) = line.split_once('|').ok_or_else(|| at("no `|`"))?;
            let mut tree = Tree {
                feature: [0; INNER],
                threshold: [0.0; INNER],
                leaf: [0.0; LEAVES],
            };
            let nodes: Vec<&str> = inner.split_whitespace().collect();
            let values: Vec<&str> = leaves.split_whitespace().collect();
            if nodes.len() != INNER || values.len() != LEAVES {
                return Err(at("expected 15 nodes and 16 leaves"));
            }
            for (i, node) in nodes.iter().enumerate() {
                let (f, t) = node.split_once(':').ok_or_else(|| at("node without `:`"))?;
                let f: u8 = f.parse().map_err(|_| at("bad feature"))?;
                if usize::from(f) >= features {
                    return Err(at("feature out of range"));
                }
                tree.feature[i] = f;
                tree.threshold[i] = t.parse().map_err(|_| at("bad threshold"))?;
            }
            for (i, v) in values.iter().enumerate() {
                let v: f32 = v.parse().map_err(|_| at("bad leaf"))?;
                if !v.is_finite() {
                    return Err(at("leaf not finite"));
                }
                tree.leaf[i] = v;
            }
            trees.push(tree);
        }
        if !base.is_finite() {
            return Err(bad("base"));
        }
        if trees.len() != count {
            return Err(format!("expected {count} trees, found {}", trees.len()));
        }
        Ok(Forest {
            features,
            base,
            trees,
        })
    }

    /// Fits a forest on rows `x` (all of one length) with labels `y`.
    pub fn fit(x: &[Vec<f64>], y: &[bool], p: &FitParams) -> Forest {
        let n = x.len().min(y.len());
        let features = x.first().map_or(1, Vec::len).clamp(1, 256);
        let bins = p.bins.clamp(2, 256);
        let edges: Vec<Vec<f64>> = (0..features)
            .map(|f| quantile_edges(x[..n].iter().map(|r| r[f]), bins))
            .collect();
        let binned: Vec<Vec<u8>> = x[..n]
            .iter()
            .map(|r| {
                (0..features)
                    .map(|f| edges[f].partition_point(|&e| e < r[f]) as u8)
                    .collect()
            })
            .collect();
        let positives = y[..n].iter().filter(|&&t| t).count() as f64;
        let share = ((positives + 0.5) / (n as f64 + 1.0)).clamp(1e-6, 1.0 - 1e-6);
        let base = (share / (1.0 - share)).ln();
        let mut score = vec![base; n];
        let mut trees = Vec::with_capacity(p.rounds);
        let mut grad = vec![(0.0f64, 0.0f64); n];
        let mut node = vec![0usize; n];
        for _ in 0..p.rounds {
            for i in 0..n {
                let q = 1.0 / (1.0 + (-score[i]).exp());
                grad[i] = (q - f64::from(u8::from(y[i])), (q * (1.0 - q)).max(1e-12));
            }
            node.iter_mut().for_each(|k| *k = 0);
            let mut tree = Tree {
                feature: [0; INNER],
                threshold: [f32::INFINITY; INNER],
                leaf: [0.0; LEAVES],
            };
            // Per inner node, the last bin that goes left (all: no split).
            let mut left_bins = [usize::MAX; INNER];
            for depth in 0..DEPTH {
                let first = (1 << depth) - 1;
                let width = 1 << depth;
                // Histograms of (gradient, hessian) per node of this level,
                // feature and bin.
                let mut hist = vec![(0.0f64, 0.0f64); width * features * bins];
                for i in 0..n {
                    let k = node[i] - first;
                    let (g, h) = grad[i];
                    for f in 0..features {
                        let cell = &mut hist[(k * features + f) * bins + usize::from(binned[i][f])];
                        cell.0 += g;
                        cell.1 += h;
                    }
                }
                for k in 0..width {
                    let split = best_split(&hist, k, features, bins, p);
                    if let Some((f, b)) = split {
                        tree.feature[first + k] = f as u8;
                        tree.threshold[first + k] =
                            edges[f].get(b).map_or(f32::INFINITY, |&e| e as f32);
                        left_bins[first + k] = b;
                    }
                }
                // x <= edge[b] exactly when x's bin is at most b, so the fit
                // routes by bin as prediction will by threshold.
                for i in 0..n {
                    let k = node[i];
                    let f = usize::from(tree.feature[k]);
                    let left = usize::from(binned[i][f]) <= left_bins[k];
                    node[i] = 2 * k + if left { 1 } else { 2 };
                }
            }
            let mut sums = [(0.0f64, 0.0f64); LEAVES];
            for i in 0..n {
                let s = &mut sums[node[i] - INNER];
                s.0 += grad[i].0;
                s.1 += grad[i].1;
            }
            for (leaf, (g, h)) in tree.leaf.iter_mut().zip(sums) {
                *leaf = (-p.learning_rate * g / (h + p.l2)) as f32;
            }
            for i in 0..n {
                score[i] += f64::from(tree.leaf[node[i] - INNER]);
            }
            trees.push(tree);
        }
        Forest {
            features,
            base,
            trees,
        }
    }
}

/// Up to `bins - 1` ascending bin edges at the quantiles of `values`
/// (duplicates removed): bin j holds edge[j-1] < x <= edge[j].
fn quantile_edges(values: impl Iterator<Item = f64>, bins: usize) -> Vec<f64> {
    let mut v: Vec<f64> = values.filter(|x| x.is_finite()).collect();
    v.sort_by(f64::total_cmp);
    // Rounded to f32 as stored, so the fit routes samples exactly as the
    // stored thresholds will.
    let mut edges: Vec<f64> = (1..bins)
        .filter_map(|j| v.get(j * v.len() / bins).map(|&e| f64::from(e as f32)))
        .collect();
    edges.dedup();
    edges
}

/// The best (feature, bin) split of node `k`'s histograms: samples in bins
/// 0..=b go left. `None` when no split gains or leaves a child too light.
fn best_split(
    hist: &[(f64, f64)],
    k: usize,
    features: usize,
    bins: usize,
    p: &FitParams,
) -> Option<(usize, usize)> {
    let score = |g: f64, h: f64| g * g / (h + p.l2);
    let mut best: Option<(f64, usize, usize)> = None;
    for f in 0..features {
        let cells = &hist[(k * features + f) * bins..][..bins];
        let (gt, ht) = cells.iter().fold((0.0, 0.0), |a, c| (a.0 + c.0, a.1 + c.1));
        let parent = score(gt, ht);
        let (mut gl, mut hl) = (0.0, 0.0);
        for (b, c) in cells.iter().enumerate().take(bins - 1) {
            gl += c.0;
            hl += c.1;
            let hr = ht - hl;
            if hl < p.min_child_hessian || hr < p.min_child_hessian {
                continue;
            }
            let gain = score(gl, hl) + score(gt - gl, hr) - parent;
            if gain > 1e-9 && best.is_none_or(|(g, _, _)| gain > g) {
                best = Some((gain, f, b));
            }
        }
    }
    best.map(|(_, f, b)| (f, b))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// XOR of two features: no linear model separates it, depth-2 trees
    /// do. `a` is skewed (68 % above 0.5): with both halves balanced no
    /// single split would gain, and greedy trees never start.
    fn xor_samples() -> (Vec<Vec<f64>>, Vec<bool>) {
        let mut x = Vec::new();
        let mut y = Vec::new();
        for i in 0..40 {
            for j in 0..40 {
                let (a, b) = ((f64::from(i) / 39.0).powf(0.6), f64::from(j) / 39.0);
                x.push(vec![a, b, 0.5]);
                y.push((a > 0.5) != (b > 0.5));
            }
        }
        (x, y)
    }

    fn fit_rounds(x: &[Vec<f64>], y: &[bool], rounds: usize) -> Forest {
        Forest::fit(
            x,
            y,
            &FitParams {
                rounds,
                ..FitParams::default()
            },
        )
    }

    #[test]
    fn a_forest_learns_an_interaction_a_linear_score_cannot() {
        let (x, y) = xor_samples();
        let forest = Forest::fit(&x, &y, &FitParams::default());
        let right = x
            .iter()
            .zip(&y)
            .filter(|(r, t)| (forest.logit(r) > 0.0) == **t)
            .count();
        assert!(
            right as f64 >= 0.97 * x.len() as f64,
            "{right} of {}",
            x.len()
        );
    }

    #[test]
    fn the_fit_is_deterministic_and_its_text_round_trips() {
        let (x, y) = xor_samples();
        let a = fit_rounds(&x, &y, 20);
        let b = fit_rounds(&x, &y, 20);
        assert_eq!(a, b);
        let back = Forest::parse(&a.to_text()).expect("parses");
        for r in &x {
            assert!((back.logit(r) - a.logit(r)).abs() < 1e-5);
        }
    }

    #[test]
    fn malformed_text_is_an_error_naming_the_line() {
        let (x, y) = xor_samples();
        let text = fit_rounds(&x, &y, 2).to_text();
        assert!(Forest::parse("").is_err());
        assert!(Forest::parse("tree 3 0 1\n").is_err());
        let cut: String = text.lines().take(2).collect::<Vec<_>>().join("\n");
        assert!(
            Forest::parse(&cut)
                .expect_err("refused")
                .contains("expected 2 trees")
        );
        let bad = text.replacen('|', "", 1);
        assert!(
            Forest::parse(&bad)
                .expect_err("refused")
                .starts_with("line 2")
        );
        let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
        let (_, rest) = lines[1].split_once(':').expect("a node");
        lines[1] = format!("9:{rest}");
        let err = Forest::parse(&lines.join("\n")).expect_err("refused");
        assert!(err.contains("feature out of range"), "{err}");
    }

    #[test]
    fn scoring_many_samples_at_once_gives_each_one_its_own_score() {
        let (x, y) = xor_samples();
        let forest = fit_rounds(&x, &y, 30);
        let mut samples: Vec<&[f64]> = x.iter().map(Vec::as_slice).collect();
        let odd = [f64::NAN, 0.2, 0.5];
        samples.extend([&[][..], &odd[..]]);
        let many = forest.logits(&samples);
        assert_eq!(many.len(), samples.len());
        for (m, x) in many.iter().zip(&samples) {
            assert_eq!(m.to_bits(), forest.logit(x).to_bits());
        }
    }

    #[test]
    fn a_short_or_nan_sample_scores_without_panicking() {
        let (x, y) = xor_samples();
        let forest = fit_rounds(&x, &y, 5);
        assert!(forest.logit(&[]).is_finite());
        assert!(forest.logit(&[f64::NAN, 0.2, 0.5]).is_finite());
    }
}
