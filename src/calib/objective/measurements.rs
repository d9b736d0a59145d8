//! Measured data in core units (joint angles in radians without DH offsets, mm): the rows, their
//! poses (repeated readings of one pose, equal joint rows, are one pose) and targets, and the
//! residual count of each method: `N(N-1)/2` pairs less the pairs of one point for 3DCAL
//! (eq. 3.9), `N` radial distances for 1DCAL (eq. 3.11).

use super::orientation::Noise;
use crate::calib::params::Method;
use nalgebra::{Matrix3, Vector3};

/// Measured data in core units: joint angles in radians (without DH offsets), mm.
#[derive(Debug, Clone, PartialEq)]
pub struct Measurements {
    pub joints: usize,
    /// Row-major `points x joints`.
    pub q: Vec<f64>,
    pub values: MeasuredValues,
    /// Each row's pose: rows with equal joint readings share one (repeated readings).
    pub pose: Vec<usize>,
    /// Each row's target (0-based: 0 is the tool point, `k` the extra target `k + 1`). Rows of
    /// one pose on different targets are different points.
    pub target: Vec<usize>,
    /// Each row's measured tool orientation (6D data), in the device frame, `None` for a row
    /// that measured the position only; all `None` for 3D and 1D data.
    pub rotation: Vec<Option<Matrix3<f64>>>,
    /// The stated noise, weighing orientation residuals against positions (6D data).
    pub noise: Noise,
}

/// Pose index of every row: rows whose joint readings are equal (to 1e-9 rad) share one, numbered
/// in order of first appearance.
pub fn pose_ids(joints: usize, q: &[f64]) -> Vec<usize> {
    let n = q.len() / joints.max(1);
    let key = |i: usize| -> Vec<i64> {
        q[i * joints..(i + 1) * joints]
            .iter()
            .map(|v| (v * 1e9).round() as i64)
            .collect()
    };
    let mut seen: std::collections::HashMap<Vec<i64>, usize> = std::collections::HashMap::new();
    (0..n)
        .map(|i| {
            let next = seen.len();
            *seen.entry(key(i)).or_insert(next)
        })
        .collect()
}

#[derive(Debug, Clone, PartialEq)]
pub enum MeasuredValues {
    Points(Vec<Vector3<f64>>),
    Radii(Vec<f64>),
}

impl Measurements {
    pub fn three_d(joints: usize, q: Vec<f64>, xyz: Vec<f64>) -> Self {
        let pts = xyz
            .chunks_exact(3)
            .map(|c| Vector3::new(c[0], c[1], c[2]))
            .collect();
        let pose = pose_ids(joints, &q);
        let target = vec![0; pose.len()];
        Measurements {
            joints,
            q,
            values: MeasuredValues::Points(pts),
            rotation: vec![None; pose.len()],
            noise: Noise::default(),
            pose,
            target,
        }
    }

    /// Sets each row's target (see `target`); `target.len()` must equal the rows.
    pub fn with_targets(mut self, target: Vec<usize>) -> Self {
        debug_assert_eq!(target.len(), self.points());
        self.target = target;
        self
    }

    /// Sets each row's measured orientation (see `rotation`); an empty `rotation` leaves every
    /// row without one, else its length must equal the rows.
    pub fn with_rotations(mut self, rotation: Vec<Option<Matrix3<f64>>>) -> Self {
        if !rotation.is_empty() {
            debug_assert_eq!(rotation.len(), self.points());
            self.rotation = rotation;
        }
        self
    }

    /// Sets the stated noise (see `noise`).
    pub fn with_noise(mut self, noise: Noise) -> Self {
        self.noise = noise;
        self
    }

    /// Whether any row measured an orientation (6D data).
    pub fn has_rotations(&self) -> bool {
        self.rotation.iter().any(Option::is_some)
    }

    /// Number of rows with a measured orientation.
    pub fn rotation_count(&self) -> usize {
        self.rotation.iter().filter(|r| r.is_some()).count()
    }

    /// Number of targets the rows use (1 + the largest target index).
    pub fn targets(&self) -> usize {
        self.target.iter().copied().max().map_or(1, |t| t + 1)
    }

    /// The point of every row: rows of one pose on one target share one (repeated readings),
    /// numbered in order of first appearance.
    pub fn point_ids(&self) -> Vec<usize> {
        let mut seen: std::collections::HashMap<(usize, usize), usize> =
            std::collections::HashMap::new();
        self.pose
            .iter()
            .zip(&self.target)
            .map(|(&p, &t)| {
                let next = seen.len();
                *seen.entry((p, t)).or_insert(next)
            })
            .collect()
    }

    pub fn one_d(joints: usize, q: Vec<f64>, r: Vec<f64>) -> Self {
        let pose = pose_ids(joints, &q);
        let target = vec![0; pose.len()];
        Measurements {
            joints,
            q,
            values: MeasuredValues::Radii(r),
            rotation: vec![None; pose.len()],
            noise: Noise::default(),
            pose,
            target,
        }
    }

    pub fn points(&self) -> usize {
        self.q.len() / self.joints
    }

    pub fn method(&self) -> Method {
        match self.values {
            MeasuredValues::Points(_) => Method::ThreeD,
            MeasuredValues::Radii(_) => Method::OneD,
        }
    }

    pub fn q_row(&self, i: usize) -> &[f64] {
        &self.q[i * self.joints..(i + 1) * self.joints]
    }

    /// Number of distinct poses (repeated readings counted once).
    pub fn distinct_poses(&self) -> usize {
        self.pose.iter().copied().max().map_or(0, |m| m + 1)
    }

    /// Pairs of rows that are readings of one point, one pose on one target (never residuals).
    pub fn same_pose_pairs(&self) -> usize {
        let ids = self.point_ids();
        let mut count = vec![0usize; ids.iter().copied().max().map_or(0, |m| m + 1)];
        for &p in &ids {
            count[p] += 1;
        }
        count.iter().map(|c| c * c.saturating_sub(1) / 2).sum()
    }

    /// Number of pair-distance residuals (3D) or radial residuals (1D).
    pub fn residual_count(&self) -> usize {
        let n = self.points();
        match self.values {
            MeasuredValues::Points(_) => n * n.saturating_sub(1) / 2 - self.same_pose_pairs(),
            MeasuredValues::Radii(_) => n,
        }
    }

    /// The rows `rows` (in that order) as a dataset of their own.
    pub fn subset(&self, rows: &[usize]) -> Measurements {
        let j = self.joints;
        let q: Vec<f64> = rows
            .iter()
            .flat_map(|&i| self.q[i * j..(i + 1) * j].iter().copied())
            .collect();
        let target = rows.iter().map(|&i| self.target[i]).collect();
        let rotation = rows.iter().map(|&i| self.rotation[i]).collect();
        match &self.values {
            MeasuredValues::Points(p) => {
                let xyz = rows
                    .iter()
                    .flat_map(|&i| [p[i].x, p[i].y, p[i].z])
                    .collect();
                Measurements::three_d(j, q, xyz)
            }
            MeasuredValues::Radii(r) => {
                Measurements::one_d(j, q, rows.iter().map(|&i| r[i]).collect())
            }
        }
        .with_targets(target)
        .with_rotations(rotation)
        .with_noise(self.noise)
    }
}
