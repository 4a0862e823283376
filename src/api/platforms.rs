//! Platforms over HTTP: `POST /v1/platforms` bundles registered models (one or an ensemble per
//! response, or one multi-response model for all its responses) into a digital twin; list, get,
//! delete; `POST /v1/platforms/{id}/predict` answers every response for one wave record or a batch.
//! The streaming route lives in `api/platform_stream.rs`, the extreme-tension assessment in
//! `api/assess.rs`; the Open Inference Protocol routes of `api/predict.rs` serve a platform as a model
//! with one output per response.

use axum::extract::{Path, Query, State};
use axum::http::{HeaderMap, StatusCode};
use axum::routing::{get, post};
use axum::{Json, Router};
use serde::Deserialize;
use serde_json::{json, Map, Value};

use super::error::ApiError;
use super::extract::ApiJson;
use super::pagination::{Page, PageQuery};
use super::state::AppState;
use crate::dataset::Response;
use crate::jobs::inference::PredictInput;
use crate::jobs::platform::{self, Platform, PlatformPrediction};
use crate::store::models::ModelRow;
use crate::store::platforms::NewMember;

pub fn router() -> Router<AppState> {
    Router::new()
        .route("/v1/platforms", post(create_platform).get(list_platforms))
        .route("/v1/platforms/{id}", get(show).delete(remove))
        .route("/v1/platforms/{id}/predict", post(predict))
        .route("/v1/platforms/{id}/assess", post(assess))
        .route("/v1/platforms/{id}/calibration", post(calibration))
}

/// Which models answer for one response: a model id, a list of ids (an ensemble), or every trial's
/// model of a training job (an ensemble of its trials).
#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum ModelChoice {
    One(String),
    Many(Vec<String>),
    Job { job_id: String },
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct CreatePlatform {
    #[serde(default)]
    name: Option<String>,
    /// Response name → models.
    #[serde(default)]
    models: Map<String, Value>,
    /// A model that answers for every response it predicts (a multi-response model: one member row
    /// per response); `models` may add the responses it lacks.
    #[serde(default)]
    model: Option<String>,
}

async fn resolve_choice(
    state: &AppState,
    response: Response,
    choice: ModelChoice,
) -> Result<Vec<ModelRow>, ApiError> {
    let ids = match choice {
        ModelChoice::One(id) => vec![id],
        ModelChoice::Many(ids) => ids,
        ModelChoice::Job { job_id } => {
            let job = state.store.job(&job_id).await?.ok_or_else(|| {
                ApiError::Unprocessable(format!(
                    "models.{}: job_id '{job_id}' names no job",
                    response.name()
                ))
            })?;
            let result: Value = job.result.map(|r| r.0).unwrap_or(Value::Null);
            let ids: Vec<String> = result["trials"]
                .as_array()
                .into_iter()
                .flatten()
                .filter_map(|t| t["model_id"].as_str().map(str::to_string))
                .collect();
            if ids.is_empty() {
                return Err(ApiError::Unprocessable(format!(
                    "models.{}: job {job_id} ({}, '{}') registered no model",
                    response.name(),
                    job.kind,
                    job.state
                )));
            }
            ids
        }
    };
    let mut models = Vec::with_capacity(ids.len());
    for id in ids {
        let m = state.store.model(&id).await?.ok_or_else(|| {
            ApiError::Unprocessable(format!("models.{}: '{id}' names no model", response.name()))
        })?;
        models.push(m);
    }
    Ok(models)
}

pub fn platform_view(p: &Platform) -> Value {
    let mut responses = Map::new();
    for (r, models) in &p.responses {
        let mut entry = json!({
            "unit": r.unit(),
            "model_ids": models.iter().map(|m| m.id.clone()).collect::<Vec<_>>(),
            "kinds": models.iter().map(|m| m.kind.clone()).collect::<Vec<_>>(),
            "ensemble": models.len() > 1,
        });
        // which models answer through one output of several (multi-response models)
        let multi: Vec<&str> = models
            .iter()
            .filter(|m| m.outputs() > 1)
            .map(|m| m.id.as_str())
            .collect();
        if !multi.is_empty() {
            entry["multi_response_model_ids"] = json!(multi);
        }
        responses.insert(r.name().to_string(), entry);
    }
    json!({
        "id": p.row.id,
        "name": p.row.name,
        "nt": p.row.nt,
        "dt": p.row.dt,
        "varying_ic": p.row.varying_ic,
        "responses": responses,
        "created_at": p.row.created_at,
    })
}

async fn create_platform(
    State(state): State<AppState>,
    ApiJson(body): ApiJson<Value>,
) -> Result<(StatusCode, Json<Value>), ApiError> {
    let request: CreatePlatform = serde_json::from_value(body).map_err(|e| {
        ApiError::Unprocessable(format!(
            "invalid platform request: {e} (expected {{\"name\": ..., \"models\": {{\"heave\": MODEL_ID, ...}}}} \
             or {{\"model\": MULTI_RESPONSE_MODEL_ID}})"
        ))
    })?;
    if let Some(name) = &request.name {
        super::datasets::check_name(name)?;
    }
    let mut chosen: Vec<(Response, Vec<ModelRow>)> = Vec::new();
    if let Some(id) = &request.model {
        let m = state
            .store
            .model(id)
            .await?
            .ok_or_else(|| ApiError::Unprocessable(format!("model: '{id}' names no model")))?;
        for name in m.responses() {
            let response = Response::parse(&name).ok_or_else(|| {
                ApiError::Internal(anyhow::anyhow!("model {id} names response {name:?}"))
            })?;
            // A response is answered by one model or one ensemble: never by two sources at once.
            if request.models.contains_key(response.name()) {
                return Err(ApiError::Unprocessable(format!(
                    "models.{0}: model {id} (given as model) already answers for {0}; two members cannot \
                     answer the same response (give an ensemble under models.{0} instead)",
                    response.name()
                )));
            }
            chosen.push((response, vec![m.clone()]));
        }
    }
    for (key, value) in request.models {
        let response = Response::parse(&key).ok_or_else(|| {
            ApiError::Unprocessable(format!(
                "models.{key}: not a response (expected surge, heave, pitch or tension)"
            ))
        })?;
        let choice: ModelChoice = serde_json::from_value(value).map_err(|_| {
            ApiError::Unprocessable(format!(
                "models.{key}: expected a model id, a list of model ids or {{\"job_id\": ...}}"
            ))
        })?;
        chosen.push((response, resolve_choice(&state, response, choice).await?));
    }
    let shape = platform::check_members(&chosen).map_err(ApiError::Unprocessable)?;
    let id = uuid::Uuid::now_v7().to_string();
    let name = request
        .name
        .unwrap_or_else(|| format!("platform-{}", &id[id.len() - 8..]));
    // A multi-response model's row names the output it answers through; a single-response one's is NULL.
    let members: Vec<NewMember> = chosen
        .iter()
        .flat_map(|(r, ms)| {
            ms.iter().map(move |m| NewMember {
                response: r.name(),
                model_id: &m.id,
                output: (m.outputs() > 1).then_some(r.name()),
            })
        })
        .collect();
    state
        .store
        .insert_platform(&id, &name, shape.nt, shape.dt, shape.varying_ic, &members)
        .await?;
    let p = find_platform(&state, &id).await?;
    Ok((StatusCode::CREATED, Json(platform_view(&p))))
}

/// The platform with this id, with its models.
pub(super) async fn find_platform(state: &AppState, id: &str) -> Result<Platform, ApiError> {
    let row = state
        .store
        .platform(id)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("no platform with id '{id}'")))?;
    let members = state.store.platform_members(&row.id).await?;
    Ok(Platform::from_members(row, members))
}

/// The platform with this id or name, if any (the OIP routes address a model or a platform by name).
pub(super) async fn platform_by_name(
    state: &AppState,
    key: &str,
) -> Result<Option<Platform>, ApiError> {
    let Some(row) = state.store.platform_by_id_or_name(key).await? else {
        return Ok(None);
    };
    let members = state.store.platform_members(&row.id).await?;
    Ok(Some(Platform::from_members(row, members)))
}

async fn list_platforms(
    State(state): State<AppState>,
    Query(page): Query<PageQuery>,
) -> Result<Json<Page<Value>>, ApiError> {
    let limit = page.limit()?;
    let rows = state.store.platforms(limit, page.before.as_deref()).await?;
    let mut items = Vec::with_capacity(rows.len());
    for row in rows {
        let members = state.store.platform_members(&row.id).await?;
        items.push(platform_view(&Platform::from_members(row, members)));
    }
    Ok(Json(Page::new(items, limit, |p: &Value| {
        p["id"].as_str().unwrap_or_default().to_string()
    })))
}

async fn show(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<Value>, ApiError> {
    Ok(Json(platform_view(&find_platform(&state, &id).await?)))
}

async fn remove(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<Value>, ApiError> {
    if !state.store.delete_platform(&id).await? {
        return Err(ApiError::NotFound(format!("no platform with id '{id}'")));
    }
    Ok(Json(json!({"deleted": id})))
}

#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum Records {
    One(Vec<f32>),
    Many(Vec<Vec<f32>>),
}

impl Records {
    /// Row-major values, record count, whether a single record was given.
    fn flatten(self, what: &str, width: usize) -> Result<(Vec<f32>, usize, bool), ApiError> {
        let (rows, single) = match self {
            Records::One(v) => (vec![v], true),
            Records::Many(rows) => (rows, false),
        };
        if let Some((i, r)) = rows.iter().enumerate().find(|(_, r)| r.len() != width) {
            return Err(ApiError::Unprocessable(format!(
                "{what} record {i} has {} values; the platform takes {width}",
                r.len()
            )));
        }
        let n = rows.len();
        Ok((rows.into_iter().flatten().collect(), n, single))
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct PredictRequest {
    /// Wave elevation, m: one record of the platform's nt points or a batch of them.
    eta: Records,
    /// For varying-IC platforms: surge m, heave m, pitch deg and their rates, per record.
    #[serde(default)]
    ic: Option<Records>,
}

pub(super) fn inference_error(e: crate::jobs::inference::InferenceError) -> ApiError {
    use crate::jobs::inference::InferenceError as E;
    match e {
        E::Overloaded(slots) => ApiError::Overloaded {
            reason: format!("all {slots} prediction slots are busy (--max-concurrent-predictions)"),
            retry_after_s: 1,
        },
        E::Invalid(m) => ApiError::Unprocessable(m),
        E::Internal(m) => ApiError::Internal(anyhow::anyhow!(m)),
    }
}

/// Every response of a prediction as JSON: unit, values (one record or a batch), and with an
/// ensemble its standard deviation and the ±2σ band.
pub fn responses_json(p: &PlatformPrediction, nt: usize, single: bool) -> Value {
    let shape = |v: &[f32]| -> Value {
        let rows: Vec<&[f32]> = v.chunks(nt).collect();
        if single {
            json!(rows[0])
        } else {
            json!(rows)
        }
    };
    let mut out = Map::new();
    for r in &p.responses {
        let mut entry = json!({
            "unit": r.response.unit(),
            "model_ids": r.model_ids,
            "prediction": shape(&r.mean),
        });
        if let Some(std) = &r.std {
            let lower: Vec<f32> = r.mean.iter().zip(std).map(|(m, s)| m - 2.0 * s).collect();
            let upper: Vec<f32> = r.mean.iter().zip(std).map(|(m, s)| m + 2.0 * s).collect();
            entry["std"] = shape(std);
            entry["lower"] = shape(&lower);
            entry["upper"] = shape(&upper);
        }
        out.insert(r.response.name().to_string(), entry);
    }
    Value::Object(out)
}

async fn predict(
    State(state): State<AppState>,
    Path(id): Path<String>,
    ApiJson(body): ApiJson<Value>,
) -> Result<Json<Value>, ApiError> {
    let request: PredictRequest = serde_json::from_value(body).map_err(|e| {
        ApiError::Unprocessable(format!(
            "invalid prediction request: {e} (eta must be an array of numbers, or of arrays of numbers)"
        ))
    })?;
    let p = find_platform(&state, &id).await?;
    let nt = p.row.nt as usize;
    let (eta, n, single) = request.eta.flatten("eta", nt)?;
    let ic = request
        .ic
        .map(|r| r.flatten("ic", 6).map(|(v, _, _)| v))
        .transpose()?;
    let input = PredictInput {
        eta,
        n,
        ic,
        prefix: None,
    };
    let prediction = platform::predict(&state.inference, &p, &input)
        .await
        .map_err(inference_error)?;
    let t: Vec<f64> = (0..nt).map(|i| i as f64 * p.row.dt).collect();
    Ok(Json(json!({
        "platform_id": p.row.id,
        "records": n,
        "t": t,
        "responses": responses_json(&prediction, nt, single),
        "compute_ms": prediction.seconds * 1e3,
    })))
}

/// The Open Inference Protocol's model metadata of a platform: input eta (and ic), one output per
/// response (for an ensemble also `{response}_std`).
pub(super) fn oip_metadata(p: &Platform) -> Value {
    let mut inputs = vec![json!({"name": "eta", "datatype": "FP32", "shape": [-1, p.row.nt]})];
    if p.row.varying_ic {
        inputs.push(json!({"name": "ic", "datatype": "FP32", "shape": [-1, 6]}));
    }
    let mut outputs = Vec::new();
    for (r, models) in &p.responses {
        outputs.push(json!({"name": r.name(), "datatype": "FP32", "shape": [-1, p.row.nt]}));
        if models.len() > 1 {
            outputs.push(
                json!({"name": format!("{}_std", r.name()), "datatype": "FP32", "shape": [-1, p.row.nt]}),
            );
        }
    }
    json!({
        "name": p.row.name,
        "versions": [p.row.id],
        "platform": "seakeep-platform",
        "inputs": inputs,
        "outputs": outputs,
    })
}

/// OIP outputs of a platform prediction of `n` records.
pub(super) fn oip_outputs(p: &PlatformPrediction, n: usize, nt: usize) -> Vec<Value> {
    let mut outputs = Vec::new();
    for r in &p.responses {
        outputs.push(json!({"name": r.response.name(), "datatype": "FP32", "shape": [n, nt], "data": r.mean}));
        if let Some(std) = &r.std {
            outputs.push(json!({"name": format!("{}_std", r.response.name()), "datatype": "FP32", "shape": [n, nt], "data": std}));
        }
    }
    outputs
}

/// `POST /v1/platforms/{id}/assess`: an extreme-tension assessment job (202 with the job; the
/// statistics are its result). Checked now against the platform, so a bad request never reaches a worker.
async fn assess(
    State(state): State<AppState>,
    Path(id): Path<String>,
    headers: HeaderMap,
    ApiJson(body): ApiJson<Value>,
) -> Result<(StatusCode, Json<super::jobs::JobView>), ApiError> {
    use crate::jobs::assess::{AssessJob, AssessRequest};
    let request: AssessRequest = serde_json::from_value(body.clone())
        .map_err(|e| ApiError::Unprocessable(format!("invalid assessment request: {e}")))?;
    let p = find_platform(&state, &id).await?;
    if !p.responses.contains_key(&Response::Tension) {
        return Err(ApiError::Unprocessable(format!(
            "platform {id} has no tension model: an assessment predicts line #1 tension"
        )));
    }
    if p.row.varying_ic {
        for r in crate::jobs::platform_stream::MOTIONS {
            if !p.responses.contains_key(&r) {
                return Err(ApiError::Unprocessable(format!(
                    "platform {id} has varying-IC models but no {} model: an assessment starts each window \
                     from the predicted surge, heave and pitch",
                    r.name()
                )));
            }
        }
    }
    request
        .check(p.row.nt as usize, p.row.dt)
        .map_err(ApiError::Unprocessable)?;
    let job = AssessJob {
        platform_id: p.row.id.clone(),
        request,
        varying_ic: p.row.varying_ic,
        nt: p.row.nt as usize,
        checkpoints: p
            .responses
            .iter()
            .map(|(r, ms)| (*r, ms.iter().map(|m| m.checkpoint_path.clone()).collect()))
            .collect(),
    };
    let stored = serde_json::to_value(&job).map_err(|e| ApiError::Internal(e.into()))?;
    let (status, view) = super::jobs::submit(
        &state,
        crate::store::jobs::JobKind::Assess,
        &stored,
        &body,
        &headers,
        None,
        None,
    )
    .await?;
    Ok((status, Json(view)))
}

/// Records of held-out truth one calibration request predicts at most (a paper test set is 200).
const MAX_CALIBRATION_RECORDS: usize = 2000;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct CalibrationRequest {
    dataset_id: String,
    /// train, validation or test (default).
    #[serde(default)]
    split: Option<String>,
    /// The split seed, for a dataset without its own split (as the records endpoint takes it).
    #[serde(default)]
    seed: Option<u64>,
}

/// `POST /v1/platforms/{id}/calibration`: predicts every record of a dataset's held-out split and
/// returns, per response, how often the truth falls inside the ensemble's ±2σ band (and the mean's RMSE).
async fn calibration(
    State(state): State<AppState>,
    Path(id): Path<String>,
    ApiJson(body): ApiJson<Value>,
) -> Result<Json<Value>, ApiError> {
    let request: CalibrationRequest = serde_json::from_value(body)
        .map_err(|e| ApiError::Unprocessable(format!("invalid calibration request: {e}")))?;
    let split = request.split.as_deref().unwrap_or("test");
    let code = super::datasets::SPLIT_NAMES
        .iter()
        .position(|n| *n == split)
        .ok_or_else(|| {
            ApiError::Unprocessable(format!(
                "split must be train, validation or test, got '{split}'"
            ))
        })? as u8;
    let p = find_platform(&state, &id).await?;
    let (ds, codes, _) =
        super::datasets::load_ready(&state, &request.dataset_id, request.seed.unwrap_or(0)).await?;
    let nt = p.row.nt as usize;
    if ds.t.len() != nt {
        return Err(ApiError::Unprocessable(format!(
            "dataset {} has records of {} points; the platform takes {nt}",
            request.dataset_id,
            ds.t.len()
        )));
    }
    let rows: Vec<usize> = (0..ds.len()).filter(|&i| codes[i] == code).collect();
    if rows.is_empty() || rows.len() > MAX_CALIBRATION_RECORDS {
        return Err(ApiError::Unprocessable(format!(
            "the {split} split of dataset {} holds {} records; calibration needs 1 to {MAX_CALIBRATION_RECORDS}",
            request.dataset_id,
            rows.len()
        )));
    }
    for r in p.responses.keys() {
        if !ds.responses.contains_key(r) {
            return Err(ApiError::Unprocessable(format!(
                "dataset {} has no {} records to calibrate against",
                request.dataset_id,
                r.name()
            )));
        }
    }
    let pick = |v: &[f32], w: usize| -> Vec<f32> {
        rows.iter()
            .flat_map(|&i| v[i * w..(i + 1) * w].iter().copied())
            .collect()
    };
    let input = PredictInput {
        eta: pick(&ds.eta, nt),
        n: rows.len(),
        ic: p.row.varying_ic.then(|| pick(&ds.ic, 6)),
        prefix: None,
    };
    let prediction = platform::predict(&state.inference, &p, &input)
        .await
        .map_err(inference_error)?;
    let mut out = Map::new();
    for r in &prediction.responses {
        let truth = pick(&ds.responses[&r.response], nt);
        let c = platform::band_calibration(r, &truth);
        out.insert(
            r.response.name().to_string(),
            serde_json::to_value(c).map_err(|e| ApiError::Internal(e.into()))?,
        );
    }
    Ok(Json(json!({
        "platform_id": p.row.id,
        "dataset_id": request.dataset_id,
        "split": split,
        "records": rows.len(),
        "responses": out,
    })))
}
