//! Bring-up of the STM32F405: clocks, the pins and the USART of the serial
//! link, the counters of [`crate::counter`].
//!
//! On the real board (Netduino Plus 2: 25 MHz crystal) the clock tree is
//! HSE → PLL (M = 25, N = 336, P = 2, Q = 7) → SYSCLK 168 MHz, AHB 168 MHz,
//! APB1 42 MHz (its timers 84 MHz), APB2 84 MHz, 48 MHz for USB; flash at
//! 5 wait states with prefetch and both caches. That sequence waits on the
//! RCC's ready flags, which QEMU's `netduinoplus2` does not model (its RCC is
//! an unimplemented device: writes are ignored, reads are 0, so a wait would
//! never end); the model's core runs at 168 MHz from reset. So the sequence
//! is built only with the `hardware` feature; the QEMU image skips it.
//!
//! Enabling peripheral clocks and setting pins needs no wait: those writes
//! run in both builds (QEMU ignores them).

use cortex_m::peripheral::{NVIC, SCB};
use stm32f4::stm32f405::{Interrupt, FLASH, GPIOA, RCC, USART1};

/// APB2 clock (USART1's), Hz.
pub const APB2_HZ: u32 = 84_000_000;
/// Baud rate of the serial link.
pub const BAUD: u32 = 115_200;

// Registers are reached through the typed accessors of the `stm32f4`
// peripheral-access crate (RM0090's names and fields), never by address.
// The image is single-threaded and takes no interrupt (USART1's only ends a
// masked `wfi`), so no two handles of a peripheral are used at once: each
// function steals the ones it touches.

fn rcc() -> RCC {
    // SAFETY: single-threaded, see above; the RCC is touched at bring-up only.
    unsafe { RCC::steal() }
}

fn usart1() -> USART1 {
    // SAFETY: single-threaded, see above; only the record loop uses USART1.
    unsafe { USART1::steal() }
}

/// Clocks, then the peripherals' clock enables and pins.
pub fn init() {
    clocks();
    let rcc = rcc();
    rcc.ahb1enr().modify(|_, w| w.gpioaen().enabled());
    rcc.apb1enr().modify(|_, w| w.tim2en().enabled());
    rcc.apb2enr().modify(|_, w| w.usart1en().enabled());
    // PA9, PA10: alternate function 7 (USART1), PA10 pulled up.
    // SAFETY: single-threaded, see above; GPIOA is set here only.
    let gpioa = unsafe { GPIOA::steal() };
    gpioa.moder().modify(|_, w| w.moder9().alternate().moder10().alternate());
    gpioa.afrh().modify(|_, w| w.afrh9().af7().afrh10().af7());
    gpioa.pupdr().modify(|_, w| w.pupdr10().pull_up());
}

/// The real board's clock tree (see the module docs).
#[cfg(feature = "hardware")]
fn clocks() {
    let rcc = rcc();
    rcc.cr().modify(|_, w| w.hseon().on());
    while rcc.cr().read().hserdy().is_not_ready() {}
    // PLL: source HSE, M = 25, N = 336, P = 2, Q = 7 (RM0090, RCC_PLLCFGR).
    // SAFETY: M in 2..=63, N in 50..=432, Q in 2..=15, as the fields allow.
    rcc.pllcfgr().write(|w| unsafe { w.pllm().bits(25).plln().bits(336).pllq().bits(7) }.pllp().div2().pllsrc().hse());
    rcc.cr().modify(|_, w| w.pllon().on());
    while rcc.cr().read().pllrdy().is_not_ready() {}
    // SAFETY: single-threaded, see above; the flash interface is set here only.
    let flash = unsafe { FLASH::steal() };
    flash.acr().write(|w| w.latency().ws5().prften().enabled().icen().enabled().dcen().enabled());
    while !flash.acr().read().latency().is_ws5() {}
    // AHB /1, APB1 /4, APB2 /2; then SYSCLK from the PLL.
    rcc.cfgr().modify(|_, w| w.hpre().div1().ppre1().div4().ppre2().div2());
    rcc.cfgr().modify(|_, w| w.sw().pll());
    while !rcc.cfgr().read().sws().is_pll() {}
}

/// QEMU: the model's clocks are fixed (168 MHz core); nothing to wait for.
#[cfg(not(feature = "hardware"))]
fn clocks() {
    let _ = (FLASH::ptr(), RCC::ptr());
}

/// USART1 at [`BAUD`], 8N1, transmitter and receiver on, its receive
/// interrupt enabled in the NVIC but masked (PRIMASK): it only wakes the
/// core from `wfi` ([`usart1_wait`]).
pub fn usart1_init() {
    cortex_m::interrupt::disable();
    let usart1 = usart1();
    // Oversampling by 16: USARTDIV = APB2 / (16 · baud) in 12.4 fixed point (RM0090, USART_BRR).
    let div = (APB2_HZ + BAUD / 2) / BAUD;
    usart1.brr().write(|w| w.div_mantissa().set((div >> 4) as u16).div_fraction().set((div & 0xF) as u8));
    usart1.cr1().write(|w| w.ue().enabled().rxneie().enabled().te().enabled().re().enabled());
    // SAFETY: interrupts are masked (PRIMASK), so unmasking USART1 in the
    // NVIC takes no handler and breaks no critical section.
    unsafe { NVIC::unmask(Interrupt::USART1) };
}

/// Sleeps until USART1 has a byte. A masked pending interrupt ends `wfi`
/// without being taken; its pending bit is cleared before each sleep.
///
/// Under QEMU this matters: a core spinning on the status register holds
/// the emulator's big lock, and the character device that feeds the USART
/// (one byte per turn of QEMU's main loop) waits for it; asleep in `wfi`
/// the core lets the main loop run at once.
pub fn usart1_wait() {
    let usart1 = usart1();
    while usart1.sr().read().rxne().bit_is_clear() {
        NVIC::unpend(Interrupt::USART1);
        if usart1.sr().read().rxne().bit_is_set() {
            break;
        }
        cortex_m::asm::wfi();
    }
}

/// Whether USART1 can take another byte (TXE).
pub fn usart1_can_write() -> bool {
    usart1().sr().read().txe().bit_is_set()
}

/// Reads the USART's data register.
pub fn usart1_read() -> u8 {
    usart1().dr().read().dr().bits() as u8
}

/// Writes the USART's data register.
pub fn usart1_write(b: u8) {
    usart1().dr().write(|w| w.dr().set(u16::from(b)));
}

/// CPACR: whether CP10/CP11 (the FPU) are enabled for privileged and user code.
pub fn fpu_enabled() -> bool {
    // SAFETY: a read of CPACR, which nothing writes after the runtime's start.
    let cpacr = unsafe { (*SCB::PTR).cpacr.read() };
    cpacr & (0xF << 20) == 0xF << 20
}

/// FPSCR (FZ is bit 24, DN bit 25, rounding bits 22–23).
pub fn fpscr() -> u32 {
    let v: u32;
    // SAFETY: reading FPSCR has no side effects; the FPU is enabled by the
    // runtime before `main`.
    unsafe { core::arch::asm!("vmrs {}, fpscr", out(reg) v, options(nomem, nostack)) };
    v
}
