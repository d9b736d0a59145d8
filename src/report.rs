//! Rendering results: the `--json` documents (also the service's job results) and the tables
//! printed without `--json`, in the manner of Tables 3.6 and 4.1. Units: mm and degrees.

use crate::calib::auto::AutoChoice;
use crate::calib::identify::Identifiability;
use crate::calib::kinematics::ParamKind;
use crate::calib::objective::FRAME_NAMES;
use crate::calib::stage1::AssessResult;
use crate::calib::stage2::Stage2Result;
use crate::run::Prepared;
use serde_json::{Value, json};
use std::fmt::Write;

fn unit(k: ParamKind) -> &'static str {
    if k.is_angle() { "deg" } else { "mm" }
}

fn user(k: ParamKind, v: f64) -> f64 {
    if k.is_angle() { v.to_degrees() } else { v }
}

/// Finite numbers as JSON numbers, anything else as null.
fn num(v: f64) -> Value {
    if v.is_finite() { json!(v) } else { Value::Null }
}

/// The Stage 2 document (`kincal calibrate --json`).
pub fn stage2_json(job: &Prepared, r: &Stage2Result) -> Value {
    let params: Vec<Value> = r
        .estimates
        .iter()
        .map(|e| {
            let k = e.kind;
            json!({
                "name": k.name(),
                "unit": unit(k),
                "nominal": user(k, e.nominal),
                "estimate": user(k, e.nominal + e.delta),
                "delta": user(k, e.delta),
                "std_error": num(user(k, e.std_error)),
                "at_bound": e.at_bound,
            })
        })
        .collect();
    let count = r.residual_count.max(1) as f64;
    let mut out = json!({
        "stage": "identify",
        "method": r.method.as_str(),
        "robot": job.robot.name,
        "model": job.model.map(|m| m.as_str()),
        "calibrate_tool": job.calibrate_tool,
        "solver": job.solver.as_str(),
        "bounds": job.bounds.scenario.as_str(),
        "objective": r.objective.as_str(),
        "points": job.dataset.points(),
        "residuals": r.residual_count,
        "parameters": params,
        "rms_before_mm": r.rms_before,
        "rms_after_mm": r.rms_after,
        "max_before_mm": r.max_before,
        "max_after_mm": r.max_after,
        "sigma_mm": num(r.sigma),
        "iterations": r.report.iterations,
        "evaluations": r.report.evaluations,
        "termination": r.report.termination.as_str(),
        "converged": r.report.termination.converged(),
        "cost_history": r.report.cost_history.iter().map(|c| 2.0 * c / count).collect::<Vec<_>>(),
        "correlation": r.correlation.iter().map(|row| row.iter().map(|v| num(*v)).collect::<Vec<_>>()).collect::<Vec<_>>(),
        "calibrated_robot": crate::post::calibrated_robot_spec(&job.robot, &r.calibrated),
        "point_residuals_before_mm": r.point_residuals_before,
        "point_residuals_after_mm": r.point_residuals_after,
        "elapsed_ms": r.elapsed_ms,
    });
    out["targets"] = targets_json(job, Some(&r.calibrated));
    if let Some((v, se)) = &r.frame {
        let shown = |k: usize, x: f64| if k < 3 { x } else { x.to_degrees() };
        out["frame"] = json!({
            "note": "the measuring device's frame in the robot base frame: base point = R m + t, R = Rz(rz) Ry(ry) Rx(rx); mm and degrees",
            "values": FRAME_NAMES.iter().enumerate().map(|(k, n)| json!({
                "name": n,
                "unit": if k < 3 { "mm" } else { "deg" },
                "value": shown(k, v[k]),
                "std_error": num(shown(k, se[k])),
            })).collect::<Vec<_>>(),
        });
    }
    if let Some((e, s, at_bound)) = &r.encoder {
        out["encoder"] = json!({
            "x": e.x, "y": e.y, "z": e.z,
            "std_error": [num(s.x), num(s.y), num(s.z)],
            "at_bound": at_bound,
        });
    }
    out
}

/// The data's targets: label, parameter names, the starting offset and where it came from, and
/// the calibrated offset (Stage 2).
pub fn targets_json(
    job: &Prepared,
    calibrated: Option<&crate::calib::kinematics::Geometry>,
) -> Value {
    let xyz = |v: [f64; 3]| json!({"x": v[0], "y": v[1], "z": v[2]});
    Value::Array(
        job.targets
            .iter()
            .enumerate()
            .map(|(k, t)| {
                let names: Vec<String> = if k == 0 {
                    vec!["tool_x".into(), "tool_y".into(), "tool_z".into()]
                } else {
                    (0..3).map(|a| ParamKind::Target(k, a).name()).collect()
                };
                let mut v = json!({
                    "target": t.label,
                    "parameters": names,
                    "start": xyz(t.offset),
                    "start_from": match t.from {
                        "data" => "placed from the data through the nominal model (the robot file gives no offset for it)",
                        _ if k == 0 => "the robot file's tool",
                        _ => "the robot file's targets",
                    },
                });
                if let Some(g) = calibrated.filter(|g| k < g.targets()) {
                    let o = g.target_offset(k);
                    v["calibrated"] = xyz([o.x, o.y, o.z]);
                }
                v
            })
            .collect(),
    )
}

fn var_name(job: &Prepared, k: usize) -> String {
    match job.selection.kinds.get(k) {
        Some(kind) => kind.name(),
        None if job.dataset.kind == crate::calib::params::Method::OneD => {
            ["encoder_x", "encoder_y", "encoder_z"][k - job.selection.len()].to_string()
        }
        None => FRAME_NAMES[k - job.selection.len()].to_string(),
    }
}

/// What `model: auto` tried and why it chose what it chose.
pub fn auto_json(c: &AutoChoice) -> Value {
    let chosen = &c.candidates[c.chosen];
    json!({
        "chosen": chosen.name,
        "parameters": chosen.selection.names(),
        "reason": c.reason,
        "folds": c.folds,
        "poses": c.poses,
        "cv_rms_mm": num(c.cv_rms),
        "rule": format!(
            "{}-fold cross-validation over poses (repeated readings kept together); the smallest candidate within {:.0}% of the best held-out RMS wins, and none that predicts worse than the nominal robot; a bound that holds a parameter is doubled (at most {} times) while cross-validation improves by more than {:.0}%",
            c.folds,
            crate::calib::auto::PARSIMONY * 100.0,
            crate::calib::auto::WIDEN_STEPS,
            crate::calib::auto::PARSIMONY * 100.0
        ),
        "candidates": c.candidates.iter().map(|k| json!({
            "name": k.name,
            "parameters": k.selection.names(),
            "unknowns": k.unknowns,
            "cv_rms_mm": k.cv_rms.map(num),
            "fold_rms_mm": k.fold_rms,
            "note": k.note,
        })).collect::<Vec<_>>(),
        "widened_bounds": c.widened.iter().map(|w| json!({
            "name": w.kind.name(),
            "unit": unit(w.kind),
            "from": w.from,
            "to": w.to,
        })).collect::<Vec<_>>(),
        "below_points_rule": c.below_rule.map(|(unknowns, needed)| json!({
            "unknowns": unknowns,
            "poses": c.poses,
            "poses_the_rule_needs": needed,
            "short_by": needed.saturating_sub(c.poses),
            "note": "fewer poses than twice the unknowns (§4.3): accepted because the set has full rank in every fold and cross-validation supports it",
        })),
    })
}

fn identifiability_json(job: &Prepared, id: &Identifiability) -> Value {
    let names = |v: &[usize]| v.iter().map(|&k| var_name(job, k)).collect::<Vec<_>>();
    json!({
        "rank": id.rank,
        "condition_number": num(id.condition_number),
        "singular_values": id.singular_values,
        "unidentifiable": names(&id.unidentifiable),
        "dependent_groups": id.dependent_groups.iter().map(|g| names(g)).collect::<Vec<_>>(),
        "recommended": names(&id.recommended),
    })
}

/// Where the variance test and the Jacobian agree: both should name the same suspects.
fn agreement(job: &Prepared, r: &AssessResult) -> Value {
    let id = &r.at_nominal;
    let mut suspects: Vec<usize> = id.unidentifiable.clone();
    for g in &id.dependent_groups {
        suspects.extend(g.iter().copied());
    }
    let flagged: Vec<usize> = (0..r.params.len())
        .filter(|&k| r.params[k].flagged)
        .collect();
    let only_variance: Vec<String> = flagged
        .iter()
        .filter(|k| !suspects.contains(k))
        .map(|&k| var_name(job, k))
        .collect();
    let only_jacobian: Vec<String> = suspects
        .iter()
        .filter(|&&k| k < r.params.len() && !flagged.contains(&k))
        .map(|&k| var_name(job, k))
        .collect();
    let groups_flagged = id
        .dependent_groups
        .iter()
        .all(|g| g.iter().any(|k| flagged.contains(k)));
    json!({
        "agrees": only_variance.is_empty() && groups_flagged,
        "flagged_not_in_jacobian": only_variance,
        "in_dependency_not_flagged": only_jacobian,
        "note": "a parameter can sit in a dependency yet vary little when its lever arm is short (e.g. tool_x with theta6)",
    })
}

/// The Stage 1 document (`kincal calibrate --stage assess --json`).
pub fn stage1_json(job: &Prepared, r: &AssessResult) -> Value {
    let params: Vec<Value> = r
        .params
        .iter()
        .map(|p| {
            json!({
                "name": p.kind.name(), "unit": unit(p.kind), "nominal": p.nominal,
                "mean": p.mean, "variance": p.variance, "min": p.min, "max": p.max,
                "flagged": p.flagged,
            })
        })
        .collect();
    let n = r.solutions.len().max(1) as f64;
    json!({
        "stage": "assess",
        "method": r.method.as_str(),
        "objective": r.objective.as_str(),
        "robot": job.robot.name,
        "starts": r.solutions.len(),
        "starts_from": job.assess.starts_from.as_str(),
        "seed": job.assess.seed,
        "threshold": job.assess.threshold,
        "parameters": params,
        "flagged": r.params.iter().filter(|p| p.flagged).map(|p| p.kind.name()).collect::<Vec<_>>(),
        "solutions": r.solutions.iter().map(|s| json!({
            "cost": s.objective, "start_cost": s.start_objective,
            "iterations": s.iterations, "evaluations": s.evaluations,
        })).collect::<Vec<_>>(),
        "mean_tr_iterations": r.solutions.iter().map(|s| s.iterations as f64).sum::<f64>() / n,
        "identifiability": identifiability_json(job, &r.at_nominal),
        "identifiability_at_solution": identifiability_json(job, &r.at_solution),
        "agreement": agreement(job, r),
        "elapsed_ms": r.elapsed_ms,
    })
}

fn f(v: &Value) -> String {
    v.as_f64()
        .map(|x| format!("{x:.3}"))
        .unwrap_or_else(|| "-".into())
}

/// A readable table of a result document (either stage).
pub fn table(doc: &Value) -> String {
    let mut s = String::new();
    let stage = doc["stage"].as_str().unwrap_or("identify");
    let _ = writeln!(
        s,
        "{} {} of {} ({} method)",
        if stage == "assess" {
            "Stage 1 assessment"
        } else {
            "Stage 2 calibration"
        },
        doc["solver"].as_str().unwrap_or("SA-TR"),
        doc["robot"].as_str().unwrap_or("?"),
        doc["method"].as_str().unwrap_or("?"),
    );
    let empty = vec![];
    let params = doc["parameters"].as_array().unwrap_or(&empty);
    if stage == "assess" {
        let _ = writeln!(
            s,
            "{:<10} {:>12} {:>12} {:>10}  flag",
            "parameter", "nominal", "mean", "variance"
        );
        for p in params {
            let _ = writeln!(
                s,
                "{:<10} {:>12} {:>12} {:>10}  {}",
                format!(
                    "{} {}",
                    p["name"].as_str().unwrap_or(""),
                    p["unit"].as_str().unwrap_or("")
                ),
                f(&p["nominal"]),
                f(&p["mean"]),
                f(&p["variance"]),
                if p["flagged"].as_bool() == Some(true) {
                    "FLAGGED"
                } else {
                    ""
                }
            );
        }
        let _ = writeln!(
            s,
            "dependent groups: {}",
            doc["identifiability"]["dependent_groups"]
        );
        let _ = writeln!(
            s,
            "unidentifiable:   {}",
            doc["identifiability"]["unidentifiable"]
        );
        let _ = writeln!(
            s,
            "recommended:      {}",
            doc["identifiability"]["recommended"]
        );
    } else {
        let _ = writeln!(
            s,
            "{:<14} {:>11} {:>11} {:>9} {:>9}",
            "parameter", "nominal", "estimate", "delta", "std err"
        );
        for p in params {
            let _ = writeln!(
                s,
                "{:<14} {:>11} {:>11} {:>9} {:>9}{}",
                format!(
                    "{} in {}",
                    p["name"].as_str().unwrap_or(""),
                    p["unit"].as_str().unwrap_or("")
                ),
                f(&p["nominal"]),
                f(&p["estimate"]),
                f(&p["delta"]),
                p["std_error"]
                    .as_f64()
                    .map(|x| format!("{x:.4}"))
                    .unwrap_or_else(|| "-".into()),
                if p["at_bound"].as_bool() == Some(true) {
                    "  at bound"
                } else {
                    ""
                }
            );
        }
        if let Some(fr) = doc.get("frame") {
            let vals: Vec<String> = fr["values"]
                .as_array()
                .unwrap_or(&empty)
                .iter()
                .map(|v| format!("{} {}", v["name"].as_str().unwrap_or(""), f(&v["value"])))
                .collect();
            let _ = writeln!(s, "device frame: {} (mm, deg)", vals.join(", "));
        }
        if let Some(a) = doc.get("auto") {
            let _ = writeln!(s, "model auto: {}", a["reason"].as_str().unwrap_or(""));
            let _ = writeln!(
                s,
                "  {:<14} {:>8} {:>12}",
                "candidate", "unknowns", "cv RMS mm"
            );
            for c in a["candidates"].as_array().unwrap_or(&empty) {
                let _ = writeln!(
                    s,
                    "  {:<14} {:>8} {:>12}{}",
                    c["name"].as_str().unwrap_or(""),
                    c["unknowns"]
                        .as_u64()
                        .map(|v| v.to_string())
                        .unwrap_or_default(),
                    c["cv_rms_mm"]
                        .as_f64()
                        .map(|x| format!("{x:.4}"))
                        .unwrap_or_else(|| "-".into()),
                    c["note"]
                        .as_str()
                        .map(|n| format!("  ({n})"))
                        .unwrap_or_default()
                );
            }
            for w in a["widened_bounds"].as_array().unwrap_or(&empty) {
                let _ = writeln!(
                    s,
                    "  widened the bound of {}: +-{} -> +-{} {}",
                    w["name"].as_str().unwrap_or(""),
                    f(&w["from"]),
                    f(&w["to"]),
                    w["unit"].as_str().unwrap_or("")
                );
            }
            if let Some(b) = a.get("below_points_rule").filter(|b| !b.is_null()) {
                let _ = writeln!(
                    s,
                    "  {} poses for {} unknowns: {} short of the twice-the-unknowns rule, accepted by cross-validation",
                    b["poses"], b["unknowns"], b["short_by"]
                );
            }
        }
        if doc.get("encoder").is_some() {
            let e = &doc["encoder"];
            let _ = writeln!(
                s,
                "encoder at ({}, {}, {}) mm",
                f(&e["x"]),
                f(&e["y"]),
                f(&e["z"])
            );
        }
        outlier_lines(doc, &mut s);
        let _ = writeln!(
            s,
            "residual RMS {} -> {} mm, max {} -> {} mm; {} iterations, {} ({})",
            f(&doc["rms_before_mm"]),
            f(&doc["rms_after_mm"]),
            f(&doc["max_before_mm"]),
            f(&doc["max_after_mm"]),
            doc["iterations"],
            doc["termination"].as_str().unwrap_or(""),
            if doc["converged"].as_bool() == Some(true) {
                "converged"
            } else {
                "NOT converged"
            }
        );
    }
    let _ = writeln!(s, "elapsed {} ms", f(&doc["elapsed_ms"]));
    s
}

/// The outlier screen's suspects and, after `--drop-outliers`, the fit before and after.
fn outlier_lines(doc: &Value, s: &mut String) {
    let Some(list) = doc["outliers"].as_array() else {
        return;
    };
    let scr = &doc["outlier_screen"];
    if list.is_empty() {
        let _ = writeln!(
            s,
            "outliers: none (threshold {} mm)",
            f(&scr["threshold_mm"])
        );
        return;
    }
    let _ = writeln!(
        s,
        "outliers: {} suspected rows, residual above {} mm (median {} + {} x robust sigma {}):",
        list.len(),
        f(&scr["threshold_mm"]),
        f(&scr["median_mm"]),
        scr["k"],
        f(&scr["scale_mm"])
    );
    for o in list {
        let target = match o["target"].as_str() {
            Some(t) => format!("  target {t}"),
            None => String::new(),
        };
        let _ = writeln!(
            s,
            "  line {:>6}{target}  residual {} mm{}",
            o["line"].to_string(),
            f(&o["residual_mm"]),
            if o["whole_pose"] == true {
                "  (every reading of this pose)"
            } else {
                ""
            }
        );
    }
    let first = &scr["first_fit"];
    if first.is_null() {
        let _ = writeln!(s, "  (--drop-outliers refits without them)");
        return;
    }
    let _ = writeln!(
        s,
        "dropped lines {}: residual RMS {} mm on {} points -> {} mm on {}",
        doc["dropped_lines"],
        f(&first["rms_after_mm"]),
        first["points"],
        f(&doc["rms_after_mm"]),
        doc["points"]
    );
    if let (Some(a), Some(b)) = (
        first["validation_rms_mm"].as_f64(),
        doc["validation"]["calibrated"]["rms"].as_f64(),
    ) {
        let _ = writeln!(s, "validation RMS {a:.4} -> {b:.4} mm");
    }
    let _ = writeln!(
        s,
        "  {:<14} {:>11} {:>11} {:>9} {:>8}",
        "parameter", "first fit", "refit", "change", "in SE"
    );
    for c in first["changes"].as_array().into_iter().flatten() {
        let _ = writeln!(
            s,
            "  {:<14} {:>11} {:>11} {:>9} {:>8}",
            format!(
                "{} {}",
                c["name"].as_str().unwrap_or(""),
                c["unit"].as_str().unwrap_or("")
            ),
            f(&c["first_fit"]),
            f(&c["refit"]),
            c["change"]
                .as_f64()
                .map(|x| format!("{x:.4}"))
                .unwrap_or_else(|| "-".into()),
            c["change_in_std_errors"]
                .as_f64()
                .map(|x| format!("{x:.2}"))
                .unwrap_or_else(|| "-".into()),
        );
    }
}
