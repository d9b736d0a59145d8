#![forbid(unsafe_code)]
//! kincal: kinematic calibration of industrial robots from 3D positions or 1D radial distances.

pub mod accounts;
pub mod calib;
pub mod cli;
pub mod config;
pub mod dataset;
pub mod db;
pub mod docs;
pub mod html_report;
pub mod http;
pub mod job_request;
pub mod planning;
pub mod post;
pub mod report;
pub mod report_validation;
pub mod run;
pub mod screen;
pub mod startup;
pub mod worker;
