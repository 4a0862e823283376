//! Platforms: a named bundle of registered models, one or more per response, that share one record
//! shape (nt, dt) and one kind of initial conditions. A platform and its members are written in one
//! transaction, so a half-made platform is never seen.

use sqlx::FromRow;

use super::models::ModelRow;
use super::{now_rfc3339, Store, StoreError, Table};

#[derive(Debug, Clone, FromRow)]
pub struct PlatformRow {
    pub id: String,
    pub name: String,
    pub nt: i64,
    pub dt: f64,
    pub varying_ic: bool,
    pub created_at: String,
}

/// One member: `model_id` answers for `response` (through its output `output` when the model has
/// several outputs; `None` for a single-response model).
#[derive(Debug, Clone, FromRow)]
pub struct MemberRow {
    pub platform_id: String,
    pub response: String,
    pub model_id: String,
    pub output: Option<String>,
    pub position: i64,
}

pub struct NewMember<'a> {
    pub response: &'a str,
    pub model_id: &'a str,
    pub output: Option<&'a str>,
}

const PLATFORM_COLUMNS: &str = "id, name, nt, dt, varying_ic, created_at";

impl Table for PlatformRow {
    const TABLE: &'static str = "platforms";
    const COLUMNS: &'static str = PLATFORM_COLUMNS;
}
const MEMBER_COLUMNS: &str = "platform_id, response, model_id, output, position";

impl Store {
    pub async fn insert_platform(
        &self,
        id: &str,
        name: &str,
        nt: i64,
        dt: f64,
        varying_ic: bool,
        members: &[NewMember<'_>],
    ) -> Result<PlatformRow, StoreError> {
        let mut tx = self.write_tx().await?;
        let row: PlatformRow = on_tx!(&mut tx, |c| {
            sqlx::query_as(&format!(
            "INSERT INTO platforms (id, name, nt, dt, varying_ic, created_at) VALUES ($1, $2, $3, $4, $5, $6) \
             RETURNING {PLATFORM_COLUMNS}"
        ))
        .bind(id)
        .bind(name)
        .bind(nt)
        .bind(dt)
        .bind(varying_ic)
        .bind(now_rfc3339())
        .fetch_one(c).await?
        });
        for (i, m) in members.iter().enumerate() {
            on_tx!(&mut tx, |c| sqlx::query(
                "INSERT INTO platform_members (platform_id, response, model_id, output, position) \
                 VALUES ($1, $2, $3, $4, $5)",
            )
            .bind(id)
            .bind(m.response)
            .bind(m.model_id)
            .bind(m.output)
            .bind(i as i64)
            .execute(c)
            .await?
            .rows_affected());
        }
        tx.commit().await?;
        Ok(row)
    }

    pub async fn platform(&self, id: &str) -> Result<Option<PlatformRow>, StoreError> {
        self.by_id(id).await
    }

    /// A platform by id or, failing that, by name (the newest of that name): OIP clients use names.
    pub async fn platform_by_id_or_name(
        &self,
        key: &str,
    ) -> Result<Option<PlatformRow>, StoreError> {
        self.by_id_or_name(key).await
    }

    pub async fn platforms(
        &self,
        limit: i64,
        before: Option<&str>,
    ) -> Result<Vec<PlatformRow>, StoreError> {
        self.page(limit, before).await
    }

    /// The members of a platform with their models, in the order they were given.
    pub async fn platform_members(
        &self,
        platform_id: &str,
    ) -> Result<Vec<(MemberRow, ModelRow)>, StoreError> {
        let members: Vec<MemberRow> = on_pool!(self, |p| sqlx::query_as(&format!(
            "SELECT {MEMBER_COLUMNS} FROM platform_members WHERE platform_id = $1 ORDER BY position"
        ))
        .bind(platform_id)
        .fetch_all(p)
        .await?);
        let mut out = Vec::with_capacity(members.len());
        for m in members {
            // RESTRICT on the foreign key keeps every member's model present.
            if let Some(model) = self.model(&m.model_id).await? {
                out.push((m, model));
            }
        }
        Ok(out)
    }

    /// Ids of the platforms a model belongs to (a model in a platform cannot be deleted).
    pub async fn platforms_of_model(&self, model_id: &str) -> Result<Vec<String>, StoreError> {
        Ok(on_pool!(self, |p| {
            sqlx::query_scalar(
            "SELECT DISTINCT platform_id FROM platform_members WHERE model_id = $1 ORDER BY platform_id",
        )
        .bind(model_id)
        .fetch_all(p).await?
        }))
    }

    /// Deletes a platform and its members (not the models); returns whether it existed.
    pub async fn delete_platform(&self, id: &str) -> Result<bool, StoreError> {
        Ok(
            on_pool!(self, |p| sqlx::query("DELETE FROM platforms WHERE id = $1")
                .bind(id)
                .execute(p)
                .await?
                .rows_affected())
                > 0,
        )
    }
}
