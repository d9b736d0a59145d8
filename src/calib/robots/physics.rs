//! The robot file's physics: the lumped masses and the gravity direction behind the compliance
//! model, and the pose-dependent joint errors a calibrated robot file carries (see
//! `kinematics::gravity` for the equations).

use super::{MAX_LENGTH_MM, RobotError, RobotSpec, check_magnitude};
use crate::calib::kinematics::{MassModel, ParamKind};
use nalgebra::Vector3;

/// Largest mass a link or payload may have, kg.
pub const MAX_MASS_KG: f64 = 100_000.0;

offset_spec! {
    /// A lumped mass: kg, with its centre of gravity in mm (in the link's DH frame for a link,
    /// in the tool frame for a payload).
    MassSpec {
        #[schema(minimum = 0.0, maximum = 100_000.0)]
        pub mass_kg: f64,
    }
}

impl MassSpec {
    /// Checks the mass and its centre; `what` names it in the message.
    pub fn check(&self, what: &str) -> Result<(f64, Vector3<f64>), RobotError> {
        check_magnitude(&format!("{what} mass_kg"), self.mass_kg, MAX_MASS_KG, "kg")?;
        if self.mass_kg < 0.0 {
            return Err(RobotError::Physics(format!(
                "{what} mass_kg must not be negative, got {}",
                self.mass_kg
            )));
        }
        for (f, v) in [("x", self.x), ("y", self.y), ("z", self.z)] {
            check_magnitude(&format!("{what} {f}"), v, MAX_LENGTH_MM, "mm")?;
        }
        Ok((self.mass_kg, Vector3::new(self.x, self.y, self.z)))
    }

    pub fn from_core((mass_kg, c): (f64, Vector3<f64>)) -> Self {
        MassSpec {
            mass_kg,
            x: c.x,
            y: c.y,
            z: c.z,
        }
    }
}

impl RobotSpec {
    /// The mass model of the file: link masses, payload (`payload` overrides the file's), and
    /// gravity's direction.
    pub(super) fn mass_model(&self, joints: usize) -> Result<MassModel, RobotError> {
        let links = match &self.masses {
            None => None,
            Some(m) if m.len() != joints => {
                return Err(RobotError::PerJointCount {
                    field: "masses",
                    given: m.len(),
                    joints,
                });
            }
            Some(m) => Some(
                m.iter()
                    .enumerate()
                    .map(|(i, s)| s.check(&format!("masses[{i}] (link {})", i + 1)))
                    .collect::<Result<Vec<_>, _>>()?,
            ),
        };
        let payload = self
            .payload
            .as_ref()
            .map(|p| p.check("payload"))
            .transpose()?;
        let gravity = match self.gravity {
            None => Vector3::new(0.0, 0.0, -1.0),
            Some(g) => {
                let v = Vector3::from(g);
                if !v.iter().all(|x| x.is_finite()) || v.norm() < 1e-9 || v.norm() > 1e9 {
                    return Err(RobotError::Physics(format!(
                        "gravity must be a direction [x, y, z] in the base frame, not zero, got {g:?}"
                    )));
                }
                v.normalize()
            }
        };
        Ok(MassModel {
            links,
            payload,
            gravity,
        })
    }

    /// The pose-dependent joint errors of the file in core units, checked by name and size.
    pub(super) fn joint_errors(&self, joints: usize) -> Result<Vec<(ParamKind, f64)>, RobotError> {
        let mut out = Vec::with_capacity(self.nongeometric.len());
        for (name, v) in &self.nongeometric {
            let kind = ParamKind::parse(name, joints)
                .filter(|k| k.is_nongeometric())
                .ok_or_else(|| {
                    RobotError::Physics(format!(
                        "nongeometric has '{name}': use c1..c{joints} (deg/kNm) and h{{i}}_s{{k}}, h{{i}}_c{{k}} (deg, k = 1..{})",
                        crate::calib::kinematics::MAX_HARMONICS
                    ))
                })?;
            let limit = match kind {
                ParamKind::Compliance(_) => 1e6,
                _ => 360.0,
            };
            check_magnitude(&format!("nongeometric {name}"), *v, limit, kind.unit())?;
            out.push((kind, kind.from_user(*v)));
        }
        Ok(out)
    }
}
