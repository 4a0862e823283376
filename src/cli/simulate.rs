//! `seakeep simulate`: sea-state parameters or a paper case in, a dataset NPZ out.

use std::path::PathBuf;
use std::sync::atomic::AtomicBool;

use anyhow::Context;

use super::progress::Progress;
use seakeep::dataset::{self, Response};
use seakeep::sea::{
    self, CaseRequest, InitialConditions, MooringModel, SeaStateCount, SimOptions, SimulateRequest,
    SpectrumOptions,
};

#[derive(Debug, clap::Args)]
pub struct SimulateArgs {
    /// Significant wave height, m (with --tz and --samples).
    #[arg(long, requires_all = ["tz", "samples"], conflicts_with = "case")]
    pub hs: Option<f64>,
    /// Zero-crossing period, s.
    #[arg(long)]
    pub tz: Option<f64>,
    /// Records to simulate for the sea state.
    #[arg(long)]
    pub samples: Option<usize>,
    /// Start from rest in calm water ("zero": the sea builds up over the first 20 s of the 200 s) or from a
    /// developed state ("varying": 1,200 s simulated, the last 200 s kept).
    #[arg(long, value_parser = ["zero", "varying"])]
    pub initial: Option<String>,
    /// A case of the paper (1-10): its sea states, counts, splits and held-out test sea state.
    #[arg(long, conflicts_with = "hs")]
    pub case: Option<u8>,
    /// Which response's sizes a case 1 or 6 recipe uses (they differ per response).
    #[arg(long, default_value = "heave")]
    pub response: String,
    /// Shrinks a case's counts (0 < scale <= 1) for quick runs.
    #[arg(long, default_value_t = 1.0)]
    pub scale: f64,
    /// With --case: at least this many validation and test records each, whatever the scale.
    #[arg(long, default_value_t = 0)]
    pub min_eval: usize,
    #[command(flatten)]
    pub spectrum: SpectrumArgs,
    /// Base RNG seed; record i uses a seed derived from (seed, i), whatever the thread count.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    #[command(flatten)]
    pub simulator: SimulatorArgs,
    #[arg(long)]
    pub out: PathBuf,
}

/// The simulator's own flags (threads and the physical model's options), shared by the commands
/// that simulate: `simulate` and `ceiling` (whose figures hold for the model they were measured on).
#[derive(Debug, clap::Args)]
pub struct SimulatorArgs {
    /// Simulation threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Mooring lines: "dynamic" (lumped-mass lines, the default) or "quasi-static" (catenaries).
    #[arg(long, value_parser = ["dynamic", "quasi-static"])]
    pub mooring: Option<String>,
    /// Build-up of the sea from calm water, s (default 20; 0 switches the sea on at t = 0).
    #[arg(long)]
    pub build_up_s: Option<f64>,
    /// All the model's options as JSON, inline or @FILE (the `options` object of the HTTP request:
    /// mooring, build_up_s, warm_up_s, wave_drift_damping, hull_drag, line); --mooring and --build-up-s
    /// override it.
    #[arg(long)]
    pub options: Option<String>,
}

impl SimulatorArgs {
    /// The simulator's options these flags give (`sim_options`).
    pub fn sim_options(&self) -> anyhow::Result<SimOptions> {
        sim_options(
            self.options.as_deref(),
            self.mooring.as_deref(),
            self.build_up_s,
        )
    }

    pub fn threads(&self) -> usize {
        seakeep::config::or_cores(self.threads)
    }
}

/// The wave spectrum's flags, shared by the commands that synthesise a sea.
#[derive(Debug, clap::Args)]
pub struct SpectrumArgs {
    /// JONSWAP peak enhancement; 1 is Pierson-Moskowitz.
    #[arg(long, default_value_t = 3.3)]
    pub gamma: f64,
    /// Use DNV-RP-C205's gamma from Tp/sqrt(Hs) instead of --gamma.
    #[arg(long)]
    pub dnv_gamma: bool,
}

impl SpectrumArgs {
    pub fn options(&self) -> SpectrumOptions {
        SpectrumOptions {
            gamma: self.gamma,
            dnv_gamma: self.dnv_gamma,
        }
    }
}

/// The simulator's options from `--options` (JSON inline or @FILE), then `--mooring` and `--build-up-s`.
fn sim_options(
    json: Option<&str>,
    mooring: Option<&str>,
    build_up_s: Option<f64>,
) -> anyhow::Result<SimOptions> {
    let mut options: SimOptions = match json {
        None => SimOptions::default(),
        Some(text) => {
            let text = match text.strip_prefix('@') {
                Some(path) => std::fs::read_to_string(path)
                    .with_context(|| format!("reading --options file {path}"))?,
                None => text.to_string(),
            };
            serde_json::from_str(&text).context("--options is not a valid options object")?
        }
    };
    if let Some(m) = mooring {
        options.mooring = if m == "quasi-static" {
            MooringModel::QuasiStatic
        } else {
            MooringModel::Dynamic
        };
    }
    if let Some(b) = build_up_s {
        options.build_up_s = b;
    }
    Ok(options)
}

pub fn run(args: SimulateArgs) -> anyhow::Result<()> {
    let spectrum = args.spectrum.options();
    let initial = match args.initial.as_deref() {
        Some("varying") => Some(InitialConditions::Varying),
        Some(_) => Some(InitialConditions::Zero),
        None => None,
    };
    let options = args.simulator.sim_options()?;
    let request = match (args.case, args.hs) {
        (Some(case), _) => {
            let response = Response::parse(&args.response).with_context(|| {
                format!(
                    "--response must be surge, heave, pitch or tension, got {}",
                    args.response
                )
            })?;
            SimulateRequest {
                case: Some(CaseRequest {
                    case,
                    response,
                    scale: args.scale,
                    min_eval: args.min_eval,
                }),
                initial,
                seed: args.seed,
                spectrum,
                options: options.clone(),
                ..Default::default()
            }
        }
        (None, Some(hs)) => SimulateRequest {
            sea_states: vec![SeaStateCount {
                hs,
                tz: args.tz.context("--tz is required with --hs")?,
                count: args.samples.context("--samples is required with --hs")?,
            }],
            initial,
            seed: args.seed,
            spectrum,
            options: options.clone(),
            ..Default::default()
        },
        (None, None) => anyhow::bail!("give --hs, --tz and --samples, or --case"),
    };
    let total = sea::planned_records(&request)?;
    let threads = args.simulator.threads();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.max(1))
        .build()?;
    let bar = Progress::new("simulate");
    let started = std::time::Instant::now();
    let cancel = AtomicBool::new(false);
    let ds = pool.install(|| {
        sea::generate(
            &request,
            &|done, total| bar.update(done, total, "records"),
            &cancel,
        )
    })?;
    bar.finish();
    let seconds = started.elapsed().as_secs_f64();
    let provenance = request.options.provenance().to_string();
    let bytes = dataset::npz_bytes_with_attributes(
        &ds,
        dataset::Compression::Stored,
        &[(dataset::SIMULATOR_ARRAY, &provenance)],
    )?;
    dataset::atomic::write_atomic(&args.out, &bytes)
        .with_context(|| format!("writing {}", args.out.display()))?;
    eprintln!(
        "simulated {total} records in {seconds:.2} s ({:.0} records/s on {threads} threads) -> {}",
        total as f64 / seconds.max(1e-9),
        args.out.display()
    );
    Ok(())
}
