//! Flash and RAM use from the linker's symbols, and stack use by painting (any Cortex-M board).
//!
//! cortex-m-rt's `paint-stack` feature fills the whole stack (`_stack_end` up to `_stack_start`)
//! with [`PAINT`] before `main`. The deepest word no longer holding it is the high-water mark.
//! [`stack_mark`] repaints the free stack below its caller; [`stack_since`] then measures what
//! the caller's work used below that mark.

use core::ptr::{addr_of, read_volatile, write_volatile};

use tflite_rs::protocol::MemoryReport;

/// cortex-m-rt's `STACK_PAINT_VALUE`.
const PAINT: u32 = cortex_m_rt::STACK_PAINT_VALUE;

extern "C" {
    static __sdata: u32;
    static __edata: u32;
    static __sidata: u32;
    static __euninit: u32;
    static _stack_end: u32;
    static _stack_start: u32;
    static __vector_table: u32;
}

fn addr(symbol: *const u32) -> usize {
    symbol as usize
}

/// Deepest stack address seen so far by [`stack_mark`] before it repainted.
static mut DEEPEST: usize = usize::MAX;
/// Deepest stack address reached during start-up (set by [`start_up_done`]).
static mut DEEPEST_START_UP: usize = usize::MAX;

/// The lowest stack word that no longer holds the paint (or the stack top if none).
fn lowest_used() -> usize {
    // Taking the address of an extern static is safe; nothing reads the symbols themselves.
    let (bottom, top) = (addr(addr_of!(_stack_end)), addr(addr_of!(_stack_start)));
    let mut p = bottom;
    while p < top {
        // SAFETY: [bottom, top) is the stack region inside RAM, word aligned (cortex-m-rt asserts it).
        if unsafe { read_volatile(p as *const u32) } != PAINT {
            return p;
        }
        p += 4;
    }
    top
}

fn deepest() -> usize {
    let now = lowest_used();
    // SAFETY: single-threaded, no interrupts touch DEEPEST.
    let before = unsafe { *addr_of!(DEEPEST) };
    now.min(before)
}

fn stack_pointer() -> usize {
    let sp: usize;
    // SAFETY: reads the stack pointer register only.
    unsafe {
        core::arch::asm!("mov {}, sp", out(reg) sp, options(nomem, nostack, preserves_flags))
    };
    sp
}

/// Records the stack high-water mark of start-up and repaints the free stack, so that
/// [`report`] can tell start-up (model validation) and serving apart.
#[inline(never)]
pub fn start_up_done() {
    let deepest = lowest_used();
    // SAFETY: single-threaded, no interrupts touch DEEPEST_START_UP.
    unsafe { *core::ptr::addr_of_mut!(DEEPEST_START_UP) = deepest };
    repaint_below(stack_pointer());
}

// Inlined: a call would put its own frame in the region it paints.
#[inline(always)]
fn repaint_below(sp: usize) {
    let mut p = addr(addr_of!(_stack_end));
    while p < sp {
        // SAFETY: [_stack_end, sp) is stack memory below the live frames (nothing uses it now);
        // volatile word stores cannot be turned into a memset call that would itself use it.
        unsafe { write_volatile(p as *mut u32, PAINT) };
        p += 4;
    }
}

/// Repaints the free stack below the caller (keeping the high-water mark so far) and returns
/// the stack pointer there: the mark [`stack_since`] measures from.
#[inline(never)]
pub fn stack_mark() -> u32 {
    let keep = deepest();
    // SAFETY: single-threaded, no interrupts touch DEEPEST.
    unsafe { *core::ptr::addr_of_mut!(DEEPEST) = keep };
    let sp = stack_pointer();
    repaint_below(sp);
    sp as u32
}

/// The bytes of stack used below `mark` (from [`stack_mark`]) since it was taken.
pub fn stack_since(mark: u32) -> u32 {
    let sp = mark as usize;
    (sp - lowest_used().min(sp)) as u32
}

/// Flash, static RAM and the stack high-water mark since reset.
pub fn report() -> MemoryReport {
    let (flash_start, sdata, edata, sidata, euninit, stack_top) = (
        addr(addr_of!(__vector_table)),
        addr(addr_of!(__sdata)),
        addr(addr_of!(__edata)),
        addr(addr_of!(__sidata)),
        addr(addr_of!(__euninit)),
        addr(addr_of!(_stack_start)),
    );
    let flash_end = sidata + (edata - sdata);
    let serving = deepest();
    // SAFETY: single-threaded, no interrupts touch DEEPEST_START_UP.
    let start_up = unsafe { *addr_of!(DEEPEST_START_UP) };
    MemoryReport {
        flash: (flash_end - flash_start) as u32,
        ram_static: (euninit - sdata) as u32,
        stack_peak: (stack_top - serving.min(start_up)) as u32,
        stack_start_up: (stack_top - start_up.min(stack_top)) as u32,
        stack_serving: (stack_top - serving) as u32,
    }
}
