//! The measuring board: QEMU mps2-an386's UART0 (polled), timer0 as a calibrated instruction
//! counter, a stack probe, and the panic handler. The same registers and calibration as the
//! product firmware's QEMU board (`firmware/src/board/qemu.rs`), so the numbers compare.

use core::arch::asm;
use core::fmt::{self, Write};
use core::panic::PanicInfo;
use core::ptr::{addr_of, read_volatile, write_volatile};

use cortex_m_semihosting::debug;

const UART0: usize = 0x4000_4000;
const UART_DATA: usize = UART0;
const UART_STATE: usize = UART0 + 0x04;
const UART_CTRL: usize = UART0 + 0x08;
const UART_BAUDDIV: usize = UART0 + 0x10;
const STATE_TX_FULL: u32 = 1 << 0;
const STATE_RX_FULL: u32 = 1 << 1;
/// TX and RX enable.
const CTRL_ENABLE: u32 = 0b11;
/// 25 MHz / 115 200 baud (QEMU ignores the rate but wants a divisor of at least 16).
const BAUD_DIVISOR: u32 = 25_000_000 / 115_200;

const TIMER_CTRL: usize = 0x4000_0000;
const TIMER_VALUE: usize = 0x4000_0004;
const TIMER_RELOAD: usize = 0x4000_0008;

/// Instructions per iteration of [`spin`] (8 × nop, subs, bne; `measure` checks the
/// disassembly).
const SPIN_BODY: u64 = 10;

/// What the stack probe writes below the stack pointer before the work runs.
const PAINT: u32 = 0xA5A5_5A5A;

extern "C" {
    /// cortex-m-rt: the lowest address the stack may grow to (end of the statics).
    static _stack_end: u32;
}

fn write_reg(address: usize, value: u32) {
    // SAFETY: `address` is one of the UART0/timer0 registers above, which exist on this board.
    unsafe { write_volatile(address as *mut u32, value) }
}

fn read_reg(address: usize) -> u32 {
    // SAFETY: as in `write_reg`.
    unsafe { read_volatile(address as *const u32) }
}

/// UART0, polled.
pub struct Uart(());

impl Uart {
    /// Waits for the next received byte.
    pub fn read_byte(&mut self) -> u8 {
        while read_reg(UART_STATE) & STATE_RX_FULL == 0 {}
        read_reg(UART_DATA) as u8
    }
}

impl Write for Uart {
    fn write_str(&mut self, s: &str) -> fmt::Result {
        for b in s.bytes() {
            while read_reg(UART_STATE) & STATE_TX_FULL != 0 {}
            write_reg(UART_DATA, u32::from(b));
        }
        Ok(())
    }
}

/// Timer0 with its calibration: `instructions` of a known loop took `ticks`.
pub struct Board {
    instructions: u64,
    ticks: u64,
}

/// Brings up UART0 and timer0 and calibrates the timer.
pub fn init() -> (Uart, Board) {
    write_reg(UART_BAUDDIV, BAUD_DIVISOR);
    write_reg(UART_CTRL, CTRL_ENABLE);
    write_reg(TIMER_CTRL, 0);
    write_reg(TIMER_RELOAD, u32::MAX);
    write_reg(TIMER_VALUE, u32::MAX);
    write_reg(TIMER_CTRL, 1);
    let (short, long) = (100_000u32, 1_100_000u32);
    let t1 = ticks(&mut || spin(short));
    let t2 = ticks(&mut || spin(long));
    let board = Board {
        instructions: u64::from(long - short) * SPIN_BODY,
        ticks: t2.saturating_sub(t1).max(1),
    };
    (Uart(()), board)
}

impl Board {
    /// Runs `work` once; the calibrated number of instructions it executed.
    pub fn count_instructions(&self, work: &mut dyn FnMut()) -> u64 {
        ticks(work) * self.instructions / self.ticks
    }
}

/// A loop of exactly `SPIN_BODY` instructions per iteration; two lengths of it give the slope.
#[inline(never)]
fn spin(iterations: u32) {
    // SAFETY: a register-only countdown; touches no memory and no stack.
    unsafe {
        asm!(
            "2:",
            "nop", "nop", "nop", "nop", "nop", "nop", "nop", "nop",
            "subs {0}, {0}, #1",
            "bne 2b",
            inout(reg) iterations => _,
            options(nomem, nostack),
        )
    }
}

fn ticks(work: &mut dyn FnMut()) -> u64 {
    let start = read_reg(TIMER_VALUE);
    work();
    let end = read_reg(TIMER_VALUE);
    // Counts down; wraps after 2^32 ticks (171 G instructions).
    u64::from(start.wrapping_sub(end))
}

/// The calibration, for the start-up banner (the firmware's format).
pub struct Calibration<'a>(pub &'a Board);

impl fmt::Display for Calibration<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let b = self.0;
        let milli = b.instructions * 1000 / b.ticks;
        write!(
            f,
            "calibration={}/{} instructions_per_tick={}.{:03}",
            b.instructions,
            b.ticks,
            milli / 1000,
            milli % 1000
        )
    }
}

/// Bytes of stack `work` used below this function's frame: the free stack is painted, `work`
/// runs once, and the lowest word no longer holding the paint marks its depth.
#[inline(never)]
pub fn stack_use(work: &mut dyn FnMut()) -> u32 {
    let sp: usize;
    // SAFETY: reads the stack pointer register only.
    unsafe { asm!("mov {}, sp", out(reg) sp, options(nomem, nostack, preserves_flags)) };
    // Taking the address of the linker symbol is safe; it is never read as a value.
    let bottom = addr_of!(_stack_end) as usize;
    let mut p = bottom;
    while p < sp {
        // SAFETY: [bottom, sp) is stack below the live frames, word aligned; nothing uses it now
        // (no interrupts are enabled) and volatile stores are not turned into a memset call.
        unsafe { write_volatile(p as *mut u32, PAINT) };
        p += 4;
    }
    work();
    let mut p = bottom;
    // SAFETY: the same range, read back.
    while p < sp && unsafe { read_volatile(p as *const u32) } == PAINT {
        p += 4;
    }
    (sp - p) as u32
}

#[panic_handler]
fn panic(info: &PanicInfo<'_>) -> ! {
    let _ = writeln!(Uart(()), "error: panic: {info}");
    debug::exit(debug::EXIT_FAILURE);
    loop {
        cortex_m::asm::wfi();
    }
}
