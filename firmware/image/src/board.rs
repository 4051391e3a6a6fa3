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

use core::ptr::{read_volatile, write_volatile};

const RCC: usize = 0x4002_3800;
const RCC_CR: usize = RCC;
const RCC_PLLCFGR: usize = RCC + 0x04;
const RCC_CFGR: usize = RCC + 0x08;
const RCC_AHB1ENR: usize = RCC + 0x30;
const RCC_APB1ENR: usize = RCC + 0x40;
const RCC_APB2ENR: usize = RCC + 0x44;
const FLASH_ACR: usize = 0x4002_3C00;
const GPIOA: usize = 0x4002_0000;

/// USART1 (PA9 TX, PA10 RX, AF7): the USART QEMU connects to the first
/// `-serial`.
pub const USART1: usize = 0x4001_1000;
/// APB2 clock (USART1's), Hz.
pub const APB2_HZ: u32 = 84_000_000;
/// Baud rate of the serial link.
pub const BAUD: u32 = 115_200;

fn wr(addr: usize, v: u32) {
    // SAFETY: `addr` is a peripheral register of the STM32F405.
    unsafe { write_volatile(addr as *mut u32, v) }
}

fn rd(addr: usize) -> u32 {
    // SAFETY: `addr` is a peripheral register of the STM32F405.
    unsafe { read_volatile(addr as *const u32) }
}

fn modify(addr: usize, clear: u32, set: u32) {
    wr(addr, (rd(addr) & !clear) | set);
}

/// Clocks, then the peripherals' clock enables and pins.
pub fn init() {
    clocks();
    // GPIOA; TIM2; USART1.
    modify(RCC_AHB1ENR, 0, 1 << 0);
    modify(RCC_APB1ENR, 0, 1 << 0);
    modify(RCC_APB2ENR, 0, 1 << 4);
    // PA9, PA10: alternate function 7 (USART1), PA10 pulled up.
    modify(GPIOA, 0b1111 << 18, 0b1010 << 18); // MODER: AF
    modify(GPIOA + 0x24, 0xFF << 4, 0x77 << 4); // AFRH: AF7 on 9 and 10
    modify(GPIOA + 0x0C, 0b11 << 20, 0b01 << 20); // PUPDR: pull-up on PA10
}

/// The real board's clock tree (see the module docs).
#[cfg(feature = "hardware")]
fn clocks() {
    // HSE on, wait for it.
    modify(RCC_CR, 0, 1 << 16);
    while rd(RCC_CR) & (1 << 17) == 0 {}
    // PLL: source HSE, M = 25, N = 336, P = 2 (bits 00), Q = 7.
    wr(RCC_PLLCFGR, 25 | (336 << 6) | (1 << 22) | (7 << 24));
    modify(RCC_CR, 0, 1 << 24);
    while rd(RCC_CR) & (1 << 25) == 0 {}
    // Flash: 5 wait states, prefetch, instruction and data caches.
    wr(FLASH_ACR, 5 | (1 << 8) | (1 << 9) | (1 << 10));
    while rd(FLASH_ACR) & 0xF != 5 {}
    // AHB /1, APB1 /4, APB2 /2; then SYSCLK from the PLL.
    modify(RCC_CFGR, (0xF << 4) | (0x7 << 10) | (0x7 << 13), (0b101 << 10) | (0b100 << 13));
    modify(RCC_CFGR, 0b11, 0b10);
    while (rd(RCC_CFGR) >> 2) & 0b11 != 0b10 {}
}

/// QEMU: the model's clocks are fixed (168 MHz core); nothing to wait for.
#[cfg(not(feature = "hardware"))]
fn clocks() {
    let _ = (RCC_CR, RCC_PLLCFGR, RCC_CFGR, FLASH_ACR);
}

/// USART1's interrupt (position 37 in the NVIC).
const USART1_IRQ: usize = 37;
const NVIC_ISER: usize = 0xE000_E100;
const NVIC_ICPR: usize = 0xE000_E280;

/// USART1 at [`BAUD`], 8N1, transmitter and receiver on, its receive
/// interrupt enabled in the NVIC but masked (PRIMASK): it only wakes the
/// core from `wfi` ([`usart1_wait`]).
pub fn usart1_init() {
    // SAFETY: masking interrupts has no memory effects.
    unsafe { core::arch::asm!("cpsid i", options(nomem, nostack)) };
    wr(USART1 + 0x08, (APB2_HZ + BAUD / 2) / BAUD); // BRR, oversampling by 16
    wr(USART1 + 0x0C, (1 << 13) | (1 << 5) | (1 << 3) | (1 << 2)); // CR1: UE, RXNEIE, TE, RE
    wr(NVIC_ISER + 4 * (USART1_IRQ / 32), 1 << (USART1_IRQ % 32));
}

/// Sleeps until USART1 has a byte. A masked pending interrupt ends `wfi`
/// without being taken; its pending bit is cleared before each sleep.
///
/// Under QEMU this matters: a core spinning on the status register holds
/// the emulator's big lock, and the character device that feeds the USART
/// (one byte per turn of QEMU's main loop) waits for it; asleep in `wfi`
/// the core lets the main loop run at once.
pub fn usart1_wait() {
    while usart1_sr() & (1 << 5) == 0 {
        wr(NVIC_ICPR + 4 * (USART1_IRQ / 32), 1 << (USART1_IRQ % 32));
        if usart1_sr() & (1 << 5) != 0 {
            break;
        }
        // SAFETY: `wfi` only waits.
        unsafe { core::arch::asm!("wfi", options(nomem, nostack)) };
    }
}

/// The USART's status register.
pub fn usart1_sr() -> u32 {
    rd(USART1)
}

/// Reads the USART's data register.
pub fn usart1_read() -> u8 {
    rd(USART1 + 0x04) as u8
}

/// Writes the USART's data register.
pub fn usart1_write(b: u8) {
    wr(USART1 + 0x04, u32::from(b));
}

/// CPACR: whether CP10/CP11 (the FPU) are enabled for privileged and user code.
pub fn fpu_enabled() -> bool {
    rd(0xE000_ED88) & (0xF << 20) == 0xF << 20
}

/// FPSCR (FZ is bit 24, DN bit 25, rounding bits 22–23).
pub fn fpscr() -> u32 {
    let v: u32;
    // SAFETY: reading FPSCR has no side effects; the FPU is enabled by the
    // runtime before `main`.
    unsafe { core::arch::asm!("vmrs {}, fpscr", out(reg) v, options(nomem, nostack)) };
    v
}
