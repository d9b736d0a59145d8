//! The predicted covariance of a calibration at given poses and the validation error it implies.
//!
//! Linearised at the nominal robot with noise-free data, the estimate's error is zero-mean with
//! covariance `sigma^2 H^-1` (1DCAL radii and the positions objective: independent residuals)
//! or the sandwich `sigma^2 H^-1 (J^T B)(J^T B)^T H^-1` (3DCAL distances, whose pairs share the
//! noise of their points; `B = dl/dm`), exactly as Stage 2 reports its standard errors. `H` and
//! `(J^T B)(J^T B)^T` come from `objective::Problem`, so the planner uses the Jacobians the
//! calibration will use.
//!
//! Validation error: distances (and radii) do not see where the base frame is, so the error at a
//! validation pose is measured after the best rigid alignment, as the validation's alignment
//! test does. Linearised, the aligned errors over validation poses `v` are `P A de`, with `A` the
//! stacked point Jacobians `J_v`, `R_v = [I, -[p_v]x]` the small rigid motions and `P` the
//! projection off them; the mean squared error is `tr(W Cov)`, `W = A^T P A / V`.

use super::super::kinematics::{Frames, Geometry, frames_into, point_jacobian};
use super::super::objective::{Measurements, Objective, Problem};
use super::super::params::Method;
use super::design::{Candidates, spd_inverse};
use nalgebra::{DMatrix, Matrix3, Vector3};

/// The linearised problem: geometry, selected indices, method, objective, encoder (1D).
#[derive(Debug, Clone)]
pub struct Linear {
    pub geometry: Geometry,
    pub selection: Vec<usize>,
    pub method: Method,
    pub objective: Objective,
    pub encoder: Option<Vector3<f64>>,
}

fn skew(p: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -p.z, p.y, p.z, 0.0, -p.x, -p.y, p.x, 0.0)
}

impl Linear {
    /// Selected error parameters.
    pub fn errors(&self) -> usize {
        self.selection.len()
    }

    /// Variables of the design's information: errors, then the nuisance (frame or encoder).
    pub fn design_dim(&self) -> usize {
        self.errors()
            + match self.method {
                Method::OneD => 3,
                Method::ThreeD => 6,
            }
    }

    /// Tool points and point Jacobians (row-major 3 x m) of poses `q` (radians).
    pub fn points(&self, q: &[f64]) -> (Vec<Vector3<f64>>, Vec<f64>) {
        let n = self.geometry.joints;
        let m = self.errors();
        let mut f = Frames::with_joints(n);
        let count = q.len() / n;
        let mut pts = Vec::with_capacity(count);
        let mut jac = vec![0.0; count * 3 * m];
        for i in 0..count {
            frames_into(&self.geometry, &q[i * n..(i + 1) * n], &mut f);
            pts.push(f.point);
            point_jacobian(&f, n, &self.selection, &mut jac[i * 3 * m..(i + 1) * 3 * m]);
        }
        (pts, jac)
    }

    /// The design's information rows of each pose. 1D: the radial row `[-u^T J, u^T]` (exact).
    /// 3D: the three position rows with the device frame, `[J, I, -[p]x]`: the information the
    /// points carry about the errors whatever the base frame, exact for the positions objective
    /// and the surrogate the distances objective is designed with.
    pub fn candidates(&self, q: &[f64]) -> Candidates {
        let (pts, jac) = self.points(q);
        let (m, d) = (self.errors(), self.design_dim());
        let k = if self.method == Method::OneD { 1 } else { 3 };
        let mut rows = vec![0.0; pts.len() * d * k];
        for (i, p) in pts.iter().enumerate() {
            let ji = &jac[i * 3 * m..(i + 1) * 3 * m];
            let out = &mut rows[i * d * k..(i + 1) * d * k];
            match self.method {
                Method::OneD => {
                    let e = self.encoder.unwrap_or_default();
                    let u = (e - p).try_normalize(1e-12).unwrap_or_default();
                    for c in 0..m {
                        out[c] = -(u.x * ji[c] + u.y * ji[m + c] + u.z * ji[2 * m + c]);
                    }
                    out[m..m + 3].copy_from_slice(u.as_slice());
                }
                Method::ThreeD => {
                    let s = skew(p);
                    for r in 0..3 {
                        let col = &mut out[r * d..(r + 1) * d];
                        col[..m].copy_from_slice(&ji[r * m..(r + 1) * m]);
                        col[m + r] = 1.0;
                        for c in 0..3 {
                            col[m + 3 + c] = -s[(r, c)];
                        }
                    }
                }
            }
        }
        Candidates { dim: d, k, rows }
    }

    /// `W = A^T P A / V` over validation poses `q` (m x m): mean squared aligned error per
    /// unit of error-covariance.
    pub fn validation_weight(&self, q: &[f64]) -> DMatrix<f64> {
        let (pts, jac) = self.points(q);
        let m = self.errors();
        let mut ata = DMatrix::zeros(m, m);
        let mut atr = DMatrix::zeros(m, 6);
        let mut rtr = DMatrix::zeros(6, 6);
        for (i, p) in pts.iter().enumerate() {
            let a = DMatrix::from_row_slice(3, m, &jac[i * 3 * m..(i + 1) * 3 * m]);
            let mut r = DMatrix::zeros(3, 6);
            let s = skew(p);
            for k in 0..3 {
                r[(k, k)] = 1.0;
                for c in 0..3 {
                    r[(k, 3 + c)] = -s[(k, c)];
                }
            }
            ata += a.transpose() * &a;
            atr += a.transpose() * &r;
            rtr += r.transpose() * &r;
        }
        let v = pts.len().max(1) as f64;
        match spd_inverse(&rtr) {
            Some(rinv) => (ata - &atr * rinv * atr.transpose()) / v,
            None => ata / v,
        }
    }

    /// `W` padded to the design's dimension (zero on the nuisance).
    pub fn padded(&self, w: &DMatrix<f64>) -> DMatrix<f64> {
        let (m, d) = (self.errors(), self.design_dim());
        DMatrix::from_fn(d, d, |a, b| if a < m && b < m { w[(a, b)] } else { 0.0 })
    }

    /// Covariance of the estimated errors (m x m) for unit noise at poses `q`, as Stage 2
    /// computes it for the calibration's objective; `None` when the poses cannot identify them.
    pub fn covariance(&self, q: &[f64]) -> Option<DMatrix<f64>> {
        let (pts, _) = self.points(q);
        let n = self.geometry.joints;
        let m = self.errors();
        let (meas, x) = match self.method {
            Method::ThreeD => {
                let xyz = pts.iter().flat_map(|p| [p.x, p.y, p.z]).collect();
                (Measurements::three_d(n, q.to_vec(), xyz), vec![0.0; m])
            }
            Method::OneD => {
                let e = self.encoder?;
                let r = pts.iter().map(|p| (e - p).norm()).collect();
                let mut x = vec![0.0; m + 3];
                x[m..].copy_from_slice(e.as_slice());
                (Measurements::one_d(n, q.to_vec(), r), x)
            }
        };
        let mut problem = Problem::new(self.geometry.clone(), self.selection.clone(), meas)
            .with_objective(self.objective);
        let mut x = x;
        if problem.objective() == Objective::Positions {
            x = problem.reframe(&vec![0.0; problem.dim()]);
        }
        let dim = problem.dim();
        let mut h = vec![0.0; dim * dim];
        let mut g = vec![0.0; dim];
        problem.normal(&x, &mut h, &mut g);
        let hinv = spd_inverse(&DMatrix::from_row_slice(dim, dim, &h))?;
        let cov = match problem.jtb_gram(&x) {
            Some(gram) => &hinv * DMatrix::from_row_slice(dim, dim, &gram) * &hinv,
            None => hinv,
        };
        Some(cov.view((0, 0), (m, m)).into_owned())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calib::kinematics::ParamKind;
    use crate::calib::plan::design::spd_inverse;
    use crate::calib::robots::find_preset;

    fn poses(count: usize) -> Vec<f64> {
        (0..count * 6)
            .map(|k| ((k * 37 % 101) as f64 / 101.0 - 0.5) * 2.4)
            .collect()
    }

    fn linear(method: Method, objective: Objective, kinds: &[ParamKind]) -> Linear {
        let robot = find_preset("HP20D").unwrap();
        Linear {
            geometry: robot.geometry(),
            selection: kinds.iter().map(|k| k.index(6)).collect(),
            method,
            objective,
            encoder: Some(Vector3::new(300.0, 600.0, 100.0)),
        }
    }

    #[test]
    fn a_rotation_of_the_whole_robot_is_no_position_error_after_alignment() {
        // theta1 turns every point about the base axis: a rigid motion, so it weighs nothing;
        // a2 bends the arm and weighs a lot.
        let lin = linear(
            Method::ThreeD,
            Objective::Distances,
            &[ParamKind::Theta(0), ParamKind::A(1)],
        );
        let w = lin.validation_weight(&poses(50));
        assert!(w[(0, 0)].abs() < 1e-6 * w[(1, 1)], "{w}");
        assert!(w[(1, 1)] > 0.01);
    }

    #[test]
    fn the_design_rows_carry_the_information_stage_2_uses() {
        // For the positions objective and for 1D the design's information is exact: its
        // inverse's error block equals the covariance computed through objective::Problem.
        let kinds = [
            ParamKind::A(1),
            ParamKind::Theta(1),
            ParamKind::A(2),
            ParamKind::Theta(2),
            ParamKind::D(3),
            ParamKind::ToolZ,
        ];
        for (method, objective) in [
            (Method::ThreeD, Objective::Positions),
            (Method::OneD, Objective::Distances),
        ] {
            let lin = linear(method, objective, &kinds);
            let q = poses(40);
            let cands = lin.candidates(&q);
            let info = cands.mean_information() * cands.len() as f64;
            let inv = spd_inverse(&info).unwrap();
            let m = lin.errors();
            let want = inv.view((0, 0), (m, m)).into_owned();
            let got = lin.covariance(&q).unwrap();
            let scale = want.abs().max();
            assert!(
                (&got - &want).abs().max() < 1e-6 * scale,
                "{method:?}: {got} vs {want}"
            );
        }
    }
}
