//! After a job: `/api/jobs/{id}/export`, `/correct`, `/validate` and `/report`, computed from the
//! stored Stage 2 result and the robot the job was submitted with (see `crate::job::post`).

use super::AppState;
use super::error::{ApiError, ApiJson, ApiResult};
use crate::accounts::Identity;
use crate::calib::Error;
use crate::calib::robots::{Robot, RobotSpec};
use crate::db;
use crate::docs::residuals::{JointResidualsDoc, joint_residuals as joint_residuals_doc};
use crate::docs::{CorrectionDoc, PredictionDoc, ResultDoc, Stage2Doc, ValidationDoc};
use crate::job::post::{self, ExportFormat, TargetSpec};
use axum::extract::{Path, Query, State};
use axum::http::header;
use axum::response::{Html, IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Extension, Router};
use serde::Deserialize;

pub fn router() -> Router<AppState> {
    Router::new()
        .route("/api/jobs/{id}/export", get(export_job))
        .route("/api/jobs/{id}/correct", post(correct_targets))
        .route("/api/jobs/{id}/predict", post(predict_points))
        .route("/api/jobs/{id}/validate", post(validate_job))
        .route("/api/jobs/{id}/report", get(job_report))
        .route("/api/jobs/{id}/joint-residuals", get(joint_residuals))
        .route("/api/report.css", get(report_css))
}

fn run_err(e: Error) -> ApiError {
    match e {
        Error::Refused(m) => ApiError::Unprocessable(m),
        Error::Stopped(_) => ApiError::Conflict("the computation was stopped".into()),
    }
}

/// The job's row and Stage 2 result; 409 until a Stage 2 result exists.
async fn finished_row(state: &AppState, raw: &str) -> ApiResult<(db::jobs::JobRow, Stage2Doc)> {
    let (row_id, id) = super::jobs::row_id(state, raw).await?;
    let row = db::jobs::get(&state.pool, row_id)
        .await?
        .ok_or_else(|| ApiError::not_found(format!("no job with id {id}")))?;
    if row.kind == db::jobs::JobKind::Plan {
        return Err(ApiError::Conflict(format!(
            "job {id} is a pose plan: this needs a succeeded Stage 2 (identify) job"
        )));
    }
    let result: ResultDoc = match (row.status, row.result.as_deref()) {
        (crate::db::jobs::JobStatus::Succeeded, Some(r)) => {
            ResultDoc::from_json(r).map_err(|e| {
                ApiError::Conflict(format!(
                    "job {id}'s stored result cannot be read as a result document: {e}"
                ))
            })?
        }
        (status, _) => {
            return Err(ApiError::Conflict(format!(
                "job {id} is {status}: this needs a succeeded Stage 2 job"
            )));
        }
    };
    let ResultDoc::Identify(result) = result else {
        return Err(ApiError::Conflict(format!(
            "job {id} is a Stage 1 assessment: this needs a Stage 2 (identify) result"
        )));
    };
    Ok((row, *result))
}

/// The job's Stage 2 result and robot; 409 until a Stage 2 result exists.
async fn finished(state: &AppState, raw: &str) -> ApiResult<(Stage2Doc, Robot)> {
    let (row, result) = finished_row(state, raw).await?;
    let robot_json = db::reports::job_robot(&state.pool, row.id)
        .await?
        .unwrap_or_default();
    let spec: RobotSpec = serde_json::from_str(&robot_json).map_err(anyhow::Error::from)?;
    let robot = spec
        .to_robot()
        .map_err(|e| anyhow::anyhow!("stored robot: {e}"))?;
    Ok((result, robot))
}

/// The remaining error of each point with its joint readings, for the GUI's per-joint plots
/// (the report draws the same): the held-out points when the job was validated, else the
/// calibration points.
#[utoipa::path(get, path = "/api/jobs/{id}/joint-residuals", tag = "results",
    responses((status = 200, description = "each point's remaining error and joint readings", body = JointResidualsDoc),
        (status = 404, description = "no such job, or its data was deleted"),
        (status = 409, description = "the job has not succeeded, is a Stage 1 job or a pose plan, or its errors do not pair with the data's rows (rows dropped and no held-out data)")))]
pub async fn joint_residuals(
    State(state): State<AppState>,
    Extension(who): Extension<Identity>,
    Path(id): Path<String>,
) -> ApiResult<ApiJson<JointResidualsDoc>> {
    let (row, result) = finished_row(&state, &id).await?;
    let gone = || ApiError::not_found(format!("the data of job {} was deleted", row.uid));
    let uid = row
        .validation_dataset_uid
        .as_ref()
        .or(row.dataset_uid.as_ref())
        .ok_or_else(gone)?;
    let source = match db::datasets::id_of(&state.pool, uid).await? {
        Some(ds) => db::datasets::source(&state.pool, ds).await?,
        None => None,
    }
    .ok_or_else(gone)?;
    let job = row.uid.clone();
    let doc = state
        .compute
        .run(
            &who,
            "the joint residuals",
            move |_| -> Result<JointResidualsDoc, ApiError> {
                let data = source.parse(usize::MAX).map_err(ApiError::Csv)?;
                joint_residuals_doc(&result, data.joints, &data.q_deg).ok_or_else(|| {
                    ApiError::Conflict(format!(
                        "job {job}'s errors do not pair with its data's rows one to one (rows were dropped and no held-out data was given)"
                    ))
                })
            },
        )
        .await??;
    Ok(ApiJson(doc))
}

#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
#[serde(deny_unknown_fields)]
pub struct ExportQuery {
    /// json (DH table, the default), csv, urdf, or pulses (robots with axis resolutions)
    #[param(value_type = Option<ExportFormat>)]
    pub format: Option<String>,
}

#[utoipa::path(get, path = "/api/jobs/{id}/export", tag = "results", params(ExportQuery),
    responses((status = 200, description = "the calibrated robot in the asked format", content(
            (Object = "application/json"), (String = "text/csv"), (String = "application/xml"))),
        (status = 404), (status = 409, description = "the job has not succeeded (or is a Stage 1 job)"), (status = 422)))]
pub async fn export_job(
    State(state): State<AppState>,
    Extension(who): Extension<Identity>,
    Path(id): Path<String>,
    q: Result<Query<ExportQuery>, axum::extract::rejection::QueryRejection>,
) -> ApiResult<Response> {
    let Query(q) = q?;
    let format = match q.format.as_deref() {
        None => ExportFormat::Json,
        Some(name) => ExportFormat::parse(name).ok_or_else(|| {
            let shown: String = name
                .chars()
                .take(40)
                .collect::<String>()
                .escape_debug()
                .to_string();
            ApiError::BadRequest(format!(
                "format: unknown format \"{shown}\"; use one of json, csv, urdf, pulses"
            ))
        })?,
    };
    let (result, robot) = finished(&state, &id).await?;
    let (mime, body) = state
        .compute
        .run(&who, "the export", move |_| {
            post::export(&result, &robot, format)
        })
        .await?
        .map_err(run_err)?;
    let ext = match format {
        ExportFormat::Csv => "csv",
        ExportFormat::Urdf => "urdf",
        _ => "json",
    };
    let name = format.name();
    let disposition = format!("attachment; filename=\"kincal-job-{id}-{name}.{ext}\"");
    Ok((
        [
            (header::CONTENT_TYPE, mime.to_string()),
            (header::CONTENT_DISPOSITION, disposition),
        ],
        body,
    )
        .into_response())
}

#[derive(Debug, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CorrectRequest {
    /// Each `{"x","y","z"[,"rx","ry","rz"][,"seed":[q..]]}` (mm, degrees) or `{"q":[..]}`.
    #[schema(value_type = Vec<Object>)]
    pub targets: Vec<TargetSpec>,
}

#[utoipa::path(post, path = "/api/jobs/{id}/correct", tag = "results", request_body = CorrectRequest,
    responses((status = 200, description = "joint values to command"), (status = 404), (status = 409), (status = 413), (status = 422), (status = 503)))]
pub async fn correct_targets(
    State(state): State<AppState>,
    Extension(who): Extension<Identity>,
    Path(id): Path<String>,
    ApiJson(body): ApiJson<CorrectRequest>,
) -> ApiResult<ApiJson<CorrectionDoc>> {
    let (result, robot) = finished(&state, &id).await?;
    let max = state.config.max_targets;
    if body.targets.len() > max {
        return Err(ApiError::PayloadTooLarge(format!(
            "targets: {} targets, more than this server's limit of {max} per request (--max-targets); send them in several requests",
            body.targets.len()
        )));
    }
    let out = state
        .compute
        .run(&who, "target correction", move |cancel| {
            post::correct_with(&result, &robot, &body.targets, max, cancel)
        })
        .await?
        .map_err(run_err)?;
    Ok(ApiJson(out))
}

#[derive(Debug, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct PredictRequest {
    /// Rows of joint readings `[q1, .., qn]`, degrees (the controller's, without DH offsets).
    #[schema(min_items = 1, max_items = 10_000)]
    pub joints: Vec<Vec<f64>>,
    /// Add each tool frame's orientation `rx, ry, rz` (degrees, `R = Rz Ry Rx`).
    #[serde(default)]
    pub orientation: bool,
}

/// Where the job's whole calibrated model (geometry, compliance, harmonics) puts the tool for
/// each row of joint readings.
#[utoipa::path(post, path = "/api/jobs/{id}/predict", tag = "results", request_body = PredictRequest,
    responses((status = 200, description = "the tool point (and orientation) of each row", body = PredictionDoc),
        (status = 404, description = "no such job"),
        (status = 409, description = "the job has not succeeded, or is a Stage 1 job or a pose plan"),
        (status = 413, description = "more rows than one request may carry"),
        (status = 422, description = "a row of the wrong length or a reading out of range, named by its row"),
        (status = 503, description = "the server's synchronous computations are all busy")))]
pub async fn predict_points(
    State(state): State<AppState>,
    Extension(who): Extension<Identity>,
    Path(id): Path<String>,
    ApiJson(body): ApiJson<PredictRequest>,
) -> ApiResult<ApiJson<PredictionDoc>> {
    let (result, robot) = finished(&state, &id).await?;
    let max = crate::job::predict::MAX_PREDICT_ROWS;
    if body.joints.len() > max {
        return Err(ApiError::PayloadTooLarge(format!(
            "joints: {} rows, more than the limit of {max} per request; send them in several requests",
            body.joints.len()
        )));
    }
    let out = state
        .compute
        .run(&who, "prediction", move |cancel| {
            let geo = crate::job::predict::model(Some(&result), &robot)?;
            crate::job::predict::predict_with(&geo, &body.joints, body.orientation, max, cancel)
        })
        .await?
        .map_err(run_err)?;
    Ok(ApiJson(out))
}

#[derive(Debug, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ValidateRequest {
    /// The public id (UUID) of the dataset to validate on.
    pub dataset_id: uuid::Uuid,
}

#[utoipa::path(post, path = "/api/jobs/{id}/validate", tag = "results", request_body = ValidateRequest,
    responses((status = 200, description = "nominal and calibrated models on the dataset"), (status = 404), (status = 409), (status = 422)))]
pub async fn validate_job(
    State(state): State<AppState>,
    Extension(who): Extension<Identity>,
    Path(id): Path<String>,
    ApiJson(body): ApiJson<ValidateRequest>,
) -> ApiResult<ApiJson<ValidationDoc>> {
    let (result, robot) = finished(&state, &id).await?;
    let gone = || ApiError::not_found(format!("no dataset with id {}", body.dataset_id));
    let dataset = db::datasets::id_of(&state.pool, &body.dataset_id.to_string())
        .await?
        .ok_or_else(gone)?;
    let csv = db::datasets::source(&state.pool, dataset)
        .await?
        .ok_or_else(gone)?;
    let out = state
        .compute
        .run(
            &who,
            "validation",
            move |_| -> Result<ValidationDoc, ApiError> {
                let data = csv.parse(usize::MAX).map_err(ApiError::Csv)?;
                post::validate(&result, &robot, &data).map_err(run_err)
            },
        )
        .await??;
    Ok(ApiJson(out))
}

/// The report's stylesheet: the report links it, having no inline style (see `protect.rs`).
#[utoipa::path(get, path = "/api/report.css", tag = "results", security(()),
    responses((status = 200, description = "the HTML report's stylesheet", content_type = "text/css", body = String)))]
pub async fn report_css() -> Response {
    (
        [
            (header::CONTENT_TYPE, "text/css; charset=utf-8"),
            (header::CACHE_CONTROL, "public, max-age=3600"),
        ],
        crate::docs::render::html::REPORT_CSS,
    )
        .into_response()
}

#[utoipa::path(get, path = "/api/jobs/{id}/report", tag = "results",
    responses((status = 200, description = "a printable HTML report", content_type = "text/html", body = String), (status = 404)))]
pub async fn job_report(
    State(state): State<AppState>,
    Extension(who): Extension<Identity>,
    Path(id): Path<String>,
) -> ApiResult<Html<String>> {
    let (row_id, id) = super::jobs::row_id(&state, &id).await?;
    let row = db::jobs::get(&state.pool, row_id)
        .await?
        .ok_or_else(|| ApiError::not_found(format!("no job with id {id}")))?;
    if row.kind == db::jobs::JobKind::Plan {
        return Err(ApiError::Conflict(format!(
            "job {id} is a pose plan: its poses are the job's result; a report is made of a calibration"
        )));
    }
    // The verdict reads the errors against the joints: the held-out data's readings when the
    // job was validated, else the calibration data's, read only once there is a result. Gone
    // or unreadable data: no such part.
    let data_uid = row.result.as_ref().and(
        row.validation_dataset_uid
            .as_ref()
            .or(row.dataset_uid.as_ref()),
    );
    let joints_of = match data_uid {
        Some(uid) => match db::datasets::id_of(&state.pool, uid).await? {
            Some(ds) => db::datasets::source(&state.pool, ds).await?,
            None => None,
        },
        None => None,
    };
    let html = state
        .compute
        .run(&who, "the report", move |_| {
            let request =
                serde_json::from_str::<crate::job::request::JobRequest>(&row.request).ok();
            let spec = request.as_ref().map(|r| &r.spec);
            // A result this version cannot read is reported as no result, with the reason.
            let (result, unreadable) = match row.result.as_deref().map(ResultDoc::from_json) {
                Some(Ok(doc)) => (Some(doc), None),
                Some(Err(e)) => (None, Some(format!("the stored result cannot be read: {e}"))),
                None => (None, None),
            };
            let job = crate::docs::render::html::ReportJob {
                id: row.uid.clone(),
                status: row.status.to_string(),
                created_at: Some(row.created_at),
                finished_at: row.finished_at,
                error: row.error.or(unreadable),
                model: spec.and_then(|s| s.model).map(|m| m.as_str().to_string()),
                params: spec.and_then(|s| s.params.clone()),
                joints: report_joints(joints_of, result.as_ref()),
                result,
            };
            crate::docs::render::html::job_report(&job)
        })
        .await?;
    Ok(Html(html))
}

/// The readings of the points whose errors the verdict reads: the validation data's when the
/// result holds a validation, else the calibration data's unless rows were dropped (their
/// errors then cover fewer rows than the file).
fn report_joints(
    source: Option<crate::dataset::Source>,
    result: Option<&ResultDoc>,
) -> Option<crate::docs::render::verdict::PointJoints> {
    let Some(ResultDoc::Identify(d)) = result else {
        return None;
    };
    if d.validation.is_none() && !d.dropped_lines.is_empty() {
        return None;
    }
    let data = source?.parse(usize::MAX).ok()?;
    Some(crate::docs::render::verdict::PointJoints {
        joints: data.joints,
        q_deg: data.q_deg,
    })
}
