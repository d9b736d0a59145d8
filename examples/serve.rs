//! `kincal serve` as a stand-alone program, for scripts/load.sh until the CLI has `serve`.
use clap::Parser;

#[derive(Parser)]
struct Cli {
    #[command(flatten)]
    args: kincal::config::ServeArgs,
}

fn main() -> anyhow::Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| "kincal=info".into()),
        )
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    tokio::runtime::Runtime::new()?.block_on(kincal::startup::serve(cli.args))
}
