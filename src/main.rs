//! The `seakeep` command line: `serve`, and the same library calls without HTTP.

mod cli;

use clap::{Parser, Subcommand};

use seakeep::config::{ServeConfig, WorkerConfig};
use seakeep::server::{shutdown_signal, Application};

#[derive(Debug, Parser)]
#[command(
    name = "seakeep",
    version,
    about = "Neural-operator response prediction for moored floating platforms"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the HTTP server (REST API, job workers, predictions).
    Serve(ServeConfig),
    /// Claim and run jobs from a shared store (no HTTP): the other machines of a cluster.
    Worker(WorkerConfig),
    /// Simulate sea states (or a case of the paper) and write a dataset NPZ.
    Simulate(cli::simulate::SimulateArgs),
    /// Line tension histories for a prescribed platform or fairlead motion (CSV/JSON in, CSV/NPZ out).
    Mooring(cli::mooring::MooringArgs),
    /// How much of each response any model of the wave record can predict, for one sea state.
    Ceiling(cli::ceiling::CeilingArgs),
    /// Train a neural operator on a dataset file and write its checkpoint directory.
    Train(cli::train::TrainArgs),
    /// Predict responses for wave records with a checkpoint.
    Predict(cli::predict::PredictArgs),
    /// Train several operator kinds on one dataset file and print the comparison.
    Study(cli::study::StudyArgs),
    /// Measure the simulator's or the operators' speed on this machine, or run the paper's study.
    Bench(cli::bench::BenchArgs),
    /// Replay a record to a server's platform as a live stream and report the error against its truth.
    Stream(cli::stream::StreamArgs),
    /// Write the dashboard's figures (loss curves, prediction against truth) as SVG files.
    Plot(cli::plot::PlotArgs),
}

fn main() -> std::process::ExitCode {
    seakeep::telemetry::init();
    // the same allocator settings for the server and the commands that run libtorch in-process
    seakeep::server::keep_freed_memory();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Serve(config) => serve(config),
        Command::Worker(config) => worker(config),
        Command::Simulate(args) => cli::simulate::run(args),
        Command::Mooring(args) => cli::mooring::run(args),
        Command::Ceiling(args) => cli::ceiling::run(args),
        Command::Train(args) => cli::train::run(args),
        Command::Predict(args) => cli::predict::run(args),
        Command::Study(args) => cli::study::run(args),
        Command::Bench(args) => cli::bench::run(args),
        Command::Plot(args) => cli::plot::run(args),
        Command::Stream(args) => cli::stream::run(args),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("seakeep: {err:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn serve(config: ServeConfig) -> anyhow::Result<()> {
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .thread_name("seakeep-http")
        .build()?;
    runtime.block_on(async move {
        let listener = tokio::net::TcpListener::bind(config.bind)
            .await
            .map_err(|e| anyhow::anyhow!("cannot listen on {}: {e}", config.bind))?;
        let app = Application::build(config, listener).await?;
        tracing::info!(addr = %app.local_addr()?, "seakeep listening");
        app.run_until(shutdown_signal()).await
    })
}

fn worker(config: WorkerConfig) -> anyhow::Result<()> {
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .thread_name("seakeep-worker-io")
        .build()?;
    runtime.block_on(seakeep::jobs::node::run(config, shutdown_signal()))
}
