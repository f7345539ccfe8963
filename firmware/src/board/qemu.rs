//! QEMU `mps2-an386` (Arm MPS2 with the AN386 FPGA image: a Cortex-M4F at 25 MHz).
//!
//! - UART0 is the CMSDK APB UART at 0x4000_4000; QEMU connects it to the first serial port,
//!   which `-nographic` puts on stdio. Registers: DATA (+0x00), STATE (+0x04: bit 0 TX full,
//!   bit 1 RX full), CTRL (+0x08: bit 0 TX enable, bit 1 RX enable), BAUDDIV (+0x10).
//! - The CMSDK APB timer0 at 0x4000_0000 counts down at the 25 MHz system clock. Under
//!   `-icount shift=0` QEMU's virtual clock advances 1 ns per guest instruction, so a tick is
//!   40 instructions; the ratio is measured at start-up (`calibrate`) rather than assumed.
//! - Semihosting (`-semihosting-config enable=on,target=native`) ends the emulation with an exit
//!   status after a failure.

use core::arch::asm;
use core::fmt::{self, Write};
use core::panic::PanicInfo;
use core::ptr::{read_volatile, write_volatile};

use cortex_m_semihosting::debug;
use tflite_rs::protocol::{div_rem_u64, write_u64, MemoryReport, Platform};

use crate::memory;

const UART0: usize = 0x4000_4000;
const UART_DATA: usize = UART0;
const UART_STATE: usize = UART0 + 0x04;
const UART_CTRL: usize = UART0 + 0x08;
const UART_BAUDDIV: usize = UART0 + 0x10;
const STATE_TX_FULL: u32 = 1 << 0;
const STATE_RX_FULL: u32 = 1 << 1;
const CTRL_TX_ENABLE: u32 = 1 << 0;
const CTRL_RX_ENABLE: u32 = 1 << 1;
/// 25 MHz / 115 200 baud (QEMU ignores the rate, but wants a divisor of at least 16).
const BAUD_DIVISOR: u32 = 25_000_000 / 115_200;

const TIMER0: usize = 0x4000_0000;
const TIMER_CTRL: usize = TIMER0;
const TIMER_VALUE: usize = TIMER0 + 0x04;
const TIMER_RELOAD: usize = TIMER0 + 0x08;
const TIMER_ENABLE: u32 = 1 << 0;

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

    fn write_byte(&mut self, byte: u8) {
        while read_reg(UART_STATE) & STATE_TX_FULL != 0 {}
        write_reg(UART_DATA, u32::from(byte));
    }
}

impl Write for Uart {
    // One copy, called from every answer's many pieces.
    #[inline(never)]
    fn write_str(&mut self, s: &str) -> fmt::Result {
        s.bytes().for_each(|b| self.write_byte(b));
        Ok(())
    }

    #[inline(never)]
    fn write_char(&mut self, c: char) -> fmt::Result {
        self.write_str(c.encode_utf8(&mut [0; 4]))
    }
}

/// The board: timer0 as a calibrated instruction counter.
pub struct Board {
    /// Instructions counted by the calibration loop…
    calibration_instructions: u64,
    /// …and the timer ticks they took.
    calibration_ticks: u64,
}

/// Brings up UART0 and timer0 and calibrates the timer against a loop of known length.
pub fn init() -> (Uart, Board) {
    write_reg(UART_BAUDDIV, BAUD_DIVISOR);
    write_reg(UART_CTRL, CTRL_TX_ENABLE | CTRL_RX_ENABLE);

    write_reg(TIMER_CTRL, 0);
    write_reg(TIMER_RELOAD, u32::MAX);
    write_reg(TIMER_VALUE, u32::MAX);
    write_reg(TIMER_CTRL, TIMER_ENABLE);

    let (short, long) = (100_000u32, 1_100_000u32);
    let t1 = ticks(|| spin(short));
    let t2 = ticks(|| spin(long));
    let board = Board {
        calibration_instructions: u64::from(long - short) * SPIN_BODY,
        calibration_ticks: t2.saturating_sub(t1).max(1),
    };
    (Uart(()), board)
}

/// Instructions in one iteration of [`spin`]'s loop (8 × nop, subs, bne; checked by
/// `firmware/measure` in the disassembly).
const SPIN_BODY: u64 = 10;

/// A loop of exactly `SPIN_BODY` instructions per iteration. Timing two lengths of it and
/// taking the slope cancels the call and timer-read overhead.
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

fn ticks(work: impl FnOnce()) -> u64 {
    let start = read_reg(TIMER_VALUE);
    work();
    let end = read_reg(TIMER_VALUE);
    // The timer counts down and wraps at 2^32 ticks (171 G instructions).
    u64::from(start.wrapping_sub(end))
}

impl Platform for Board {
    fn name(&self) -> &'static str {
        "qemu-mps2-an386"
    }

    fn count_start(&mut self) -> Option<u32> {
        Some(read_reg(TIMER_VALUE))
    }

    // Out of line: the division's 16-byte result then stays out of the frame that runs the
    // timed inferences.
    #[inline(never)]
    fn count_since(&mut self, start: u32) -> u64 {
        // The timer counts down and wraps at 2^32 ticks (171 G instructions).
        let t = u64::from(start.wrapping_sub(read_reg(TIMER_VALUE)));
        div_rem_u64(t * self.calibration_instructions, self.calibration_ticks).0
    }

    fn stack_mark(&mut self) -> Option<u32> {
        Some(memory::stack_mark())
    }

    fn stack_since(&mut self, mark: u32) -> u32 {
        memory::stack_since(mark)
    }

    fn memory(&mut self) -> MemoryReport {
        memory::report()
    }
}

/// The calibration, for the start-up banner.
pub struct Calibration<'a>(pub &'a Board);

impl Calibration<'_> {
    /// Writes `calibration=I/T instructions_per_tick=X.XXX` (no `core::fmt`).
    pub fn write<W: Write>(&self, out: &mut W) -> fmt::Result {
        let b = self.0;
        let (milli, _) = div_rem_u64(b.calibration_instructions * 1000, b.calibration_ticks);
        let (units, frac) = div_rem_u64(milli, 1000);
        let frac = frac as u32;
        out.write_str("calibration=")?;
        write_u64(out, b.calibration_instructions)?;
        out.write_char('/')?;
        write_u64(out, b.calibration_ticks)?;
        out.write_str(" instructions_per_tick=")?;
        write_u64(out, units)?;
        out.write_char('.')?;
        for d in [frac / 100, frac / 10 % 10, frac % 10] {
            write_u64(out, u64::from(d))?;
        }
        Ok(())
    }
}

/// Reports `message` on the UART and ends the emulation with a failure status.
#[cfg_attr(feature = "compiled", allow(dead_code))]
pub fn fail(uart: &mut Uart, message: &[&str]) -> ! {
    stop(uart, |u| super::write_error(u, message))
}

/// Writes a report with `write`, then ends the emulation with a failure status.
fn stop(uart: &mut Uart, write: impl FnOnce(&mut Uart) -> fmt::Result) -> ! {
    let _ = write(uart);
    debug::exit(debug::EXIT_FAILURE);
    loop {
        cortex_m::asm::wfi();
    }
}

#[panic_handler]
fn panic(info: &PanicInfo<'_>) -> ! {
    // The main loop's UART handle is out of reach here; UART0 has no state to share.
    let uart = &mut Uart(());
    // The location only: formatting the message would link `core::fmt` (about 3 KB).
    stop(uart, |u| super::write_panic(u, info))
}
