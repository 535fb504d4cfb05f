//! The learned spot score's models ([`super`]): the logistic stage 1 and
//! its fit, the two boosted forests (`src/vision/spot_stage1.forest` and
//! `spot_stage2.forest`), and the order in which stage 2 tries the peaks.

use super::{Peak, STAGE1, STAGE1_RERANK};
use crate::vision::boost::Forest;

/// A logistic model on clamped, standardised features.
#[derive(Debug, Clone, Copy)]
pub struct Model<const N: usize> {
    pub lo: [f64; N],
    pub hi: [f64; N],
    pub mean: [f64; N],
    pub sd: [f64; N],
    pub w: [f64; N],
    pub b: f64,
}

impl<const N: usize> Model<N> {
    /// Log-odds that the features belong to the spot.
    pub fn logit(&self, x: &[f64; N]) -> f64 {
        let mut s = self.b;
        for (i, &xi) in x.iter().enumerate() {
            let v = xi.clamp(self.lo[i], self.hi[i]);
            s += self.w[i] * (v - self.mean[i]) / self.sd[i];
        }
        s
    }
}

/// Logistic function.
pub fn probability(logit: f64) -> f64 {
    1.0 / (1.0 + (-logit).exp())
}

/// Fits a logistic model (L2-regularised, full-batch gradient descent) on
/// `x` with labels `y`: features are clamped to their 0.5-99.5 percentiles
/// and standardised first. Used by the reproducible fit (see module doc).
#[allow(clippy::needless_range_loop)] // index loops over N features read best
pub fn fit_logistic<const N: usize>(x: &[[f64; N]], y: &[bool], l2: f64, iters: usize) -> Model<N> {
    let m = x.len().max(1);
    let mut lo = [0.0; N];
    let mut hi = [0.0; N];
    for i in 0..N {
        let mut col: Vec<f64> = x.iter().map(|r| r[i]).collect();
        col.sort_by(f64::total_cmp);
        let q = |f: f64| {
            col.get(((col.len() as f64 - 1.0) * f).round() as usize)
                .copied()
        };
        lo[i] = q(0.005).unwrap_or(0.0);
        hi[i] = q(0.995).unwrap_or(0.0);
    }
    let clamped: Vec<[f64; N]> = x
        .iter()
        .map(|r| std::array::from_fn(|i| r[i].clamp(lo[i], hi[i])))
        .collect();
    let mut mean = [0.0; N];
    let mut sd = [0.0; N];
    for i in 0..N {
        mean[i] = clamped.iter().map(|r| r[i]).sum::<f64>() / m as f64;
        let var = clamped
            .iter()
            .map(|r| (r[i] - mean[i]).powi(2))
            .sum::<f64>()
            / m as f64;
        sd[i] = var.sqrt().max(1e-9);
    }
    let z: Vec<[f64; N]> = clamped
        .iter()
        .map(|r| std::array::from_fn(|i| (r[i] - mean[i]) / sd[i]))
        .collect();
    let (mut w, mut b) = ([0.0; N], 0.0);
    let rate = 0.5;
    for _ in 0..iters {
        let mut gw = [0.0; N];
        let mut gb = 0.0;
        for (row, &t) in z.iter().zip(y) {
            let s = b + (0..N).map(|i| w[i] * row[i]).sum::<f64>();
            let g = probability(s) - f64::from(u8::from(t));
            for i in 0..N {
                gw[i] += g * row[i];
            }
            gb += g;
        }
        for i in 0..N {
            w[i] -= rate * (gw[i] / m as f64 + l2 * w[i]);
        }
        b -= rate * gb / m as f64;
    }
    Model {
        lo,
        hi,
        mean,
        sd,
        w,
        b,
    }
}

/// Rust source of a model constant (for pasting the fit into this file).
pub fn model_source<const N: usize>(name: &str, m: &Model<N>) -> String {
    let arr = |a: &[f64; N]| {
        a.iter()
            .map(|v| format!("{v:.6e}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    format!(
        "pub const {name}: Model<{N}> = Model {{\n    lo: [{}],\n    hi: [{}],\n    mean: [{}],\n    sd: [{}],\n    w: [{}],\n    b: {:.6e},\n}};\n",
        arr(&m.lo),
        arr(&m.hi),
        arr(&m.mean),
        arr(&m.sd),
        arr(&m.w),
        m.b
    )
}

// stage 1: 1909539 samples, 11278 positive; its forest: 357529 samples, 10773 positive; stage 2: 58327 samples, 8978 positive
/// Stage-1 model, fitted on the tune corpus ([`crate::vision::spot_fit`]).
pub const STAGE1_MODEL: Model<14> = Model {
    lo: [
        2.014140e1,
        6.343750e0,
        1.000000e0,
        -7.600000e-1,
        -7.645788e-1,
        1.045034e-1,
        -5.458279e-1,
        -8.435105e-1,
        0.000000e0,
        1.254646e-1,
        2.181250e1,
        6.569343e-2,
        0.000000e0,
        3.983814e-1,
    ],
    hi: [
        1.828245e2,
        2.069062e2,
        1.500000e1,
        5.884194e-1,
        5.678749e-1,
        1.638877e0,
        9.411374e-1,
        9.392729e-1,
        1.000000e0,
        9.470403e-1,
        2.365312e2,
        1.000000e0,
        1.000000e0,
        1.722269e1,
    ],
    mean: [
        5.565004e1,
        5.897355e1,
        6.717764e0,
        3.389686e-2,
        -2.359595e-2,
        5.374382e-1,
        4.228920e-1,
        3.107909e-1,
        2.813684e-1,
        4.762110e-1,
        1.321713e2,
        5.223534e-1,
        9.346298e-1,
        1.943746e0,
    ],
    sd: [
        3.276201e1,
        3.934808e1,
        4.311201e0,
        2.150052e-1,
        1.921232e-1,
        2.771059e-1,
        2.467056e-1,
        3.728115e-1,
        4.496668e-1,
        1.947164e-1,
        5.073601e1,
        2.889985e-1,
        2.471780e-1,
        1.933379e0,
    ],
    w: [
        3.978111e-1,
        -1.501665e-1,
        1.608016e-1,
        -1.465502e-1,
        -3.190136e-3,
        -1.098007e0,
        1.387530e0,
        9.146346e-2,
        3.937158e-1,
        -1.914129e-1,
        4.576516e-1,
        7.143205e-1,
        1.054683e-1,
        3.531096e-1,
    ],
    b: -7.033928e0,
};
/// Stage-1 forest: ranks the [`STAGE1_RERANK`] best peaks of the logistic
/// model again, on the same features, fitted on the tune corpus
/// ([`crate::vision::spot_fit`]), stored in `spot_stage1.forest`. Why a second
/// ranking: stage 2 sees only [`super::STAGE2_KEEP`] peaks, and a weighted sum of
/// the stage-1 features placed the spot lower than that in 13 % of the
/// validation frames whose spot has a peak (red tissue, where the halo's
/// red share means little, and strong texture); the forest, in 6 %.
pub static STAGE1_FOREST: std::sync::LazyLock<Forest> = std::sync::LazyLock::new(|| {
    Forest::parse(include_str!("../spot_stage1.forest"))
        .expect("spot_stage1.forest is checked by the unit test `the_stored_forests_parse`")
});

/// The models of the spot score: the built-in ones, or those of a fit.
#[derive(Debug, Clone, Copy)]
pub struct Models<'a> {
    pub stage1: &'a Model<STAGE1>,
    pub rerank: &'a Forest,
    pub stage2: &'a Forest,
    /// Peaks whose logistic log-odds are below this never reach stage 2.
    pub floor: f64,
}

impl Models<'static> {
    /// The models fitted into the source (this module's constants).
    pub fn builtin() -> Self {
        Self {
            stage1: &STAGE1_MODEL,
            rerank: &STAGE1_FOREST,
            stage2: &STAGE2_FOREST,
            floor: STAGE1_FLOOR,
        }
    }
}

/// The peaks the stage-1 forest ranks again (indices, best first): the
/// [`STAGE1_RERANK`] best by the logistic log-odds at or above `floor`.
/// Ties keep the order of C (a stable sort of indices).
pub fn rerank_shortlist(peaks: &[Peak], floor: f64) -> Vec<usize> {
    let mut order: Vec<usize> = (0..peaks.len())
        .filter(|&i| peaks[i].logit >= floor)
        .collect();
    order.sort_by(|&a, &b| peaks[b].logit.total_cmp(&peaks[a].logit));
    order.truncate(STAGE1_RERANK);
    order
}

/// The order in which stage 2 tries `peaks` (indices, best first): the
/// [`rerank_shortlist`] ranked again by the stage-1 forest, whose log-odds
/// each of them keeps in [`Peak::rank`].
pub fn stage2_order(peaks: &mut [Peak], models: &Models) -> Vec<usize> {
    let mut order = rerank_shortlist(peaks, models.floor);
    let features: Vec<&[f64]> = order.iter().map(|&i| &peaks[i].features[..]).collect();
    for (&i, rank) in order.iter().zip(models.rerank.logits(&features)) {
        peaks[i].rank = rank;
    }
    order.sort_by(|&a, &b| peaks[b].rank.total_cmp(&peaks[a].rank));
    order
}

/// Stage-2 model: a boosted forest fitted on the tune corpus
/// ([`crate::vision::spot_fit`]), stored in `spot_stage2.forest`.
pub static STAGE2_FOREST: std::sync::LazyLock<Forest> = std::sync::LazyLock::new(|| {
    Forest::parse(include_str!("../spot_stage2.forest"))
        .expect("spot_stage2.forest is checked by the unit test `the_stored_forests_parse`")
});
/// Stage 2 skips peaks scoring below this in stage 1 (the 1st percentile
/// of the spots' stage-1 scores in the fit).
pub const STAGE1_FLOOR: f64 = -7.0086;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vision::spot::STAGE2;

    /// Peaks whose logistic log-odds fall with their index; feature 0 is
    /// 1 for the `marked` ones, 0 for the rest.
    fn ranked_peaks(n: usize, marked: &[usize]) -> Vec<Peak> {
        (0..n)
            .map(|i| {
                let mut features = [0.0; STAGE1];
                features[0] = f64::from(u8::from(marked.contains(&i)));
                Peak {
                    x: i as i32,
                    y: 0,
                    features,
                    tissue: 0.0,
                    logit: -(i as f64),
                    rank: -(i as f64),
                }
            })
            .collect()
    }

    #[test]
    fn the_stage1_forest_reorders_only_the_logistic_shortlist() {
        // One tree that says +1 where feature 0 > 0.5 and -1 elsewhere.
        let inner = vec!["0:5e-1"; 15].join(" ");
        let mut leaves = vec!["0"; 16];
        (leaves[0], leaves[15]) = ("-1", "1");
        let text = format!("forest {STAGE1} 0 1\n{inner} | {}\n", leaves.join(" "));
        let rerank = Forest::parse(&text).expect("parses");
        let models = Models {
            rerank: &rerank,
            floor: -48.0,
            ..Models::builtin()
        };
        // Marked: one inside the shortlist (logistic rank 30), one beyond it
        // (rank 45), one below the floor (rank 49).
        let mut peaks = ranked_peaks(50, &[30, 45, 49]);
        let order = stage2_order(&mut peaks, &models);
        assert_eq!(order.len(), STAGE1_RERANK);
        assert_eq!(order[0], 30, "the forest's favourite comes first");
        assert_eq!(peaks[30].rank, 1.0);
        assert!(!order.contains(&45) && !order.contains(&49));
        // The others keep the logistic order among themselves.
        let rest: Vec<usize> = (0..STAGE1_RERANK).filter(|&i| i != 30).collect();
        assert_eq!(order[1..], rest[..]);
        // Beyond the shortlist no forest ran: the logistic log-odds stay.
        assert_eq!(peaks[45].rank, -45.0);
    }

    #[test]
    fn the_stored_forests_parse() {
        let stage1 = Forest::parse(include_str!("../spot_stage1.forest")).expect("parses");
        assert_eq!(stage1.features(), STAGE1);
        let stage2 = Forest::parse(include_str!("../spot_stage2.forest")).expect("parses");
        assert_eq!(stage2.features(), STAGE2);
    }

    #[test]
    fn logistic_fit_separates_an_informative_feature() {
        // Feature 0 decides the label, feature 1 is noise.
        let x: Vec<[f64; 2]> = (0..200)
            .map(|i| [f64::from(i % 2) + 0.1 * f64::from(i % 7), f64::from(i % 5)])
            .collect();
        let y: Vec<bool> = (0..200).map(|i| i % 2 == 1).collect();
        let m = fit_logistic(&x, &y, 1e-3, 2000);
        assert!(m.w[0] > 1.0 && m.w[0].abs() > 5.0 * m.w[1].abs(), "{m:?}");
        assert!(probability(m.logit(&[1.2, 3.0])) > 0.9);
        assert!(probability(m.logit(&[0.1, 3.0])) < 0.1);
        // Clamping: an extreme value cannot push the score beyond the fit's range.
        assert_eq!(m.logit(&[1e9, 0.0]), m.logit(&[m.hi[0], 0.0]));
    }
}
