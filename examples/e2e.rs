//! End-to-end load on a running `kincal serve`: upload one dataset, then submit a Stage 2 job
//! (`POST /api/jobs`) and poll `GET /api/jobs/{id}` until it is done, over and over:
//!
//! `cargo run --release --example e2e -- URL CSV [--jobs N] [--clients C] [--secs S] [--poll-us U] [--wait W]`
//!
//! Prints, as CSV lines: the client's own ceiling (`GET /healthz` requests/s with C
//! connections, and one connection's p50), then one client's job latency (submit to done:
//! p50 and p95 over N jobs), then jobs/s with C clients for S seconds. The poll pause U (500 µs
//! by default) keeps a spinning client from taking the cores the server needs on a small machine.
//! With `--wait W` each poll is `GET /api/jobs/{id}?wait=W`, which answers when the job ends:
//! no pause, and one poll per job.

use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

type Error = Box<dyn std::error::Error + Send + Sync>;

struct Args {
    url: String,
    csv: String,
    jobs: usize,
    clients: usize,
    secs: f64,
    poll: Duration,
    /// `?wait=` seconds on each poll (none: poll and pause).
    wait: Option<f64>,
}

fn parse_args() -> Result<Args, Error> {
    let mut it = std::env::args().skip(1);
    let (url, csv) = match (it.next(), it.next()) {
        (Some(u), Some(c)) => (u.trim_end_matches('/').to_string(), c),
        _ => {
            return Err(
                "usage: e2e URL CSV [--jobs N] [--clients C] [--secs S] [--poll-us U] [--wait W]"
                    .into(),
            );
        }
    };
    let mut a = Args {
        url,
        csv,
        jobs: 200,
        clients: 8,
        secs: 5.0,
        poll: Duration::from_micros(500),
        wait: None,
    };
    while let Some(flag) = it.next() {
        let v = it.next().ok_or_else(|| format!("{flag} needs a value"))?;
        match flag.as_str() {
            "--jobs" => a.jobs = v.parse()?,
            "--clients" => a.clients = v.parse()?,
            "--secs" => a.secs = v.parse()?,
            "--poll-us" => a.poll = Duration::from_micros(v.parse()?),
            "--wait" => a.wait = Some(v.parse()?),
            _ => return Err(format!("unknown flag {flag}").into()),
        }
    }
    Ok(a)
}

fn field(v: &serde_json::Value, name: &str) -> Result<String, Error> {
    v[name]
        .as_str()
        .map(str::to_string)
        .ok_or_else(|| format!("no '{name}' in {v}").into())
}

async fn upload(c: &reqwest::Client, a: &Args) -> Result<String, Error> {
    let body = std::fs::read(&a.csv)?;
    let resp = c
        .post(format!("{}/api/datasets?name=e2e", a.url))
        .header("content-type", "text/csv")
        .body(body)
        .send()
        .await?;
    let status = resp.status();
    let v: serde_json::Value = resp.json().await?;
    if !status.is_success() {
        return Err(format!("upload: {status} {v}").into());
    }
    field(&v, "id")
}

/// One job from submission until it is done; its latency. The pause between polls is a
/// thread sleep (tokio's timer ticks in milliseconds): each client has a thread of its own.
async fn one_job(
    c: &reqwest::Client,
    url: &str,
    body: &str,
    poll: Duration,
    wait: Option<f64>,
) -> Result<Duration, Error> {
    let t = Instant::now();
    let resp = c
        .post(format!("{url}/api/jobs"))
        .header("content-type", "application/json")
        .body(body.to_string())
        .send()
        .await?;
    let status = resp.status();
    let v: serde_json::Value = resp.json().await?;
    if status != reqwest::StatusCode::ACCEPTED {
        return Err(format!("submit: {status} {v}").into());
    }
    let mut job = format!("{url}/api/jobs/{}", field(&v, "id")?);
    if let Some(w) = wait {
        job += &format!("?wait={w}");
    }
    loop {
        let v: serde_json::Value = c.get(&job).send().await?.json().await?;
        match v["status"].as_str() {
            Some("succeeded") => return Ok(t.elapsed()),
            Some("queued" | "running") if wait.is_some() => {}
            Some("queued" | "running") => std::thread::sleep(poll),
            _ => return Err(format!("job ended {}: {}", v["status"], v["error"]).into()),
        }
    }
}

fn percentile(sorted: &[Duration], p: f64) -> f64 {
    let k = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted[k].as_secs_f64() * 1e3
}

type Work = dyn Fn(&tokio::runtime::Runtime, &reqwest::Client) -> Result<(), Error> + Send + Sync;

/// Runs `clients` loops of `work` for `secs`, each on a thread and a runtime of its own;
/// completed works per second.
fn rate(clients: usize, secs: f64, work: Arc<Work>) -> Result<f64, Error> {
    let done = Arc::new(AtomicUsize::new(0));
    let start = Instant::now();
    let end = start + Duration::from_secs_f64(secs);
    let threads: Vec<_> = (0..clients)
        .map(|_| {
            let (done, work) = (done.clone(), work.clone());
            std::thread::spawn(move || -> Result<(), Error> {
                let rt = runtime()?;
                let c = reqwest::Client::new();
                while Instant::now() < end {
                    work(&rt, &c)?;
                    done.fetch_add(1, Ordering::Relaxed);
                }
                Ok(())
            })
        })
        .collect();
    for t in threads {
        t.join().map_err(|_| "a client thread panicked")??;
    }
    Ok(done.load(Ordering::Relaxed) as f64 / start.elapsed().as_secs_f64())
}

fn runtime() -> Result<tokio::runtime::Runtime, Error> {
    Ok(tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?)
}

async fn healthz(c: &reqwest::Client, url: &str) -> Result<(), Error> {
    let resp = c.get(format!("{url}/healthz")).send().await?;
    if !resp.status().is_success() {
        return Err(format!("healthz: {}", resp.status()).into());
    }
    resp.bytes().await?;
    Ok(())
}

fn main() -> Result<(), Error> {
    let a = parse_args()?;
    let rt = runtime()?;
    let c = reqwest::Client::new();
    let dataset = rt.block_on(upload(&c, &a))?;
    let body = serde_json::json!({
        "dataset_id": dataset, "robot": "HP20D", "model": "dh-", "calibrate_tool": true,
    })
    .to_string();
    let mut one = Vec::new();
    for _ in 0..500 {
        let t = Instant::now();
        rt.block_on(healthz(&c, &a.url))?;
        one.push(t.elapsed());
    }
    one.sort();
    let url = a.url.clone();
    let ceiling = rate(
        a.clients,
        a.secs.min(2.0),
        Arc::new(move |rt, c| rt.block_on(healthz(c, &url))),
    )?;
    println!("measure,clients,value,unit");
    println!("healthz_p50,1,{:.3},ms", percentile(&one, 0.5));
    println!("healthz_rate,{},{ceiling:.0},requests/s", a.clients);
    let mut lat = Vec::with_capacity(a.jobs);
    for _ in 0..a.jobs {
        lat.push(rt.block_on(one_job(&c, &a.url, &body, a.poll, a.wait))?);
    }
    lat.sort();
    println!("job_p50,1,{:.2},ms", percentile(&lat, 0.5));
    println!("job_p95,1,{:.2},ms", percentile(&lat, 0.95));
    let (url, poll, wait) = (a.url.clone(), a.poll, a.wait);
    let jobs = rate(
        a.clients,
        a.secs,
        Arc::new(move |rt, c| rt.block_on(one_job(c, &url, &body, poll, wait)).map(|_| ())),
    )?;
    println!("jobs_rate,{},{jobs:.0},jobs/s", a.clients);
    Ok(())
}
