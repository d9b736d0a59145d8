//! `kincal robots`: the presets.

use crate::calib::robots::{Robot, RobotSpec, presets};
use anyhow::Result;

pub fn robots_cmd(json_out: bool) -> Result<()> {
    let all = presets();
    if json_out {
        let specs: Vec<RobotSpec> = all.iter().map(Robot::to_spec).collect();
        println!("{}", serde_json::to_string_pretty(&specs)?);
        return Ok(());
    }
    for r in all {
        let s = r.to_spec();
        println!("{} ({} joints)", s.name, s.joints.len());
        println!("  link      d mm      a mm  alpha deg  theta offset deg");
        for (i, j) in s.joints.iter().enumerate() {
            println!(
                "  {:>4} {:>9.3} {:>9.3} {:>10.3} {:>17.3}",
                i + 1,
                j.d,
                j.a,
                j.alpha,
                j.theta
            );
        }
        println!(
            "  tool x {:.3} y {:.3} z {:.3} mm",
            s.tool.x, s.tool.y, s.tool.z
        );
    }
    Ok(())
}
