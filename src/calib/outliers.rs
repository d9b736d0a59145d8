//! Outlier screen after a Stage 2 fit: each row's own residual against a robust scale.
//!
//! Residual of row `i`: for 3D data, `|R m_i + t - p_i|`, the distance of the measured point
//! from the calibrated model's point after the least-squares rigid fit of the device frame
//! (for the positions objective this is the fit's own residual; for eq. 3.9's distances it is
//! computed the same way afterwards, because a pair residual sees a bad point's error only
//! along the pair's direction and shares it with every pair the point is in, so a point's RMS
//! over its pairs shrinks the error to about `1/sqrt(3)` and spreads it over the clean points).
//! For 1D data, the signed radial residual `|p_e - p_i| - r_i`.
//!
//! Scale: `s = 1.4826 MAD`, the median absolute deviation from the median scaled to a normal
//! sigma, floored at `MIN_SCALE_MM` so noise-free data flags nothing. A row is suspect when
//! `|r_i - median| > K s`. MAD ignores up to half of the rows being bad, so a few outliers
//! cannot raise the threshold that should catch them. `K = 6`, not the usual 3.5: the norm of
//! 3D normal noise follows a chi law with 3 degrees of freedom, for which 3.5 flags one clean
//! row in about 700 and 6 one in 1.7 million; real residuals are partly systematic, with
//! heavier tails still (the largest clean Meca500 row lies 4.5 robust sigmas out), while a 1 mm
//! glitch there lies beyond 15.
//!
//! Repeated readings of one pose are screened row by row; when every reading of a pose is
//! suspect, the whole pose is.

use super::kinematics::Geometry;
use super::metrics::align::{align, model_points_on};
use super::objective::{MeasuredValues, Measurements};

/// Scales a median absolute deviation to a normal standard deviation (1 / Phi^-1(3/4)).
pub const MAD_TO_SIGMA: f64 = 1.4826;
/// Robust sigmas from the median beyond which a row is suspect.
pub const K: f64 = 6.0;
/// Smallest robust scale, mm: below a tracker's resolution the screen would flag round-off.
pub const MIN_SCALE_MM: f64 = 1e-3;
/// Fewest rows a screen is made on: a median of fewer says little.
pub const MIN_ROWS: usize = 10;

/// What the residuals of a screen are.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Basis {
    /// 3D distance of each measured point from the model after the rigid frame fit.
    Positions,
    /// Signed radial residual of each row (1D).
    Radial,
}

impl Basis {
    pub fn as_str(self) -> &'static str {
        match self {
            Basis::Positions => "positions",
            Basis::Radial => "radial",
        }
    }
}

/// The outcome of a screen.
#[derive(Debug, Clone, PartialEq)]
pub struct Screen {
    pub basis: Basis,
    /// Each row's residual, mm.
    pub residuals: Vec<f64>,
    pub median: f64,
    /// `1.4826 MAD`, floored at `MIN_SCALE_MM`.
    pub scale: f64,
    pub k: f64,
    /// Suspect rows, ascending.
    pub suspects: Vec<usize>,
    /// Suspect rows whose every reading of their pose is suspect (and the pose has several).
    pub whole_pose: Vec<bool>,
}

impl Screen {
    /// Largest `|r - median|` that passes, mm.
    pub fn threshold(&self) -> f64 {
        self.k * self.scale
    }
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Median and `1.4826 MAD` (floored) of `r`; `None` for fewer than `MIN_ROWS` values.
pub fn robust_scale(r: &[f64]) -> Option<(f64, f64)> {
    if r.len() < MIN_ROWS || !r.iter().all(|v| v.is_finite()) {
        return None;
    }
    let med = median(&mut r.to_vec());
    let mut dev: Vec<f64> = r.iter().map(|v| (v - med).abs()).collect();
    let mad = median(&mut dev);
    Some((med, (MAD_TO_SIGMA * mad).max(MIN_SCALE_MM)))
}

/// Each row's own residual at the calibrated geometry (see the module's note); `radial` is
/// the fit's radial residuals for 1D data. `None` when the rigid fit is impossible.
pub fn row_residuals(
    calibrated: &Geometry,
    meas: &Measurements,
    radial: &[f64],
) -> Option<(Basis, Vec<f64>)> {
    match &meas.values {
        MeasuredValues::Points(p) => {
            let model = model_points_on(calibrated, &meas.q, &meas.target);
            let a = align(&model, p).ok()?;
            Some((Basis::Positions, a.errors))
        }
        MeasuredValues::Radii(_) => {
            (radial.len() == meas.points()).then(|| (Basis::Radial, radial.to_vec()))
        }
    }
}

/// Screens `residuals` (one per row of `meas`) with threshold `k` robust sigmas.
pub fn screen(basis: Basis, residuals: Vec<f64>, pose: &[usize], k: f64) -> Option<Screen> {
    let (median, scale) = robust_scale(&residuals)?;
    let suspects: Vec<usize> = (0..residuals.len())
        .filter(|&i| (residuals[i] - median).abs() > k * scale)
        .collect();
    // Rows per pose, and suspect rows per pose: a pose is wholly suspect when they are equal.
    let poses = pose.iter().copied().max().map_or(0, |m| m + 1);
    let (mut rows, mut flagged) = (vec![0usize; poses], vec![0usize; poses]);
    for &p in pose {
        rows[p] += 1;
    }
    for &i in &suspects {
        flagged[pose[i]] += 1;
    }
    let whole_pose = suspects
        .iter()
        .map(|&i| rows[pose[i]] > 1 && flagged[pose[i]] == rows[pose[i]])
        .collect();
    Some(Screen {
        basis,
        residuals,
        median,
        scale,
        k,
        suspects,
        whole_pose,
    })
}

/// The rows of `n` that are not in `dropped` (ascending).
pub fn kept_rows(n: usize, dropped: &[usize]) -> Vec<usize> {
    let mut out = vec![true; n];
    for &i in dropped.iter().filter(|&&i| i < n) {
        out[i] = false;
    }
    (0..n).filter(|&i| out[i]).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mad_of_a_normal_sample_estimates_its_sigma_and_ignores_a_few_gross_errors() {
        // Deterministic normal quantiles: sigma 0.1 around 0.5, plus three gross errors.
        let n = 199;
        let mut r: Vec<f64> = (1..=n)
            .map(|i| {
                let p = i as f64 / (n + 1) as f64;
                0.5 + 0.1 * inverse_normal(p)
            })
            .collect();
        r.extend([3.0, 4.0, -2.0]);
        let pose: Vec<usize> = (0..r.len()).collect();
        let s = screen(Basis::Radial, r, &pose, K).unwrap();
        assert!((s.median - 0.5).abs() < 0.01, "{}", s.median);
        assert!((s.scale - 0.1).abs() < 0.01, "{}", s.scale);
        assert_eq!(s.suspects, vec![199, 200, 201]);
        assert!(s.whole_pose.iter().all(|w| !w));
    }

    #[test]
    fn a_pose_is_flagged_whole_only_when_every_reading_is_suspect() {
        let mut r = vec![0.1; 30];
        for (i, v) in r.iter_mut().enumerate() {
            *v += 0.01 * (i % 7) as f64;
        }
        r[3] = 5.0;
        r[4] = 5.0;
        r[10] = 5.0;
        let pose: Vec<usize> = (0..30)
            .map(|i| {
                if i == 4 {
                    3
                } else if i == 11 {
                    10
                } else {
                    i
                }
            })
            .collect();
        let s = screen(Basis::Positions, r, &pose, K).unwrap();
        assert_eq!(s.suspects, vec![3, 4, 10]);
        assert_eq!(s.whole_pose, vec![true, true, false]);
    }

    #[test]
    fn noise_free_residuals_flag_nothing_and_few_rows_are_not_screened() {
        let r: Vec<f64> = (0..20).map(|i| 1e-9 * i as f64).collect();
        let pose: Vec<usize> = (0..20).collect();
        let s = screen(Basis::Positions, r, &pose, K).unwrap();
        assert!(s.suspects.is_empty());
        assert_eq!(s.scale, MIN_SCALE_MM);
        assert!(screen(Basis::Positions, vec![0.1; MIN_ROWS - 1], &pose, K).is_none());
        assert_eq!(kept_rows(5, &[1, 3]), vec![0, 2, 4]);
    }

    /// Acklam's rational approximation of the normal quantile (error below 1.2e-9).
    fn inverse_normal(p: f64) -> f64 {
        let a = [
            -3.969683028665376e1,
            2.209460984245205e2,
            -2.759285104469687e2,
            1.38357751867269e2,
            -3.066479806614716e1,
            2.506628277459239,
        ];
        let b = [
            -5.447609879822406e1,
            1.615858368580409e2,
            -1.556989798598866e2,
            6.680131188771082e1,
            -1.328068155288572e1,
        ];
        let c = [
            -7.784894002430293e-3,
            -3.223964580411365e-1,
            -2.400758277161838,
            -2.549732539343734,
            4.374664141464968,
            2.938163982698783,
        ];
        let d = [
            7.784695709041462e-3,
            3.224671290700398e-1,
            2.445134137142996,
            3.754408661907416,
        ];
        let tail = |q: f64| {
            (((((c[0] * q + c[1]) * q + c[2]) * q + c[3]) * q + c[4]) * q + c[5])
                / ((((d[0] * q + d[1]) * q + d[2]) * q + d[3]) * q + 1.0)
        };
        if p < 0.02425 {
            tail((-2.0 * p.ln()).sqrt())
        } else if p > 1.0 - 0.02425 {
            -tail((-2.0 * (1.0 - p).ln()).sqrt())
        } else {
            let q = p - 0.5;
            let r = q * q;
            (((((a[0] * r + a[1]) * r + a[2]) * r + a[3]) * r + a[4]) * r + a[5]) * q
                / (((((b[0] * r + b[1]) * r + b[2]) * r + b[3]) * r + b[4]) * r + 1.0)
        }
    }
}
