//! Instruction counting under QEMU's `-icount shift=0`: each executed
//! instruction advances the virtual clock by 1 ns, and the timers count
//! virtual time. QEMU models no DWT cycle counter.
//!
//! - **TIM2** (32 bits, prescaler 1): QEMU's STM32F2xx timer counts at its
//!   `clock-frequency`, which the STM32F405 model leaves at its 1 GHz default:
//!   one count per nanosecond, so one per instruction (resolution 1
//!   instruction; wraps after 4.29 s of virtual time, harmless for
//!   differences). On a real STM32F405, TIM2 counts at 84 MHz instead, and
//!   the DWT cycle counter would be the right tool.
//! - **SysTick** (24 bits, down, core clock): QEMU's SysTick counts the
//!   168 MHz `cpuclk` of the model: 0.168 counts per instruction, so a count
//!   of n means 5.95·n ± 6 instructions.
//!
//! The measured figures (README) were checked against a block of a known
//! number of instructions ([`calibrate`]).

use cortex_m::peripheral::syst::SystClkSource;
use cortex_m::peripheral::SYST;
use stm32f4::stm32f405::TIM2;

/// Starts TIM2 free-running (prescaler 1, full 32-bit range) and SysTick
/// (core clock, full 24-bit range, no interrupt).
pub fn init() {
    // SAFETY: single-threaded (`crate::board`); nothing else uses TIM2 or SysTick.
    let (tim2, mut syst) = unsafe { (TIM2::steal(), cortex_m::Peripherals::steal().SYST) };
    tim2.psc().write(|w| w.psc().set(0));
    tim2.arr().write(|w| w.arr().set(u32::MAX));
    tim2.egr().write(|w| w.ug().update()); // load PSC and ARR
    tim2.cr1().write(|w| w.cen().enabled());
    syst.set_reload(0x00FF_FFFF);
    syst.clear_current();
    syst.set_clock_source(SystClkSource::Core);
    syst.enable_counter();
}

/// TIM2's counter: instructions under `-icount shift=0`.
#[inline(always)]
pub fn tim2() -> u32 {
    // SAFETY: a read of TIM2's counter, which has no side effects.
    unsafe { TIM2::steal() }.cnt().read().cnt().bits()
}

/// SysTick's current value (counts down).
#[inline(always)]
pub fn systick() -> u32 {
    SYST::get_current()
}

/// Two back-to-back reads of TIM2: the overhead a count subtracts.
#[inline(never)]
pub fn overhead() -> u32 {
    let a = tim2();
    let b = tim2();
    b.wrapping_sub(a)
}

/// What the counters say around blocks of exactly 0, 100 and 1000
/// instructions (`nop`s): (TIM2, SysTick) deltas of each.
#[inline(never)]
pub fn calibrate() -> [(u32, u32); 3] {
    macro_rules! block {
        ($n:literal) => {{
            let (t0, s0) = (tim2(), systick());
            // SAFETY: `nop`s.
            unsafe { core::arch::asm!(concat!(".rept ", $n, "\n nop\n .endr"), options(nomem, nostack)) };
            let (s1, t1) = (systick(), tim2());
            (t1.wrapping_sub(t0), s0.wrapping_sub(s1) & 0x00FF_FFFF)
        }};
    }
    [block!(0), block!(100), block!(1000)]
}
