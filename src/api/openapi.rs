//! The OpenAPI document served at `/openapi.json`: every operation utoipa generates from its handler
//! and the types that handler reads and returns (`Generated`), merged over `openapi/openapi.json`, which
//! holds only info, security schemes and the schemas of five core types (the core is free of utoipa;
//! tests/openapi.rs holds those schemas to the types' serde fields and defaults). A path or schema has
//! one source: the test fails if one is in both.

use std::borrow::Cow;
use std::sync::LazyLock;

use serde_json::Value;
use utoipa::openapi::schema::{ObjectBuilder, Schema, Type};
use utoipa::openapi::{Ref, RefOr};
use utoipa::OpenApi;

use super::datasets::MAX_NAME_CHARS;
use super::{
    dashboard, datasets, error, health, jobs, models, oip, platform_stream, platforms, predict,
    runs, studies, telemetry,
};

/// The operations and schemas generated from code. A new handler gets `#[utoipa::path]` and typed
/// bodies and is listed here (tests/openapi.rs fails for a route the document lacks).
#[derive(OpenApi)]
#[openapi(
    paths(
        health::healthz,
        health::readyz,
        health::version,
        health::openapi,
        health::docs,
        models::list_models,
        models::get_model,
        models::delete_model,
        models::download_checkpoint,
        runs::list_runs,
        runs::get_run,
        runs::run_metrics,
        // jobs
        jobs::list_jobs,
        jobs::create_job,
        jobs::get_job,
        jobs::cancel_job,
        jobs::job_events,
        // datasets
        datasets::list_datasets,
        datasets::upload_dataset,
        datasets::generate_dataset,
        datasets::get_dataset,
        datasets::delete_dataset,
        datasets::download_dataset,
        datasets::list_records,
        datasets::get_record,
        // predict
        predict::predict,
        // studies
        studies::list_studies,
        studies::create_study,
        studies::get_study,
        studies::cancel_study,
        studies::study_events,
        // the Open Inference Protocol
        oip::oip_server,
        oip::oip_live,
        oip::oip_ready,
        oip::oip_model,
        oip::oip_model_ready,
        oip::oip_infer,
        // the dashboard and the metrics
        dashboard::index,
        dashboard::asset,
        telemetry::render,
        // platforms
        platforms::create_platform,
        platforms::list_platforms,
        platforms::show,
        platforms::remove,
        platforms::predict,
        platforms::assess,
        platforms::calibration,
        platform_stream::stream,
    ),
    // Schemas referred to by name (by the hand-written ones, or through `schema_with`), beside those the
    // paths above pull in.
    components(schemas(error::ErrorBody, crate::dataset::Response, NameSchema)),
    modifiers(&Tags)
)]
pub struct Generated;

/// The groups /docs lists the operations in, in this order: (tag, description, the paths whose
/// operations it holds, each with the paths below it).
const TAGS: &[(&str, &str, &[&str])] = &[
    (
        "datasets",
        "Wave records and responses: upload, generate (simulate), inspect, download",
        &["/v1/datasets"],
    ),
    (
        "jobs",
        "Generation, training and assessment jobs: submit, follow, cancel",
        &["/v1/jobs"],
    ),
    (
        "runs",
        "Training trials and their metric history",
        &["/v1/runs"],
    ),
    (
        "models",
        "Registered models and their predictions",
        &["/v1/models"],
    ),
    (
        "studies",
        "Several operator kinds trained on one dataset and compared",
        &["/v1/studies"],
    ),
    (
        "platforms",
        "Digital twins: a platform's models, predictions, stream, assessments and calibration",
        &["/v1/platforms"],
    ),
    (
        "inference protocol",
        "The Open Inference Protocol (KServe v2) for models and platforms",
        &["/v2"],
    ),
    (
        "service",
        "Health, version, this document, Prometheus metrics and the dashboard",
        &[
            "/healthz",
            "/readyz",
            "/v1/version",
            "/openapi.json",
            "/docs",
            "/metrics",
            "/dashboard",
            "/",
        ],
    ),
];

/// Tags each operation by its path (`TAGS`), replacing utoipa's tag of the handler's module.
struct Tags;

impl utoipa::Modify for Tags {
    fn modify(&self, openapi: &mut utoipa::openapi::OpenApi) {
        for (path, item) in openapi.paths.paths.iter_mut() {
            let tag = TAGS
                .iter()
                .find(|(_, _, roots)| {
                    roots.iter().any(|root| {
                        path == root
                            || path
                                .strip_prefix(root)
                                .is_some_and(|rest| rest.starts_with('/') && *root != "/")
                    })
                })
                .map(|(tag, _, _)| tag.to_string())
                .unwrap_or_else(|| panic!("{path}: no tag in openapi::TAGS"));
            for op in [
                &mut item.get,
                &mut item.put,
                &mut item.post,
                &mut item.delete,
                &mut item.options,
                &mut item.head,
                &mut item.patch,
                &mut item.trace,
            ]
            .into_iter()
            .flatten()
            {
                op.tags = Some(vec![tag.clone()]);
            }
        }
        openapi.tags = Some(
            TAGS.iter()
                .map(|(name, description, _)| {
                    utoipa::openapi::tag::TagBuilder::new()
                        .name(*name)
                        .description(Some(*description))
                        .build()
                })
                .collect(),
        );
    }
}

/// The hand-written part (info, security schemes, the core types' schemas), embedded at build time.
pub const HANDWRITTEN: &str = include_str!("../../openapi/openapi.json");

/// The generated part alone, as JSON.
pub fn generated() -> Value {
    let mut doc =
        serde_json::to_value(Generated::openapi()).expect("the generated document serialises");
    let schemas = &mut doc["components"]["schemas"];
    exactly_one_of(&mut schemas["TrainRequest"], "response", "responses");
    // An inference request's inputs include `eta` (the handler answers 400 without it).
    schemas["OipInferRequest"]["properties"]["inputs"]["contains"] = serde_json::json!({
        "type": "object", "required": ["name"], "properties": {"name": {"const": "eta"}}
    });
    doc
}

/// What a derive cannot state of a request: exactly one of two fields is given (serde takes both as
/// options; the handler refuses both or neither with 422).
fn exactly_one_of(schema: &mut Value, a: &str, b: &str) {
    assert!(
        schema["properties"][a].is_object() && schema["properties"][b].is_object(),
        "exactly_one_of({a}, {b}): no such properties in {schema}"
    );
    let only = |given: &str, absent: &str| serde_json::json!({"required": [given], "properties": {absent: {"type": "null"}}});
    schema["oneOf"] = serde_json::json!([only(a, b), only(b, a)]);
    schema["description"] = format!("Exactly one of {a} and {b}.").into();
}

/// The hand-written part alone, as JSON.
pub fn handwritten() -> Value {
    serde_json::from_str(HANDWRITTEN).expect("openapi/openapi.json parses")
}

/// The served document: the hand-written one with the generated paths and schemas put in.
pub fn document() -> &'static str {
    static DOCUMENT: LazyLock<String> = LazyLock::new(|| {
        let merged = merge(handwritten(), generated());
        serde_json::to_string_pretty(&merged).expect("the merged document serialises")
    });
    &DOCUMENT
}

/// `generated`'s paths, component schemas and tags over `base`'s; everything else (openapi version,
/// info, servers, security schemes) is `base`'s.
pub fn merge(mut base: Value, generated: Value) -> Value {
    if let Some(tags) = generated.get("tags") {
        base["tags"] = tags.clone();
    }
    if let Some(paths) = generated["paths"].as_object() {
        for (path, item) in paths {
            base["paths"][path] = item.clone();
        }
    }
    if let Some(schemas) = generated["components"]["schemas"].as_object() {
        for (name, schema) in schemas {
            base["components"]["schemas"][name] = schema.clone();
        }
    }
    base
}

/// `{"type": "string", "enum": values}`.
pub(super) fn string_enum<S: Into<String>>(values: impl IntoIterator<Item = S>) -> ObjectBuilder {
    ObjectBuilder::new()
        .schema_type(Type::String)
        .enum_values(Some(values.into_iter().map(Into::into)))
}

/// The responses a model answers for, spelled as the API spells them (`Response::name`).
impl utoipa::PartialSchema for crate::dataset::Response {
    fn schema() -> RefOr<Schema> {
        string_enum(crate::dataset::Response::ALL.map(|r| r.name()))
            .build()
            .into()
    }
}

impl utoipa::ToSchema for crate::dataset::Response {
    fn name() -> Cow<'static, str> {
        Cow::Borrowed("Response")
    }
}

/// A `text_enum!` of the store's (a job's kind and state) is its list of texts.
macro_rules! text_enum_schema {
    ($($ty:path => $name:literal),+ $(,)?) => {$(
        impl utoipa::PartialSchema for $ty {
            fn schema() -> RefOr<Schema> {
                string_enum(<$ty>::ALL.iter().map(|v| v.as_str())).build().into()
            }
        }

        impl utoipa::ToSchema for $ty {
            fn name() -> Cow<'static, str> {
                Cow::Borrowed($name)
            }
        }
    )+};
}

text_enum_schema!(
    crate::store::jobs::JobKind => "JobKind",
    crate::store::jobs::JobState => "JobState",
    crate::store::runs::RunState => "RunState",
);

/// A model kind (`operators::KINDS`), inline where a parameter takes one.
pub(super) fn model_kind() -> ObjectBuilder {
    string_enum(crate::operators::KINDS)
}

/// A body of raw bytes (`{"type": "string", "format": "binary"}`), for downloads.
pub(super) struct Binary;

impl utoipa::PartialSchema for Binary {
    fn schema() -> RefOr<Schema> {
        ObjectBuilder::new()
            .schema_type(Type::String)
            .format(Some(utoipa::openapi::SchemaFormat::KnownFormat(
                utoipa::openapi::KnownFormat::Binary,
            )))
            .build()
            .into()
    }
}

impl utoipa::ToSchema for Binary {}

/// A schema hand-written in openapi/openapi.json (a core type's), referred to by name from a generated
/// one (tests/openapi.rs checks that every reference resolves).
pub(super) fn handwritten_ref(name: &str) -> Ref {
    Ref::from_schema_name(name)
}

/// A unit type whose schema is a reference to a hand-written one, for a parameter or body.
macro_rules! handwritten_schema {
    ($(#[$meta:meta])* $ty:ident => $name:literal) => {
        $(#[$meta])*
        pub(super) struct $ty;

        impl utoipa::PartialSchema for $ty {
            fn schema() -> RefOr<Schema> {
                handwritten_ref($name).into()
            }
        }

        impl utoipa::ToSchema for $ty {}
    };
}

/// A user-given label, as `datasets::check_name` takes it: the `Name` schema, its pattern built from
/// the same rules (Rust's `char::is_whitespace` trimmed, no `char::is_control`, no '/' or '\\', not
/// '.' or '..', 1 to `MAX_NAME_CHARS` characters).
pub(super) struct NameSchema;

impl utoipa::PartialSchema for NameSchema {
    fn schema() -> RefOr<Schema> {
        ObjectBuilder::new()
            .schema_type(Type::String)
            .pattern(Some(name_pattern()))
            .description(Some(format!(
                "A label: after trimming surrounding whitespace, 1 to {MAX_NAME_CHARS} characters, none \
                 of them a control character, '/' or '\\\\', and not '.' or '..'. Refused with 400 \
                 otherwise."
            )))
            .build()
            .into()
    }
}

impl utoipa::ToSchema for NameSchema {
    fn name() -> Cow<'static, str> {
        Cow::Borrowed("Name")
    }
}

/// The characters for which `keep` holds, as the inside of a regular-expression class (`\uXXXX`
/// escapes and ranges). Only the Basic Multilingual Plane is scanned: no whitespace or control
/// character lies beyond it.
fn char_class(keep: impl Fn(char) -> bool) -> String {
    let mut out = String::new();
    let mut run: Option<(u32, u32)> = None;
    let flush = |run: (u32, u32), out: &mut String| {
        out.push_str(&format!("\\u{:04x}", run.0));
        if run.1 > run.0 {
            out.push_str(&format!("-\\u{:04x}", run.1));
        }
    };
    for c in (0..=0xffffu32)
        .filter_map(char::from_u32)
        .filter(|&c| keep(c))
    {
        let c = c as u32;
        run = match run {
            Some((a, b)) if b + 1 == c => Some((a, c)),
            Some(r) => {
                flush(r, &mut out);
                Some((c, c))
            }
            None => Some((c, c)),
        };
    }
    if let Some(r) = run {
        flush(r, &mut out);
    }
    out
}

/// `check_name`'s rules as a pattern: whitespace around, then not "." or "..", then a first and a
/// last character that are neither whitespace, control, '/' nor '\\', at most `MAX_NAME_CHARS`
/// characters between them included, none of them control, '/' or '\\'.
fn name_pattern() -> String {
    let ws = char_class(char::is_whitespace);
    let inner = format!("/\\\\{}", char_class(char::is_control));
    let edge = format!(
        "{inner}{}",
        char_class(|c| c.is_whitespace() && !c.is_control())
    );
    format!(
        "^[{ws}]*(?!\\.\\.?[{ws}]*$)[^{edge}]([^{inner}]{{0,{}}}[^{edge}])?[{ws}]*$",
        MAX_NAME_CHARS - 2
    )
}

handwritten_schema!(
    /// The body of `POST /v1/datasets/generate`: it describes `sea::SimulateRequest` (a core type, free
    /// of utoipa) and its options, plus `name`.
    GenerateRequestSchema => "GenerateRequest"
);

/// The `{id}` path parameter of a resource.
#[derive(Debug, serde::Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Path)]
pub struct ResourceId {
    /// Resource id
    pub id: String,
}
