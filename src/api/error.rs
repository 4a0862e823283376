//! The API's one error type. Every handler returns `Result<_, ApiError>`; each kind maps to one status
//! code in one `match`, and the body is always `{"error": {"code": "...", "message": "..."}}`.
//! Internal errors are logged with their chain and reach the client only as "internal error".

use axum::http::{header, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use serde::Serialize;
use utoipa::ToSchema;

#[derive(Debug, thiserror::Error)]
pub enum ApiError {
    /// Malformed request: unparsable JSON, a missing field, a bad query parameter.
    #[error("{0}")]
    BadRequest(String),
    #[error("missing or invalid bearer token")]
    Unauthorized,
    #[error("{0}")]
    NotFound(String),
    #[error("method {method} is not allowed on {path}")]
    MethodNotAllowed { method: String, path: String },
    /// The request conflicts with the resource's state (cancel a finished job, delete a dataset in use).
    #[error("{0}")]
    Conflict(String),
    #[error("{0}")]
    PayloadTooLarge(String),
    #[error("{0}")]
    UnsupportedMediaType(String),
    /// Well-formed but invalid content: wrong record length, NaN, unknown model kind.
    #[error("{0}")]
    Unprocessable(String),
    /// Busy: every prediction slot taken, or the job queue full. `reason` says which.
    #[error("{reason}; retry after {retry_after_s} s")]
    Overloaded { reason: String, retry_after_s: u64 },
    #[error("{0}")]
    NotReady(String),
    #[error("internal error")]
    Internal(#[source] anyhow::Error),
}

impl ApiError {
    /// The 404 of a resource that is not there: "no dataset with id 'x'".
    pub fn no(what: &str, id: &str) -> ApiError {
        ApiError::NotFound(format!("no {what} with id '{id}'"))
    }

    pub fn status(&self) -> StatusCode {
        match self {
            ApiError::BadRequest(_) => StatusCode::BAD_REQUEST,
            ApiError::Unauthorized => StatusCode::UNAUTHORIZED,
            ApiError::NotFound(_) => StatusCode::NOT_FOUND,
            ApiError::MethodNotAllowed { .. } => StatusCode::METHOD_NOT_ALLOWED,
            ApiError::Conflict(_) => StatusCode::CONFLICT,
            ApiError::PayloadTooLarge(_) => StatusCode::PAYLOAD_TOO_LARGE,
            ApiError::UnsupportedMediaType(_) => StatusCode::UNSUPPORTED_MEDIA_TYPE,
            ApiError::Unprocessable(_) => StatusCode::UNPROCESSABLE_ENTITY,
            ApiError::Overloaded { .. } => StatusCode::TOO_MANY_REQUESTS,
            ApiError::NotReady(_) => StatusCode::SERVICE_UNAVAILABLE,
            ApiError::Internal(_) => StatusCode::INTERNAL_SERVER_ERROR,
        }
    }

    /// The stable machine-readable code clients branch on.
    pub fn code(&self) -> ErrorCode {
        code_for_status(self.status())
    }
}

/// The stable machine-readable code clients branch on, one per status.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum ErrorCode {
    BadRequest,
    Unauthorized,
    NotFound,
    MethodNotAllowed,
    Conflict,
    PayloadTooLarge,
    UnsupportedMediaType,
    InvalidInput,
    Overloaded,
    NotReady,
    Internal,
    Error,
    Timeout,
}

/// One code per status, shared with the fallback that rewrites non-JSON error bodies.
pub fn code_for_status(status: StatusCode) -> ErrorCode {
    match status.as_u16() {
        400 => ErrorCode::BadRequest,
        401 => ErrorCode::Unauthorized,
        404 => ErrorCode::NotFound,
        405 => ErrorCode::MethodNotAllowed,
        408 => ErrorCode::Timeout,
        409 => ErrorCode::Conflict,
        413 => ErrorCode::PayloadTooLarge,
        415 => ErrorCode::UnsupportedMediaType,
        422 => ErrorCode::InvalidInput,
        429 => ErrorCode::Overloaded,
        503 => ErrorCode::NotReady,
        500..=599 => ErrorCode::Internal,
        _ => ErrorCode::Error,
    }
}

/// The body of every error under /v1.
#[derive(Debug, Serialize, ToSchema)]
#[schema(as = Error)]
pub struct ErrorBody {
    #[schema(inline)]
    pub error: ErrorDetail,
}

#[derive(Debug, Serialize, ToSchema)]
pub struct ErrorDetail {
    #[schema(inline)]
    pub code: ErrorCode,
    pub message: String,
}

pub fn error_body(status: StatusCode, message: &str) -> Response {
    let body = ErrorBody {
        error: ErrorDetail {
            code: code_for_status(status),
            message: message.to_string(),
        },
    };
    (status, axum::Json(body)).into_response()
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let status = self.status();
        if let ApiError::Internal(err) = &self {
            tracing::error!(error = format!("{err:#}"), "internal error");
        }
        let mut response = error_body(status, &self.to_string());
        match &self {
            ApiError::Overloaded { retry_after_s, .. } => {
                if let Ok(v) = HeaderValue::from_str(&retry_after_s.to_string()) {
                    response.headers_mut().insert(header::RETRY_AFTER, v);
                }
            }
            ApiError::Unauthorized => {
                response
                    .headers_mut()
                    .insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer"));
            }
            _ => {}
        }
        response
    }
}

impl From<crate::store::jobs::QueueFull> for ApiError {
    fn from(full: crate::store::jobs::QueueFull) -> Self {
        ApiError::Overloaded {
            reason: format!(
                "the job queue is full ({} jobs queued, limit {} set by --max-queued-jobs)",
                full.queued, full.limit
            ),
            retry_after_s: QUEUE_RETRY_AFTER_S,
        }
    }
}

/// What a client refused for a full queue is told to wait: about one short job's time.
pub const QUEUE_RETRY_AFTER_S: u64 = 30;

impl From<crate::store::StoreError> for ApiError {
    fn from(err: crate::store::StoreError) -> Self {
        ApiError::Internal(err.into())
    }
}

impl From<crate::dataset::DatasetError> for ApiError {
    fn from(err: crate::dataset::DatasetError) -> Self {
        use crate::dataset::DatasetError as D;
        match err {
            D::Io { .. } => ApiError::Internal(err.into()),
            D::TooLarge { .. } => ApiError::PayloadTooLarge(err.to_string()),
            D::UnknownFormat(_) => ApiError::UnsupportedMediaType(err.to_string()),
            other => ApiError::Unprocessable(other.to_string()),
        }
    }
}

impl From<crate::jobs::ingest::IngestError> for ApiError {
    fn from(err: crate::jobs::ingest::IngestError) -> Self {
        use crate::jobs::ingest::IngestError as I;
        match err {
            I::Dataset(d) => d.into(),
            I::Store(s) => s.into(),
            I::Io(m) => ApiError::Internal(anyhow::anyhow!(m)),
            I::Artifact(a) => ApiError::Internal(a.into()),
        }
    }
}

/// A looked-up resource, or `ApiError::no` when it is not there.
pub trait OrNotFound<T> {
    fn or_not_found(self, what: &str, id: &str) -> Result<T, ApiError>;
}

impl<T> OrNotFound<T> for Option<T> {
    fn or_not_found(self, what: &str, id: &str) -> Result<T, ApiError> {
        self.ok_or_else(|| ApiError::no(what, id))
    }
}

/// A prediction's failure: a full queue is a 429 with Retry-After, a request the model cannot take a
/// 422, anything else a 500.
impl From<crate::jobs::inference::InferenceError> for ApiError {
    fn from(e: crate::jobs::inference::InferenceError) -> ApiError {
        use crate::jobs::inference::InferenceError as E;
        match e {
            E::Overloaded(slots) => ApiError::Overloaded {
                reason: format!(
                    "all {slots} prediction slots are busy (--max-concurrent-predictions)"
                ),
                retry_after_s: 1,
            },
            E::Invalid(m) => ApiError::Unprocessable(m),
            E::Internal(m) => ApiError::Internal(anyhow::anyhow!(m)),
        }
    }
}

/// The error answers many operations share, stated once: an operation lists those it can give beside
/// its own, `responses((status = 200, ...), answers::BadRequest, answers::NotFound)`. Each is an
/// `ErrorBody` under its status; nothing constructs them (the handlers answer `ApiError`s).
#[allow(dead_code)]
pub mod answers {
    use std::collections::BTreeMap;

    use utoipa::openapi::{RefOr, Response};
    use utoipa::IntoResponses;

    use super::ErrorBody;

    #[derive(IntoResponses)]
    #[response(
        status = 400,
        description = "Malformed request (unparsable JSON, bad query parameter)"
    )]
    pub struct BadRequest(ErrorBody);

    #[derive(IntoResponses)]
    #[response(status = 401, description = "Missing or wrong bearer token")]
    pub struct Unauthorized(ErrorBody);

    #[derive(IntoResponses)]
    #[response(status = 404, description = "Unknown id")]
    pub struct NotFound(ErrorBody);

    #[derive(IntoResponses)]
    #[response(status = 413, description = "Body larger than the configured limit")]
    pub struct PayloadTooLarge(ErrorBody);

    #[derive(IntoResponses)]
    #[response(
        status = 415,
        description = "Wrong content type or unrecognised file format"
    )]
    pub struct UnsupportedMediaType(ErrorBody);

    #[derive(IntoResponses)]
    #[response(status = 422, description = "Well-formed but invalid content")]
    pub struct Unprocessable(ErrorBody);

    /// An operation that enqueues a job, with the queue at `--max-queued-jobs`.
    #[derive(IntoResponses)]
    #[response(
        status = 429,
        description = "The job queue is full (--max-queued-jobs); retry after the Retry-After seconds. Nothing was enqueued.",
        headers(("Retry-After" = u64, description = "Seconds to wait"))
    )]
    pub struct QueueFull(ErrorBody);

    /// The answers of a group: the union of its members' (each status written once, above).
    fn union<const N: usize>(groups: [Answers; N]) -> Answers {
        groups.into_iter().flatten().collect()
    }

    type Answers = BTreeMap<String, RefOr<Response>>;

    /// What any operation that reads a JSON body can answer besides its own: 400, 413, 415, 422.
    pub struct JsonBody;

    impl IntoResponses for JsonBody {
        fn responses() -> Answers {
            union([
                BadRequest::responses(),
                PayloadTooLarge::responses(),
                UnsupportedMediaType::responses(),
                Unprocessable::responses(),
            ])
        }
    }

    /// What a prediction (of a model or a platform) can answer besides its 200: a JSON body's answers,
    /// 401, 404 for an unknown id, and 429 while every prediction slot stays busy.
    pub struct Predicting;

    impl IntoResponses for Predicting {
        fn responses() -> Answers {
            union([
                JsonBody::responses(),
                Unauthorized::responses(),
                NotFound::responses(),
                Overloaded::responses(),
            ])
        }
    }

    /// What an operation that enqueues a job from a JSON body can answer besides its own: a JSON body's
    /// answers, 401, and 429 when the queue is full.
    pub struct Enqueueing;

    impl IntoResponses for Enqueueing {
        fn responses() -> Answers {
            union([
                JsonBody::responses(),
                Unauthorized::responses(),
                QueueFull::responses(),
            ])
        }
    }

    #[derive(IntoResponses)]
    #[response(
        status = 429,
        description = "Overloaded; retry after the Retry-After seconds",
        headers(("Retry-After" = i64))
    )]
    pub struct Overloaded(ErrorBody);
}
