//! Error-parameter selection, the bounds Omega of §4.3, and the model builder of §3.1.
//!
//! `dh` is the continuous model of Table 3.1 (every parameter but the zero-valued twists);
//! `dh-` applies §3.1's guidelines (all twists frozen, zero-valued `a_i`/`d_i` frozen, one of
//! `a_i`/`d_i` per link, one `d` per pair of parallel axes, `theta1` frozen, last row or tool but
//! not both); `dh--` keeps the home position (`theta2..thetan`) and, if asked, the tool position.
//! For the presets these give Tables 3.2-3.5.

use super::kinematics::{ParamKind, TOOL_PARAMS};
use super::robots::Robot;

/// Which kind of measurement the data holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// 3D positions, fitted through pairwise distances (eq. 3.9).
    ThreeD,
    /// Radial distances to an encoder whose location is estimated (eq. 3.11).
    OneD,
}

impl Method {
    /// `3d` or `1d`, in any case, with surrounding blanks.
    pub fn parse(s: &str) -> Option<Self> {
        match s.trim().to_ascii_lowercase().as_str() {
            "3d" => Some(Method::ThreeD),
            "1d" => Some(Method::OneD),
            _ => None,
        }
    }

    pub fn as_str(self) -> &'static str {
        match self {
            Method::ThreeD => "3d",
            Method::OneD => "1d",
        }
    }
}

/// A value this small counts as zero when the guidelines look at nominal geometry.
const ZERO_MM: f64 = 1e-9;
const ZERO_RAD: f64 = 1e-9;

/// Why the data can never see a parameter, or `None` if it can in principle (position data:
/// `invisible_reason_for` with `oriented` data sees the tool's angles).
pub fn invisible_reason(kind: ParamKind) -> Option<&'static str> {
    invisible_reason_for(kind, false)
}

/// As `invisible_reason`, for data that measures the tool's orientation too (`oriented`, 6D):
/// then the tool's angles are visible.
pub fn invisible_reason_for(kind: ParamKind, oriented: bool) -> Option<&'static str> {
    match kind {
        ParamKind::ToolRx | ParamKind::ToolRy | ParamKind::ToolRz if oriented => None,
        ParamKind::ToolRx | ParamKind::ToolRy | ParamKind::ToolRz => Some(
            "the measured point is the tool frame's origin, so the tool orientation never moves it",
        ),
        ParamKind::Theta(0) => Some(
            "distances do not see a rotation of the whole robot about the base axis (theta1 only rotates every point together)",
        ),
        ParamKind::D(0) => Some(
            "distances do not see a translation of the whole robot along the base axis (d1 only shifts every point together)",
        ),
        _ => None,
    }
}

/// The parameters chosen for estimation, as geometry indices in a fixed order.
#[derive(Debug, Clone, PartialEq)]
pub struct Selection {
    pub kinds: Vec<ParamKind>,
    pub indices: Vec<usize>,
}

impl Selection {
    pub fn new(kinds: Vec<ParamKind>, joints: usize) -> Self {
        let indices = kinds.iter().map(|k| k.index(joints)).collect();
        Selection { kinds, indices }
    }

    pub fn len(&self) -> usize {
        self.kinds.len()
    }

    pub fn is_empty(&self) -> bool {
        self.kinds.is_empty()
    }

    pub fn names(&self) -> Vec<String> {
        self.kinds.iter().map(|k| k.name()).collect()
    }
}

/// A refusal of a parameter list.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamError {
    #[error("unknown parameter '{name}': use d1..d{n}, a1..a{n}, alpha1..alpha{n}, theta1..theta{n}, tool_x, tool_y, tool_z, tool_rx, tool_ry, tool_rz, tool2_x..tool2_z (and so on) for the extra targets of data with a target column, c1..c{n} for joint compliance and h{{i}}_s{{k}}, h{{i}}_c{{k}} (i = 1..{n}, k = 1..{k}) for transmission harmonics", n = .joints, k = crate::calib::kinematics::MAX_HARMONICS)]
    Unknown { name: String, joints: usize },
    #[error("parameter '{0}' is listed twice")]
    Duplicate(String),
    #[error("no parameters to estimate: give at least one")]
    Empty,
}

/// Parses user-facing names (order kept) into a selection.
pub fn parse_selection<S: AsRef<str>>(names: &[S], joints: usize) -> Result<Selection, ParamError> {
    let mut kinds = Vec::with_capacity(names.len());
    for raw in names {
        let name = raw.as_ref().trim();
        let kind = ParamKind::parse(name, joints).ok_or_else(|| ParamError::Unknown {
            name: name.to_string(),
            joints,
        })?;
        if kinds.contains(&kind) {
            return Err(ParamError::Duplicate(name.to_string()));
        }
        kinds.push(kind);
    }
    if kinds.is_empty() {
        return Err(ParamError::Empty);
    }
    Ok(Selection::new(kinds, joints))
}

/// The bounds scenario of §4.3.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scenario {
    /// After a repair: +-3 deg, +-2 mm.
    Repaired,
    /// Out of the box: +-1 deg, +-1 mm.
    OutOfBox,
}

impl Scenario {
    pub fn parse(s: &str) -> Option<Self> {
        match s.trim().to_ascii_lowercase().as_str() {
            "repaired" => Some(Scenario::Repaired),
            "out-of-box" | "out_of_box" | "outofbox" => Some(Scenario::OutOfBox),
            _ => None,
        }
    }

    pub fn as_str(self) -> &'static str {
        match self {
            Scenario::Repaired => "repaired",
            Scenario::OutOfBox => "out-of-box",
        }
    }
}

/// Half-width of Omega for a compliance, deg per kN m. A stiff industrial joint (1e6 N m/rad)
/// is 0.06 deg/kNm; a light arm, or the 1 kg lumped masses of a robot file without masses
/// (the compliance then absorbs the scale), needs far more.
pub const COMPLIANCE_BOUND: f64 = 10.0;
/// Half-width of Omega for a transmission harmonic, degrees: gear errors are arcminutes.
pub const HARMONIC_BOUND_DEG: f64 = 0.2;

/// Half-widths of Omega in user units (mm, degrees).
#[derive(Debug, Clone, PartialEq)]
pub struct BoundSettings {
    pub scenario: Scenario,
    /// Bound on the tool translation errors, mm.
    pub tool_mm: f64,
    /// Per-parameter half-widths (mm or degrees) that replace the scenario's.
    pub overrides: Vec<(ParamKind, f64)>,
}

impl Default for BoundSettings {
    fn default() -> Self {
        BoundSettings {
            scenario: Scenario::Repaired,
            tool_mm: 10.0,
            overrides: Vec::new(),
        }
    }
}

/// A refusal of the bounds of Omega.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BoundsError {
    #[error("tool bound must be a positive number of mm, got {0}")]
    Tool(f64),
    #[error("bound for {name} must be positive, got {value}")]
    Override { name: String, value: f64 },
}

impl BoundSettings {
    /// Validated construction: every width must be finite and positive.
    pub fn new(
        scenario: Scenario,
        tool_mm: f64,
        overrides: Vec<(ParamKind, f64)>,
    ) -> Result<Self, BoundsError> {
        if !(tool_mm.is_finite() && tool_mm > 0.0) {
            return Err(BoundsError::Tool(tool_mm));
        }
        if let Some((k, v)) = overrides.iter().find(|(_, v)| !(v.is_finite() && *v > 0.0)) {
            return Err(BoundsError::Override {
                name: k.name(),
                value: *v,
            });
        }
        Ok(BoundSettings {
            scenario,
            tool_mm,
            overrides,
        })
    }

    /// Half-width of Omega for one parameter, in core units (mm or radians).
    pub fn half_width(&self, kind: ParamKind) -> f64 {
        if let Some((_, v)) = self.overrides.iter().find(|(k, _)| *k == kind) {
            return kind.from_user(*v);
        }
        let (deg, mm) = match self.scenario {
            Scenario::Repaired => (3.0, 2.0),
            Scenario::OutOfBox => (1.0, 1.0),
        };
        match kind {
            ParamKind::ToolX | ParamKind::ToolY | ParamKind::ToolZ | ParamKind::Target(..) => {
                self.tool_mm
            }
            ParamKind::Compliance(_) => kind.from_user(COMPLIANCE_BOUND),
            ParamKind::Harmonic { .. } => HARMONIC_BOUND_DEG.to_radians(),
            k if k.is_angle() => f64::to_radians(deg),
            _ => mm,
        }
    }
}

/// The three model families of chapter 3.1.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModelKind {
    Dh,
    DhMinus,
    DhMinusMinus,
}

impl ModelKind {
    pub fn parse(s: &str) -> Option<Self> {
        match s.trim().to_ascii_lowercase().as_str() {
            "dh" => Some(ModelKind::Dh),
            "dh-" | "dh(-)" => Some(ModelKind::DhMinus),
            "dh--" | "dh(-)(-)" => Some(ModelKind::DhMinusMinus),
            _ => None,
        }
    }

    pub fn as_str(self) -> &'static str {
        match self {
            ModelKind::Dh => "dh",
            ModelKind::DhMinus => "dh-",
            ModelKind::DhMinusMinus => "dh--",
        }
    }
}

/// A built model: what is estimated and, for each frozen parameter, why.
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    pub kind: ModelKind,
    pub calibrate_tool: bool,
    pub selection: Selection,
    pub frozen: Vec<(ParamKind, String)>,
}

/// The model `kind` with the tool, less the parameters no distance can see
/// (`invisible_reason`): where a rank analysis of the data starts.
pub fn visible_model(robot: &Robot, kind: ModelKind) -> Selection {
    visible_model_for(robot, kind, false)
}

/// As `visible_model`, for data that measures the tool's orientation too (`oriented`).
pub fn visible_model_for(robot: &Robot, kind: ModelKind, oriented: bool) -> Selection {
    let kinds = build_model_for(robot, kind, true, oriented)
        .selection
        .kinds
        .into_iter()
        .filter(|k| invisible_reason_for(*k, oriented).is_none())
        .collect();
    Selection::new(kinds, robot.joints())
}

/// Applies chapter 3.1's guidelines to any DH robot, for position data.
pub fn build_model(robot: &Robot, kind: ModelKind, calibrate_tool: bool) -> Model {
    build_model_for(robot, kind, calibrate_tool, false)
}

/// As `build_model`, for data that measures the tool's orientation too (`oriented`, 6D): a
/// calibrated tool then keeps its angles.
pub fn build_model_for(
    robot: &Robot,
    kind: ModelKind,
    calibrate_tool: bool,
    oriented: bool,
) -> Model {
    let n = robot.joints();
    let mut frozen: Vec<(ParamKind, String)> = Vec::new();
    let mut keep: Vec<ParamKind> = Vec::new();
    let decisions = joint_reasons(robot, kind, calibrate_tool)
        .into_iter()
        .chain(tool_reasons(robot, kind, calibrate_tool, oriented));
    for (k, reason) in decisions {
        match reason {
            Some(r) => frozen.push((k, r)),
            None => keep.push(k),
        }
    }
    debug_assert_eq!(
        keep.len() + frozen.len(),
        4 * n + TOOL_PARAMS + 3 * robot.targets.len()
    );
    Model {
        kind,
        calibrate_tool,
        selection: Selection::new(keep, n),
        frozen,
    }
}

/// Each DH parameter of every joint with the reason `kind` freezes it (`None`: estimated).
fn joint_reasons(
    robot: &Robot,
    kind: ModelKind,
    calibrate_tool: bool,
) -> Vec<(ParamKind, Option<String>)> {
    let n = robot.joints();
    let geo = robot.geometry();
    let zero_len = |v: f64| v.abs() < ZERO_MM;
    let tool = geo.tool();
    let tool_on_axis = zero_len(tool.x) && zero_len(tool.y);
    let mut out = Vec::with_capacity(4 * n);
    for i in 0..n {
        let row = geo.row(i);
        let last = i + 1 == n;
        let parallel_prev = i > 0 && geo.row(i - 1).alpha.abs() < ZERO_RAD;
        for k in [
            ParamKind::D(i),
            ParamKind::A(i),
            ParamKind::Alpha(i),
            ParamKind::Theta(i),
        ] {
            let reason = match kind {
                ModelKind::Dh => match k {
                    ParamKind::Alpha(_) if row.alpha.abs() < ZERO_RAD => Some(format!(
                        "zero-valued twist: joints {} and {} are parallel and perturbing alpha{} makes the model discontinuous (§3.1)",
                        i + 1,
                        i + 2,
                        i + 1
                    )),
                    _ => None,
                },
                ModelKind::DhMinus => dh_minus_reason(
                    k,
                    i,
                    row.d,
                    row.a,
                    last,
                    parallel_prev,
                    calibrate_tool,
                    tool_on_axis,
                ),
                ModelKind::DhMinusMinus => match k {
                    ParamKind::Theta(0) => Some(theta1_reason()),
                    ParamKind::Theta(_) if last && calibrate_tool => Some(last_row_reason(k)),
                    ParamKind::Theta(_) if last && tool_on_axis => Some(tool_on_axis_reason(n)),
                    ParamKind::Theta(_) => None,
                    _ => Some("DH(-)(-) calibrates the home position (joint offsets) only (§3.1, Table 3.5)".into()),
                },
            };
            out.push((k, reason));
        }
    }
    out
}

/// The tool's six parameters and the extra targets' offsets with the reason each is frozen:
/// all of them without `calibrate_tool`, else the tool's angles that no distance sees (but in
/// the full DH model).
fn tool_reasons(
    robot: &Robot,
    kind: ModelKind,
    calibrate_tool: bool,
    oriented: bool,
) -> Vec<(ParamKind, Option<String>)> {
    let known = || {
        (!calibrate_tool)
            .then(|| "tool not calibrated: its definition is taken as known".to_string())
    };
    let tool_kinds = [
        ParamKind::ToolX,
        ParamKind::ToolY,
        ParamKind::ToolZ,
        ParamKind::ToolRx,
        ParamKind::ToolRy,
        ParamKind::ToolRz,
    ];
    let mut out: Vec<(ParamKind, Option<String>)> = tool_kinds
        .into_iter()
        .map(|k| {
            let angle = matches!(k, ParamKind::ToolRx | ParamKind::ToolRy | ParamKind::ToolRz);
            let reason = if !calibrate_tool {
                known()
            } else if angle && kind != ModelKind::Dh {
                invisible_reason_for(k, oriented).map(str::to_string)
            } else {
                None
            };
            (k, reason)
        })
        .collect();
    for t in 1..=robot.targets.len() {
        for axis in 0..3 {
            out.push((ParamKind::Target(t, axis), known()));
        }
    }
    out
}

fn theta1_reason() -> String {
    invisible_reason(ParamKind::Theta(0))
        .unwrap_or_default()
        .to_string()
        + " (§3.1)"
}

fn last_row_reason(k: ParamKind) -> String {
    format!(
        "the tool is calibrated, and {} of the last row is redundant with the tool position (§3.1, Table 3.6)",
        k.name()
    )
}

fn tool_on_axis_reason(n: usize) -> String {
    format!("the tool point lies on the axis of joint {n}, so theta{n} moves nothing")
}

#[allow(clippy::too_many_arguments)]
fn dh_minus_reason(
    k: ParamKind,
    i: usize,
    d: f64,
    a: f64,
    last: bool,
    parallel_prev: bool,
    calibrate_tool: bool,
    tool_on_axis: bool,
) -> Option<String> {
    let zero = |v: f64| v.abs() < ZERO_MM;
    match k {
        ParamKind::Alpha(_) => Some(
            "DH(-) freezes every twist: controllers do not let alpha be changed, and zero twists are discontinuous (§3.1)"
                .into(),
        ),
        ParamKind::Theta(0) => Some(theta1_reason()),
        ParamKind::D(0) if !zero(d) => invisible_reason(k).map(|r| format!("{r} (§3.1)")),
        ParamKind::D(_) | ParamKind::A(_) if zero(if matches!(k, ParamKind::D(_)) { d } else { a }) => {
            Some(format!(
                "{} is zero-valued; DH(-) does not perturb zero lengths (§3.1)",
                k.name()
            ))
        }
        ParamKind::D(_) if last && calibrate_tool => Some(last_row_reason(k)),
        ParamKind::Theta(_) if last && calibrate_tool => Some(last_row_reason(k)),
        ParamKind::Theta(_) if last && tool_on_axis => Some(tool_on_axis_reason(i + 1)),
        ParamKind::D(_) if parallel_prev => Some(format!(
            "joints {} and {} are parallel, so d{} and d{} are redundant; d{} is kept (§3.1)",
            i,
            i + 1,
            i,
            i + 1,
            i
        )),
        ParamKind::D(_) if !zero(a) => Some(format!(
            "a{} and d{} of the same link are redundant (Figure 3.2); a{} is kept",
            i + 1,
            i + 1,
            i + 1
        )),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calib::robots::find_preset;

    fn names(robot: &str, kind: ModelKind, tool: bool) -> Vec<String> {
        build_model(&find_preset(robot).unwrap(), kind, tool)
            .selection
            .names()
    }

    #[test]
    fn dh_minus_of_the_presets_is_tables_3_2_to_3_4() {
        assert_eq!(
            names("HP20D", ModelKind::DhMinus, true),
            [
                "a1", "a2", "theta2", "a3", "theta3", "d4", "theta4", "theta5", "tool_x", "tool_y",
                "tool_z"
            ]
        );
        let t33 = [
            "a1", "a2", "theta2", "a3", "theta3", "d4", "theta4", "theta5", "d6", "theta6",
        ];
        assert_eq!(names("MH5-Hi", ModelKind::DhMinus, false), t33);
        assert_eq!(names("MH6", ModelKind::DhMinus, false), t33);
    }

    #[test]
    fn dh_minus_minus_of_the_presets_is_table_3_5() {
        assert_eq!(
            names("HP20D", ModelKind::DhMinusMinus, true),
            [
                "theta2", "theta3", "theta4", "theta5", "tool_x", "tool_y", "tool_z"
            ]
        );
        let home = ["theta2", "theta3", "theta4", "theta5", "theta6"];
        assert_eq!(names("MH5-Hi", ModelKind::DhMinusMinus, false), home);
        assert_eq!(names("MH6", ModelKind::DhMinusMinus, false), home);
    }

    #[test]
    fn dh_of_hp20d_is_table_3_1() {
        assert_eq!(names("HP20D", ModelKind::Dh, true).len(), 28);
        let m = build_model(&find_preset("HP20D").unwrap(), ModelKind::Dh, false);
        assert_eq!(m.selection.len(), 22);
        assert!(m.frozen.iter().all(|(_, r)| !r.is_empty()));
    }

    #[test]
    fn every_frozen_parameter_has_a_reason() {
        for r in ["HP20D", "MH5-Hi", "MH6"] {
            for k in [ModelKind::Dh, ModelKind::DhMinus, ModelKind::DhMinusMinus] {
                for tool in [false, true] {
                    let m = build_model(&find_preset(r).unwrap(), k, tool);
                    assert_eq!(m.selection.len() + m.frozen.len(), 30);
                    assert!(m.frozen.iter().all(|(_, why)| why.len() > 10));
                }
            }
        }
    }

    #[test]
    fn selection_refuses_unknown_and_duplicate_names() {
        assert!(matches!(
            parse_selection(&["a1", "b2"], 6),
            Err(ParamError::Unknown { .. })
        ));
        assert_eq!(
            parse_selection(&["a1", "a1"], 6),
            Err(ParamError::Duplicate("a1".into()))
        );
        assert_eq!(parse_selection::<&str>(&[], 6), Err(ParamError::Empty));
    }

    #[test]
    fn bounds_follow_the_scenarios() {
        let b = BoundSettings::default();
        assert!((b.half_width(ParamKind::Theta(2)) - 3f64.to_radians()).abs() < 1e-15);
        assert_eq!(b.half_width(ParamKind::A(0)), 2.0);
        assert_eq!(b.half_width(ParamKind::ToolZ), 10.0);
        let o = BoundSettings::new(Scenario::OutOfBox, 5.0, vec![(ParamKind::A(1), 0.5)]).unwrap();
        assert_eq!(o.half_width(ParamKind::D(3)), 1.0);
        assert_eq!(o.half_width(ParamKind::A(1)), 0.5);
        assert!(BoundSettings::new(Scenario::OutOfBox, -1.0, vec![]).is_err());
    }
}
