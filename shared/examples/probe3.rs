use shared::{force::*, params::*};
fn main() {
    for lam in [0.15, 0.3, 0.5, 0.9] {
        let lub = Lubrication { contact_ratio: lam, ..Default::default() };
        let gap = RollGap::<8>::new(&Mill::default(), &lub).unwrap();
        for (y, yd, xd) in [(0.0, 0.0, 0.0), (2e-4, 0.2, 0.01), (-2e-4, -0.2, -0.02), (1e-3, 0.3, 0.0)] {
            let mut s = gap.steady_state();
            s.y_m = y;
            s.ydot_m_s = yd;
            s.xdot_m_s = xd;
            match gap.forces(&s) {
                Ok(f) => println!("lam {lam} {y} {yd}: mismatch {:e} Pa xn {}", f.pressure_jump_pa, f.neutral_m),
                Err(e) => println!("{e}"),
            }
        }
    }
}
