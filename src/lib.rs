#![forbid(unsafe_code)]
//! kincal: kinematic calibration of industrial robots from 3D positions or 1D radial distances.
//!
//! `calib` is the numerical core (no web or database code); `job` takes one job from request to
//! document for the CLI, the worker and HTTP alike; `docs` are the documents that cross a
//! boundary and their renderings; `dataset` reads files as they come; `db`, `http`, `worker`,
//! `cli` and `accounts` are the edges.

pub mod accounts;
pub mod calib;
pub mod cli;
pub mod config;
pub mod dataset;
pub mod db;
pub mod docs;
pub mod http;
pub mod job;
pub mod startup;
pub mod worker;
