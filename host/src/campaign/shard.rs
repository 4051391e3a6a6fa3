//! The shard contract: worker I of N runs the cases whose stable id, read
//! as a number, is I modulo N. The split depends on the ids alone, so it is
//! the same on every machine and for every scheduler:
//!
//! - `--shard I/N` on the command line;
//! - a Slurm job array: `SLURM_ARRAY_TASK_ID` and `SLURM_ARRAY_TASK_COUNT`
//!   (the array must be `0-(N-1)`, as `campaign submit` writes it);
//! - a Kubernetes Indexed Job: `JOB_COMPLETION_INDEX` and
//!   `MILL_SHARD_COUNT` (the Job's `completions`);
//! - a CI matrix: pass `--shard` from the matrix index.
//!
//! Without any of them a worker runs every case.

use crate::scenario::InputError;

/// Worker `index` of `count`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    /// 0-based.
    pub index: u64,
    /// Workers in all (≥ 1).
    pub count: u64,
}

/// Shards a campaign may be split into.
pub const SHARDS_MAX: u64 = 100_000;

impl Shard {
    /// The whole campaign.
    pub const ALL: Self = Self { index: 0, count: 1 };

    /// `I/N` with 0 ≤ I < N ≤ [`SHARDS_MAX`].
    pub fn parse(text: &str) -> Result<Self, InputError> {
        let bad = || InputError(format!("--shard {text:?}: expected I/N with 0 <= I < N <= {SHARDS_MAX}, e.g. 3/8"));
        let (i, n) = text.split_once('/').ok_or_else(bad)?;
        let (index, count) = (i.trim().parse::<u64>().map_err(|_| bad())?, n.trim().parse::<u64>().map_err(|_| bad())?);
        Self::new(index, count).ok_or_else(bad)
    }

    fn new(index: u64, count: u64) -> Option<Self> {
        ((1..=SHARDS_MAX).contains(&count) && index < count).then_some(Self { index, count })
    }

    /// The shard the environment names (Slurm, then Kubernetes), if any.
    pub fn from_env(var: impl Fn(&str) -> Option<String>) -> Result<Option<Self>, InputError> {
        let pair = |i: &str, n: &str| -> Result<Option<Self>, InputError> {
            let (Some(iv), Some(nv)) = (var(i), var(n)) else {
                return match (var(i), var(n)) {
                    (None, None) => Ok(None),
                    _ => Err(InputError(format!("{i} and {n} must be set together"))),
                };
            };
            let parsed = iv.trim().parse::<u64>().ok().zip(nv.trim().parse::<u64>().ok());
            parsed
                .and_then(|(index, count)| Self::new(index, count))
                .map(Some)
                .ok_or_else(|| InputError(format!("{i}={iv}, {n}={nv}: need 0 <= index < count <= {SHARDS_MAX}")))
        };
        if let Some(s) = pair("SLURM_ARRAY_TASK_ID", "SLURM_ARRAY_TASK_COUNT")? {
            return Ok(Some(s));
        }
        pair("JOB_COMPLETION_INDEX", "MILL_SHARD_COUNT")
    }

    /// Whether the case with this id is this shard's.
    pub fn owns(&self, id: &str) -> bool {
        Self::of(id, self.count) == self.index
    }

    /// The index of the shard of `count` that owns the case with this id.
    pub fn of(id: &str, count: u64) -> u64 {
        u64::from_str_radix(id.get(..16).unwrap_or(id), 16).unwrap_or(0) % count
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_id_has_exactly_one_shard() {
        for n in [1, 2, 3, 8, 17] {
            for k in 0..200u64 {
                let id = format!("{:016x}", k.wrapping_mul(0x9e37_79b9_7f4a_7c15));
                let owners = (0..n).filter(|&i| Shard { index: i, count: n }.owns(&id)).count();
                assert_eq!(owners, 1, "{id} of {n}");
            }
        }
    }

    #[test]
    fn shards_come_from_the_command_line_or_the_scheduler() {
        assert_eq!(Shard::parse("3/8").unwrap(), Shard { index: 3, count: 8 });
        for bad in ["8/8", "1/0", "-1/2", "a/b", "3", "1/200000"] {
            assert!(Shard::parse(bad).is_err(), "{bad}");
        }
        let env = |pairs: &'static [(&'static str, &'static str)]| {
            move |k: &str| pairs.iter().find(|(n, _)| *n == k).map(|(_, v)| v.to_string())
        };
        let slurm = env(&[("SLURM_ARRAY_TASK_ID", "2"), ("SLURM_ARRAY_TASK_COUNT", "8")]);
        assert_eq!(Shard::from_env(slurm).unwrap(), Some(Shard { index: 2, count: 8 }));
        let k8s = env(&[("JOB_COMPLETION_INDEX", "5"), ("MILL_SHARD_COUNT", "6")]);
        assert_eq!(Shard::from_env(k8s).unwrap(), Some(Shard { index: 5, count: 6 }));
        assert_eq!(Shard::from_env(env(&[])).unwrap(), None);
        assert!(Shard::from_env(env(&[("JOB_COMPLETION_INDEX", "5")])).is_err());
        assert!(Shard::from_env(env(&[("SLURM_ARRAY_TASK_ID", "9"), ("SLURM_ARRAY_TASK_COUNT", "8")])).is_err());
    }
}
