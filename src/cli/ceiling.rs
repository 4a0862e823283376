//! `seakeep ceiling`: how much of each response any model of a wave record can predict, for one sea
//! state (`sea::ceiling`: every record simulated twice, the waves after it redrawn given the record).

use anyhow::Context;

use seakeep::sea::{self, InitialConditions};

#[derive(Debug, clap::Args)]
pub struct CeilingArgs {
    /// Significant wave height, m.
    #[arg(long)]
    pub hs: f64,
    /// Zero-crossing period, s.
    #[arg(long)]
    pub tz: f64,
    /// Records simulated twice each (at least 2; 40 gives the figures to about 10 %).
    #[arg(long, default_value_t = 40)]
    pub records: usize,
    /// "zero" (from rest in calm water, the default) or "varying" (a developed state; the history
    /// before the window is not redrawn, so the figures bound the predictable share from above).
    #[arg(long, default_value = "zero", value_parser = ["zero", "varying"])]
    pub initial: String,
    #[command(flatten)]
    pub spectrum: super::simulate::SpectrumArgs,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    // The simulator's flags, as `seakeep simulate` takes them: the ceiling holds for the model it
    // is measured on, so measure it with the options a dataset was simulated with.
    #[command(flatten)]
    pub simulator: super::simulate::SimulatorArgs,
    /// Print the result as JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: CeilingArgs) -> anyhow::Result<()> {
    let options = args.simulator.sim_options()?;
    let sim = sea::Simulator::new(sea::HydroDatabase::mss_semisub()?, options.to_config()?)?;
    let initial = if args.initial == "varying" {
        InitialConditions::Varying
    } else {
        InitialConditions::Zero
    };
    let spectrum = args.spectrum.options();
    let threads = args.simulator.threads();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.max(1))
        .build()?;
    let started = std::time::Instant::now();
    let c = pool
        .install(|| {
            sea::ceiling::ceiling(
                &sim,
                args.hs,
                args.tz,
                args.records,
                args.seed,
                initial,
                &spectrum,
            )
        })
        .context("measuring the ceiling")?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&c)?);
        return Ok(());
    }
    println!(
        "Hs {} m, Tz {} s, {} initial conditions: {} records simulated twice in {:.1} s \
         (eta within the records changed by at most {:.1e} of its norm)",
        c.hs_m,
        c.tz_s,
        args.initial,
        c.records,
        started.elapsed().as_secs_f64(),
        c.eta_change
    );
    println!(
        "{:<8} {:>14} {:>22} {:>30}",
        "response", "skill ceiling", "best possible rel. L2", "best possible fluct. rel. L2"
    );
    for r in &c.responses {
        println!(
            "{:<8} {:>14.5} {:>22.4} {:>30.4}",
            r.response.name(),
            r.skill_ceiling,
            r.min_rel_l2,
            r.min_fluct_rel_l2
        );
    }
    Ok(())
}
