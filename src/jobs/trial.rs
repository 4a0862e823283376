//! One trial of training, as every trainer of the project runs it: the HTTP training job, `seakeep
//! train`, `seakeep study` and the paper bench all call `train_trial`, and all report what it returns,
//! the typed `TrialReport`. The report is what `GET /v1/runs/{id}` shows as `test_metrics` and what a
//! training job's result lists under `trials[].test`; its field names are the API's.

use std::collections::BTreeMap;
use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::dataset::{Dataset, Response};
use crate::operators::{
    self, CancelFlag, EpochProgress, Metrics, OperatorError, ResponseMetrics, TrainOutcome,
    TrainedModel, Training,
};

/// One response's test metrics beside the trivial predictor's (the training split's mean response).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResponseReport {
    pub test_mse: f64,
    pub test_rel_l2: f64,
    /// 1 - MSE / trivial MSE; null where the trivial MSE is 0 (nothing to explain).
    pub test_skill: Option<f64>,
    pub test_fluct_rel_l2: f64,
    pub trivial_test_mse: f64,
    pub trivial_test_rel_l2: f64,
    pub trivial_test_fluct_rel_l2: f64,
}

impl ResponseReport {
    pub fn new(test: &Metrics, trivial: &Metrics) -> ResponseReport {
        ResponseReport {
            test_mse: test.mse,
            test_rel_l2: test.rel_l2,
            test_skill: Some(operators::metrics::skill(test.mse, trivial.mse))
                .filter(|v| v.is_finite()),
            test_fluct_rel_l2: test.fluct_rel_l2,
            trivial_test_mse: trivial.mse,
            trivial_test_rel_l2: trivial.rel_l2,
            trivial_test_fluct_rel_l2: trivial.fluct_rel_l2,
        }
    }
}

impl From<&ResponseMetrics> for ResponseReport {
    fn from(m: &ResponseMetrics) -> ResponseReport {
        ResponseReport::new(&m.test, &m.trivial_test)
    }
}

/// The model a fine-tuned trial started from, and what became of its normaliser.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Lineage {
    pub model_id: String,
    /// `keep` or `refit`.
    pub normalizer: String,
}

/// What one trained trial reports. A multi-response model's top-level metrics are its first
/// response's; `per_response` has every one's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialReport {
    #[serde(flatten)]
    pub metrics: ResponseReport,
    pub best_epoch: usize,
    pub epochs: usize,
    pub iterations: usize,
    /// Training, validation and test records.
    pub split_sizes: (usize, usize, usize),
    pub parameters: i64,
    /// Prediction time per record, on up to 100 of the dataset's records in one batch.
    pub inference_ms_per_record: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub from_model: Option<Lineage>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub responses: Option<Vec<Response>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub per_response: Option<BTreeMap<Response, ResponseReport>>,
}

impl TrialReport {
    /// The report of a finished training, with its measured prediction time per record.
    pub fn new(outcome: &TrainOutcome, inference_ms_per_record: Option<f64>) -> TrialReport {
        let multi = outcome.per_response.len() > 1;
        TrialReport {
            metrics: ResponseReport::new(&outcome.test, &outcome.trivial_test),
            best_epoch: outcome.best_epoch,
            epochs: outcome.epochs,
            iterations: outcome.iterations,
            split_sizes: outcome.split_sizes,
            parameters: outcome.model.meta.parameters,
            inference_ms_per_record,
            from_model: None,
            responses: multi.then(|| outcome.per_response.iter().map(|m| m.response).collect()),
            per_response: multi.then(|| {
                outcome
                    .per_response
                    .iter()
                    .map(|m| (m.response, m.into()))
                    .collect()
            }),
        }
    }

    /// As JSON, the form stored with the run and shown by the API.
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::to_value(self).unwrap_or(serde_json::Value::Null)
    }
}

/// A finished trial: the trained model and its history, the report, and the wall time of the training.
pub struct Trial {
    pub outcome: TrainOutcome,
    pub report: TrialReport,
    pub train_seconds: f64,
}

/// Trains one trial (`plan`: the resolved spec and options, and optionally a model to start from and
/// where a resumable training, an HTTP job, keeps its state) and reports it.
pub fn train_trial(
    plan: &Training,
    progress: &mut dyn FnMut(&EpochProgress),
    cancel: &CancelFlag,
) -> Result<Trial, OperatorError> {
    let started = Instant::now();
    let mut outcome = plan.run(progress, cancel)?;
    let train_seconds = started.elapsed().as_secs_f64();
    // Timed as the server predicts: with the inference form built (the weights are final here).
    outcome.model.prepare_for_inference();
    let inference_ms = inference_ms_per_record(
        &outcome.model,
        plan.dataset,
        plan.spec.io().initial_conditions,
    );
    let report = TrialReport::new(&outcome, inference_ms);
    Ok(Trial {
        outcome,
        report,
        train_seconds,
    })
}

/// Prediction time per record, measured on up to 100 of the dataset's records in one batch (the
/// caller has prepared `model`, as the server prepares what it serves).
pub fn inference_ms_per_record(
    model: &TrainedModel,
    dataset: &Dataset,
    with_ic: bool,
) -> Option<f64> {
    let k = dataset.len().min(100);
    let nt = dataset.nt();
    let ic = with_ic.then(|| &dataset.ic[..k * 6]);
    let started = Instant::now();
    operators::predict(model, &dataset.eta[..k * nt], k, ic).ok()?;
    Some(started.elapsed().as_secs_f64() * 1e3 / k.max(1) as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn metrics(mse: f64, rel_l2: f64) -> Metrics {
        Metrics {
            mse,
            rel_l2,
            fluct_rel_l2: rel_l2 * 2.0,
            per_sample: Vec::new(),
        }
    }

    #[test]
    fn skill_is_null_where_the_trivial_predictor_is_exact() {
        let r = ResponseReport::new(&metrics(0.5, 0.1), &metrics(2.0, 0.4));
        assert_eq!(r.test_skill, Some(0.75));
        let exact = ResponseReport::new(&metrics(0.5, 0.1), &metrics(0.0, 0.0));
        assert_eq!(exact.test_skill, None);
        let v = serde_json::to_value(&exact).unwrap();
        assert!(v["test_skill"].is_null());
        assert_eq!(v["trivial_test_fluct_rel_l2"], 0.0);
    }

    #[test]
    fn the_report_reads_back_and_names_what_the_api_shows() {
        let report = TrialReport {
            metrics: ResponseReport::new(&metrics(0.5, 0.1), &metrics(2.0, 0.4)),
            best_epoch: 3,
            epochs: 4,
            iterations: 40,
            split_sizes: (8, 1, 1),
            parameters: 1234,
            inference_ms_per_record: Some(0.2),
            from_model: Some(Lineage {
                model_id: "m".into(),
                normalizer: "keep".into(),
            }),
            responses: Some(vec![Response::Heave, Response::Pitch]),
            per_response: Some(BTreeMap::from([(
                Response::Pitch,
                ResponseReport::new(&metrics(1.0, 0.2), &metrics(2.0, 0.4)),
            )])),
        };
        let v = report.to_json();
        // flattened: the metrics sit beside the epochs, as the API has always shown them
        assert_eq!(v["test_mse"], 0.5);
        assert_eq!(v["split_sizes"], serde_json::json!([8, 1, 1]));
        assert_eq!(v["responses"], serde_json::json!(["heave", "pitch"]));
        assert_eq!(v["per_response"]["pitch"]["test_skill"], 0.5);
        assert_eq!(v["from_model"]["normalizer"], "keep");
        let back: TrialReport = serde_json::from_value(v).unwrap();
        assert_eq!(back, report);
        // a single-response trial has no per-response part
        let single = TrialReport {
            responses: None,
            per_response: None,
            from_model: None,
            ..report
        };
        let v = single.to_json();
        assert!(v.get("per_response").is_none() && v.get("from_model").is_none());
    }
}
