//! libm against micromath on the Cortex-M4F, under QEMU `-icount shift=0`:
//! instructions per call (TIM2, one count per instruction) and the largest
//! error against libm's f64 result, over 1000 arguments per function.
//!
//! ```text
//! cargo build --release --example mathbench
//! qemu-system-arm -M netduinoplus2 -nographic -monitor none -serial none -icount shift=0 \
//!   -semihosting-config enable=on,target=native -kernel target/thumbv7em-none-eabihf/release/examples/mathbench
//! ```
#![no_std]
#![no_main]

#[path = "../src/counter.rs"]
#[allow(dead_code)]
mod counter;
#[path = "../src/semi.rs"]
#[allow(dead_code)]
mod semi;

use core::fmt::Write;
use core::hint::black_box;

use cortex_m_rt::entry;
use micromath::F32Ext;

const N: usize = 1000;

/// Instructions per call of `f` over `xs`, and the largest error of `f`
/// against `exact` (absolute and relative to |exact|, whichever is larger
/// than 1 in magnitude).
fn bench(xs: &[f32; N], f: impl Fn(f32) -> f32, exact: impl Fn(f64) -> f64) -> (u32, u32, f64) {
    let overhead = counter::overhead();
    let (mut total, mut worst, mut err) = (0u32, 0u32, 0.0f64);
    for &x in xs {
        let t0 = counter::tim2();
        // After the first read: the call cannot be hoisted above it.
        let x = black_box(x);
        let y = black_box(f(x));
        let t1 = counter::tim2();
        let n = t1.wrapping_sub(t0).saturating_sub(overhead);
        total += n;
        worst = worst.max(n);
        let e = exact(f64::from(x));
        let d = libm::fabs(f64::from(y) - e) / libm::fmax(1.0, libm::fabs(e));
        err = libm::fmax(err, d);
    }
    (total / N as u32, worst, err)
}

#[entry]
fn main() -> ! {
    counter::init();
    let mut line = semi::Line::new();
    let mut xs = [0f32; N];
    let mut pos = [0f32; N];
    for i in 0..N {
        xs[i] = -10.0 + 20.0 * i as f32 / N as f32; // [-10, 10)
        pos[i] = 1e-3 + 100.0 * i as f32 / N as f32; // (0, 100]
    }
    let cases: [(&str, (u32, u32, f64)); 11] = [
        ("sinf   libm     ", bench(&xs, libm::sinf, libm::sin)),
        ("sin    micromath", bench(&xs, |x| x.sin(), libm::sin)),
        ("cosf   libm     ", bench(&xs, libm::cosf, libm::cos)),
        ("cos    micromath", bench(&xs, |x| x.cos(), libm::cos)),
        ("expf   libm     ", bench(&xs, libm::expf, libm::exp)),
        ("exp    micromath", bench(&xs, |x| x.exp(), libm::exp)),
        ("logf   libm     ", bench(&pos, libm::logf, libm::log)),
        ("ln     micromath", bench(&pos, |x| x.ln(), libm::log)),
        ("sqrtf  libm     ", bench(&pos, libm::sqrtf, libm::sqrt)),
        ("sqrt   micromath", bench(&pos, |x| x.sqrt(), libm::sqrt)),
        ("empty           ", bench(&pos, |x| x, |x| x)),
    ];
    for (name, (mean, worst, err)) in cases {
        let _ = write!(line, "{name}: {mean:5} instructions mean, {worst:5} max, max error {err:.2e}");
        line.print();
    }
    semi::exit(0)
}

#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    semi::exit(101)
}
