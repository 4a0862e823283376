//! Platforms over HTTP: `POST /v1/platforms` bundles registered models (one or an ensemble per
//! response, or one multi-response model for all its responses) into a digital twin; list, get,
//! delete; `POST /v1/platforms/{id}/predict` answers every response for one wave record or a batch.
//! The streaming route lives in `api/platform_stream.rs`, the extreme-tension assessment in
//! `api/assess.rs`; the Open Inference Protocol routes of `api/predict.rs` serve a platform as a model
//! with one output per response.

use std::borrow::Cow;
use std::collections::BTreeMap;

use axum::extract::{Path, Query, State};
use axum::http::{HeaderMap, StatusCode};
use axum::routing::{get, post};
use axum::{Json, Router};
use serde::{Deserialize, Serialize};
use serde_json::{json, Map, Value};
use utoipa::openapi::schema::{ArrayBuilder, ObjectBuilder, Schema, SchemaType, Type};
use utoipa::openapi::RefOr;
use utoipa::{PartialSchema, ToSchema};

use super::error::{answers, ApiError, ErrorBody, OrNotFound};
use super::extract::ApiJson;
use super::jobs::JobView;
use super::models::Deleted;
use super::openapi::{handwritten_ref, NameSchema, ResourceId};
use super::pagination::{Page, PageQuery};
use super::state::AppState;
use crate::dataset::Response;
use crate::jobs::inference::PredictInput;
use crate::jobs::platform::{self, BandCalibration, Platform, PlatformPrediction};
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

/// Which models answer for one response: a model id, a list of ids (an ensemble), or every trial's model of a training job (an ensemble of its trials).
#[derive(Debug, Deserialize, ToSchema)]
#[serde(untagged)]
enum ModelChoice {
    One(String),
    Many(Vec<String>),
    Job { job_id: String },
}

/// A platform's members: one model or an ensemble per response, or one multi-response model for all its responses.
// Its schema is `PlatformRequestSchema`'s. `models` is read as JSON first and each entry as a
// `ModelChoice` after, so that a bad entry's message names its response.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
struct CreatePlatform {
    #[serde(default)]
    #[schema(value_type = NameSchema, inline)]
    name: Option<String>,
    #[serde(default)]
    #[schema(schema_with = member_models)]
    models: Map<String, Value>,
    /// A model that answers for every response it predicts: one multi-response model for the whole platform (a member row per response, naming its output). models may add responses it lacks; a response in both is refused with 422 (two members cannot answer the same response)
    #[serde(default)]
    #[schema(value_type = String)]
    model: Option<String>,
}

/// `models`: response name → a `ModelChoice`.
fn member_models() -> utoipa::openapi::Object {
    ObjectBuilder::new()
        .schema_type(Type::Object)
        .description(Some(
            "Response name (surge, heave, pitch, tension) to the models that answer for it: a model id, a \
             list of model ids (an ensemble: mean and a \u{b1}2\u{3c3} band), or {\"job_id\": J} for every \
             trial's model of a training job. Every model must share nt, dt and the initial-condition kind. \
             A multi-response model may be given for any of its responses (it answers through that output).",
        ))
        .additional_properties(Some(ModelChoice::schema()))
        .property_names(Some(
            super::openapi::string_enum(Response::ALL.map(|r| r.name())).build(),
        ))
        .build()
}

/// The schema of `POST /v1/platforms`'s body: `CreatePlatform`'s, and one of `models` and `model`
/// at least (`platform::check_members` refuses a platform without members).
struct PlatformRequestSchema;

impl PartialSchema for PlatformRequestSchema {
    fn schema() -> RefOr<Schema> {
        let mut schema = CreatePlatform::schema();
        if let RefOr::T(Schema::Object(object)) = &mut schema {
            // utoipa's Object has no anyOf beside its properties; its flattened extensions put it there.
            object
                .extensions
                .get_or_insert_with(Default::default)
                .insert(
                    "anyOf".into(),
                    json!([{"required": ["models"]}, {"required": ["model"]}]),
                );
        }
        schema
    }
}

impl ToSchema for PlatformRequestSchema {
    fn name() -> Cow<'static, str> {
        Cow::Borrowed("PlatformRequest")
    }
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

/// A platform (digital twin): its record shape and the models that answer for each response.
#[derive(Debug, Serialize, ToSchema)]
#[schema(as = Platform)]
pub struct PlatformView {
    pub id: String,
    pub name: String,
    pub nt: i64,
    pub dt: f64,
    pub varying_ic: bool,
    #[schema(inline)]
    pub responses: BTreeMap<&'static str, PlatformMembers>,
    pub created_at: String,
}

/// The models that answer for one response of a platform.
#[derive(Debug, Serialize, ToSchema)]
pub struct PlatformMembers {
    pub unit: &'static str,
    pub model_ids: Vec<String>,
    pub kinds: Vec<String>,
    pub ensemble: bool,
    /// Members that answer through one output of a multi-response model
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Vec<String>)]
    pub multi_response_model_ids: Option<Vec<String>>,
}

pub fn platform_view(p: &Platform) -> PlatformView {
    let responses = p
        .responses
        .iter()
        .map(|(r, models)| {
            // which models answer through one output of several (multi-response models)
            let multi: Vec<String> = models
                .iter()
                .filter(|m| m.outputs() > 1)
                .map(|m| m.id.clone())
                .collect();
            let members = PlatformMembers {
                unit: r.unit(),
                model_ids: models.iter().map(|m| m.id.clone()).collect(),
                kinds: models.iter().map(|m| m.kind.clone()).collect(),
                ensemble: models.len() > 1,
                multi_response_model_ids: (!multi.is_empty()).then_some(multi),
            };
            (r.name(), members)
        })
        .collect();
    PlatformView {
        id: p.row.id.clone(),
        name: p.row.name.clone(),
        nt: p.row.nt,
        dt: p.row.dt,
        varying_ic: p.row.varying_ic,
        responses,
        created_at: p.row.created_at.clone(),
    }
}

/// Bundle models into a platform (digital twin), one model or an ensemble per response
// The body is read as a Value and then as CreatePlatform, so that a mistyped one gets this handler's
// message (what a platform request looks like) rather than the extractor's.
#[utoipa::path(post, path = "/v1/platforms", operation_id = "createPlatform",
    request_body = PlatformRequestSchema,
    security(("bearer" = [])),
    responses(
        (status = 201, description = "Created", body = PlatformView),
        answers::JsonBody,
        answers::Unauthorized,
    ))]
pub(super) async fn create_platform(
    State(state): State<AppState>,
    ApiJson(body): ApiJson<Value>,
) -> Result<(StatusCode, Json<PlatformView>), ApiError> {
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
        .or_not_found("platform", id)?;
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

/// List platforms, newest first
#[utoipa::path(get, path = "/v1/platforms", operation_id = "listPlatforms",
    params(PageQuery),
    responses(
        (status = 200, description = "A page of platforms", body = inline(Page<PlatformView>)),
        answers::BadRequest,
    ))]
pub(super) async fn list_platforms(
    State(state): State<AppState>,
    Query(page): Query<PageQuery>,
) -> Result<Json<Page<PlatformView>>, ApiError> {
    let limit = page.limit()?;
    let rows = state.store.platforms(limit, page.before.as_deref()).await?;
    let mut items = Vec::with_capacity(rows.len());
    for row in rows {
        let members = state.store.platform_members(&row.id).await?;
        items.push(platform_view(&Platform::from_members(row, members)));
    }
    Ok(Json(Page::new(items, limit, |p: &PlatformView| {
        p.id.clone()
    })))
}

/// A platform and its models
#[utoipa::path(get, path = "/v1/platforms/{id}", operation_id = "getPlatform",
    params(ResourceId),
    responses(
        (status = 200, description = "Platform", body = PlatformView),
        answers::NotFound,
    ))]
pub(super) async fn show(
    State(state): State<AppState>,
    Path(ResourceId { id }): Path<ResourceId>,
) -> Result<Json<PlatformView>, ApiError> {
    Ok(Json(platform_view(&find_platform(&state, &id).await?)))
}

/// Delete a platform (its models stay)
#[utoipa::path(delete, path = "/v1/platforms/{id}", operation_id = "deletePlatform",
    params(ResourceId),
    security(("bearer" = [])),
    responses(
        (status = 200, description = "Deleted", body = inline(Deleted)),
        answers::Unauthorized,
        answers::NotFound,
    ))]
pub(super) async fn remove(
    State(state): State<AppState>,
    Path(ResourceId { id }): Path<ResourceId>,
) -> Result<Json<Deleted>, ApiError> {
    if !state.store.delete_platform(&id).await? {
        return Err(ApiError::no("platform", &id));
    }
    Ok(Json(Deleted { deleted: id }))
}

/// One record `[nt]` or a batch `[[nt], ...]` of a request. Always inlined, with its field's
/// description (`described`): `predict::Records` is the component of that name.
#[derive(Debug, Deserialize, ToSchema)]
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

/// What `POST /v1/platforms/{id}/predict` takes.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(as = PlatformPredictRequest)]
struct PredictRequest {
    #[schema(schema_with = eta_schema)]
    eta: Records,
    #[serde(default)]
    #[schema(schema_with = ic_schema)]
    ic: Option<Records>,
}

/// `schema` (one of several forms) described as the field it is the schema of: a field's own
/// description would wrap an inlined `oneOf` in another.
fn described(schema: RefOr<Schema>, description: &str) -> RefOr<Schema> {
    match schema {
        RefOr::T(Schema::OneOf(mut one)) => {
            one.description = Some(description.to_string());
            RefOr::T(Schema::OneOf(one))
        }
        other => other,
    }
}

fn eta_schema() -> RefOr<Schema> {
    described(
        Records::schema(),
        "Wave elevation, m: one record of the platform's nt points or a batch",
    )
}

fn ic_schema() -> RefOr<Schema> {
    described(
        Records::schema(),
        "Varying-IC platforms: surge m, heave m, pitch deg and their rates, 6 per record",
    )
}

/// A platform's prediction: every response with its unit, on the time grid t.
#[derive(Debug, Serialize, ToSchema)]
#[schema(as = PlatformPrediction)]
pub struct PlatformPredictionView {
    pub platform_id: String,
    pub records: usize,
    pub t: Vec<f64>,
    #[schema(inline)]
    pub responses: BTreeMap<&'static str, PlatformResponsePrediction>,
    pub compute_ms: f64,
}

/// One response of a platform's prediction, with an ensemble's spread.
#[derive(Debug, Serialize, ToSchema)]
pub struct PlatformResponsePrediction {
    pub unit: &'static str,
    pub model_ids: Vec<String>,
    #[schema(schema_with = values_schema)]
    pub prediction: Values,
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(schema_with = std_schema)]
    pub std: Option<Values>,
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(schema_with = lower_schema)]
    pub lower: Option<Values>,
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(schema_with = upper_schema)]
    pub upper: Option<Values>,
}

fn values_schema() -> RefOr<Schema> {
    Values::schema()
}

fn std_schema() -> RefOr<Schema> {
    described(
        Values::schema(),
        "Ensembles only: standard deviation across the models",
    )
}

fn lower_schema() -> RefOr<Schema> {
    described(Values::schema(), "Ensembles only: mean - 2 std")
}

fn upper_schema() -> RefOr<Schema> {
    described(Values::schema(), "Ensembles only: mean + 2 std")
}

/// Predicted values: one record (the request gave one) or a batch.
// The models' f32 values are answered as f64, as the `json!` body always had them (0.1f32 reads
// 0.10000000149011612).
#[derive(Debug, Serialize, ToSchema)]
#[serde(untagged)]
pub enum Values {
    One(Vec<f64>),
    Many(Vec<Vec<f64>>),
}

impl Values {
    /// `[n * nt]` values as one record (`single`) or a batch of `n`.
    fn of(v: &[f32], nt: usize, single: bool) -> Values {
        let mut rows = v
            .chunks(nt)
            .map(|row| row.iter().map(|&x| f64::from(x)).collect::<Vec<f64>>());
        if single {
            Values::One(rows.next().unwrap_or_default())
        } else {
            Values::Many(rows.collect())
        }
    }
}

/// Every response of a prediction: unit, values (one record or a batch), and with an ensemble its
/// standard deviation and the ±2σ band.
pub fn responses_view(
    p: &PlatformPrediction,
    nt: usize,
    single: bool,
) -> BTreeMap<&'static str, PlatformResponsePrediction> {
    p.responses
        .iter()
        .map(|r| {
            let shape = |v: &[f32]| Values::of(v, nt, single);
            let band = r.std.as_ref().map(|std| {
                let lower: Vec<f32> = r.mean.iter().zip(std).map(|(m, s)| m - 2.0 * s).collect();
                let upper: Vec<f32> = r.mean.iter().zip(std).map(|(m, s)| m + 2.0 * s).collect();
                (shape(std), shape(&lower), shape(&upper))
            });
            let (std, lower, upper) = match band {
                Some((s, l, u)) => (Some(s), Some(l), Some(u)),
                None => (None, None, None),
            };
            let entry = PlatformResponsePrediction {
                unit: r.response.unit(),
                model_ids: r.model_ids.clone(),
                prediction: shape(&r.mean),
                std,
                lower,
                upper,
            };
            (r.response.name(), entry)
        })
        .collect()
}

/// Predict every response of a platform for one wave record or a batch
// The body is read as a Value, then by `prediction_request`.
#[utoipa::path(post, path = "/v1/platforms/{id}/predict", operation_id = "predictPlatform",
    params(ResourceId),
    request_body = PredictRequest,
    security(("bearer" = [])),
    responses(
        (status = 200, description = "Every response with its unit, on the time grid t", body = PlatformPredictionView),
        answers::Predicting,
    ))]
pub(super) async fn predict(
    State(state): State<AppState>,
    Path(ResourceId { id }): Path<ResourceId>,
    ApiJson(body): ApiJson<Value>,
) -> Result<Json<PlatformPredictionView>, ApiError> {
    let request: PredictRequest = super::predict::prediction_request(body)?;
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
    let prediction = platform::predict(&state.inference, &p, &input).await?;
    let t: Vec<f64> = (0..nt).map(|i| i as f64 * p.row.dt).collect();
    Ok(Json(PlatformPredictionView {
        platform_id: p.row.id.clone(),
        records: n,
        t,
        responses: responses_view(&prediction, nt, single),
        compute_ms: prediction.seconds * 1e3,
    }))
}

/// The schema of `POST /v1/platforms/{id}/assess`'s body, `jobs::assess::AssessRequest` (a core type,
/// free of utoipa): its defaults are the ones it deserialises with, its bounds those `check` and
/// `sea::SeaState::from_hs_tz` enforce.
struct AssessRequestSchema;

impl PartialSchema for AssessRequestSchema {
    fn schema() -> RefOr<Schema> {
        use crate::jobs::assess::{AssessRequest, MAX_SEEDS};
        let defaults: AssessRequest = serde_json::from_value(json!({"hs": 1.0, "tz": 5.0}))
            .expect("an assessment request of hs and tz alone deserialises");
        let number = || ObjectBuilder::new().schema_type(Type::Number);
        let seed = ObjectBuilder::new()
            .schema_type(Type::Integer)
            .minimum(Some(0))
            .maximum(Some(u64::MAX));
        ObjectBuilder::new()
            .schema_type(Type::Object)
            .required("hs")
            .required("tz")
            .additional_properties(Some(utoipa::openapi::schema::AdditionalProperties::FreeForm(
                false,
            )))
            .property(
                "hs",
                number()
                    .exclusive_minimum(Some(0))
                    .exclusive_maximum(Some(30))
                    .description(Some("Significant wave height, m (0 < Hs < 30)")),
            )
            .property(
                "tz",
                number()
                    .minimum(Some(2))
                    .maximum(Some(30))
                    .description(Some("Zero up-crossing period, s (2 to 30)")),
            )
            .property(
                "duration_s",
                number()
                    .default(Some(json!(defaults.duration_s)))
                    .maximum(Some(crate::jobs::long_sea::MAX_DURATION_S))
                    .description(Some(
                        "Short-term duration, s: from one window (nt x dt of the platform's models) to 6 h",
                    )),
            )
            .property(
                "seeds",
                ArrayBuilder::new()
                    .items(seed)
                    .default(Some(json!(defaults.seeds)))
                    .min_items(Some(1))
                    .max_items(Some(MAX_SEEDS))
                    .description(Some("Wave seeds (1 to 50), as the simulator uses them")),
            )
            .property(
                "mbl_kn",
                number()
                    .default(Some(json!(defaults.mbl_kn)))
                    .exclusive_minimum(Some(0))
                    .description(Some("Minimum breaking load of line #1, kN")),
            )
            .property(
                "fraction",
                number()
                    .default(Some(json!(defaults.fraction)))
                    .exclusive_minimum(Some(0))
                    .maximum(Some(2))
                    .description(Some("Exceedance of fraction x MBL")),
            )
            .property("spectrum", handwritten_ref("Spectrum"))
            .property(
                "compare_simulator",
                ObjectBuilder::new()
                    .schema_type(Type::Boolean)
                    .default(Some(json!(defaults.compare_simulator)))
                    .description(Some(
                        "Also run the simulator on the same seeds; the result gets simulator and difference",
                    )),
            )
            .into()
    }
}

impl ToSchema for AssessRequestSchema {
    fn name() -> Cow<'static, str> {
        Cow::Borrowed("AssessRequest")
    }
}

/// Extreme line #1 tension for a sea state (a job)
// 202 with the job, whose result holds the statistics. The request is checked now against the
// platform, so a bad one never reaches a worker.
#[utoipa::path(post, path = "/v1/platforms/{id}/assess", operation_id = "assessPlatform",
    description = "Synthesises the simulator's waves for each seed over the duration, predicts tension window by \
        window (the first window from rest, then every nt/2 samples, each giving its last nt/2; a multi-response \
        model answers through its tension output), and returns in the job's result the short-term statistics: \
        maximum, seed maxima, most probable maximum (Weibull fit of the peaks between mean up-crossings, method \
        weibull-peaks; with 3+ seeds also a Gumbel fit of the seed maxima), and the probability that the maximum \
        exceeds fraction x MBL. With compare_simulator the simulator's statistics on the same seeds and the \
        difference come too. On a varying-IC platform each window starts from the motions predicted for it; \
        where one turns non-finite or strays beyond 50 training standard deviations, the job fails with an error \
        naming the response, the seed (seeds[i]) and the time.",
    params(ResourceId, super::jobs::IdempotencyKey),
    request_body = AssessRequestSchema,
    security(("bearer" = [])),
    responses(
        (status = 202, description = "Assessment job queued", body = JobView),
        (status = 200, description = "The job already submitted with this Idempotency-Key", body = JobView),
        answers::JsonBody,
        answers::Unauthorized,
        answers::NotFound,
        (status = 409, description = "The Idempotency-Key was used with another request", body = ErrorBody),
        answers::Overloaded,
    ))]
pub(super) async fn assess(
    State(state): State<AppState>,
    Path(ResourceId { id }): Path<ResourceId>,
    headers: HeaderMap,
    ApiJson(body): ApiJson<Value>,
) -> Result<(StatusCode, Json<JobView>), ApiError> {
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

/// What `POST /v1/platforms/{id}/calibration` takes.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
struct CalibrationRequest {
    dataset_id: String,
    /// train, validation or test (default).
    #[serde(default)]
    #[schema(schema_with = calibration_split)]
    split: Option<String>,
    /// The split seed, for a dataset without its own split (as the records endpoint takes it).
    #[serde(default)]
    #[schema(schema_with = calibration_seed)]
    seed: Option<u64>,
}

/// A split name or null (`datasets::SPLIT_NAMES`; null and absent mean test).
fn calibration_split() -> utoipa::openapi::Object {
    ObjectBuilder::new()
        .schema_type(SchemaType::from_iter([Type::String, Type::Null]))
        .enum_values(Some(
            super::datasets::SPLIT_NAMES
                .iter()
                .map(|n| json!(n))
                .chain([Value::Null]),
        ))
        .default(Some(json!("test")))
        .build()
}

/// Any u64 or null, without utoipa's `int64` format (which would put 2^63 and above out of range).
fn calibration_seed() -> utoipa::openapi::Object {
    ObjectBuilder::new()
        .schema_type(SchemaType::from_iter([Type::Integer, Type::Null]))
        .minimum(Some(0))
        .maximum(Some(u64::MAX))
        .description(Some("Split seed for a dataset without its own split"))
        .build()
}

/// How well a platform's ensemble bands cover a dataset's held-out truth, per response.
#[derive(Debug, Serialize, ToSchema)]
#[schema(as = Calibration)]
pub struct CalibrationView {
    pub platform_id: String,
    pub dataset_id: String,
    pub split: String,
    pub records: usize,
    #[schema(inline)]
    pub responses: BTreeMap<&'static str, BandCalibrationView>,
}

/// One response's calibration: its band's coverage and width, and the mean's RMSE.
#[derive(Debug, Serialize, ToSchema)]
pub struct BandCalibrationView {
    pub members: usize,
    pub points: usize,
    /// Fraction of held-out truth points inside mean ± 2σ (null for a single model)
    #[schema(required = true)]
    pub coverage_2sigma: Option<f64>,
    pub nominal_2sigma: f64,
    #[schema(required = true)]
    pub mean_band_width: Option<f64>,
    pub rmse: f64,
}

impl From<BandCalibration> for BandCalibrationView {
    fn from(c: BandCalibration) -> BandCalibrationView {
        BandCalibrationView {
            members: c.members,
            points: c.points,
            coverage_2sigma: c.coverage_2sigma,
            nominal_2sigma: c.nominal_2sigma,
            mean_band_width: c.mean_band_width,
            rmse: c.rmse,
        }
    }
}

/// Measure the ensemble bands' coverage of a dataset's held-out truth
///
/// Predicts every record of the dataset's split and answers, per response, how often the truth falls inside the ensemble's ±2σ band (and the mean's RMSE).
#[utoipa::path(post, path = "/v1/platforms/{id}/calibration", operation_id = "calibratePlatform",
    params(ResourceId),
    request_body = CalibrationRequest,
    security(("bearer" = [])),
    responses(
        (status = 200, description = "Coverage per response", body = CalibrationView),
        answers::JsonBody,
        answers::Unauthorized,
        answers::NotFound,
        (status = 409, description = "The dataset is not ready", body = ErrorBody),
        answers::Overloaded,
    ))]
pub(super) async fn calibration(
    State(state): State<AppState>,
    Path(ResourceId { id }): Path<ResourceId>,
    ApiJson(body): ApiJson<Value>,
) -> Result<Json<CalibrationView>, ApiError> {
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
    let prediction = platform::predict(&state.inference, &p, &input).await?;
    let responses = prediction
        .responses
        .iter()
        .map(|r| {
            let truth = pick(&ds.responses[&r.response], nt);
            let c = platform::band_calibration(r, &truth);
            (r.response.name(), BandCalibrationView::from(c))
        })
        .collect();
    Ok(Json(CalibrationView {
        platform_id: p.row.id.clone(),
        split: split.to_string(),
        dataset_id: request.dataset_id,
        records: rows.len(),
        responses,
    }))
}
