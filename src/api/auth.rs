//! Optional bearer-token authentication. When `--api-token` is set, every request that changes state or
//! asks for a prediction (any method but GET/HEAD/OPTIONS) needs `Authorization: Bearer <token>`; reads,
//! probes and /metrics stay open. The check runs once a request has matched an operation: an unknown
//! path is a 404 and a method no route has a 405 (with `Allow`), token or not, since neither names
//! anything the token guards (and every route is public in /openapi.json). Tokens are compared in constant time (over their SHA-256 digests, so
//! neither the content nor the length leaks through timing).

use axum::extract::{Request, State};
use axum::http::{header, HeaderMap, Method};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use sha2::{Digest, Sha256};

use super::error::ApiError;
use super::state::AppState;

pub async fn require_token(
    State(state): State<AppState>,
    request: Request,
    next: Next,
) -> Response {
    let Some(expected) = state.config.api_token.as_deref() else {
        return next.run(request).await;
    };
    if matches!(
        *request.method(),
        Method::GET | Method::HEAD | Method::OPTIONS
    ) {
        return next.run(request).await;
    }
    match bearer_token(request.headers()) {
        Some(token) if tokens_equal(token, expected) => next.run(request).await,
        // The Open Inference Protocol's routes answer in its error shape, `{"error": "..."}`.
        _ if request.uri().path().starts_with("/v2/") => {
            let mut r = (
                ApiError::Unauthorized.status(),
                axum::Json(serde_json::json!({"error": ApiError::Unauthorized.to_string()})),
            )
                .into_response();
            r.headers_mut().insert(
                header::WWW_AUTHENTICATE,
                axum::http::HeaderValue::from_static("Bearer"),
            );
            r
        }
        _ => ApiError::Unauthorized.into_response(),
    }
}

/// The token of an `Authorization: Bearer <token>` header, if the request has one.
pub fn bearer_token(headers: &HeaderMap) -> Option<&str> {
    headers
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| {
            v.strip_prefix("Bearer ")
                .or_else(|| v.strip_prefix("bearer "))
        })
        .map(str::trim)
}

/// Constant-time equality of two tokens.
pub fn tokens_equal(a: &str, b: &str) -> bool {
    let (da, db) = (Sha256::digest(a.as_bytes()), Sha256::digest(b.as_bytes()));
    da.iter()
        .zip(db.iter())
        .fold(0u8, |acc, (x, y)| acc | (x ^ y))
        == 0
}

#[cfg(test)]
mod tests {
    use super::tokens_equal;

    #[test]
    fn equal_and_unequal_tokens() {
        assert!(tokens_equal("s3cret", "s3cret"));
        assert!(!tokens_equal("s3cret", "s3cres"));
        assert!(!tokens_equal("s3cret", "s3cret-longer"));
        assert!(!tokens_equal("", "x"));
    }
}
