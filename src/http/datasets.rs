//! `/api/datasets`: upload (multipart field `file` or a `text/csv` body), list, fetch, delete.

use super::AppState;
use super::error::{ApiError, ApiJson, ApiResult, parse_id};
use crate::dataset::parse_csv;
use crate::db;
use axum::Router;
use axum::body::Bytes;
use axum::extract::{DefaultBodyLimit, FromRequest, Multipart, Path, Query, Request, State};
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use serde::{Deserialize, Serialize};

#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct DatasetView {
    pub id: i64,
    pub name: String,
    /// "3d" or "1d".
    pub kind: String,
    pub points: i64,
    pub joints: i64,
    pub created_at: String,
}

impl From<db::datasets::DatasetRow> for DatasetView {
    fn from(r: db::datasets::DatasetRow) -> Self {
        DatasetView {
            id: r.id,
            name: r.name,
            kind: r.kind,
            points: r.points,
            joints: r.joints,
            created_at: r.created_at,
        }
    }
}

#[derive(Debug, Deserialize, utoipa::IntoParams)]
pub struct UploadQuery {
    /// A name for the dataset (default: the file name, else "dataset").
    pub name: Option<String>,
}

/// Every route but the upload; these get the request timeout.
pub fn router() -> Router<AppState> {
    Router::new()
        .route("/api/datasets", get(list_datasets))
        .route(
            "/api/datasets/{id}",
            get(get_dataset).delete(delete_dataset),
        )
        .route("/api/datasets/{id}/csv", get(get_dataset_csv))
}

/// The upload, the only route with a large body limit and without the request timeout.
pub fn upload_router(limit: usize) -> Router<AppState> {
    Router::new().route(
        "/api/datasets",
        post(create_dataset).layer(DefaultBodyLimit::max(limit)),
    )
}

const MEDIA_HELP: &str = "send the CSV as a multipart/form-data field 'file' or as a body with \
     'Content-Type: text/csv'";

#[utoipa::path(post, path = "/api/datasets", tag = "datasets", params(UploadQuery),
    request_body(content_type = "text/csv", content = String,
        description = "the CSV; or multipart/form-data with fields `file` and optional `name`"),
    responses((status = 201, body = DatasetView), (status = 413), (status = 415), (status = 422)))]
pub async fn create_dataset(
    State(state): State<AppState>,
    Query(q): Query<UploadQuery>,
    headers: HeaderMap,
    req: Request,
) -> ApiResult<Response> {
    let ctype = headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("")
        .to_ascii_lowercase();
    let (bytes, name) = if ctype.starts_with("multipart/form-data") {
        let mp = Multipart::from_request(req, &state)
            .await
            .map_err(|r| ApiError::BadRequest(r.body_text()))?;
        read_multipart(mp, q.name, state.config.upload_limit).await?
    } else if ctype.starts_with("text/csv") {
        let bytes = Bytes::from_request(req, &state).await.map_err(|r| {
            if r.status() == StatusCode::PAYLOAD_TOO_LARGE {
                too_large(state.config.upload_limit)
            } else {
                ApiError::BadRequest(r.body_text())
            }
        })?;
        (bytes, q.name)
    } else {
        return Err(ApiError::UnsupportedMediaType(format!(
            "unsupported content type '{ctype}': {MEDIA_HELP}"
        )));
    };
    let name = clean_name(name)?;
    let max_rows = state.config.max_rows;
    let parse_bytes = bytes.clone();
    let data = tokio::task::spawn_blocking(move || parse_csv(&parse_bytes, max_rows))
        .await
        .map_err(|e| anyhow::anyhow!("CSV parser task failed: {e}"))?
        .map_err(ApiError::Csv)?;
    let row = db::datasets::insert(
        &state.pool,
        db::datasets::NewDataset {
            name: &name,
            kind: data.kind.as_str(),
            points: data.points() as i64,
            joints: data.joints as i64,
            csv: &bytes,
        },
    )
    .await?;
    let location = format!("/api/datasets/{}", row.id);
    Ok((
        StatusCode::CREATED,
        [(header::LOCATION, location)],
        ApiJson(DatasetView::from(row)),
    )
        .into_response())
}

fn too_large(limit: usize) -> ApiError {
    ApiError::PayloadTooLarge(format!(
        "the upload is larger than this server's limit of {limit} bytes (--upload-limit)"
    ))
}

fn multipart_error(e: axum::extract::multipart::MultipartError, limit: usize) -> ApiError {
    if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
        too_large(limit)
    } else {
        ApiError::BadRequest(format!("malformed multipart body: {}", e.body_text()))
    }
}

async fn read_multipart(
    mut mp: Multipart,
    mut name: Option<String>,
    limit: usize,
) -> ApiResult<(Bytes, Option<String>)> {
    let mut file = None;
    let mut file_name = None;
    while let Some(field) = mp
        .next_field()
        .await
        .map_err(|e| multipart_error(e, limit))?
    {
        match field.name() {
            Some("file") => {
                file_name = field.file_name().map(str::to_owned);
                file = Some(field.bytes().await.map_err(|e| multipart_error(e, limit))?);
            }
            Some("name") => name = Some(field.text().await.map_err(|e| multipart_error(e, limit))?),
            _ => {}
        }
    }
    let file = file.ok_or_else(|| {
        ApiError::unprocessable(format!(
            "the multipart body has no field 'file': {MEDIA_HELP}"
        ))
    })?;
    Ok((file, name.or(file_name)))
}

fn clean_name(name: Option<String>) -> ApiResult<String> {
    let name = name.as_deref().map(str::trim).unwrap_or("");
    if name.chars().count() > 200 {
        return Err(ApiError::unprocessable(
            "a dataset name may have at most 200 characters",
        ));
    }
    Ok(if name.is_empty() {
        "dataset".into()
    } else {
        name.into()
    })
}

#[utoipa::path(get, path = "/api/datasets", tag = "datasets",
    responses((status = 200, body = [DatasetView])))]
pub async fn list_datasets(State(state): State<AppState>) -> ApiResult<ApiJson<Vec<DatasetView>>> {
    let rows = db::datasets::list(&state.pool).await?;
    Ok(ApiJson(rows.into_iter().map(DatasetView::from).collect()))
}

#[utoipa::path(get, path = "/api/datasets/{id}", tag = "datasets",
    responses((status = 200, body = DatasetView), (status = 404)))]
pub async fn get_dataset(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> ApiResult<ApiJson<DatasetView>> {
    let id = parse_id("dataset", &id)?;
    let row = db::datasets::get(&state.pool, id)
        .await?
        .ok_or_else(|| ApiError::not_found(format!("no dataset with id {id}")))?;
    Ok(ApiJson(row.into()))
}

#[utoipa::path(get, path = "/api/datasets/{id}/csv", tag = "datasets",
    responses((status = 200, content_type = "text/csv", body = String), (status = 404)))]
pub async fn get_dataset_csv(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> ApiResult<Response> {
    let id = parse_id("dataset", &id)?;
    let csv = db::datasets::csv(&state.pool, id)
        .await?
        .ok_or_else(|| ApiError::not_found(format!("no dataset with id {id}")))?;
    Ok(([(header::CONTENT_TYPE, "text/csv")], csv).into_response())
}

#[utoipa::path(delete, path = "/api/datasets/{id}", tag = "datasets",
    responses((status = 204), (status = 404), (status = 409)))]
pub async fn delete_dataset(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> ApiResult<StatusCode> {
    let id = parse_id("dataset", &id)?;
    match db::datasets::delete(&state.pool, id).await? {
        db::datasets::Deleted::Yes => Ok(StatusCode::NO_CONTENT),
        db::datasets::Deleted::NotFound => {
            Err(ApiError::not_found(format!("no dataset with id {id}")))
        }
        db::datasets::Deleted::InUse => Err(ApiError::Conflict(format!(
            "dataset {id} is used by a queued or running job; cancel the job first"
        ))),
    }
}
