//! `/api/datasets`: upload (multipart field `file`, or parts `joints` and `positions`, or a
//! `text/csv` body; query parameters say how to read the file), list, fetch, delete.

use super::AppState;
use super::error::{ApiError, ApiJson, ApiResult, parse_id};
use crate::accounts::Identity;
use crate::dataset::{ConvertedFrom, OptionError, ParseOptions, Source, parse_columns};
use crate::db;
use axum::body::Bytes;
use axum::extract::{DefaultBodyLimit, FromRequest, Multipart, Path, Query, Request, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Extension, Router};
use serde::{Deserialize, Serialize};

#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct DatasetView {
    /// The public id, a UUID (version 7: ids sort by age).
    #[schema(format = Uuid)]
    pub id: String,
    pub name: String,
    /// "3d" or "1d".
    pub kind: String,
    pub points: i64,
    pub joints: i64,
    pub created_at: String,
    /// The units the file was in before it was converted to mm and degrees; null when it was
    /// in mm and degrees.
    pub converted_from: Option<ConvertedFrom>,
    /// The delimiter given at upload (null: detected from the first non-blank line).
    pub delimiter: Option<String>,
    /// The column names given for a file without a header (null: the file has a header).
    pub columns: Option<Vec<String>>,
    /// True for a joints file paired with a positions file.
    pub paired: bool,
    /// The targets (reflectors) the rows measured, in order: one label for a single target;
    /// with several, target k's offset is `tool{k}_x, tool{k}_y, tool{k}_z` (k >= 2).
    pub targets: Vec<String>,
    /// Who uploaded it (null: uploaded while accounts were off).
    pub owner: Option<String>,
}

impl From<db::datasets::DatasetRow> for DatasetView {
    fn from(r: db::datasets::DatasetRow) -> Self {
        let converted_from = ParseOptions {
            length_unit: r.length_unit.parse().unwrap_or_default(),
            angle_unit: r.angle_unit.parse().unwrap_or_default(),
            ..ParseOptions::default()
        }
        .converted_from();
        DatasetView {
            id: r.uid,
            name: r.name,
            kind: r.kind,
            points: r.points,
            joints: r.joints,
            created_at: r.created_at,
            converted_from,
            delimiter: r.delimiter,
            columns: r.columns.map(|c| c.split(',').map(str::to_owned).collect()),
            paired: r.paired,
            targets: r
                .targets
                .and_then(|t| serde_json::from_str(&t).ok())
                .unwrap_or_else(|| vec!["1".to_string()]),
            owner: r.owner,
        }
    }
}

/// The multipart form of an upload.
#[derive(Default, utoipa::ToSchema)]
pub struct UploadForm {
    /// One CSV file (kincal's columns, or named by `columns`).
    #[schema(value_type = Option<String>, format = Binary)]
    file: Option<Bytes>,
    /// A joints file, paired row by row with `positions`.
    #[schema(value_type = Option<String>, format = Binary)]
    joints: Option<Bytes>,
    /// A positions file (repeat the field for each target, in order).
    #[schema(value_type = Option<String>, format = Binary)]
    positions: Vec<Bytes>,
    /// A name for the dataset.
    name: Option<String>,
}

#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
#[serde(deny_unknown_fields)]
pub struct UploadQuery {
    /// A name for the dataset (default: the file name, else "dataset").
    pub name: Option<String>,
    /// Unit of x, y, z or r in the file: mm (default), m or in; converted to mm.
    #[param(schema_with = super::openapi::params::length_unit)]
    pub length_unit: Option<String>,
    /// Unit of the joint readings: deg (default) or rad; converted to degrees.
    #[param(schema_with = super::openapi::params::angle_unit)]
    pub angle_unit: Option<String>,
    /// comma, semicolon, tab or whitespace (default: detected from the first non-blank line).
    #[param(schema_with = super::openapi::params::delimiter)]
    pub delimiter: Option<String>,
    /// Column names of a file without a header, e.g. `q1,q2,q3,q4,q5,q6,x,y,z,-,-,-`
    /// (`-` skips a column).
    pub columns: Option<String>,
}

impl UploadQuery {
    fn options(&self) -> ApiResult<ParseOptions> {
        let bad = |what: &str, e: OptionError| ApiError::Unprocessable(format!("{what}: {e}"));
        let mut o = ParseOptions::default();
        if let Some(u) = &self.length_unit {
            o.length_unit = u.parse().map_err(|e| bad("length_unit", e))?;
        }
        if let Some(u) = &self.angle_unit {
            o.angle_unit = u.parse().map_err(|e| bad("angle_unit", e))?;
        }
        if let Some(d) = self.delimiter.as_deref() {
            o.delimiter = Some(d.parse().map_err(|e| bad("delimiter", e))?);
        }
        if let Some(c) = self.columns.as_deref().filter(|c| !c.trim().is_empty()) {
            o.columns = Some(parse_columns(c).map_err(|e| bad("columns", e))?);
        }
        Ok(o)
    }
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

const MEDIA_HELP: &str = "send the CSV as a multipart/form-data field 'file' (or two fields \
     'joints' and 'positions' for a pair of files; one 'positions' field per target when several \
     reflectors were measured at every pose) or as a body with 'Content-Type: text/csv'";

/// What an upload carried: one file, or a joints file and positions files (one per target).
struct Upload {
    data: Bytes,
    positions: Vec<Bytes>,
    name: Option<String>,
}

#[utoipa::path(post, path = "/api/datasets", tag = "datasets", params(UploadQuery),
    request_body(content((String = "text/csv"), (UploadForm = "multipart/form-data")),
        description = "the CSV; or multipart/form-data with a field `file` (or fields `joints` \
            and `positions`, paired row by row; one `positions` field per target, in order, \
            for several reflectors) and optional `name`"),
    responses((status = 201, body = DatasetView,
            headers(("location" = String, description = "/api/datasets/{id}"))),
        (status = 413, description = "the upload is larger than --upload-limit"),
        (status = 415, description = "neither text/csv nor multipart/form-data"),
        (status = 422, description = "a row or cell is wrong: the body names the file, line and column"),
        (status = 507)))]
pub async fn create_dataset(
    State(state): State<AppState>,
    Extension(who): Extension<Identity>,
    q: Result<Query<UploadQuery>, axum::extract::rejection::QueryRejection>,
    headers: HeaderMap,
    req: Request,
) -> ApiResult<Response> {
    super::refuse_declared_length(&headers, state.config.upload_limit, "(--upload-limit)")?;
    let Query(q) = q?;
    let opts = q.options()?;
    let up = read_upload(&state, &headers, q.name, req).await?;
    let name = clean_name(up.name)?;
    let max_rows = state.config.max_rows;
    let source = Source {
        data: up.data.to_vec(),
        positions: up.positions.iter().map(|p| p.to_vec()).collect(),
        options: opts.clone(),
    };
    let positions = source.positions.clone();
    let data = state
        .compute
        .run(&who, "the CSV parser", move |_| source.parse(max_rows))
        .await?
        .map_err(ApiError::Csv)?;
    let size = (up.data.len() + up.positions.iter().map(|p| p.len()).sum::<usize>()) as u64;
    if let Some(msg) =
        db::storage::over_quota(&state.pool, size, state.config.max_db_bytes()).await?
    {
        return Err(ApiError::InsufficientStorage(msg));
    }
    let max_datasets = state.config.max_datasets;
    let row = db::datasets::insert_with(
        &state.pool,
        db::datasets::NewDataset {
            name: &name,
            kind: data.kind.as_str(),
            points: data.points() as i64,
            joints: data.joints as i64,
            csv: &up.data,
            owner: who.name(),
        },
        &positions,
        &opts,
        &data.target_labels(),
        max_datasets,
    )
    .await?
    .ok_or_else(|| {
        ApiError::InsufficientStorage(format!(
            "this server already holds {max_datasets} datasets, its limit (--max-datasets); \
             nothing was stored. Delete datasets you no longer need to make room"
        ))
    })?;
    let location = format!("/api/datasets/{}", row.uid);
    Ok((
        StatusCode::CREATED,
        [(header::LOCATION, location)],
        ApiJson(DatasetView::from(row)),
    )
        .into_response())
}

/// The upload's files, by its content type: a CSV body, or a multipart form.
async fn read_upload(
    state: &AppState,
    headers: &HeaderMap,
    name: Option<String>,
    req: Request,
) -> ApiResult<Upload> {
    let ctype = headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("")
        .to_ascii_lowercase();
    if ctype.starts_with("multipart/form-data") {
        let mp = Multipart::from_request(req, state)
            .await
            .map_err(|r| ApiError::BadRequest(r.body_text()))?;
        read_multipart(mp, name, state.config.upload_limit).await
    } else if ctype.starts_with("text/csv") {
        let bytes = Bytes::from_request(req, state).await.map_err(|r| {
            if r.status() == StatusCode::PAYLOAD_TOO_LARGE {
                too_large(state.config.upload_limit)
            } else {
                ApiError::BadRequest(r.body_text())
            }
        })?;
        Ok(Upload {
            data: bytes,
            positions: Vec::new(),
            name,
        })
    } else {
        Err(ApiError::UnsupportedMediaType(format!(
            "unsupported content type '{ctype}': {MEDIA_HELP}"
        )))
    }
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
    name: Option<String>,
    limit: usize,
) -> ApiResult<Upload> {
    let mut form = UploadForm {
        name,
        ..UploadForm::default()
    };
    let mut file_name = None;
    while let Some(field) = mp
        .next_field()
        .await
        .map_err(|e| multipart_error(e, limit))?
    {
        let slot = match field.name() {
            Some("file") => &mut form.file,
            Some("joints") => &mut form.joints,
            Some("positions") => {
                if form.positions.len() >= crate::calib::kinematics::MAX_TARGETS {
                    return Err(ApiError::unprocessable(format!(
                        "more than {} 'positions' fields: at most {} targets are accepted",
                        crate::calib::kinematics::MAX_TARGETS,
                        crate::calib::kinematics::MAX_TARGETS
                    )));
                }
                form.positions
                    .push(field.bytes().await.map_err(|e| multipart_error(e, limit))?);
                continue;
            }
            Some("name") => {
                form.name = Some(field.text().await.map_err(|e| multipart_error(e, limit))?);
                continue;
            }
            other => {
                let shown: String = other.unwrap_or("").chars().take(40).collect();
                return Err(ApiError::unprocessable(format!(
                    "unknown form field '{}': use file, or joints and positions, and name",
                    shown.escape_debug()
                )));
            }
        };
        if file_name.is_none() || field.name() == Some("joints") {
            file_name = field.file_name().map(str::to_owned);
        }
        *slot = Some(field.bytes().await.map_err(|e| multipart_error(e, limit))?);
    }
    form.name = form.name.or(file_name);
    form.try_into()
}

/// The files of a form: `file` alone, or `joints` and `positions`.
impl TryFrom<UploadForm> for Upload {
    type Error = ApiError;

    fn try_from(form: UploadForm) -> ApiResult<Upload> {
        let (data, positions) = match (form.file, form.joints, form.positions.is_empty()) {
            (Some(f), None, true) => (f, Vec::new()),
            (None, Some(j), false) => (j, form.positions),
            (Some(_), _, _) => {
                return Err(ApiError::unprocessable(
                    "give either a field 'file' or the two fields 'joints' and 'positions', not both",
                ));
            }
            (None, Some(_), true) => {
                return Err(ApiError::unprocessable(
                    "the field 'joints' needs a field 'positions' with the measured positions, row by row",
                ));
            }
            (None, None, false) => {
                return Err(ApiError::unprocessable(
                    "the field 'positions' needs a field 'joints' with the joint readings, row by row",
                ));
            }
            (None, None, true) => {
                return Err(ApiError::unprocessable(format!(
                    "the multipart body has no field 'file': {MEDIA_HELP}"
                )));
            }
        };
        Ok(Upload {
            data,
            positions,
            name: form.name,
        })
    }
}

/// The name stored: control and bidi characters removed; 422 for NUL or a name too long.
fn clean_name(name: Option<String>) -> ApiResult<String> {
    crate::dataset::text::clean_name(name.as_deref().unwrap_or(""), "dataset")
        .map_err(|e| ApiError::unprocessable(e.to_string()))
}

#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
#[serde(deny_unknown_fields)]
pub struct PageQuery {
    /// Only the datasets this user uploaded.
    pub owner: Option<String>,
    /// At most this many (default 100, at most 1000).
    pub limit: Option<i64>,
    #[param(schema_with = super::openapi::params::uuid_cursor)]
    pub cursor: Option<String>,
}

#[utoipa::path(get, path = "/api/datasets", tag = "datasets", params(PageQuery),
    responses((status = 200, body = [DatasetView],
        headers(("next-cursor" = String, description = "the cursor of the next page, when there is one"))),
        (status = 400)))]
pub async fn list_datasets(
    State(state): State<AppState>,
    q: Result<Query<PageQuery>, axum::extract::rejection::QueryRejection>,
) -> ApiResult<Response> {
    let Query(q) = q?;
    let limit = super::page::limit(q.limit);
    let before = super::page::uid_cursor(q.cursor.as_deref())?;
    let owner = q.owner.as_deref().map(str::trim).filter(|o| !o.is_empty());
    let rows = db::datasets::list_page(&state.pool, owner, before.as_deref(), limit + 1).await?;
    Ok(super::page::respond(
        rows,
        limit,
        |r| r.uid.clone(),
        DatasetView::from,
    ))
}

#[utoipa::path(get, path = "/api/datasets/{id}", tag = "datasets",
    responses((status = 200, body = DatasetView), (status = 404)))]
pub async fn get_dataset(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> ApiResult<ApiJson<DatasetView>> {
    let (id, uid) = row_id(&state, &id).await?;
    let row = db::datasets::get(&state.pool, id)
        .await?
        .ok_or_else(|| ApiError::not_found(format!("no dataset with id {uid}")))?;
    Ok(ApiJson(row.into()))
}

/// The dataset in kincal's own format: the bytes that were sent when they were in it, else
/// the converted rows (mm, degrees, a header, commas).
#[utoipa::path(get, path = "/api/datasets/{id}/csv", tag = "datasets",
    responses((status = 200, content_type = "text/csv", body = String), (status = 404)))]
pub async fn get_dataset_csv(
    State(state): State<AppState>,
    Extension(who): Extension<Identity>,
    Path(id): Path<String>,
) -> ApiResult<Response> {
    let (id, uid) = row_id(&state, &id).await?;
    let missing = || ApiError::not_found(format!("no dataset with id {uid}"));
    let name = db::datasets::get(&state.pool, id)
        .await?
        .ok_or_else(missing)?
        .name;
    let source = db::datasets::source(&state.pool, id)
        .await?
        .ok_or_else(missing)?;
    // The bytes as sent, unless a cell would run in a spreadsheet: then the converted rows,
    // whose labels are quoted (uploads keep what was sent; downloads neutralise).
    let as_sent = source.positions.is_empty()
        && source.options.is_default()
        && !crate::dataset::text::has_formula_cell(&String::from_utf8_lossy(&source.data));
    let csv = if as_sent {
        source.data
    } else {
        state
            .compute
            .run(&who, "the CSV conversion", move |_| {
                source.parse(usize::MAX).map(|d| d.to_csv())
            })
            .await?
            .map_err(ApiError::Csv)?
            .into_bytes()
    };
    let disposition =
        super::middleware::protect::attachment(&name, &format!("dataset-{uid}"), "csv");
    Ok((
        [
            (header::CONTENT_TYPE, HeaderValue::from_static("text/csv")),
            (header::CONTENT_DISPOSITION, disposition),
        ],
        csv,
    )
        .into_response())
}

#[utoipa::path(delete, path = "/api/datasets/{id}", tag = "datasets",
    responses((status = 204), (status = 403), (status = 404), (status = 409)))]
pub async fn delete_dataset(
    State(state): State<AppState>,
    Extension(who): Extension<Identity>,
    Path(id): Path<String>,
) -> ApiResult<StatusCode> {
    let (id, uid) = row_id(&state, &id).await?;
    // Only an operator's delete needs the owner (a missing dataset is left to the 404 below).
    if !who.may_change(None)
        && let Some(row) = db::datasets::get(&state.pool, id).await?
    {
        super::middleware::access::check_owner(
            &who,
            &format!("dataset {uid}"),
            row.owner.as_deref(),
        )?;
    }
    match db::datasets::delete(&state.pool, id).await? {
        db::datasets::Deleted::Yes => Ok(StatusCode::NO_CONTENT),
        db::datasets::Deleted::NotFound => {
            Err(ApiError::not_found(format!("no dataset with id {uid}")))
        }
        db::datasets::Deleted::InUse => Err(ApiError::Conflict(format!(
            "dataset {uid} is used by a queued or running job; cancel the job first"
        ))),
    }
}

/// The row id of the dataset a path names by its public id, and that id as stored; 404 when
/// none has it.
async fn row_id(state: &AppState, raw: &str) -> ApiResult<(i64, String)> {
    let uid = parse_id("dataset", raw)?;
    match db::datasets::id_of(&state.pool, &uid).await? {
        Some(id) => Ok((id, uid)),
        None => Err(ApiError::not_found(format!("no dataset with id {uid}"))),
    }
}
