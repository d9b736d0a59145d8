//! The dissertation's presets as data: HP20D (Table 2.1, tool of §4.1), MH5-Hi (Table 2.2, tool
//! of eq. 3.6, Table 2.3 resolutions), MH6 (Table 2.4, tool of eq. 3.7), with the published
//! joint ranges and the reference errors (Tables 4.1, 4.3, 4.6).

use super::{DhRowSpec, Robot, RobotSpec, ToolSpec};

fn preset(
    name: &str,
    rows: [[f64; 4]; 6],
    tool: [f64; 3],
    pulses: Option<[f64; 6]>,
    limits: [[f64; 2]; 6],
) -> Robot {
    RobotSpec {
        name: name.into(),
        joints: rows
            .iter()
            .map(|r| DhRowSpec {
                d: r[0],
                a: r[1],
                alpha: r[2],
                theta: r[3],
            })
            .collect(),
        tool: ToolSpec {
            x: tool[0],
            y: tool[1],
            z: tool[2],
            ..Default::default()
        },
        targets: Vec::new(),
        pulses_per_rev: pulses.map(|p| p.to_vec()),
        limits: Some(limits.to_vec()),
        masses: None,
        payload: None,
        gravity: None,
        nongeometric: Default::default(),
    }
    .to_robot()
    .expect("presets are valid")
}

/// Table 2.3, manufacturer MH5.
pub const MH5_PULSES: [f64; 6] = [
    391_791.304_3,
    436_906.666_6,
    364_088.888_8,
    327_680.0,
    327_680.0,
    204_800.0,
];
/// Table 2.3, rebuilt MH5-Hi.
pub const MH5_HI_PULSES: [f64; 6] = [
    1_253_732.173_9,
    873_813.333_3,
    728_177.777_7,
    1_048_576.0,
    491_520.0,
    409_600.0,
];

// Joint ranges (degrees) of the presets, S, L, U, R, B, T axes, from Yaskawa Motoman's
// published specifications; they apply to the joint readings (the DH offsets, e.g. joint 2's
// 90 degrees, come on top). Check them against your controller's soft limits: a cell's cabling
// or fixtures often allow less.
/// "MOTOMAN-HP20D" datasheet (Yaskawa Motoman, HP20D specifications, "Maximum motion range").
const HP20D_LIMITS: [[f64; 2]; 6] = [
    [-180.0, 180.0],
    [-110.0, 155.0],
    [-165.0, 255.0],
    [-200.0, 200.0],
    [-50.0, 230.0],
    [-360.0, 360.0],
];
/// "MOTOMAN-MH5F / MH5LF" datasheet (Yaskawa Motoman, MH5 specifications, "Maximum motion
/// range"); the rebuilt MH5-Hi keeps the MH5's mechanics and so its ranges.
const MH5_LIMITS: [[f64; 2]; 6] = [
    [-170.0, 170.0],
    [-65.0, 150.0],
    [-138.0, 255.0],
    [-190.0, 190.0],
    [-125.0, 125.0],
    [-360.0, 360.0],
];
/// "MOTOMAN-MH6" datasheet (Yaskawa Motoman, MH6 specifications, "Maximum motion range").
const MH6_LIMITS: [[f64; 2]; 6] = [
    [-170.0, 170.0],
    [-90.0, 155.0],
    [-175.0, 250.0],
    [-180.0, 180.0],
    [-45.0, 225.0],
    [-360.0, 360.0],
];

const MH5_ROWS: [[f64; 4]; 6] = [
    [0.0, 88.0, 90.0, 0.0],
    [0.0, 310.0, 0.0, 90.0],
    [0.0, 40.0, 90.0, 0.0],
    [305.0, 0.0, -90.0, 0.0],
    [0.0, 0.0, 90.0, 0.0],
    [80.0, 0.0, 0.0, 0.0],
];

/// The built-in robots, in the order `kincal robots` lists them.
pub fn presets() -> Vec<Robot> {
    vec![
        preset(
            "HP20D",
            [
                [0.0, 150.0, 90.0, 0.0],
                [0.0, 760.0, 0.0, 90.0],
                [0.0, 140.0, 90.0, 0.0],
                [795.0, 0.0, -90.0, 0.0],
                [0.0, 0.0, 90.0, -90.0],
                [105.0, 0.0, 0.0, 0.0],
            ],
            [2.549, 0.342, 70.079],
            None,
            HP20D_LIMITS,
        ),
        preset(
            "MH5-Hi",
            MH5_ROWS,
            [0.0, 100.0, -17.78],
            Some(MH5_HI_PULSES),
            MH5_LIMITS,
        ),
        preset(
            "MH6",
            [
                [0.0, 150.0, 90.0, 0.0],
                [0.0, 614.0, 0.0, 90.0],
                [0.0, 155.0, 90.0, 0.0],
                [640.0, 0.0, -90.0, 0.0],
                [0.0, 0.0, 90.0, -90.0],
                [95.0, 0.0, 0.0, 0.0],
            ],
            [0.951, -149.920, 138.040],
            None,
            MH6_LIMITS,
        ),
        preset(
            "MH5",
            MH5_ROWS,
            [0.0, 100.0, -17.78],
            Some(MH5_PULSES),
            MH5_LIMITS,
        ),
    ]
}

/// Finds a preset by name, ignoring letter case.
pub fn find_preset(name: &str) -> Option<Robot> {
    presets()
        .into_iter()
        .find(|r| r.name.eq_ignore_ascii_case(name.trim()))
}

/// The dissertation's Stage 2 estimates for a preset, as `(parameter, value)` in user units:
/// absolute mm for lengths and tool, the offset error in degrees for `theta`.
pub fn reference_estimates(name: &str) -> Option<&'static [(&'static str, f64)]> {
    const HP20D: &[(&str, f64)] = &[
        ("a1", 149.901),
        ("a2", 760.971),
        ("a3", 140.071),
        ("d4", 794.966),
        ("theta2", 0.135),
        ("theta3", 1.001),
        ("theta4", -0.156),
        ("theta5", 0.614),
        ("tool_x", 0.046),
        ("tool_y", 0.015),
        ("tool_z", 70.615),
    ];
    const MH5_HI: &[(&str, f64)] = &[
        ("a1", 87.864),
        ("a2", 310.391),
        ("a3", 40.003),
        ("d4", 305.034),
        ("d6", 79.824),
        ("theta2", -0.159),
        ("theta3", 0.169),
        ("theta4", 0.333),
        ("theta5", 0.049),
        ("theta6", -0.209),
    ];
    const MH6: &[(&str, f64)] = &[
        ("a1", 148.140),
        ("a2", 614.381),
        ("a3", 155.281),
        ("d4", 640.534),
        ("d6", 94.855),
        ("theta2", -0.128),
        ("theta3", 0.046),
        ("theta4", -0.117),
        ("theta5", -0.915),
        ("theta6", -0.837),
    ];
    match name.to_ascii_lowercase().as_str() {
        "hp20d" => Some(HP20D),
        "mh5-hi" | "mh5" => Some(MH5_HI),
        "mh6" => Some(MH6),
        _ => None,
    }
}
