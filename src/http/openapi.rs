use super::{AppState, audit, datasets, health, jobs, models, plans, results, robots, users};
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
        users::me,
        users::list_users,
        users::get_user,
        users::add_user,
        users::rotate_user,
        users::revoke_user,
        audit::list_audit,
        plans::create_plan,
        models::build_models,
    ),
    components(schemas(
        robots::RobotSummary,
        robots::RobotView,
        robots::ModelView,
        robots::FrozenParam,
        models::ModelsRequest,
        models::ModelsView,
        datasets::DatasetView,
        crate::dataset::ConvertedFrom,
        jobs::JobView,
        crate::db::jobs::JobStatus,
        jobs::Submitted,
        results::CorrectRequest,
        results::ValidateRequest,
        users::Me,
        users::UserView,
        users::Issued,
        users::NewUser,
        crate::accounts::Role,
        crate::db::audit::Entry,
        plans::PlanResponse,
        crate::planning::PlanRequest,
        crate::planning::PlanDoc,
        ErrorBody,
    )),
    modifiers(&BearerAuth),
    security(("bearer" = []))
)]
pub struct ApiDoc;

/// Every `/api` route but `/healthz` and this document needs `Authorization: Bearer <token>`
/// once the server has an account or a `--token`.
struct BearerAuth;

impl utoipa::Modify for BearerAuth {
    fn modify(&self, openapi: &mut utoipa::openapi::OpenApi) {
        use utoipa::openapi::security::{HttpAuthScheme, HttpBuilder, SecurityScheme};
        let components = openapi.components.get_or_insert_with(Default::default);
        components.add_security_scheme(
            "bearer",
            SecurityScheme::Http(HttpBuilder::new().scheme(HttpAuthScheme::Bearer).build()),
        );
    }
}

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
