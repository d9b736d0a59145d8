use super::{AppState, datasets, health, jobs, plans, results, robots};
use axum::Router;
use axum::routing::get;
use utoipa::OpenApi;

#[derive(OpenApi)]
#[openapi(
    info(
        title = "kincal",
        description = "Kinematic calibration of industrial robots"
    ),
    paths(
        robots::list_robots,
        robots::get_robot,
        robots::create_robot,
        robots::delete_robot,
        datasets::create_dataset,
        datasets::list_datasets,
        datasets::get_dataset,
        datasets::get_dataset_csv,
        datasets::delete_dataset,
        jobs::create_job,
        jobs::list_jobs,
        jobs::get_job,
        jobs::cancel_job,
        jobs::delete_job,
        results::export_job,
        results::correct_targets,
        results::validate_job,
        results::job_report,
        health::health,
        plans::create_plan,
    ),
    components(schemas(
        robots::RobotSummary,
        robots::RobotView,
        robots::ModelView,
        robots::FrozenParam,
        datasets::DatasetView,
        crate::dataset::ConvertedFrom,
        jobs::JobView,
        jobs::Submitted,
        results::CorrectRequest,
        results::ValidateRequest,
        plans::PlanResponse,
        crate::planning::PlanRequest,
        crate::planning::PlanDoc,
        ErrorBody,
    ))
)]
pub struct ApiDoc;

/// Every error response has this body (CSV errors add `file`, `line` and `column`).
#[derive(serde::Serialize, utoipa::ToSchema)]
pub struct ErrorBody {
    pub error: String,
}

pub fn router() -> Router<AppState> {
    let doc = ApiDoc::openapi()
        .to_json()
        .expect("OpenAPI document serialises");
    Router::new().route(
        "/api/openapi.json",
        get(move || async move {
            (
                [(axum::http::header::CONTENT_TYPE, "application/json")],
                doc,
            )
        }),
    )
}
