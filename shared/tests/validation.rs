//! The model against independent references: fine-step solutions, the
//! multiple-scales result (Eq. 43), the paper's qualitative conclusions, and
//! the full slab model against its Taylor truncation.

use shared::coefficients::ModalConstants;
use shared::force::ForceError;
use shared::plant::{Fidelity, Model, Plant, PlantErrorKind, PlantSpec, State};
use shared::resonance::PrimaryResonance;

fn spec() -> PlantSpec {
    let mut s = PlantSpec::default();
    s.disturbance.p2_n = 7.7e5;
    s
}

fn run(spec: &PlantSpec, periods: u64) -> State {
    let mut p = Plant::new(spec).unwrap();
    for _ in 0..periods {
        p.step([0.0, 0.0]).unwrap();
    }
    *p.state()
}

/// Steady half peak-to-peak of y over the last `measure_s`, after `settle_s`.
fn steady_amplitude(spec: &PlantSpec, settle_s: f64, measure_s: f64) -> f64 {
    let mut p = Plant::new(spec).unwrap();
    let rate = spec.control_rate_hz;
    let (settle, measure) = ((settle_s * rate) as u64, (measure_s * rate) as u64);
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for k in 0..settle + measure {
        p.step([0.0, 0.0]).unwrap();
        if k >= settle {
            lo = lo.min(p.state().y_m);
            hi = hi.max(p.state().y_m);
        }
    }
    0.5 * (hi - lo)
}

fn vertical(model: &Model, p2_n: f64) -> PrimaryResonance {
    let c: &ModalConstants = &model.modal;
    PrimaryResonance {
        alpha_1_s: c.alpha2_1_s,
        omega_rad_s: c.omega2_rad_s,
        cubic_1_m2_s2: c.eta2,
        forcing_m_s2: p2_n / model.mill.mass_kg,
    }
}

fn model(spec: &PlantSpec) -> Model {
    *Plant::new(spec).unwrap().model()
}

/// Mechanics: classical RK4 inside ETDRK4, so the error falls as h⁴. The
/// film, driven by ẋ through Eq. 10, is integrated by its exponential: its
/// error falls at least as h³ (measured 3.1 → 3.4 as h shrinks: the stiff
/// order of Cox–Matthews ETDRK4 approaches 4 once φh is no longer large).
#[test]
fn integrator_converges_at_fourth_order_against_a_fine_step_reference() {
    let mut s = spec();
    s.overrides.b[6] = Some(1.87e16);
    s.disturbance.p1_n = 2e5;
    s.initial_m = [2e-5, 3e-4];
    s.control_rate_hz = 5_000.0;
    let periods = 100; // 20 ms: several vertical and horizontal periods
    s.substeps = 512;
    let reference = run(&s, periods);
    let mut errors = Vec::new();
    for substeps in [1, 2, 4, 8] {
        s.substeps = substeps;
        let got = run(&s, periods);
        errors.push((
            (got.y_m - reference.y_m).abs(),
            (got.x_m - reference.x_m).abs(),
            (got.film_m - reference.film_m).abs(),
        ));
    }
    let order = |a: f64, b: f64| (a / b).log2();
    for (i, w) in errors.windows(2).enumerate() {
        let (y, x, z) = (order(w[0].0, w[1].0), order(w[0].1, w[1].1), order(w[0].2, w[1].2));
        eprintln!("observed orders: y {y:.2}, x {x:.2}, film {z:.2}");
        assert!(y > 3.6, "vertical order {y}");
        // x is a linear oscillator of its own (a_i = 0 with the parabola's
        // slope): its end-point error is 6e-13 m at the coarsest step, near a
        // sign change of the free and forced parts (measured 2.57, 3.60, 3.84),
        // so its order is judged on the finer pairs.
        if i > 0 {
            assert!(x > 3.4, "horizontal order {x}");
        }
        assert!(z > 2.9, "film order {z}");
    }
}

/// φh = 265 at 1 kHz and 26.5 at 10 kHz with one sub-step: explicit methods
/// blow up (RK4 needs φh < 2.79); the exact film stays on the fine solution.
#[test]
fn stiff_film_is_stable_at_1_and_10_khz() {
    for rate in [1_000.0, 10_000.0] {
        let mut s = spec();
        s.disturbance.p1_n = 5e5;
        s.disturbance.p2_n = 0.0;
        s.control_rate_hz = rate;
        s.substeps = 1;
        let periods = (0.05 * rate) as u64;
        let coarse = run(&s, periods);
        s.substeps = 1000;
        let fine = run(&s, periods);
        let film_steady = model(&s).gap.steady().film_m;
        assert!(coarse.film_m > 0.0);
        let rel = (coarse.film_m - fine.film_m).abs() / film_steady;
        assert!(rel < 1e-3, "{rate} Hz: film error {rel:e}");
    }
}

/// Weak nonlinearity (derived b7 ≈ 7e13, 70 µm peak): Eq. 43 and the time
/// domain agree within 1 % across the resonance.
#[test]
fn time_domain_matches_eq43_where_the_nonlinearity_is_weak() {
    let mut s = spec();
    s.disturbance.p2_n = 7.7e4;
    let m = model(&s);
    let r = vertical(&m, s.disturbance.p2_n);
    for sigma in [-15.0, -5.0, 0.0, 3.0, 10.0] {
        s.disturbance.sigma2_rad_s = sigma;
        let got = steady_amplitude(&s, 2.5, 0.2);
        let roots = r.roots(sigma);
        assert_eq!(roots.len(), 1);
        let want = roots[0].amplitude_m;
        assert!((got / want - 1.0).abs() < 0.01, "σ = {sigma}: {got:e} vs {want:e}");
    }
}

/// Larger amplitude and the paper's b7: still within a few per cent on the
/// resonant branch (multiple scales is first order in the nonlinearity).
#[test]
fn time_domain_matches_eq43_in_the_jump_case_on_the_upper_branch() {
    let mut s = spec();
    s.overrides.b[6] = Some(1.87e16);
    let m = model(&s);
    let r = vertical(&m, s.disturbance.p2_n);
    let got = steady_amplitude(&s, 3.0, 0.2); // σ = 0: a single root
    let want = r.roots(0.0)[0].amplitude_m;
    assert!((got / want - 1.0).abs() < 0.03, "{got:e} vs {want:e}");
}

#[test]
fn reduced_and_full_agree_at_small_amplitude_and_part_at_large() {
    let mut s = spec();
    let mut rel = Vec::new();
    for p2 in [2e4, 3e5] {
        s.disturbance.p2_n = p2;
        s.fidelity = Fidelity::Reduced;
        let reduced = steady_amplitude(&s, 1.5, 0.1);
        s.fidelity = Fidelity::Full;
        let full = steady_amplitude(&s, 1.5, 0.1);
        rel.push((full / reduced - 1.0).abs());
    }
    assert!(rel[0] < 1e-3, "18 µm: {}", rel[0]);
    assert!(rel[1] > 3.0 * rel[0] && rel[1] < 0.03, "260 µm: {}", rel[1]);
}

/// At the paper's 0.7 mm amplitudes the roll's vertical speed (≈ 0.8 m/s)
/// outruns the mass flow: the full model stops with the signal named, no NaN.
#[test]
fn full_model_reports_its_kinematic_limit() {
    let mut s = spec();
    s.fidelity = Fidelity::Full;
    let mut p = Plant::new(&s).unwrap();
    let err = loop {
        if let Err(e) = p.step([0.0, 0.0]) {
            break e;
        }
        assert!(p.time_s() < 2.0, "expected the kinematic limit");
    };
    assert!(matches!(err.kind, PlantErrorKind::Force(ForceError::StripSpeedReversed { .. })));
    assert!(p.state().y_m.is_finite());
}

/// Conclusion 2 of the paper, vertical axis: b7 causes the jump; c2 lowers
/// the peak; F2 raises it.
#[test]
fn paper_conclusions_vertical() {
    let with = |f: &dyn Fn(&mut PlantSpec)| {
        let mut s = spec();
        f(&mut s);
        let m = model(&s);
        vertical(&m, s.disturbance.p2_n)
    };
    assert!(with(&|s| s.overrides.b[6] = Some(1.87e16)).jump_points().is_some());
    assert!(with(&|s| s.overrides.b[6] = Some(-1.87e16)).jump_points().is_some());
    assert!(with(&|s| s.overrides.b[6] = Some(1.87e14)).jump_points().is_none());
    let peak = |r: PrimaryResonance| r.peak().unwrap().amplitude_m;
    let c2 = [4e5, 8.65e5, 1.5e6].map(|c| peak(with(&|s| s.mill.c2_n_s_m = c)));
    assert!(c2[0] > c2[1] && c2[1] > c2[2]);
    let f2 = [3e5, 7.7e5, 1.2e6].map(|p| peak(with(&|s| s.disturbance.p2_n = p)));
    assert!(f2[0] < f2[1] && f2[1] < f2[2]);
    // Figs. 9–10: larger b2 and b4 lower the peak and curb the jump.
    let b4 = [1e5, 1e6].map(|b| {
        with(&|s| {
            s.overrides.b[6] = Some(1.87e16);
            s.overrides.b[3] = Some(b);
        })
    });
    assert!(peak(b4[1]) < peak(b4[0]));
    assert!(b4[0].jump_points().is_some() && b4[1].jump_points().is_none());
}

/// Horizontal axis (Figs. 14–16): the derived a6 is zero (the force does not
/// depend on where the gap sits, only on its shape), so no jump; F1, a1, a3
/// move only the peak.
#[test]
fn paper_conclusions_horizontal() {
    let horizontal = |f: &dyn Fn(&mut PlantSpec)| {
        let mut s = spec();
        s.disturbance.p1_n = 5e5;
        f(&mut s);
        let m = model(&s);
        let c = &m.modal;
        PrimaryResonance {
            alpha_1_s: c.alpha1_1_s,
            omega_rad_s: c.omega1_rad_s,
            cubic_1_m2_s2: c.xi1,
            forcing_m_s2: s.disturbance.p1_n / m.mill.mass_kg,
        }
    };
    let base = horizontal(&|_| {});
    assert_eq!(base.cubic_1_m2_s2, 0.0);
    let peak = |r: PrimaryResonance| r.peak().unwrap().amplitude_m;
    for (name, r) in [
        ("F1", horizontal(&|s| s.disturbance.p1_n = 1e6)),
        ("a1", horizontal(&|s| s.overrides.a[0] = Some(5e9))),
        ("a3", horizontal(&|s| s.overrides.a[2] = Some(1e6))),
    ] {
        assert!(r.jump_points().is_none(), "{name}");
        assert!((peak(r) / peak(base) - 1.0).abs() > 0.05, "{name} changes the peak");
    }
}

/// Conclusion 3 (λ): the model agrees that more dry contact strengthens the
/// jump (b7 grows with λ), and disagrees on the peak: here the fluid shear is
/// the source of the velocity-dependent damping b4, so less fluid (larger λ)
/// means less damping and a higher peak. `docs/model.md` explains.
#[test]
fn contact_ratio_effect() {
    let at = |lambda: f64| {
        let mut s = spec();
        s.lubrication.contact_ratio = lambda;
        model(&s)
    };
    let (lo, mid, hi) = (at(0.3), at(0.5), at(0.8));
    assert!(lo.derived.b[6] < mid.derived.b[6] && mid.derived.b[6] < hi.derived.b[6]);
    assert!(lo.derived.b[3] > mid.derived.b[3] && mid.derived.b[3] > hi.derived.b[3]);
    let peak = |m: &Model| vertical(m, 7.7e5).peak().unwrap().amplitude_m;
    assert!(peak(&lo) < peak(&mid) && peak(&mid) < peak(&hi));
}

/// Past the critical speed of the literal closure (unstable below 3.40 m/s;
/// at 3.0 m/s ζ = −3.6e-4), the full slab model, unforced, from a 10 nm
/// displacement (ẏ ≈ 1e-5 m/s, far inside the closure's 0.017 m/s branch
/// point), grows at the linear analysis' rate: the least-squares slope of
/// ln √(y² + (ẏ/ω)²) over 1–4 s (after the horizontal transient) against the
/// eigenvalue of `shared::stability`, within 1 % (measured 0.4008 against
/// 0.4007 1/s).
#[test]
fn full_model_grows_at_the_linear_rate_past_the_critical_speed() {
    use shared::force::NeutralPoint;
    let mut s = PlantSpec { fidelity: Fidelity::Full, substeps: 10, initial_m: [0.0, 1e-8], ..PlantSpec::default() };
    s.lubrication.neutral_point = NeutralPoint::Paper;
    s.mill.roll_speed_m_s = 3.0;
    let mut p = Plant::new(&s).unwrap();
    let modes = shared::stability::modes(p.model()).unwrap();
    let vertical = modes.as_slice()[1];
    assert!(vertical.growth_1_s > 0.0 && (vertical.frequency_hz - 179.6).abs() < 1.0, "{modes:?}");
    let w = 2.0 * std::f64::consts::PI * vertical.frequency_hz;
    let (mut n, mut st, mut sl, mut stt, mut stl) = (0.0, 0.0, 0.0, 0.0, 0.0);
    let rate = s.control_rate_hz;
    for k in 1..=(4.0 * rate) as u64 {
        p.step([0.0, 0.0]).unwrap();
        let t = k as f64 / rate;
        if t >= 1.0 {
            let st_ = p.state();
            let l = (st_.y_m.hypot(st_.ydot_m_s / w)).ln();
            n += 1.0;
            st += t;
            sl += l;
            stt += t * t;
            stl += t * l;
        }
    }
    let slope = (n * stl - st * sl) / (n * stt - st * st);
    assert!((slope / vertical.growth_1_s - 1.0).abs() < 0.01, "time domain {slope} vs linear {}", vertical.growth_1_s);
}
