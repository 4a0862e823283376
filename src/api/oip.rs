//! The Open Inference Protocol (KServe v2) under `/v2`, so KServe and Triton clients work unchanged:
//! `/v2`, `/v2/health/{live,ready}`, `/v2/models/{name}[/ready]`, `/v2/models/{name}/infer`. A model
//! or a platform is served by id or name; a multi-response model and a platform answer one output
//! tensor per response (a platform's ensemble also `{response}_std`). Errors take the protocol's shape,
//! `{"error": "message"}`, with the statuses of the rest of the API.

use axum::extract::{Path, State};
use axum::response::{IntoResponse, Response as HttpResponse};
use axum::routing::{get, post};
use axum::{Json, Router};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use utoipa::{IntoParams, ToSchema};

use super::error::ApiError;
use super::extract::ApiJson;
use super::state::AppState;
use crate::build_info;
use crate::jobs::inference::PredictInput;
use crate::jobs::platform::{output_block, Platform, PlatformPrediction};
use crate::store::models::ModelRow;

pub fn router() -> Router<AppState> {
    Router::new()
        .route("/v2", get(oip_server))
        .route("/v2/health/live", get(oip_live))
        .route("/v2/health/ready", get(oip_ready))
        .route("/v2/models/{name}", get(oip_model))
        .route("/v2/models/{name}/ready", get(oip_model_ready))
        .route("/v2/models/{name}/infer", post(oip_infer))
}

/// The protocol's error body.
#[derive(Debug, Serialize, ToSchema)]
#[schema(as = OipError)]
pub struct OipErrorBody {
    pub error: String,
}

/// Errors in the Open Inference Protocol's shape: `{"error": "message"}` with the same status codes.
pub(super) struct OipError(ApiError);

impl IntoResponse for OipError {
    fn into_response(self) -> HttpResponse {
        let status = self.0.status();
        if let ApiError::Internal(e) = &self.0 {
            tracing::error!(error = format!("{e:#}"), "internal error");
        }
        let body = OipErrorBody {
            error: self.0.to_string(),
        };
        let mut r = (status, Json(body)).into_response();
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

/// Server metadata.
#[derive(Debug, Serialize, ToSchema)]
pub struct OipServer {
    pub name: &'static str,
    pub version: &'static str,
    /// Protocol extensions supported: none
    pub extensions: Vec<String>,
}

/// OIP server metadata
#[utoipa::path(get, path = "/v2", operation_id = "oipServer",
    responses((status = 200, description = "Server", body = OipServer)))]
pub(super) async fn oip_server() -> Json<OipServer> {
    Json(OipServer {
        name: "seakeep",
        version: build_info::VERSION,
        extensions: Vec::new(),
    })
}

/// Liveness.
#[derive(Debug, Serialize, ToSchema)]
pub struct OipLive {
    pub live: bool,
}

/// OIP liveness
#[utoipa::path(get, path = "/v2/health/live", operation_id = "oipLive",
    responses((status = 200, description = "Live", body = OipLive)))]
pub(super) async fn oip_live() -> Json<OipLive> {
    Json(OipLive { live: true })
}

/// Readiness: the store answers.
#[derive(Debug, Serialize, ToSchema)]
pub struct OipReady {
    pub live: bool,
    pub ready: bool,
}

/// OIP readiness
#[utoipa::path(get, path = "/v2/health/ready", operation_id = "oipReady",
    responses(
        (status = 200, description = "Ready", body = OipReady),
        (status = 503, description = "Not ready", body = OipErrorBody),
    ))]
pub(super) async fn oip_ready(State(state): State<AppState>) -> Result<Json<OipReady>, OipError> {
    super::health::store_reachable(&state)
        .await
        .map_err(OipError)?;
    Ok(Json(OipReady {
        live: true,
        ready: true,
    }))
}

/// The `{name}` of a model or platform.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Path)]
pub(super) struct ModelName {
    /// Model id or name
    name: String,
}

/// What a `{name}` under `/v2/models` serves: a model of that name or id, else a platform (served as
/// one model with an output per response). One store lookup each, on every request of the protocol.
enum Served {
    Model(ModelRow),
    Platform(Platform),
}

async fn served(state: &AppState, name: &str) -> Result<Served, OipError> {
    if let Some(m) = state
        .store
        .model_by_id_or_name(name)
        .await
        .map_err(ApiError::from)?
    {
        return Ok(Served::Model(m));
    }
    match super::platforms::platform_by_name(state, name).await? {
        Some(p) => Ok(Served::Platform(p)),
        None => Err(OipError(ApiError::NotFound(format!(
            "no model named or with id '{name}'"
        )))),
    }
}

/// A tensor's name, type and shape (-1: any batch size).
#[derive(Debug, Serialize, ToSchema)]
pub struct OipTensorMetadata {
    pub name: String,
    pub datatype: &'static str,
    pub shape: Vec<i64>,
}

impl OipTensorMetadata {
    fn fp32(name: impl Into<String>, shape: Vec<i64>) -> OipTensorMetadata {
        OipTensorMetadata {
            name: name.into(),
            datatype: "FP32",
            shape,
        }
    }

    /// The inputs of a model or platform of records of `nt` points: `eta`, and `ic` for varying
    /// initial conditions.
    fn inputs(nt: i64, varying_ic: bool) -> Vec<OipTensorMetadata> {
        let mut inputs = vec![Self::fp32("eta", vec![-1, nt])];
        if varying_ic {
            inputs.push(Self::fp32("ic", vec![-1, 6]));
        }
        inputs
    }
}

/// Model metadata.
#[derive(Debug, Serialize, ToSchema)]
#[schema(as = OipModel)]
pub struct OipModelMetadata {
    pub name: String,
    pub versions: Vec<String>,
    /// seakeep-libtorch (a model) or seakeep-platform
    pub platform: &'static str,
    pub inputs: Vec<OipTensorMetadata>,
    pub outputs: Vec<OipTensorMetadata>,
}

/// A platform's metadata: one output per response, and `{response}_std` for an ensemble's.
fn platform_metadata(p: &Platform) -> OipModelMetadata {
    let nt = p.row.nt;
    let mut outputs = Vec::new();
    for (r, models) in &p.responses {
        outputs.push(OipTensorMetadata::fp32(r.name(), vec![-1, nt]));
        if models.len() > 1 {
            outputs.push(OipTensorMetadata::fp32(
                format!("{}_std", r.name()),
                vec![-1, nt],
            ));
        }
    }
    OipModelMetadata {
        name: p.row.name.clone(),
        versions: vec![p.row.id.clone()],
        platform: "seakeep-platform",
        inputs: OipTensorMetadata::inputs(nt, p.row.varying_ic),
        outputs,
    }
}

/// OIP model metadata
///
/// A model or a platform by name or id; outputs lists one tensor per response a multi-response model
/// or a platform predicts (for a platform's ensemble also {response}_std)
#[utoipa::path(get, path = "/v2/models/{name}", operation_id = "oipModel",
    params(ModelName),
    responses(
        (status = 200, description = "Metadata", body = OipModelMetadata),
        (status = 404, description = "Unknown model", body = OipErrorBody),
    ))]
pub(super) async fn oip_model(
    State(state): State<AppState>,
    Path(ModelName { name }): Path<ModelName>,
) -> Result<Json<OipModelMetadata>, OipError> {
    let m = match served(&state, &name).await? {
        Served::Platform(p) => return Ok(Json(platform_metadata(&p))),
        Served::Model(m) => m,
    };
    Ok(Json(OipModelMetadata {
        inputs: OipTensorMetadata::inputs(m.nt, m.varying_ic),
        outputs: m
            .responses()
            .iter()
            .map(|r| OipTensorMetadata::fp32(r.to_string(), vec![-1, m.nt]))
            .collect(),
        name: m.name,
        versions: vec![m.id],
        platform: "seakeep-libtorch",
    }))
}

/// A model's readiness.
#[derive(Debug, Serialize, ToSchema)]
pub struct OipModelReady {
    pub name: String,
    pub ready: bool,
}

/// OIP model readiness
#[utoipa::path(get, path = "/v2/models/{name}/ready", operation_id = "oipModelReady",
    params(ModelName),
    responses(
        (status = 200, description = "Ready", body = OipModelReady),
        (status = 404, description = "Unknown model", body = OipErrorBody),
    ))]
pub(super) async fn oip_model_ready(
    State(state): State<AppState>,
    Path(ModelName { name }): Path<ModelName>,
) -> Result<Json<OipModelReady>, OipError> {
    let name = match served(&state, &name).await? {
        Served::Platform(p) => p.row.name,
        Served::Model(m) => m.name,
    };
    Ok(Json(OipModelReady { name, ready: true }))
}

/// A tensor: its data flat (row-major) or nested to match `shape`.
#[derive(Debug, Deserialize, ToSchema)]
pub struct OipTensor {
    name: String,
    shape: Vec<i64>,
    datatype: String,
    #[schema(schema_with = any_array)]
    data: Value,
}

fn any_array() -> utoipa::openapi::Object {
    utoipa::openapi::ObjectBuilder::new()
        .schema_type(utoipa::openapi::Type::Array)
        .build()
}

/// An inference request: `eta` [B, nt] (or [nt]) and, for varying initial conditions, `ic` [B, 6].
#[derive(Debug, Deserialize, ToSchema)]
#[schema(as = OipInferRequest)]
pub struct OipRequest {
    #[serde(default)]
    id: Option<String>,
    /// Accepted and ignored
    #[allow(dead_code)] // named so that the document lists it; any JSON is taken
    #[serde(default)]
    #[schema(value_type = Option<Object>)]
    parameters: Option<Value>,
    /// The inputs, `eta` among them
    inputs: Vec<OipTensor>,
    /// Accepted and ignored: every output is answered
    #[allow(dead_code)] // named so that the document lists it; any JSON is taken
    #[serde(default)]
    #[schema(value_type = Option<Vec<Object>>)]
    outputs: Option<Vec<Value>>,
}

/// An output tensor, `[B, nt]` flat row-major.
#[derive(Debug, Serialize)]
pub struct OipOutput {
    pub name: String,
    pub datatype: &'static str,
    pub shape: [usize; 2],
    pub data: Vec<f32>,
}

impl OipOutput {
    fn fp32(name: impl Into<String>, n: usize, nt: usize, data: Vec<f32>) -> OipOutput {
        OipOutput {
            name: name.into(),
            datatype: "FP32",
            shape: [n, nt],
            data,
        }
    }
}

/// An inference response.
#[derive(Debug, Serialize, ToSchema)]
#[schema(as = OipInferResponse)]
pub struct OipInferResponse {
    pub model_name: String,
    pub model_version: String,
    /// The request's id, or a new one
    pub id: String,
    #[schema(value_type = Vec<OipTensor>)]
    pub outputs: Vec<OipOutput>,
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

/// The records of input `eta` for records of `nt` points: its values and their count.
fn eta_records(request: &OipRequest, nt: i64) -> Result<(Vec<f32>, usize), OipError> {
    let eta_t = request
        .inputs
        .iter()
        .find(|t| t.name == "eta")
        .ok_or_else(|| {
            OipError(ApiError::BadRequest(
                "the request needs an input named 'eta'".into(),
            ))
        })?;
    let eta = oip_values(eta_t)?;
    let n = match eta_t.shape.as_slice() {
        [b, t] if *t == nt => *b as usize,
        [t] if *t == nt => 1,
        other => {
            return Err(OipError(ApiError::BadRequest(format!(
                "input 'eta' must have shape [batch, {nt}]; got {other:?}"
            ))))
        }
    };
    Ok((eta, n))
}

/// The values of input `ic`, when given.
fn ic_values(request: &OipRequest) -> Result<Option<Vec<f32>>, OipError> {
    Ok(request
        .inputs
        .iter()
        .find(|t| t.name == "ic")
        .map(oip_values)
        .transpose()?)
}

/// OIP inference: input eta [B, nt] (and ic [B, 6]), output the response [B, nt]
///
/// A multi-response model or a platform answers one output per response, each [B, nt]
#[utoipa::path(post, path = "/v2/models/{name}/infer", operation_id = "oipInfer",
    params(ModelName),
    request_body(content = OipRequest, content_type = "application/json"),
    security(("bearer" = [])),
    responses(
        (status = 200, description = "Outputs", body = OipInferResponse),
        (status = 400, description = "Bad request", body = OipErrorBody),
        (status = 401, description = "Missing or wrong bearer token (when the server has one)", body = OipErrorBody),
        (status = 404, description = "Unknown model", body = OipErrorBody),
        (status = 413, description = "Body larger than --max-json-bytes", body = OipErrorBody),
        (status = 415, description = "Body is not application/json", body = OipErrorBody),
        (status = 422, description = "Invalid input", body = OipErrorBody),
        (status = 429, description = "Overloaded", body = OipErrorBody),
    ))]
pub(super) async fn oip_infer(
    State(state): State<AppState>,
    Path(ModelName { name }): Path<ModelName>,
    body: Result<ApiJson<Value>, ApiError>,
) -> Result<Json<OipInferResponse>, OipError> {
    // A body refused before parsing (wrong content type, malformed, too large) answers in the
    // protocol's error shape too.
    let ApiJson(body) = body?;
    let request: OipRequest = serde_json::from_value(body).map_err(|e| {
        OipError(ApiError::BadRequest(format!(
            "invalid inference request: {e}"
        )))
    })?;
    let id = request
        .id
        .clone()
        .unwrap_or_else(|| uuid::Uuid::new_v4().to_string());
    let m = match served(&state, &name).await? {
        Served::Model(m) => m,
        Served::Platform(p) => return infer_platform(&state, p, &request, id).await,
    };
    let (eta, n) = eta_records(&request, m.nt)?;
    let prediction = state
        .inference
        .predict(
            &m,
            PredictInput {
                eta,
                n,
                ic: ic_values(&request)?,
                prefix: None,
            },
        )
        .await
        .map_err(|e| OipError(e.into()))?;
    let nt = m.nt as usize;
    let outputs = if m.outputs() > 1 {
        let mut outputs = Vec::with_capacity(m.outputs());
        for (o, r) in m.responses().iter().enumerate() {
            let data = output_block(&prediction.values, n, m.outputs(), nt, o)
                .map_err(|e| OipError(e.into()))?;
            outputs.push(OipOutput::fp32(r.to_string(), n, nt, data));
        }
        outputs
    } else {
        vec![OipOutput::fp32(
            m.response.clone(),
            n,
            nt,
            prediction.values,
        )]
    };
    Ok(Json(OipInferResponse {
        model_name: m.name,
        model_version: m.id,
        id,
        outputs,
    }))
}

/// A platform's inference: every response it has, and their ensembles' spread.
async fn infer_platform(
    state: &AppState,
    p: Platform,
    request: &OipRequest,
    id: String,
) -> Result<Json<OipInferResponse>, OipError> {
    let nt = p.row.nt;
    let (eta, n) = eta_records(request, nt)?;
    let input = PredictInput {
        eta,
        n,
        ic: ic_values(request)?,
        prefix: None,
    };
    let prediction = crate::jobs::platform::predict(&state.inference, &p, &input)
        .await
        .map_err(|e| OipError(e.into()))?;
    Ok(Json(OipInferResponse {
        model_name: p.row.name,
        model_version: p.row.id,
        id,
        outputs: platform_outputs(prediction, n, nt as usize),
    }))
}

/// OIP outputs of a platform prediction of `n` records: each response's mean, and its ensemble's
/// standard deviation as `{response}_std`.
fn platform_outputs(p: PlatformPrediction, n: usize, nt: usize) -> Vec<OipOutput> {
    let mut outputs = Vec::new();
    for r in p.responses {
        let name = r.response.name();
        outputs.push(OipOutput::fp32(name, n, nt, r.mean));
        if let Some(std) = r.std {
            outputs.push(OipOutput::fp32(format!("{name}_std"), n, nt, std));
        }
    }
    outputs
}
