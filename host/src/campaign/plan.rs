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
/// Cases a campaign may have at all (planning resolves and hashes each
/// case: about 15 µs here, and 8 bytes of memory).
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

/// A campaign: its cases enumerated by index from their blocks, never
/// held all at once (a grid of a million cases costs its columns).
#[derive(Clone, Debug)]
pub struct Campaign {
    /// Its name.
    pub name: String,
    /// Stable id of the whole campaign: a hash of its cases' ids and fields
    /// (empty until [`Campaign::check`] or a stored plan gives it).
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
    /// Cases in all.
    pub count: usize,
    /// A hash of what the cases are made of (the project version, the
    /// campaign file, its base scenario), `None` for regress (its
    /// scenario and golden files are read case by case): a folder planned
    /// from the same inputs is trusted for its case ids.
    pub inputs: Option<String>,
    /// The blocks with the index of their first case.
    blocks: Vec<(usize, Source)>,
    /// The base scenario with `[set]` applied.
    base_scenario: Scenario,
    /// The campaign file as its errors name it.
    origin: String,
    /// Each override value's text parsed as a `--set` parses it, once: a
    /// case applies the parsed values (parsing one costs more than the
    /// rest of making the case).
    parsed: std::collections::HashMap<String, toml::Value>,
}

/// The cases of one block, by index.
#[derive(Clone, Debug)]
enum Source {
    /// The cartesian product of the columns, the last fastest.
    Grid(Vec<(String, Vec<String>)>),
    /// The columns element by element.
    Zip(Vec<(String, Vec<String>)>),
    /// Explicit override sets.
    List(Vec<Vec<(String, String)>>),
    /// Scenario files (regress): name and path.
    Scenarios(Vec<(String, PathBuf)>),
}

impl Source {
    fn len(&self) -> usize {
        match self {
            Self::Grid(cols) => cols.iter().map(|c| c.1.len()).product(),
            Self::Zip(cols) => cols.first().map_or(0, |c| c.1.len()),
            Self::List(sets) => sets.len(),
            Self::Scenarios(files) => files.len(),
        }
    }

    /// The overrides of case `i` of the block.
    fn overrides(&self, i: usize) -> Vec<(String, String)> {
        match self {
            Self::Grid(cols) => {
                let mut rest = i;
                let mut case = vec![(String::new(), String::new()); cols.len()];
                for (c, (k, v)) in cols.iter().enumerate().rev() {
                    case[c] = (k.clone(), v[rest % v.len()].clone());
                    rest /= v.len();
                }
                case
            }
            Self::Zip(cols) => cols.iter().map(|(k, v)| (k.clone(), v[i].clone())).collect(),
            Self::List(sets) => sets[i].clone(),
            Self::Scenarios(files) => vec![("scenario".into(), files[i].0.clone())],
        }
    }

    /// The keys its cases set, in order.
    fn keys(&self) -> Vec<String> {
        match self {
            Self::Grid(cols) | Self::Zip(cols) => cols.iter().map(|c| c.0.clone()).collect(),
            Self::List(sets) => sets.iter().flatten().map(|(k, _)| k.clone()).collect(),
            Self::Scenarios(_) => vec!["scenario".into()],
        }
    }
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

/// The cases of one block (not a scenarios block), checked for shape.
fn expand(origin: &str, b: usize, block: &Block, limit: usize) -> Result<Source, InputError> {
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
        return Ok(Source::Grid(cols));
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
        return Ok(Source::Zip(cols));
    }
    let list = block.list.as_deref().unwrap_or_default();
    if list.is_empty() {
        return Err(what("an empty list"));
    }
    Ok(Source::List(
        list.iter()
            .map(|t| {
                let mut flat = Vec::new();
                flatten("", &toml::Value::Table(t.clone()), &mut flat);
                flat.iter().map(|(k, v)| (k.clone(), text(v))).collect()
            })
            .collect(),
    ))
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
fn case_id(kind: &RunKind, sc: &Scenario, golden: Option<&[u8]>, plant: Option<&mut u64>) -> String {
    use std::fmt::Write;
    let mut h = Sha256::new();
    h.update(env!("CARGO_PKG_VERSION").as_bytes());
    h.update(kind.word().as_bytes());
    if let RunKind::Afc { axis, sigma } | RunKind::Sweep { axis, sigma } = kind {
        h.update(format!(" {axis:?} {sigma}").as_bytes());
    }
    if let Some(g) = golden {
        h.update(g);
    }
    // The Debug text written into one buffer kept by the thread (no
    // allocation a case) and hashed in one update: fed to the hash piece
    // by piece as it is written, its many small writes cost more.
    thread_local! {
        static TEXT: std::cell::RefCell<String> = const { std::cell::RefCell::new(String::new()) };
    }
    TEXT.with_borrow_mut(|text| {
        text.clear();
        let _ = write!(text, "{sc:?}");
        h.update(text.as_bytes());
        if let Some(key) = plant {
            *key = plant_key(text, sc);
        }
    });
    hex16(&h.finalize())
}

/// A hash of a scenario's plant (the key of [`preflight`]'s builds), from
/// the plant's part of the scenario's Debug text (`Scenario { plant:
/// PlantSpec { … }, …`: the first field, its braces matched), not
/// formatted a second time.
fn plant_key(text: &str, sc: &Scenario) -> u64 {
    use std::hash::{Hash, Hasher};
    let mut h = std::collections::hash_map::DefaultHasher::new();
    match plant_part(text) {
        Some(part) => part.hash(&mut h),
        None => format!("{:?}", sc.plant).hash(&mut h),
    }
    h.finish()
}

/// The plant's Debug text within a scenario's, when it has the shape the
/// derived Debug gives it.
fn plant_part(text: &str) -> Option<&str> {
    let rest = text.strip_prefix("Scenario { plant: ")?;
    let (mut depth, mut quoted, mut escaped) = (0usize, false, false);
    // Bytes, not chars: the marks are ASCII, so where one is, a char ends.
    for (i, b) in rest.bytes().enumerate() {
        match b {
            _ if escaped => escaped = false,
            b'\\' if quoted => escaped = true,
            b'"' => quoted = !quoted,
            b'{' if !quoted => depth += 1,
            b'}' if !quoted => {
                depth = depth.checked_sub(1)?;
                if depth == 0 {
                    return Some(&rest[..=i]);
                }
            }
            _ => {}
        }
    }
    None
}

/// The first 8 bytes of a digest as 16 hex digits.
fn hex16(digest: &[u8]) -> String {
    const HEX: &[u8; 16] = b"0123456789abcdef";
    digest.iter().take(8).flat_map(|b| [HEX[(b >> 4) as usize] as char, HEX[(b & 15) as usize] as char]).collect()
}

/// The checks a run makes before it starts, so that `plan` refuses what
/// `simulate` would (the fields against each other, the integrator's
/// limit, the controller's timing). Building the plant is the costly part:
/// it is done once per distinct plant (`built`, by a hash of the plant's
/// fields), as a grid over controller keys shares one.
fn preflight(
    sc: &Scenario,
    plant: u64,
    built: &mut std::collections::HashMap<u64, Result<(), InputError>>,
) -> Result<(), InputError> {
    // Bounded (a grid over plant keys has as many plants as cases): 2^16
    // plants cost 2 MB, and a grid's cycle of plants up to that is built once.
    if built.len() >= 1 << 16 && !built.contains_key(&plant) {
        built.clear();
    }
    built.entry(plant).or_insert_with(|| crate::sim::build_plant(&sc.plant).map(|_| ())).clone()?;
    crate::sim::check_controller_timing(sc)
}

impl Campaign {
    /// Reads and plans a campaign file: every case resolved and checked
    /// (exit 2 naming the case and the key when one is bad).
    pub fn load(path: &Path, force: bool) -> Result<Self, InputError> {
        let mut c = Self::open(path, force)?;
        c.check(&mut |_| Ok(()))?;
        Ok(c)
    }

    /// Reads a campaign file and its blocks, without resolving its cases
    /// ([`Campaign::check`] does; its `id` is empty until then).
    pub fn open(path: &Path, force: bool) -> Result<Self, InputError> {
        let origin = path.display().to_string();
        let text = crate::text::read_bounded(path)?;
        let file: File = toml::from_str(&text).map_err(|e| {
            let line = e.span().map_or(1, |r| text[..r.start.min(text.len())].matches('\n').count() + 1);
            bad(&origin, format!("line {line}: {}", e.message().replace('\n', " ")))
        })?;
        let limit = if force { CASES_FORCED_MAX } else { CASES_MAX };
        let mut c = Self::blocks(&origin, path.parent().unwrap_or(Path::new(".")), file, limit)?;
        if !matches!(c.kind, RunKind::Regress { .. }) {
            let mut h = Sha256::new();
            h.update(env!("CARGO_PKG_VERSION").as_bytes());
            h.update(text.as_bytes());
            if let Some(b) = &c.base {
                h.update(std::fs::read(b).unwrap_or_default());
            }
            c.inputs = Some(h.finalize().iter().take(16).map(|b| format!("{b:02x}")).collect());
        }
        Ok(c)
    }

    /// Plans a campaign given as text of at most `limit` cases (tests,
    /// fuzzing); paths are relative to `dir`.
    pub fn parse(text: &str, origin: &str, dir: &Path, limit: usize) -> Result<Self, InputError> {
        let file: File = toml::from_str(text).map_err(|e| bad(origin, e.message().replace('\n', " ")))?;
        let mut c = Self::blocks(origin, dir, file, limit)?;
        c.check(&mut |_| Ok(()))?;
        Ok(c)
    }

    fn blocks(origin: &str, dir: &Path, file: File, limit: usize) -> Result<Self, InputError> {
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
        let mut blocks = Vec::new();
        let mut keys: Vec<String> = Vec::new();
        let mut count = 0usize;
        for (b, block) in file.cases.iter().enumerate() {
            let source = if let Some(folder) = &block.scenarios {
                if !matches!(kind, RunKind::Regress { .. }) {
                    return Err(bad(origin, format!("cases block {}: scenarios = … is for run = \"regress\"", b + 1)));
                }
                let files = scenario_files(origin, &relative(folder))?;
                Source::Scenarios(
                    files
                        .into_iter()
                        .map(|p| (p.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default(), p))
                        .collect(),
                )
            } else if matches!(kind, RunKind::Regress { .. }) {
                return Err(bad(origin, format!("cases block {}: run = \"regress\" takes scenarios = FOLDER", b + 1)));
            } else {
                expand(origin, b, block, limit)?
            };
            if count + source.len() > limit {
                return Err(bad(origin, format!("more than {limit} cases{hint}")));
            }
            for k in source.keys() {
                if !keys.contains(&k) {
                    keys.push(k);
                }
            }
            let n = source.len();
            blocks.push((count, source));
            count += n;
        }
        let mut parsed = std::collections::HashMap::new();
        for (_, source) in &blocks {
            let texts: Vec<&String> = match source {
                Source::Grid(cols) | Source::Zip(cols) => cols.iter().flat_map(|(_, v)| v).collect(),
                Source::List(sets) => sets.iter().flatten().map(|(_, v)| v).collect(),
                Source::Scenarios(_) => Vec::new(),
            };
            for t in texts {
                parsed.entry(t.clone()).or_insert_with(|| Scenario::set_value(t));
            }
        }
        Ok(Self {
            name: h.name,
            id: String::new(),
            kind,
            fields: h.fields,
            base,
            sets,
            keys,
            count,
            inputs: None,
            blocks,
            base_scenario,
            origin: origin.to_string(),
            parsed,
        })
    }

    /// Case `index` resolved: the case (with its id) and its scenario. The
    /// error names the case and its block.
    pub fn resolve(&self, index: usize) -> Result<(Case, Scenario), InputError> {
        self.resolve_as(index, None)
    }

    /// [`Campaign::resolve`], with the case's `id` when this process has
    /// computed it already (planning the folder): not hashed again.
    pub fn resolve_as(&self, index: usize, id: Option<String>) -> Result<(Case, Scenario), InputError> {
        self.resolve_keyed(index, id, None)
    }

    /// [`Campaign::resolve_as`], giving `plant` the key of the case's
    /// plant when asked (planning: [`preflight`]; only with the id hashed).
    fn resolve_keyed(
        &self,
        index: usize,
        id: Option<String>,
        plant: Option<&mut u64>,
    ) -> Result<(Case, Scenario), InputError> {
        let b = self.blocks.partition_point(|(start, _)| *start <= index).saturating_sub(1);
        let (start, source) = self
            .blocks
            .get(b)
            .filter(|(start, s)| index - start < s.len())
            .ok_or_else(|| InputError(format!("case {}: the campaign has {} cases", index + 1, self.count)))?;
        let overrides = source.overrides(index - start);
        if let Source::Scenarios(files) = source {
            let (name, path) = &files[index - start];
            let sc =
                Scenario::load(Some(path), &[]).map_err(|e| InputError(format!("case {} ({name}): {e}", index + 1)))?;
            let id = id.unwrap_or_else(|| {
                let golden = match &self.kind {
                    RunKind::Regress { golden } => std::fs::read(golden.join(format!("{name}.json"))).ok(),
                    _ => None,
                };
                case_id(&self.kind, &sc, golden.as_deref(), plant)
            });
            return Ok((Case { index, id, overrides, scenario_file: Some(path.clone()) }, sc));
        }
        let mut sc = self.base_scenario.clone();
        for (k, v) in &overrides {
            // As `apply_set("K=V")` would, which splits at the first `=`.
            let applied = match self.parsed.get(v) {
                Some(value) if !k.contains('=') => sc.apply_set_value(k.trim(), value),
                _ => sc.apply_set(&format!("{k}={v}")),
            };
            applied.map_err(|e| InputError(format!("case {} (cases block {}): {e}", index + 1, b + 1)))?;
        }
        let id = id.unwrap_or_else(|| case_id(&self.kind, &sc, None, plant));
        Ok((Case { index, id, overrides, scenario_file: None }, sc))
    }

    /// Case `index` with its id.
    pub fn case(&self, index: usize) -> Result<Case, InputError> {
        self.resolve(index).map(|(case, _)| case)
    }

    /// Resolves and checks every case in plan order, calling `visit` with
    /// each, and gives the campaign its id. Memory: 8 bytes a case (the ids,
    /// to find two cases that are the same).
    pub fn check(&mut self, visit: &mut dyn FnMut(&Case) -> Result<(), InputError>) -> Result<(), InputError> {
        let origin = |e: InputError| bad(&self.origin, e.0);
        let mut built = std::collections::HashMap::new();
        let mut ids = Vec::with_capacity(self.count);
        let mut h = Sha256::new();
        h.update(self.name.as_bytes());
        for f in &self.fields {
            h.update(f.as_bytes());
            h.update([0]);
        }
        for index in 0..self.count {
            let mut plant = 0;
            let (case, sc) = self.resolve_keyed(index, None, Some(&mut plant)).map_err(origin)?;
            preflight(&sc, plant, &mut built).map_err(|e| {
                let b = self.blocks.partition_point(|(start, _)| *start <= index);
                match &case.scenario_file {
                    Some(_) => origin(InputError(format!("case {} ({}): {e}", index + 1, case.overrides[0].1))),
                    None => origin(InputError(format!("case {} (cases block {b}): {e}", index + 1))),
                }
            })?;
            h.update(case.id.as_bytes());
            ids.push(u64::from_str_radix(&case.id, 16).unwrap_or(0));
            visit(&case)?;
        }
        ids.sort_unstable();
        if let Some(w) = ids.windows(2).find(|w| w[0] == w[1]) {
            let id = format!("{:016x}", w[0]);
            let same: Vec<usize> =
                (0..self.count).filter(|&i| self.case(i).is_ok_and(|c| c.id == id)).take(2).collect();
            return Err(bad(
                &self.origin,
                format!("cases {} and {} are the same case (id {id})", same[0] + 1, same.get(1).map_or(0, |b| b + 1)),
            ));
        }
        self.id = hex16(&h.finalize());
        Ok(())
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_id_and_the_plant_key_hash_the_debug_text_as_it_was() {
        let mut sc = Scenario::default();
        for set in ["", "disturbance.sigma2_rad_s=-0.0", "controller.velocity_gain_n_s_m=1e7", "mill.mass_kg=1e5"] {
            if !set.is_empty() {
                sc.apply_set(set).unwrap();
            }
            let text = format!("{sc:?}");
            assert_eq!(plant_part(&text), Some(format!("{:?}", sc.plant).as_str()), "{set}");
            // The id as it was computed before: the whole text at once.
            let mut h = Sha256::new();
            h.update(env!("CARGO_PKG_VERSION").as_bytes());
            h.update(b"simulate");
            h.update(text.as_bytes());
            let before: String = h.finalize().iter().take(8).map(|b| format!("{b:02x}")).collect();
            let mut key = 0;
            assert_eq!(case_id(&RunKind::Simulate, &sc, None, Some(&mut key)), before, "{set}");
            assert_eq!(key, plant_key(&text, &sc));
        }
    }
}
