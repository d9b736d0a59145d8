use clap::Parser;
use kincal::cli::{self, Cli, Command};
use std::process::ExitCode;

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| "kincal=info".into()),
        )
        .with_writer(std::io::stderr)
        .init();
    let args = Cli::parse();
    let result = match &args.command {
        Command::Robots { json } => cli::robots_cmd(*json),
        Command::Model {
            robot,
            model,
            calibrate_tool,
            json,
        } => cli::model_cmd(robot, model, *calibrate_tool, *json),
        Command::Simulate(a) => cli::simulate_cmd(a),
        Command::Calibrate(a) => cli::calibrate_cmd(a),
        Command::Export(a) => cli::export_cmd(a),
        Command::Correct(a) => cli::correct_cmd(a),
        Command::Users(c) => cli::users_cmd(c),
        Command::Audit(a) => cli::audit_cmd(a),
        Command::Db(c) => cli::db_cmd(c),
        Command::Plan(a) => cli::plan_cmd(a),
        Command::Serve(a) => tokio::runtime::Runtime::new()
            .map_err(anyhow::Error::from)
            .and_then(|rt| rt.block_on(kincal::startup::serve(a.clone()))),
        Command::Worker(a) => tokio::runtime::Runtime::new()
            .map_err(anyhow::Error::from)
            .and_then(|rt| rt.block_on(kincal::startup::work(a.clone()))),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}
