//! Hostile requests: path traversal, NUL bytes and absurd lengths in every id, name and path parameter
//! are refused with a 4xx in the API's error shape and create nothing on disk; the bearer token guards
//! every mutating route, and its comparison is by constant-time digest equality.
mod common;

use common::{sample_npz, spawn_app, spawn_app_with, TestApp};
use proptest::prelude::*;
use serde_json::{json, Value};

/// Ids an attacker would try: traversal (plain, encoded, backslashed), absolute paths, NUL, the store's
/// own file, a huge id, and an id that is a well-formed UUID of nothing.
fn hostile_ids() -> Vec<String> {
    // Bare `..` and `%2e%2e` segments are resolved by the client before sending: the raw requests of
    // the test below send those.
    vec![
        "..%2F..%2Fseakeep.db".into(),
        "..%2f..%2f..%2fetc%2fpasswd".into(),
        "%2Fetc%2Fpasswd".into(),
        "..%5C..%5Cseakeep.db".into(),
        "seakeep.db".into(),
        "a%00b".into(),
        "%00".into(),
        "x".repeat(10_000),
        "00000000-0000-7000-8000-000000000000".into(),
    ]
}

/// Every route with an id or name in its path, as (method, path with `{}` for the id).
const ID_ROUTES: &[(&str, &str)] = &[
    ("GET", "/v1/datasets/{}"),
    ("DELETE", "/v1/datasets/{}"),
    ("GET", "/v1/datasets/{}/download"),
    ("GET", "/v1/datasets/{}/records"),
    ("GET", "/v1/datasets/{}/records/0"),
    ("GET", "/v1/jobs/{}"),
    ("POST", "/v1/jobs/{}/cancel"),
    ("GET", "/v1/jobs/{}/events"),
    ("GET", "/v1/runs/{}"),
    ("GET", "/v1/runs/{}/metrics"),
    ("GET", "/v1/models/{}"),
    ("DELETE", "/v1/models/{}"),
    ("GET", "/v1/models/{}/checkpoint"),
    ("POST", "/v1/models/{}/predict"),
    ("GET", "/v1/studies/{}"),
    ("POST", "/v1/studies/{}/cancel"),
    ("GET", "/v1/studies/{}/events"),
    ("GET", "/v2/models/{}"),
    ("GET", "/v2/models/{}/ready"),
    ("POST", "/v2/models/{}/infer"),
    ("GET", "/dashboard/{}"),
    ("GET", "/dashboard/{}/index.html"),
];

async fn is_client_error(app: &TestApp, method: &str, path: &str) -> Result<(), String> {
    let url = app.url(path);
    let request = match method {
        "GET" => app.client.get(url),
        "DELETE" => app.client.delete(url),
        _ => app.client.post(url).json(&json!({"eta": [0.0]})),
    };
    let r = request
        .send()
        .await
        .map_err(|e| format!("{method} {path}: {e}"))?;
    let status = r.status().as_u16();
    if !(400..500).contains(&status) {
        return Err(format!("{method} {path}: status {status}"));
    }
    let ct = r
        .headers()
        .get("content-type")
        .and_then(|v| v.to_str().ok())
        .unwrap_or_default()
        .to_string();
    let body = r.bytes().await.unwrap_or_default();
    // OIP routes answer in the protocol's shape (`{"error": "..."}`), the others in the API's.
    let v: Value = serde_json::from_slice(&body)
        .map_err(|_| format!("{method} {path}: {status} body is not JSON ({ct})"))?;
    let message = v["error"]["message"].as_str().or(v["error"].as_str());
    if message.is_none_or(str::is_empty) {
        return Err(format!(
            "{method} {path}: {status} without an error message: {v}"
        ));
    }
    // Nothing of the store leaks into an answer.
    if body.windows(15).any(|w| w == b"SQLite format 3") {
        return Err(format!("{method} {path}: the database was served"));
    }
    Ok(())
}

/// A GET sent byte for byte, `..` segments and all; returns the status and the body text.
async fn raw_get(app: &TestApp, path: &str) -> (u16, String) {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let mut s = tokio::net::TcpStream::connect(app.addr).await.unwrap();
    let req = format!("GET {path} HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n\r\n");
    s.write_all(req.as_bytes()).await.unwrap();
    let mut out = Vec::new();
    s.read_to_end(&mut out).await.unwrap();
    let text = String::from_utf8_lossy(&out).into_owned();
    let status = text
        .split(' ')
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or(0);
    (status, text)
}

#[tokio::test]
async fn hostile_ids_are_refused_on_every_route_and_touch_nothing() {
    let app = spawn_app().await;
    // Something real to aim at: a dataset next to the database.
    let ds = app.upload(sample_npz(10, 32, 1), "target").await;
    let before = app.files();
    let mut failures = Vec::new();
    for (method, route) in ID_ROUTES {
        for id in hostile_ids() {
            let path = route.replace("{}", &id);
            if let Err(e) = is_client_error(&app, method, &path).await {
                failures.push(e);
            }
        }
    }
    // Traversal in the record index too.
    for index in [
        "..%2F..%2Fseakeep.db",
        "-1",
        "1e9",
        "99999999999999999999999",
    ] {
        let path = format!("/v1/datasets/{ds}/records/{index}");
        if let Err(e) = is_client_error(&app, "GET", &path).await {
            failures.push(e);
        }
    }
    // HTTP clients resolve `..` segments before sending; a raw request sends them as they are.
    for path in [
        "/dashboard/../Cargo.toml",
        "/dashboard/../../../../etc/passwd",
        "/dashboard/..%2F..%2FCargo.toml",
        "/dashboard/%2e%2e/%2e%2e/Cargo.toml",
        "/dashboard/....//....//Cargo.toml",
        "/dashboard//etc/passwd",
        "/dashboard/..",
        "/v1/datasets/../../seakeep.db/download",
        "/v1/datasets/..",
        "/v1/models/../../../etc/passwd/checkpoint",
        "/v2/models/../infer",
    ] {
        let (status, body) = raw_get(&app, path).await;
        if !(400..500).contains(&status) || body.contains("[package]") || body.contains("root:") {
            failures.push(format!(
                "raw GET {path}: {status} {}",
                &body[..body.len().min(300)]
            ));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
    assert_eq!(
        app.files(),
        before,
        "a hostile request changed the data directory"
    );
    let d = app.get_json(&format!("/v1/datasets/{ds}")).await;
    assert_eq!(d["status"], "ready", "the dataset survived: {d}");
}

/// Names that look like paths or carry control characters, and names past the length limit.
fn hostile_names() -> Vec<String> {
    vec![
        "../../evil".into(),
        "/etc/passwd".into(),
        "..".into(),
        ".".into(),
        "a/b".into(),
        "a\\b".into(),
        "..\\..\\evil".into(),
        "nul\0byte".into(),
        "line\nbreak".into(),
        "x".repeat(201),
        "é".repeat(201),
        "   ".into(),
    ]
}

#[tokio::test]
async fn hostile_names_are_refused_everywhere_and_create_nothing() {
    let app = spawn_app().await;
    let ds = app.upload(sample_npz(10, 32, 2), "target").await;
    let before = app.files();
    let mut failures = Vec::new();
    for name in hostile_names() {
        let upload = app
            .client
            .post(app.url("/v1/datasets"))
            .query(&[("name", name.as_str())])
            .body(sample_npz(10, 32, 3))
            .send()
            .await
            .unwrap();
        let generate = app
            .post_json(
                "/v1/datasets/generate",
                &json!({"name": name, "sea_states": [{"hs": 2.5, "tz": 7.5, "count": 1}]}),
            )
            .await;
        let train = app
            .post_json(
                "/v1/jobs",
                &json!({"dataset_id": ds, "response": "heave", "model": "fno", "preset": "small",
                        "epochs": 1, "name": name}),
            )
            .await;
        let study = app
            .post_json(
                "/v1/studies",
                &json!({"dataset_id": ds, "responses": ["heave"], "kinds": ["fno"], "epochs": 1,
                        "preset": "small", "name": name}),
            )
            .await;
        for (what, r) in [
            ("upload", upload),
            ("generate", generate),
            ("train", train),
            ("study", study),
        ] {
            let status = r.status().as_u16();
            let body: Value = r.json().await.unwrap_or(Value::Null);
            if status != 400 || body["error"]["message"].as_str().is_none_or(str::is_empty) {
                failures.push(format!("{what} named {name:?}: {status} {body}"));
            }
        }
    }
    // Upload options are never paths either.
    for (key, value) in [
        ("format", "../../npz"),
        ("format", "/etc/passwd"),
        ("response", "../heave"),
    ] {
        let r = app
            .client
            .post(app.url("/v1/datasets"))
            .query(&[(key, value)])
            .body(sample_npz(10, 32, 3))
            .send()
            .await
            .unwrap();
        if r.status() != 400 {
            failures.push(format!("upload {key}={value}: {}", r.status()));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
    assert_eq!(app.files(), before, "a refused request left files");
    let jobs = app.get_json("/v1/jobs").await;
    assert!(jobs["items"].as_array().unwrap().is_empty(), "{jobs}");
    let datasets = app.get_json("/v1/datasets").await;
    assert_eq!(datasets["items"].as_array().unwrap().len(), 1, "{datasets}");
    // The longest allowed name is fine, and is a label only: no file bears it.
    let longest = "n".repeat(200);
    let id = app.upload(sample_npz(10, 32, 4), &longest).await;
    assert!(app.files().iter().all(|f| !f.contains(&longest)));
    assert_eq!(
        app.get_json(&format!("/v1/datasets/{id}")).await["name"],
        longest.as_str()
    );
}

#[tokio::test]
async fn the_token_guards_every_mutating_route_and_reads_stay_open() {
    let token = "s3cret-token-0123456789";
    let app = spawn_app_with(|c| c.api_token = Some(token.into())).await;
    let url = app.url("/v1/datasets/generate");
    let body = json!({"sea_states": [{"hs": 2.5, "tz": 7.5, "count": 1}], "seed": 1});
    let wrong = [
        None,
        Some("Bearer".to_string()),
        Some("Bearer ".to_string()),
        Some(format!("Basic {token}")),
        Some(format!("Bearer {}", &token[..token.len() - 1])),
        Some(format!("Bearer {token}x")),
        Some(format!("Bearer {}", token.to_uppercase())),
        Some(format!("Bearer {}X", &token[..token.len() - 1])),
        Some(format!("Bearer{token}")),
        Some(format!("Token {token}")),
    ];
    for auth in &wrong {
        let mut r = app.client.post(&url).json(&body);
        if let Some(a) = auth {
            r = r.header("authorization", a.as_str());
        }
        let r = r.send().await.unwrap();
        assert_eq!(r.status(), 401, "{auth:?}");
        assert_eq!(r.headers()["www-authenticate"], "Bearer");
        let v: Value = r.json().await.unwrap();
        assert_eq!(v["error"]["code"], "unauthorized", "{v}");
    }
    assert!(app.get_json("/v1/jobs").await["items"]
        .as_array()
        .unwrap()
        .is_empty());
    // Every mutating route, unauthenticated, is refused before it does anything.
    for (method, path) in [
        ("POST", "/v1/datasets"),
        ("POST", "/v1/jobs"),
        ("POST", "/v1/studies"),
        ("DELETE", "/v1/datasets/x"),
        ("DELETE", "/v1/models/x"),
        ("POST", "/v1/jobs/x/cancel"),
        ("POST", "/v1/studies/x/cancel"),
        ("POST", "/v1/models/x/predict"),
        ("POST", "/v2/models/x/infer"),
    ] {
        let r = match method {
            "POST" => app.client.post(app.url(path)).body("{}"),
            _ => app.client.delete(app.url(path)),
        };
        let r = r.send().await.unwrap();
        assert_eq!(r.status(), 401, "{method} {path}");
    }
    assert!(app.files().is_empty(), "{:?}", app.files());
    // The right token passes; reads need none.
    let r = app
        .client
        .post(&url)
        .header("authorization", format!("Bearer {token}"))
        .json(&body)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 202);
    for path in ["/healthz", "/readyz", "/v1/jobs", "/v1/version", "/metrics"] {
        let r = app.get(path).await;
        assert_eq!(r.status(), 200, "{path}");
    }
    // Without the token, a method no route has is still a 405 naming the allowed ones, and an unknown
    // path a 404: the token guards operations, and these name none. A stream checks the token before
    // the upgrade: without it, a 401 whatever the headers; with it, on to the (unknown) platform.
    for (method, path, with_token, status, allow) in [
        ("TRACE", "/healthz", false, 405, "GET,HEAD"),
        ("PUT", "/v1/jobs", false, 405, "GET,HEAD,POST"),
        ("DELETE", "/v1/jobs/x", false, 405, "GET,HEAD"),
        ("POST", "/v1/nowhere", false, 404, ""),
        ("GET", "/v1/platforms/x/stream", false, 401, ""),
        ("GET", "/v1/platforms/x/stream", true, 404, ""),
    ] {
        let m = reqwest::Method::from_bytes(method.as_bytes()).unwrap();
        let mut request = app.client.request(m, app.url(path));
        if with_token {
            request = request.header("authorization", format!("Bearer {token}"));
        }
        let r = request.send().await.unwrap();
        assert_eq!(r.status(), status, "{method} {path} (token: {with_token})");
        if !allow.is_empty() {
            assert_eq!(r.headers()["allow"], allow, "{method} {path}");
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]
    /// The constant-time comparison is exact equality: it compares fixed-length SHA-256 digests with
    /// no early exit, so it must agree with `==` on every pair, lengths and prefixes included.
    #[test]
    fn token_comparison_is_exact_equality(a in ".{0,64}", b in ".{0,64}", cut in 0usize..64) {
        use seakeep::api::auth::tokens_equal;
        prop_assert_eq!(tokens_equal(&a, &b), a == b);
        prop_assert!(tokens_equal(&a, &a.clone()));
        let prefix: String = a.chars().take(cut).collect();
        prop_assert_eq!(tokens_equal(&a, &prefix), a == prefix);
    }
}
