//! Several machines, played by processes on this one: an API node (`serve --workers 0`) and three
//! `seakeep worker` processes share one real Postgres store and one artifacts directory. A study's
//! jobs spread over the workers; a worker killed with SIGKILL mid-job has its job resumed by another
//! from the last saved epoch; the lease history shows no job run by two workers at once; every metric
//! step is there once.
use std::collections::BTreeMap;
use std::process::Command;

use seakeep::store::{Location, Store};
use serde_json::{json, Value};

mod common;
mod postgres;

use common::child::{
    generate_dataset, get_json, start_child, start_worker, submit, wait_job, Worker,
};
use common::{finished, train_loss_steps};

/// The process id in a lease owner (`<pid>-<instance>-<thread>`).
fn owner_pid(owner: &str) -> u32 {
    owner.split('-').next().unwrap().parse().unwrap()
}

#[tokio::test]
async fn a_study_spreads_over_three_workers_and_survives_one_killed() {
    let Some(url) = postgres::fresh_database() else {
        return;
    };
    let artifacts = tempfile::tempdir().unwrap();
    let api = start_child(artifacts.path(), &["--store", &url, "--workers", "0"]).await;
    let mut workers: Vec<Worker> = (0..3)
        .map(|_| start_worker(&url, artifacts.path(), &[], &[]))
        .collect();
    let client = reqwest::Client::new();
    let store = Store::connect(&Location::Postgres(url.clone()), artifacts.path())
        .await
        .unwrap();

    let ready = get_json(&client, format!("{}/readyz", api.base)).await;
    assert_eq!(ready["store"], "postgres", "{ready}");
    let dataset = generate_dataset(&client, &api.base).await;

    let epochs = 25;
    let study = submit(
        &client,
        &api.base,
        "/v1/studies",
        &json!({"dataset_id": dataset, "responses": "heave", "kinds": ["fno"],
                "preset": "small", "epochs": epochs, "trials": 4, "seed": 5}),
    )
    .await;
    let jobs: Vec<String> = store
        .jobs_of_study(study["id"].as_str().unwrap())
        .await
        .unwrap()
        .into_iter()
        .map(|j| j.id)
        .collect();
    assert_eq!(jobs.len(), 4, "{study}");

    // Kill the worker holding the first job once it has saved a few epochs.
    let victim_job = jobs[0].clone();
    let held = wait_job(&api.base, &victim_job, 240, |j| {
        j["state"] == "running" && j["progress"].as_f64().unwrap_or(0.0) > 0.15
    })
    .await;
    assert_eq!(held["state"], "running", "{held}");
    let owner = store
        .job(&victim_job)
        .await
        .unwrap()
        .unwrap()
        .lease_owner
        .unwrap();
    let victim_pid = owner_pid(&owner);
    let victim = workers
        .iter()
        .position(|w| w.0.id() == victim_pid)
        .expect("the lease owner is one of the workers");
    workers.remove(victim).kill();
    let killed_at_ms = chrono::Utc::now().timestamp_millis();

    for id in &jobs {
        let done = wait_job(&api.base, id, 400, finished).await;
        assert_eq!(done["state"], "succeeded", "{done}");
    }

    let mut ran_on: BTreeMap<u32, usize> = BTreeMap::new();
    for id in &jobs {
        // The lease history: claims ("running" with its owner) and what ended each one, in order.
        let events = store.job_events(id, 0, 10_000).await.unwrap();
        let mut holder: Option<String> = None;
        let mut owners = Vec::new();
        for e in events.iter().filter(|e| e.kind == "state") {
            let data: Value = serde_json::from_str(&e.data).unwrap();
            match data["state"].as_str().unwrap() {
                "running" => {
                    assert!(
                        holder.is_none(),
                        "job {id} claimed by {} while {holder:?} held it: {events:?}",
                        data["owner"]
                    );
                    let o = data["owner"].as_str().unwrap().to_string();
                    owners.push(o.clone());
                    holder = Some(o);
                }
                _ => holder = None,
            }
        }
        assert!(holder.is_none(), "job {id} ended with a lease still held");
        for o in &owners {
            *ran_on.entry(owner_pid(o)).or_default() += 1;
        }
        let job = store.job(id).await.unwrap().unwrap();
        let run = &store.runs_of_job(id).await.unwrap()[0];
        let steps = train_loss_steps(&store, &run.id).await;
        assert_eq!(
            steps.iter().map(|s| s.0).collect::<Vec<_>>(),
            (1..=epochs).collect::<Vec<i64>>(),
            "job {id}: every epoch once"
        );
        if *id == victim_job {
            assert_eq!(job.attempts, 2, "killed once, resumed once");
            assert_eq!(owners.len(), 2);
            assert_eq!(owner_pid(&owners[0]), victim_pid);
            assert_ne!(
                owner_pid(&owners[1]),
                victim_pid,
                "resumed by another worker"
            );
            let kept = steps.iter().filter(|s| s.1 < killed_at_ms).count();
            assert!(
                kept >= 1,
                "no epoch survived the kill: the job restarted from scratch"
            );
            assert!((kept as i64) < epochs, "the job finished before the kill");
        } else {
            assert_eq!(owners.len() as i64, job.attempts);
        }
    }
    eprintln!("claims per worker process: {ran_on:?}");
    assert!(
        ran_on.len() >= 2,
        "the study's jobs ran on one worker only: {ran_on:?}"
    );
    drop(workers);
    drop(api);
}

/// A store that cannot be reached at start is a clear error and a failed exit, for both commands.
#[test]
fn an_unreachable_postgres_is_a_clear_error_at_start() {
    let port = common::child::free_port(); // nothing listens there
    let url = format!("postgres://seakeep:pw-not-shown@127.0.0.1:{port}/seakeep");
    let dir = tempfile::tempdir().unwrap();
    for args in [
        vec!["worker", "--store", &url, "--artifacts"],
        vec![
            "serve",
            "--bind",
            "127.0.0.1:0",
            "--store",
            &url,
            "--data-dir",
        ],
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_seakeep"))
            .args(&args)
            .arg(dir.path())
            .env("RUST_LOG", "off")
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} exited 0");
        assert!(
            err.contains("opening the Postgres store")
                && err.contains(&format!("127.0.0.1:{port}")),
            "{err}"
        );
        assert!(!err.contains("pw-not-shown"), "the password leaked: {err}");
    }
    let out = Command::new(env!("CARGO_BIN_EXE_seakeep"))
        .args(["worker", "--store", "sqlite", "--artifacts"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("needs a shared store"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
