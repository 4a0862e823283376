//! `POST /v1/models/{id}/predict`: one wave record or a batch in, the predicted response and its time
//! grid out. Also the Open Inference Protocol (KServe v2) under `/v2`, so KServe and Triton clients work
//! unchanged: `/v2/health/{live,ready}`, `/v2/models/{name}[/ready]`, `/v2/models/{name}/infer`.
//! A multi-response model answers every response it has (`responses`, as a platform does; one OIP
//! output each).

use std::collections::BTreeMap;

use axum::extract::{Path, State};
use axum::response::{IntoResponse, Response as HttpResponse};
use axum::routing::{get, post};
use axum::{Json, Router};
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use utoipa::openapi::schema::{ObjectBuilder, Type};
use utoipa::{PartialSchema, ToSchema};

use super::error::{ApiError, ErrorBody};
use super::extract::ApiJson;
use super::openapi::ResourceId;
use super::state::AppState;
use crate::build_info;
use crate::dataset::Response;
use crate::jobs::inference::{InferenceError, PredictInput};
use crate::jobs::platform::output_block;
use crate::store::models::ModelRow;

pub fn router() -> Router<AppState> {
    Router::new()
        .route("/v1/models/{id}/predict", post(predict))
        .route("/v2", get(oip_server))
        .route("/v2/health/live", get(oip_live))
        .route("/v2/health/ready", get(oip_ready))
        .route("/v2/models/{name}", get(oip_model))
        .route("/v2/models/{name}/ready", get(oip_model_ready))
        .route("/v2/models/{name}/infer", post(oip_infer))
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

fn inference_error(e: InferenceError) -> ApiError {
    match e {
        InferenceError::Overloaded(slots) => ApiError::Overloaded {
            reason: format!("all {slots} prediction slots are busy (--max-concurrent-predictions)"),
            retry_after_s: 1,
        },
        InferenceError::Invalid(m) => ApiError::Unprocessable(m),
        InferenceError::Internal(m) => ApiError::Internal(anyhow::anyhow!(m)),
    }
}

/// Predict the response for one wave record or a batch
///
/// A multi-response model answers every response it predicts (responses: {name: {unit, prediction}}); a single-response model its response, unit and prediction.
// The body is read as a Value and then as PredictRequest, so that a mistyped one gets this
// handler's message (what eta must be) rather than the extractor's.
#[utoipa::path(post, path = "/v1/models/{id}/predict", operation_id = "predict",
    params(ResourceId),
    request_body = PredictRequest,
    security(("bearer" = [])),
    responses(
        (status = 200, description = "Prediction", body = Prediction),
        (status = 400, description = "Malformed request (unparsable JSON, bad query parameter)", body = ErrorBody),
        (status = 401, description = "Missing or wrong bearer token", body = ErrorBody),
        (status = 404, description = "Unknown id", body = ErrorBody),
        (status = 413, description = "Body larger than the configured limit", body = ErrorBody),
        (status = 415, description = "Wrong content type or unrecognised file format", body = ErrorBody),
        (status = 422, description = "Well-formed but invalid content", body = ErrorBody),
        (status = 429, description = "Overloaded; retry after the Retry-After seconds", body = ErrorBody,
            headers(("Retry-After" = i64))),
    ))]
pub(super) async fn predict(
    State(state): State<AppState>,
    Path(ResourceId { id }): Path<ResourceId>,
    ApiJson(body): ApiJson<Value>,
) -> Result<Json<Prediction>, ApiError> {
    let request: PredictRequest = serde_json::from_value(body)
        .map_err(|e| ApiError::Unprocessable(format!("invalid prediction request: {e} (eta must be an array of numbers, or of arrays of numbers)")))?;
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
        .await
        .map_err(inference_error)?;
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
        let block = output_block(values, n, model.outputs(), nt, o).map_err(inference_error)?;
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

/// Errors in the Open Inference Protocol's shape: `{"error": "message"}` with the same status codes.
struct OipError(ApiError);

impl IntoResponse for OipError {
    fn into_response(self) -> HttpResponse {
        let status = self.0.status();
        if let ApiError::Internal(e) = &self.0 {
            tracing::error!(error = format!("{e:#}"), "internal error");
        }
        let mut r = (status, Json(json!({"error": self.0.to_string()}))).into_response();
        if let ApiError::Overloaded { retry_after_s, .. } = self.0 {
            if let Ok(v) = retry_after_s.to_string().parse() {
                r.headers_mut().insert(axum::http::header::RETRY_AFTER, v);
            }
        }
        r
    }
}

impl From<ApiError> for OipError {
    fn from(e: ApiError) -> Self {
        OipError(e)
    }
}

async fn oip_server() -> Json<Value> {
    Json(json!({"name": "seakeep", "version": build_info::VERSION, "extensions": []}))
}

async fn oip_live() -> Json<Value> {
    Json(json!({"live": true}))
}

async fn oip_ready(State(state): State<AppState>) -> Result<Json<Value>, OipError> {
    state
        .store
        .ping()
        .await
        .map_err(|e| OipError(ApiError::NotReady(format!("store is not reachable: {e}"))))?;
    Ok(Json(json!({"live": true, "ready": true})))
}

/// A platform of this name or id, when no model has it: a platform is served as one model with an
/// output per response.
async fn oip_platform(
    state: &AppState,
    name: &str,
) -> Result<Option<crate::jobs::platform::Platform>, OipError> {
    if state
        .store
        .model_by_id_or_name(name)
        .await
        .map_err(ApiError::from)?
        .is_some()
    {
        return Ok(None);
    }
    Ok(super::platforms::platform_by_name(state, name).await?)
}

async fn oip_find(state: &AppState, name: &str) -> Result<ModelRow, OipError> {
    state
        .store
        .model_by_id_or_name(name)
        .await
        .map_err(ApiError::from)?
        .ok_or_else(|| {
            OipError(ApiError::NotFound(format!(
                "no model named or with id '{name}'"
            )))
        })
}

async fn oip_model(
    State(state): State<AppState>,
    Path(name): Path<String>,
) -> Result<Json<Value>, OipError> {
    if let Some(p) = oip_platform(&state, &name).await? {
        return Ok(Json(super::platforms::oip_metadata(&p)));
    }
    let m = oip_find(&state, &name).await?;
    let mut inputs = vec![json!({"name": "eta", "datatype": "FP32", "shape": [-1, m.nt]})];
    if m.varying_ic {
        inputs.push(json!({"name": "ic", "datatype": "FP32", "shape": [-1, 6]}));
    }
    Ok(Json(json!({
        "name": m.name,
        "versions": [m.id],
        "platform": "seakeep-libtorch",
        "inputs": inputs,
        "outputs": m.responses().iter()
            .map(|r| json!({"name": r, "datatype": "FP32", "shape": [-1, m.nt]}))
            .collect::<Vec<_>>(),
    })))
}

async fn oip_model_ready(
    State(state): State<AppState>,
    Path(name): Path<String>,
) -> Result<Json<Value>, OipError> {
    if let Some(p) = oip_platform(&state, &name).await? {
        return Ok(Json(json!({"name": p.row.name, "ready": true})));
    }
    let m = oip_find(&state, &name).await?;
    Ok(Json(json!({"name": m.name, "ready": true})))
}

#[derive(Debug, Deserialize)]
struct OipTensor {
    name: String,
    shape: Vec<i64>,
    datatype: String,
    data: Value,
}

#[derive(Debug, Deserialize)]
struct OipRequest {
    #[serde(default)]
    id: Option<String>,
    inputs: Vec<OipTensor>,
}

/// Flattens OIP tensor data (flat or nested to match `shape`) into f32 values, checking its length.
fn oip_values(t: &OipTensor) -> Result<Vec<f32>, ApiError> {
    if !matches!(t.datatype.as_str(), "FP32" | "FP64") {
        return Err(ApiError::BadRequest(format!(
            "input '{}' has datatype {}; seakeep takes FP32 or FP64",
            t.name, t.datatype
        )));
    }
    let mut out = Vec::new();
    fn walk(v: &Value, out: &mut Vec<f32>, name: &str) -> Result<(), ApiError> {
        match v {
            Value::Array(items) => items.iter().try_for_each(|i| walk(i, out, name)),
            Value::Number(n) => {
                out.push(n.as_f64().unwrap_or(f64::NAN) as f32);
                Ok(())
            }
            other => Err(ApiError::BadRequest(format!(
                "input '{name}' data holds {other}, not a number"
            ))),
        }
    }
    walk(&t.data, &mut out, &t.name)?;
    let expected: i64 = t.shape.iter().product();
    if t.shape.iter().any(|d| *d < 0) || expected as usize != out.len() {
        return Err(ApiError::BadRequest(format!(
            "input '{}' has shape {:?} but {} values",
            t.name,
            t.shape,
            out.len()
        )));
    }
    Ok(out)
}

async fn oip_infer(
    State(state): State<AppState>,
    Path(name): Path<String>,
    body: Result<ApiJson<Value>, ApiError>,
) -> Result<Json<Value>, OipError> {
    // A body refused before parsing (wrong content type, malformed, too large) answers in the
    // protocol's error shape too.
    let ApiJson(body) = body?;
    let request: OipRequest = serde_json::from_value(body).map_err(|e| {
        OipError(ApiError::BadRequest(format!(
            "invalid inference request: {e}"
        )))
    })?;
    let find = |n: &str| request.inputs.iter().find(|t| t.name == n);
    if let Some(p) = oip_platform(&state, &name).await? {
        return oip_infer_platform(&state, &p, &request, find("eta"), find("ic")).await;
    }
    let m = oip_find(&state, &name).await?;
    let eta_t = find("eta").ok_or_else(|| {
        OipError(ApiError::BadRequest(
            "the request needs an input named 'eta'".into(),
        ))
    })?;
    let eta = oip_values(eta_t)?;
    let n = match eta_t.shape.as_slice() {
        [b, t] if *t == m.nt => *b as usize,
        [t] if *t == m.nt => 1,
        other => {
            return Err(OipError(ApiError::BadRequest(format!(
                "input 'eta' must have shape [batch, {}]; got {other:?}",
                m.nt
            ))))
        }
    };
    let ic = find("ic").map(oip_values).transpose()?;
    let prediction = state
        .inference
        .predict(
            &m,
            PredictInput {
                eta,
                n,
                ic,
                prefix: None,
            },
        )
        .await
        .map_err(|e| OipError(inference_error(e)))?;
    let id = request
        .id
        .unwrap_or_else(|| uuid::Uuid::new_v4().to_string());
    if m.outputs() > 1 {
        let mut outputs = Vec::with_capacity(m.outputs());
        for (o, r) in m.responses().iter().enumerate() {
            let data = output_block(&prediction.values, n, m.outputs(), m.nt as usize, o)
                .map_err(|e| OipError(inference_error(e)))?;
            outputs.push(json!({"name": r, "datatype": "FP32", "shape": [n, m.nt], "data": data}));
        }
        return Ok(Json(json!({
            "model_name": m.name, "model_version": m.id, "id": id, "outputs": outputs,
        })));
    }
    Ok(Json(json!({
        "model_name": m.name,
        "model_version": m.id,
        "id": id,
        "outputs": [{"name": m.response, "datatype": "FP32", "shape": [n, m.nt], "data": prediction.values}],
    })))
}

async fn oip_infer_platform(
    state: &AppState,
    p: &crate::jobs::platform::Platform,
    request: &OipRequest,
    eta_t: Option<&OipTensor>,
    ic_t: Option<&OipTensor>,
) -> Result<Json<Value>, OipError> {
    let eta_t = eta_t.ok_or_else(|| {
        OipError(ApiError::BadRequest(
            "the request needs an input named 'eta'".into(),
        ))
    })?;
    let eta = oip_values(eta_t)?;
    let nt = p.row.nt;
    let n = match eta_t.shape.as_slice() {
        [b, t] if *t == nt => *b as usize,
        [t] if *t == nt => 1,
        other => {
            return Err(OipError(ApiError::BadRequest(format!(
                "input 'eta' must have shape [batch, {nt}]; got {other:?}"
            ))))
        }
    };
    let ic = ic_t.map(oip_values).transpose()?;
    let input = PredictInput {
        eta,
        n,
        ic,
        prefix: None,
    };
    let prediction = crate::jobs::platform::predict(&state.inference, p, &input)
        .await
        .map_err(|e| OipError(inference_error(e)))?;
    Ok(Json(json!({
        "model_name": p.row.name,
        "model_version": p.row.id,
        "id": request.id.clone().unwrap_or_else(|| uuid::Uuid::new_v4().to_string()),
        "outputs": super::platforms::oip_outputs(&prediction, n, nt as usize),
    })))
}
