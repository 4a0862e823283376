//! Cursor pagination shared by the list endpoints: `?limit=` (1..=500, default 50) and `?before=<id>`;
//! ids are UUID v7, so "before" is "older than". The response carries `next_cursor` until the end.
//! Also the list filters that take documented values (`state`, `kind`, `response`).

use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};

use super::error::ApiError;

pub const DEFAULT_LIMIT: i64 = 50;
pub const MAX_LIMIT: i64 = 500;

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct PageQuery {
    // Parsed from text: a list query that flattens `PageQuery` into its own struct hands serde every
    // value as a string, and a plain `Option<i64>` would refuse `?limit=10` there.
    // The bounds are DEFAULT_LIMIT and MAX_LIMIT (tests/openapi.rs checks they agree).
    #[serde(default, deserialize_with = "integer_text")]
    #[param(minimum = 1, maximum = 500, default = 50)]
    pub limit: Option<i64>,
    /// Cursor: the next_cursor of the previous page
    pub before: Option<String>,
}

fn integer_text<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<i64>, D::Error> {
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Text {
        Number(i64),
        Text(String),
    }
    match Option::<Text>::deserialize(d)? {
        None => Ok(None),
        Some(Text::Number(n)) => Ok(Some(n)),
        Some(Text::Text(t)) => {
            t.trim().parse().map(Some).map_err(|_| {
                serde::de::Error::custom(format!("limit must be an integer, got '{t}'"))
            })
        }
    }
}

impl PageQuery {
    pub fn limit(&self) -> Result<i64, ApiError> {
        match self.limit {
            None => Ok(DEFAULT_LIMIT),
            Some(l) if (1..=MAX_LIMIT).contains(&l) => Ok(l),
            Some(l) => Err(ApiError::BadRequest(format!(
                "limit must be between 1 and {MAX_LIMIT}, got {l}"
            ))),
        }
    }
}

/// A page of a list, newest first.
// Its schema is the handler's `inline(Page<FooView>)`: the type a list handler returns is the type
// the document describes.
#[derive(Debug, Serialize, ToSchema)]
pub struct Page<T> {
    pub items: Vec<T>,
    /// The id to pass as `before` for the next page; null on the last page
    #[schema(required = true)]
    pub next_cursor: Option<String>,
}

impl<T> Page<T> {
    /// `items` were fetched with `limit`; a full page may have more behind it.
    pub fn new(items: Vec<T>, limit: i64, id_of: impl Fn(&T) -> String) -> Page<T> {
        let next_cursor = if items.len() as i64 == limit {
            items.last().map(id_of)
        } else {
            None
        };
        Page { items, next_cursor }
    }
}

/// A list's `state` filter (a `text_enum!`'s names): the state, or 400 naming the states.
pub(super) fn state_filter<T: std::str::FromStr<Err = String>>(
    value: Option<&str>,
) -> Result<Option<T>, ApiError> {
    value
        .map(str::parse::<T>)
        .transpose()
        .map_err(|e| ApiError::BadRequest(format!("state: {e}")))
}

/// The `response` and `kind` filters of a list: each one of the values the document lists, else 400
/// naming them (an empty page would hide the typo).
pub(super) fn check_filters(response: Option<&str>, kind: Option<&str>) -> Result<(), ApiError> {
    if let Some(r) = response {
        super::datasets::parse_response(r)?;
    }
    match kind {
        Some(k) if !crate::operators::KINDS.contains(&k) => Err(ApiError::BadRequest(format!(
            "kind must be one of {}, got '{k}'",
            crate::operators::KINDS.join(", ")
        ))),
        _ => Ok(()),
    }
}

pub(super) fn kind_schema() -> utoipa::openapi::Object {
    super::openapi::model_kind().build()
}
