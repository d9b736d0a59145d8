mod auth;
mod datasets;
mod helpers;
mod jobs;
mod misc;
mod proptests;
mod queue;
mod robots;
