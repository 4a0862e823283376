//! `POST /v1/models/{id}/predict`: one wave record or a batch in, the predicted response and its time
//! grid out. A multi-response model answers every response it has (`responses`, as a platform does).
//! The same predictions in the Open Inference Protocol are in `api::oip`.

use std::collections::BTreeMap;

use axum::extract::{Path, State};
use axum::routing::post;
use axum::{Json, Router};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use utoipa::openapi::schema::{ObjectBuilder, Type};
use utoipa::{PartialSchema, ToSchema};

use super::error::{answers, ApiError};
use super::extract::ApiJson;
use super::openapi::ResourceId;
use super::state::AppState;
use crate::dataset::Response;
use crate::jobs::inference::PredictInput;
use crate::jobs::platform::output_block;
use crate::store::models::ModelRow;

pub fn router() -> Router<AppState> {
    Router::new().route("/v1/models/{id}/predict", post(predict))
}

/// A single record `[nt]` or a batch `[[nt], ...]`.
#[derive(Debug, Deserialize, Serialize, ToSchema)]
#[serde(untagged)]
pub enum Records {
    One(Vec<f32>),
    Many(Vec<Vec<f32>>),
}

impl Records {
    fn flatten(self, what: &str) -> Result<(Vec<f32>, usize, bool), ApiError> {
        match self {
            Records::One(v) => Ok((v, 1, true)),
            Records::Many(rows) => {
                let n = rows.len();
                if let Some(first) = rows.first() {
                    if let Some((i, r)) = rows
                        .iter()
                        .enumerate()
                        .find(|(_, r)| r.len() != first.len())
                    {
                        return Err(ApiError::Unprocessable(format!(
                            "{what} record {i} has {} values but record 0 has {}",
                            r.len(),
                            first.len()
                        )));
                    }
                }
                Ok((rows.into_iter().flatten().collect(), n, false))
            }
        }
    }
}

/// What `POST /v1/models/{id}/predict` takes.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub(super) struct PredictRequest {
    /// Wave elevation, m: one record of the model's nt points, or a batch
    eta: Records,
    /// Varying-IC models: 6 values per record (surge m, heave m, pitch deg, then their rates)
    #[serde(default)]
    ic: Option<Records>,
    /// deeponet-history: the first n_h true response values per record
    #[serde(default)]
    prefix: Option<Records>,
}

/// A single-response model answers response, unit and prediction; a multi-response model answers responses: {name: {unit, prediction}} for each of its responses
#[derive(Debug, Serialize, ToSchema)]
#[serde(untagged)]
pub enum Prediction {
    Single(SinglePrediction),
    Multi(MultiPrediction),
}

/// A single-response model's prediction
#[derive(Debug, Serialize, ToSchema)]
pub struct SinglePrediction {
    pub model_id: String,
    pub response: String,
    pub unit: &'static str,
    pub records: usize,
    pub t: Vec<f64>,
    pub prediction: Records,
    pub compute_ms: f64,
}

/// A multi-response model's prediction: every response it answers for, as a platform's prediction lists them
#[derive(Debug, Serialize, ToSchema)]
pub struct MultiPrediction {
    pub model_id: String,
    pub records: usize,
    pub t: Vec<f64>,
    #[schema(schema_with = responses_schema)]
    pub responses: BTreeMap<String, ResponsePrediction>,
    pub compute_ms: f64,
}

/// One response of a multi-response prediction.
#[derive(Debug, Serialize, ToSchema)]
pub struct ResponsePrediction {
    pub unit: &'static str,
    pub prediction: Records,
}

/// At least two responses (else it is a single-response model), each named as the API names them.
fn responses_schema() -> utoipa::openapi::Object {
    ObjectBuilder::new()
        .schema_type(Type::Object)
        .min_properties(Some(2))
        .property_names(Some(
            super::openapi::string_enum(Response::ALL.map(|r| r.name())).build(),
        ))
        .additional_properties(Some(ResponsePrediction::schema()))
        .build()
}

/// `[n * nt]` values as one record (`single`) or a batch of `n`.
fn records(values: &[f32], nt: usize, single: bool) -> Records {
    if single {
        Records::One(values[..nt.min(values.len())].to_vec())
    } else {
        Records::Many(values.chunks(nt).map(<[f32]>::to_vec).collect())
    }
}

/// A prediction body (a model's or a platform's) read from the JSON value its handler took, so that a
/// mistyped one is answered with what eta must be rather than the extractor's generic message.
pub(super) fn prediction_request<T: serde::de::DeserializeOwned>(
    body: Value,
) -> Result<T, ApiError> {
    serde_json::from_value(body).map_err(|e| {
        ApiError::Unprocessable(format!(
            "invalid prediction request: {e} (eta must be an array of numbers, or of arrays of numbers)"
        ))
    })
}

/// Predict the response for one wave record or a batch
///
/// A multi-response model answers every response it predicts (responses: {name: {unit, prediction}}); a single-response model its response, unit and prediction.
// The body is read as a Value, then by `prediction_request`.
#[utoipa::path(post, path = "/v1/models/{id}/predict", operation_id = "predict",
    params(ResourceId),
    request_body = PredictRequest,
    security(("bearer" = [])),
    responses(
        (status = 200, description = "Prediction", body = Prediction),
        answers::Predicting,
    ))]
pub(super) async fn predict(
    State(state): State<AppState>,
    Path(ResourceId { id }): Path<ResourceId>,
    ApiJson(body): ApiJson<Value>,
) -> Result<Json<Prediction>, ApiError> {
    let request: PredictRequest = prediction_request(body)?;
    let model = super::models::find_model(&state, &id).await?;
    let (eta, n, single) = request.eta.flatten("eta")?;
    let ic = request
        .ic
        .map(|r| r.flatten("ic").map(|(v, _, _)| v))
        .transpose()?;
    let prefix = request
        .prefix
        .map(|r| r.flatten("prefix").map(|(v, _, _)| v))
        .transpose()?;
    let nt = model.nt as usize;
    let prediction = state
        .inference
        .predict(&model, PredictInput { eta, n, ic, prefix })
        .await?;
    let t: Vec<f64> = (0..nt).map(|i| i as f64 * model.dt).collect();
    if model.outputs() > 1 {
        return Ok(Json(Prediction::Multi(MultiPrediction {
            records: n,
            t,
            responses: response_predictions(&model, &prediction.values, n, single)?,
            compute_ms: prediction.seconds * 1e3,
            model_id: model.id,
        })));
    }
    let unit = Response::parse(&model.response)
        .map(|r| r.unit())
        .unwrap_or("");
    Ok(Json(Prediction::Single(SinglePrediction {
        unit,
        records: n,
        t,
        prediction: records(&prediction.values, nt, single),
        compute_ms: prediction.seconds * 1e3,
        model_id: model.id,
        response: model.response,
    })))
}

/// Each output of a multi-response model's prediction (`[n, outputs * nt]`), by response name: its
/// unit and values (one record or a batch), in the shape of a platform's prediction.
fn response_predictions(
    model: &ModelRow,
    values: &[f32],
    n: usize,
    single: bool,
) -> Result<BTreeMap<String, ResponsePrediction>, ApiError> {
    let nt = model.nt as usize;
    let mut out = BTreeMap::new();
    for (o, name) in model.responses().into_iter().enumerate() {
        let block = output_block(values, n, model.outputs(), nt, o)?;
        let unit = Response::parse(&name).map(|r| r.unit()).unwrap_or("");
        out.insert(
            name,
            ResponsePrediction {
                unit,
                prediction: records(&block, nt, single),
            },
        );
    }
    Ok(out)
}
