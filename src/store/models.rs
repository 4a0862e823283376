//! Registered models: one per successful training trial, pointing at its checkpoint directory. A
//! multi-response model answers for several responses: `response` is its first, `responses` (JSON)
//! lists all of them in the order of its output blocks.

use sqlx::FromRow;

use super::{now_rfc3339, JsonText, Store, StoreError, Table};

#[derive(Debug, Clone, FromRow)]
pub struct ModelRow {
    pub id: String,
    pub name: String,
    pub run_id: Option<String>,
    pub kind: String,
    pub response: String,
    pub dataset_id: Option<String>,
    pub varying_ic: bool,
    pub nt: i64,
    pub dt: f64,
    pub metrics: JsonText<serde_json::Value>,
    pub checkpoint_path: String,
    pub created_at: String,
    /// JSON array of every response of a multi-response model, in output order; `None` for a
    /// single-response model (it answers for `response`).
    pub responses: Option<JsonText<Vec<String>>>,
}

impl ModelRow {
    /// The responses this model answers for, in the order of its output blocks.
    pub fn responses(&self) -> Vec<String> {
        self.responses
            .as_ref()
            .map(|r| r.0.clone())
            .filter(|r| !r.is_empty())
            .unwrap_or_else(|| vec![self.response.clone()])
    }

    /// Output blocks of nt values per record (1 for a single-response model).
    pub fn outputs(&self) -> usize {
        self.responses().len()
    }

    /// Which output block holds `response`, if the model answers for it.
    pub fn output_of(&self, response: &str) -> Option<usize> {
        self.responses().iter().position(|r| r == response)
    }
}

pub struct NewModel<'a> {
    pub id: &'a str,
    pub name: &'a str,
    pub run_id: Option<&'a str>,
    pub kind: &'a str,
    pub response: &'a str,
    pub dataset_id: Option<&'a str>,
    pub varying_ic: bool,
    pub nt: i64,
    pub dt: f64,
    pub metrics: &'a serde_json::Value,
    pub checkpoint_path: &'a str,
    /// Every response, in output order; more than one only for a multi-response model.
    pub responses: &'a [&'a str],
}

impl NewModel<'_> {
    /// The `responses` column: a JSON list for a multi-response model, NULL otherwise.
    pub fn responses_column(&self) -> Option<String> {
        (self.responses.len() > 1).then(|| serde_json::json!(self.responses).to_string())
    }
}

const MODEL_COLUMNS: &str =
    "id, name, run_id, kind, response, dataset_id, varying_ic, nt, dt, metrics, checkpoint_path, created_at, responses";

impl Table for ModelRow {
    const TABLE: &'static str = "models";
    const COLUMNS: &'static str = MODEL_COLUMNS;
}

impl Store {
    pub async fn insert_model(&self, m: &NewModel<'_>) -> Result<ModelRow, StoreError> {
        Ok(on_pool!(self, |p| {
            sqlx::query_as(&format!(
            "INSERT INTO models (id, name, run_id, kind, response, dataset_id, varying_ic, nt, dt, metrics, checkpoint_path, created_at, responses) \
             VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13) ON CONFLICT (id) DO UPDATE SET name = excluded.name RETURNING {MODEL_COLUMNS}"
        ))
        .bind(m.id)
        .bind(m.name)
        .bind(m.run_id)
        .bind(m.kind)
        .bind(m.response)
        .bind(m.dataset_id)
        .bind(m.varying_ic)
        .bind(m.nt)
        .bind(m.dt)
        .bind(m.metrics.to_string())
        .bind(m.checkpoint_path)
        .bind(now_rfc3339())
        .bind(m.responses_column())
        .fetch_one(p).await?
        }))
    }

    pub async fn model(&self, id: &str) -> Result<Option<ModelRow>, StoreError> {
        self.by_id(id).await
    }

    /// A model by id or, failing that, by name (the newest of that name): OIP clients address models by name.
    pub async fn model_by_id_or_name(&self, key: &str) -> Result<Option<ModelRow>, StoreError> {
        self.by_id_or_name(key).await
    }

    /// Models, newest first; `response` lists every model that answers for it, multi-response ones
    /// included (their `responses` list holds it as a quoted name).
    pub async fn models(
        &self,
        response: Option<&str>,
        kind: Option<&str>,
        limit: i64,
        before: Option<&str>,
    ) -> Result<Vec<ModelRow>, StoreError> {
        Ok(on_pool!(self, |p| {
            sqlx::query_as(&format!(
            "SELECT {MODEL_COLUMNS} FROM models \
             WHERE ($1 IS NULL OR response = $1 OR responses LIKE '%\"' || $1 || '\"%') AND ($2 IS NULL OR kind = $2) \
             AND ($3 IS NULL OR id < $3) ORDER BY id DESC LIMIT $4"
        ))
        .bind(response)
        .bind(kind)
        .bind(before)
        .bind(limit)
        .fetch_all(p).await?
        }))
    }

    /// (run id, model id) of the models registered from any of `run_ids`, in one query.
    pub async fn models_of_runs(
        &self,
        run_ids: &[String],
    ) -> Result<Vec<(String, String)>, StoreError> {
        if run_ids.is_empty() {
            return Ok(Vec::new());
        }
        let placeholders: Vec<String> = (1..=run_ids.len()).map(|i| format!("${i}")).collect();
        let sql = format!(
            "SELECT run_id, id FROM models WHERE run_id IN ({}) ORDER BY id",
            placeholders.join(", ")
        );
        Ok(on_pool!(self, |p| {
            let mut query = sqlx::query_as(&sql);
            for id in run_ids {
                query = query.bind(id);
            }
            query.fetch_all(p).await?
        }))
    }

    pub async fn models_of_run(&self, run_id: &str) -> Result<Vec<ModelRow>, StoreError> {
        self.rows_where("run_id = $1", run_id).await
    }

    /// Deletes the row; returns it so the caller can remove its checkpoint directory.
    pub async fn delete_model(&self, id: &str) -> Result<Option<ModelRow>, StoreError> {
        self.delete_by_id(id).await
    }
}
