//! The OpenAPI document: utoipa derives it from the handlers and types, `contract` completes it.

pub mod contract;
pub mod params;
pub mod rules;

use crate::http::{
    AppState, audit, datasets, health, jobs, metrics, models, plans, results, robots, users,
};
use axum::Router;
use axum::routing::get;
use serde_json::Value;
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
        results::predict_points,
        results::validate_job,
        results::job_report,
        results::joint_residuals,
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
        results::report_css,
        metrics::metrics,
    ),
    components(schemas(
        robots::RobotSummary,
        robots::RobotView,
        crate::http::model_view::ModelView,
        crate::http::model_view::FrozenParam,
        models::ModelsRequest,
        models::ModelsView,
        datasets::DatasetView,
        datasets::UploadForm,
        crate::dataset::ConvertedFrom,
        jobs::JobView,
        jobs::JobResult,
        crate::db::jobs::JobKind,
        crate::db::jobs::JobStatus,
        jobs::Submitted,
        results::CorrectRequest,
        results::PredictRequest,
        results::ValidateRequest,
        users::Me,
        users::UserView,
        users::Issued,
        users::NewUser,
        crate::accounts::Role,
        crate::db::audit::Entry,
        plans::PlanResponse,
        crate::job::plan::PlanRequest,
        crate::docs::plan::PlanDoc,
        ErrorBody,
        crate::docs::ResultDoc,
        crate::docs::Stage2Doc,
        crate::docs::Stage1Doc,
        crate::docs::ValidationDoc,
        crate::docs::CalibratedRobot,
        crate::docs::DhTableDoc,
        crate::docs::PulsesDoc,
        crate::docs::CorrectionDoc,
        crate::docs::PredictionDoc,
        crate::docs::residuals::JointResidualsDoc,
        crate::docs::residuals::ResidualPoints,
        health::Health,
        crate::job::request::JobRequestBody,
        crate::job::spec::RobotRef,
        crate::job::spec::Stage,
        crate::job::spec::ModelChoice,
        crate::calib::solve::SolverKind,
        crate::calib::params::Scenario,
        crate::calib::objective::Objective,
        crate::calib::stage1::StartsFrom,
        crate::calib::robots::RobotSpec,
        crate::calib::robots::DhRowSpec,
        crate::calib::robots::ToolSpec,
        crate::calib::robots::TargetSpec,
        crate::job::post::ExportFormat,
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
    /// What is wrong and where, in words a person can act on.
    pub error: String,
    /// A CSV error: the file (multipart field) it is in.
    pub file: Option<String>,
    /// A CSV error: the 1-based line.
    pub line: Option<u64>,
    /// A CSV error: the 1-based column.
    pub column: Option<u64>,
}

/// The document as served: utoipa's, completed by `contract` with the statuses every
/// operation can return and the links from each create operation.
pub fn document() -> Value {
    let mut doc = serde_json::to_value(ApiDoc::openapi()).expect("OpenAPI document serialises");
    contract::complete(&mut doc);
    doc
}

pub fn router() -> Router<AppState> {
    let doc = serde_json::to_string(&document()).expect("OpenAPI document serialises");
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::job::request::JobRequest;
    use serde_json::json;

    fn read(body: &Value) -> Result<JobRequest, serde_json::Error> {
        serde_json::from_value(body.clone())
    }

    #[test]
    fn the_schema_enums_are_the_keywords_the_parser_takes() {
        let doc = serde_json::to_value(<ApiDoc as OpenApi>::openapi()).unwrap();
        let schemas = &doc["components"]["schemas"];
        for (field, schema) in [
            ("stage", "Stage"),
            ("model", "Model"),
            ("solver", "Solver"),
            ("bounds", "Bounds"),
            ("objective", "Objective"),
            ("starts_from", "StartsFrom"),
        ] {
            let prop = &schemas["JobRequest"]["properties"][field];
            assert!(
                prop.to_string()
                    .contains(&format!("#/components/schemas/{schema}")),
                "{field} does not name {schema}: {prop}"
            );
            let words = schemas[schema]["enum"].as_array().unwrap_or_else(|| {
                panic!("{schema} has no enum: {}", schemas[schema]);
            });
            for w in words {
                let mut body = json!({ "dataset_id": "0193b6f2-5c1e-7a41-9d0e-2f6c8b1a4e77", "robot": "HP20D" });
                body[field] = w.clone();
                assert!(read(&body).is_ok(), "{field}: {w} is refused");
            }
            let mut body =
                json!({ "dataset_id": "0193b6f2-5c1e-7a41-9d0e-2f6c8b1a4e77", "robot": "HP20D" });
            body[field] = json!("no-such-word");
            assert!(read(&body).is_err(), "{field}: any word is taken");
        }
    }
}
