//! Design rules of the built-in laws (host side, f64; `docs/control.md`).

/// Velocity gain for a target damping ratio of the vertical mode:
/// c_a = 2·m·ω·(ζ_target − ζ_0), with ζ_0 = α/(2ω) the mode's own.
pub fn design_velocity_gain(mass_kg: f64, omega_rad_s: f64, alpha_1_s: f64, zeta_target: f64) -> f64 {
    let zeta0 = alpha_1_s / (2.0 * omega_rad_s);
    2.0 * mass_kg * omega_rad_s * (zeta_target - zeta0)
}

/// Delay gain for a target damping ratio at delay τ: g·sin(ωτ)/ω adds the
/// damping 2·m·ω·(ζ_target − ζ_0), so g = 2·m·ω²·(ζ_target − ζ_0)/sin(ωτ).
pub fn design_delay_gain(mass_kg: f64, omega_rad_s: f64, alpha_1_s: f64, zeta_target: f64, delay_s: f64) -> f64 {
    let s = libm::sin(omega_rad_s * delay_s);
    let c = design_velocity_gain(mass_kg, omega_rad_s, alpha_1_s, zeta_target);
    if s.abs() < 1e-3 {
        return 0.0;
    }
    c * omega_rad_s / s
}

/// Observer gains (l1, l2) of the predict–correct kinematic observer.
///
/// With both noise levels given, the steady-state Kalman gains: state
/// (position, velocity), the accelerometer noise σ_a drives the prediction
/// (Q = G Gᵀ σ_a², G = (T²/2, T)), the probe noise σ_y is the measurement
/// noise; the Riccati equation is iterated to a fixed point. Otherwise both
/// error poles are placed at exp(−2π·f·T) for the bandwidth `fallback_hz`:
/// l1 = 1 − p², l2 = (1 − p)².
pub fn design_observer(period_s: f64, probe_noise_m: f64, accel_noise_m_s2: f64, fallback_hz: f64) -> [f64; 2] {
    let t = period_s;
    if probe_noise_m > 0.0 && accel_noise_m_s2 > 0.0 {
        let (g0, g1) = (0.5 * t * t, t);
        let q = accel_noise_m_s2 * accel_noise_m_s2;
        let r = probe_noise_m * probe_noise_m;
        // P is the a-priori covariance [[p00, p01], [p01, p11]].
        let (mut p00, mut p01, mut p11) = (r, 0.0, r / (t * t));
        let mut k = (0.0, 0.0);
        for _ in 0..100_000 {
            // Correct.
            let s = p00 + r;
            let (k0, k1) = (p00 / s, p01 / s);
            let (c00, c01, c11) = ((1.0 - k0) * p00, (1.0 - k0) * p01, p11 - k1 * p01);
            // Predict: A P Aᵀ + Q, A = [[1, T], [0, 1]].
            let n00 = c00 + 2.0 * t * c01 + t * t * c11 + g0 * g0 * q;
            let n01 = c01 + t * c11 + g0 * g1 * q;
            let n11 = c11 + g1 * g1 * q;
            let done = libm::fabs(n00 - p00) <= 1e-14 * n00 && libm::fabs(n11 - p11) <= 1e-14 * n11;
            (p00, p01, p11) = (n00, n01, n11);
            k = (k0, k1);
            if done {
                break;
            }
        }
        [k.0, k.1 * t]
    } else {
        let p = libm::exp(-core::f64::consts::TAU * fallback_hz * t);
        [1.0 - p * p, (1.0 - p) * (1.0 - p)]
    }
}
