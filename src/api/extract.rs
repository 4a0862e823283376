//! Extractors whose rejections use the API's error shape: `ApiJson<T>` instead of axum's `Json<T>`,
//! so a malformed, mistyped or oversized body gets `{"error": ...}` with a message naming the problem,
//! and a whole number written as `2.0` counts as the integer it is.

use axum::extract::rejection::JsonRejection;
use axum::extract::{FromRequest, Request};
use axum::http::StatusCode;
use serde::de::DeserializeOwned;
use serde_json::Value;

use super::error::ApiError;

pub struct ApiJson<T>(pub T);

impl<S, T> FromRequest<S> for ApiJson<T>
where
    T: DeserializeOwned,
    S: Send + Sync,
{
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &S) -> Result<Self, Self::Rejection> {
        let mut value = match axum::Json::<Value>::from_request(req, state).await {
            Ok(axum::Json(value)) => value,
            Err(rejection) => return Err(json_rejection(rejection)),
        };
        whole_floats_to_integers(&mut value);
        serde_json::from_value(value)
            .map(ApiJson)
            .map_err(|e| ApiError::Unprocessable(format!("invalid request body: {e}")))
    }
}

/// JSON has one number type: `2.0` is the integer 2 to JSON Schema (the document's `"type": "integer"`
/// admits it), but serde refuses it for a `u64`. Whole floats within ±2^53 (where every integer has an
/// exact float) become integers before the body meets its Rust type; floats fields take either.
fn whole_floats_to_integers(value: &mut Value) {
    const EXACT: f64 = 9_007_199_254_740_992.0; // 2^53
    match value {
        Value::Number(n) if !(n.is_i64() || n.is_u64()) => {
            if let Some(x) = n.as_f64().filter(|x| x.fract() == 0.0 && x.abs() <= EXACT) {
                *n = serde_json::Number::from(x as i64);
            }
        }
        Value::Array(items) => items.iter_mut().for_each(whole_floats_to_integers),
        Value::Object(fields) => fields.values_mut().for_each(whole_floats_to_integers),
        _ => {}
    }
}

fn json_rejection(rejection: JsonRejection) -> ApiError {
    let detail = rejection.body_text();
    match rejection {
        JsonRejection::JsonDataError(_) => ApiError::Unprocessable(detail),
        JsonRejection::JsonSyntaxError(_) => ApiError::BadRequest(detail),
        JsonRejection::MissingJsonContentType(_) => ApiError::UnsupportedMediaType(
            "expected a request body with Content-Type: application/json".into(),
        ),
        JsonRejection::BytesRejection(b) if b.status() == StatusCode::PAYLOAD_TOO_LARGE => {
            ApiError::PayloadTooLarge(format!(
                "request body is larger than the server's limit ({detail})"
            ))
        }
        other => ApiError::BadRequest(other.body_text()),
    }
}

#[cfg(test)]
mod tests {
    use super::whole_floats_to_integers;
    use serde_json::json;

    #[test]
    fn whole_floats_become_integers_and_others_stay() {
        let mut v = json!({"seed": 7.0, "lr": 0.5, "n": [-3.0, 2.5, 4], "big": 1e300, "s": "2.0"});
        whole_floats_to_integers(&mut v);
        assert_eq!(
            v,
            json!({"seed": 7, "lr": 0.5, "n": [-3, 2.5, 4], "big": 1e300, "s": "2.0"})
        );
        assert!(v["seed"].is_u64() && v["n"][0].is_i64() && v["big"].is_f64());
        let seed: u64 = serde_json::from_value(v["seed"].clone()).unwrap();
        assert_eq!(seed, 7);
    }
}
