//! The campaign file and its plan: every case resolved, validated and given
//! its stable id before anything runs.
//!
//! ```toml
//! [campaign]
//! name = "gain-delay"
//! run = "simulate"                 # simulate | afc | sweep | regress
//! fields = ["y_amplitude_m", "peak_force_n", "controller.margins.gain_margin_db"]
//! base = "scenarios/resonance-jump.toml"   # optional: the built-in scenario
//! # axis = "vertical", sigma = "-10:40:51"  (afc, sweep)   golden = "golden" (regress)
//!
//! [set]                            # applied to every case
//! "sim.duration_s" = 0.5
//!
//! [[cases]]                        # a grid: the cartesian product
//! grid = { "controller.velocity_gain_n_s_m" = [1e7, 2e7, 4e7], "actuator.delay_samples" = [1, 2] }
//! [[cases]]                        # a zip: element by element
//! zip = { "disturbance.sigma2_rad_s" = [0.0, 5.0], "disturbance.p2_n" = [7.7e5, 5e5] }
//! [[cases]]                        # a list of override sets
//! list = [{ "controller.law" = "off" }]
//! [[cases]]                        # regress: every scenario file of a folder
//! scenarios = "scenarios"
//! ```
//!
//! The blocks' cases follow each other in the file's order; inside a grid
//! the keys vary in their sorted order, the last fastest.

use std::path::{Path, PathBuf};

use serde::Deserialize;
use sha2::{Digest, Sha256};

use crate::scenario::{flatten, InputError, Scenario};
use shared::Axis;

/// Cases a campaign may have without `--force`.
pub const CASES_MAX: usize = 1_000_000;
/// Cases a campaign may have at all (each case's plan costs memory).
pub const CASES_FORCED_MAX: usize = 10_000_000;

/// What every case of a campaign runs.
#[derive(Clone, Debug, PartialEq)]
pub enum RunKind {
    /// One closed-loop run in-process; the fields come from its summary.
    Simulate,
    /// Eq. 43 over a detuning range.
    Afc {
        /// The axis.
        axis: Axis,
        /// `MIN:MAX:N`.
        sigma: String,
    },
    /// The time-domain sweep up and down.
    Sweep {
        /// The axis.
        axis: Axis,
        /// `MIN:MAX:N`.
        sigma: String,
    },
    /// The case's scenario against its golden file (`GOLDEN/NAME.json`).
    Regress {
        /// The golden folder.
        golden: PathBuf,
    },
}

impl RunKind {
    /// Its word in the campaign file.
    pub fn word(&self) -> &'static str {
        match self {
            Self::Simulate => "simulate",
            Self::Afc { .. } => "afc",
            Self::Sweep { .. } => "sweep",
            Self::Regress { .. } => "regress",
        }
    }
}

/// One case: where it sits in the plan, its id, what it overrides.
#[derive(Clone, Debug, PartialEq)]
pub struct Case {
    /// Position in the plan (the table's row order).
    pub index: usize,
    /// Stable id: 16 hex digits of a SHA-256.
    pub id: String,
    /// `KEY=VALUE` overrides of this case (after the campaign's `[set]`),
    /// or `scenario=NAME` for a regress case.
    pub overrides: Vec<(String, String)>,
    /// The scenario file a regress case runs (else the campaign's base).
    pub scenario_file: Option<PathBuf>,
}

/// A planned campaign.
#[derive(Clone, Debug)]
pub struct Campaign {
    /// Its name.
    pub name: String,
    /// Stable id of the whole campaign: a hash of its cases' ids and fields.
    pub id: String,
    /// What each case runs.
    pub kind: RunKind,
    /// Summary fields collected into the table (dotted JSON paths).
    pub fields: Vec<String>,
    /// The base scenario file (`None`: the built-in one).
    pub base: Option<PathBuf>,
    /// `KEY=VALUE` of the campaign's `[set]`.
    pub sets: Vec<String>,
    /// The override keys of all cases, in order of first appearance (the
    /// table's columns).
    pub keys: Vec<String>,
    /// Every case.
    pub cases: Vec<Case>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    campaign: Header,
    #[serde(default)]
    set: toml::Table,
    #[serde(default)]
    cases: Vec<Block>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Header {
    name: String,
    run: String,
    fields: Vec<String>,
    base: Option<PathBuf>,
    axis: Option<String>,
    sigma: Option<String>,
    golden: Option<PathBuf>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Block {
    grid: Option<toml::Table>,
    zip: Option<toml::Table>,
    list: Option<Vec<toml::Table>>,
    scenarios: Option<PathBuf>,
}

fn bad(origin: &str, what: String) -> InputError {
    // The keys and paths in it are the user's: one line whatever they hold.
    InputError(crate::text::one_line(&format!("{origin}: {what}")))
}

/// A value as `--set` takes it.
fn text(v: &toml::Value) -> String {
    v.to_string()
}

/// The override sets of one block.
fn expand(origin: &str, b: usize, block: &Block, limit: usize) -> Result<Vec<Vec<(String, String)>>, InputError> {
    let what = |s: &str| bad(origin, format!("cases block {}: {s}", b + 1));
    let given = [block.grid.is_some(), block.zip.is_some(), block.list.is_some(), block.scenarios.is_some()];
    if given.iter().filter(|g| **g).count() != 1 {
        return Err(what("give exactly one of grid, zip, list, scenarios"));
    }
    let columns = |t: &toml::Table| -> Result<Vec<(String, Vec<String>)>, InputError> {
        let mut flat = Vec::new();
        flatten("", &toml::Value::Table(t.clone()), &mut flat);
        flat.into_iter()
            .map(|(k, v)| match v {
                toml::Value::Array(a) if a.is_empty() => Err(what(&format!("{k} has no values (an empty list)"))),
                toml::Value::Array(a) => Ok((k, a.iter().map(text).collect())),
                _ => Err(what(&format!("{k} must be a list of values"))),
            })
            .collect()
    };
    let hint = if limit < CASES_FORCED_MAX { " (--force allows up to 10000000)" } else { "" };
    if let Some(grid) = &block.grid {
        let cols = columns(grid)?;
        if cols.is_empty() {
            return Err(what("an empty grid"));
        }
        let n = cols.iter().try_fold(1usize, |n, (_, v)| n.checked_mul(v.len())).unwrap_or(usize::MAX);
        if n > limit {
            return Err(what(&format!("a grid of {n} cases is more than {limit}{hint}")));
        }
        let mut out = Vec::with_capacity(n);
        for i in 0..n {
            let mut rest = i;
            let mut case = vec![(String::new(), String::new()); cols.len()];
            for (c, (k, v)) in cols.iter().enumerate().rev() {
                case[c] = (k.clone(), v[rest % v.len()].clone());
                rest /= v.len();
            }
            out.push(case);
        }
        return Ok(out);
    }
    if let Some(zip) = &block.zip {
        let cols = columns(zip)?;
        let n = cols.first().map_or(0, |c| c.1.len());
        if cols.is_empty() {
            return Err(what("an empty zip"));
        }
        if let Some((k, v)) = cols.iter().find(|c| c.1.len() != n) {
            return Err(what(&format!(
                "zip lists differ in length: {} has {n} values, {k} has {}",
                cols[0].0,
                v.len()
            )));
        }
        return Ok((0..n).map(|i| cols.iter().map(|(k, v)| (k.clone(), v[i].clone())).collect()).collect());
    }
    if let Some(list) = &block.list {
        if list.is_empty() {
            return Err(what("an empty list"));
        }
        return Ok(list
            .iter()
            .map(|t| {
                let mut flat = Vec::new();
                flatten("", &toml::Value::Table(t.clone()), &mut flat);
                flat.iter().map(|(k, v)| (k.clone(), text(v))).collect()
            })
            .collect());
    }
    Ok(Vec::new())
}

/// The scenario files of a folder, sorted by name.
fn scenario_files(origin: &str, dir: &Path) -> Result<Vec<PathBuf>, InputError> {
    let entries = std::fs::read_dir(dir)
        .map_err(|e| bad(origin, format!("scenarios = {}: {}", dir.display(), crate::text::io_reason(&e))))?;
    let mut files: Vec<PathBuf> =
        entries.flatten().map(|e| e.path()).filter(|p| p.extension().is_some_and(|x| x == "toml")).collect();
    files.sort();
    if files.is_empty() {
        return Err(bad(origin, format!("scenarios = {}: no *.toml files", dir.display())));
    }
    Ok(files)
}

/// Stable id of a case: what it runs, its resolved scenario, the project
/// version. Nothing of where the files are: the same case has the same id
/// from any folder, by any path (a regress case hashes its golden file's
/// content, not its path).
fn case_id(kind: &RunKind, sc: &Scenario, golden: Option<&[u8]>) -> String {
    let mut h = Sha256::new();
    h.update(env!("CARGO_PKG_VERSION").as_bytes());
    h.update(kind.word().as_bytes());
    if let RunKind::Afc { axis, sigma } | RunKind::Sweep { axis, sigma } = kind {
        h.update(format!(" {axis:?} {sigma}").as_bytes());
    }
    if let Some(g) = golden {
        h.update(g);
    }
    h.update(format!("{sc:?}").as_bytes());
    h.finalize().iter().take(8).map(|b| format!("{b:02x}")).collect()
}

/// The checks a run makes before it starts, so that `plan` refuses what
/// `simulate` would (the fields against each other, the integrator's
/// limit, the controller's timing). Building the plant is the costly part:
/// it is done once per distinct plant (`built`), as a grid over controller
/// keys shares one.
fn preflight(
    sc: &Scenario,
    built: &mut std::collections::HashMap<String, Result<(), InputError>>,
) -> Result<(), InputError> {
    let plant = format!("{:?}", sc.plant);
    built.entry(plant).or_insert_with(|| crate::sim::build_plant(&sc.plant).map(|_| ())).clone()?;
    crate::sim::check_controller_timing(sc)
}

impl Campaign {
    /// Reads and plans a campaign file: every case resolved and checked
    /// (exit 2 naming the case and the key when one is bad).
    pub fn load(path: &Path, force: bool) -> Result<Self, InputError> {
        let origin = path.display().to_string();
        let text = crate::text::read_bounded(path)?;
        let file: File = toml::from_str(&text).map_err(|e| {
            let line = e.span().map_or(1, |r| text[..r.start.min(text.len())].matches('\n').count() + 1);
            bad(&origin, format!("line {line}: {}", e.message().replace('\n', " ")))
        })?;
        let limit = if force { CASES_FORCED_MAX } else { CASES_MAX };
        Self::plan(&origin, path.parent().unwrap_or(Path::new(".")), file, limit)
    }

    /// Plans a campaign given as text of at most `limit` cases (tests,
    /// fuzzing); paths are relative to `dir`.
    pub fn parse(text: &str, origin: &str, dir: &Path, limit: usize) -> Result<Self, InputError> {
        let file: File = toml::from_str(text).map_err(|e| bad(origin, e.message().replace('\n', " ")))?;
        Self::plan(origin, dir, file, limit)
    }

    fn plan(origin: &str, dir: &Path, file: File, limit: usize) -> Result<Self, InputError> {
        let h = file.campaign;
        let relative = |p: &Path| if p.is_absolute() { p.to_path_buf() } else { dir.join(p) };
        let axis_sigma = || -> Result<(Axis, String), InputError> {
            let axis = h.axis.as_deref().ok_or_else(|| bad(origin, format!("run = {:?} needs axis", h.run)))?;
            let axis = axis.parse::<Axis>().map_err(|e| bad(origin, format!("axis: {e}")))?;
            let sigma = h.sigma.clone().ok_or_else(|| bad(origin, format!("run = {:?} needs sigma", h.run)))?;
            crate::text::parse_range(&sigma).map_err(|e| bad(origin, format!("sigma {}", e.0)))?;
            Ok((axis, sigma))
        };
        let kind = match h.run.as_str() {
            "simulate" => RunKind::Simulate,
            "afc" => {
                let (axis, sigma) = axis_sigma()?;
                RunKind::Afc { axis, sigma }
            }
            "sweep" => {
                let (axis, sigma) = axis_sigma()?;
                RunKind::Sweep { axis, sigma }
            }
            "regress" => RunKind::Regress {
                golden: relative(
                    &h.golden.clone().ok_or_else(|| bad(origin, "run = \"regress\" needs golden".into()))?,
                ),
            },
            other => return Err(bad(origin, format!("run = {other:?}: must be simulate, afc, sweep or regress"))),
        };
        if h.fields.is_empty() {
            return Err(bad(origin, "fields: name at least one summary field".into()));
        }
        // A field twice would be two identical columns of the table.
        if let Some((i, f)) = h.fields.iter().enumerate().find(|(i, f)| h.fields[..*i].contains(f)) {
            return Err(bad(origin, format!("fields: {f:?} is named twice (entry {}); name each field once", i + 1)));
        }
        if h.name.is_empty() || h.name.len() > 64 {
            return Err(bad(origin, "name: 1 to 64 characters".into()));
        }
        let base = h.base.as_deref().map(relative);
        let mut flat = Vec::new();
        flatten("", &toml::Value::Table(file.set), &mut flat);
        let sets: Vec<String> = flat.iter().map(|(k, v)| format!("{k}={}", text(v))).collect();
        // A base that cannot be read is the base's fault, not [set]'s.
        if let Some(b) = &base {
            Scenario::load(Some(b), &[]).map_err(|e| bad(origin, format!("base: {e}")))?;
        }
        let base_scenario = Scenario::load(base.as_deref(), &sets).map_err(|e| bad(origin, format!("[set]: {e}")))?;
        if file.cases.is_empty() {
            return Err(bad(origin, "no [[cases]]: give a grid, a zip, a list or scenarios".into()));
        }
        // The count first, from the blocks' sizes: a campaign over the limit
        // is refused before any case is resolved.
        let hint = if limit < CASES_FORCED_MAX { " (--force allows up to 10000000)" } else { "" };
        let count = file.cases.iter().map(block_size).try_fold(0usize, |n, k| n.checked_add(k)).unwrap_or(usize::MAX);
        if count > limit {
            return Err(bad(origin, format!("{count} cases is more than {limit}{hint}")));
        }
        let mut cases = Vec::new();
        let mut keys: Vec<String> = Vec::new();
        let mut built = std::collections::HashMap::new();
        for (b, block) in file.cases.iter().enumerate() {
            if let Some(folder) = &block.scenarios {
                if !matches!(kind, RunKind::Regress { .. }) {
                    return Err(bad(origin, format!("cases block {}: scenarios = … is for run = \"regress\"", b + 1)));
                }
                for path in scenario_files(origin, &relative(folder))? {
                    let name = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
                    let sc = Scenario::load(Some(&path), &[])
                        .map_err(|e| bad(origin, format!("case {} ({name}): {e}", cases.len() + 1)))?;
                    if !keys.iter().any(|k| k == "scenario") {
                        keys.push("scenario".into());
                    }
                    preflight(&sc, &mut built)
                        .map_err(|e| bad(origin, format!("case {} ({name}): {e}", cases.len() + 1)))?;
                    let golden = match &kind {
                        RunKind::Regress { golden } => std::fs::read(golden.join(format!("{name}.json"))).ok(),
                        _ => None,
                    };
                    let id = case_id(&kind, &sc, golden.as_deref());
                    cases.push(Case {
                        index: cases.len(),
                        id,
                        overrides: vec![("scenario".into(), name)],
                        scenario_file: Some(path),
                    });
                }
                continue;
            }
            if matches!(kind, RunKind::Regress { .. }) {
                return Err(bad(origin, format!("cases block {}: run = \"regress\" takes scenarios = FOLDER", b + 1)));
            }
            for overrides in expand(origin, b, block, limit)? {
                if cases.len() >= limit {
                    let hint = if limit < CASES_FORCED_MAX { " (--force allows up to 10000000)" } else { "" };
                    return Err(bad(origin, format!("more than {limit} cases{hint}")));
                }
                let mut sc = base_scenario.clone();
                for (k, v) in &overrides {
                    sc.apply_set(&format!("{k}={v}"))
                        .map_err(|e| bad(origin, format!("case {} (cases block {}): {e}", cases.len() + 1, b + 1)))?;
                    if !keys.contains(k) {
                        keys.push(k.clone());
                    }
                }
                preflight(&sc, &mut built)
                    .map_err(|e| bad(origin, format!("case {} (cases block {}): {e}", cases.len() + 1, b + 1)))?;
                let id = case_id(&kind, &sc, None);
                cases.push(Case { index: cases.len(), id, overrides, scenario_file: None });
            }
        }
        if let Some((a, b)) = duplicate(&cases) {
            return Err(bad(origin, format!("cases {} and {} are the same case (id {})", a + 1, b + 1, cases[a].id)));
        }
        let mut h2 = Sha256::new();
        h2.update(h.name.as_bytes());
        for f in &h.fields {
            h2.update(f.as_bytes());
            h2.update([0]);
        }
        for c in &cases {
            h2.update(c.id.as_bytes());
        }
        let id = h2.finalize().iter().take(8).map(|b| format!("{b:02x}")).collect();
        Ok(Self { name: h.name, id, kind, fields: h.fields, base, sets, keys, cases })
    }

    /// The resolved scenario of a case.
    pub fn scenario(&self, case: &Case) -> Result<Scenario, InputError> {
        if let Some(file) = &case.scenario_file {
            return Scenario::load(Some(file), &[]);
        }
        let mut sets = self.sets.clone();
        sets.extend(case.overrides.iter().map(|(k, v)| format!("{k}={v}")));
        Scenario::load(self.base.as_deref(), &sets)
    }

    /// The value of a case's override `key` in the table ("" when it has none).
    pub fn override_of<'a>(&self, case: &'a Case, key: &str) -> &'a str {
        case.overrides.iter().find(|(k, _)| k == key).map_or("", |(_, v)| v.as_str())
    }
}

/// The cases of a block as far as its size can be told without resolving
/// them (a folder of scenarios counts 0: it is small).
fn block_size(block: &Block) -> usize {
    let lengths = |t: &toml::Table| {
        let mut flat = Vec::new();
        flatten("", &toml::Value::Table(t.clone()), &mut flat);
        flat.into_iter().map(|(_, v)| v.as_array().map_or(1, Vec::len)).collect::<Vec<_>>()
    };
    if let Some(grid) = &block.grid {
        return lengths(grid).into_iter().try_fold(1usize, |n, k| n.checked_mul(k)).unwrap_or(usize::MAX);
    }
    if let Some(zip) = &block.zip {
        return lengths(zip).first().copied().unwrap_or(0);
    }
    block.list.as_ref().map_or(0, Vec::len)
}

/// Two cases with the same id (the same scenario twice).
fn duplicate(cases: &[Case]) -> Option<(usize, usize)> {
    let mut ids: Vec<(&str, usize)> = cases.iter().map(|c| (c.id.as_str(), c.index)).collect();
    ids.sort_unstable();
    ids.windows(2).find(|w| w[0].0 == w[1].0).map(|w| (w[0].1.min(w[1].1), w[0].1.max(w[1].1)))
}
