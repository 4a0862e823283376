//! The OpenAPI document matches the server: every route the code registers is documented with its
//! methods, every documented operation is routed, and live responses fit their documented schemas.
//! The document is generated from code merged over the hand-written rest (`api::openapi`: info,
//! security schemes and five core types' schemas): each path and schema has one source, every
//! operation says what a client needs, and the hand-written schemas are held to their types.
mod common;

use std::collections::{BTreeMap, BTreeSet};

use common::spawn_app;
use seakeep::api::openapi;
use serde_json::{json, Value};

fn document() -> Value {
    serde_json::from_str(openapi::document()).expect("the served document parses")
}

#[test]
fn each_path_and_schema_has_one_source() {
    let hand = openapi::handwritten();
    let generated = openapi::generated();
    let paths = generated["paths"].as_object().unwrap();
    assert!(paths.len() >= 11, "only {:?} generated", paths.keys());
    for path in paths.keys() {
        assert!(
            hand["paths"].get(path).is_none(),
            "{path} is generated and still in openapi/openapi.json: delete it there"
        );
    }
    for name in generated["components"]["schemas"]
        .as_object()
        .unwrap()
        .keys()
    {
        assert!(
            hand["components"]["schemas"].get(name).is_none(),
            "schema {name} is generated and still in openapi/openapi.json: delete it there"
        );
    }
}

fn refs<'a>(value: &'a Value, out: &mut Vec<&'a str>) {
    match value {
        Value::Object(map) => {
            if let Some(Value::String(r)) = map.get("$ref") {
                out.push(r);
            }
            map.values().for_each(|v| refs(v, out));
        }
        Value::Array(items) => items.iter().for_each(|v| refs(v, out)),
        _ => {}
    }
}

#[test]
fn every_reference_resolves() {
    let doc = document();
    let mut found = Vec::new();
    refs(&doc, &mut found);
    assert!(found.len() > 100, "only {} references", found.len());
    for r in found {
        let name = r
            .strip_prefix("#/components/schemas/")
            .unwrap_or_else(|| panic!("{r} is not a component schema"));
        assert!(
            doc["components"]["schemas"].get(name).is_some(),
            "{r} resolves to nothing"
        );
    }
}

/// What the hand-written operations always say, asked of every generated one: a summary and an
/// operationId, a described success, errors in the `Error` shape, 404 where a path names a resource,
/// 400 where a query can be malformed, and the bearer token with its 401 on every operation but a GET.
#[test]
fn generated_operations_are_complete() {
    let generated = openapi::generated();
    for (path, item) in generated["paths"].as_object().unwrap() {
        for (method, op) in item.as_object().unwrap() {
            let at = format!("{method} {path}");
            assert!(
                op["summary"].as_str().is_some_and(|s| !s.trim().is_empty()),
                "{at}: no summary"
            );
            assert!(op["operationId"].is_string(), "{at}: no operationId");
            let responses = op["responses"].as_object().unwrap();
            // A WebSocket's success is its 101 Switching Protocols.
            assert!(
                responses.keys().any(|s| s.starts_with('2') || s == "101"),
                "{at}: no success response"
            );
            for (status, response) in responses {
                assert!(
                    response["description"]
                        .as_str()
                        .is_some_and(|d| !d.is_empty()),
                    "{at} {status}: no description"
                );
                if status.starts_with('4') || status.starts_with('5') {
                    // /v2 is the Open Inference Protocol, whose errors have its own shape.
                    let shape = if path.starts_with("/v2") {
                        "#/components/schemas/OipError"
                    } else {
                        "#/components/schemas/Error"
                    };
                    assert_eq!(
                        response["content"]["application/json"]["schema"]["$ref"], shape,
                        "{at} {status}: an error answers with the {shape} schema"
                    );
                } else if status.starts_with('1') {
                    // An informational answer (a WebSocket's 101 Switching Protocols) has no content.
                    assert!(response.get("content").is_none(), "{at} {status}: content");
                } else {
                    assert!(
                        response["content"]
                            .as_object()
                            .is_some_and(|c| !c.is_empty()),
                        "{at} {status}: no content"
                    );
                }
            }
            let params: Vec<&Value> = op["parameters"].as_array().into_iter().flatten().collect();
            for name in path
                .split('{')
                .skip(1)
                .map(|s| s.split('}').next().unwrap())
            {
                assert!(
                    params
                        .iter()
                        .any(|p| p["name"] == name && p["in"] == "path" && p["required"] == true),
                    "{at}: path parameter {name} undocumented"
                );
                assert!(
                    responses.contains_key("404"),
                    "{at}: no 404 for an unknown {name}"
                );
            }
            if params.iter().any(|p| p["in"] == "query") || op.get("requestBody").is_some() {
                assert!(
                    responses.contains_key("400"),
                    "{at}: no 400 for a malformed request"
                );
            }
            if method != "get" {
                assert_eq!(op["security"], json!([{"bearer": []}]), "{at}: not secured");
                assert!(responses.contains_key("401"), "{at}: no 401");
            }
        }
    }
}

#[test]
fn page_bounds_are_the_codes() {
    let doc = document();
    let limit = doc["paths"]["/v1/models"]["get"]["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["name"] == "limit")
        .unwrap()["schema"]
        .clone();
    use seakeep::api::pagination::{DEFAULT_LIMIT, MAX_LIMIT};
    assert_eq!(limit["minimum"].as_f64(), Some(1.0), "{limit}");
    assert_eq!(limit["maximum"].as_f64(), Some(MAX_LIMIT as f64), "{limit}");
    assert_eq!(limit["default"].as_i64(), Some(DEFAULT_LIMIT), "{limit}");
}

/// (method, path) pairs registered with `.route(...)` in src/api/*.rs.
fn routes_in_code() -> BTreeSet<(String, String)> {
    let mut out = BTreeSet::new();
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/src/api");
    for entry in std::fs::read_dir(dir).unwrap() {
        let text = std::fs::read_to_string(entry.unwrap().path()).unwrap_or_default();
        for chunk in text.split(".route(\"").skip(1) {
            let (path, rest) = chunk.split_once('"').unwrap();
            let call = &rest[..rest.find(")\n").unwrap_or(rest.len())];
            for method in ["get", "post", "delete", "put", "patch"] {
                if call.contains(&format!(" {method}(")) || call.contains(&format!(".{method}(")) {
                    out.insert((method.to_string(), path.replace("{*", "{")));
                }
            }
        }
    }
    out
}

fn routes_in_doc(doc: &Value) -> BTreeSet<(String, String)> {
    let mut out = BTreeSet::new();
    for (path, item) in doc["paths"].as_object().unwrap() {
        for method in item
            .as_object()
            .unwrap()
            .keys()
            .filter(|k| *k != "parameters")
        {
            out.insert((method.clone(), path.clone()));
        }
    }
    out
}

#[test]
fn every_route_is_documented_and_every_documented_route_exists() {
    let code = routes_in_code();
    let doc = routes_in_doc(&document());
    assert!(code.len() > 20, "found only {code:?}");
    let undocumented: Vec<_> = code.difference(&doc).collect();
    let unrouted: Vec<_> = doc.difference(&code).collect();
    assert!(
        undocumented.is_empty(),
        "routes missing from openapi.json: {undocumented:?}"
    );
    assert!(
        unrouted.is_empty(),
        "documented but not routed: {unrouted:?}"
    );
}

/// A small JSON Schema check (type, required, properties, items, enum, $ref, allOf/oneOf): enough to
/// catch a response that lost a field or changed a type.
fn check(schema: &Value, value: &Value, doc: &Value, at: &str) -> Result<(), String> {
    if let Some(r) = schema["$ref"].as_str() {
        let name = r.rsplit('/').next().unwrap();
        return check(&doc["components"]["schemas"][name], value, doc, at);
    }
    if let Some(all) = schema["allOf"].as_array() {
        for s in all {
            check(s, value, doc, at)?;
        }
    }
    if let Some(one) = schema["oneOf"].as_array() {
        if !one.iter().any(|s| check(s, value, doc, at).is_ok()) {
            return Err(format!("{at}: {value} fits none of oneOf"));
        }
    }
    let types: Vec<&str> = match &schema["type"] {
        Value::String(t) => vec![t.as_str()],
        Value::Array(ts) => ts.iter().filter_map(|t| t.as_str()).collect(),
        _ => vec![],
    };
    if !types.is_empty() {
        let actual = match value {
            Value::Null => "null",
            Value::Bool(_) => "boolean",
            Value::Number(n) if n.is_i64() || n.is_u64() => "integer",
            Value::Number(_) => "number",
            Value::String(_) => "string",
            Value::Array(_) => "array",
            Value::Object(_) => "object",
        };
        let ok = types.contains(&actual) || (actual == "integer" && types.contains(&"number"));
        if !ok {
            return Err(format!("{at}: expected {types:?}, got {value}"));
        }
    }
    if let Some(e) = schema["enum"].as_array() {
        if !e.contains(value) {
            return Err(format!("{at}: {value} not in {e:?}"));
        }
    }
    if let Value::Object(map) = value {
        for req in schema["required"].as_array().into_iter().flatten() {
            if !map.contains_key(req.as_str().unwrap()) {
                return Err(format!("{at}: missing required {req}"));
            }
        }
        if let Some(props) = schema["properties"].as_object() {
            for (k, s) in props {
                if let Some(v) = map.get(k) {
                    check(s, v, doc, &format!("{at}.{k}"))?;
                }
            }
        }
    }
    if let (Value::Array(items), Some(s)) = (value, schema.get("items")) {
        for (i, v) in items.iter().enumerate() {
            check(s, v, doc, &format!("{at}[{i}]"))?;
        }
    }
    Ok(())
}

/// The schema `doc` gives the JSON answer of `method path` with `status`.
fn response_schema<'a>(doc: &'a Value, path: &str, method: &str, status: &str) -> &'a Value {
    &doc["paths"][path][method]["responses"][status]["content"]["application/json"]["schema"]
}

/// Asserts `value`, the answer of `method path` with `status`, fits its schema in `doc`.
fn assert_fits(doc: &Value, path: &str, method: &str, status: &str, value: &Value, at: &str) {
    check(response_schema(doc, path, method, status), value, doc, at).unwrap();
}

#[tokio::test]
async fn live_responses_fit_their_schemas() {
    let app = spawn_app().await;
    let doc = document();
    let r = app
        .post_json(
            "/v1/datasets/generate",
            &json!({"sea_states": [{"hs": 1.5, "tz": 6.5, "count": 2}], "seed": 1}),
        )
        .await;
    let submitted: Value = r.json().await.unwrap();
    let job_id = submitted["job"]["id"].as_str().unwrap().to_string();
    common::wait_for_job(&app, &job_id, 60).await;
    let dataset_id = submitted["dataset_id"].as_str().unwrap().to_string();
    let mut calls: BTreeMap<String, (String, u16)> = BTreeMap::new();
    for (path, code) in [
        ("/healthz", 200),
        ("/readyz", 200),
        ("/v1/version", 200),
        ("/v1/datasets", 200),
        ("/v1/jobs", 200),
        ("/v1/models", 200),
        ("/v2", 200),
        ("/v2/health/live", 200),
        ("/v2/health/ready", 200),
    ] {
        calls.insert(path.to_string(), (path.to_string(), code));
    }
    calls.insert("/v1/jobs/{id}".into(), (format!("/v1/jobs/{job_id}"), 200));
    calls.insert(
        "/v1/datasets/{id}".into(),
        (format!("/v1/datasets/{dataset_id}"), 200),
    );
    calls.insert("/v1/models/{id}".into(), ("/v1/models/nope".into(), 404));
    calls.insert("/v2/models/{name}".into(), ("/v2/models/nope".into(), 404));
    for (template, (url, expected)) in calls {
        let r = app.get(&url).await;
        let status = r.status().as_u16();
        assert_eq!(status, expected, "{url}");
        let body: Value = r.json().await.unwrap();
        let schema = response_schema(&doc, &template, "get", &status.to_string());
        assert!(!schema.is_null(), "no schema for GET {template} {status}");
        check(schema, &body, &doc, &url).unwrap();
    }
    for path in ["/openapi.json", "/docs", "/metrics"] {
        assert_eq!(app.get(path).await.status(), 200, "{path}");
    }
}

#[tokio::test]
async fn platform_responses_fit_their_schemas() {
    let app = spawn_app().await;
    let doc = document();
    let ds = app
        .upload(common::twin::four_response_npz(20, 32, false, 1), "twin")
        .await;
    let (pid, _) = common::twin::platform_of(&app, &ds, &["heave", "tension"], "fno").await;
    let v = app.get_json(&format!("/v1/platforms/{pid}")).await;
    assert_fits(&doc, "/v1/platforms/{id}", "get", "200", &v, "platform");
    let v = app.get_json("/v1/platforms").await;
    assert_fits(&doc, "/v1/platforms", "get", "200", &v, "platforms");
    let v = app
        .post_ok(
            &format!("/v1/platforms/{pid}/predict"),
            &json!({"eta": [vec![0.1f32; 32], vec![0.2f32; 32]]}),
        )
        .await;
    assert_fits(
        &doc,
        "/v1/platforms/{id}/predict",
        "post",
        "200",
        &v,
        "prediction",
    );
    let v = app
        .post_accepted(
            &format!("/v1/platforms/{pid}/assess"),
            &json!({"hs": 3.0, "tz": 8.0, "duration_s": 100.0}),
        )
        .await;
    assert_fits(
        &doc,
        "/v1/platforms/{id}/assess",
        "post",
        "202",
        &v,
        "assess",
    );
    let done = common::wait_for_job(&app, v["id"].as_str().unwrap(), 120).await;
    assert_eq!(done["state"], "succeeded", "{done}");
}

#[tokio::test]
async fn multi_response_answers_fit_their_schemas() {
    let app = spawn_app().await;
    let doc = document();
    let ds = app
        .upload(common::twin::four_response_npz(20, 32, false, 2), "multi")
        .await;
    let done = app
        .run_job(
            json!({"dataset_id": ds, "responses": ["heave", "tension"], "model": "gru",
                   "preset": "small", "epochs": 1}),
        )
        .await;
    let id = &common::model_of(&done);
    let model = app.get_json(&format!("/v1/models/{id}")).await;
    assert_fits(&doc, "/v1/models/{id}", "get", "200", &model, "model");
    for body in [
        json!({"eta": vec![0.1f32; 32]}),
        json!({"eta": vec![vec![0.1f32; 32]; 2]}),
    ] {
        let v = app
            .post_ok(&format!("/v1/models/{id}/predict"), &body)
            .await;
        assert_fits(
            &doc,
            "/v1/models/{id}/predict",
            "post",
            "200",
            &v,
            "multi prediction",
        );
        // it is the multi-response form, not the single one
        check(
            &doc["components"]["schemas"]["MultiPrediction"],
            &v,
            &doc,
            "multi",
        )
        .unwrap();
        assert!(check(
            &doc["components"]["schemas"]["SinglePrediction"],
            &v,
            &doc,
            "single"
        )
        .is_err());
    }
    let v = common::twin::create_platform(&app, json!({"model": id})).await;
    assert_fits(&doc, "/v1/platforms", "post", "201", &v, "platform");
    let v = app.get_json(&format!("/v2/models/{id}")).await;
    assert_fits(&doc, "/v2/models/{name}", "get", "200", &v, "oip model");
}

/// The field names serde reads for the struct `T`: what its derived `Deserialize` hands
/// `deserialize_struct`, caught by a deserializer that reads nothing else.
fn serde_fields<T: serde::de::DeserializeOwned>() -> BTreeSet<&'static str> {
    use serde::de::{Error, Visitor};
    struct Catch<'a>(&'a mut Option<&'static [&'static str]>);
    impl<'de> serde::Deserializer<'de> for Catch<'_> {
        type Error = serde::de::value::Error;
        fn deserialize_any<V: Visitor<'de>>(self, _: V) -> Result<V::Value, Self::Error> {
            Err(Error::custom("not a struct"))
        }
        fn deserialize_struct<V: Visitor<'de>>(
            self,
            _: &'static str,
            fields: &'static [&'static str],
            _: V,
        ) -> Result<V::Value, Self::Error> {
            *self.0 = Some(fields);
            Err(Error::custom("caught"))
        }
        serde::forward_to_deserialize_any! {
            bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string bytes byte_buf
            option unit unit_struct newtype_struct seq tuple tuple_struct map enum identifier
            ignored_any
        }
    }
    let mut fields = None;
    let _ = T::deserialize(Catch(&mut fields));
    fields
        .unwrap_or_else(|| panic!("{} is not a plain struct", std::any::type_name::<T>()))
        .iter()
        .copied()
        .collect()
}

/// `serde_fields` of the type of `_value` (for a type the crate does not name publicly).
fn serde_fields_of<T: serde::de::DeserializeOwned>(_value: &T) -> BTreeSet<&'static str> {
    serde_fields::<T>()
}

fn property_names(schema: &Value) -> BTreeSet<&str> {
    schema["properties"]
        .as_object()
        .unwrap_or_else(|| panic!("no properties in {schema}"))
        .keys()
        .map(String::as_str)
        .collect()
}

/// The schemas of the core's types stay hand-written (the sea and operators layers are free of
/// utoipa), so this holds each to its type: the properties the document lists are the fields serde
/// reads, and each default the document states is the type's `Default`.
#[test]
fn hand_written_schemas_are_their_types() {
    use seakeep::sea::{CaseRequest, SimOptions, SimulateRequest, SplitFractions};
    let doc = document();
    let schemas = &doc["components"]["schemas"];
    let request = SimulateRequest::default();
    let mut generate = serde_fields::<SimulateRequest>();
    generate.insert("name");
    let options = SimOptions::default();
    let cases: [(&str, &Value, BTreeSet<&str>); 9] = [
        ("GenerateRequest", &schemas["GenerateRequest"], generate),
        (
            "GenerateRequest.case",
            &schemas["GenerateRequest"]["properties"]["case"],
            serde_fields::<CaseRequest>(),
        ),
        (
            "GenerateRequest.split",
            &schemas["GenerateRequest"]["properties"]["split"],
            serde_fields::<SplitFractions>(),
        ),
        (
            "SimOptions",
            &schemas["SimOptions"],
            serde_fields::<SimOptions>(),
        ),
        (
            "SimOptions.hull_drag",
            &schemas["SimOptions"]["properties"]["hull_drag"],
            serde_fields_of(&options.hull_drag),
        ),
        (
            "SimOptions.line",
            &schemas["SimOptions"]["properties"]["line"],
            serde_fields_of(&options.line),
        ),
        (
            "SeaStateCount",
            &schemas["SeaStateCount"],
            serde_fields::<seakeep::sea::SeaStateCount>(),
        ),
        (
            "Spectrum",
            &schemas["Spectrum"],
            serde_fields_of(&request.spectrum),
        ),
        (
            "Predictability",
            &schemas["Predictability"],
            serde_fields::<seakeep::operators::Predictability>(),
        ),
    ];
    for (name, schema, fields) in &cases {
        assert_eq!(
            &property_names(schema),
            fields,
            "{name}: properties vs serde fields"
        );
    }
    let predictability_required: BTreeSet<&str> = schemas["Predictability"]["required"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    assert_eq!(
        predictability_required,
        serde_fields::<seakeep::operators::Predictability>(),
        "Predictability: every field is always written"
    );
    // Defaults: each stated default is the Default's value (floats compared as numbers).
    let defaults = [
        (
            "SimOptions",
            &schemas["SimOptions"],
            serde_json::to_value(&options).unwrap(),
        ),
        (
            "SimOptions.hull_drag",
            &schemas["SimOptions"]["properties"]["hull_drag"],
            serde_json::to_value(options.hull_drag).unwrap(),
        ),
        (
            "SimOptions.line",
            &schemas["SimOptions"]["properties"]["line"],
            serde_json::to_value(&options.line).unwrap(),
        ),
        (
            "Spectrum",
            &schemas["Spectrum"],
            serde_json::to_value(request.spectrum).unwrap(),
        ),
    ];
    let mut stated = 0;
    for (name, schema, value) in defaults {
        for (field, property) in schema["properties"].as_object().unwrap() {
            let Some(default) = property.get("default") else {
                continue;
            };
            // A field serialisation leaves out at its default (pretension_kn) has nothing to compare.
            let Some(actual) = value.get(field) else {
                continue;
            };
            stated += 1;
            let same = match (default.as_f64(), actual.as_f64()) {
                (Some(a), Some(b)) => a == b,
                _ => default == actual,
            };
            assert!(
                same,
                "{name}.{field}: the document says {default}, the code {actual}"
            );
        }
    }
    assert!(stated >= 15, "only {stated} defaults checked");
}
