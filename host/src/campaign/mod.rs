//! Campaigns: many cases of one kind of run, planned, sharded
//! deterministically, run anywhere (one machine, a Slurm job array, a
//! Kubernetes Indexed Job, a CI matrix), resumed, and merged into one table.
//!
//! - [`plan`]: the campaign file (TOML) → every case resolved and validated,
//!   each with a stable id (a hash of the resolved scenario, the run and the
//!   project version: the same case has the same id on every machine);
//! - [`shard`]: which cases a worker runs (by id, the same split everywhere);
//! - [`store`]: the campaign folder: the plan (the campaign, then a line
//!   per case), the records, the logs;
//! - [`log`]: the records of each shard, appended to its own log, framed
//!   and checksummed (a torn last record of a killed worker is told);
//! - [`merge`]: the records → the result table, byte-identical whatever the
//!   sharding, and the summary (done, failed, missing, CPU and wall time);
//! - [`slurm`]: the sbatch script, the submission, the wait;
//! - [`case`]: one case's run and its time estimate;
//! - [`progress`]: cases done, rate and time left, on a terminal or once a
//!   minute in a log.
//!
//! The format and the contracts are in `docs/campaigns.md`.

pub mod case;
mod error;
pub mod log;
pub mod merge;
pub mod plan;
pub mod progress;
pub mod shard;
pub mod slurm;
pub mod store;
pub mod worker;

pub use error::{CampaignError, SlurmError};
pub use plan::{Campaign, Case, RunKind};
pub use shard::Shard;

/// One case's outcome as its record keeps it.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Record {
    /// The case's stable id.
    pub id: String,
    /// The campaign it belongs to.
    pub campaign: String,
    /// `ok` or `failed`.
    pub status: String,
    /// The error of a failed case (one line).
    pub error: Option<String>,
    /// The collected fields, in the order of the campaign's `fields`, as
    /// their JSON text (`null` when the summary has no such value).
    pub fields: Vec<String>,
    /// CPU time of the case, s (this thread).
    pub cpu_s: f64,
    /// Wall time of the case, s.
    pub wall_s: f64,
}
