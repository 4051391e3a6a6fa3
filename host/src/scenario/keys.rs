//! The key table: every scenario key with its range, help, setter and
//! getter ([`KEYS`]), and the one check a value passes before it is stored
//! (a file's, a `--set`'s, an FMU parameter's).

use shared::channel::DELAY_TICKS_MAX;
use shared::coefficients::MixedTerms;
use shared::control::{Detection, EnableMode, Estimator, LawKind, Signal};
use shared::devices::ActuatorKind;
use shared::force::{NeutralPoint, RollSurface};
use shared::plant::Fidelity;
use shared::strip::TensionModel;
use shared::{Axis, Words};

use super::spec::{FaultWindow, LtiSpec, Retune, Scenario, ScheduleEntry, ACTUATOR_SEED_SALT};
use crate::text::InputError;
use crate::text::{clip, parse_range, read_bounded};

/// What a key accepts, where it stores it and where it reads it back: a key
/// is one entry of [`KEYS`], so that its range, its help, its field and its
/// getter cannot drift apart. A getter gives `None` for a value that is not
/// set (the design, the actuator's kind or the run's end decides it then).
#[derive(Clone, Copy, Debug)]
pub enum Kind {
    /// A finite real between min and max; `open_min`/`open_max` exclude the end.
    Real {
        /// Lower bound.
        min: f64,
        /// Upper bound.
        max: f64,
        /// Whether min itself is excluded.
        open_min: bool,
        /// Whether max itself is excluded.
        open_max: bool,
        /// Stores the checked value.
        set: fn(&mut Scenario, f64),
        /// Reads it back.
        get: fn(&Scenario) -> Option<f64>,
    },
    /// An integer in [min, max].
    Integer {
        /// Lower bound.
        min: i64,
        /// Upper bound.
        max: i64,
        /// Stores the checked value.
        set: fn(&mut Scenario, i64),
        /// Reads it back.
        get: fn(&Scenario) -> Option<i64>,
    },
    /// One of a set of words.
    Choice {
        /// The words (an enum's table in `shared`).
        words: &'static [&'static str],
        /// Stores the checked word.
        set: fn(&mut Scenario, &str),
        /// Reads it back.
        get: fn(&Scenario) -> Option<&'static str>,
    },
    /// A range `MIN:MAX:N` (a string).
    Range {
        /// Stores the detunings.
        set: fn(&mut Scenario, Vec<f64>),
        /// Reads them back.
        get: fn(&Scenario) -> Option<Vec<f64>>,
    },
    /// A matrix of finite reals: an array of rows (a flat array is one row).
    Matrix {
        /// Stores the rows.
        set: fn(&mut Scenario, Vec<Vec<f64>>),
        /// Reads them back.
        get: fn(&Scenario) -> Option<Vec<Vec<f64>>>,
    },
    /// A list of the board's measurements, each once.
    Signals {
        /// Stores them.
        set: fn(&mut Scenario, Vec<Signal>),
        /// Reads them back.
        get: fn(&Scenario) -> Option<Vec<Signal>>,
    },
    /// A law file: a TOML file of the `controller.lti` keys (a string path,
    /// relative to the scenario file that names it, else to the current
    /// folder); setting it loads the law and chooses `controller.law = lti`.
    LawFile {
        /// Reads the path back.
        get: fn(&Scenario) -> Option<String>,
    },
    /// An array of tables, each `at_s` and either `law_file` (loaded and
    /// checked as [`Kind::LawFile`]'s) or `gain`, at increasing times.
    Schedule {
        /// Reads the entries back.
        get: fn(&Scenario) -> Option<Vec<ScheduleEntry>>,
    },
}

impl Kind {
    /// What is accepted, as `mill-host keys` and the errors show it.
    pub fn range(&self) -> String {
        match *self {
            Kind::Real { min, max, open_min, open_max, .. } => {
                format!("{}{min:e}, {max:e}{}", if open_min { "(" } else { "[" }, if open_max { ")" } else { "]" })
            }
            Kind::Integer { min, max, .. } => format!("[{min}, {max}]"),
            Kind::Choice { words, .. } => words.join("|"),
            Kind::Range { .. } => "\"MIN:MAX:N\"".into(),
            Kind::Matrix { .. } => "[[REAL, …], …]".into(),
            Kind::Signals { .. } => format!("[{}, …]", Signal::WORDS.join("|")),
            Kind::LawFile { .. } => "\"PATH\" (a TOML file of the controller.lti keys)".into(),
            Kind::Schedule { .. } => "[{ at_s = SECONDS, law_file = \"PATH\" | gain = REAL }, …]".into(),
        }
    }
}

/// One scenario key.
#[derive(Clone, Copy, Debug)]
pub struct Key {
    /// Dotted name, SI unit in the suffix.
    pub name: &'static str,
    /// One line for `--help` and the docs.
    pub help: &'static str,
    /// Whether the FMU offers it as a parameter: a key of the plant, its
    /// sensors or its actuator model as instantiated (not the run's
    /// controls, the board's law, the link or the injected faults).
    pub fmu: bool,
    /// Accepted values, the field they set and its getter.
    pub kind: Kind,
}

impl Key {
    /// The key's value in `sc`, as a file or a `--set` would give it to
    /// [`Scenario::apply`]; `None` when it is not set.
    pub fn get(&self, sc: &Scenario) -> Option<toml::Value> {
        Some(match self.kind {
            Kind::Real { get, .. } => toml::Value::Float(get(sc)?),
            Kind::Integer { get, .. } => toml::Value::Integer(get(sc)?),
            Kind::Choice { get, .. } => toml::Value::String(get(sc)?.to_owned()),
            Kind::Range { get, .. } => {
                let v = get(sc)?;
                toml::Value::String(format!("{}:{}:{}", v.first()?, v.last()?, v.len()))
            }
            Kind::Matrix { get, .. } => toml::Value::Array(
                get(sc)?
                    .into_iter()
                    .map(|row| toml::Value::Array(row.into_iter().map(toml::Value::Float).collect()))
                    .collect(),
            ),
            Kind::Signals { get, .. } => {
                toml::Value::Array(get(sc)?.into_iter().map(|s| toml::Value::String(s.as_str().to_owned())).collect())
            }
            Kind::LawFile { get } => toml::Value::String(get(sc)?),
            Kind::Schedule { get } => toml::Value::Array(
                get(sc)?
                    .into_iter()
                    .map(|e| {
                        let mut t = toml::Table::new();
                        t.insert("at_s".into(), toml::Value::Float(e.at_s));
                        match e.change {
                            Retune::Law(l) => {
                                t.insert("law_file".into(), toml::Value::String(l.file.unwrap_or_default()))
                            }
                            Retune::Gain(g) => t.insert("gain".into(), toml::Value::Float(g)),
                        };
                        toml::Value::Table(t)
                    })
                    .collect(),
            ),
        })
    }
}

type Set<T> = fn(&mut Scenario, T);
type Get<T> = fn(&Scenario) -> Option<T>;

const fn real(min: f64, max: f64, set: Set<f64>, get: Get<f64>) -> Kind {
    Kind::Real { min, max, open_min: false, open_max: false, set, get }
}
const fn pos(max: f64, set: Set<f64>, get: Get<f64>) -> Kind {
    Kind::Real { min: 0.0, max, open_min: true, open_max: false, set, get }
}
const fn nonneg(max: f64, set: Set<f64>, get: Get<f64>) -> Kind {
    real(0.0, max, set, get)
}
/// Both ends excluded.
const fn open(min: f64, max: f64, set: Set<f64>, get: Get<f64>) -> Kind {
    Kind::Real { min, max, open_min: true, open_max: true, set, get }
}
const fn coeff(set: Set<f64>, get: Get<f64>) -> Kind {
    real(-1e22, 1e22, set, get)
}
const fn probability(set: Set<f64>, get: Get<f64>) -> Kind {
    real(0.0, 1.0, set, get)
}
const fn int(min: i64, max: i64, set: Set<i64>, get: Get<i64>) -> Kind {
    Kind::Integer { min, max, set, get }
}

/// Every key a scenario may set. The defaults are in `shared::params` (Table 1
/// plus the documented assumptions) and [`Scenario::default`].
#[rustfmt::skip]
pub const KEYS: &[Key] = &[
    Key { name: "mill.mass_kg", help: "equivalent work-roll mass m1", fmu: true, kind: pos(1e8, |s, x| s.plant.mill.mass_kg = x, |s| Some(s.plant.mill.mass_kg)) },
    Key { name: "mill.entry_thickness_m", help: "strip entry thickness y_e", fmu: true, kind: pos(0.5, |s, x| s.plant.mill.entry_thickness_m = x, |s| Some(s.plant.mill.entry_thickness_m)) },
    Key { name: "mill.exit_thickness_m", help: "strip exit thickness y_d (< y_e)", fmu: true, kind: pos(0.5, |s, x| s.plant.mill.exit_thickness_m = x, |s| Some(s.plant.mill.exit_thickness_m)) },
    Key { name: "mill.roll_radius_m", help: "work-roll radius R", fmu: true, kind: pos(5.0, |s, x| s.plant.mill.roll_radius_m = x, |s| Some(s.plant.mill.roll_radius_m)) },
    Key { name: "mill.roll_speed_m_s", help: "roll surface speed v_R", fmu: true, kind: pos(50.0, |s, x| s.plant.mill.roll_speed_m_s = x, |s| Some(s.plant.mill.roll_speed_m_s)) },
    Key { name: "mill.yield_stress_pa", help: "deformation resistance σ", fmu: true, kind: pos(5e9, |s, x| s.plant.mill.yield_stress_pa = x, |s| Some(s.plant.mill.yield_stress_pa)) },
    Key { name: "mill.back_tension_pa", help: "back tension s (< σ)", fmu: true, kind: nonneg(5e9, |s, x| s.plant.mill.back_tension_pa = x, |s| Some(s.plant.mill.back_tension_pa)) },
    Key { name: "mill.strip_width_m", help: "strip width", fmu: true, kind: pos(5.0, |s, x| s.plant.mill.strip_width_m = x, |s| Some(s.plant.mill.strip_width_m)) },
    Key { name: "mill.k1_n_m", help: "horizontal stiffness k1", fmu: true, kind: pos(1e14, |s, x| s.plant.mill.k1_n_m = x, |s| Some(s.plant.mill.k1_n_m)) },
    Key { name: "mill.k2_n_m", help: "vertical stiffness k2", fmu: true, kind: pos(1e14, |s, x| s.plant.mill.k2_n_m = x, |s| Some(s.plant.mill.k2_n_m)) },
    Key { name: "mill.c1_n_s_m", help: "horizontal damping c1", fmu: true, kind: nonneg(1e10, |s, x| s.plant.mill.c1_n_s_m = x, |s| Some(s.plant.mill.c1_n_s_m)) },
    Key { name: "mill.c2_n_s_m", help: "vertical damping c2", fmu: true, kind: nonneg(1e10, |s, x| s.plant.mill.c2_n_s_m = x, |s| Some(s.plant.mill.c2_n_s_m)) },
    Key { name: "lubrication.viscosity_pa_s", help: "emulsion viscosity μ0", fmu: true, kind: pos(1e3, |s, x| s.plant.lubrication.viscosity_pa_s = x, |s| Some(s.plant.lubrication.viscosity_pa_s)) },
    Key { name: "lubrication.pressure_viscosity_1_pa", help: "Barus coefficient γ", fmu: true, kind: pos(1e-6, |s, x| s.plant.lubrication.pressure_viscosity_1_pa = x, |s| Some(s.plant.lubrication.pressure_viscosity_1_pa)) },
    Key { name: "lubrication.contact_ratio", help: "contact ratio λ (dry share)", fmu: true, kind: real(0.0, 1.0, |s, x| s.plant.lubrication.contact_ratio = x, |s| Some(s.plant.lubrication.contact_ratio)) },
    Key { name: "force.a1", help: "override ∂F_x/∂x (N/m)", fmu: false, kind: coeff(|s, x| s.plant.overrides.a[0] = Some(x), |s| s.plant.overrides.a[0]) },
    Key { name: "force.a2", help: "override ∂F_x/∂y (N/m)", fmu: false, kind: coeff(|s, x| s.plant.overrides.a[1] = Some(x), |s| s.plant.overrides.a[1]) },
    Key { name: "force.a3", help: "override ∂F_x/∂ẋ (N·s/m)", fmu: false, kind: coeff(|s, x| s.plant.overrides.a[2] = Some(x), |s| s.plant.overrides.a[2]) },
    Key { name: "force.a4", help: "override ∂F_x/∂ẏ (N·s/m)", fmu: false, kind: coeff(|s, x| s.plant.overrides.a[3] = Some(x), |s| s.plant.overrides.a[3]) },
    Key { name: "force.a5", help: "override ∂F_x/∂z (N/m)", fmu: false, kind: coeff(|s, x| s.plant.overrides.a[4] = Some(x), |s| s.plant.overrides.a[4]) },
    Key { name: "force.a6", help: "override x³ coefficient of F_x (N/m³)", fmu: false, kind: coeff(|s, x| s.plant.overrides.a[5] = Some(x), |s| s.plant.overrides.a[5]) },
    Key { name: "force.a7", help: "override y³ coefficient of F_x (N/m³)", fmu: false, kind: coeff(|s, x| s.plant.overrides.a[6] = Some(x), |s| s.plant.overrides.a[6]) },
    Key { name: "force.b1", help: "override ∂F_y/∂x (N/m)", fmu: false, kind: coeff(|s, x| s.plant.overrides.b[0] = Some(x), |s| s.plant.overrides.b[0]) },
    Key { name: "force.b2", help: "override ∂F_y/∂y (N/m)", fmu: false, kind: coeff(|s, x| s.plant.overrides.b[1] = Some(x), |s| s.plant.overrides.b[1]) },
    Key { name: "force.b3", help: "override ∂F_y/∂ẋ (N·s/m)", fmu: false, kind: coeff(|s, x| s.plant.overrides.b[2] = Some(x), |s| s.plant.overrides.b[2]) },
    Key { name: "force.b4", help: "override ∂F_y/∂ẏ (N·s/m)", fmu: false, kind: coeff(|s, x| s.plant.overrides.b[3] = Some(x), |s| s.plant.overrides.b[3]) },
    Key { name: "force.b5", help: "override ∂F_y/∂z (N/m)", fmu: false, kind: coeff(|s, x| s.plant.overrides.b[4] = Some(x), |s| s.plant.overrides.b[4]) },
    Key { name: "force.b6", help: "override x³ coefficient of F_y (N/m³)", fmu: false, kind: coeff(|s, x| s.plant.overrides.b[5] = Some(x), |s| s.plant.overrides.b[5]) },
    Key { name: "force.b7", help: "override y³ coefficient of F_y (N/m³)", fmu: false, kind: coeff(|s, x| s.plant.overrides.b[6] = Some(x), |s| s.plant.overrides.b[6]) },
    Key { name: "force.neutral_point", help: "neutral point of a moving gap: continuity (pressure continuous, entry speed floats) or paper (Eq. 15 literally, entry speed frozen)", fmu: false, kind: Kind::Choice { words: NeutralPoint::WORDS, set: |s, w| s.plant.lubrication.neutral_point = word(w), get: |s| Some(s.plant.lubrication.neutral_point.as_str()) } },
    Key { name: "force.roll_surface", help: "roll surface speed the strip meets in a moving gap (docs/model.md §3.1.1): paper (v_R + ẋ_c everywhere, Eq. 2), lab (the lab frame's v_R − ẋ_c in the neutral condition and the shear; films carried by v_R + ẋ_c) or printed (v_R in Eqs. 14 and 20)", fmu: false, kind: Kind::Choice { words: RollSurface::WORDS, set: |s, w| s.plant.lubrication.roll_surface = word(w), get: |s| Some(s.plant.lubrication.roll_surface.as_str()) } },
    Key { name: "force.mixed_terms", help: "reduced model: off (Eq. 31 as the paper) or on (Eq. 31 extended by the quadratic and cubic terms in ẋ and the film, and their products with y, ẏ, derived from the slab force; docs/model.md §3.9); the full model has them anyway", fmu: false, kind: Kind::Choice { words: MixedTerms::WORDS, set: |s, w| s.plant.mixed_terms = word(w), get: |s| Some(s.plant.mixed_terms.as_str()) } },
    Key { name: "strip.tension_model", help: "boundary stresses of the slab: fixed (mill.back_tension_pa at the entry, none at the exit: the paper) or spans (back and front tension as states of the spans to a payoff and a coiler, Eqs. S1–S2; needs sim.model = full; docs/model.md §3.10)", fmu: false, kind: Kind::Choice { words: TensionModel::WORDS, set: |s, w| s.plant.strip.tension_model = word(w), get: |s| Some(s.plant.strip.tension_model.as_str()) } },
    Key { name: "mill.stands", help: "stands the strip passes: 1 (the scenario's stand), or 2–6, F1… of the built-in finishing schedule (docs/model.md §3.11; needs strip.tension_model = spans; study stability only; F7’s pass does not derive its coefficients yet)", fmu: false, kind: int(1, 6, |s, i| s.plant.strip.stands = i as u8, |s| Some(i64::from(s.plant.strip.stands))) },
    Key { name: "strip.modulus_pa", help: "spans: Young's modulus E of the strip at rolling temperature", fmu: false, kind: pos(1e12, |s, x| s.plant.strip.modulus_pa = x, |s| Some(s.plant.strip.modulus_pa)) },
    Key { name: "strip.span_length_m", help: "spans: length L_s of each span (payoff to stand, stand to coiler)", fmu: false, kind: pos(1e3, |s, x| s.plant.strip.span_length_m = x, |s| Some(s.plant.strip.span_length_m)) },
    Key { name: "strip.payoff_tension_pa", help: "spans: tension the payoff holds, the steady back tension (< σ)", fmu: false, kind: pos(5e9, |s, x| s.plant.strip.payoff_tension_pa = x, |s| Some(s.plant.strip.payoff_tension_pa)) },
    Key { name: "strip.coiler_tension_pa", help: "spans: tension the coiler holds, the steady front tension (< σ)", fmu: false, kind: pos(5e9, |s, x| s.plant.strip.coiler_tension_pa = x, |s| Some(s.plant.strip.coiler_tension_pa)) },
    Key { name: "disturbance.p1_n", help: "horizontal disturbance amplitude P1", fmu: true, kind: nonneg(1e9, |s, x| s.plant.disturbance.p1_n = x, |s| Some(s.plant.disturbance.p1_n)) },
    Key { name: "disturbance.p2_n", help: "vertical disturbance amplitude P2", fmu: true, kind: nonneg(1e9, |s, x| s.plant.disturbance.p2_n = x, |s| Some(s.plant.disturbance.p2_n)) },
    Key { name: "disturbance.sigma1_rad_s", help: "horizontal detuning σ1 = Ω1 − ω1", fmu: true, kind: real(-1e4, 1e4, |s, x| s.plant.disturbance.sigma1_rad_s = x, |s| Some(s.plant.disturbance.sigma1_rad_s)) },
    Key { name: "disturbance.sigma2_rad_s", help: "vertical detuning σ2 = Ω2 − ω2", fmu: true, kind: real(-1e4, 1e4, |s, x| s.plant.disturbance.sigma2_rad_s = x, |s| Some(s.plant.disturbance.sigma2_rad_s)) },
    Key { name: "sim.control_rate_hz", help: "control rate (one plant period per tick)", fmu: true, kind: real(100.0, 1e6, |s, x| s.plant.control_rate_hz = x, |s| Some(s.plant.control_rate_hz)) },
    Key { name: "sim.plant_substeps", help: "plant sub-steps per control period", fmu: true, kind: int(1, 1000, |s, i| s.plant.substeps = i as u32, |s| Some(i64::from(s.plant.substeps))) },
    Key { name: "sim.duration_s", help: "simulated time", fmu: false, kind: pos(3600.0, |s, x| s.duration_s = x, |s| Some(s.duration_s)) },
    Key { name: "sim.model", help: "reduced (Taylor, Eq. 27) or full (slab forces)", fmu: true, kind: Kind::Choice { words: Fidelity::WORDS, set: |s, w| s.plant.fidelity = word(w), get: |s| Some(s.plant.fidelity.as_str()) } },
    Key { name: "sim.record_every", help: "trace decimation, in control periods", fmu: false, kind: int(1, 1_000_000, |s, i| s.record_every = i as u32, |s| Some(i64::from(s.record_every))) },
    Key { name: "sim.initial_x_m", help: "initial horizontal displacement", fmu: true, kind: real(-0.01, 0.01, |s, x| s.plant.initial_m[0] = x, |s| Some(s.plant.initial_m[0])) },
    Key { name: "sim.initial_y_m", help: "initial vertical displacement", fmu: true, kind: real(-0.01, 0.01, |s, x| s.plant.initial_m[1] = x, |s| Some(s.plant.initial_m[1])) },
    Key { name: "sweep.settle_s", help: "time to settle at each detuning of a sweep", fmu: false, kind: pos(60.0, |s, x| s.settle_s = x, |s| Some(s.settle_s)) },
    Key { name: "controller.law", help: "damping law of the firmware", fmu: false, kind: Kind::Choice { words: LawKind::WORDS, set: |s, w| s.controller.law = word(w), get: |s| Some(s.controller.law.as_str()) } },
    Key { name: "controller.target_damping_ratio", help: "design the gain for this ζ of the vertical mode (default 0.08 velocity, 0.012 delayed)", fmu: false, kind: pos(0.5, |s, x| s.controller.target_damping_ratio = Some(x), |s| s.controller.target_damping_ratio) },
    Key { name: "controller.velocity_gain_n_s_m", help: "velocity gain c_a, instead of the design", fmu: false, kind: real(-1e10, 1e10, |s, x| s.controller.velocity_gain_n_s_m = Some(x), |s| s.controller.velocity_gain_n_s_m) },
    Key { name: "controller.delay_gain_n_m", help: "delayed-displacement gain g, instead of the design", fmu: false, kind: real(-1e12, 1e12, |s, x| s.controller.delay_gain_n_m = Some(x), |s| s.controller.delay_gain_n_m) },
    Key { name: "controller.delay_s", help: "delay τ (default: quarter period less the loop's lag)", fmu: false, kind: nonneg(0.05, |s, x| s.controller.delay_s = Some(x), |s| s.controller.delay_s) },
    Key { name: "controller.estimator", help: "velocity from probe + accelerometer, or probe alone", fmu: false, kind: Kind::Choice { words: Estimator::WORDS, set: |s, w| s.controller.estimator = word(w), get: |s| Some(s.controller.estimator.as_str()) } },
    Key { name: "controller.observer_hz", help: "observer bandwidth when the sensor noise is zero (else Kalman)", fmu: false, kind: pos(5000.0, |s, x| s.controller.observer_hz = x, |s| Some(s.controller.observer_hz)) },
    Key { name: "controller.differentiator_hz", help: "differentiator bandwidth", fmu: false, kind: pos(50_000.0, |s, x| s.controller.differentiator_hz = x, |s| Some(s.controller.differentiator_hz)) },
    Key { name: "controller.washout_hz", help: "displacement washout of the delayed law", fmu: false, kind: nonneg(100.0, |s, x| s.controller.washout_hz = x, |s| Some(s.controller.washout_hz)) },
    Key { name: "controller.dc_reject_hz", help: "DC rejection of the command (0: off)", fmu: false, kind: nonneg(100.0, |s, x| s.controller.dc_reject_hz = x, |s| Some(s.controller.dc_reject_hz)) },
    Key { name: "controller.force_limit_n", help: "command limit (default: the actuator's)", fmu: false, kind: pos(1e8, |s, x| s.controller.force_limit_n = Some(x), |s| s.controller.force_limit_n) },
    Key { name: "controller.rate_limit_n_s", help: "command rate limit", fmu: false, kind: pos(1e13, |s, x| s.controller.rate_limit_n_s = x, |s| Some(s.controller.rate_limit_n_s)) },
    Key { name: "controller.ramp_s", help: "bumpless enable/disable ramp", fmu: false, kind: nonneg(10.0, |s, x| s.controller.ramp_s = x, |s| Some(s.controller.ramp_s)) },
    Key { name: "controller.fault_ramp_s", help: "ramp to zero force on a fault (safe state)", fmu: false, kind: nonneg(10.0, |s, x| s.controller.fault_ramp_s = x, |s| Some(s.controller.fault_ramp_s)) },
    Key { name: "controller.enable_at_s", help: "the supervisory enable goes high at this time", fmu: false, kind: nonneg(3600.0, |s, x| s.controller.enable_at_s = x, |s| Some(s.controller.enable_at_s)) },
    Key { name: "controller.disable_at_s", help: "the supervisory enable goes low at this time", fmu: false, kind: nonneg(3600.0, |s, x| s.controller.disable_at_s = Some(x), |s| s.controller.disable_at_s) },
    Key { name: "controller.interlock_at_s", help: "an external interlock (fault) from this time", fmu: false, kind: nonneg(3600.0, |s, x| s.controller.interlock_at_s = Some(x), |s| s.controller.interlock_at_s) },
    Key { name: "controller.bad_sample_tolerance", help: "consecutive bad samples held before the fault latches (default 3)", fmu: false, kind: int(0, 1000, |s, i| s.controller.bad_sample_tolerance = i as u16, |s| Some(i64::from(s.controller.bad_sample_tolerance))) },
    Key { name: "controller.stuck_samples", help: "unchanged samples that make a sensor stuck (default 50 with probe noise ≥ 1 LSB, else 0: off)", fmu: false, kind: int(0, 60_000, |s, i| s.controller.stuck_samples = Some(i as u16), |s| s.controller.stuck_samples.map(i64::from)) },
    Key { name: "controller.detect", help: "the board's chatter detector: off (default) or on (raises the CHATTER status bit while on)", fmu: false, kind: Kind::Choice { words: Detection::WORDS, set: |s, w| s.controller.detect = word(w), get: |s| Some(s.controller.detect.as_str()) } },
    Key { name: "controller.enable", help: "the law ramps in always (with the enable) or on-detect (once the detector first fires; needs controller.detect = on)", fmu: false, kind: Kind::Choice { words: EnableMode::WORDS, set: |s, w| s.controller.enable = word(w), get: |s| Some(s.controller.enable.as_str()) } },
    Key { name: "controller.detect_threshold_m", help: "detector on threshold: rms displacement in the band around ω2 (default 5e-6)", fmu: false, kind: real(1e-9, 1e-2, |s, x| s.controller.detect_threshold_m = x, |s| Some(s.controller.detect_threshold_m)) },
    Key { name: "controller.detect_release_m", help: "detector off threshold, rms, below the on threshold (default half of it)", fmu: false, kind: real(1e-10, 1e-2, |s, x| s.controller.detect_release_m = Some(x), |s| s.controller.detect_release_m) },
    Key { name: "controller.detect_hold_s", help: "least time the detector stays on (default 0.1)", fmu: false, kind: nonneg(100.0, |s, x| s.controller.detect_hold_s = x, |s| Some(s.controller.detect_hold_s)) },
    Key { name: "controller.detect_time_constant_s", help: "time constant of the band energy's average (default 0.02)", fmu: false, kind: real(1e-4, 10.0, |s, x| s.controller.detect_time_constant_s = x, |s| Some(s.controller.detect_time_constant_s)) },
    Key { name: "controller.detect_bandwidth_hz", help: "bandwidth of the detector's band-pass around ω2 (default 40)", fmu: false, kind: real(1.0, 1000.0, |s, x| s.controller.detect_bandwidth_hz = x, |s| Some(s.controller.detect_bandwidth_hz)) },
    Key { name: "controller.stand", help: "with mill.stands > 1: the stand the board's sensors and actuator sit on, 1 = F1 … mill.stands, 0 the last (study stability of two stands; docs/model.md §3.11.2)", fmu: false, kind: int(0, 6, |s, i| s.controller.stand = i as u8, |s| Some(i64::from(s.controller.stand))) },
    Key { name: "controller.retune", help: "retunes from outside during the run: on takes them over iceoryx2 (mill/<run>/retune, examples/retune.py; --link ipc) at the next tick boundary and adds the law_crc trace column", fmu: false, kind: Kind::Choice { words: &["off", "on"], set: |s, w| s.controller.outside_retunes = w == "on", get: |s| Some(if s.controller.outside_retunes { "on" } else { "off" }) } },
    Key { name: "controller.law_file", help: "a law as data from a TOML file of the controller.lti keys (chooses controller.law = lti)", fmu: false, kind: Kind::LawFile { get: |s| s.controller.lti.file.clone() } },
    Key { name: "controller.schedule", help: "retunes during the run ([[controller.schedule]]): at_s and either law_file (a law file's law replaces the running one) or gain (the running law's gain: c_a, g or controller.lti.gain), at increasing times inside the run; applied at the first tick boundary at or after at_s", fmu: false, kind: Kind::Schedule { get: |s| Some(s.controller.schedule.clone()).filter(|v| !v.is_empty()) } },
    Key { name: "controller.lti.inputs", help: "a law as data: the measurements it reads, in order (y_m, ydd_m_s2, x_m, xdd_m_s2)", fmu: false, kind: Kind::Signals { set: |s, v| s.controller.lti.inputs = v, get: |s| Some(s.controller.lti.inputs.clone()).filter(|v| !v.is_empty()) } },
    Key { name: "controller.lti.a", help: "a law as data: A (n × n), discrete, at sim.control_rate_hz", fmu: false, kind: Kind::Matrix { set: |s, m| s.controller.lti.a = Some(m), get: |s| s.controller.lti.a.clone() } },
    Key { name: "controller.lti.b", help: "a law as data: B (n × len(inputs))", fmu: false, kind: Kind::Matrix { set: |s, m| s.controller.lti.b = Some(m), get: |s| s.controller.lti.b.clone() } },
    Key { name: "controller.lti.c", help: "a law as data: C (1 × n)", fmu: false, kind: Kind::Matrix { set: |s, m| s.controller.lti.c = Some(m), get: |s| s.controller.lti.c.clone() } },
    Key { name: "controller.lti.d", help: "a law as data: D (1 × len(inputs); default zero)", fmu: false, kind: Kind::Matrix { set: |s, m| s.controller.lti.d = Some(m), get: |s| s.controller.lti.d.clone() } },
    Key { name: "controller.lti.sos", help: "a law as data: second-order sections [[b0, b1, b2, a0, a1, a2], …] (scipy's layout, one input), instead of a, b, c, d", fmu: false, kind: Kind::Matrix { set: |s, m| s.controller.lti.sos = Some(m), get: |s| s.controller.lti.sos.clone() } },
    Key { name: "controller.lti.gain", help: "a law as data: scales its output (the force demand is gain · y, N)", fmu: false, kind: real(-1e15, 1e15, |s, x| s.controller.lti.gain = x, |s| Some(s.controller.lti.gain)) },
    Key { name: "controller.lti.dt", help: "a law as data: its sample time, which must be 1 / sim.control_rate_hz", fmu: false, kind: pos(1.0, |s, x| s.controller.lti.dt = Some(x), |s| s.controller.lti.dt) },
    Key { name: "actuator.kind", help: "piezo-assisted damper or hydraulic gap cylinder (sets the defaults below)", fmu: true, kind: Kind::Choice { words: ActuatorKind::WORDS, set: |s, w| s.actuator.kind = word(w), get: |s| Some(s.actuator.kind.as_str()) } },
    Key { name: "actuator.force_limit_n", help: "stall force (piezo 1.5e6, hydraulic 4.8e6)", fmu: true, kind: pos(1e8, |s, x| s.actuator.force_limit_n = Some(x), |s| Some(s.actuator.resolve().force_limit_n)) },
    Key { name: "actuator.bandwidth_hz", help: "corner (piezo 1000) or natural frequency (hydraulic 250)", fmu: true, kind: pos(1e5, |s, x| s.actuator.bandwidth_hz = Some(x), |s| Some(s.actuator.resolve().bandwidth_hz)) },
    Key { name: "actuator.damping_ratio", help: "hydraulic resonance damping (0.5), < 1", fmu: true, kind: open(0.0, 1.0, |s, x| s.actuator.damping_ratio = Some(x), |s| Some(s.actuator.resolve().damping_ratio)) },
    Key { name: "actuator.delay_samples", help: "transport delay (piezo 1, hydraulic 2)", fmu: true, kind: int(0, 64, |s, i| s.actuator.delay_samples = Some(i as u16), |s| Some(i64::from(s.actuator.resolve().delay_samples))) },
    Key { name: "actuator.hold_ticks", help: "ticks the amplifier holds its last command without a fresh frame, then zero force (default 10)", fmu: false, kind: int(0, 1_000_000, |s, i| s.actuator.hold_ticks = i as u32, |s| Some(i64::from(s.actuator.hold_ticks))) },
    Key { name: "sensor.probe_noise_m", help: "displacement probe noise, rms (both axes; default 0.2e-6)", fmu: true, kind: nonneg(1e-3, |s, x| (s.sensor.noise_rms[0], s.sensor.noise_rms[2]) = (x, x), |s| Some(s.sensor.noise_rms[0])) },
    Key { name: "sensor.accel_noise_m_s2", help: "accelerometer noise, rms (both axes; default 0.05)", fmu: true, kind: nonneg(100.0, |s, x| (s.sensor.noise_rms[1], s.sensor.noise_rms[3]) = (x, x), |s| Some(s.sensor.noise_rms[1])) },
    Key { name: "sensor.probe_range_m", help: "vertical probe full scale, ± (default 2.5e-3)", fmu: true, kind: pos(0.1, |s, x| s.sensor.full_scale[0] = x, |s| Some(s.sensor.full_scale[0])) },
    Key { name: "sensor.accel_range_m_s2", help: "vertical accelerometer full scale, ± (default 1000)", fmu: true, kind: pos(1e5, |s, x| s.sensor.full_scale[1] = x, |s| Some(s.sensor.full_scale[1])) },
    Key { name: "sensor.adc_bits", help: "effective ADC resolution", fmu: true, kind: int(8, 24, |s, i| s.sensor.bits = i as u8, |s| Some(i64::from(s.sensor.bits))) },
    Key { name: "link.timeout_s", help: "lockstep: longest wait for an answer (watchdog), and start-up", fmu: false, kind: real(0.01, 3600.0, |s, x| s.link.timeout_s = x, |s| Some(s.link.timeout_s)) },
    Key { name: "link.serial_answer_timeout_s", help: "--link serial: an answer not in within this is a missing frame that tick", fmu: false, kind: real(0.001, 60.0, |s, x| s.link.serial_answer_timeout_s = x, |s| Some(s.link.serial_answer_timeout_s)) },
    Key { name: "link.response_budget", help: "realtime: share of the period an answer may take", fmu: false, kind: pos(1.0, |s, x| s.link.response_budget = x, |s| Some(s.link.response_budget)) },
    Key { name: "link.grace_s", help: "realtime: start-up period whose overruns are counted apart", fmu: false, kind: nonneg(60.0, |s, x| s.link.grace_s = x, |s| Some(s.link.grace_s)) },
    Key { name: "link.max_overruns", help: "realtime: overruns after the grace period that abort the run", fmu: false, kind: int(0, i64::MAX, |s, i| s.link.max_overruns = i as u64, |s| Some(s.link.max_overruns as i64)) },
    Key { name: "link.watchdog_periods", help: "realtime: consecutive overruns that declare the firmware hung", fmu: false, kind: int(1, 1_000_000, |s, i| s.link.watchdog_periods = i as u32, |s| Some(i64::from(s.link.watchdog_periods))) },
    Key { name: "link.telemetry_every", help: "ticks per telemetry sample for outside taps (0: off)", fmu: false, kind: int(0, 1_000_000, |s, i| s.link.telemetry_every = i as u32, |s| Some(i64::from(s.link.telemetry_every))) },
    Key { name: "fault.firmware_delay_us", help: "fault injection: the firmware sleeps this long in every tick (ipc)", fmu: false, kind: int(0, 1_000_000, |s, i| s.fault.firmware_delay_us = i as u32, |s| Some(i64::from(s.fault.firmware_delay_us))) },
    Key { name: "fault.seed", help: "seed of the frame faults (default 1)", fmu: false, kind: int(0, i64::MAX, |s, i| {
        s.fault.sensor.seed = i as u64;
        s.fault.actuator.seed = i as u64 ^ ACTUATOR_SEED_SALT;
    }, |s| Some(s.fault.sensor.seed as i64)) },
    Key { name: "fault.delay_ticks", help: "ticks a delayed frame is late (default 2)", fmu: false, kind: int(1, DELAY_TICKS_MAX as i64, |s, i| (s.fault.sensor.delay_ticks, s.fault.actuator.delay_ticks) = (i as u8, i as u8), |s| Some(i64::from(s.fault.sensor.delay_ticks))) },
    Key { name: "fault.sensor_drop", help: "probability that a sensor frame is lost", fmu: false, kind: probability(|s, x| s.fault.sensor.drop = x, |s| Some(s.fault.sensor.drop)) },
    Key { name: "fault.sensor_delay", help: "probability that a sensor frame is delayed fault.delay_ticks", fmu: false, kind: probability(|s, x| s.fault.sensor.delay = x, |s| Some(s.fault.sensor.delay)) },
    Key { name: "fault.sensor_duplicate", help: "probability that a sensor frame arrives twice", fmu: false, kind: probability(|s, x| s.fault.sensor.duplicate = x, |s| Some(s.fault.sensor.duplicate)) },
    Key { name: "fault.sensor_reorder", help: "probability that a sensor frame arrives after the next", fmu: false, kind: probability(|s, x| s.fault.sensor.reorder = x, |s| Some(s.fault.sensor.reorder)) },
    Key { name: "fault.sensor_corrupt", help: "probability that a sensor frame has a bit flipped", fmu: false, kind: probability(|s, x| s.fault.sensor.corrupt = x, |s| Some(s.fault.sensor.corrupt)) },
    Key { name: "fault.actuator_drop", help: "probability that an actuator frame is lost", fmu: false, kind: probability(|s, x| s.fault.actuator.drop = x, |s| Some(s.fault.actuator.drop)) },
    Key { name: "fault.actuator_delay", help: "probability that an actuator frame is delayed fault.delay_ticks", fmu: false, kind: probability(|s, x| s.fault.actuator.delay = x, |s| Some(s.fault.actuator.delay)) },
    Key { name: "fault.actuator_duplicate", help: "probability that an actuator frame arrives twice", fmu: false, kind: probability(|s, x| s.fault.actuator.duplicate = x, |s| Some(s.fault.actuator.duplicate)) },
    Key { name: "fault.actuator_reorder", help: "probability that an actuator frame arrives after the next", fmu: false, kind: probability(|s, x| s.fault.actuator.reorder = x, |s| Some(s.fault.actuator.reorder)) },
    Key { name: "fault.actuator_corrupt", help: "probability that an actuator frame has a bit flipped", fmu: false, kind: probability(|s, x| s.fault.actuator.corrupt = x, |s| Some(s.fault.actuator.corrupt)) },
    Key { name: "fault.sensor_dropout_at_s", help: "the vertical probe drops out (reads full scale) from this time", fmu: false, kind: nonneg(3600.0, |s, x| {
        let for_s = s.fault.sensor_dropout.map_or(f64::INFINITY, |w| w.for_s);
        s.fault.sensor_dropout = Some(FaultWindow { at_s: x, for_s });
    }, |s| s.fault.sensor_dropout.map(|w| w.at_s)) },
    Key { name: "fault.sensor_dropout_s", help: "for this long (default: to the end)", fmu: false, kind: pos(3600.0, |s, x| {
        let at_s = s.fault.sensor_dropout.map_or(0.0, |w| w.at_s);
        s.fault.sensor_dropout = Some(FaultWindow { at_s, for_s: x });
    }, |s| s.fault.sensor_dropout.map(|w| w.for_s).filter(|x| x.is_finite())) },
    Key { name: "fault.sensor_stuck_at_s", help: "the sensor chain freezes (repeats its last conversion) from this time", fmu: false, kind: nonneg(3600.0, |s, x| {
        let for_s = s.fault.sensor_stuck.map_or(f64::INFINITY, |w| w.for_s);
        s.fault.sensor_stuck = Some(FaultWindow { at_s: x, for_s });
    }, |s| s.fault.sensor_stuck.map(|w| w.at_s)) },
    Key { name: "fault.sensor_stuck_s", help: "for this long (default: to the end)", fmu: false, kind: pos(3600.0, |s, x| {
        let at_s = s.fault.sensor_stuck.map_or(0.0, |w| w.at_s);
        s.fault.sensor_stuck = Some(FaultWindow { at_s, for_s: x });
    }, |s| s.fault.sensor_stuck.map(|w| w.for_s).filter(|x| x.is_finite())) },
    Key { name: "fault.actuator_limit_n", help: "the actuator saturates at this force, below its rating", fmu: false, kind: pos(1e8, |s, x| s.fault.actuator_limit_n = Some(x), |s| s.fault.actuator_limit_n) },
    Key { name: "fault.actuator_fail_at_s", help: "the actuator's amplifier fails (zero force, fault contact open) from this time", fmu: false, kind: nonneg(3600.0, |s, x| s.fault.actuator_fail_at_s = Some(x), |s| s.fault.actuator_fail_at_s) },
    Key { name: "sensor.seed", help: "seed of the sensor noise", fmu: true, kind: int(0, i64::MAX, |s, i| s.sensor.seed = i as u64, |s| Some(s.sensor.seed as i64)) },
    Key { name: "sweep.measure_s", help: "time over which a sweep point's amplitude is measured", fmu: false, kind: pos(10.0, |s, x| s.measure_s = x, |s| Some(s.measure_s)) },
    Key { name: "sweep.axis", help: "axis of a scenario that is a sweep (for regress)", fmu: false, kind: Kind::Choice { words: Axis::WORDS, set: |s, w| {
        let sigmas = s.sweep.take().map(|s| s.1).unwrap_or_default();
        s.sweep = Some((word(w), sigmas));
    }, get: |s| s.sweep.as_ref().map(|s| s.0.as_str()) } },
    Key { name: "sweep.sigma_rad_s", help: "MIN:MAX:N: makes the scenario a detuning sweep (for regress)", fmu: false, kind: Kind::Range { set: |s, sigmas| {
        let axis = s.sweep.as_ref().map_or(Axis::Vertical, |s| s.0);
        s.sweep = Some((axis, sigmas));
    }, get: |s| s.sweep.as_ref().map(|s| s.1.clone()).filter(|v| !v.is_empty()) } },
];

/// Checks `value` against the key's kind and stores it.
pub(super) fn check_and_set(sc: &mut Scenario, spec: &Key, value: &toml::Value) -> Result<(), InputError> {
    let name = spec.name;
    let shown = clip(&value.to_string());
    match spec.kind {
        Kind::Real { min, max, open_min, open_max, set, .. } => {
            let x = match value {
                toml::Value::Float(f) => *f,
                toml::Value::Integer(i) => *i as f64,
                // `NaN`, `Inf`, `infinity`: not TOML's spelling (`nan`,
                // `inf`), but a number all the same, refused by its range
                // as `nan` is, not as "not a number".
                toml::Value::String(w) if w.trim().parse::<f64>().is_ok_and(|x| !x.is_finite()) => {
                    w.trim().parse::<f64>().unwrap_or(f64::NAN)
                }
                _ => return Err(InputError(format!("{name} = {shown}: expected a number"))),
            };
            let lo_ok = if open_min { x > min } else { x >= min };
            let hi_ok = if open_max { x < max } else { x <= max };
            if !x.is_finite() || !lo_ok || !hi_ok {
                return Err(InputError(format!("{name} = {shown}: must be in {}", spec.kind.range())));
            }
            set(sc, x);
        }
        Kind::Integer { min, max, set, .. } => match value {
            toml::Value::Integer(i) if (min..=max).contains(i) => set(sc, *i),
            _ => return Err(InputError(format!("{name} = {shown}: must be an integer in [{min}, {max}]"))),
        },
        Kind::Choice { words, set, .. } => match value {
            toml::Value::String(w) if words.contains(&w.as_str()) => set(sc, w),
            _ => return Err(InputError(format!("{name} = {shown}: must be one of {}", words.join(", ")))),
        },
        Kind::Range { set, .. } => match value {
            toml::Value::String(w) => set(sc, parse_range(w).map_err(|e| InputError(format!("{name}: {e}")))?),
            _ => return Err(InputError(format!("{name} = {shown}: must be a string \"MIN:MAX:N\""))),
        },
        Kind::Matrix { set, .. } => set(sc, matrix(name, value)?),
        Kind::Signals { set, .. } => set(sc, signals(name, value)?),
        Kind::LawFile { .. } => match value {
            toml::Value::String(path) => load_law_file(sc, path)?,
            _ => return Err(InputError(format!("{name} = {shown}: must be a string (a file's path)"))),
        },
        Kind::Schedule { .. } => sc.controller.schedule = schedule(sc, name, value)?,
    }
    Ok(())
}

/// Rows of finite reals (integers taken as reals; a flat array is one row),
/// naming the first bad entry as `KEY[i][j]`.
fn matrix(name: &str, value: &toml::Value) -> Result<Vec<Vec<f64>>, InputError> {
    let expected = || {
        InputError(format!(
            "{name} = {}: must be an array of rows of numbers, e.g. [[1.0, 0.0], [0.0, 1.0]]",
            clip(&value.to_string())
        ))
    };
    let toml::Value::Array(rows) = value else { return Err(expected()) };
    let number = |v: &toml::Value| match v {
        toml::Value::Float(f) => Some(*f),
        toml::Value::Integer(i) => Some(*i as f64),
        _ => None,
    };
    // A flat array of numbers is one row (C or D as [c1, c2, …]).
    if !rows.is_empty() && rows.iter().all(|v| number(v).is_some()) {
        let row: Vec<f64> = rows.iter().filter_map(number).collect();
        if let Some(j) = row.iter().position(|x| !x.is_finite()) {
            return Err(InputError(format!("{name}[{j}] = {}: must be finite", row[j])));
        }
        return Ok(vec![row]);
    }
    let mut out = Vec::with_capacity(rows.len());
    for (i, r) in rows.iter().enumerate() {
        let toml::Value::Array(r) = r else { return Err(expected()) };
        let mut row = Vec::with_capacity(r.len());
        for (j, v) in r.iter().enumerate() {
            match number(v) {
                Some(x) if x.is_finite() => row.push(x),
                Some(x) => return Err(InputError(format!("{name}[{i}][{j}] = {x}: must be finite"))),
                None => {
                    return Err(InputError(format!("{name}[{i}][{j}] = {}: must be a number", clip(&v.to_string()))))
                }
            }
        }
        out.push(row);
    }
    if out.is_empty() {
        return Err(InputError(format!("{name} = []: must hold at least one row")));
    }
    Ok(out)
}

/// A list of measurement words, each at most once.
fn signals(name: &str, value: &toml::Value) -> Result<Vec<Signal>, InputError> {
    let allowed = Signal::WORDS.join(", ");
    let toml::Value::Array(words) = value else {
        return Err(InputError(format!("{name} = {}: must be a list of {allowed}", clip(&value.to_string()))));
    };
    let mut out: Vec<Signal> = Vec::new();
    for w in words {
        let s = w.as_str().and_then(Signal::from_word).ok_or_else(|| {
            InputError(format!("{name}: {} is not a measurement: must be one of {allowed}", clip(&w.to_string())))
        })?;
        if out.contains(&s) {
            return Err(InputError(format!("{name}: {} is named twice", s.as_str())));
        }
        out.push(s);
    }
    if out.is_empty() {
        return Err(InputError(format!("{name} = []: must name at least one of {allowed}")));
    }
    Ok(out)
}

/// The keys a law file may hold: those of `controller.lti`.
const LAW_FILE_KEYS: [&str; 8] = ["inputs", "a", "b", "c", "d", "sos", "gain", "dt"];

/// Reads a law file and makes it the scenario's law: its keys replace
/// every `controller.lti` value set before, and `controller.law` is `lti`.
fn load_law_file(sc: &mut Scenario, path: &str) -> Result<(), InputError> {
    let text = read_bounded(std::path::Path::new(path))
        .map_err(|e| InputError(format!("controller.law_file = {}: {}", clip(path), e.0)))?;
    let table: toml::Table = text.parse().map_err(|e: toml::de::Error| {
        InputError(format!("controller.law_file = {}: invalid TOML: {}", clip(path), e.message().replace('\n', " ")))
    })?;
    sc.controller.lti = LtiSpec { file: Some(path.to_owned()), ..LtiSpec::default() };
    sc.controller.law = LawKind::Lti;
    for (k, v) in &table {
        if !LAW_FILE_KEYS.contains(&k.as_str()) {
            return Err(InputError(format!(
                "{}: unknown key `{}` in a law file (allowed: {})",
                clip(path),
                clip(k),
                LAW_FILE_KEYS.join(", ")
            )));
        }
        let key = format!("controller.lti.{k}");
        let spec = KEYS.iter().find(|x| x.name == key).ok_or_else(|| InputError(format!("{key}: not a key")))?;
        check_and_set(sc, spec, v).map_err(|e| InputError(format!("{}: {}", clip(path), e.0)))?;
    }
    Ok(())
}

/// The entries of `[[controller.schedule]]`, each checked: `at_s` a finite
/// time ≥ 0 and later than the one before, exactly one of `law_file` (read
/// and checked as `controller.law_file` is) and `gain` (finite). That each
/// lies inside the run, and the law each makes, is checked by
/// `design::schedule` once the run's length and rate are known.
fn schedule(sc: &Scenario, name: &str, value: &toml::Value) -> Result<Vec<ScheduleEntry>, InputError> {
    let shape = || {
        InputError(format!(
            "{name} = {}: must be an array of tables [[controller.schedule]] with at_s and law_file or gain",
            clip(&value.to_string())
        ))
    };
    let toml::Value::Array(entries) = value else { return Err(shape()) };
    let mut out: Vec<ScheduleEntry> = Vec::with_capacity(entries.len());
    for (i, e) in entries.iter().enumerate() {
        let at = format!("{name}[{i}]");
        let toml::Value::Table(t) = e else { return Err(shape()) };
        if let Some(k) = t.keys().find(|k| !["at_s", "law_file", "gain"].contains(&k.as_str())) {
            return Err(InputError(format!("{at}: unknown key `{}` (allowed: at_s, law_file, gain)", clip(k))));
        }
        let number = |k: &str| match t.get(k) {
            Some(toml::Value::Float(x)) => Some(Ok(*x)),
            Some(toml::Value::Integer(x)) => Some(Ok(*x as f64)),
            Some(v) => Some(Err(InputError(format!("{at}.{k} = {}: expected a number", clip(&v.to_string()))))),
            None => None,
        };
        let at_s = number("at_s").ok_or_else(|| InputError(format!("{at}: needs at_s (s from the run's start)")))??;
        if !(at_s.is_finite() && at_s >= 0.0) {
            return Err(InputError(format!("{at}.at_s = {at_s}: must be a finite time >= 0")));
        }
        if let Some(prev) = out.last().filter(|p| at_s <= p.at_s) {
            return Err(InputError(format!("{at}.at_s = {at_s}: must be later than the entry before ({})", prev.at_s)));
        }
        let change = match (t.get("law_file"), number("gain")) {
            (Some(toml::Value::String(path)), None) => {
                // The same loading and checks as controller.law_file, on a copy.
                let mut scratch = sc.clone();
                load_law_file(&mut scratch, path).map_err(|e| InputError(format!("{at}: {}", e.0)))?;
                Retune::Law(scratch.controller.lti)
            }
            (Some(v), None) => {
                return Err(InputError(format!(
                    "{at}.law_file = {}: must be a string (a file's path)",
                    clip(&v.to_string())
                )))
            }
            (None, Some(g)) => {
                let g = g?;
                if !g.is_finite() {
                    return Err(InputError(format!("{at}.gain = {g}: must be finite")));
                }
                Retune::Gain(g)
            }
            _ => return Err(InputError(format!("{at}: needs exactly one of law_file and gain"))),
        };
        out.push(ScheduleEntry { at_s, change });
    }
    Ok(out)
}

/// The value of a word that `check_and_set` found in the same table.
fn word<E: Words>(w: &str) -> E {
    E::from_word(w).unwrap_or(E::ALL[0])
}
