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

use core::ptr::{read_volatile, write_volatile};

const TIM2: usize = 0x4000_0000;
const TIM2_CR1: usize = TIM2;
const TIM2_EGR: usize = TIM2 + 0x14;
const TIM2_CNT: usize = TIM2 + 0x24;
const TIM2_PSC: usize = TIM2 + 0x28;
const TIM2_ARR: usize = TIM2 + 0x2C;

const SYST_CSR: usize = 0xE000_E010;
const SYST_RVR: usize = 0xE000_E014;
const SYST_CVR: usize = 0xE000_E018;

/// Starts TIM2 free-running (prescaler 1, full 32-bit range) and SysTick
/// (core clock, full 24-bit range, no interrupt).
pub fn init() {
    // SAFETY: TIM2 and SysTick registers; nothing else uses them.
    unsafe {
        write_volatile(TIM2_PSC as *mut u32, 0);
        write_volatile(TIM2_ARR as *mut u32, u32::MAX);
        write_volatile(TIM2_EGR as *mut u32, 1); // UG: load PSC and ARR
        write_volatile(TIM2_CR1 as *mut u32, 1); // CEN
        write_volatile(SYST_RVR as *mut u32, 0x00FF_FFFF);
        write_volatile(SYST_CVR as *mut u32, 0);
        write_volatile(SYST_CSR as *mut u32, 0b101); // CLKSOURCE = core, ENABLE
    }
}

/// TIM2's counter: instructions under `-icount shift=0`.
#[inline(always)]
pub fn tim2() -> u32 {
    // SAFETY: reading TIM2's counter has no side effects.
    unsafe { read_volatile(TIM2_CNT as *const u32) }
}

/// SysTick's current value (counts down).
#[inline(always)]
pub fn systick() -> u32 {
    // SAFETY: reading SYST_CVR has no side effects (COUNTFLAG is in CSR).
    unsafe { read_volatile(SYST_CVR as *const u32) }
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
