#[macro_use]
#[path = "../support/shared_data.rs"]
mod shared_data;

mod audit_bounds;
mod auth;
mod auto;
mod cost;
mod datasets;
mod hardening;
mod help;
mod helpers;
mod jobs;
mod layouts;
mod limits;
mod metrics;
mod misc;
mod models;
mod openapi;
mod outliers;
mod payload;
mod plans;
mod predict;
mod proptests;
mod protect;
mod queue;
mod results;
mod retention;
mod robots;
#[path = "../server/mod.rs"]
mod server;
mod six_d;
