use shared::{coefficients::*, force::*, params::*};
fn main() {
    for lam in [0.3, 0.5, 0.7, 1.0] {
        let lub = Lubrication { contact_ratio: lam, ..Default::default() };
        let gap = RollGap::<8>::new(&Mill::default(), &lub).unwrap();
        let st = gap.steady();
        println!("lambda {lam}: {:?}", st);
        match Coefficients::derive(&gap) {
            Ok(c) => println!("  a {:?}\n  b {:?}", c.a, c.b),
            Err(e) => println!("  err {e}"),
        }
        let g64 = RollGap::<64>::new(&Mill::default(), &lub).unwrap();
        for (y, yd, xd) in [(0.0, 0.0, 0.0), (2e-4, 0.1, 0.01), (-5e-4, -0.2, -0.02)] {
            let mut s = g64.steady_state();
            s.y_m = y;
            s.ydot_m_s = yd;
            s.xdot_m_s = xd;
            let a = gap.forces(&s);
            let b = g64.forces(&s);
            println!("  q8 {:?}\n  q64 {:?}", a, b);
        }
    }
}
