//! `GET /v1/platforms/{id}/stream[?chunk=N]`: a WebSocket that runs the platform beside the sea. The
//! client sends JSON text frames `{"eta": [N samples], "measured": {"surge": [...]}?, "seq": k?}` at
//! the platform's dt; every frame gets exactly one answer, in order: `{"type": "prediction", ...}` with
//! each response over the chunk's samples and the update's compute time, or `{"type": "error", ...}`
//! naming what was wrong with the frame (the stream stays open). The window logic is
//! `jobs::platform_stream`. Answers go through a bounded queue: a client that stops reading is
//! disconnected once it fills (or a send stalls), and other streams never wait on it.

use std::time::{Duration, Instant};

use axum::extract::ws::rejection::WebSocketUpgradeRejection;
use axum::extract::ws::{CloseFrame, Message, WebSocket, WebSocketUpgrade};
use axum::extract::{Path, Query, State};
use axum::http::HeaderMap;
use axum::response::{IntoResponse, Response as HttpResponse};
use axum::routing::get;
use axum::Router;
use futures_util::{SinkExt, StreamExt};
use serde::Deserialize;
use serde_json::{json, Map, Value};
use utoipa::openapi::schema::{ObjectBuilder, Schema, Type};
use utoipa::openapi::RefOr;
use utoipa::{IntoParams, PartialSchema, ToSchema};

use super::error::{answers, ApiError};
use super::openapi::ResourceId;
use super::platforms::find_platform;
use super::state::AppState;
use crate::jobs::inference::InferenceError;
use crate::jobs::platform::{self, Platform};
use crate::jobs::platform_stream::{ChunkFrame, StreamWindow};

/// Answers queued for a client before it counts as not reading: about 30 s of one-second chunks.
pub const STREAM_QUEUE_FRAMES: usize = 32;
/// A send that makes no progress this long means the client stopped reading.
const SEND_STALL: Duration = Duration::from_secs(10);
/// Largest client frame: a chunk of half a 1,000-point window with measured motions is ~40 kB.
const MAX_FRAME_BYTES: usize = 1 << 20;

pub fn router() -> Router<AppState> {
    Router::new().route("/v1/platforms/{id}/stream", get(stream))
}

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
#[serde(deny_unknown_fields)]
pub(super) struct StreamQuery {
    /// Samples per chunk, 1 to nt/2 (default: one second of samples)
    // Text, parsed by the handler: its message says what a chunk must be.
    #[serde(default)]
    #[param(value_type = Option<ChunkSamples>, inline)]
    chunk: Option<String>,
    /// The API token, for clients that cannot set headers on a WebSocket (browsers); instead of Authorization: Bearer
    #[serde(default)]
    #[param(value_type = Option<String>, nullable = false)]
    access_token: Option<String>,
}

/// A chunk's sample count: a positive integer (the upper bound, nt/2, is the platform's).
pub(super) struct ChunkSamples;

impl PartialSchema for ChunkSamples {
    fn schema() -> RefOr<Schema> {
        ObjectBuilder::new()
            .schema_type(Type::Integer)
            .minimum(Some(1))
            .into()
    }
}

impl ToSchema for ChunkSamples {}

/// The WebSocket version of the handshake (RFC 6455: 13).
pub(super) struct WebSocketVersion;

impl PartialSchema for WebSocketVersion {
    fn schema() -> RefOr<Schema> {
        super::openapi::string_enum(["13"]).into()
    }
}

impl ToSchema for WebSocketVersion {}

/// A stream asks for predictions, so with `--api-token` set it needs the token, like the predict
/// routes: in `Authorization: Bearer` or, from a browser, in `?access_token=`. (The upgrade is a GET,
/// which the shared auth layer lets through.)
fn check_token(state: &AppState, headers: &HeaderMap, query: Option<&str>) -> Result<(), ApiError> {
    let Some(expected) = state.config.api_token.as_deref() else {
        return Ok(());
    };
    match super::auth::bearer_token(headers).or(query) {
        Some(t) if super::auth::tokens_equal(t, expected) => Ok(()),
        _ => Err(ApiError::Unauthorized),
    }
}

/// Live stream (WebSocket): eta chunks in, predicted responses out
#[utoipa::path(get, path = "/v1/platforms/{id}/stream", operation_id = "streamPlatform",
    description = "Upgrade to a WebSocket. The server first sends {\"type\": \"ready\", \"chunk\", \"dt\", \"nt\", \
        \"varying_ic\", \"responses\"}. The client then sends JSON text frames {\"eta\": [chunk samples, m], \
        \"measured\"?: {\"surge\": [...], \"heave\": [...], \"pitch\": [...], \"tension\": [...]}, \"seq\"?: n} at \
        the platform's dt. Every frame gets exactly one answer, in order: {\"type\": \"prediction\", \"seq\", \
        \"t\": [s], \"responses\": {name: {\"unit\", \"values\", \"std\"?}}, \"compute_ms\", \"window_filled\", \
        \"initial_state\"}, or {\"type\": \"error\", \"seq\", \"error\": {\"code\", \"message\"}} for a frame \
        with NaN, a wrong sample count or an unknown field (the stream stays open). The window holds the last nt \
        samples, zero (calm, at rest) before the stream starts. For varying-IC models the window's initial \
        state is the stream's history at its first sample: measured motions where sent, else the stream's own \
        earlier predictions (rates by central differences); a motion the platform has no model for must be \
        measured in every chunk. A client that stops reading is disconnected once 32 answers are queued. A \
        request that is not a WebSocket upgrade (Connection: upgrade, Upgrade: websocket, \
        Sec-WebSocket-Version: 13, Sec-WebSocket-Key) is refused with 400, after the token is checked.",
    params(ResourceId, StreamQuery,
        ("Connection" = String, Header, pattern = "[Uu][Pp][Gg][Rr][Aa][Dd][Ee]", description = "Must contain upgrade"),
        ("Upgrade" = String, Header, pattern = "^[Ww][Ee][Bb][Ss][Oo][Cc][Kk][Ee][Tt]$", description = "websocket"),
        ("Sec-WebSocket-Version" = inline(WebSocketVersion), Header),
        ("Sec-WebSocket-Key" = String, Header, description = "The client's handshake nonce (RFC 6455: 16 random bytes, base64)"),
    ),
    // The 32 answers are STREAM_QUEUE_FRAMES. The token is checked here, not by the shared auth
    // layer (which lets a GET through).
    security(("bearer" = [])),
    responses(
        (status = 101, description = "Switching to the WebSocket protocol"),
        answers::BadRequest,
        answers::Unauthorized,
        answers::NotFound,
        answers::Unprocessable,
    ))]
pub(super) async fn stream(
    State(state): State<AppState>,
    Path(ResourceId { id }): Path<ResourceId>,
    Query(q): Query<StreamQuery>,
    headers: HeaderMap,
    ws: Result<WebSocketUpgrade, WebSocketUpgradeRejection>,
) -> Result<HttpResponse, ApiError> {
    // The token first: a client without it learns that, not what its upgrade headers lack.
    check_token(&state, &headers, q.access_token.as_deref())?;
    let p = find_platform(&state, &id).await?;
    let chunk = match q.chunk.as_deref() {
        None => StreamWindow::default_chunk(p.shape()),
        Some(t) => t.trim().parse().map_err(|_| {
            ApiError::BadRequest(format!(
                "chunk must be a whole number of samples, got '{t}'"
            ))
        })?,
    };
    let responses: Vec<_> = p.responses.keys().copied().collect();
    let window =
        StreamWindow::new(p.shape(), chunk, &responses).map_err(ApiError::Unprocessable)?;
    let ws = match ws {
        Ok(ws) => ws,
        // axum's own status (400, or 426 where the connection cannot upgrade); the shared
        // middleware gives its text the API's error shape.
        Err(rejection) => return Ok(rejection.into_response()),
    };
    Ok(ws
        .max_message_size(MAX_FRAME_BYTES)
        .on_upgrade(move |socket| run(state, p, window, socket)))
}

fn error_frame(seq: Option<u64>, code: &str, message: &str) -> Value {
    json!({"type": "error", "seq": seq, "error": {"code": code, "message": message}})
}

/// The answer to one text frame.
async fn answer(state: &AppState, p: &Platform, window: &mut StreamWindow, text: &str) -> Value {
    let frame: ChunkFrame = match serde_json::from_str(text) {
        Ok(f) => f,
        Err(e) => {
            let hint = if text.contains("NaN") || text.contains("Infinity") {
                " (the frame holds NaN or Infinity: every sample must be a finite number)"
            } else {
                ""
            };
            return error_frame(
                None,
                "invalid_input",
                &format!("invalid chunk frame: {e}{hint}; expected {{\"eta\": [numbers], \"measured\"?: {{\"surge\": [numbers], ...}}, \"seq\"?: n}}"),
            );
        }
    };
    let seq = frame.seq;
    let chunk = match window.check(&frame) {
        Ok(c) => c,
        Err(m) => return error_frame(seq, "invalid_input", &m),
    };
    let started = Instant::now();
    let input = window.advance(&chunk);
    let prediction = match platform::predict_with(&state.inference, p, &input, true).await {
        Ok(pred) => pred,
        Err(e) => {
            // The samples are in the window; their unmeasured motions hold the last known value.
            window.hold_missing();
            let (code, m) = match e {
                InferenceError::Overloaded(slots) => (
                    "overloaded",
                    format!("all {slots} prediction slots are busy; this chunk was not predicted"),
                ),
                InferenceError::Invalid(m) => ("invalid_input", m),
                InferenceError::Internal(m) => {
                    tracing::error!(platform = %p.row.id, "stream prediction failed: {m}");
                    ("internal", "internal error".to_string())
                }
            };
            return error_frame(seq, code, &m);
        }
    };
    let responses = window.take_chunk(&prediction);
    let compute_ms = started.elapsed().as_secs_f64() * 1e3;
    metrics::histogram!("seakeep_stream_update_seconds").record(compute_ms / 1e3);
    let mut out = Map::new();
    for (r, values, std) in responses {
        let mut entry = json!({"unit": r.unit(), "values": values});
        if let Some(s) = std {
            entry["std"] = json!(s);
        }
        out.insert(r.name().to_string(), entry);
    }
    json!({
        "type": "prediction",
        "seq": seq,
        "t": window.chunk_times(),
        "responses": out,
        "compute_ms": compute_ms,
        "window_filled": window.filled(),
        "initial_state": window.ic_source(),
    })
}

async fn run(state: AppState, p: Platform, mut window: StreamWindow, socket: WebSocket) {
    let (mut sink, mut source) = socket.split();
    let (tx, mut rx) = tokio::sync::mpsc::channel::<Message>(STREAM_QUEUE_FRAMES);
    metrics::gauge!("seakeep_streams_open").increment(1.0);
    let hello = json!({
        "type": "ready", "platform_id": p.row.id, "chunk": window.chunk(), "dt": p.row.dt,
        "nt": p.row.nt, "varying_ic": p.row.varying_ic,
        "responses": p.responses.keys().map(|r| r.name()).collect::<Vec<_>>(),
    });
    let mut writer = tokio::spawn(async move {
        while let Some(m) = rx.recv().await {
            let closing = matches!(m, Message::Close(_));
            match tokio::time::timeout(SEND_STALL, sink.send(m)).await {
                Ok(Ok(())) if !closing => {}
                _ => break,
            }
        }
    });
    let _ = tx.try_send(Message::Text(hello.to_string().into()));
    let mut slow = false;
    let mut writer_done = false;
    loop {
        // A writer that gave up (a send stalled) ends the stream even while the client sends nothing.
        let msg = tokio::select! {
            m = source.next() => m,
            _ = &mut writer => {
                writer_done = true;
                slow = true;
                break;
            }
        };
        let Some(msg) = msg else { break };
        let reply = match msg {
            Ok(Message::Text(text)) => answer(&state, &p, &mut window, text.as_str()).await,
            Ok(Message::Binary(_)) => error_frame(
                None,
                "invalid_input",
                "binary frames are not read: send chunks as JSON text frames",
            ),
            Ok(Message::Close(_)) | Err(_) => break,
            Ok(_) => continue, // ping / pong: answered by the library
        };
        if tx
            .try_send(Message::Text(reply.to_string().into()))
            .is_err()
        {
            slow = true;
            break;
        }
    }
    if slow {
        // The queue is full, so the client has not read for a while: drop the connection now rather
        // than let its answers pile up.
        metrics::counter!("seakeep_stream_disconnects_total", "reason" => "not_reading")
            .increment(1);
        tracing::warn!(platform = %p.row.id, "stream client stopped reading; disconnected");
        if !writer_done {
            writer.abort();
        }
    } else {
        let _ = tx.try_send(Message::Close(Some(CloseFrame {
            code: 1000,
            reason: "".into(),
        })));
        drop(tx);
        let _ = tokio::time::timeout(SEND_STALL, writer).await;
    }
    metrics::gauge!("seakeep_streams_open").decrement(1.0);
}
