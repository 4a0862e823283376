//! The models table on SQLite and on Postgres (migration 0006): a multi-response model's responses
//! round-trip, and listing by response finds it under each of them (and a single-response model
//! under its own only).
use seakeep::store::models::NewModel;
use seakeep::store::Store;
use serde_json::json;

#[macro_use]
mod postgres;

on_both_engines!(models_list_under_every_response_they_answer_for);

fn model<'a>(id: &'a str, response: &'a str, responses: &'a [&'a str]) -> NewModel<'a> {
    static METRICS: std::sync::OnceLock<serde_json::Value> = std::sync::OnceLock::new();
    NewModel {
        id,
        name: id,
        run_id: None,
        kind: "fno",
        response,
        dataset_id: None,
        varying_ic: false,
        nt: 64,
        dt: 0.2,
        metrics: METRICS.get_or_init(|| json!({"test_mse": 1.0})),
        checkpoint_path: "models/x",
        responses,
    }
}

async fn listed(s: &Store, response: &str) -> Vec<String> {
    let mut ids: Vec<String> = s
        .models(Some(response), None, 50, None)
        .await
        .unwrap()
        .into_iter()
        .map(|m| m.id)
        .collect();
    ids.sort();
    ids
}

async fn models_list_under_every_response_they_answer_for(s: Store) {
    s.insert_model(&model("m1-heave", "heave", &["heave"]))
        .await
        .unwrap();
    s.insert_model(&model("m2-multi", "surge", &["surge", "tension"]))
        .await
        .unwrap();
    let single = s.model("m1-heave").await.unwrap().unwrap();
    assert_eq!(
        single.responses, None,
        "a single-response model stores NULL"
    );
    assert_eq!(single.responses(), ["heave"]);
    assert_eq!(single.outputs(), 1);
    let multi = s.model("m2-multi").await.unwrap().unwrap();
    assert_eq!(multi.response, "surge");
    assert_eq!(multi.responses(), ["surge", "tension"]);
    assert_eq!(multi.output_of("tension"), Some(1));
    assert_eq!(multi.output_of("heave"), None);
    assert_eq!(listed(&s, "heave").await, ["m1-heave"]);
    assert_eq!(listed(&s, "surge").await, ["m2-multi"]);
    assert_eq!(listed(&s, "tension").await, ["m2-multi"]);
    assert!(listed(&s, "pitch").await.is_empty());
    assert_eq!(s.models(None, None, 50, None).await.unwrap().len(), 2);
}
