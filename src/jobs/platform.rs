//! The digital twin's core, without HTTP: a platform is its registered models grouped by response
//! (one model, or several forming an ensemble). This module checks that the models of a platform fit
//! together (one record shape nt, dt and one kind of initial conditions) and predicts every response
//! of a platform from one wave record, with the ensemble mean and spread where a response has several
//! models. A multi-response model may answer for several of a platform's responses (a member row per
//! response, naming its output): it runs once per prediction and each response takes its output block.

use std::collections::BTreeMap;

use crate::dataset::Response;
use crate::jobs::inference::{Inference, InferenceError, PredictInput};
use crate::store::models::ModelRow;
use crate::store::platforms::{MemberRow, PlatformRow};

/// A platform as loaded from the store: its row and, per response, the models that answer for it (a
/// multi-response model through its output for that response, `ModelRow::output_of`).
#[derive(Debug, Clone)]
pub struct Platform {
    pub row: PlatformRow,
    pub responses: BTreeMap<Response, Vec<ModelRow>>,
}

/// The record shape every model of a platform shares.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlatformShape {
    pub nt: i64,
    pub dt: f64,
    pub varying_ic: bool,
}

/// Largest ensemble of one response: a study's trials fit, a runaway request does not.
pub const MAX_ENSEMBLE: usize = 16;

impl Platform {
    pub fn from_members(row: PlatformRow, members: Vec<(MemberRow, ModelRow)>) -> Platform {
        let mut responses: BTreeMap<Response, Vec<ModelRow>> = BTreeMap::new();
        for (m, model) in members {
            if let Some(r) = Response::parse(&m.response) {
                responses.entry(r).or_default().push(model);
            }
        }
        Platform { row, responses }
    }

    pub fn shape(&self) -> PlatformShape {
        PlatformShape {
            nt: self.row.nt,
            dt: self.row.dt,
            varying_ic: self.row.varying_ic,
        }
    }
}

fn ic_name(varying: bool) -> &'static str {
    if varying {
        "varying initial conditions"
    } else {
        "zero initial conditions"
    }
}

/// Checks that `models` (per response, in the request's order) can form one platform and returns the
/// shape they share. Every message names the models and the value that differs.
pub fn check_members(models: &[(Response, Vec<ModelRow>)]) -> Result<PlatformShape, String> {
    let Some(first) = models.iter().flat_map(|(_, ms)| ms.first()).next() else {
        return Err("a platform needs at least one model".into());
    };
    let shape = PlatformShape {
        nt: first.nt,
        dt: first.dt,
        varying_ic: first.varying_ic,
    };
    for (response, ms) in models {
        if ms.is_empty() {
            return Err(format!(
                "models.{}: give at least one model id",
                response.name()
            ));
        }
        if ms.len() > MAX_ENSEMBLE {
            return Err(format!(
                "models.{}: {} models given, an ensemble holds at most {MAX_ENSEMBLE}",
                response.name(),
                ms.len()
            ));
        }
        for m in ms {
            if m.output_of(response.name()).is_none() {
                return Err(format!(
                    "models.{}: model {} predicts {}, not {}",
                    response.name(),
                    m.id,
                    m.responses().join(", "),
                    response.name()
                ));
            }
            if m.nt != shape.nt {
                return Err(format!(
                    "models do not share nt: model {} ({}) takes records of {} points but model {} ({}) takes {}",
                    m.id, m.response, m.nt, first.id, first.response, shape.nt
                ));
            }
            if (m.dt - shape.dt).abs() > 1e-9 * shape.dt.abs().max(1.0) {
                return Err(format!(
                    "models do not share dt: model {} ({}) has dt {} s but model {} ({}) has {} s",
                    m.id, m.response, m.dt, first.id, first.response, shape.dt
                ));
            }
            if m.varying_ic != shape.varying_ic {
                return Err(format!(
                    "models do not share the initial-condition kind: model {} ({}) was trained with {} but model {} ({}) with {}",
                    m.id,
                    m.response,
                    ic_name(m.varying_ic),
                    first.id,
                    first.response,
                    ic_name(shape.varying_ic)
                ));
            }
        }
        let mut ids: Vec<&str> = ms.iter().map(|m| m.id.as_str()).collect();
        ids.sort_unstable();
        if let Some(w) = ids.windows(2).find(|w| w[0] == w[1]) {
            return Err(format!(
                "models.{}: model {} is given twice",
                response.name(),
                w[0]
            ));
        }
    }
    Ok(shape)
}

/// One response's block of a model's prediction: `values` is `[n, outputs * nt]` row-major (each record's
/// outputs response-major, as `operators::predict` returns them); the result is that output's `[n, nt]`.
pub fn output_block(
    values: &[f32],
    n: usize,
    outputs: usize,
    nt: usize,
    output: usize,
) -> Result<Vec<f32>, InferenceError> {
    let outputs = outputs.max(1);
    if values.len() != n * outputs * nt || output >= outputs {
        return Err(InferenceError::Internal(format!(
            "a prediction of {n} records has {} values, not {n} x {outputs} outputs x {nt} (output {output} wanted)",
            values.len()
        )));
    }
    if outputs == 1 {
        return Ok(values.to_vec());
    }
    Ok((0..n)
        .flat_map(|i| {
            let start = (i * outputs + output) * nt;
            values[start..start + nt].iter().copied()
        })
        .collect())
}

/// One response's prediction: `[n, nt]` row-major in the response's unit; with an ensemble also the
/// standard deviation across its models at every point (the ±2σ band is mean ± 2 std).
#[derive(Debug, Clone)]
pub struct ResponsePrediction {
    pub response: Response,
    pub model_ids: Vec<String>,
    pub mean: Vec<f32>,
    pub std: Option<Vec<f32>>,
}

#[derive(Debug, Clone)]
pub struct PlatformPrediction {
    pub responses: Vec<ResponsePrediction>,
    /// Summed model compute time (s), not counting queueing for a prediction slot.
    pub seconds: f64,
}

/// Mean and (sample, n − 1) standard deviation across the members' predictions, point by point.
pub fn ensemble_stats(members: &[Vec<f32>]) -> (Vec<f32>, Option<Vec<f32>>) {
    let k = members.len();
    if k == 1 {
        return (members[0].clone(), None);
    }
    let len = members[0].len();
    let mut mean = vec![0.0f32; len];
    let mut std = vec![0.0f32; len];
    for i in 0..len {
        let m = members.iter().map(|v| v[i] as f64).sum::<f64>() / k as f64;
        let var = members
            .iter()
            .map(|v| (v[i] as f64 - m).powi(2))
            .sum::<f64>()
            / (k - 1) as f64;
        mean[i] = m as f32;
        std[i] = var.sqrt() as f32;
    }
    (mean, Some(std))
}

/// Predicts every response of `platform` for the records of `input`. The models run at once, each on
/// one of the shared prediction slots: with two cores, a four-response platform costs about two model
/// evaluations of wall time, not four.
pub async fn predict(
    inference: &Inference,
    platform: &Platform,
    input: &PredictInput,
) -> Result<PlatformPrediction, InferenceError> {
    predict_with(inference, platform, input, false).await
}

/// As `predict`; with `batched`, each model's request joins the others queued for that model (live
/// streams of one platform share forward passes, see `Inference::predict_batched`).
pub async fn predict_with(
    inference: &Inference,
    platform: &Platform,
    input: &PredictInput,
    batched: bool,
) -> Result<PlatformPrediction, InferenceError> {
    // Each model once, however many responses it answers for.
    let mut distinct: Vec<&ModelRow> = Vec::new();
    for m in platform.responses.values().flatten() {
        if !distinct.iter().any(|d| d.id == m.id) {
            distinct.push(m);
        }
    }
    let calls = distinct.iter().map(|m| async move {
        if batched {
            inference.predict_batched(m, input.clone()).await
        } else {
            inference.predict(m, input.clone()).await
        }
    });
    let mut predicted = std::collections::HashMap::with_capacity(distinct.len());
    let mut seconds = 0.0;
    for (m, p) in distinct
        .iter()
        .zip(futures_util::future::join_all(calls).await)
    {
        let p = p?;
        seconds += p.seconds;
        predicted.insert(m.id.as_str(), p.values);
    }
    let mut out = Vec::with_capacity(platform.responses.len());
    for (response, models) in &platform.responses {
        let mut members = Vec::with_capacity(models.len());
        for m in models {
            let values = predicted
                .get(m.id.as_str())
                .ok_or_else(|| InferenceError::Internal("missing prediction".into()))?;
            let output = m.output_of(response.name()).ok_or_else(|| {
                InferenceError::Internal(format!(
                    "model {} does not predict {}",
                    m.id,
                    response.name()
                ))
            })?;
            members.push(output_block(
                values,
                input.n,
                m.outputs(),
                platform.row.nt as usize,
                output,
            )?);
        }
        let (mean, std) = ensemble_stats(&members);
        out.push(ResponsePrediction {
            response: *response,
            model_ids: models.iter().map(|m| m.id.clone()).collect(),
            mean,
            std,
        });
    }
    Ok(PlatformPrediction {
        responses: out,
        seconds,
    })
}

/// How well an ensemble's ±2σ band covers held-out truth: the fraction of points inside
/// [mean − 2σ, mean + 2σ] (a calibrated Gaussian band covers 95.45 %), the band's mean width, and the
/// mean's RMSE. A single model has no band (`coverage` None).
#[derive(Debug, Clone, serde::Serialize, PartialEq)]
pub struct BandCalibration {
    pub members: usize,
    pub points: usize,
    pub coverage_2sigma: Option<f64>,
    pub nominal_2sigma: f64,
    pub mean_band_width: Option<f64>,
    pub rmse: f64,
}

/// Two-sided Gaussian coverage of ±2σ: erf(2 / √2).
pub const NOMINAL_2SIGMA: f64 = 0.954_499_736_1;

pub fn band_calibration(p: &ResponsePrediction, truth: &[f32]) -> BandCalibration {
    let n = truth.len().min(p.mean.len());
    let se: f64 = (0..n)
        .map(|i| (p.mean[i] as f64 - truth[i] as f64).powi(2))
        .sum();
    let (coverage, width) = match &p.std {
        None => (None, None),
        Some(std) => {
            let inside = (0..n)
                .filter(|&i| (truth[i] - p.mean[i]).abs() <= 2.0 * std[i])
                .count();
            let width: f64 = std[..n].iter().map(|s| 4.0 * *s as f64).sum();
            (
                Some(inside as f64 / n.max(1) as f64),
                Some(width / n.max(1) as f64),
            )
        }
    };
    BandCalibration {
        members: p.model_ids.len(),
        points: n,
        coverage_2sigma: coverage,
        nominal_2sigma: NOMINAL_2SIGMA,
        mean_band_width: width,
        rmse: (se / n.max(1) as f64).sqrt(),
    }
}
