//! The campaign layer's errors: a case's run, the campaign folder's
//! records and claims, and Slurm. A case's failure is recorded with its
//! message (the record's `error`); what stops a worker or a submit is
//! returned.

use std::io;
use std::path::PathBuf;

use crate::scenario::InputError;
use crate::sim::RunError;
use crate::text::io_reason;

/// Why a case, a worker or a submit failed.
#[derive(Debug, thiserror::Error)]
pub enum CampaignError {
    /// A case's scenario or range was refused.
    #[error("{0}")]
    Input(#[from] InputError),
    /// A case's run failed.
    #[error("{0}")]
    Run(#[from] RunError),
    /// A case's summary could not be made JSON.
    #[error("{0}")]
    Json(#[from] serde_json::Error),
    /// A case's summary lacks a field the campaign collects.
    #[error("the {kind} summary has no field {field:?}")]
    NoField {
        /// The run kind's word.
        kind: &'static str,
        /// The dotted path asked for.
        field: String,
    },
    /// A record cannot be written.
    #[error("cannot write {}: {}", path.display(), io_reason(source))]
    Record {
        /// The record's file.
        path: PathBuf,
        /// Why.
        source: io::Error,
    },
    /// A case cannot be claimed.
    #[error("cannot claim case {id}: {}: {}", path.display(), io_reason(source))]
    Claim {
        /// The case's id.
        id: String,
        /// The claim's file.
        path: PathBuf,
        /// Why.
        source: io::Error,
    },
    /// Slurm is not there, refused or answered what is not understood.
    #[error(transparent)]
    Slurm(#[from] SlurmError),
}

/// Why a Slurm step failed.
#[derive(Debug, thiserror::Error)]
pub enum SlurmError {
    /// The Slurm command is not installed.
    #[error("{0} not found: install Slurm (Debian: slurm-wlm) or run the shards yourself with `mill-host campaign run FILE --out DIR --shard I/N`")]
    NotInstalled(String),
    /// The command failed: the command line and what it said (one line).
    #[error("{command}: {said}")]
    Command {
        /// Program and arguments.
        command: String,
        /// Its error output (or why it could not run), on one line.
        said: String,
    },
    /// A path of the submit cannot be resolved.
    #[error("{}: {source}", path.display())]
    Path {
        /// The path.
        path: PathBuf,
        /// Why.
        source: io::Error,
    },
    /// The batch script cannot be written.
    #[error("cannot write {}: {source}", path.display())]
    Script {
        /// The script's path.
        path: PathBuf,
        /// Why.
        source: io::Error,
    },
    /// The campaign folder's plan cannot be read.
    #[error("{0}")]
    Plan(#[from] InputError),
    /// sbatch printed no job id.
    #[error("sbatch answered {0:?}, not a job id")]
    NoJobId(String),
}

impl SlurmError {
    /// Whether a failed command said `text`.
    pub fn said(&self, text: &str) -> bool {
        matches!(self, Self::Command { said, .. } if said.contains(text))
    }
}
