//! The plant as an FMI 2.0 (or 3.0: `--fmi 3`) co-simulation slave
//! (`mill-host fmu`, `docs/fmu.md`): its variables, their values, the model description, and
//! the slave itself ([`Stand`]) in safe Rust. The C functions of the
//! standard are a thin layer over [`Stand`] in the `mill-fmu` crate
//! (`host/fmu/`), built as `mill_stand.so`.
//!
//! One table of variables ([`variables`]): the inputs and outputs here, the
//! parameters from the scenario key table ([`crate::scenario::KEYS`]) — the
//! keys it marks [`Key::fmu`], read back through their getters ([`read`])
//! and applied through [`Scenario::apply`], so an FMU parameter has the
//! range, the unit and the validation of its `--set`.

mod description;
mod stand;

pub use description::{guid, model_description, model_description_3, unit_of, TIME_VR};
pub use stand::{Failure, Phase, Saved, Stand};

use std::sync::OnceLock;

use crate::scenario::{Key, Kind, Scenario, KEYS};

/// The model identifier: the shared library is `binaries/linux64/mill_stand.so`
/// (FMI 3.0: `binaries/x86_64-linux/mill_stand.so`).
pub const MODEL_IDENTIFIER: &str = "mill_stand";

/// The model name in the description.
pub const MODEL_NAME: &str = "MillStand";

/// Where a variable's value lives.
#[derive(Clone, Copy, Debug)]
pub enum Role {
    /// An input of the slave, held over a communication step.
    Input(Input),
    /// An output at each communication point.
    Output(Output),
    /// A scenario key, set before the initialization ends.
    Parameter(&'static Key),
}

/// The inputs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Input {
    /// Actuator force along x (N).
    UxN,
    /// Actuator force along y (N).
    UyN,
    /// Extra disturbance force along x (N), added to the actuator's.
    DxN,
    /// Extra disturbance force along y (N).
    DyN,
    /// The amplifier's commanded force along y (N), through the actuator
    /// model ([`shared::devices::ActuatorModel`]) and added to `u_y_n`.
    UCmdYN,
}

/// The outputs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Output {
    /// x.
    X,
    /// y.
    Y,
    /// z (film).
    Z,
    /// ẋ.
    Xdot,
    /// ẏ.
    Ydot,
    /// ż.
    Zdot,
    /// ẍ with the last step's force.
    Xddot,
    /// ÿ with the last step's force.
    Yddot,
    /// Horizontal probe through the ADC.
    XMeas,
    /// Vertical probe through the ADC.
    YMeas,
    /// Horizontal accelerometer through the ADC.
    XddMeas,
    /// Vertical accelerometer through the ADC.
    YddMeas,
    /// Q_y.
    RollingForce,
    /// Q_x.
    HorizontalForce,
    /// The actuator model's force along y over the last communication step
    /// (the mean of its control periods).
    ActuatorForceY,
}

/// FMI type of a variable.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Type {
    /// fmi2Real.
    Real,
    /// fmi2Integer.
    Integer,
    /// An enumeration (accessed as fmi2Integer, items from 1) of these words.
    Enumeration(&'static [&'static str]),
}

/// One variable of the FMU.
#[derive(Clone, Debug)]
pub struct Variable {
    /// The value reference.
    pub vr: u32,
    /// Name (a scenario key for the parameters).
    pub name: &'static str,
    /// What it is.
    pub role: Role,
    /// FMI type.
    pub ty: Type,
    /// One line of description.
    pub help: String,
}

const INPUTS: [(Input, &str, &str); 5] = [
    (Input::UxN, "u_x_n", "actuator force along x_c (N), held over the communication step"),
    (
        Input::UyN,
        "u_y_n",
        "force along y_c (N, opening the gap) applied directly, held over the communication step; added to the actuator model's force from u_cmd_y_n",
    ),
    (
        Input::DxN,
        "disturbance_x_n",
        "external force along x_c (N) added to u_x_n (beside the harmonic disturbance.p1_n)",
    ),
    (
        Input::DyN,
        "disturbance_y_n",
        "external force along y_c (N) added to u_y_n (beside the harmonic disturbance.p2_n)",
    ),
    (
        Input::UCmdYN,
        "u_cmd_y_n",
        "the amplifier's commanded force along y_c (N, the trace's u_cmd_n), held over the communication step: through the actuator model (actuator.*: delay line, dynamics, force limit) each control period, added to u_y_n",
    ),
];

const OUTPUTS: [(Output, &str, &str); 15] = [
    (Output::X, "x_m", "horizontal roll displacement x_c from the equilibrium"),
    (Output::Y, "y_m", "vertical roll displacement y_c from the equilibrium"),
    (Output::Z, "z_m", "entry film thickness z_c (absolute)"),
    (Output::Xdot, "xdot_m_s", "horizontal velocity"),
    (Output::Ydot, "ydot_m_s", "vertical velocity"),
    (Output::Zdot, "zdot_m_s", "film rate (Eq. 10)"),
    (Output::Xddot, "xddot_m_s2", "horizontal acceleration with the last step's force (what the accelerometer sees)"),
    (Output::Yddot, "yddot_m_s2", "vertical acceleration with the last step's force (what the accelerometer sees)"),
    (Output::XMeas, "x_meas_m", "horizontal probe through the sensor model (noise, ADC codes back to SI)"),
    (Output::YMeas, "y_meas_m", "vertical probe through the sensor model (noise, ADC codes back to SI)"),
    (Output::XddMeas, "xdd_meas_m_s2", "horizontal accelerometer through the sensor model"),
    (Output::YddMeas, "ydd_meas_m_s2", "vertical accelerometer through the sensor model"),
    (
        Output::RollingForce,
        "rolling_force_n",
        "vertical force of the strip on the roll Q_y (Taylor model in reduced fidelity)",
    ),
    (
        Output::HorizontalForce,
        "horizontal_force_n",
        "horizontal force of the strip on the roll Q_x (Taylor model in reduced fidelity)",
    ),
    (
        Output::ActuatorForceY,
        "actuator_force_y_n",
        "force of the actuator model along y_c from u_cmd_y_n, the mean over the last communication step (the trace's u_y_n; u_y_n the input not included)",
    ),
];

/// A parameter's value as the FMU holds it.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Value {
    /// A real.
    Real(f64),
    /// An integer.
    Integer(i64),
    /// The index of a word of a choice.
    Word(u32),
}

impl Value {
    /// As a TOML value for [`Scenario::apply`].
    pub fn to_toml(self, key: &Key) -> toml::Value {
        match (self, key.kind) {
            (Value::Real(x), _) => toml::Value::Float(x),
            (Value::Integer(i), _) => toml::Value::Integer(i),
            (Value::Word(w), Kind::Choice { words, .. }) => {
                toml::Value::String(words.get(w as usize).copied().unwrap_or("?").to_owned())
            }
            (Value::Word(_), _) => toml::Value::String("?".into()),
        }
    }
}

/// The value of a parameter key in a scenario, read through the key
/// table's getter; `None` for a key that is not a parameter of the FMU
/// ([`Key::fmu`]) or that has no value.
pub fn read(sc: &Scenario, key: &Key) -> Option<Value> {
    if !key.fmu {
        return None;
    }
    Some(match key.kind {
        Kind::Real { get, .. } => Value::Real(get(sc)?),
        Kind::Integer { get, .. } => Value::Integer(get(sc)?),
        Kind::Choice { words, get, .. } => {
            let word = get(sc)?;
            Value::Word(words.iter().position(|w| *w == word)? as u32)
        }
        Kind::Range { .. }
        | Kind::Matrix { .. }
        | Kind::Signals { .. }
        | Kind::LawFile { .. }
        | Kind::Schedule { .. } => return None,
    })
}

/// Whether a key of the table is a parameter of the FMU ([`Key::fmu`]).
pub fn is_parameter(key: &Key) -> bool {
    key.fmu
}

/// Every variable, value references from 1: the inputs, the outputs, then
/// the parameters in the key table's order.
pub fn variables() -> &'static [Variable] {
    static TABLE: OnceLock<Vec<Variable>> = OnceLock::new();
    TABLE.get_or_init(|| {
        let mut v = Vec::new();
        for (input, name, help) in INPUTS {
            v.push(Variable { vr: 0, name, role: Role::Input(input), ty: Type::Real, help: help.into() });
        }
        for (output, name, help) in OUTPUTS {
            v.push(Variable { vr: 0, name, role: Role::Output(output), ty: Type::Real, help: help.into() });
        }
        for key in KEYS.iter().filter(|k| is_parameter(k)) {
            let ty = match key.kind {
                Kind::Integer { .. } => Type::Integer,
                Kind::Choice { words, .. } => Type::Enumeration(words),
                _ => Type::Real,
            };
            let help = format!("{} (scenario key; {})", key.help, key.kind.range());
            v.push(Variable { vr: 0, name: key.name, role: Role::Parameter(key), ty, help });
        }
        for (i, var) in v.iter_mut().enumerate() {
            var.vr = i as u32 + 1;
        }
        v
    })
}

/// The variable of a value reference.
pub fn variable(vr: u32) -> Option<&'static Variable> {
    let i = usize::try_from(vr).ok()?.checked_sub(1)?;
    variables().get(i)
}

/// The variable of a name.
pub fn by_name(name: &str) -> Option<&'static Variable> {
    variables().iter().find(|v| v.name == name)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every parameter key is readable, and reading gives back
    /// what the key's setter stored: the getter cannot drift from the table.
    #[test]
    fn read_is_the_inverse_of_the_setters() {
        let mut n = 0;
        for key in KEYS.iter().filter(|k| is_parameter(k)) {
            let value = match key.kind {
                Kind::Real { min, max, .. } => Value::Real(min + 0.3141 * (max - min)),
                Kind::Integer { min, max, .. } => Value::Integer((min + 5).min(max)),
                Kind::Choice { words, .. } => Value::Word(words.len() as u32 - 1),
                Kind::Range { .. }
                | Kind::Matrix { .. }
                | Kind::Signals { .. }
                | Kind::LawFile { .. }
                | Kind::Schedule { .. } => {
                    panic!("{}: not a parameter", key.name)
                }
            };
            let mut sc = Scenario::default();
            sc.apply(key.name, &value.to_toml(key)).unwrap();
            assert_eq!(read(&sc, key), Some(value), "{}", key.name);
            n += 1;
        }
        assert_eq!(n, variables().iter().filter(|v| matches!(v.role, Role::Parameter(_))).count());
        assert!(n >= 25, "{n} parameters");
    }

    #[test]
    fn value_references_are_unique_and_names_too() {
        let vars = variables();
        for (i, v) in vars.iter().enumerate() {
            assert_eq!(variable(v.vr).map(|x| x.name), Some(v.name));
            assert!(vars[..i].iter().all(|w| w.name != v.name), "{} twice", v.name);
        }
        assert!(variable(0).is_none() && variable(vars.len() as u32 + 1).is_none());
    }
}
