//! Simulated annealing (§3.5, steps 1-8) used to propose starting points.
//!
//! Variables are mapped to the unit box `u in [-1, 1]^m` of Omega. From a uniform random start,
//! each step moves to `u + T_k z` (z standard normal, reflected into the box) with the fast
//! schedule `T_k = T_0 / (1 + k)`; a worse point is kept with probability `exp(-Delta / (T_k y_0))`
//! (`y_0` the start's cost, so the acceptance is unit-free). After `reanneal_interval` accepted
//! points the schedule restarts from a halved `T_0` (re-annealing). The best point visited is
//! returned, whatever the final state.

use super::{Bounds, Control};
use crate::calib::objective::Problem;
use crate::calib::{Error, refuse};
use rand::Rng;
use rand_distr::StandardNormal;

/// Tuning of one annealing run.
#[derive(Debug, Clone, PartialEq)]
pub struct SaSettings {
    /// Cost evaluations per run (the stopping criterion of §3.5).
    pub iterations: usize,
    /// Initial temperature in unit-box widths.
    pub initial_temperature: f64,
    /// Accepted points between re-annealings.
    pub reanneal_interval: usize,
}

impl Default for SaSettings {
    fn default() -> Self {
        SaSettings {
            iterations: 150,
            initial_temperature: 0.5,
            reanneal_interval: 40,
        }
    }
}

impl SaSettings {
    /// Validated construction.
    pub fn new(
        iterations: usize,
        initial_temperature: f64,
        reanneal_interval: usize,
    ) -> Result<Self, Error> {
        if iterations == 0 || reanneal_interval == 0 {
            return Err(refuse(
                "annealing needs at least one iteration and a re-anneal interval of at least one",
            ));
        }
        if !(initial_temperature.is_finite() && initial_temperature > 0.0) {
            return Err(refuse(format!(
                "initial temperature must be positive, got {initial_temperature}"
            )));
        }
        Ok(SaSettings {
            iterations,
            initial_temperature,
            reanneal_interval,
        })
    }
}

/// A uniform random point of the box.
pub fn uniform_point(bounds: &Bounds, rng: &mut impl Rng) -> Vec<f64> {
    bounds
        .lower
        .iter()
        .zip(&bounds.upper)
        .map(|(lo, hi)| {
            if hi > lo {
                rng.gen_range(*lo..*hi)
            } else {
                *lo
            }
        })
        .collect()
}

fn reflect(u: f64) -> f64 {
    // Fold onto [-1, 1] (a step can overshoot by several widths at high temperature).
    let t = (u + 1.0).rem_euclid(4.0);
    if t <= 2.0 { t - 1.0 } else { 3.0 - t }
}

/// One annealing run; returns the best point visited and its cost.
pub fn anneal(
    problem: &mut Problem,
    bounds: &Bounds,
    settings: &SaSettings,
    rng: &mut impl Rng,
    control: Control<'_>,
) -> (Vec<f64>, f64) {
    let m = bounds.lower.len();
    let centre: Vec<f64> = (0..m)
        .map(|k| 0.5 * (bounds.lower[k] + bounds.upper[k]))
        .collect();
    let half: Vec<f64> = (0..m)
        .map(|k| 0.5 * (bounds.upper[k] - bounds.lower[k]))
        .collect();
    let to_x = |u: &[f64], x: &mut [f64]| {
        for k in 0..m {
            x[k] = centre[k] + half[k] * u[k];
        }
    };
    let mut u: Vec<f64> = (0..m).map(|_| rng.gen_range(-1.0..1.0)).collect();
    let mut x = vec![0.0; m];
    to_x(&u, &mut x);
    let mut y = problem.cost(&x);
    let scale = y.abs().max(1e-300);
    let (mut best_x, mut best_y) = (x.clone(), y);
    let (mut t0, mut k, mut accepted) = (settings.initial_temperature, 0usize, 0usize);
    let mut trial_u = vec![0.0; m];
    for _ in 0..settings.iterations {
        if control.cancelled() {
            break;
        }
        let t = t0 / (1.0 + k as f64);
        for j in 0..m {
            let z: f64 = rng.sample(StandardNormal);
            trial_u[j] = reflect(u[j] + t * z);
        }
        to_x(&trial_u, &mut x);
        let y_new = problem.cost(&x);
        k += 1;
        let accept = y_new < y || rng.r#gen::<f64>() < (-(y_new - y) / (t * scale)).exp();
        if accept && y_new.is_finite() {
            u.copy_from_slice(&trial_u);
            y = y_new;
            accepted += 1;
            if y < best_y {
                best_y = y;
                best_x.copy_from_slice(&x);
            }
            if accepted % settings.reanneal_interval == 0 {
                t0 *= 0.5;
                k = 0;
            }
        }
    }
    (best_x, best_y)
}

#[cfg(test)]
mod tests {
    use super::reflect;

    #[test]
    fn reflection_stays_in_the_unit_box() {
        for v in [-7.3, -1.5, -1.0, 0.2, 1.0, 1.7, 5.9] {
            let r = reflect(v);
            assert!((-1.0..=1.0).contains(&r), "{v} -> {r}");
        }
        assert!((reflect(1.25) - 0.75).abs() < 1e-12);
        assert!((reflect(-1.25) + 0.75).abs() < 1e-12);
    }
}
