//! The live stream over a real WebSocket: each chunk's answer is the platform's prediction of the
//! window ending with it (checked against the models' own predictions of that window); bad frames get
//! an error frame naming the problem and the stream goes on; varying-IC windows start from the measured
//! motions; a client that stops reading is disconnected without stalling another stream.
mod common;

use std::time::Duration;

use common::twin::{
    assert_close, connect, create_platform_id, floats, four_response_npz, model_predict, next_json,
    platform_of, train, window, Ws,
};
use common::{expect_error, spawn_app, TestApp};
use futures_util::{SinkExt, StreamExt};
use serde_json::{json, Value};
use tokio_tungstenite::tungstenite::Message;

const NT: usize = 64;

/// The message of an error frame.
fn error_message(e: &Value) -> &str {
    e["error"]["message"]
        .as_str()
        .unwrap_or_else(|| panic!("not an error frame: {e}"))
}

async fn send(ws: &mut Ws, text: String) {
    ws.send(Message::Text(text.into())).await.expect("send");
}

#[tokio::test]
async fn each_chunk_is_answered_with_the_prediction_of_its_window_and_bad_frames_are_named() {
    let app = spawn_app().await;
    let ds = app
        .upload(four_response_npz(20, NT, false, 5), "twin")
        .await;
    let (pid, models) = platform_of(&app, &ds, &["heave", "tension"], "fno").await;
    let record: Vec<f32> = (0..200).map(|i| (i as f32 * 0.21).sin() * 1.5).collect();

    let mut ws = connect(&app, &pid, "").await;
    let hello = next_json(&mut ws).await;
    assert_eq!(hello["type"], "ready");
    assert_eq!(hello["chunk"], 5, "one second of 0.2 s samples");
    let mut sent = 0usize;
    for k in 0..20u64 {
        // Bad frames between good ones: each answered by name, none breaks the stream.
        if k == 3 {
            send(&mut ws, r#"{"eta": [0.1, NaN, 0.2, 0.3, 0.4]}"#.into()).await;
            let e = next_json(&mut ws).await;
            assert_eq!(e["type"], "error");
            assert!(error_message(&e).contains("NaN"), "{e}");
            send(
                &mut ws,
                json!({"eta": [0.1, null, 0.2, 0.3, 0.4], "seq": 99}).to_string(),
            )
            .await;
            let e = next_json(&mut ws).await;
            assert_eq!(e["seq"], 99);
            assert!(error_message(&e).contains("eta[1]"), "{e}");
            send(&mut ws, json!({"eta": [0.1, 0.2, 0.3]}).to_string()).await;
            let e = next_json(&mut ws).await;
            let m = error_message(&e);
            assert!(m.contains("3 samples") && m.contains("chunks of 5"), "{e}");
            send(&mut ws, json!({"eta": vec![0.0; 5], "wind": 3}).to_string()).await;
            let e = next_json(&mut ws).await;
            assert!(error_message(&e).contains("unknown field `wind`"), "{e}");
            send(
                &mut ws,
                json!({"eta": vec![0.0; 5], "measured": {"roll": vec![0.0; 5]}}).to_string(),
            )
            .await;
            let e = next_json(&mut ws).await;
            assert!(error_message(&e).contains("measured.roll"), "{e}");
        }
        let chunk = &record[sent..sent + 5];
        send(&mut ws, json!({"eta": chunk, "seq": k}).to_string()).await;
        sent += 5;
        let a = next_json(&mut ws).await;
        assert_eq!(a["type"], "prediction", "{a}");
        assert_eq!(a["seq"], k);
        assert_eq!(a["window_filled"], sent >= NT);
        assert!(a["compute_ms"].as_f64().unwrap() > 0.0);
        let t = a["t"].as_array().unwrap();
        assert!((t[0].as_f64().unwrap() - 0.2 * (sent - 5) as f64).abs() < 1e-9);
        if k % 4 == 0 || k == 19 {
            for r in ["heave", "tension"] {
                let own =
                    model_predict(&app, &models[r], json!({"eta": window(&record, sent, NT)}))
                        .await;
                assert_close(
                    &floats(&a["responses"][r]["values"]),
                    &own[NT - 5..],
                    &format!("{r} at chunk {k}"),
                );
            }
        }
    }
    ws.close(None).await.unwrap();

    // Chunk sizes are checked at the upgrade.
    let r = app
        .client
        .get(app.url(&format!("/v1/platforms/{pid}/stream?chunk=40")))
        .header("connection", "upgrade")
        .header("upgrade", "websocket")
        .header("sec-websocket-version", "13")
        .header("sec-websocket-key", "dGhlIHNhbXBsZSBub25jZQ==")
        .send()
        .await
        .unwrap();
    let m = expect_error(r, 422, "invalid_input").await;
    assert!(m.contains("between 1 and 32"), "{m}");
    let r = app.get("/v1/platforms/nope/stream").await;
    assert!(r.status().is_client_error());
}

#[tokio::test]
async fn a_varying_ic_window_starts_from_the_measured_motions() {
    let app = spawn_app().await;
    let ds = app
        .upload(four_response_npz(20, NT, true, 6), "varying")
        .await;
    let surge = train(&app, &ds, "surge", "fno").await;
    let pitch = train(&app, &ds, "pitch", "fno").await;
    let pid = create_platform_id(&app, json!({"models": {"surge": surge, "pitch": pitch}})).await;
    let n = 160;
    let record: Vec<f32> = (0..n).map(|i| (i as f32 * 0.17).cos()).collect();
    let motion = |d: usize| -> Vec<f32> {
        (0..n)
            .map(|i| 0.1 * (d + 1) as f32 * (i as f32 * 0.05).sin())
            .collect()
    };
    let measured = [motion(0), motion(1), motion(2)];
    let chunk = 8;
    let mut ws = connect(&app, &pid, &format!("?chunk={chunk}")).await;
    assert_eq!(next_json(&mut ws).await["chunk"], chunk);

    // No heave model: heave must be measured.
    send(&mut ws, json!({"eta": vec![0.0; chunk]}).to_string()).await;
    let e = next_json(&mut ws).await;
    assert!(error_message(&e).contains("measured.heave"), "{e}");

    let mut sent = 0;
    while sent + chunk <= n {
        let s = sent..sent + chunk;
        send(
            &mut ws,
            json!({"eta": &record[s.clone()], "measured": {
                "surge": &measured[0][s.clone()], "heave": &measured[1][s.clone()], "pitch": &measured[2][s]}})
            .to_string(),
        )
        .await;
        sent += chunk;
        let a = next_json(&mut ws).await;
        assert_eq!(a["type"], "prediction", "{a}");
        if sent >= NT + 8 {
            // The window's first sample and its neighbours are measured: the state is theirs.
            let s0 = sent - NT;
            let ic: Vec<f32> = (0..3)
                .map(|d| measured[d][s0])
                .chain((0..3).map(|d| (measured[d][s0 + 1] - measured[d][s0 - 1]) / (2.0 * 0.2)))
                .collect();
            let own = model_predict(
                &app,
                &pitch,
                json!({"eta": window(&record, sent, NT), "ic": ic}),
            )
            .await;
            let got = floats(&a["responses"]["pitch"]["values"]);
            for (g, o) in got.iter().zip(&own[NT - chunk..]) {
                assert!(
                    (g - o).abs() <= 1e-5 * o.abs().max(1.0),
                    "pitch {g} vs {o} at {sent}"
                );
            }
            assert!(a["initial_state"].as_str().unwrap().contains("history"));
        }
    }
}

/// A server whose accepted sockets have a small send buffer, so a client that stops reading fills
/// it after a few frames rather than megabytes.
async fn spawn_small_buffer_app() -> TestApp {
    let socket = tokio::net::TcpSocket::new_v4().unwrap();
    socket.set_send_buffer_size(4096).unwrap();
    socket.bind("127.0.0.1:0".parse().unwrap()).unwrap();
    common::spawn_app_on(socket.listen(64).unwrap()).await
}

#[tokio::test]
async fn a_client_that_stops_reading_is_disconnected_and_others_go_on() {
    let app = spawn_small_buffer_app().await;
    let ds = app
        .upload(four_response_npz(20, NT, false, 7), "twin")
        .await;
    let (pid, _) = platform_of(&app, &ds, &["heave"], "fno").await;
    let mut healthy = connect(&app, &pid, "").await;
    next_json(&mut healthy).await;

    // The slow client: a small receive buffer, sends big chunks, never reads.
    let socket = tokio::net::TcpSocket::new_v4().unwrap();
    socket.set_recv_buffer_size(4096).unwrap();
    let tcp = socket.connect(app.addr).await.unwrap();
    let url = format!("ws://{}/v1/platforms/{pid}/stream?chunk=32", app.addr);
    let (slow, _) = tokio_tungstenite::client_async(url, tcp).await.unwrap();
    let (mut slow_tx, mut slow_rx) = slow.split();
    let frame = json!({"eta": vec![0.123_456_7_f32; 32]}).to_string();
    let mut sent = 0;
    for _ in 0..1000 {
        match tokio::time::timeout(
            Duration::from_secs(5),
            slow_tx.send(Message::Text(frame.clone().into())),
        )
        .await
        {
            Ok(Ok(())) => sent += 1,
            _ => break,
        }
    }
    // Not reading, the client waits until the server gives up on it (bounded).
    let disconnected = |m: &str| {
        m.lines()
            .any(|l| l.starts_with("seakeep_stream_disconnects_total") && l.contains("not_reading"))
    };
    let mut waited = 0;
    loop {
        let m = app.get_text("/metrics").await;
        if disconnected(&m) {
            break;
        }
        waited += 1;
        assert!(
            waited < 300,
            "the server kept a client that read nothing for 30 s ({sent} chunks sent)"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    // The healthy stream is answered after the slow one was dropped.
    send(&mut healthy, json!({"eta": vec![0.1; 5]}).to_string()).await;
    assert_eq!(next_json(&mut healthy).await["type"], "prediction");
    // Reading now: what was buffered, then the end; far fewer answers than chunks sent.
    let mut answers = 0;
    let ended = tokio::time::timeout(Duration::from_secs(30), async {
        while let Some(Ok(m)) = slow_rx.next().await {
            if m.is_text() {
                answers += 1;
            }
        }
    })
    .await;
    assert!(
        ended.is_ok(),
        "the server kept the non-reading client connected"
    );
    assert!(sent > 32, "the client could send only {sent} chunks");
    assert!(
        answers < sent,
        "{answers} answers for {sent} chunks: nothing was bounded"
    );
    send(&mut healthy, json!({"eta": vec![0.2; 5]}).to_string()).await;
    assert_eq!(next_json(&mut healthy).await["type"], "prediction");
}

#[tokio::test]
async fn concurrent_streams_batched_together_each_get_their_own_window() {
    let app = spawn_app().await;
    let ds = app
        .upload(four_response_npz(20, NT, false, 9), "twin")
        .await;
    let (pid, models) = platform_of(&app, &ds, &["heave"], "fno").await;
    let records: Vec<Vec<f32>> = (0..6)
        .map(|s| {
            (0..40)
                .map(|i| ((i + 7 * s) as f32 * 0.3).sin() * (1.0 + s as f32))
                .collect()
        })
        .collect();
    // Six streams send their chunks at once, so the server's batches mix their windows.
    let runs = records.iter().map(|rec| {
        let app = &app;
        let pid = pid.clone();
        async move {
            let mut ws = connect(app, &pid, "?chunk=4").await;
            next_json(&mut ws).await;
            let mut answers = Vec::new();
            for k in 0..10 {
                send(&mut ws, json!({"eta": &rec[4 * k..4 * k + 4]}).to_string()).await;
                answers.push(floats(
                    &next_json(&mut ws).await["responses"]["heave"]["values"],
                ));
            }
            answers
        }
    });
    let all = futures_util::future::join_all(runs).await;
    for (rec, answers) in records.iter().zip(&all) {
        for (k, got) in answers.iter().enumerate() {
            let own = model_predict(
                &app,
                &models["heave"],
                json!({"eta": window(rec, 4 * k + 4, NT)}),
            )
            .await;
            assert_close(got, &own[NT - 4..], &format!("chunk {k}"));
        }
    }
}
