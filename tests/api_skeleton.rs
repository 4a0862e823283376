//! The server skeleton over real HTTP: probes, version, and JSON errors for requests no route accepts.
mod common;

use common::{expect_error, spawn_app};

#[tokio::test]
async fn health_and_readiness_answer() {
    let app = spawn_app().await;
    let r = app.get("/healthz").await;
    assert_eq!(r.status(), 200);
    assert_eq!(r.json::<serde_json::Value>().await.unwrap()["status"], "ok");
    let r = app.get("/readyz").await;
    assert_eq!(r.status(), 200);
    assert_eq!(
        r.json::<serde_json::Value>().await.unwrap()["status"],
        "ready"
    );
}

#[tokio::test]
async fn version_reports_build_and_threads() {
    let app = spawn_app().await;
    let v: serde_json::Value = app.get_json("/v1/version").await;
    assert_eq!(v["seakeep"], env!("CARGO_PKG_VERSION"));
    assert_eq!(
        v["libtorch"], "2.13.0",
        "built against the libtorch tch 0.26 expects"
    );
    assert_eq!(v["threads"], 1);
    assert_eq!(v["workers"], 1);
}

#[tokio::test]
async fn responses_carry_a_request_id() {
    let app = spawn_app().await;
    let r = app.get("/healthz").await;
    let id = r
        .headers()
        .get("x-request-id")
        .expect("generated request id");
    assert_eq!(id.len(), 36, "a UUID");
    let r = app
        .client
        .get(app.url("/healthz"))
        .header("x-request-id", "client-chosen-42")
        .send()
        .await
        .unwrap();
    assert_eq!(r.headers()["x-request-id"], "client-chosen-42");
}

#[tokio::test]
async fn unknown_path_is_a_json_404() {
    let app = spawn_app().await;
    let r = app.get("/v1/nowhere").await;
    let msg = expect_error(r, 404, "not_found").await;
    assert!(msg.contains("/v1/nowhere"), "{msg}");
}

#[tokio::test]
async fn wrong_method_is_a_json_405() {
    let app = spawn_app().await;
    let r = app.delete("/healthz").await;
    let msg = expect_error(r, 405, "method_not_allowed").await;
    assert!(msg.contains("DELETE"), "{msg}");
}

#[tokio::test]
async fn each_start_is_recorded_in_the_store() {
    let dir = tempfile::tempdir().unwrap();
    for _ in 0..2 {
        let store = seakeep::store::Store::open(dir.path()).await.unwrap();
        store.record_start().await.unwrap();
        store.close().await;
    }
    let store = seakeep::store::Store::open(dir.path()).await.unwrap();
    assert_eq!(store.start_count().await.unwrap(), 2);
    let mode: String = sqlx::query_scalar("PRAGMA journal_mode")
        .fetch_one(store.sqlite_pool().expect("a SQLite store"))
        .await
        .unwrap();
    assert_eq!(mode, "wal");
}

#[tokio::test]
async fn prometheus_metrics_count_requests_by_route_and_jobs_by_state() {
    let app = spawn_app().await;
    for _ in 0..3 {
        app.get("/v1/jobs/some-id").await;
    }
    let text = app.get_text("/metrics").await;
    let line = text
        .lines()
        .find(|l| {
            l.starts_with("seakeep_http_requests_total") && l.contains("route=\"/v1/jobs/{id}\"")
        })
        .unwrap_or_else(|| panic!("no request counter for the route template in:\n{text}"));
    assert!(line.contains("status=\"404\""), "{line}");
    let count: f64 = line.rsplit(' ').next().unwrap().parse().unwrap();
    assert!(count >= 3.0, "{line}");
    assert!(text.contains("seakeep_queue_depth 0"), "{text}");
    assert!(text.contains("seakeep_jobs{state=\"queued\"} 0"), "{text}");
    assert!(
        text.contains("seakeep_http_request_duration_seconds_bucket"),
        "{text}"
    );
}
