//! Settings of `kincal serve`, read once from flags or `KINCAL_*` variables.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

/// Flags of `kincal serve`; every one can also come from the environment.
#[derive(clap::Args, Debug, Clone)]
pub struct ServeArgs {
    /// Address to listen on (loopback by default; port 0 picks a free port).
    #[arg(long, env = "KINCAL_ADDR", default_value = "127.0.0.1:8080")]
    pub addr: SocketAddr,
    /// The database: a SQLite file (created on first start) or a PostgreSQL URL
    /// (postgres://user:password@host:port/database; the database must exist, its tables are
    /// made on first start). Every node of one service names the same one.
    #[arg(long, env = "KINCAL_DB", default_value = "kincal.db")]
    pub db: crate::db::Location,
    /// A bootstrap admin token: when set (or once any account exists, see `kincal users`),
    /// every /api route needs `Authorization: Bearer <token>`.
    #[arg(long, env = "KINCAL_TOKEN", hide_env_values = true)]
    pub token: Option<String>,
    /// Listen on a non-loopback address with no account and no token: anyone who can reach
    /// the port may read, upload, submit and delete. Without it `serve` refuses such an address.
    #[arg(long, env = "KINCAL_INSECURE_OPEN")]
    pub insecure_open: bool,
    /// A host name this server is reached by, besides loopback names and IP addresses (repeat
    /// for several). A server with no account and no token answers only requests whose Host
    /// is one of these, so a web page cannot reach it through DNS rebinding.
    #[arg(
        long = "public-host",
        env = "KINCAL_PUBLIC_HOST",
        value_delimiter = ','
    )]
    pub public_hosts: Vec<String>,
    /// Directory served at `/` (the browser GUI); nothing outside it is served.
    #[arg(long, env = "KINCAL_STATIC_DIR", default_value = "static")]
    pub static_dir: PathBuf,
    /// Largest dataset upload in bytes (413 beyond it).
    #[arg(long, env = "KINCAL_UPLOAD_LIMIT", default_value_t = 16 * 1024 * 1024)]
    pub upload_limit: usize,
    /// Most data rows a dataset may have.
    #[arg(long, env = "KINCAL_MAX_ROWS", default_value_t = 100_000)]
    pub max_rows: usize,
    /// Most jobs that may wait in the queue (429 beyond it).
    #[arg(long, env = "KINCAL_MAX_QUEUED", default_value_t = 1000)]
    pub max_queued: i64,
    /// Most jobs one account may have waiting in the queue (429 beyond it); defaults to a
    /// quarter of --max-queued. Jobs submitted while accounts are off count only in the total.
    #[arg(long, env = "KINCAL_MAX_QUEUED_PER_USER")]
    pub max_queued_per_user: Option<i64>,
    /// Jobs run at once; defaults to the number of cores. 0: an API-only node that runs no job
    /// (`kincal worker` processes on the same database run them).
    #[arg(long, env = "KINCAL_WORKERS")]
    pub workers: Option<usize>,
    /// Seconds a claimed job's lease lasts without a heartbeat.
    #[arg(long, env = "KINCAL_LEASE_SECS", default_value_t = 30.0)]
    pub lease_secs: f64,
    /// Crashes before a job is failed: lease expiries (its process died or hung) while it was
    /// the only job its process ran. A job that dies beside others is not charged; it runs
    /// alone next time. Graceful restarts never count.
    #[arg(long, env = "KINCAL_MAX_ATTEMPTS", default_value_t = 3)]
    pub max_attempts: i64,
    /// Most datasets stored at once (507 beyond it).
    #[arg(long, env = "KINCAL_MAX_DATASETS", default_value_t = 10_000)]
    pub max_datasets: i64,
    /// Largest database, in MB (10^6 bytes), new datasets and jobs may grow it to (507
    /// beyond it; 0: no limit). Results of accepted jobs are always written.
    #[arg(long, env = "KINCAL_MAX_DB_MB", default_value_t = 4096)]
    pub max_db_mb: u64,
    /// Days a finished job (and its result) is kept; older ones are deleted by a periodic
    /// sweep. Off by default (kept forever).
    #[arg(long, env = "KINCAL_KEEP_DAYS")]
    pub keep_days: Option<f64>,
    /// Days the audit log keeps an entry. At start and then every hour, the entries from
    /// before midnight (UTC) N days ago are moved to `kincal-audit-before-DATE.jsonl` in
    /// --audit-archive-dir and removed from the log, as `kincal audit archive` does. Off by
    /// default (the log is kept whole).
    #[arg(long, env = "KINCAL_AUDIT_KEEP_DAYS", value_parser = clap::value_parser!(u32).range(1..))]
    pub audit_keep_days: Option<u32>,
    /// Where --audit-keep-days writes its archives: by default the SQLite file's directory;
    /// with PostgreSQL it must be given.
    #[arg(long, env = "KINCAL_AUDIT_ARCHIVE_DIR")]
    pub audit_archive_dir: Option<PathBuf>,
    /// A token that may read `GET /metrics` (as `Authorization: Bearer`) and nothing else, for
    /// a Prometheus scraper; an admin's token reads it too.
    #[arg(long, env = "KINCAL_METRICS_TOKEN", hide_env_values = true)]
    pub metrics_token: Option<String>,
    /// Origin allowed by CORS (none by default).
    #[arg(long, env = "KINCAL_CORS_ORIGIN")]
    pub cors_origin: Option<String>,
    /// Seconds before a request (other than an upload) is answered with 408.
    #[arg(
        long = "request-timeout",
        env = "KINCAL_REQUEST_TIMEOUT",
        default_value_t = 30
    )]
    pub request_timeout_secs: u64,
    /// Largest estimated cost of a job, in Gop (1e9 operations; see `calib::cost`): a job
    /// above it is refused with 422 naming the cheaper ways to run it.
    #[arg(long, env = "KINCAL_MAX_JOB_COST", default_value_t = crate::calib::cost::DEFAULT_MAX_JOB_GOP)]
    pub max_job_cost: f64,
    /// Seconds a job may run; past them it fails with "time limit" and frees its worker.
    #[arg(long, env = "KINCAL_MAX_JOB_SECS", default_value_t = 3600.0)]
    pub max_job_secs: f64,
    /// Seconds a client has to send a request's headers (an idle keep-alive connection is
    /// closed after as long); the connection is closed without an answer past it.
    #[arg(
        long = "header-read-timeout",
        env = "KINCAL_HEADER_READ_TIMEOUT",
        default_value_t = 30.0
    )]
    pub header_read_timeout_secs: f64,
    /// Seconds an upload (headers and body) may take before it is answered with 408.
    #[arg(
        long = "upload-timeout",
        env = "KINCAL_UPLOAD_TIMEOUT",
        default_value_t = 300.0
    )]
    pub upload_timeout_secs: f64,
    /// Connections served at once; one more is answered 503 and closed.
    #[arg(long, env = "KINCAL_MAX_CONNECTIONS", default_value_t = 512)]
    pub max_connections: usize,
    /// Connections one client address (an IPv6 /64) may hold at once, so that one client
    /// cannot take every slot; one more is answered 503 and closed. Defaults to a quarter of
    /// --max-connections. Behind a reverse proxy every client has the proxy's address: raise
    /// it to --max-connections there (0: no per-client cap).
    #[arg(long, env = "KINCAL_MAX_CONNECTIONS_PER_CLIENT")]
    pub max_connections_per_client: Option<usize>,
    /// Synchronous computations (/correct, /validate, exports, reports) run at once (503 beyond
    /// it); defaults to the number of cores.
    #[arg(long, env = "KINCAL_MAX_SYNC_COMPUTE")]
    pub max_sync_compute: Option<usize>,
    /// Most targets one /correct request may carry (about 1 s of work at the default).
    #[arg(long, env = "KINCAL_MAX_TARGETS", default_value_t = crate::job::post::DEFAULT_MAX_TARGETS)]
    pub max_targets: usize,
    /// Failed authentications (401) one client address may cause per minute, and at once;
    /// beyond it such requests get 429 with Retry-After, and the burst is logged once, not
    /// request by request. Requests with a valid token are never limited. 0: no limit.
    #[arg(long, env = "KINCAL_AUTH_FAILURES_PER_MINUTE", default_value_t = 30)]
    pub auth_failures_per_minute: u32,
    /// Largest JSON request body in bytes (413 beyond it); uploads have --upload-limit.
    #[arg(long, env = "KINCAL_JSON_LIMIT", default_value_t = 1024 * 1024)]
    pub json_limit: usize,
}

impl ServeArgs {
    /// The defaults, as if `kincal serve` were given no flags (environment ignored).
    pub fn defaults() -> Self {
        use clap::{Args, FromArgMatches};
        let cmd = ServeArgs::augment_args(clap::Command::new("kincal"));
        let mut cmd = cmd.mut_args(|a| a.env(None::<&str>));
        let matches = cmd
            .try_get_matches_from_mut(["kincal"])
            .expect("defaults parse");
        ServeArgs::from_arg_matches(&matches).expect("defaults parse")
    }

    /// Jobs this process runs at once (0: none, an API-only node).
    pub fn worker_count(&self) -> usize {
        self.workers
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
    }

    /// `--max-db-mb` in bytes; `None` for no limit.
    pub fn max_db_bytes(&self) -> Option<u64> {
        (self.max_db_mb > 0).then(|| self.max_db_mb.saturating_mul(1_000_000))
    }

    /// `--keep-days` as an age; `None` when retention is off (or not a positive number).
    pub fn keep(&self) -> Option<Duration> {
        self.keep_days
            .filter(|d| d.is_finite() && *d > 0.0)
            .map(|d| Duration::from_secs_f64((d * 86_400.0).min(1e12)))
    }

    /// `--audit-keep-days` and where its archives go (made if missing); `None` when it is off.
    pub fn audit_retention(&self) -> Result<Option<AuditRetention>, ConfigError> {
        let Some(keep_days) = self.audit_keep_days else {
            return Ok(None);
        };
        let dir = match (&self.audit_archive_dir, &self.db) {
            (Some(dir), _) => dir.clone(),
            (None, crate::db::Location::File(path)) => path
                .parent()
                .filter(|d| !d.as_os_str().is_empty())
                .map_or_else(|| PathBuf::from("."), PathBuf::from),
            (None, crate::db::Location::Postgres(_)) => return Err(ConfigError::ArchiveDir),
        };
        std::fs::create_dir_all(&dir).map_err(|source| ConfigError::Unwritable {
            dir: dir.clone(),
            source,
        })?;
        Ok(Some(AuditRetention { keep_days, dir }))
    }

    /// The time limit of one job (`--max-job-secs`; 0 or less means none).
    pub fn job_time_limit(&self) -> Option<Duration> {
        (self.max_job_secs > 0.0 && self.max_job_secs.is_finite())
            .then(|| Duration::from_secs_f64(self.max_job_secs.min(1e9)))
    }

    /// `--max-queued` and `--max-queued-per-user` (a quarter of the total by default).
    pub fn queue_quota(&self) -> crate::db::jobs::QueueQuota {
        crate::db::jobs::QueueQuota {
            total: self.max_queued,
            per_user: self
                .max_queued_per_user
                .unwrap_or((self.max_queued / 4).max(1)),
        }
    }

    pub fn sync_compute_slots(&self) -> usize {
        self.max_sync_compute
            .filter(|&n| n > 0)
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
    }

    /// `--max-connections-per-client`, defaulting to a quarter of `--max-connections`.
    pub fn connections_per_client(&self) -> usize {
        self.max_connections_per_client
            .unwrap_or_else(|| (self.max_connections / 4).max(1))
    }

    pub fn header_read_timeout(&self) -> Duration {
        Duration::from_secs_f64(self.header_read_timeout_secs.clamp(0.05, 86_400.0))
    }

    pub fn upload_timeout(&self) -> Duration {
        Duration::from_secs_f64(self.upload_timeout_secs.clamp(0.05, 86_400.0))
    }

    pub fn lease(&self) -> Duration {
        Duration::from_secs_f64(self.lease_secs.clamp(0.2, 86_400.0))
    }
}

/// `--audit-keep-days` with the directory its archives go to.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AuditRetention {
    pub keep_days: u32,
    pub dir: PathBuf,
}

/// Settings that cannot be served.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error(
        "--audit-keep-days with a PostgreSQL database needs --audit-archive-dir (where the archives go)"
    )]
    ArchiveDir,
    #[error("--audit-archive-dir {}: {source}", dir.display())]
    Unwritable {
        dir: PathBuf,
        source: std::io::Error,
    },
}

/// Flags of `kincal worker`: a process with no HTTP that claims and runs the jobs of a database
/// that API nodes (`kincal serve`, `--workers 0` for an API-only one) fill. The queue's flags
/// mean what they mean for `serve`, and read the same environment variables.
#[derive(clap::Args, Debug, Clone)]
pub struct WorkerArgs {
    /// The database: a SQLite file (created on first start) or a PostgreSQL URL
    /// (postgres://user:password@host:port/database; the database must exist, its tables are
    /// made on first start). Every node of one service names the same one.
    #[arg(long, env = "KINCAL_DB", default_value = "kincal.db")]
    pub db: crate::db::Location,
    /// Jobs run at once; defaults to the number of cores.
    #[arg(long, env = "KINCAL_WORKERS")]
    pub workers: Option<usize>,
    /// Seconds a claimed job's lease lasts without a heartbeat.
    #[arg(long, env = "KINCAL_LEASE_SECS", default_value_t = 30.0)]
    pub lease_secs: f64,
    /// Crashes before a job is failed (see `kincal serve --help`).
    #[arg(long, env = "KINCAL_MAX_ATTEMPTS", default_value_t = 3)]
    pub max_attempts: i64,
    /// Seconds a job may run; past them it fails with "time limit".
    #[arg(long, env = "KINCAL_MAX_JOB_SECS", default_value_t = 3600.0)]
    pub max_job_secs: f64,
    /// Days a finished job is kept (off by default).
    #[arg(long, env = "KINCAL_KEEP_DAYS")]
    pub keep_days: Option<f64>,
}

impl WorkerArgs {
    /// The queue settings as `serve`'s, which the worker reads.
    pub fn serve_args(&self) -> ServeArgs {
        let mut s = ServeArgs::defaults();
        s.db = self.db.clone();
        s.workers = Some(
            self.workers
                .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
                .max(1),
        );
        s.lease_secs = self.lease_secs;
        s.max_attempts = self.max_attempts;
        s.max_job_secs = self.max_job_secs;
        s.keep_days = self.keep_days;
        s
    }
}
