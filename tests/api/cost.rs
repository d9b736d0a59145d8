//! Limits on one job (issue 13): the cost estimate at submission, `--max-job-secs`, and a cancel
//! seen promptly at any point of a job (Stage 1, model auto, and every phase of Stage 2).

use crate::helpers::{csv_3d, error_of, heavy_csv, heavy_job, job, spawn_app, spawn_app_with};
use kincal::calib::cost::DEFAULT_MAX_JOB_GOP;
use kincal::calib::params::Method;
use kincal::calib::robots::{RobotSpec, find_preset};
use kincal::calib::solve::Control;
use kincal::calib::synth::{SimSpec, simulate};
use kincal::calib::{Error, Stop};
use kincal::dataset::parse_csv;
use kincal::job::RunError;
use kincal::job::execute::execute;
use kincal::job::prepare::prepare;
use kincal::job::spec::JobSpec;
use serde_json::{Value, json};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// A simulated HP20D 3D dataset with errors and noise (fits take real iterations).
fn sim_csv(points: usize, seed: u64) -> String {
    let robot = find_preset("HP20D").unwrap();
    let mut spec = SimSpec::new(Method::ThreeD, points, 0.02, seed);
    spec.validation_points = 0;
    let s = simulate(&robot, &spec).unwrap();
    let mut out = String::from("q1,q2,q3,q4,q5,q6,x,y,z\n");
    for (q, p) in s
        .calibration
        .q
        .chunks(6)
        .zip(s.calibration.values.chunks(3))
    {
        let q: Vec<String> = q.iter().map(|v| format!("{:.6}", v.to_degrees())).collect();
        out += &format!("{},{:.5},{:.5},{:.5}\n", q.join(","), p[0], p[1], p[2]);
    }
    out
}

/// The number after `key` in `msg` (e.g. `at most 431 points`).
fn number_after(msg: &str, key: &str) -> usize {
    let rest = &msg[msg.find(key).unwrap_or_else(|| panic!("{key} in {msg}")) + key.len()..];
    rest.trim_start()
        .split(|c: char| !c.is_ascii_digit())
        .next()
        .and_then(|t| t.parse().ok())
        .unwrap_or_else(|| panic!("a number after {key} in {msg}"))
}

/// The number just before `key` in `msg` (e.g. `431` in `at most 431 points`).
fn number_before(msg: &str, key: &str) -> usize {
    let head = &msg[..msg.find(key).unwrap_or_else(|| panic!("{key} in {msg}"))];
    head.rsplit(|c: char| !c.is_ascii_digit())
        .next()
        .and_then(|t| t.parse().ok())
        .unwrap_or_else(|| panic!("a number before {key} in {msg}"))
}

#[tokio::test]
async fn a_job_above_the_cost_limit_is_refused_with_the_cheaper_ways_and_each_of_them_passes() {
    let app = spawn_app_with(|a| a.max_job_cost = 20.0).await;
    let csv = csv_3d(1500);
    let id = app.dataset(&csv).await;
    let heavy = json!({ "stage": "assess", "objective": "distances", "starts": 50 });
    let resp = app.post_json("/api/jobs", &job(&id, heavy.clone())).await;
    assert_eq!(resp.status(), 422);
    let msg = error_of(resp).await;
    assert!(
        msg.contains("above the limit of 20") && msg.contains("--max-job-cost"),
        "{msg}"
    );
    assert!(msg.contains("positions objective"), "{msg}");
    let starts = number_after(&msg, "at most");
    assert!((2..50).contains(&starts), "{msg}");
    let points = number_before(&msg, " points (of 1500)");
    assert!((10..1500).contains(&points), "{msg}");
    assert_eq!(
        app.job_count().await,
        0,
        "nothing is stored for a refused job"
    );

    // Each way the message names is accepted.
    let mut fewer_starts = heavy.clone();
    fewer_starts["starts"] = json!(starts);
    app.submit(job(&id, fewer_starts)).await;
    let mut positions = heavy.clone();
    positions["objective"] = json!("positions");
    app.submit(job(&id, positions)).await;
    let smaller = app.dataset(&csv_3d(points)).await;
    app.submit(job(&smaller, heavy.clone())).await;
    // ...and one step past the suggested starts is not.
    let mut more = heavy;
    more["starts"] = json!(starts + 1);
    let resp = app.post_json("/api/jobs", &job(&id, more)).await;
    assert_eq!(resp.status(), 422);
    assert_eq!(app.job_count().await, 3);
}

#[tokio::test]
async fn the_real_data_sets_pass_the_default_cost_limit_with_default_jobs() {
    need_shared_data!();
    let dir = std::path::PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/real"));
    let sets = [
        (
            "abb-irb120-faro/robot_smr1.json",
            "abb-irb120-faro/smr1_data.csv",
        ),
        (
            "abb-irb120-faro/robot_smr1.json",
            "abb-irb120-faro/smr1_validate.csv",
        ),
        (
            "meca500-faro-2023-06/robot.json",
            "meca500-faro-2023-06/data.csv",
        ),
        (
            "meca500-faro-2023-06/robot.json",
            "meca500-faro-2023-06/validate.csv",
        ),
    ];
    let requests = [
        json!({ "model": "dh-" }),
        json!({ "model": "dh", "calibrate_tool": true, "stage": "assess" }),
        json!({ "model": "dh-", "stage": "assess", "objective": "distances" }),
        json!({ "model": "auto" }),
        json!({ "model": "auto", "objective": "distances", "drop_outliers": true }),
    ];
    let mut largest: f64 = 0.0;
    for (robot, data) in sets {
        let spec: RobotSpec =
            serde_json::from_slice(&std::fs::read(dir.join(robot)).unwrap()).unwrap();
        let data = parse_csv(&std::fs::read(dir.join(data)).unwrap(), usize::MAX).unwrap();
        for r in &requests {
            let js: JobSpec = serde_json::from_value(r.clone()).unwrap();
            let job = prepare(&js, spec.to_robot().unwrap(), &data).unwrap();
            let cost = job
                .check_cost(DEFAULT_MAX_JOB_GOP)
                .unwrap_or_else(|e| panic!("{r} on {} rows: {e}", data.points()));
            largest = largest.max(cost.total_gop);
        }
    }
    // The default leaves a wide margin above every one of them.
    assert!(largest * 5.0 < DEFAULT_MAX_JOB_GOP, "{largest}");
}

#[tokio::test]
async fn a_job_past_max_job_secs_fails_with_time_limit_and_its_worker_takes_the_next() {
    let app = spawn_app_with(|a| {
        a.workers = Some(1);
        a.max_job_secs = 1.0;
    })
    .await;
    let heavy = app.dataset(&heavy_csv()).await;
    let slow = app.submit(heavy_job(&heavy)).await;
    let small = app.dataset(&csv_3d(40)).await;
    let next = app.submit(job(&small, json!({}))).await;
    let started = Instant::now();
    let done = app.wait_finished(&slow).await;
    assert_eq!(done["status"], "failed", "{done}");
    let err = done["error"].as_str().unwrap();
    assert!(
        err.starts_with("time limit") && err.contains("1 s (--max-job-secs)"),
        "{err}"
    );
    assert!(done["result"].is_null());
    // The one worker is free again: the queued job runs to its end.
    let after = app.wait_finished(&next).await;
    assert_eq!(after["status"], "succeeded", "{after}");
    assert!(
        started.elapsed() < Duration::from_secs(20),
        "{:?}",
        started.elapsed()
    );
}

/// Cancels `body` once it is running (and, with `after_progress`, has reported progress), and
/// returns how long the cancelled status took to appear.
async fn cancel_running(csv: &str, body: Value, after_progress: bool) -> Duration {
    let app = spawn_app().await;
    let id = app.dataset(csv).await;
    let jid = app.submit(job(&id, body)).await;
    if after_progress {
        app.wait_progress(&jid).await;
    } else {
        app.wait_status(&jid, "running").await;
        tokio::time::sleep(Duration::from_millis(300)).await;
    }
    let t = Instant::now();
    let resp = app
        .post_json(&format!("/api/jobs/{jid}/cancel"), &json!({}))
        .await;
    assert_eq!(resp.status(), 200);
    let done = app.wait_finished(&jid).await;
    assert_eq!(done["status"], "cancelled", "{done}");
    t.elapsed()
}

#[tokio::test]
async fn cancel_mid_pass_of_stage_1_on_pair_distances_and_of_model_auto() {
    // Stage 1 on 1500 points' 1.1 M pair distances (many seconds of passes).
    let csv = csv_3d(1500);
    let body = json!({ "stage": "assess", "objective": "distances", "starts": 50 });
    let took = cancel_running(&csv, body, false).await;
    assert!(took < Duration::from_secs(3), "Stage 1: {took:?}");
    // Model auto, cancelled among its candidates.
    let took = cancel_running(&sim_csv(1500, 3), json!({ "model": "auto" }), true).await;
    assert!(took < Duration::from_secs(3), "auto: {took:?}");
}

/// A Stage 2 job cancelled at many instants (each landing in a different phase: the encoder or
/// rank check, the solve, the summaries, the covariance, the outlier screen, the refit, the
/// validation) stops within a generous bound of the cancel, every time.
#[test]
fn cancel_is_seen_promptly_in_every_phase_of_a_stage_2_job() {
    let data = parse_csv(sim_csv(1200, 5).as_bytes(), usize::MAX).unwrap();
    let val = parse_csv(sim_csv(400, 6).as_bytes(), usize::MAX).unwrap();
    let spec: JobSpec = serde_json::from_value(
        json!({ "model": "dh-", "calibrate_tool": true, "drop_outliers": true }),
    )
    .unwrap();
    let job = prepare(&spec, find_preset("HP20D").unwrap(), &data)
        .unwrap()
        .with_validation(val)
        .unwrap();
    let t = Instant::now();
    execute(&job, Control::default()).unwrap();
    let whole = t.elapsed();
    let mut cut = 0;
    for k in 1..8 {
        let at = whole.mul_f64(k as f64 / 8.0);
        let flag = AtomicBool::new(false);
        let (out, latency) = std::thread::scope(|s| {
            let h = s.spawn(|| {
                let out = execute(&job, Control::new(Some(&flag), None));
                (out, Instant::now())
            });
            std::thread::sleep(at);
            let set = Instant::now();
            flag.store(true, Ordering::Relaxed);
            let (out, end) = h.join().unwrap();
            (out, end.saturating_duration_since(set))
        });
        match out {
            Err(RunError::Calib(Error::Stopped(Stop::Cancelled))) => {
                cut += 1;
                assert!(latency < Duration::from_secs(2), "at {at:?}: {latency:?}");
            }
            Ok(_) => {} // finished before the cancel (a loaded machine)
            Err(e) => panic!("at {at:?}: {e}"),
        }
    }
    assert!(
        cut >= 4,
        "only {cut} of 7 runs were cut (whole run {whole:?})"
    );
}

#[tokio::test]
async fn a_5000_point_distances_job_is_queued_and_its_time_limit_stops_it_inside_a_pass() {
    // 12.5 million pairs: a pass over them once was refused as too long to stop; now a stop is
    // seen inside a pass, so the job is taken and the time limit ends it wherever it is.
    let app = spawn_app_with(|a| {
        a.workers = Some(1);
        a.max_job_secs = 0.2;
    })
    .await;
    let ds = app.dataset(&csv_3d(5000)).await;
    let id = app
        .submit(job(&ds, json!({ "objective": "distances" })))
        .await;
    let done = app.wait_finished(&id).await;
    assert_eq!(done["status"], "failed", "{done}");
    let err = done["error"].as_str().unwrap();
    assert!(err.starts_with("time limit"), "{err}");
    assert!(done["result"].is_null());
}
