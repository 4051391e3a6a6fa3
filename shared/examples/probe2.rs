use shared::{force::*, params::*};
fn main() {
    let gap = RollGap::<8>::new(&Mill::default(), &Lubrication::default()).unwrap();
    let s0 = gap.steady_state();
    let q = |y: f64| {
        let mut s = s0;
        s.y_m = y;
        let f = gap.forces(&s).unwrap();
        (f.x_n, f.y_n, f.pressure_jump_pa)
    };
    let mut h = 2.4e-4;
    for _ in 0..10 {
        let (p2, p1, m1, m2) = (q(2.0 * h), q(h), q(-h), q(-2.0 * h));
        let d3x = (p2.0 - 2.0 * p1.0 + 2.0 * m1.0 - m2.0) / (2.0 * h * h * h);
        let d3y = (p2.1 - 2.0 * p1.1 + 2.0 * m1.1 - m2.1) / (2.0 * h * h * h);
        println!("h {h:e} a7 {:e} b7 {:e} jump {:e}", -d3x / 6.0, -d3y / 6.0, p1.2);
        h *= 0.5;
    }
    for y in [0.0, 1e-6, 2e-6, 3e-6, 4e-6] {
        let r = q(y);
        println!("{y:e} {:.9} {:.6} {:e}", r.0, r.1, r.2);
    }
}
