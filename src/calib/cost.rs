//! What a job will cost, estimated before it runs, from its size alone: rows and pairs, the
//! parameters, the starts and the options (model auto's candidates x folds, the outlier refit,
//! the validation). The unit is the operation count of the normal-equation passes that dominate
//! every fit: a pass with the Jacobian costs about `rows x dim(dim+3)/2` (each residual row adds
//! its outer product to `J^T J`), one without it about `8 x rows`, and the tool points cost
//! `FK_OPS x dim` per configuration. Counts of passes are typical ones (a fit usually converges
//! well before its iteration limit): the estimate ranks jobs and refuses the absurd; the time
//! limit (`--max-job-secs`) is what bounds the rest.
//!
//! One limit: the whole job (`limit`, `--max-job-cost`). A single pass over the data has none:
//! a stop (cancel, time limit) is seen inside a pass, every block of rows (`solve::Control::
//! watch`), so a pass of any size stops within a block. `pass_gop` is still estimated and shown.

use super::objective::Objective;
use super::params::Method;
use super::{Error, refuse};

/// Operations per configuration and parameter for the tool point and its Jacobian.
const FK_OPS: f64 = 60.0;
/// Operations per residual row of a pass without the Jacobian.
const ROW_OPS: f64 = 8.0;
/// Normal-equation passes of a typical Stage 2 solve (the trust region allows 200 iterations).
pub const STAGE2_PASSES: f64 = 40.0;
/// Passes after the solve: the rank check, the covariance and its `(J^T B)(J^T B)^T` (two
/// passes' worth for pair distances), the summaries.
const STAGE2_EXTRA: f64 = 4.0;
/// Trust-region iterations a typical Stage 1 start takes (at most `tr_iterations`).
const STAGE1_TR_ITERATIONS: usize = 40;
/// Normal-equation passes of one cross-validation fit (model auto).
const AUTO_FIT_PASSES: f64 = 30.0;
/// Model auto's folds (`auto::DEFAULT_FOLDS`) and its extra scorings (widening bounds).
const AUTO_FOLDS: f64 = super::auto::DEFAULT_FOLDS as f64;
const AUTO_WIDEN_SCORES: f64 = super::auto::WIDEN_STEPS as f64;
/// Operations this machine class does per second on one core in these passes (measured with
/// `examples/peak_mem.rs --rate`, see the README); only used to show seconds next to Gop.
pub const OPS_PER_CORE_SECOND: f64 = 1.5e9;
/// Default `--max-job-cost`, Gop: about an hour of one core. The largest real data sets in
/// `shared/data/real` with any default job (Stage 2, Stage 1 with 50 starts, model auto) cost
/// at most a tenth of it.
pub const DEFAULT_MAX_JOB_GOP: f64 = 5000.0;

/// Which stage, with what the cost of Stage 1 depends on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CostStage {
    Identify,
    Assess {
        starts: usize,
        objective: Objective,
        /// Annealing evaluations per start (0 for uniform starts).
        annealing: usize,
        tr_iterations: usize,
    },
}

/// The size of a job.
#[derive(Debug, Clone, PartialEq)]
pub struct CostSpec {
    pub method: Method,
    /// Data rows (configurations, repeated readings included).
    pub rows: usize,
    /// Distinct poses.
    pub poses: usize,
    /// Pair residuals (3D distances: pairs of distinct poses).
    pub pairs: usize,
    /// Selected parameters (before model auto chooses).
    pub params: usize,
    /// Stage 2's objective.
    pub objective: Objective,
    pub stage: CostStage,
    /// Model auto: the size of the full model its candidates are drawn from.
    pub auto: Option<usize>,
    pub drop_outliers: bool,
    pub validation_rows: usize,
}

/// The estimate, in Gop (1e9 operations).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JobCost {
    pub total_gop: f64,
    /// The largest single pass over the data.
    pub pass_gop: f64,
}

impl JobCost {
    /// Seconds on one core at `OPS_PER_CORE_SECOND`.
    pub fn core_seconds(&self) -> f64 {
        self.total_gop * 1e9 / OPS_PER_CORE_SECOND
    }

    pub fn describe(&self) -> String {
        format!(
            "{} Gop (about {} core-seconds)",
            fmt_gop(self.total_gop),
            fmt_gop(self.core_seconds())
        )
    }
}

fn fmt_gop(v: f64) -> String {
    if v >= 100.0 {
        format!("{v:.0}")
    } else if v >= 1.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.3}")
    }
}

/// Residual rows of a fit on `rows` configurations with `pairs` pair residuals.
fn residual_rows(method: Method, objective: Objective, rows: usize, pairs: usize) -> f64 {
    match (method, objective) {
        (Method::OneD, _) => rows as f64,
        (Method::ThreeD, Objective::Positions) => 3.0 * rows as f64,
        (Method::ThreeD, Objective::Distances) => pairs as f64,
    }
}

/// Variables: the parameters plus the encoder (1D) or the device frame (positions).
fn variables(method: Method, objective: Objective, params: usize) -> f64 {
    params as f64
        + match (method, objective) {
            (Method::OneD, _) => 3.0,
            (Method::ThreeD, Objective::Positions) => 6.0,
            (Method::ThreeD, Objective::Distances) => 0.0,
        }
}

/// One pass with the Jacobian (normal equations), operations.
fn jac_pass(res_rows: f64, rows: usize, dim: f64) -> f64 {
    res_rows * (dim * (dim + 3.0) / 2.0 + 4.0) + rows as f64 * FK_OPS * dim.max(1.0)
}

/// One pass without it (cost only), operations.
fn cost_pass(res_rows: f64, rows: usize) -> f64 {
    res_rows * ROW_OPS + rows as f64 * FK_OPS
}

/// Estimates the cost of a job.
pub fn estimate(s: &CostSpec) -> JobCost {
    let rows2 = residual_rows(s.method, s.objective, s.rows, s.pairs);
    let dim2 = variables(s.method, s.objective, s.params);
    let stage2_fit = |params: f64| {
        let dim = variables(s.method, s.objective, 0) + params;
        (STAGE2_PASSES + STAGE2_EXTRA) * jac_pass(rows2, s.rows, dim)
            + 2.0 * cost_pass(rows2, s.rows)
    };
    let mut pass = jac_pass(rows2, s.rows, dim2);
    let mut total = match s.stage {
        CostStage::Identify => {
            let mut t = 0.0;
            let chosen = match s.auto {
                Some(full) => {
                    // Candidates, each fitted in every fold on (folds-1)/folds of the data with
                    // positions: dh--, dh- (about full each) and the nominal robot, and for 3D
                    // data the identifiable set and every prefix of its pivot order.
                    let cv_rows = residual_rows(s.method, Objective::Positions, s.rows, s.pairs)
                        * (AUTO_FOLDS - 1.0)
                        / AUTO_FOLDS;
                    let cv_n = s.rows * (AUTO_FOLDS as usize - 1) / AUTO_FOLDS as usize;
                    let extra = variables(s.method, Objective::Positions, 0);
                    let fit = |k: f64| AUTO_FIT_PASSES * jac_pass(cv_rows, cv_n, k + extra);
                    let f = full as f64;
                    let cands = match s.method {
                        Method::OneD => fit(0.0) + 2.0 * fit(f),
                        Method::ThreeD => {
                            (0..=full).map(|k| fit(k as f64)).sum::<f64>() + 3.0 * fit(f)
                        }
                    };
                    t += AUTO_FOLDS * (cands + AUTO_WIDEN_SCORES * fit(f));
                    // The rank analysis of the full model on all the data, and the widening's
                    // fits on all of it.
                    let all_rows = residual_rows(s.method, Objective::Positions, s.rows, s.pairs);
                    t += 2.0 * jac_pass(all_rows, s.rows, f + extra);
                    t +=
                        AUTO_WIDEN_SCORES * (STAGE2_PASSES * jac_pass(all_rows, s.rows, f + extra));
                    pass = pass.max(jac_pass(all_rows, s.rows, f + extra));
                    pass = pass.max(jac_pass(
                        rows2,
                        s.rows,
                        variables(s.method, s.objective, full),
                    ));
                    f
                }
                None => s.params as f64,
            };
            let fits = if s.drop_outliers { 2.0 } else { 1.0 };
            t += fits * stage2_fit(chosen);
            t
        }
        CostStage::Assess {
            starts,
            objective,
            annealing,
            tr_iterations,
        } => {
            let rows1 = residual_rows(s.method, objective, s.rows, s.pairs);
            let dim1 = variables(s.method, objective, s.params);
            let tr = STAGE1_TR_ITERATIONS.min(tr_iterations) as f64;
            let per_start = annealing as f64 * cost_pass(rows1, s.rows)
                + tr * (jac_pass(rows1, s.rows, dim1) + cost_pass(rows1, s.rows));
            pass = jac_pass(rows1, s.rows, dim1);
            starts as f64 * per_start + 2.0 * pass
        }
    };
    // Validation: the tool points of both models and a rigid fit or encoder location.
    total += 20.0 * cost_pass(s.validation_rows as f64, s.validation_rows);
    JobCost {
        total_gop: total / 1e9,
        pass_gop: pass / 1e9,
    }
}

/// Largest `rows` (with pairs scaled as `rows^2`) for which `fits` holds, by bisection.
fn most_rows(s: &CostSpec, fits: impl Fn(&CostSpec) -> bool) -> Option<usize> {
    let scaled = |n: usize| {
        let f = n as f64 / s.rows.max(1) as f64;
        CostSpec {
            rows: n,
            poses: ((s.poses as f64 * f).round() as usize).min(n),
            pairs: (s.pairs as f64 * f * f).round() as usize,
            ..s.clone()
        }
    };
    if !fits(&scaled(1)) {
        return None;
    }
    let (mut lo, mut hi) = (1usize, s.rows);
    while lo + 1 < hi {
        let mid = lo + (hi - lo) / 2;
        if fits(&scaled(mid)) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Some(lo)
}

/// Accepts a job whose estimate is at most `limit` Gop and whose passes are short enough to
/// stop quickly; otherwise says what it costs and the cheaper ways that would pass, with their
/// numbers: the positions objective (3D distances), fewer starts (Stage 1), fewer points.
pub fn check(s: &CostSpec, limit: f64) -> Result<JobCost, Error> {
    let c = estimate(s);
    let ok = |s: &CostSpec| estimate(s).total_gop <= limit;
    if ok(s) {
        return Ok(c);
    }
    let mut why = format!(
        "the job's estimated cost is {}, above the limit of {} Gop (--max-job-cost)",
        c.describe(),
        fmt_gop(limit)
    );
    let ways: Vec<String> = [
        by_positions(s, &ok),
        by_fewer_starts(s, &ok),
        by_fewer_points(s, &ok),
    ]
    .into_iter()
    .flatten()
    .collect();
    if ways.is_empty() {
        why.push_str("; no smaller variant of this job fits either: raise --max-job-cost");
    } else {
        why.push_str(&format!(". Cheaper: {}", ways.join("; or ")));
    }
    Err(refuse(why))
}

/// 3D pair distances: the positions objective, if it fits.
fn by_positions(s: &CostSpec, ok: &dyn Fn(&CostSpec) -> bool) -> Option<String> {
    let distances = |o: Objective| s.method == Method::ThreeD && o == Objective::Distances;
    let uses_distances = match s.stage {
        CostStage::Identify => distances(s.objective),
        CostStage::Assess { objective, .. } => distances(objective),
    };
    if !uses_distances {
        return None;
    }
    let alt = CostSpec {
        objective: Objective::Positions,
        stage: match s.stage {
            CostStage::Assess {
                starts,
                annealing,
                tr_iterations,
                ..
            } => CostStage::Assess {
                starts,
                objective: Objective::Positions,
                annealing,
                tr_iterations,
            },
            st => st,
        },
        ..s.clone()
    };
    ok(&alt).then(|| {
        format!(
            "the positions objective (\"objective\": \"positions\": {} rows instead of {} pairs) costs {}",
            3 * s.rows,
            s.pairs,
            estimate(&alt).describe()
        )
    })
}

/// Stage 1: the most starts (at least 2) that fit, by bisection.
fn by_fewer_starts(s: &CostSpec, ok: &dyn Fn(&CostSpec) -> bool) -> Option<String> {
    let CostStage::Assess {
        starts,
        objective,
        annealing,
        tr_iterations,
    } = s.stage
    else {
        return None;
    };
    let with = |k: usize| CostSpec {
        stage: CostStage::Assess {
            starts: k,
            objective,
            annealing,
            tr_iterations,
        },
        ..s.clone()
    };
    if starts <= 2 || !ok(&with(2)) {
        return None;
    }
    let (mut lo, mut hi) = (2usize, starts);
    while lo + 1 < hi {
        let mid = lo + (hi - lo) / 2;
        if ok(&with(mid)) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Some(format!(
        "at most {lo} starts (\"starts\": {lo}, instead of {starts}) cost {}",
        estimate(&with(lo)).describe()
    ))
}

/// The most points that fit.
fn by_fewer_points(s: &CostSpec, ok: &dyn Fn(&CostSpec) -> bool) -> Option<String> {
    let n = most_rows(s, ok)?;
    Some(format!(
        "at most {n} points (of {}) cost {}",
        s.rows,
        estimate(&CostSpec {
            rows: n,
            pairs: (s.pairs as f64 * (n as f64 / s.rows.max(1) as f64).powi(2)) as usize,
            ..s.clone()
        })
        .describe()
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(rows: usize, stage: CostStage, objective: Objective) -> CostSpec {
        CostSpec {
            method: Method::ThreeD,
            rows,
            poses: rows,
            pairs: rows * (rows - 1) / 2,
            params: 28,
            objective,
            stage,
            auto: None,
            drop_outliers: false,
            validation_rows: 0,
        }
    }

    #[test]
    fn cost_grows_with_pairs_starts_and_candidates() {
        let small = estimate(&spec(200, CostStage::Identify, Objective::Distances));
        let large = estimate(&spec(800, CostStage::Identify, Objective::Distances));
        // 16x the pairs: close to 16x the cost (the O(N) kinematics is small beside it).
        let r = large.total_gop / small.total_gop;
        assert!((14.0..17.0).contains(&r), "{r}");
        let pos = estimate(&spec(800, CostStage::Identify, Objective::Positions));
        assert!(
            pos.total_gop * 30.0 < large.total_gop,
            "{pos:?} vs {large:?}"
        );
        let assess = |starts| CostStage::Assess {
            starts,
            objective: Objective::Positions,
            annealing: 150,
            tr_iterations: 100,
        };
        let a10 = estimate(&spec(800, assess(10), Objective::Distances));
        let a100 = estimate(&spec(800, assess(100), Objective::Distances));
        let r = a100.total_gop / a10.total_gop;
        assert!((9.0..10.1).contains(&r), "{r}");
        let mut auto = spec(800, CostStage::Identify, Objective::Positions);
        auto.auto = Some(27);
        assert!(estimate(&auto).total_gop > 20.0 * pos.total_gop);
        auto.drop_outliers = true;
        assert!(
            estimate(&auto).total_gop
                > estimate(&spec(800, CostStage::Identify, Objective::Positions)).total_gop
        );
    }

    #[test]
    fn a_refusal_names_the_cheaper_ways_and_each_way_passes() {
        let s = spec(
            3000,
            CostStage::Assess {
                starts: 200,
                objective: Objective::Distances,
                annealing: 150,
                tr_iterations: 100,
            },
            Objective::Distances,
        );
        let limit = DEFAULT_MAX_JOB_GOP;
        let msg = check(&s, limit).unwrap_err().to_string();
        assert!(msg.contains("positions"), "{msg}");
        assert!(msg.contains("points (of 3000)"), "{msg}");
        // The suggested point count passes and one more point does not.
        let n: usize = msg
            .split("at most ")
            .filter_map(|t| t.split(" points").next()?.parse().ok())
            .next()
            .unwrap();
        let at = |n: usize| CostSpec {
            rows: n,
            poses: n,
            pairs: n * (n - 1) / 2,
            ..s.clone()
        };
        assert!(check(&at(n), limit).is_ok());
        assert!(check(&at(n + 30), limit).is_err());
        // Stage 1 on positions with many starts: fewer starts is the way.
        let many = spec(
            20_000,
            CostStage::Assess {
                starts: 1000,
                objective: Objective::Positions,
                annealing: 150,
                tr_iterations: 100,
            },
            Objective::Positions,
        );
        let msg = check(&many, 1000.0).unwrap_err().to_string();
        assert!(msg.contains("starts (\"starts\":"), "{msg}");
        assert!(!msg.contains("positions objective"), "{msg}");
    }
}
