//! `/api/jobs`: submit (validated with `prepare` before anything is stored), poll, cancel, delete.

use super::AppState;
use super::error::{ApiError, ApiJson, ApiResult, parse_id};
use super::{page, robots};
use crate::accounts::Identity;
use crate::db::{self, jobs::JobKind, jobs::JobRow, jobs::JobStatus};
use crate::job::request::JobRequest;
use axum::body::Bytes;
use axum::extract::{Path, Query, State};
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Extension, Router};
use rand::Rng;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use serde_json::value::RawValue;

#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct JobView {
    #[serde(flatten)]
    pub meta: JobMeta,
    /// The request as checked and stored (strings trimmed, absent fields left out), with
    /// `seed` filled in.
    #[schema(value_type = Object)]
    pub request: Value,
    /// A calibration's: exactly what `kincal calibrate --json` prints; a plan's: the body
    /// `POST /api/plans` answers a small plan with. Null until the job succeeds (and in lists).
    pub result: Option<JobResult>,
}

/// A job's result as stored (the stored JSON served as is): by the job's `kind`, a
/// calibration's result document or a plan's planned poses.
#[derive(Debug, Serialize)]
#[serde(transparent)]
pub struct JobResult(pub Value);

/// `oneOf` the two documents a job's result can be.
impl utoipa::PartialSchema for JobResult {
    fn schema() -> utoipa::openapi::RefOr<utoipa::openapi::schema::Schema> {
        use utoipa::openapi::schema::{OneOfBuilder, Ref};
        OneOfBuilder::new()
            .item(Ref::from_schema_name("ResultDoc"))
            .item(Ref::from_schema_name("PlanResponse"))
            .description(Some(
                "The result of a job, by its `kind`: `calibrate` gives a result document (Stage 2 or\n\
                 Stage 1, by `stage`), `plan` the planned poses. The stored JSON is served as is.",
            ))
            .into()
    }
}

impl utoipa::ToSchema for JobResult {}

#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct JobMeta {
    /// The public id, a UUID (version 7: ids sort by age).
    #[schema(format = Uuid)]
    pub id: String,
    /// `calibrate` (of a dataset) or `plan` (a pose plan too large to answer at once).
    pub kind: JobKind,
    pub status: JobStatus,
    /// 0..1
    pub progress: f64,
    pub attempt: i64,
    /// The dataset calibrated from (null for a plan), named as it was when the job was made.
    #[schema(format = Uuid)]
    pub dataset_id: Option<String>,
    #[schema(format = Uuid)]
    pub validation_dataset_id: Option<String>,
    /// The seed the run uses (the request's, or one chosen at submission).
    pub seed: u64,
    pub cancel_requested: bool,
    pub created_at: String,
    pub started_at: Option<String>,
    pub finished_at: Option<String>,
    pub error: Option<String>,
    /// Who submitted it (null: submitted while accounts were off).
    pub owner: Option<String>,
}

#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct Submitted {
    #[schema(format = Uuid)]
    pub id: String,
    pub status: &'static str,
}

#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
#[serde(deny_unknown_fields)]
pub struct ListQuery {
    /// Only jobs with this status.
    pub status: Option<JobStatus>,
    /// Only the jobs this user submitted.
    pub owner: Option<String>,
    /// At most this many (default 100, at most 1000).
    pub limit: Option<i64>,
    #[param(schema_with = super::openapi::params::uuid_cursor)]
    pub cursor: Option<String>,
}

pub fn router() -> Router<AppState> {
    Router::new()
        .route("/api/jobs", get(list_jobs).post(create_job))
        .route("/api/jobs/{id}", get(get_job).delete(delete_job))
        .route("/api/jobs/{id}/cancel", post(cancel_job))
}

fn meta(row: &JobRow) -> JobMeta {
    JobMeta {
        id: row.uid.clone(),
        kind: row.kind,
        status: row.status,
        progress: row.progress,
        attempt: row.attempt,
        dataset_id: row.dataset_uid.clone(),
        validation_dataset_id: row.validation_dataset_uid.clone(),
        seed: row.seed as u64,
        cancel_requested: row.cancel_requested,
        created_at: row.created_at.clone(),
        started_at: row.started_at.clone(),
        finished_at: row.finished_at.clone(),
        error: row.error.clone(),
        owner: row.owner.clone(),
    }
}

fn view(row: JobRow) -> JobView {
    let parse = |s: &str| serde_json::from_str(s).unwrap_or(Value::String(s.to_owned()));
    JobView {
        meta: meta(&row),
        request: parse(&row.request),
        result: row.result.as_deref().map(|r| JobResult(parse(r))),
    }
}

/// A `JobView` with the stored request and result as the JSON they are stored as (both were
/// written by serde_json): polling a finished job does not rebuild a large result.
#[derive(Serialize)]
struct RawJobView<'a> {
    #[serde(flatten)]
    meta: JobMeta,
    request: &'a RawValue,
    result: Option<&'a RawValue>,
}

fn raw_body(row: &JobRow) -> ApiResult<Bytes> {
    let view = RawJobView {
        meta: meta(row),
        request: stored_json(&row.uid, &row.request)?,
        result: row
            .result
            .as_deref()
            .map(|r| stored_json(&row.uid, r))
            .transpose()?,
    };
    Ok(serde_json::to_vec(&view)
        .map_err(anyhow::Error::from)?
        .into())
}

fn stored_json<'a>(id: &str, s: &'a str) -> ApiResult<&'a RawValue> {
    serde_json::from_str(s)
        .map_err(|e| anyhow::anyhow!("job {id}: its stored JSON is unreadable: {e}").into())
}

fn json_response(body: Bytes) -> Response {
    ([(header::CONTENT_TYPE, "application/json")], body).into_response()
}

/// How long a submission's checks wait for a compute slot: a submission is not a computation
/// the caller asked for, and the queue exists to absorb bursts, so it is not refused at once.
const SUBMIT_PATIENCE: std::time::Duration = std::time::Duration::from_secs(10);

/// Largest seed chosen by the server: exact in JSON's doubles.
const MAX_AUTO_SEED: u64 = (1 << 53) - 1;

#[utoipa::path(post, path = "/api/jobs", tag = "jobs",
    request_body = crate::job::request::JobRequestBody,
    responses((status = 202, description = "queued", body = Submitted,
            headers(("location" = String, description = "/api/jobs/{id}"))),
        (status = 403, description = "an operator names another owner's dataset"),
        (status = 404, description = "`dataset_id`, `validation_dataset_id` or `robot` names nothing"),
        (status = 422, description = "a field is wrong (e.g. a parameter the robot has not, or `params` with `model`), the data do not fit the robot, or the job is above --max-job-cost"),
        (status = 429, description = "the queue is full (--max-queued), or the caller's share of it (--max-queued-per-user)"),
        (status = 507)))]
pub async fn create_job(
    State(state): State<AppState>,
    Extension(who): Extension<Identity>,
    body: Result<ApiJson<JobRequest>, ApiError>,
) -> ApiResult<Response> {
    let ApiJson(mut req) = body.map_err(|e| match e {
        ApiError::Unprocessable(m) => ApiError::Unprocessable(crate::job::request::refusal(&m)),
        e => e,
    })?;
    let seed = match req.spec.seed {
        Some(s) => s,
        None => {
            let s = rand::thread_rng().gen_range(0..=MAX_AUTO_SEED);
            req.spec.seed = Some(s);
            s
        }
    };
    let dataset_id = dataset_row(&state, &who, "dataset_id", req.dataset_id).await?;
    let validation_dataset_id = match req.validation_dataset_id {
        Some(v) => Some(dataset_row(&state, &who, "validation_dataset_id", v).await?),
        None => None,
    };
    let gone = |uid| ApiError::not_found(format!("no dataset with id {uid}"));
    let csv = db::datasets::source(&state.pool, dataset_id)
        .await?
        .ok_or_else(|| gone(req.dataset_id))?;
    let validation_csv = match (validation_dataset_id, req.validation_dataset_id) {
        (Some(v), Some(uid)) => Some(
            db::datasets::source(&state.pool, v)
                .await?
                .ok_or_else(|| gone(uid))?,
        ),
        _ => None,
    };
    let robot = robots::resolve(&state.pool, req.spec.robot.as_ref()).await?;
    let robot_json = serde_json::to_string(&robot.to_spec()).map_err(anyhow::Error::from)?;
    let spec = req.spec.clone();
    let max_cost = state.config.max_job_cost;
    let quick = crate::job::prepare::quick_to_parse(&csv, validation_csv.as_ref());
    let check = move || {
        crate::job::prepare::prepare_job(&spec, robot, &csv, validation_csv.as_ref())
            .and_then(|job| job.check_cost(max_cost))
            .map(|_| ())
    };
    // Small inputs are checked at once on a blocking thread at normal priority (milliseconds,
    // see `QUICK_PARSE_BYTES`); large ones take a slot of the low-priority compute pool.
    let checked = if quick {
        tokio::task::spawn_blocking(check)
            .await
            .map_err(|_| anyhow::anyhow!("validating the job failed (the computation panicked)"))?
    } else {
        state
            .compute
            .run_waiting(&who, "validating the job", SUBMIT_PATIENCE, move |_| {
                check()
            })
            .await?
    };
    checked.map_err(|e| ApiError::Unprocessable(e.to_string()))?;

    // The normalised request, not the body as sent (see `JobRequest::to_json`).
    let request_json = serde_json::to_string(&req.to_json()).map_err(anyhow::Error::from)?;
    let new = db::jobs::NewJob {
        kind: JobKind::Calibrate,
        dataset_id: Some(dataset_id),
        validation_dataset_id,
        request: &request_json,
        robot: &robot_json,
        seed: seed as i64,
        owner: who.name(),
    };
    enqueue(&state, new).await
}

/// Stores a job (unless the database is over its quota or the queue is full) and wakes a
/// worker: 202 with the job's `Location` and `{id, status}`. Calibrations and plan jobs.
pub(super) async fn enqueue(state: &AppState, new: db::jobs::NewJob<'_>) -> ApiResult<Response> {
    let size = (new.request.len() + new.robot.len()) as u64;
    if let Some(msg) =
        db::storage::over_quota(&state.pool, size, state.config.max_db_bytes()).await?
    {
        return Err(ApiError::InsufficientStorage(msg));
    }
    let quota = state.config.queue_quota();
    let uid = match db::jobs::insert(&state.pool, new, quota).await? {
        db::jobs::Submitted::Queued(_, uid) => uid,
        db::jobs::Submitted::QueueFull => {
            return Err(ApiError::TooManyRequests(format!(
                "the queue is full ({} jobs waiting); retry later",
                quota.total
            )));
        }
        db::jobs::Submitted::UserQuotaFull => {
            return Err(ApiError::TooManyRequests(format!(
                "you already have {} jobs waiting, your share of the queue \
                 (--max-queued-per-user); retry once some have started",
                quota.per_user
            )));
        }
        db::jobs::Submitted::DatasetGone => {
            return Err(ApiError::unprocessable("the dataset was deleted meanwhile"));
        }
    };
    state.queue.notify.notify_one();
    let location = format!("/api/jobs/{uid}");
    let body = Submitted {
        id: uid,
        status: "queued",
    };
    Ok((
        StatusCode::ACCEPTED,
        [(header::LOCATION, location)],
        ApiJson(body),
    )
        .into_response())
}

#[utoipa::path(get, path = "/api/jobs", tag = "jobs", params(ListQuery),
    responses((status = 200, body = [JobView],
        headers(("next-cursor" = String, description = "the cursor of the next page, when there is one"))),
        (status = 400)))]
pub async fn list_jobs(
    State(state): State<AppState>,
    q: Result<Query<ListQuery>, axum::extract::rejection::QueryRejection>,
) -> ApiResult<Response> {
    let Query(q) = q?;
    let limit = page::limit(q.limit);
    let before = page::uid_cursor(q.cursor.as_deref())?;
    let owner = q.owner.as_deref().map(str::trim).filter(|o| !o.is_empty());
    let rows =
        db::jobs::list_page(&state.pool, q.status, owner, before.as_deref(), limit + 1).await?;
    Ok(page::respond(rows, limit, |r| r.uid.clone(), view))
}

/// The stored job as a `JobView` body.
async fn job_body(state: &AppState, uid: &str) -> ApiResult<Bytes> {
    let row = db::jobs::get_by_uid(&state.pool, uid)
        .await?
        .ok_or_else(|| ApiError::not_found(format!("no job with id {uid}")))?;
    raw_body(&row)
}

/// The row id of the job a path names by its public id, and that id as stored; 404 when none
/// has it.
pub(super) async fn row_id(state: &AppState, raw: &str) -> ApiResult<(i64, String)> {
    let uid = parse_id("job", raw)?;
    match db::jobs::id_of(&state.pool, &uid).await? {
        Some(id) => Ok((id, uid)),
        None => Err(ApiError::not_found(format!("no job with id {uid}"))),
    }
}

/// The row id of a dataset a job request names (422 when none has that id).
/// The row id of the dataset a job names in `field`; an operator may queue jobs only on its
/// own datasets (a queued job keeps its dataset from being deleted) and on those made while
/// accounts were off (they have no owner to pin them against), admins on any.
async fn dataset_row(
    state: &AppState,
    who: &Identity,
    field: &str,
    uid: uuid::Uuid,
) -> ApiResult<i64> {
    let missing = || ApiError::not_found(format!("{field}: no dataset with id {uid}"));
    let id = db::datasets::id_of(&state.pool, &uid.to_string())
        .await?
        .ok_or_else(missing)?;
    if !who.may_change(None) {
        let row = db::datasets::get(&state.pool, id)
            .await?
            .ok_or_else(missing)?;
        if row.owner.is_none() {
            return Ok(id);
        }
        super::middleware::access::check_owner_to(
            who,
            &format!("{field} {uid}"),
            row.owner.as_deref(),
            "queue jobs only on its own datasets",
        )?;
    }
    Ok(id)
}

#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
#[serde(deny_unknown_fields)]
pub struct WaitQuery {
    /// Seconds to wait for the job to end before answering (0 to 30; default 0, at once). The
    /// answer is the job as it is then, ended or not: one request instead of a polling loop.
    #[param(minimum = 0, maximum = 30)]
    pub wait: Option<f64>,
}

/// Longest `wait`, in seconds.
pub const MAX_WAIT_SECS: f64 = 30.0;
/// How often a waiting request reads the job again when no write of this process woke it
/// (the job may run on another node of a shared PostgreSQL database).
const WAIT_BACKSTOP: std::time::Duration = std::time::Duration::from_millis(50);

#[utoipa::path(get, path = "/api/jobs/{id}", tag = "jobs", params(WaitQuery),
    responses((status = 200, body = JobView), (status = 400), (status = 404)))]
pub async fn get_job(
    State(state): State<AppState>,
    Path(raw): Path<String>,
    q: Result<Query<WaitQuery>, axum::extract::rejection::QueryRejection>,
) -> ApiResult<Response> {
    let Query(q) = q?;
    let uid = parse_id("job", &raw)?;
    let wait = match q.wait {
        None => 0.0,
        Some(w) if (0.0..=MAX_WAIT_SECS).contains(&w) => w,
        Some(w) => {
            return Err(ApiError::BadRequest(format!(
                "wait: {w} is not 0 to {MAX_WAIT_SECS} seconds"
            )));
        }
    };
    // Within the request timeout, with a second to answer in.
    let most = state.config.request_timeout_secs.saturating_sub(1) as f64;
    let deadline = tokio::time::Instant::now() + std::time::Duration::from_secs_f64(wait.min(most));
    let id = job_row_id(&state, &uid).await?;
    loop {
        // Woken by a write to this job (or one of no known job), not by every job's.
        let [own, any] = db::jobs::next_write(id);
        tokio::pin!(own, any);
        own.as_mut().enable();
        any.as_mut().enable();
        let body = job_view(&state, &uid, id).await?;
        let now = tokio::time::Instant::now();
        if now >= deadline || has_ended(&body) {
            return Ok(json_response(body));
        }
        tokio::select! {
            _ = own => {}
            _ = any => {}
            _ = tokio::time::sleep(WAIT_BACKSTOP.min(deadline - now)) => {}
        }
    }
}

/// The row id of job `uid`: kept with its cached view, else read (404 when there is none).
async fn job_row_id(state: &AppState, uid: &str) -> ApiResult<i64> {
    if let Some(id) = state.job_views.id_of(uid) {
        return Ok(id);
    }
    db::jobs::id_of(&state.pool, uid)
        .await?
        .ok_or_else(|| ApiError::not_found(format!("no job with id {uid}")))
}

/// The view of job `uid` (row `id`), from the cache when no write to it came since it was made.
async fn job_view(state: &AppState, uid: &str, id: i64) -> ApiResult<Bytes> {
    // The version is read before the row (see `job_views`).
    let version = db::jobs::version(id);
    let now = std::time::Instant::now();
    if let Some(body) = state.job_views.get(uid, version, now) {
        return Ok(body);
    }
    let body = job_body(state, uid).await?;
    state
        .job_views
        .put(uid.to_owned(), id, version, now, body.clone());
    Ok(body)
}

/// Whether a rendered view is of a job that has ended (succeeded, failed or cancelled).
fn has_ended(body: &[u8]) -> bool {
    #[derive(Deserialize)]
    struct Status {
        status: JobStatus,
    }
    serde_json::from_slice::<Status>(body).is_ok_and(|s| s.status.has_ended())
}

/// An operator may cancel or delete only its own jobs (a missing job is left to the caller's 404).
async fn check_job_owner(state: &AppState, who: &Identity, id: i64) -> ApiResult<()> {
    if who.may_change(None) {
        return Ok(());
    }
    match db::jobs::get(&state.pool, id).await? {
        Some(row) => super::middleware::access::check_owner(
            who,
            &format!("job {}", row.uid),
            row.owner.as_deref(),
        ),
        None => Ok(()),
    }
}

#[utoipa::path(post, path = "/api/jobs/{id}/cancel", tag = "jobs",
    responses((status = 200, body = JobView), (status = 403), (status = 404), (status = 409)))]
pub async fn cancel_job(
    State(state): State<AppState>,
    Extension(who): Extension<Identity>,
    Path(raw): Path<String>,
) -> ApiResult<Response> {
    let (id, uid) = row_id(&state, &raw).await?;
    check_job_owner(&state, &who, id).await?;
    match db::jobs::request_cancel(&state.pool, id).await? {
        db::jobs::Cancel::NotFound => {
            return Err(ApiError::not_found(format!("no job with id {uid}")));
        }
        db::jobs::Cancel::Finished => {
            return Err(ApiError::Conflict(format!(
                "job {uid} has already finished"
            )));
        }
        db::jobs::Cancel::Requested => state.queue.cancel_local(id),
        db::jobs::Cancel::Cancelled => {}
    }
    Ok(json_response(job_body(&state, &uid).await?))
}

#[utoipa::path(delete, path = "/api/jobs/{id}", tag = "jobs",
    responses((status = 204), (status = 403), (status = 404), (status = 409)))]
pub async fn delete_job(
    State(state): State<AppState>,
    Extension(who): Extension<Identity>,
    Path(raw): Path<String>,
) -> ApiResult<StatusCode> {
    let (id, uid) = row_id(&state, &raw).await?;
    check_job_owner(&state, &who, id).await?;
    match db::jobs::delete(&state.pool, id).await? {
        db::jobs::Deleted::Yes => Ok(StatusCode::NO_CONTENT),
        db::jobs::Deleted::NotFound => Err(ApiError::not_found(format!("no job with id {uid}"))),
        db::jobs::Deleted::Active => Err(ApiError::Conflict(format!(
            "job {uid} is queued or running; cancel it first"
        ))),
    }
}
