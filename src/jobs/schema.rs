//! Pieces of the request bodies' OpenAPI schemas that utoipa's derive cannot state from the Rust type
//! alone, for `#[schema(schema_with = ...)]` on the job requests (`train::TrainRequest`,
//! `study::StudyRequest`). The HTTP layer puts the derived schemas in `/openapi.json`.
//!
//! An unsigned count here has no `format`: utoipa would write `int64` for a `u64` or `usize`, which
//! puts 2^63 and above out of range although serde takes them, and a contract fuzzer then reports the
//! server for accepting what the document refuses.

use utoipa::openapi::schema::{ArrayBuilder, ObjectBuilder, OneOfBuilder, Schema, Type};
use utoipa::openapi::{Ref, RefOr};
use utoipa::ToSchema;

use super::train::MAX_TRIALS;
use crate::operators::KINDS;

/// `{"type": "integer", "minimum": min}`.
fn unsigned(min: u64) -> ObjectBuilder {
    ObjectBuilder::new()
        .schema_type(Type::Integer)
        .minimum(Some(min as f64))
}

/// A seed: any u64.
pub fn seed() -> utoipa::openapi::Object {
    unsigned(0).default(Some(0.into())).build()
}

/// A count of at least one (epochs, iterations, batch size), or absent.
pub fn count() -> utoipa::openapi::Object {
    unsigned(1).build()
}

/// Early stopping's patience in validation checks without improvement (0: stop at the first), or
/// absent.
pub fn patience() -> utoipa::openapi::Object {
    unsigned(0).build()
}

/// Trials per kind and response: 1 to `MAX_TRIALS`.
pub fn trials() -> utoipa::openapi::Object {
    unsigned(1)
        .maximum(Some(MAX_TRIALS as f64))
        .default(Some(1.into()))
        .build()
}

/// A training's arithmetic (`operators::Precision`): f32 or bf16.
pub fn precision() -> utoipa::openapi::Object {
    ObjectBuilder::new()
        .schema_type(Type::String)
        .enum_values(Some(["f32", "bf16"]))
        .default(Some("f32".into()))
        .build()
}

/// One of the ten model kinds (`operators::KINDS`).
pub fn kind() -> ObjectBuilder {
    ObjectBuilder::new()
        .schema_type(Type::String)
        .enum_values(Some(KINDS))
}

/// A model kind, or absent (`TrainRequest.model`).
pub fn model() -> utoipa::openapi::Object {
    kind().build()
}

/// A study's kinds: `"all"` (the paper's nine and `linear`), one kind, or a list of them.
pub fn study_kinds() -> OneOfBuilder {
    let one = ObjectBuilder::new()
        .schema_type(Type::String)
        .enum_values(Some(std::iter::once("all").chain(KINDS)))
        .description(Some(
            "\"all\" (the paper's nine kinds and linear) or one kind",
        ));
    let many = ArrayBuilder::new().items(kind()).min_items(Some(1));
    OneOfBuilder::new().item(one).item(many)
}

/// A reference to the `Response` schema (`dataset::Response`'s, named by its own `ToSchema`).
fn response() -> RefOr<Schema> {
    RefOr::Ref(Ref::from_schema_name(
        <crate::dataset::Response as ToSchema>::name(),
    ))
}

/// A study's responses: one (`Response`) or a list of them.
pub fn study_responses() -> OneOfBuilder {
    OneOfBuilder::new()
        .item(response())
        .item(ArrayBuilder::new().items(response()))
}

/// A multi-response network's responses: two to four, each once (`TrainRequest.responses`).
pub fn responses() -> utoipa::openapi::schema::Array {
    ArrayBuilder::new()
        .items(response())
        .min_items(Some(2))
        .max_items(Some(4))
        .unique_items(true)
        .build()
}

/// A full model spec (`operators::ModelSpec`): an object with a `kind` tag.
pub fn spec() -> utoipa::openapi::Object {
    ObjectBuilder::new()
        .schema_type(Type::Object)
        .property("kind", kind())
        .required("kind")
        .description(Some(
            "A full ModelSpec with a kind tag; overrides model and preset",
        ))
        .build()
}

/// A user-given label: the `Name` schema, which the HTTP layer states beside the check that enforces it.
pub fn name() -> Ref {
    Ref::from_schema_name("Name")
}
