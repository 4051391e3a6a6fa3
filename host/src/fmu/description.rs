//! `modelDescription.xml` from the variable table: FMI 2.0 or 3.0, co-simulation,
//! structured names (the scenario keys), units from the keys' suffixes,
//! ranges from the key table, start values from the scenario baked in.

use std::fmt::Write;

use sha2::{Digest, Sha256};

use super::{read, variables, Role, Type, Value, MODEL_IDENTIFIER, MODEL_NAME};
use crate::scenario::{InputError, Key, Kind, Scenario};

/// Units by name suffix, longest first; with their SI base-unit exponents
/// (kg, m, s, rad) for `UnitDefinitions`.
const UNITS: [(&str, &str, [i8; 4]); 13] = [
    ("_n_s_m", "N.s/m", [1, 0, -1, 0]),
    ("_1_pa", "1/Pa", [-1, 1, 2, 0]),
    ("_pa_s", "Pa.s", [1, -1, -1, 0]),
    ("_rad_s", "rad/s", [0, 0, -1, 1]),
    ("_m_s2", "m/s2", [0, 1, -2, 0]),
    ("_m_s", "m/s", [0, 1, -1, 0]),
    ("_n_m", "N/m", [1, 0, -2, 0]),
    ("_pa", "Pa", [1, -1, -2, 0]),
    ("_kg", "kg", [1, 0, 0, 0]),
    ("_hz", "Hz", [0, 0, -1, 0]),
    ("_n", "N", [1, 1, -2, 0]),
    ("_m", "m", [0, 1, 0, 0]),
    ("_s", "s", [0, 0, 1, 0]),
];

/// The unit of a variable from its name's suffix (the keys' convention).
pub fn unit_of(name: &str) -> Option<&'static str> {
    UNITS.iter().find(|(suffix, _, _)| name.ends_with(suffix)).map(|u| u.1)
}

/// A GUID (8-4-4-4-12 hex) from the bytes that make the FMU what it is.
pub fn guid(content: &[u8]) -> String {
    let h = Sha256::digest(content);
    let x: String = h[..16].iter().map(|b| format!("{b:02x}")).collect();
    format!("{{{}-{}-{}-{}-{}}}", &x[..8], &x[8..12], &x[12..16], &x[16..20], &x[20..32])
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// FMI's Integer is 32-bit.
fn i32_bound(x: i64) -> i64 {
    x.clamp(i64::from(i32::MIN), i64::from(i32::MAX))
}

/// A parameter's range and start value as both FMI versions write them.
enum Start {
    Real {
        min: f64,
        max: f64,
        s: f64,
    },
    /// FMI's integers are 32-bit: the range clamped to them.
    Integer {
        min: i64,
        max: i64,
        s: i64,
    },
    /// An enumeration's item, counted from 1.
    Item(u32),
}

/// The start value of the parameter `key` in `sc`, with its range.
fn start(sc: &Scenario, key: &Key) -> Result<Start, InputError> {
    let value = read(sc, key).ok_or_else(|| InputError(format!("{}: no value", key.name)))?;
    match (key.kind, value) {
        (Kind::Real { min, max, .. }, Value::Real(s)) => Ok(Start::Real { min, max, s }),
        (Kind::Integer { min, max, .. }, Value::Integer(s)) => {
            if s != i32_bound(s) {
                return Err(InputError(format!(
                    "{} = {s}: an FMU parameter is a 32-bit integer (at most {})",
                    key.name,
                    i32::MAX
                )));
            }
            Ok(Start::Integer { min: i32_bound(min), max: i32_bound(max), s })
        }
        (Kind::Choice { .. }, Value::Word(i)) => Ok(Start::Item(i + 1)),
        _ => Err(InputError(format!("{}: no FMI type", key.name))),
    }
}

/// The model description of the scenario `sc` (its parameters' start values).
pub fn model_description(sc: &Scenario, guid: &str) -> Result<String, InputError> {
    let period = 1.0 / sc.plant.control_rate_hz;
    let mut x = String::new();
    let w = &mut x;
    // Writing to a String cannot fail.
    let _ = writeln!(w, r#"<?xml version="1.0" encoding="UTF-8"?>"#);
    let _ = writeln!(
        w,
        r#"<fmiModelDescription fmiVersion="2.0" modelName="{MODEL_NAME}" guid="{guid}" description="Rolling-mill stand of the 1780 mill (Hou, Xu &amp; Shi 2021): coupled vertical-horizontal roll vibration with the mixed-lubrication film; sensor model of the mill-host board" generationTool="mill-host {} (host::fmu)" version="{}" variableNamingConvention="structured" numberOfEventIndicators="0">"#,
        env!("CARGO_PKG_VERSION"),
        env!("CARGO_PKG_VERSION")
    );
    let _ = writeln!(
        w,
        r#"  <CoSimulation modelIdentifier="{MODEL_IDENTIFIER}" needsExecutionTool="false" canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" maxOutputDerivativeOrder="0" canRunAsynchronuously="false" canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="false"/>"#
    );
    unit_definitions(w);
    type_definitions(w, ("<SimpleType name=\"{}\"><Enumeration>", "</Enumeration></SimpleType>"));
    log_categories(w, "fmi2SetDebugLogging");
    let _ = writeln!(w, r#"  <DefaultExperiment startTime="0" stopTime="{:?}" stepSize="{period:?}"/>"#, sc.duration_s);
    let _ = writeln!(w, "  <ModelVariables>");
    let mut outputs = Vec::new();
    for (index, v) in variables().iter().enumerate() {
        let name = esc(v.name);
        let help = esc(&v.help);
        let unit = unit_of(v.name).map(|u| format!(r#" unit="{u}""#)).unwrap_or_default();
        let vr = v.vr;
        match v.role {
            Role::Input(_) => {
                let _ = writeln!(
                    w,
                    r#"    <ScalarVariable name="{name}" valueReference="{vr}" description="{help}" causality="input" variability="continuous"><Real{unit} start="0"/></ScalarVariable>"#
                );
            }
            Role::Output(_) => {
                outputs.push(index + 1);
                let _ = writeln!(
                    w,
                    r#"    <ScalarVariable name="{name}" valueReference="{vr}" description="{help}" causality="output" variability="continuous" initial="calculated"><Real{unit}/></ScalarVariable>"#
                );
            }
            Role::Parameter(key) => {
                let element = match start(sc, key)? {
                    Start::Real { min, max, s } => {
                        format!(r#"<Real{unit} min="{min:?}" max="{max:?}" start="{s:?}"/>"#)
                    }
                    Start::Integer { min, max, s } => format!(r#"<Integer min="{min}" max="{max}" start="{s}"/>"#),
                    Start::Item(i) => format!(r#"<Enumeration declaredType="{name}" start="{i}"/>"#),
                };
                let _ = writeln!(
                    w,
                    r#"    <ScalarVariable name="{name}" valueReference="{vr}" description="{help}" causality="parameter" variability="fixed" initial="exact">{element}</ScalarVariable>"#
                );
            }
        }
    }
    let _ = writeln!(w, "  </ModelVariables>");
    let _ = writeln!(w, "  <ModelStructure>");
    // Outputs at a communication point depend on the inputs of the steps
    // before, never on the current ones: no direct feedthrough.
    let _ = writeln!(w, "    <Outputs>");
    for i in &outputs {
        let _ = writeln!(w, r#"      <Unknown index="{i}" dependencies=""/>"#);
    }
    let _ = writeln!(w, "    </Outputs>");
    let _ = writeln!(w, "    <InitialUnknowns>");
    for i in &outputs {
        let _ = writeln!(w, r#"      <Unknown index="{i}"/>"#);
    }
    let _ = writeln!(w, "    </InitialUnknowns>");
    let _ = writeln!(w, "  </ModelStructure>");
    let _ = writeln!(w, "</fmiModelDescription>");
    Ok(x)
}

/// The value reference of the FMI 3.0 description's independent variable
/// `time` (not in [`variables`]: the 2.0 description has none).
pub const TIME_VR: u32 = 0;

/// The FMI 3.0 model description of the scenario `sc`: the same variables,
/// value references, units, ranges and start values as
/// [`model_description`], in the 3.0 schema (`Float64`, `Int32`,
/// `Enumeration` of an `EnumerationType`, accessed as Int64;
/// `instantiationToken` for the GUID; `ModelStructure` by value reference).
pub fn model_description_3(sc: &Scenario, token: &str) -> Result<String, InputError> {
    let period = 1.0 / sc.plant.control_rate_hz;
    let mut x = String::new();
    let w = &mut x;
    // Writing to a String cannot fail.
    let _ = writeln!(w, r#"<?xml version="1.0" encoding="UTF-8"?>"#);
    let _ = writeln!(
        w,
        r#"<fmiModelDescription fmiVersion="3.0" modelName="{MODEL_NAME}" instantiationToken="{token}" description="Rolling-mill stand of the 1780 mill (Hou, Xu &amp; Shi 2021): coupled vertical-horizontal roll vibration with the mixed-lubrication film; sensor model of the mill-host board" generationTool="mill-host {} (host::fmu)" version="{}" variableNamingConvention="structured">"#,
        env!("CARGO_PKG_VERSION"),
        env!("CARGO_PKG_VERSION")
    );
    let _ = writeln!(
        w,
        r#"  <CoSimulation modelIdentifier="{MODEL_IDENTIFIER}" needsExecutionTool="false" canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUState="true" canSerializeFMUState="true" providesDirectionalDerivatives="false" providesAdjointDerivatives="false" canHandleVariableCommunicationStepSize="true" maxOutputDerivativeOrder="0" providesIntermediateUpdate="false" mightReturnEarlyFromDoStep="false" hasEventMode="false"/>"#
    );
    unit_definitions(w);
    type_definitions(w, ("<EnumerationType name=\"{}\">", "</EnumerationType>"));
    log_categories(w, "fmi3SetDebugLogging");
    let _ = writeln!(w, r#"  <DefaultExperiment startTime="0" stopTime="{:?}" stepSize="{period:?}"/>"#, sc.duration_s);
    let _ = writeln!(w, "  <ModelVariables>");
    // FMI 3.0 asks for the independent variable; value reference 0 is free
    // (the table's start from 1), fmi3GetFloat64 gives the slave's time.
    let _ = writeln!(
        w,
        r#"    <Float64 name="time" valueReference="{TIME_VR}" description="simulation time" causality="independent" variability="continuous" unit="s"/>"#
    );
    let mut outputs = Vec::new();
    for v in variables() {
        let name = esc(v.name);
        let help = esc(&v.help);
        let unit = unit_of(v.name).map(|u| format!(r#" unit="{u}""#)).unwrap_or_default();
        let vr = v.vr;
        let head = format!(r#"name="{name}" valueReference="{vr}" description="{help}""#);
        match v.role {
            Role::Input(_) => {
                let _ =
                    writeln!(w, r#"    <Float64 {head} causality="input" variability="continuous"{unit} start="0"/>"#);
            }
            Role::Output(_) => {
                outputs.push(vr);
                let _ = writeln!(
                    w,
                    r#"    <Float64 {head} causality="output" variability="continuous" initial="calculated"{unit}/>"#
                );
            }
            Role::Parameter(key) => {
                let p = r#"causality="parameter" variability="fixed" initial="exact""#;
                let element = match start(sc, key)? {
                    Start::Real { min, max, s } => {
                        format!(r#"<Float64 {head} {p}{unit} min="{min:?}" max="{max:?}" start="{s:?}"/>"#)
                    }
                    Start::Integer { min, max, s } => {
                        format!(r#"<Int32 {head} {p} min="{min}" max="{max}" start="{s}"/>"#)
                    }
                    Start::Item(i) => format!(r#"<Enumeration {head} {p} declaredType="{name}" start="{i}"/>"#),
                };
                let _ = writeln!(w, "    {element}");
            }
        }
    }
    let _ = writeln!(w, "  </ModelVariables>");
    // As in 2.0: no output depends on the current step's inputs.
    let _ = writeln!(w, "  <ModelStructure>");
    for vr in &outputs {
        let _ = writeln!(w, r#"    <Output valueReference="{vr}" dependencies=""/>"#);
    }
    for vr in &outputs {
        let _ = writeln!(w, r#"    <InitialUnknown valueReference="{vr}"/>"#);
    }
    let _ = writeln!(w, "  </ModelStructure>");
    let _ = writeln!(w, "</fmiModelDescription>");
    Ok(x)
}

/// `<TypeDefinitions>`: one enumeration type per distinct word list, its
/// items from 1; `tags` open (with `{}` for the name) and close a type as
/// the FMI version spells it.
fn type_definitions(w: &mut String, tags: (&str, &str)) {
    let _ = writeln!(w, "  <TypeDefinitions>");
    let mut enums: Vec<&'static [&'static str]> = Vec::new();
    for v in variables() {
        if let Type::Enumeration(words) = v.ty {
            if !enums.contains(&words) {
                enums.push(words);
                let _ = writeln!(w, "    {}", tags.0.replace("{}", &esc(v.name)));
                for (i, word) in words.iter().enumerate() {
                    let _ = writeln!(w, r#"      <Item name="{}" value="{}"/>"#, esc(word), i + 1);
                }
                let _ = writeln!(w, "    {}", tags.1);
            }
        }
    }
    let _ = writeln!(w, "  </TypeDefinitions>");
}

/// `<UnitDefinitions>`, the same in both versions.
fn unit_definitions(w: &mut String) {
    let _ = writeln!(w, "  <UnitDefinitions>");
    for (_, name, [kg, m, s, rad]) in UNITS {
        let mut base = String::new();
        for (n, e) in [("kg", kg), ("m", m), ("s", s), ("rad", rad)] {
            if e != 0 {
                let _ = write!(base, r#" {n}="{e}""#);
            }
        }
        let _ = writeln!(w, r#"    <Unit name="{}"><BaseUnit{base}/></Unit>"#, esc(name));
    }
    let _ = writeln!(w, "  </UnitDefinitions>");
}

/// `<LogCategories>`; `set_debug_logging` names the call that turns on `logAll`.
fn log_categories(w: &mut String, set_debug_logging: &str) {
    let _ = writeln!(w, "  <LogCategories>");
    let _ = writeln!(
        w,
        r#"    <Category name="logStatusError" description="calls refused and failures, with the reason"/>"#
    );
    let _ = writeln!(w, r#"    <Category name="logAll" description="every call ({set_debug_logging})"/>"#);
    let _ = writeln!(w, "  </LogCategories>");
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn units_follow_the_suffixes() {
        assert_eq!(unit_of("mill.c2_n_s_m"), Some("N.s/m"));
        assert_eq!(unit_of("mill.k2_n_m"), Some("N/m"));
        assert_eq!(unit_of("mill.roll_speed_m_s"), Some("m/s"));
        assert_eq!(unit_of("ydd_meas_m_s2"), Some("m/s2"));
        assert_eq!(unit_of("lubrication.viscosity_pa_s"), Some("Pa.s"));
        assert_eq!(unit_of("u_y_n"), Some("N"));
        assert_eq!(unit_of("lubrication.contact_ratio"), None);
    }

    #[test]
    fn the_description_names_every_variable_once() {
        let sc = Scenario::default();
        let xml = model_description(&sc, &guid(b"x")).unwrap();
        for v in variables() {
            assert_eq!(xml.matches(&format!(r#"name="{}" valueReference="{}""#, v.name, v.vr)).count(), 1);
        }
        assert!(xml.contains(r#"stepSize="0.0001""#), "{xml}");
        let big = Scenario::load(None, &["sensor.seed=4294967296".into()]).unwrap();
        assert!(model_description(&big, "g").unwrap_err().0.contains("32-bit"));
        let xml3 = model_description_3(&sc, &guid(b"x")).unwrap();
        for v in variables() {
            assert_eq!(xml3.matches(&format!(r#"name="{}" valueReference="{}""#, v.name, v.vr)).count(), 1);
        }
        assert!(xml3.contains(r#"fmiVersion="3.0""#) && xml3.contains(r#"stepSize="0.0001""#), "{xml3}");
        assert!(model_description_3(&big, "g").unwrap_err().0.contains("32-bit"));
    }
}
