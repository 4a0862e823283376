//! `seakeep study`: train several operator kinds on one dataset file and print the comparison table
//! (the same expansion and table as `POST /v1/studies`, run in this process, one trial after another).

use std::path::PathBuf;
use std::sync::atomic::AtomicBool;

use anyhow::Context;

use super::progress::Progress;
use seakeep::dataset::{self, Response};
use seakeep::jobs::study::{comparison, format_table, OneOrMany, StudyRequest, TrialResult};
use seakeep::jobs::train::DatasetShape;
use seakeep::jobs::trial::train_trial;
use seakeep::operators::Training;
use seakeep::store::jobs::JobState;

#[derive(Debug, clap::Args)]
pub struct StudyArgs {
    #[arg(long)]
    pub data: PathBuf,
    /// Comma-separated responses (surge, heave, pitch, tension).
    #[arg(long, default_value = "heave")]
    pub responses: String,
    /// Comma-separated kinds, or "all".
    #[arg(long, default_value = "all")]
    pub kinds: String,
    #[arg(long, default_value = "paper")]
    pub preset: String,
    #[arg(long, default_value_t = 1)]
    pub trials: usize,
    #[command(flatten)]
    pub adjust: super::train::Adjustments,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// libtorch threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
}

pub fn run(args: StudyArgs) -> anyhow::Result<()> {
    let responses = args
        .responses
        .split(',')
        .map(|r| Response::parse(r.trim()).with_context(|| format!("unknown response '{r}'")))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let kinds = if args.kinds == "all" {
        OneOrMany::One("all".to_string())
    } else {
        OneOrMany::Many(
            args.kinds
                .split(',')
                .map(|k| k.trim().to_string())
                .collect(),
        )
    };
    let request = StudyRequest {
        dataset_id: args.data.display().to_string(),
        responses: OneOrMany::Many(responses.clone()),
        kinds,
        preset: args.preset.clone(),
        presets: Default::default(),
        specs: Default::default(),
        trials: args.trials,
        seed: args.seed,
        epochs: args.adjust.epochs,
        iterations: args.adjust.iterations,
        batch_size: args.adjust.batch_size,
        learning_rate: args.adjust.lr,
        patience: args.adjust.patience,
        name: None,
    };
    let opts = dataset::ReadOptions {
        mat_response: responses.first().copied(),
        ..Default::default()
    };
    let ds = dataset::read_path_with(&args.data, &opts)
        .with_context(|| format!("reading {}", args.data.display()))?;
    let shape = DatasetShape {
        nt: ds.nt(),
        varying_ic: ds.ic.iter().any(|v| *v != 0.0),
    };
    let jobs = request.expand(shape).map_err(|e| anyhow::anyhow!(e))?;
    let threads = seakeep::config::or_cores(args.threads);
    let cancel = AtomicBool::new(false);
    let bar = Progress::new("study");
    let mut trials = Vec::with_capacity(jobs.len());
    for (i, job) in jobs.iter().enumerate() {
        let kind = job.model.clone().unwrap_or_default();
        // a study's jobs are single-response
        let response = job.targets().map_err(|e| anyhow::anyhow!(e))?[0];
        bar.update(i, jobs.len(), &format!("{kind} {}", response.name()));
        let resolved = job
            .resolve(shape, Some(threads))
            .map_err(|e| anyhow::anyhow!(e))?;
        let plan = Training {
            dataset: &ds,
            responses: &[response],
            spec: &resolved.spec,
            options: &resolved.options,
            start: Default::default(),
        };
        let trial =
            |state| TrialResult::unmeasured(&kind, response, job.seed, format!("local-{i}"), state);
        let result = match train_trial(&plan, &mut |_| {}, &cancel) {
            Ok(t) => trial(JobState::Succeeded).measured(&t),
            Err(e) => {
                eprintln!("\n{kind} for {}: {e}", response.name());
                trial(JobState::Failed)
            }
        };
        trials.push(result);
    }
    bar.update(jobs.len(), jobs.len(), "done");
    bar.finish();
    let table = comparison(&trials);
    print!("{}", format_table(&table));
    println!("{table}");
    Ok(())
}
