//! Scenarios: TOML files and `--set KEY=VALUE` overrides, checked against one
//! table of keys ([`KEYS`]) for name, type and range. Physical consistency
//! (y_d < y_e, a neutral point, a positive stiffness) is checked where the
//! model is built, in `shared`, and reported with the key it concerns.

use std::path::Path;

use crate::text::{clip, read_bounded, short_number};

mod keys;
mod spec;

pub use crate::text::InputError;
use keys::check_and_set;
pub use keys::{Key, Kind, KEYS};
pub use spec::{
    default_sensor, ActuatorSpec, ControllerSpec, FaultSpec, FaultWindow, LinkTiming, LtiSpec, Retune, Scenario,
    ScheduleEntry,
};

impl Scenario {
    /// The default scenario, then the file (if any), then each `--set` in order.
    pub fn load(file: Option<&Path>, sets: &[String]) -> Result<Self, InputError> {
        Self::load_on(Self::default(), file, sets)
    }

    /// [`Scenario::load`] on top of `base` instead of the default: a command
    /// whose own defaults sit under the user's file and `--set`s
    /// (`study hopf`).
    pub fn load_on(base: Self, file: Option<&Path>, sets: &[String]) -> Result<Self, InputError> {
        let mut s = base;
        if let Some(path) = file {
            let text = read_bounded(path)?;
            s.apply_toml_in(&text, &path.display().to_string(), path.parent())?;
        }
        for set in sets {
            s.apply_set(set)?;
        }
        Ok(s)
    }

    /// Applies a whole TOML document; `origin` names it in errors.
    pub fn apply_toml(&mut self, text: &str, origin: &str) -> Result<(), InputError> {
        self.apply_toml_in(text, origin, None)
    }

    /// [`Scenario::apply_toml`] of a file in folder `dir`: a relative
    /// `controller.law_file` is relative to it (as a user who keeps a law
    /// beside the scenario expects), not to the current folder.
    fn apply_toml_in(&mut self, text: &str, origin: &str, dir: Option<&Path>) -> Result<(), InputError> {
        let table: toml::Table = text.parse().map_err(|e: toml::de::Error| {
            let (line, col) = e.span().map(|r| line_col(text, r.start)).unwrap_or((1, 1));
            InputError(format!("{origin}:{line}:{col}: invalid TOML: {}", e.message().replace('\n', " ")))
        })?;
        let mut flat = Vec::new();
        flatten("", &toml::Value::Table(table), &mut flat);
        for (key, mut value) in flat {
            let relative = |file: &str| {
                dir.filter(|d| Path::new(file).is_relative() && !d.as_os_str().is_empty())
                    .map(|d| toml::Value::String(d.join(file).display().to_string()))
            };
            match (key.as_str(), &mut value) {
                ("controller.law_file", toml::Value::String(file)) => {
                    if let Some(v) = relative(file) {
                        value = v;
                    }
                }
                // A schedule's law files too are relative to the scenario's folder.
                ("controller.schedule", toml::Value::Array(entries)) => {
                    for entry in entries.iter_mut().filter_map(toml::Value::as_table_mut) {
                        if let Some(v) = entry.get("law_file").and_then(toml::Value::as_str).and_then(relative) {
                            entry.insert("law_file".into(), v);
                        }
                    }
                }
                _ => {}
            }
            self.apply(&key, &value).map_err(|e| InputError(format!("{origin}: {}", e.0)))?;
        }
        Ok(())
    }

    /// Applies one `KEY=VALUE`; VALUE is a TOML value, or a bare word.
    pub fn apply_set(&mut self, set: &str) -> Result<(), InputError> {
        let Some((key, raw)) = set.split_once('=') else {
            return Err(InputError(format!(
                "--set {}: expected KEY=VALUE, e.g. --set force.b7=1.87e16",
                clip(&format!("{set:?}"))
            )));
        };
        self.apply_set_value(key.trim(), &Self::set_value(raw))
    }

    /// The value of a `--set KEY=VALUE`'s text: TOML, else the text as a
    /// string (`--set controller.law=velocity`).
    pub fn set_value(raw: &str) -> toml::Value {
        let raw = raw.trim();
        match format!("v = {raw}").parse::<toml::Table>() {
            Ok(mut t) => t.remove("v").unwrap_or(toml::Value::String(raw.to_owned())),
            Err(_) => toml::Value::String(raw.to_owned()),
        }
    }

    /// [`Scenario::apply_set`] of a value [`Scenario::set_value`] gave (a
    /// campaign parses each of its values once, not once a case).
    pub fn apply_set_value(&mut self, key: &str, value: &toml::Value) -> Result<(), InputError> {
        self.apply(key, value).map_err(|e| InputError(format!("--set {}", e.0)))
    }

    /// Applies one key's value through the key table (range and setter):
    /// what a file, a `--set` and an FMU's parameter all pass.
    pub fn apply(&mut self, key: &str, value: &toml::Value) -> Result<(), InputError> {
        let Some(spec) = KEYS.iter().find(|k| k.name == key) else {
            return Err(InputError(format!("unknown key `{}`{}", clip(key), suggestion(key))));
        };
        check_and_set(self, spec, value)
    }

    /// Control periods in a run of `duration_s`.
    pub fn periods(&self, duration_s: f64) -> u64 {
        (duration_s * self.plant.control_rate_hz).round().max(1.0) as u64
    }
}

/// Why the plant of a scenario cannot be built, naming the `--set` that
/// caused it when the message names another key (a sub-step count, a
/// roll radius, a derived coefficient): each `--set` is left out in turn,
/// and the ones without which the plant builds are the cause. `Ok` when
/// the plant builds.
pub fn explain_plant(sc: &Scenario, file: Option<&Path>, sets: &[String]) -> Result<(), InputError> {
    let Err(e) = shared::plant::Plant::new(&sc.plant) else { return Ok(()) };
    let builds =
        |rest: &[String]| Scenario::load(file, rest).is_ok_and(|s| shared::plant::Plant::new(&s.plant).is_ok());
    let causes: Vec<(String, String)> = (0..sets.len())
        .filter(|&i| {
            let rest: Vec<String> = sets.iter().enumerate().filter(|&(j, _)| j != i).map(|(_, s)| s.clone()).collect();
            builds(&rest)
        })
        .filter_map(|i| sets[i].split_once('=').map(|(k, v)| (k.trim().to_owned(), clip(v.trim()))))
        .collect();
    let named = causes.iter().map(|(k, v)| format!("{k} = {v}")).collect::<Vec<_>>().join(", ");
    if let shared::plant::SetupError::StepTooLong { substeps, omega_h, needed } = &e {
        let max = KEYS
            .iter()
            .find(|k| k.name == "sim.plant_substeps")
            .and_then(|k| match k.kind {
                Kind::Integer { max, .. } => u32::try_from(max).ok(),
                _ => None,
            })
            .unwrap_or(u32::MAX);
        if *needed > max {
            let cause = if named.is_empty() { "the scenario".to_owned() } else { named.clone() };
            let fix = if causes.is_empty() {
                "a less stiff plant".to_owned()
            } else {
                format!("another {}", causes.iter().map(|(k, _)| k.as_str()).collect::<Vec<_>>().join(" or "))
            };
            return Err(InputError(format!(
                "scenario: {cause}: makes the fastest mode too fast for the integrator (ω·h = {} at sim.plant_substeps = {substeps}, stable only up to {}); it would take {needed} sub-steps, past that key's maximum {max}: use {fix}",
                short_number(*omega_h),
                shared::plant::OMEGA_H_MAX
            )));
        }
    }
    let text = e.to_string();
    if causes.is_empty() || causes.iter().any(|(k, _)| text.starts_with(k.as_str())) {
        return Err(InputError(format!("scenario: {text}")));
    }
    Err(InputError(format!("scenario: {named}: with it, {text}")))
}

/// The dotted `KEY`, value pairs of a (possibly nested) TOML table.
pub fn flatten(prefix: &str, v: &toml::Value, out: &mut Vec<(String, toml::Value)>) {
    match v {
        toml::Value::Table(t) => {
            for (k, v) in t {
                let key = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
                flatten(&key, v, out);
            }
        }
        _ => out.push((prefix.to_owned(), v.clone())),
    }
}

/// ", did you mean `x`?" for the nearest known key, if it is close enough.
fn suggestion(key: &str) -> String {
    let best = KEYS.iter().map(|k| (strsim::jaro_winkler(key, k.name), k.name)).max_by(|a, b| a.0.total_cmp(&b.0));
    match best {
        Some((score, name)) if score > 0.7 => format!(", did you mean `{name}`?"),
        _ => String::from("; see `mill-host keys` for the list"),
    }
}

fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, col)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A law file of one state (in a folder of this test process's own).
    fn law_file() -> String {
        let dir = std::env::temp_dir().join(format!("mill-scenario-law-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("law.toml");
        std::fs::write(&path, "inputs = [\"y_m\"]\na = [[0.5]]\nb = [[1.0]]\nc = [[2.0]]\n").unwrap();
        path.display().to_string()
    }

    /// `[[controller.schedule]]` of one entry at `at_s` with `rest`.
    fn schedule(at_s: f64, rest: &str) -> toml::Value {
        let t: toml::Table = format!("[[s]]\nat_s = {at_s:?}\n{rest}\n").parse().unwrap();
        t["s"].clone()
    }

    #[test]
    fn a_bad_schedule_is_refused_naming_its_entry() {
        // Files of its own: the other tests rewrite law_file()'s as they run.
        let law = law_file().replace("law.toml", "schedule-law.toml");
        std::fs::write(&law, "inputs = [\"y_m\"]\na = [[0.5]]\nb = [[1.0]]\nc = [[2.0]]\n").unwrap();
        let bad_law = law.replace("schedule-law.toml", "schedule-bad-law.toml");
        std::fs::write(&bad_law, "inputs = [\"y_m\"]\na = [[0.5, 1.0]]\nb = [[1.0]]\nc = [[2.0]]\n").unwrap();
        let run = |toml: &str| {
            let mut sc = Scenario::default();
            sc.apply_toml(&format!("[controller]\nlaw = \"velocity\"\n{toml}"), "s.toml")?;
            let model = crate::sim::build_model(&sc.plant)?;
            crate::design::design(&sc, &model).map(|_| ())
        };
        let entry = |at: f64, rest: &str| format!("[[controller.schedule]]\nat_s = {at:?}\n{rest}\n");
        assert_eq!(run(&(entry(0.5, "gain = 1e7") + &entry(1.0, &format!("law_file = {law:?}")))), Ok(()));
        for (toml, want) in [
            (entry(0.5, "gain = 1e7") + &entry(0.5, "gain = 2e7"), "controller.schedule[1].at_s = 0.5: must be later"),
            (entry(0.5, &format!("gain = 1e7\nlaw_file = {law:?}")), "controller.schedule[0]: needs exactly one of"),
            (entry(0.5, ""), "controller.schedule[0]: needs exactly one of"),
            (entry(0.5, "gain = nan"), "controller.schedule[0].gain = NaN: must be finite"),
            (entry(-1.0, "gain = 1"), "controller.schedule[0].at_s = -1: must be a finite time >= 0"),
            (entry(0.5, "gain = 1\nwhen = 2"), "controller.schedule[0]: unknown key `when`"),
            (entry(2.0, "gain = 1"), "controller.schedule[0].at_s = 2: must be inside the run"),
            (entry(0.5, &format!("law_file = {bad_law:?}")), "controller.schedule[0]: "),
            ("[controller.schedule]\nat_s = 1\n".to_owned(), "did you mean `controller.schedule`"),
            ("schedule = 1\n".to_owned(), "controller.schedule = 1: must be an array of tables"),
        ] {
            let e = run(&toml).unwrap_err();
            assert!(e.0.contains(want), "{toml}: {e}");
        }
        // A gain retune needs a running law; off has none.
        let mut sc = Scenario::default();
        sc.apply_toml(&entry(0.5, "gain = 1"), "s.toml").unwrap();
        let model = crate::sim::build_model(&sc.plant).unwrap();
        let e = crate::design::design(&sc, &model).unwrap_err();
        assert!(e.0.contains("controller.schedule[0].gain: the law running then is off"), "{e}");
    }

    #[test]
    fn every_key_is_stored() {
        for key in KEYS {
            let mut s = Scenario::default();
            let value = match key.kind {
                Kind::Real { min, max, .. } => toml::Value::Float(min + 0.3141 * (max - min)),
                // Off the defaults (sub-steps 3, delay ticks 2, seeds 1).
                Kind::Integer { min, .. } => toml::Value::Integer(min + 4),
                Kind::Choice { words, .. } => toml::Value::String(words[words.len() - 1].to_owned()),
                Kind::Range { .. } => toml::Value::String("0:1:3".into()),
                Kind::Matrix { .. } => toml::Value::try_from(vec![vec![0.25, 0.5]]).unwrap(),
                Kind::Signals { .. } => toml::Value::try_from(vec!["x_m"]).unwrap(),
                Kind::LawFile { .. } => toml::Value::String(law_file()),
                Kind::Schedule { .. } => schedule(0.5, "gain = 2.0"),
            };
            let before = s.clone();
            s.apply(key.name, &value).unwrap();
            assert_ne!(s, before, "{} has no field", key.name);
        }
    }

    /// Every key reads back what its setter stored, as the value it was
    /// given: the getter beside the setter cannot drift from it. A second
    /// value catches a getter that reads another key's field.
    #[test]
    fn every_key_reads_back_what_it_stored() {
        for key in KEYS {
            for share in [0.3141, 0.7] {
                let value = match key.kind {
                    Kind::Real { min, max, .. } => toml::Value::Float(min + share * (max - min)),
                    Kind::Integer { min, max, .. } => {
                        toml::Value::Integer(min + (share * 10.0) as i64 % (max - min + 1))
                    }
                    Kind::Choice { words, .. } => {
                        toml::Value::String(words[(share * 10.0) as usize % words.len()].to_owned())
                    }
                    Kind::Range { .. } => toml::Value::String(format!("0:{share}:3")),
                    Kind::Matrix { .. } => toml::Value::try_from(vec![vec![share, 1.0], vec![-share, 2.0]]).unwrap(),
                    Kind::Signals { .. } => {
                        let all = <shared::control::Signal as shared::Words>::WORDS;
                        toml::Value::try_from(vec![all[(share * 10.0) as usize % all.len()], all[0]]).unwrap()
                    }
                    Kind::LawFile { .. } => toml::Value::String(law_file()),
                    Kind::Schedule { .. } => schedule(share, &format!("law_file = {:?}", law_file())),
                };
                let mut s = Scenario::default();
                s.apply(key.name, &value).unwrap();
                assert_eq!(key.get(&s), Some(value), "{}", key.name);
            }
        }
    }

    /// Each end of a real key's range, as `mill-host keys` prints it, is what
    /// `apply` accepts: `[` and `]` take the end, `(` and `)` refuse it, and
    /// just beyond either end is refused.
    #[test]
    fn printed_ends_are_the_validated_ends() {
        for key in KEYS {
            let Kind::Real { min, max, .. } = key.kind else { continue };
            let printed = key.kind.range();
            let takes = |x: f64| Scenario::default().apply(key.name, &toml::Value::Float(x)).is_ok();
            assert_eq!(takes(min), printed.starts_with('['), "{} at {min}: {printed}", key.name);
            assert_eq!(takes(max), printed.ends_with(']'), "{} at {max}: {printed}", key.name);
            assert!(!takes(min - min.abs().max(1.0) * 1e-9), "{} below {printed}", key.name);
            assert!(!takes(max + max.abs().max(1.0) * 1e-9), "{} above {printed}", key.name);
            assert_eq!(printed, format!("{}{min:e}, {max:e}{}", &printed[..1], &printed[printed.len() - 1..]));
        }
    }

    /// The model refuses a hydraulic damping ratio of 1 (no second-order
    /// resonance): the key refuses it too, and takes a value just below.
    #[test]
    fn damping_ratio_of_one_is_refused_where_it_is_set() {
        let e = Scenario::load(None, &["actuator.damping_ratio=1".into()]).unwrap_err();
        assert_eq!(e.0, "--set actuator.damping_ratio = 1: must be in (0e0, 1e0)");
        assert!(Scenario::load(None, &["actuator.damping_ratio=0.999".into()]).is_ok());
    }

    #[test]
    fn long_values_are_cut_in_errors() {
        let long = "x".repeat(200);
        for set in
            [format!("mill.mass_kg={long}"), format!("{long}=1"), long.clone(), format!("sweep.sigma_rad_s={long}")]
        {
            let e = Scenario::load(None, &[set]).unwrap_err();
            assert!(e.0.contains('…') && e.0.len() < 200, "{e}");
        }
        assert_eq!(clip("short"), "short");
        assert_eq!(clip(&"é".repeat(41)), format!("{}…", "é".repeat(40)));
    }

    #[test]
    fn unknown_key_names_the_nearest() {
        let e = Scenario::load(None, &["mill.mas_kg=1".into()]).unwrap_err();
        assert!(e.0.contains("did you mean `mill.mass_kg`"), "{e}");
    }

    #[test]
    fn out_of_range_names_key_value_and_range() {
        let e = Scenario::load(None, &["lubrication.contact_ratio=1.5".into()]).unwrap_err();
        assert_eq!(e.0, "--set lubrication.contact_ratio = 1.5: must be in [0e0, 1e0]");
        let e = Scenario::load(None, &["sim.model=fast".into()]).unwrap_err();
        assert!(e.0.contains("must be one of reduced, full"), "{e}");
        let e = Scenario::load(None, &["disturbance.p2_n=nan".into()]).unwrap_err();
        assert!(e.0.contains("disturbance.p2_n = nan"), "{e}");
    }

    #[test]
    fn toml_errors_have_line_and_column() {
        let mut s = Scenario::default();
        let e = s.apply_toml("[mill]\nmass_kg = = 3\n", "x.toml").unwrap_err();
        assert!(e.0.starts_with("x.toml:2:"), "{e}");
        assert!(!e.0.contains('\n'));
    }

    #[test]
    fn file_then_sets_in_order() {
        let mut s = Scenario::default();
        s.apply_toml("[force]\nb7 = 1.87e16\n[sim]\nmodel = \"reduced\"\nplant_substeps = 4\n", "f").unwrap();
        s.apply_set("force.b7=-1.87e16").unwrap();
        assert_eq!(s.plant.overrides.b[6], Some(-1.87e16));
        assert_eq!(s.plant.substeps, 4);
    }
}
