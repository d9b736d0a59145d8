//! After a calibration: validation on held-out data, exports for the controller, and target
//! correction, all from a Stage 2 result document (its `calibrated_robot`) and the nominal
//! robot, so the CLI and the service give the same answers from a stored result.

use crate::calib::correct::{IkSettings, Target, correct_cartesian, correct_joints};
use crate::calib::export::{dh_table, home_pulses, to_urdf};
use crate::calib::kinematics::Geometry;
use crate::calib::metrics::{per_test, validate_1d, validate_3d, validate_orientation};
use crate::calib::params::Method;
use crate::calib::robots::{MAX_ANGLE_DEG, MAX_LENGTH_MM, Robot, check_magnitude};
use crate::calib::{Error, Stop};
use crate::dataset::Dataset;
use crate::docs::{CalibratedRobot, CorrectionDoc, PulsesDoc, Stage2Doc, ValidationDoc};
use nalgebra::Vector3;
use serde::Deserialize;
use std::sync::atomic::{AtomicBool, Ordering};

/// A post-processing step refused as asked (a client error).
fn invalid(m: impl Into<String>) -> Error {
    Error::Refused(m.into())
}

/// The calibrated geometry a Stage 2 result describes.
pub fn calibrated_geometry(result: &Stage2Doc, nominal: &Robot) -> Result<Geometry, Error> {
    let robot = result
        .calibrated_robot
        .as_ref()
        .ok_or_else(|| invalid("the result has no usable calibrated_robot"))?
        .0
        .to_robot()
        .map_err(|e| invalid(format!("the result has no usable calibrated_robot: {e}")))?;
    if robot.joints() != nominal.joints() {
        return Err(invalid(format!(
            "the result is for {} joints but robot {} has {}",
            robot.joints(),
            nominal.name,
            nominal.joints()
        )));
    }
    Ok(robot.geometry())
}

/// The nominal robot of a result: `nominal` with the starting offsets of the extra targets
/// its data had (the result's `targets`), so nominal and calibrated geometries match.
pub fn nominal_robot(result: &Stage2Doc, nominal: &Robot) -> Robot {
    let mut robot = nominal.clone();
    if !result.targets.is_empty() {
        let starts: Vec<[f64; 3]> = result
            .targets
            .iter()
            .skip(1)
            .map(|t| [t.start.x, t.start.y, t.start.z])
            .collect();
        if starts.len() >= robot.targets.len() {
            robot.targets = starts;
        }
    }
    robot
}

/// The target labels of a result's data, in order (`["1"]` for one target).
pub fn target_labels(result: &Stage2Doc) -> Vec<String> {
    if result.targets.is_empty() {
        return vec!["1".to_string()];
    }
    result.targets.iter().map(|t| t.target.clone()).collect()
}

/// The calibrated robot as a robot file, for the result document; `None` when the geometry
/// cannot be tabulated against the nominal one.
pub fn calibrated_robot(nominal: &Robot, calibrated: &Geometry) -> Option<CalibratedRobot> {
    let t = dh_table(&nominal.name, &nominal.geometry(), calibrated).ok()?;
    let mut spec = t.to_robot_spec(nominal.pulses_per_rev.clone());
    // The joint limits are the controller's, on joint readings, and the masses the robot's:
    // calibration keeps them.
    let own = nominal.to_spec();
    (spec.limits, spec.masses, spec.payload, spec.gravity) =
        (own.limits, own.masses, own.payload, own.gravity);
    Some(CalibratedRobot(spec))
}

/// Nominal and calibrated models side by side on a held-out dataset. ISO 9283 groups rows by
/// the `pose` column, else by repeated joint readings (`Dataset::pose_labels`); a `test`
/// column gives the statistics of each test (`per_test`, Table 4.3).
pub fn validate(
    result: &Stage2Doc,
    nominal: &Robot,
    data: &Dataset,
) -> Result<ValidationDoc, Error> {
    let cal = calibrated_geometry(result, nominal)?;
    if data.joints != nominal.joints() {
        return Err(invalid(format!(
            "the validation data has {} joint columns but the robot has {} joints",
            data.joints,
            nominal.joints()
        )));
    }
    let q: Vec<f64> = data.q_deg.iter().map(|v| v.to_radians()).collect();
    let nom = nominal_robot(result, nominal).geometry();
    let labels = target_labels(result);
    let target = if labels.len() == 1 && data.target_labels().len() == 1 {
        vec![0; data.points()]
    } else {
        data.target_ids(&labels)
            .map_err(|e| invalid(format!("validation data: {e}")))?
    };
    Ok(match data.kind {
        Method::ThreeD => {
            let pts: Vec<Vector3<f64>> = data
                .values
                .chunks(3)
                .map(|c| Vector3::new(c[0], c[1], c[2]))
                .collect();
            let mut poses = data.pose_labels();
            if labels.len() > 1 {
                // Repeatability is of one point: a pose on one target.
                for (p, &t) in poses.iter_mut().zip(&target) {
                    *p = format!("{p} @ {}", labels[t]);
                }
            }
            let mut v = validate_3d(&nom, &cal, &q, &pts, &target, Some(&poses))
                .map_err(|e| invalid(e.to_string()))?;
            if let Some(t) = &data.test {
                v.per_test = per_test(&v.nominal.errors, &v.calibrated.errors, t)
                    .map_err(|e| invalid(e.to_string()))?;
            }
            let from = if data.pose.is_some() {
                "the pose column"
            } else {
                "repeated joint readings (identical q1..qn)"
            };
            v.iso9283_poses_from = Some(from.into());
            if data.orientation.is_some() {
                let rot = data.measurements().rotation;
                let aligns = (&v.nominal.transform, &v.calibrated.transform);
                v.orientation = validate_orientation((&nom, &cal), &q, &rot, aligns, Some(&poses));
            }
            ValidationDoc::ThreeD(Box::new(v))
        }
        Method::OneD => {
            let seed = result.encoder.as_ref().map(|e| Vector3::new(e.x, e.y, e.z));
            let mut v = validate_1d(&nom, &cal, &q, &data.values, data.group.as_deref(), seed)
                .map_err(|e| invalid(e.to_string()))?;
            if let Some(t) = &data.test {
                v.per_test = per_test(&v.nominal.residuals, &v.calibrated.residuals, t)
                    .map_err(|e| invalid(e.to_string()))?;
            }
            ValidationDoc::OneD(Box::new(v))
        }
    })
}

/// What `export` can write.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExportFormat {
    Json,
    Csv,
    Urdf,
    Pulses,
}

impl ExportFormat {
    /// Every format, in the order of `WORDS`.
    const ALL: [ExportFormat; 4] = [
        ExportFormat::Json,
        ExportFormat::Csv,
        ExportFormat::Urdf,
        ExportFormat::Pulses,
    ];
    /// The names `parse` takes (in any case).
    pub const WORDS: &[&str] = &["json", "csv", "urdf", "pulses"];

    /// The format's name, as `parse` takes it.
    pub fn name(self) -> &'static str {
        match self {
            ExportFormat::Json => "json",
            ExportFormat::Csv => "csv",
            ExportFormat::Urdf => "urdf",
            ExportFormat::Pulses => "pulses",
        }
    }

    /// A format by name, in any letter case; nothing else (no spaces or control characters).
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL
            .into_iter()
            .find(|f| f.name().eq_ignore_ascii_case(s))
    }
}

/// `format` of `GET /api/jobs/{id}/export`: the words `parse` takes.
impl utoipa::PartialSchema for ExportFormat {
    fn schema() -> utoipa::openapi::RefOr<utoipa::openapi::schema::Schema> {
        utoipa::openapi::schema::ObjectBuilder::new()
            .schema_type(utoipa::openapi::schema::Type::String)
            .enum_values(Some(Self::WORDS.iter().copied()))
            .description(Some("`format` of `GET /api/jobs/{id}/export` (any case)."))
            .into()
    }
}

impl utoipa::ToSchema for ExportFormat {
    fn name() -> std::borrow::Cow<'static, str> {
        "ExportFormatName".into()
    }
}

/// An export: its media type and text (the `json` and `pulses` formats are a `DhTableDoc` and a
/// `PulsesDoc`).
pub fn export(
    result: &Stage2Doc,
    nominal: &Robot,
    format: ExportFormat,
) -> Result<(&'static str, String), Error> {
    let cal = calibrated_geometry(result, nominal)?;
    let nom = nominal_robot(result, nominal).geometry();
    let table = dh_table(&nominal.name, &nom, &cal).map_err(|e| invalid(e.to_string()))?;
    fn json_text<T: serde::Serialize>(v: &T) -> String {
        serde_json::to_string_pretty(v).unwrap_or_default()
    }
    Ok(match format {
        ExportFormat::Json => ("application/json", json_text(&table)),
        ExportFormat::Csv => ("text/csv", table.to_csv()),
        ExportFormat::Urdf => (
            "application/xml",
            to_urdf(&format!("{}_calibrated", nominal.name), &cal),
        ),
        ExportFormat::Pulses => {
            let ppr = nominal.pulses_per_rev.as_ref().ok_or_else(|| {
                invalid(format!(
                    "robot {} has no axis resolutions (pulses_per_rev); pulses can be exported for robots that give them, e.g. MH5-Hi",
                    nominal.name
                ))
            })?;
            let p = home_pulses(&nom, &cal, ppr).map_err(|e| invalid(e.to_string()))?;
            ("application/json", json_text(&PulsesDoc::from(&p)))
        }
    })
}

/// One target: a Cartesian position (mm) with optional RPY orientation (degrees) and an optional
/// joint seed picking the branch, or joint values `q` (degrees) for the nominal controller.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TargetSpec {
    pub x: Option<f64>,
    pub y: Option<f64>,
    pub z: Option<f64>,
    pub rx: Option<f64>,
    pub ry: Option<f64>,
    pub rz: Option<f64>,
    pub seed: Option<Vec<f64>>,
    pub q: Option<Vec<f64>>,
}

/// Largest number of targets one CLI call may correct.
pub const MAX_TARGETS: usize = 10_000;
/// The service's default cap on targets per request: about 1 s of work (see the README).
pub const DEFAULT_MAX_TARGETS: usize = 1_000;

/// Joint values to command to the nominal controller so the real robot reaches each target.
pub fn correct(
    result: &Stage2Doc,
    nominal: &Robot,
    targets: &[TargetSpec],
) -> Result<CorrectionDoc, Error> {
    correct_with(
        result,
        nominal,
        targets,
        MAX_TARGETS,
        &AtomicBool::new(false),
    )
}

/// `correct` with a cap on the number of targets, stopping with `Cancelled` once `cancel` is set
/// (it is read before each target).
pub fn correct_with(
    result: &Stage2Doc,
    nominal: &Robot,
    targets: &[TargetSpec],
    max_targets: usize,
    cancel: &AtomicBool,
) -> Result<CorrectionDoc, Error> {
    let cal = calibrated_geometry(result, nominal)?;
    let nom = nominal_robot(result, nominal).geometry();
    if targets.is_empty() || targets.len() > max_targets {
        return Err(invalid(format!(
            "targets: give 1 to {max_targets} targets, got {}",
            targets.len()
        )));
    }
    let settings = IkSettings::default();
    let n = nominal.joints();
    for (i, t) in targets.iter().enumerate() {
        check_target(t, n).map_err(|m| invalid(format!("target {}: {m}", i + 1)))?;
    }
    let mut out = Vec::with_capacity(targets.len());
    for (i, t) in targets.iter().enumerate() {
        if cancel.load(Ordering::Relaxed) {
            return Err(Error::Stopped(Stop::Cancelled));
        }
        let at = |m: String| invalid(format!("target {}: {m}", i + 1));
        let c = match (&t.q, t.x, t.y, t.z) {
            (Some(q), None, None, None) => {
                correct_joints(&nom, &cal, q, &settings).map_err(|e| at(e.to_string()))?
            }
            (None, Some(x), Some(y), Some(z)) => {
                let rpy = match (t.rx, t.ry, t.rz) {
                    (Some(a), Some(b), Some(c)) => Some([a, b, c]),
                    (None, None, None) => None,
                    _ => return Err(at("give all of rx, ry, rz or none".into())),
                };
                let seed = t.seed.clone().unwrap_or_else(|| vec![0.0; n]);
                let target = Target::from_xyz_rpy_deg([x, y, z], rpy);
                correct_cartesian(&nom, &cal, &target, &seed, &settings)
                    .map_err(|e| at(e.to_string()))?
            }
            _ => {
                return Err(at(
                    "give either q (joint values) or x, y, z (and optionally rx, ry, rz, seed)"
                        .into(),
                ));
            }
        };
        out.push(c);
    }
    Ok(CorrectionDoc {
        robot: nominal.name.clone(),
        corrections: out,
    })
}

/// Why one target of a correction is refused (before the target's number is put in front).
#[derive(Debug, thiserror::Error)]
enum TargetError {
    #[error(transparent)]
    Magnitude(#[from] crate::calib::robots::MagnitudeError),
    #[error("{field} has {given} values but the robot has {joints} joints")]
    Joints {
        field: &'static str,
        given: usize,
        joints: usize,
    },
}

/// Magnitudes and lengths of one target: positions within `MAX_LENGTH_MM`, angles within
/// `MAX_ANGLE_DEG`, `q` and `seed` one value per joint.
fn check_target(t: &TargetSpec, joints: usize) -> Result<(), TargetError> {
    for (f, v) in [("x", t.x), ("y", t.y), ("z", t.z)] {
        if let Some(v) = v {
            check_magnitude(f, v, MAX_LENGTH_MM, "mm")?;
        }
    }
    for (f, v) in [("rx", t.rx), ("ry", t.ry), ("rz", t.rz)] {
        if let Some(v) = v {
            check_magnitude(f, v, MAX_ANGLE_DEG, "degrees")?;
        }
    }
    for (f, list) in [("q", &t.q), ("seed", &t.seed)] {
        let Some(list) = list else { continue };
        if list.len() != joints {
            return Err(TargetError::Joints {
                field: f,
                given: list.len(),
                joints,
            });
        }
        for (k, v) in list.iter().enumerate() {
            check_magnitude(&format!("{f}[{}]", k + 1), *v, MAX_ANGLE_DEG, "degrees")?;
        }
    }
    Ok(())
}

/// Reads targets from CSV: `x,y,z[,rx,ry,rz][,q1..qn]` (the q columns are the seed) or `q1..qn`.
pub fn targets_from_csv(text: &str, joints: usize) -> Result<Vec<TargetSpec>, Error> {
    let mut rdr = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_reader(text.trim_start_matches('\u{feff}').as_bytes());
    let header: Vec<String> = rdr
        .headers()
        .map_err(|e| invalid(format!("targets: {e}")))?
        .iter()
        .map(|h| h.to_ascii_lowercase())
        .collect();
    let col = |name: &str| header.iter().position(|h| h == name);
    let qcols: Vec<usize> = (1..=joints).filter_map(|i| col(&format!("q{i}"))).collect();
    let mut out = Vec::new();
    for (row, rec) in rdr.records().enumerate() {
        let line = row + 2;
        let rec = rec.map_err(|e| invalid(format!("targets line {line}: {e}")))?;
        let num = |c: Option<usize>| -> Result<Option<f64>, Error> {
            let Some(c) = c else { return Ok(None) };
            let s = rec.get(c).unwrap_or("");
            s.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .map(Some)
                .ok_or_else(|| {
                    invalid(format!(
                        "targets line {line}, column {}: '{s}' is not a number",
                        c + 1
                    ))
                })
        };
        let q: Option<Vec<f64>> = if qcols.len() == joints {
            Some(
                qcols
                    .iter()
                    .map(|&c| num(Some(c)).map(|v| v.unwrap_or(0.0)))
                    .collect::<Result<_, _>>()?,
            )
        } else {
            None
        };
        let (x, y, z) = (num(col("x"))?, num(col("y"))?, num(col("z"))?);
        let cart = x.is_some();
        out.push(TargetSpec {
            x,
            y,
            z,
            rx: num(col("rx"))?,
            ry: num(col("ry"))?,
            rz: num(col("rz"))?,
            seed: if cart { q.clone() } else { None },
            q: if cart { None } else { q },
        });
    }
    Ok(out)
}
