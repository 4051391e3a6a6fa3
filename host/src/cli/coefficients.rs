//! `mill-host coefficients`: the equilibrium, the Taylor coefficients of
//! Eq. 27 and the modal constants of Eq. 31.

use super::common::outln;
use super::CliError;
use serde::Serialize;

use shared::coefficients::{A_NAMES, B_NAMES};
use shared::plant::Model;

use super::common::{print_json, Common};
use crate::scenario::Scenario;
use crate::sim;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Machine-readable output.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    common: Common,
}

pub fn main(a: Args) -> Result<(), CliError> {
    let sc = a.common.load()?;
    let model = sim::build_model(&sc.plant)?;
    if a.json {
        print_json(&Summary::new(&sc, &model))?;
    } else {
        print_table(&model, &sc)?;
    }
    Ok(())
}

/// The equilibrium (Eq. 29).
#[derive(Serialize)]
struct Equilibrium {
    x_c0_m: f64,
    y_c0_m: f64,
    neutral_point_m: f64,
    entry_speed_m_s: f64,
    exit_speed_m_s: f64,
    rolling_force_n: f64,
    horizontal_force_n: f64,
    peak_pressure_pa: f64,
}

/// The JSON of `coefficients --json`, also the `coefficients` of a run's summary.
#[derive(Serialize)]
pub struct Summary {
    equilibrium: Equilibrium,
    /// a1..a7 in use (the overrides included).
    a: [f64; 7],
    b: [f64; 7],
    /// a1..a7 as the force model gives them.
    derived_a: [f64; 7],
    derived_b: [f64; 7],
    /// The `force.*` keys the scenario overrides.
    overridden: Vec<String>,
    omega1_rad_s: f64,
    omega2_rad_s: f64,
    alpha1_1_s: f64,
    alpha2_1_s: f64,
    zeta1: f64,
    zeta2: f64,
    xi1: f64,
    eta2: f64,
    film_thickness_m: f64,
    phi_1_s: f64,
    theta_rad: f64,
    mass_kg: f64,
}

impl Summary {
    pub fn new(sc: &Scenario, model: &Model) -> Self {
        let st = model.gap.steady();
        let c = &model.modal;
        Self {
            equilibrium: Equilibrium {
                x_c0_m: st.x_c0_m,
                y_c0_m: st.y_c0_m,
                neutral_point_m: st.neutral_m,
                entry_speed_m_s: st.entry_speed_m_s,
                exit_speed_m_s: st.exit_speed_m_s,
                rolling_force_n: st.forces.y_n,
                horizontal_force_n: st.forces.x_n,
                peak_pressure_pa: st.peak_pressure_pa,
            },
            a: model.coefficients.a,
            b: model.coefficients.b,
            derived_a: model.derived.a,
            derived_b: model.derived.b,
            overridden: overridden(sc),
            omega1_rad_s: c.omega1_rad_s,
            omega2_rad_s: c.omega2_rad_s,
            alpha1_1_s: c.alpha1_1_s,
            alpha2_1_s: c.alpha2_1_s,
            zeta1: c.alpha1_1_s / (2.0 * c.omega1_rad_s),
            zeta2: c.alpha2_1_s / (2.0 * c.omega2_rad_s),
            xi1: c.xi1,
            eta2: c.eta2,
            film_thickness_m: st.film_m,
            phi_1_s: model.film().phi_1_s,
            theta_rad: model.film().theta_rad,
            mass_kg: model.mill.mass_kg,
        }
    }
}

/// The `force.*` keys the scenario overrides.
fn overridden(sc: &Scenario) -> Vec<String> {
    let o = &sc.plant.overrides;
    A_NAMES
        .iter()
        .zip(o.a.iter())
        .chain(B_NAMES.iter().zip(o.b.iter()))
        .filter(|(_, v)| v.is_some())
        .map(|(n, _)| format!("force.{n}"))
        .collect()
}

fn print_table(model: &Model, sc: &Scenario) -> Result<(), CliError> {
    let st = model.gap.steady();
    let c = &model.modal;
    let over = overridden(sc);
    outln!("Equilibrium (Eq. 29)")?;
    outln!("  rolling force Q_y      {:>12.4e} N", st.forces.y_n)?;
    outln!("  horizontal force Q_x   {:>12.4e} N", st.forces.x_n)?;
    outln!("  y_c0, x_c0             {:>12.4e} m, {:.4e} m", st.y_c0_m, st.x_c0_m)?;
    outln!("  neutral point ξn       {:>12.4e} m", st.neutral_m)?;
    outln!("  entry, exit speed      {:>12.4} m/s, {:.4} m/s", st.entry_speed_m_s, st.exit_speed_m_s)?;
    outln!("  film z_c*, φ           {:>12.4e} m, {:.4e} 1/s", st.film_m, model.film().phi_1_s)?;
    outln!("Coefficients (Eq. 27; F = -Q)")?;
    for (i, name) in A_NAMES.iter().chain(B_NAMES.iter()).enumerate() {
        let (used, derived) = if i < 7 {
            (model.coefficients.a[i], model.derived.a[i])
        } else {
            (model.coefficients.b[i - 7], model.derived.b[i - 7])
        };
        let mark = if over.iter().any(|o| o.ends_with(name)) {
            format!("  (override; derived {derived:.4e})")
        } else {
            String::new()
        };
        outln!("  {name}  {used:>12.4e}{mark}")?;
    }
    outln!("Modal (Eq. 31, per unit mass)")?;
    outln!("  ω1, ω2  {:.2} rad/s, {:.2} rad/s", c.omega1_rad_s, c.omega2_rad_s)?;
    outln!("  α1, α2  {:.4} 1/s, {:.4} 1/s", c.alpha1_1_s, c.alpha2_1_s)?;
    outln!("  ξ1, η2  {:.4e}, {:.4e} 1/(m²s²)", c.xi1, c.eta2)?;
    Ok(())
}
