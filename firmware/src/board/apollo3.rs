//! SparkFun Edge: Ambiq Apollo3 Blue (AMA3B1KK), Cortex-M4F at 48 MHz, 384 KB SRAM, 1 MB flash.
//!
//! - Console UART0 (0x4001_C000, a PL011-style UART) on pads 48 (TX) and 49 (RX), 115 200 baud,
//!   8N1, clocked at 24 MHz (HFRC / 2): divisor 24 MHz / (16 × 115 200) = 13.02 → 13 + 1/64.
//! - Blue LED on pad 37: the heartbeat, toggled each time SysTick wraps (2^24 core cycles,
//!   about 0.35 s) while the firmware waits for input. Red LED on pad 46: lit after a failure.
//! - No instruction counter: the DWT counts cycles, not instructions, so `bench` answers that
//!   it cannot (the QEMU board is where instruction counts come from).
//!
//! Registers come from `ambiq-apollo3-pac2` (svd2rust, builds on stable with cortex-m-rt 0.7).

use core::fmt::{self, Write};
use core::panic::PanicInfo;

use ambiq_apollo3_pac2 as pac;
use cortex_m::peripheral::syst::SystClkSource;
use cortex_m::peripheral::SYST;
use tflite_rs::protocol::{write_u64, MemoryReport, Platform};

use crate::memory;

/// Heartbeat LED (blue), pad 37: GPIO bank B bit 5.
const LED_HEARTBEAT: u32 = 1 << (37 - 32);
/// Failure LED (red), pad 46: GPIO bank B bit 14.
const LED_FAILURE: u32 = 1 << (46 - 32);

/// UART0, polled, with the LED heartbeat while it waits.
pub struct Uart {
    syst: Option<SYST>,
    led_on: bool,
}

fn uart0() -> &'static pac::uart0::RegisterBlock {
    // SAFETY: UART0's register block exists at this fixed address for the program's lifetime;
    // the firmware is single-threaded and only this module touches it.
    unsafe { &*pac::UART0::ptr() }
}

fn gpio() -> &'static pac::gpio::RegisterBlock {
    // SAFETY: as for `uart0`, for the GPIO block.
    unsafe { &*pac::GPIO::ptr() }
}

impl Uart {
    /// Waits for the next received byte, blinking the heartbeat LED meanwhile.
    pub fn read_byte(&mut self) -> u8 {
        let uart = uart0();
        while uart.fr.read().rxfe().bit_is_set() {
            if let Some(syst) = self.syst.as_mut() {
                if syst.has_wrapped() {
                    self.led_on = !self.led_on;
                    set_leds(LED_HEARTBEAT, self.led_on);
                }
            }
        }
        uart.dr.read().data().bits()
    }

    fn write_byte(&mut self, byte: u8) {
        let uart = uart0();
        while uart.fr.read().txff().bit_is_set() {}
        // SAFETY: DATA is an 8-bit field; any byte is a valid value.
        uart.dr.write(|w| unsafe { w.data().bits(byte) });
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

fn set_leds(mask: u32, on: bool) {
    let gpio = gpio();
    // SAFETY: WTSB/WTCB set or clear only the output bits written as 1; `mask` names LED pads.
    unsafe {
        if on {
            gpio.wtsb.write(|w| w.bits(mask));
        } else {
            gpio.wtcb.write(|w| w.bits(mask));
        }
    }
}

/// The board. It has no instruction counter.
pub struct Board {
    /// The core clock the firmware runs at (the reset default, HFRC).
    core_clock_hz: u32,
}

/// Powers UART0, routes pads 48/49 to it, sets 115 200 8N1, and makes pads 37/46 LED outputs.
pub fn init() -> (Uart, Board) {
    // SAFETY: `init` runs once, from `main`, before anything else uses the peripherals.
    let p = unsafe { pac::Peripherals::steal() };
    // SAFETY: as above, for the core peripherals.
    let core = unsafe { cortex_m::Peripherals::steal() };

    p.PWRCTRL.devpwren.modify(|_, w| w.pwruart0().set_bit());
    while p.PWRCTRL.devpwrstatus.read().hcpa().bit_is_clear() {}

    // Pad configuration is locked unless PADKEY holds the key.
    p.GPIO.padkey.write(|w| w.padkey().key());
    p.GPIO.padregm.modify(|_, w| {
        w.pad48fncsel().uart0tx();
        w.pad49fncsel().uart0rx();
        w.pad49inpen().set_bit()
    });
    p.GPIO.padregj.modify(|_, w| w.pad37fncsel().gpio37());
    p.GPIO.padregl.modify(|_, w| w.pad46fncsel().gpio46());
    p.GPIO.cfge.modify(|_, w| w.gpio37outcfg().pushpull());
    p.GPIO.cfgf.modify(|_, w| w.gpio46outcfg().pushpull());
    // SAFETY: writing 0 to PADKEY locks the pad configuration again.
    p.GPIO.padkey.write(|w| unsafe { w.bits(0) });
    set_leds(LED_HEARTBEAT | LED_FAILURE, false);

    let uart = &p.UART0;
    // SAFETY: 0 disables the UART while it is configured.
    uart.cr.write(|w| unsafe { w.bits(0) });
    uart.cr.write(|w| w.clken().set_bit().clksel()._24mhz());
    // SAFETY: 13 and 1 are the divisors for 115 200 baud from 24 MHz (module doc).
    uart.ibrd.write(|w| unsafe { w.divint().bits(13) });
    // SAFETY: as above.
    uart.fbrd.write(|w| unsafe { w.divfrac().bits(1) });
    // SAFETY: WLEN 3 is 8 data bits; FIFOs on, no parity, one stop bit.
    uart.lcrh
        .write(|w| unsafe { w.wlen().bits(3) }.fen().set_bit());
    uart.cr
        .modify(|_, w| w.uarten().set_bit().txe().set_bit().rxe().set_bit());

    let mut syst = core.SYST;
    syst.set_clock_source(SystClkSource::Core);
    syst.set_reload(0x00FF_FFFF);
    syst.clear_current();
    syst.enable_counter();

    (
        Uart {
            syst: Some(syst),
            led_on: false,
        },
        Board {
            core_clock_hz: 48_000_000,
        },
    )
}

impl Platform for Board {
    fn name(&self) -> &'static str {
        "sparkfun-edge-apollo3"
    }

    fn count_start(&mut self) -> Option<u32> {
        None
    }

    fn count_since(&mut self, _start: u32) -> u64 {
        0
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

/// The start-up banner's calibration field: this board has no instruction counter.
pub struct Calibration<'a>(pub &'a Board);

impl Calibration<'_> {
    /// Writes `instruction_counter=none core_clock_hz=N` (no `core::fmt`).
    pub fn write<W: Write>(&self, out: &mut W) -> fmt::Result {
        out.write_str("instruction_counter=none core_clock_hz=")?;
        write_u64(out, u64::from(self.0.core_clock_hz))
    }
}

/// Reports `message` on the UART, lights the red LED and halts.
#[cfg_attr(feature = "compiled", allow(dead_code))]
pub fn fail(uart: &mut Uart, message: &[&str]) -> ! {
    stop(uart, |u| super::write_error(u, message))
}

/// Writes a report with `write`, lights the red LED and halts.
fn stop(uart: &mut Uart, write: impl FnOnce(&mut Uart) -> fmt::Result) -> ! {
    let _ = write(uart);
    set_leds(LED_HEARTBEAT, false);
    set_leds(LED_FAILURE, true);
    loop {
        cortex_m::asm::wfi();
    }
}

#[panic_handler]
fn panic(info: &PanicInfo<'_>) -> ! {
    // The main loop's UART handle is out of reach here; UART0 needs no state to write.
    let uart = &mut Uart {
        syst: None,
        led_on: false,
    };
    // The location only: formatting the message would link `core::fmt` (about 3 KB).
    stop(uart, |u| super::write_panic(u, info))
}
