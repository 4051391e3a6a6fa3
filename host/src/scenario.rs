//! Scenarios: TOML files and `--set KEY=VALUE` overrides, checked against one
//! table of keys ([`KEYS`]) for name, type and range. Physical consistency
//! (y_d < y_e, a neutral point, a positive stiffness) is checked where the
//! model is built, in `shared`, and reported with the key it concerns.

use std::fmt;
use std::path::Path;

use shared::plant::{Fidelity, PlantSpec};

/// What a key accepts.
#[derive(Clone, Copy, Debug)]
pub enum Kind {
    /// A finite real in [min, max]; `open_min` excludes min.
    Real {
        /// Lower bound.
        min: f64,
        /// Upper bound.
        max: f64,
        /// Whether min itself is excluded.
        open_min: bool,
    },
    /// An integer in [min, max].
    Integer {
        /// Lower bound.
        min: i64,
        /// Upper bound.
        max: i64,
    },
    /// One of a set of words.
    Choice(&'static [&'static str]),
}

/// One scenario key.
#[derive(Clone, Copy, Debug)]
pub struct Key {
    /// Dotted name, SI unit in the suffix.
    pub name: &'static str,
    /// Accepted values.
    pub kind: Kind,
    /// One line for `--help` and the docs.
    pub help: &'static str,
}

const fn pos(max: f64) -> Kind {
    Kind::Real { min: 0.0, max, open_min: true }
}
const fn nonneg(max: f64) -> Kind {
    Kind::Real { min: 0.0, max, open_min: false }
}
const fn real(min: f64, max: f64) -> Kind {
    Kind::Real { min, max, open_min: false }
}
const COEFF: Kind = real(-1e22, 1e22);

/// Every key a scenario may set. The defaults are in `shared::params` (Table 1
/// plus the documented assumptions) and [`Scenario::default`].
#[rustfmt::skip]
pub const KEYS: &[Key] = &[
    Key { name: "mill.mass_kg", kind: pos(1e8), help: "equivalent work-roll mass m1" },
    Key { name: "mill.entry_thickness_m", kind: pos(0.5), help: "strip entry thickness y_e" },
    Key { name: "mill.exit_thickness_m", kind: pos(0.5), help: "strip exit thickness y_d (< y_e)" },
    Key { name: "mill.roll_radius_m", kind: pos(5.0), help: "work-roll radius R" },
    Key { name: "mill.roll_speed_m_s", kind: pos(50.0), help: "roll surface speed v_R" },
    Key { name: "mill.yield_stress_pa", kind: pos(5e9), help: "deformation resistance σ" },
    Key { name: "mill.back_tension_pa", kind: nonneg(5e9), help: "back tension s (< σ)" },
    Key { name: "mill.strip_width_m", kind: pos(5.0), help: "strip width" },
    Key { name: "mill.k1_n_m", kind: pos(1e14), help: "horizontal stiffness k1" },
    Key { name: "mill.k2_n_m", kind: pos(1e14), help: "vertical stiffness k2" },
    Key { name: "mill.c1_n_s_m", kind: nonneg(1e10), help: "horizontal damping c1" },
    Key { name: "mill.c2_n_s_m", kind: nonneg(1e10), help: "vertical damping c2" },
    Key { name: "lubrication.viscosity_pa_s", kind: pos(1e3), help: "emulsion viscosity μ0" },
    Key { name: "lubrication.pressure_viscosity_1_pa", kind: pos(1e-6), help: "Barus coefficient γ" },
    Key { name: "lubrication.contact_ratio", kind: real(0.0, 1.0), help: "contact ratio λ (dry share)" },
    Key { name: "force.a1", kind: COEFF, help: "override ∂F_x/∂x (N/m)" },
    Key { name: "force.a2", kind: COEFF, help: "override ∂F_x/∂y (N/m)" },
    Key { name: "force.a3", kind: COEFF, help: "override ∂F_x/∂ẋ (N·s/m)" },
    Key { name: "force.a4", kind: COEFF, help: "override ∂F_x/∂ẏ (N·s/m)" },
    Key { name: "force.a5", kind: COEFF, help: "override ∂F_x/∂z (N/m)" },
    Key { name: "force.a6", kind: COEFF, help: "override x³ coefficient of F_x (N/m³)" },
    Key { name: "force.a7", kind: COEFF, help: "override y³ coefficient of F_x (N/m³)" },
    Key { name: "force.b1", kind: COEFF, help: "override ∂F_y/∂x (N/m)" },
    Key { name: "force.b2", kind: COEFF, help: "override ∂F_y/∂y (N/m)" },
    Key { name: "force.b3", kind: COEFF, help: "override ∂F_y/∂ẋ (N·s/m)" },
    Key { name: "force.b4", kind: COEFF, help: "override ∂F_y/∂ẏ (N·s/m)" },
    Key { name: "force.b5", kind: COEFF, help: "override ∂F_y/∂z (N/m)" },
    Key { name: "force.b6", kind: COEFF, help: "override x³ coefficient of F_y (N/m³)" },
    Key { name: "force.b7", kind: COEFF, help: "override y³ coefficient of F_y (N/m³)" },
    Key { name: "disturbance.p1_n", kind: nonneg(1e9), help: "horizontal disturbance amplitude P1" },
    Key { name: "disturbance.p2_n", kind: nonneg(1e9), help: "vertical disturbance amplitude P2" },
    Key { name: "disturbance.sigma1_rad_s", kind: real(-1e4, 1e4), help: "horizontal detuning σ1 = Ω1 − ω1" },
    Key { name: "disturbance.sigma2_rad_s", kind: real(-1e4, 1e4), help: "vertical detuning σ2 = Ω2 − ω2" },
    Key { name: "sim.control_rate_hz", kind: real(100.0, 1e6), help: "control rate (one plant period per tick)" },
    Key { name: "sim.plant_substeps", kind: Kind::Integer { min: 1, max: 1000 }, help: "plant sub-steps per control period" },
    Key { name: "sim.duration_s", kind: pos(3600.0), help: "simulated time" },
    Key { name: "sim.model", kind: Kind::Choice(&["reduced", "full"]), help: "reduced (Taylor, Eq. 27) or full (slab forces)" },
    Key { name: "sim.record_every", kind: Kind::Integer { min: 1, max: 1_000_000 }, help: "trace decimation, in control periods" },
    Key { name: "sim.initial_x_m", kind: real(-0.01, 0.01), help: "initial horizontal displacement" },
    Key { name: "sim.initial_y_m", kind: real(-0.01, 0.01), help: "initial vertical displacement" },
    Key { name: "sweep.settle_s", kind: pos(60.0), help: "time to settle at each detuning of a sweep" },
    Key { name: "sweep.measure_s", kind: pos(10.0), help: "time over which a sweep point's amplitude is measured" },
];

/// A bad input: one line, naming what is wrong and what is allowed.
#[derive(Clone, Debug, PartialEq)]
pub struct InputError(pub String);

impl fmt::Display for InputError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for InputError {}

/// A run described completely: the plant and the run controls.
#[derive(Clone, Debug, PartialEq)]
pub struct Scenario {
    /// The plant.
    pub plant: PlantSpec,
    /// Simulated time of a run.
    pub duration_s: f64,
    /// Trace decimation.
    pub record_every: u32,
    /// Sweep: settling time per detuning.
    pub settle_s: f64,
    /// Sweep: measuring time per detuning.
    pub measure_s: f64,
}

impl Default for Scenario {
    /// The built-in scenario: the 1780 mill at the vertical primary resonance,
    /// P2 = 7.7e5 N (the force that gives Fig. 11 its 0.8 mm peak).
    fn default() -> Self {
        let mut plant = PlantSpec::default();
        plant.disturbance.p2_n = 7.7e5;
        Self { plant, duration_s: 2.0, record_every: 1, settle_s: 1.5, measure_s: 0.2 }
    }
}

/// A parsed value before it is stored.
enum Value {
    Real(f64),
    Integer(i64),
    Word(String),
}

impl Scenario {
    /// The default scenario, then the file (if any), then each `--set` in order.
    pub fn load(file: Option<&Path>, sets: &[String]) -> Result<Self, InputError> {
        let mut s = Self::default();
        if let Some(path) = file {
            let text = std::fs::read_to_string(path)
                .map_err(|e| InputError(format!("cannot read scenario file {}: {}", path.display(), io_reason(&e))))?;
            s.apply_toml(&text, &path.display().to_string())?;
        }
        for set in sets {
            s.apply_set(set)?;
        }
        Ok(s)
    }

    /// Applies a whole TOML document; `origin` names it in errors.
    pub fn apply_toml(&mut self, text: &str, origin: &str) -> Result<(), InputError> {
        let table: toml::Table = text.parse().map_err(|e: toml::de::Error| {
            let (line, col) = e.span().map(|r| line_col(text, r.start)).unwrap_or((1, 1));
            InputError(format!("{origin}:{line}:{col}: invalid TOML: {}", e.message().replace('\n', " ")))
        })?;
        let mut flat = Vec::new();
        flatten("", &toml::Value::Table(table), &mut flat);
        for (key, value) in flat {
            self.apply(&key, &value).map_err(|e| InputError(format!("{origin}: {}", e.0)))?;
        }
        Ok(())
    }

    /// Applies one `KEY=VALUE`; VALUE is a TOML value, or a bare word.
    pub fn apply_set(&mut self, set: &str) -> Result<(), InputError> {
        let Some((key, raw)) = set.split_once('=') else {
            return Err(InputError(format!("--set {set:?}: expected KEY=VALUE, e.g. --set force.b7=1.87e16")));
        };
        let (key, raw) = (key.trim(), raw.trim());
        let value = match format!("v = {raw}").parse::<toml::Table>() {
            Ok(mut t) => t.remove("v").unwrap_or(toml::Value::String(raw.to_owned())),
            Err(_) => toml::Value::String(raw.to_owned()),
        };
        self.apply(key, &value).map_err(|e| InputError(format!("--set {}", e.0)))
    }

    fn apply(&mut self, key: &str, value: &toml::Value) -> Result<(), InputError> {
        let Some(spec) = KEYS.iter().find(|k| k.name == key) else {
            return Err(InputError(format!("unknown key `{key}`{}", suggestion(key))));
        };
        let v = check(spec, value)?;
        self.store(spec.name, v);
        Ok(())
    }

    fn store(&mut self, key: &'static str, v: Value) {
        let p = &mut self.plant;
        let m = &mut p.mill;
        let real = match v {
            Value::Real(x) => x,
            Value::Integer(i) => i as f64,
            Value::Word(w) => {
                if key == "sim.model" {
                    p.fidelity = if w == "full" { Fidelity::Full } else { Fidelity::Reduced };
                }
                return;
            }
        };
        if let Some(name) = key.strip_prefix("force.") {
            let idx = name[1..].parse::<usize>().unwrap_or(1) - 1;
            if name.starts_with('a') {
                p.overrides.a[idx] = Some(real);
            } else {
                p.overrides.b[idx] = Some(real);
            }
            return;
        }
        match key {
            "mill.mass_kg" => m.mass_kg = real,
            "mill.entry_thickness_m" => m.entry_thickness_m = real,
            "mill.exit_thickness_m" => m.exit_thickness_m = real,
            "mill.roll_radius_m" => m.roll_radius_m = real,
            "mill.roll_speed_m_s" => m.roll_speed_m_s = real,
            "mill.yield_stress_pa" => m.yield_stress_pa = real,
            "mill.back_tension_pa" => m.back_tension_pa = real,
            "mill.strip_width_m" => m.strip_width_m = real,
            "mill.k1_n_m" => m.k1_n_m = real,
            "mill.k2_n_m" => m.k2_n_m = real,
            "mill.c1_n_s_m" => m.c1_n_s_m = real,
            "mill.c2_n_s_m" => m.c2_n_s_m = real,
            "lubrication.viscosity_pa_s" => p.lubrication.viscosity_pa_s = real,
            "lubrication.pressure_viscosity_1_pa" => p.lubrication.pressure_viscosity_1_pa = real,
            "lubrication.contact_ratio" => p.lubrication.contact_ratio = real,
            "disturbance.p1_n" => p.disturbance.p1_n = real,
            "disturbance.p2_n" => p.disturbance.p2_n = real,
            "disturbance.sigma1_rad_s" => p.disturbance.sigma1_rad_s = real,
            "disturbance.sigma2_rad_s" => p.disturbance.sigma2_rad_s = real,
            "sim.control_rate_hz" => p.control_rate_hz = real,
            "sim.plant_substeps" => p.substeps = real as u32,
            "sim.duration_s" => self.duration_s = real,
            "sim.record_every" => self.record_every = real as u32,
            "sim.initial_x_m" => p.initial_m[0] = real,
            "sim.initial_y_m" => p.initial_m[1] = real,
            "sweep.settle_s" => self.settle_s = real,
            "sweep.measure_s" => self.measure_s = real,
            // Every key of KEYS is handled above; a new key without a field is
            // caught by the test `every_key_is_stored`.
            _ => {}
        }
    }

    /// Control periods in a run of `duration_s`.
    pub fn periods(&self, duration_s: f64) -> u64 {
        (duration_s * self.plant.control_rate_hz).round().max(1.0) as u64
    }
}

fn check(spec: &Key, value: &toml::Value) -> Result<Value, InputError> {
    let name = spec.name;
    let shown = value.to_string();
    match spec.kind {
        Kind::Real { min, max, open_min } => {
            let x = match value {
                toml::Value::Float(f) => *f,
                toml::Value::Integer(i) => *i as f64,
                _ => return Err(InputError(format!("{name} = {shown}: expected a number"))),
            };
            let lo_ok = if open_min { x > min } else { x >= min };
            if !x.is_finite() || !lo_ok || x > max {
                let lo = if open_min { "(" } else { "[" };
                return Err(InputError(format!("{name} = {shown}: must be in {lo}{min:e}, {max:e}]")));
            }
            Ok(Value::Real(x))
        }
        Kind::Integer { min, max } => match value {
            toml::Value::Integer(i) if (min..=max).contains(i) => Ok(Value::Integer(*i)),
            _ => Err(InputError(format!("{name} = {shown}: must be an integer in [{min}, {max}]"))),
        },
        Kind::Choice(words) => match value {
            toml::Value::String(w) if words.contains(&w.as_str()) => Ok(Value::Word(w.clone())),
            _ => Err(InputError(format!("{name} = {shown}: must be one of {}", words.join(", ")))),
        },
    }
}

fn flatten(prefix: &str, v: &toml::Value, out: &mut Vec<(String, toml::Value)>) {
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

/// The reason of an I/O error without the "(os error N)" tail.
pub fn io_reason(e: &std::io::Error) -> String {
    let s = e.to_string();
    match s.find(" (os error") {
        Some(i) => s[..i].to_lowercase(),
        None => s,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_key_is_stored() {
        for key in KEYS {
            let mut s = Scenario::default();
            let value = match key.kind {
                Kind::Real { min, max, .. } => toml::Value::Float(min + 0.3141 * (max - min)),
                Kind::Integer { min, .. } => toml::Value::Integer(min + 1),
                Kind::Choice(w) => toml::Value::String(w[w.len() - 1].to_owned()),
            };
            let before = s.clone();
            s.apply(key.name, &value).unwrap();
            assert_ne!(s, before, "{} has no field", key.name);
        }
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
