//! Particle swarm optimisation of one scalar (the Broyden rate kappa) over
//! an interval (Eqs. 22-23).
//!
//! Positions are kept inside the interval (a particle leaving it is put back
//! on the bound and its velocity zeroed) and velocities are limited to the
//! interval's width: with w = 0.8 and c1 = c2 = 2 an unclamped swarm is not
//! guaranteed to converge. All randomness comes from the caller's RNG, so a
//! seed fixes the result.

use rand::Rng;

use crate::config::ServoConfig;

/// Swarm constants (Sec. V.C: 50 particles, w = 0.8, c1 = c2 = 2, 50
/// iterations at most).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PsoParams {
    pub particles: usize,
    pub max_iterations: usize,
    pub inertia: f64,
    pub c1: f64,
    pub c2: f64,
    /// Early stop: the global best improved by less than this...
    pub tolerance: f64,
    /// ...over this many consecutive iterations.
    pub stall_iterations: usize,
}

impl PsoParams {
    pub fn from_config(c: &ServoConfig) -> Self {
        Self {
            particles: c.pso_particles.max(1),
            max_iterations: c.pso_max_iterations.max(1),
            inertia: c.pso_inertia,
            c1: c.pso_c1,
            c2: c.pso_c2,
            tolerance: c.pso_tolerance,
            stall_iterations: c.pso_stall_iterations.max(1),
        }
    }
}

impl Default for PsoParams {
    fn default() -> Self {
        Self::from_config(&ServoConfig::default())
    }
}

/// The best point found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PsoResult {
    pub x: f64,
    pub value: f64,
    /// Velocity/position updates run (0 if the initial swarm was all it took).
    pub iterations: usize,
}

/// Minimises `f` over `[lo, hi]`. `seeds` are evaluated as extra initial
/// particles (the JO laws pass the constant-kappa candidate), so the result
/// is never worse than the best seed. Non-finite objective values count as
/// +infinity.
pub fn minimize<R, F>(
    mut f: F,
    lo: f64,
    hi: f64,
    seeds: &[f64],
    params: &PsoParams,
    rng: &mut R,
) -> PsoResult
where
    R: Rng + ?Sized,
    F: FnMut(f64) -> f64,
{
    let (lo, hi) = if lo <= hi { (lo, hi) } else { (hi, lo) };
    let width = hi - lo;
    let mut eval = |x: f64| {
        let v = f(x);
        if v.is_nan() { f64::INFINITY } else { v }
    };
    let n = params.particles.max(1);
    let mut x: Vec<f64> = (0..n).map(|_| lo + width * rng.random::<f64>()).collect();
    let mut v: Vec<f64> = (0..n)
        .map(|_| width * (2.0 * rng.random::<f64>() - 1.0))
        .collect();
    for (slot, s) in x.iter_mut().zip(seeds) {
        *slot = s.clamp(lo, hi);
    }
    let mut best_x = x.clone();
    let mut best_f: Vec<f64> = x.iter().map(|&xi| eval(xi)).collect();
    let (mut g_x, mut g_f) = argmin(&best_x, &best_f);
    let mut stall = 0;
    let mut iterations = 0;
    if width <= 0.0 {
        return PsoResult {
            x: g_x,
            value: g_f,
            iterations,
        };
    }
    while iterations < params.max_iterations {
        iterations += 1;
        for i in 0..n {
            let r1: f64 = rng.random();
            let r2: f64 = rng.random();
            v[i] = params.inertia * v[i]
                + params.c1 * r1 * (best_x[i] - x[i])
                + params.c2 * r2 * (g_x - x[i]);
            v[i] = v[i].clamp(-width, width);
            x[i] += v[i];
            if x[i] < lo || x[i] > hi {
                x[i] = x[i].clamp(lo, hi);
                v[i] = 0.0;
            }
            let fi = eval(x[i]);
            if fi < best_f[i] {
                best_f[i] = fi;
                best_x[i] = x[i];
            }
        }
        let (nx, nf) = argmin(&best_x, &best_f);
        let improvement = g_f - nf;
        if nf < g_f {
            g_x = nx;
            g_f = nf;
        }
        // An infinite best that stays infinite is "no change" too.
        if improvement.is_nan() || improvement <= params.tolerance {
            stall += 1;
            if stall >= params.stall_iterations {
                break;
            }
        } else {
            stall = 0;
        }
    }
    PsoResult {
        x: g_x,
        value: g_f,
        iterations,
    }
}

fn argmin(x: &[f64], f: &[f64]) -> (f64, f64) {
    let mut bi = 0;
    for i in 1..f.len() {
        if f[i] < f[bi] {
            bi = i;
        }
    }
    (x[bi], f[bi])
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn finds_a_parabola_minimum() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let r = minimize(
            |k| (k - 0.3) * (k - 0.3),
            0.0,
            1.0,
            &[],
            &PsoParams::default(),
            &mut rng,
        );
        assert!((r.x - 0.3).abs() < 1e-2, "{r:?}");
        assert!(r.iterations <= 50);
    }

    #[test]
    fn seed_bounds_the_result() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let params = PsoParams {
            particles: 2,
            max_iterations: 1,
            ..PsoParams::default()
        };
        let f = |k: f64| (k - 0.9).abs();
        let r = minimize(f, 0.0, 1.0, &[0.9], &params, &mut rng);
        assert!(r.value <= f(0.9));
    }
}
