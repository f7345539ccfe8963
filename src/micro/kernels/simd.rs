//! Packed 16-bit arithmetic of the Cortex-M4 DSP extension: sign-extend two bytes of a word
//! into two 16-bit lanes (adding a packed offset on the way), and the dual 16-bit
//! multiply-accumulate. On `thumbv7em` each helper is one instruction (inline assembly); on
//! other targets (and in the host tests) a lane-by-lane emulation gives the same bits.

/// An i32 offset in both 16-bit lanes (wrapping to 16 bits, as the instructions do).
#[inline(always)]
pub(crate) fn pack2(offset: i32) -> u32 {
    (offset as u32 & 0xffff).wrapping_mul(0x0001_0001)
}

#[cfg(not(tflite_arm_dsp))]
#[inline(always)]
fn lane(word: u32, byte: u32) -> u32 {
    ((word >> (8 * byte)) as u8 as i8 as i16) as u16 as u32
}

#[cfg(not(tflite_arm_dsp))]
#[inline(always)]
fn add16(a: u32, b: u32) -> u32 {
    let lo = (a as u16).wrapping_add(b as u16) as u32;
    let hi = ((a >> 16) as u16).wrapping_add((b >> 16) as u16) as u32;
    lo | hi << 16
}

/// Bytes 0 and 2 of `x`, sign-extended, each plus the matching lane of `a` (SXTAB16).
#[inline(always)]
pub(crate) fn ext_even_add(a: u32, x: u32) -> u32 {
    #[cfg(tflite_arm_dsp)]
    {
        let r: u32;
        // SAFETY: register-only arithmetic; no memory, stack or flags touched.
        unsafe {
            core::arch::asm!("sxtab16 {0}, {1}, {2}", lateout(reg) r, in(reg) a, in(reg) x,
                options(pure, nomem, nostack, preserves_flags));
        }
        r
    }
    #[cfg(not(tflite_arm_dsp))]
    add16(a, lane(x, 0) | lane(x, 2) << 16)
}

/// Bytes 1 and 3 of `x`, sign-extended, each plus the matching lane of `a` (SXTAB16, ROR 8).
#[inline(always)]
pub(crate) fn ext_odd_add(a: u32, x: u32) -> u32 {
    #[cfg(tflite_arm_dsp)]
    {
        let r: u32;
        // SAFETY: register-only arithmetic; no memory, stack or flags touched.
        unsafe {
            core::arch::asm!("sxtab16 {0}, {1}, {2}, ror #8", lateout(reg) r, in(reg) a, in(reg) x,
                options(pure, nomem, nostack, preserves_flags));
        }
        r
    }
    #[cfg(not(tflite_arm_dsp))]
    add16(a, lane(x, 1) | lane(x, 3) << 16)
}

/// Bytes 0 and 2 of `x`, sign-extended to 16-bit lanes (SXTB16).
#[inline(always)]
pub(crate) fn ext_even(x: u32) -> u32 {
    #[cfg(tflite_arm_dsp)]
    {
        let r: u32;
        // SAFETY: register-only arithmetic; no memory, stack or flags touched.
        unsafe {
            core::arch::asm!("sxtb16 {0}, {1}", lateout(reg) r, in(reg) x,
                options(pure, nomem, nostack, preserves_flags));
        }
        r
    }
    #[cfg(not(tflite_arm_dsp))]
    {
        lane(x, 0) | lane(x, 2) << 16
    }
}

/// Bytes 1 and 3 of `x`, sign-extended to 16-bit lanes (SXTB16, ROR 8).
#[inline(always)]
pub(crate) fn ext_odd(x: u32) -> u32 {
    #[cfg(tflite_arm_dsp)]
    {
        let r: u32;
        // SAFETY: register-only arithmetic; no memory, stack or flags touched.
        unsafe {
            core::arch::asm!("sxtb16 {0}, {1}, ror #8", lateout(reg) r, in(reg) x,
                options(pure, nomem, nostack, preserves_flags));
        }
        r
    }
    #[cfg(not(tflite_arm_dsp))]
    {
        lane(x, 1) | lane(x, 3) << 16
    }
}

/// `acc + a.lo·b.lo + a.hi·b.hi` over signed 16-bit lanes, wrapping (SMLAD).
#[inline(always)]
pub(crate) fn smlad(a: u32, b: u32, acc: i32) -> i32 {
    #[cfg(tflite_arm_dsp)]
    {
        let r: i32;
        // SAFETY: register-only arithmetic; SMLAD may set the sticky Q flag, which nothing
        // reads, so flags are not declared preserved.
        unsafe {
            core::arch::asm!("smlad {0}, {1}, {2}, {3}", lateout(reg) r, in(reg) a, in(reg) b,
                in(reg) acc, options(pure, nomem, nostack));
        }
        r
    }
    #[cfg(not(tflite_arm_dsp))]
    {
        let lo = i32::from(a as u16 as i16) * i32::from(b as u16 as i16);
        let hi = i32::from((a >> 16) as u16 as i16) * i32::from((b >> 16) as u16 as i16);
        acc.wrapping_add(lo).wrapping_add(hi)
    }
}

/// Arguments and results of [`dot4_words`].
#[cfg(tflite_arm_dsp)]
#[repr(C)]
pub(crate) struct Dot4 {
    /// First byte of row 0; rows 1..3 follow at `stride`.
    pub w: *const u8,
    /// Bytes between rows.
    pub stride: usize,
    /// First byte of the input.
    pub x: *const u8,
    /// Input words (4 bytes each) to consume.
    pub words: usize,
    /// The input offset in both 16-bit lanes ([`pack2`]).
    pub off: u32,
    /// The tail word: four input bytes that meet the four weight bytes ending `back` bytes
    /// after the last word (bytes that were already counted are the negated offset, so they
    /// add zero).
    pub tail: u32,
    /// 0 for no tail word; else how far the weights step back before the tail word
    /// (4 − n mod 4). Cleared by the call.
    pub back: usize,
    /// Out: the four wrapping i32 sums.
    pub acc: [i32; 4],
}

/// Four rows times `words` input words, then the optional tail word: the inner loop of the
/// int8 dot product, 25 instructions per 16 multiply-accumulates, with all 14 usable
/// registers (hence a naked function: inline assembly may not take r7, the Thumb frame
/// pointer). Rows 1..3 are addressed from row 0's pointer (`stride`, `2·stride`,
/// `3·stride`), so one pointer advances. The tail runs through the same loop once more,
/// with the input pointer at the struct's `tail` field and the weights stepped back.
///
/// # Safety
/// `a.x` must be readable for `4 · a.words` bytes and, for each r in 0..4,
/// `a.w + r · a.stride` for `4 · a.words` bytes, and for `4 · a.words + 4 − a.back` bytes
/// when `a.back` is not 0 (then `a.back` ≤ 4 ≤ `4 · a.words + 4 − a.back`).
#[cfg(tflite_arm_dsp)]
#[unsafe(naked)]
pub(crate) unsafe extern "C" fn dot4_words(a: *mut Dot4) {
    core::arch::naked_asm!(
        "push {{r4-r11, lr}}",
        "push {{r0}}",
        "ldr r1, [r0, #4]",
        "ldr r2, [r0, #8]",
        "ldr r3, [r0, #12]",
        "ldr r5, [r0, #16]",
        "ldr r0, [r0, #0]",
        "add r4, r1, r1, lsl #1",
        "add r3, r2, r3, lsl #2",
        "movs r6, #0",
        "movs r7, #0",
        "mov r8, #0",
        "mov r9, #0",
        "cmp r2, r3",
        "beq 2f",
        "1:",
        "ldr lr, [r2], #4",
        "sxtab16 r10, r5, lr",
        "sxtab16 r11, r5, lr, ror #8",
        "ldr r12, [r0, r1]",
        "sxtb16 lr, r12",
        "sxtb16 r12, r12, ror #8",
        "smlad r7, lr, r10, r7",
        "smlad r7, r12, r11, r7",
        "ldr r12, [r0, r1, lsl #1]",
        "sxtb16 lr, r12",
        "sxtb16 r12, r12, ror #8",
        "smlad r8, lr, r10, r8",
        "smlad r8, r12, r11, r8",
        "ldr r12, [r0, r4]",
        "sxtb16 lr, r12",
        "sxtb16 r12, r12, ror #8",
        "smlad r9, lr, r10, r9",
        "smlad r9, r12, r11, r9",
        "ldr r12, [r0], #4",
        "sxtb16 lr, r12",
        "sxtb16 r12, r12, ror #8",
        "smlad r6, lr, r10, r6",
        "smlad r6, r12, r11, r6",
        "cmp r2, r3",
        "bne 1b",
        "2:",
        "ldr r12, [sp]",
        "ldr lr, [r12, #24]",
        "cmp lr, #0",
        "beq 3f",
        "sub r0, r0, lr",
        "mov r10, #0",
        "str r10, [r12, #24]",
        "add r2, r12, #20",
        "add r3, r12, #24",
        "b 1b",
        "3:",
        "pop {{r0}}",
        "add r0, r0, #28",
        "stm r0, {{r6-r9}}",
        "pop {{r4-r11, pc}}",
    )
}

/// Four-row passes over one `[rows, n]` int8 matrix against one input: the call's
/// arguments are set up once, each pass only moves the weight pointer.
#[cfg(tflite_arm_dsp)]
pub(crate) struct Dot4Rows<'a> {
    a: Dot4,
    w: &'a [u8],
    rows: usize,
    back: usize,
}

#[cfg(tflite_arm_dsp)]
impl<'a> Dot4Rows<'a> {
    /// `None` unless `rows ≥ 4`, `n = x.len() ≥ 4` and `w` holds `rows · n` bytes; the
    /// offset packed by [`pack2`], `tail` from [`tail_word`].
    #[inline(always)]
    pub(crate) fn new(w: &'a [u8], rows: usize, x: &'a [u8], off: u32, tail: u32) -> Option<Self> {
        let n = x.len();
        if rows < 4 || n < 4 || w.len() / n < rows {
            return None;
        }
        let back = if n % 4 == 0 { 0 } else { 4 - n % 4 };
        Some(Dot4Rows {
            a: Dot4 {
                w: w.as_ptr(),
                stride: n,
                x: x.as_ptr(),
                words: n / 4,
                off,
                tail,
                back,
                acc: [0; 4],
            },
            w,
            rows,
            back,
        })
    }

    /// `(c0, [Σ_{d < n} W[c0 + r, d] · (x[d] + offset)] for r = 0..4)` with `c0` =
    /// min(c, rows − 4).
    #[inline(always)]
    pub(crate) fn pass(&mut self, c: usize) -> (usize, [i32; 4]) {
        let c0 = c.min(self.rows - 4);
        let n = self.a.stride;
        self.a.w = self.w[c0 * n..].as_ptr();
        self.a.back = self.back;
        // SAFETY: `new` checked rows·n ≤ w.len() and n ≥ 4; with c0 + 4 ≤ rows, each row
        // c0 + r spans w[(c0 + r)·n .. (c0 + r + 1)·n] ⊂ w; the words read its first
        // 4·(n/4) bytes and the tail word its last 4; x holds n bytes; `self.a` is a valid
        // exclusive reference.
        unsafe { dot4_words(&mut self.a) };
        (c0, self.a.acc)
    }
}

/// The same sums as the DSP [`Dot4Rows`], lane by lane through the emulated
/// instructions, in the same order (words, then the tail word against the weights ending
/// each row).
#[cfg(not(tflite_arm_dsp))]
pub(crate) struct Dot4Rows<'a> {
    w: &'a [u8],
    rows: usize,
    x: &'a [u8],
    off: u32,
    tail: u32,
}

#[cfg(not(tflite_arm_dsp))]
impl<'a> Dot4Rows<'a> {
    /// `None` unless `rows ≥ 4`, `n = x.len() ≥ 4` and `w` holds `rows · n` bytes.
    #[inline(always)]
    pub(crate) fn new(w: &'a [u8], rows: usize, x: &'a [u8], off: u32, tail: u32) -> Option<Self> {
        let n = x.len();
        if rows < 4 || n < 4 || w.len() / n < rows {
            return None;
        }
        Some(Dot4Rows {
            w,
            rows,
            x,
            off,
            tail,
        })
    }

    /// `(c0, the sums of rows c0 .. c0 + 4)` with `c0` = min(c, rows − 4).
    #[inline(always)]
    pub(crate) fn pass(&mut self, c: usize) -> (usize, [i32; 4]) {
        let (x, n) = (self.x, self.x.len());
        let c0 = c.min(self.rows - 4);
        let w = &self.w[c0 * n..];
        let mut acc = [0i32; 4];
        let word =
            |b: &[u8], at: usize| u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]]);
        let mut step = |xv: u32, at: usize| {
            let (xe, xo) = (ext_even_add(self.off, xv), ext_odd_add(self.off, xv));
            for (r, a) in acc.iter_mut().enumerate() {
                let wv = word(w, r * n + at);
                *a = smlad(ext_even(wv), xe, *a);
                *a = smlad(ext_odd(wv), xo, *a);
            }
        };
        for k in 0..n / 4 {
            step(word(x, 4 * k), 4 * k);
        }
        if n % 4 != 0 {
            step(self.tail, n - 4);
        }
        (c0, acc)
    }
}

/// The input word that goes with the last four weights of each row when `x.len()` is not a
/// multiple of 4: `x[n − 4 .. n]` with the first `4 − n mod 4` bytes (already counted by the
/// last whole word) replaced by `−offset`, which the offset brings to zero. `None` when
/// `x` is shorter than 4 or `−offset` is not an int8.
#[inline(always)]
pub(crate) fn tail_word(x: &[u8], offset: i32) -> Option<u32> {
    let n = x.len();
    if n < 4 || !(-127..=128).contains(&offset) {
        return None;
    }
    let word = u32::from_le_bytes([x[n - 4], x[n - 3], x[n - 2], x[n - 1]]);
    let pad = u32::from(offset.wrapping_neg() as i8 as u8).wrapping_mul(0x0101_0101);
    // The low 4 − n mod 4 bytes (none when n mod 4 = 0) become the pad.
    let keep = match n % 4 {
        0 => u32::MAX,
        t => u32::MAX << (8 * (4 - t)),
    };
    Some(word & keep | pad & !keep)
}

/// Arguments and results of [`dot4_f32_quads`].
#[cfg(all(tflite_arm_dsp, target_abi = "eabihf"))]
#[repr(C)]
struct DotF4 {
    w: *const f32,
    stride: usize,
    x: *const f32,
    quads: usize,
    acc: [f32; 4],
}

/// Four float rows times `4 · quads` inputs: VLDM four inputs and four weights of a row,
/// then four VMLA into that row's sum (23 instructions per 16 multiply-accumulates). VMLA
/// rounds after the multiply and after the add, so each row's sum is bit for bit the
/// reference `acc += x[d] · w[d]` in ascending `d`.
///
/// # Safety
/// `a.x` must be 4-aligned and readable for `4 · a.quads` floats, and so must each row
/// `a.w + r · a.stride` (`stride` in floats), r in 0..4.
#[cfg(all(tflite_arm_dsp, target_abi = "eabihf"))]
#[unsafe(naked)]
unsafe extern "C" fn dot4_f32_quads(a: *mut DotF4) {
    core::arch::naked_asm!(
        ".fpu fpv4-sp-d16",
        "push {{r4-r7, lr}}",
        "ldr r1, [r0, #4]",
        "ldr r2, [r0, #8]",
        "ldr r3, [r0, #12]",
        "ldr r4, [r0, #0]",
        "add r5, r4, r1, lsl #2",
        "add r6, r5, r1, lsl #2",
        "add r7, r6, r1, lsl #2",
        "add r3, r2, r3, lsl #4",
        "vldr s0, [r0, #16]",
        "vldr s1, [r0, #20]",
        "vldr s2, [r0, #24]",
        "vldr s3, [r0, #28]",
        "cmp r2, r3",
        "beq 2f",
        "1:",
        "vldmia r2!, {{s4-s7}}",
        "vldmia r4!, {{s8-s11}}",
        "vmla.f32 s0, s4, s8",
        "vmla.f32 s0, s5, s9",
        "vmla.f32 s0, s6, s10",
        "vmla.f32 s0, s7, s11",
        "vldmia r5!, {{s8-s11}}",
        "vmla.f32 s1, s4, s8",
        "vmla.f32 s1, s5, s9",
        "vmla.f32 s1, s6, s10",
        "vmla.f32 s1, s7, s11",
        "vldmia r6!, {{s8-s11}}",
        "vmla.f32 s2, s4, s8",
        "vmla.f32 s2, s5, s9",
        "vmla.f32 s2, s6, s10",
        "vmla.f32 s2, s7, s11",
        "vldmia r7!, {{s8-s11}}",
        "vmla.f32 s3, s4, s8",
        "vmla.f32 s3, s5, s9",
        "vmla.f32 s3, s6, s10",
        "vmla.f32 s3, s7, s11",
        "cmp r2, r3",
        "bne 1b",
        "2:",
        "vstr s0, [r0, #16]",
        "vstr s1, [r0, #20]",
        "vstr s2, [r0, #24]",
        "vstr s3, [r0, #28]",
        "pop {{r4-r7, pc}}",
    )
}

/// The four row sums of [`dot4_f32_quads`] over the first `4 · (x.len() / 4)` inputs,
/// continuing from `acc`; `None` if a row would run past `w`.
#[cfg(all(tflite_arm_dsp, target_abi = "eabihf"))]
#[inline(always)]
pub(crate) fn dot4_f32(w: &[f32], stride: usize, x: &[f32], acc: [f32; 4]) -> Option<[f32; 4]> {
    let quads = x.len() / 4;
    if stride < 4 * quads || w.len() < 3 * stride + 4 * quads {
        return None;
    }
    let mut a = DotF4 {
        w: w.as_ptr(),
        stride,
        x: x.as_ptr(),
        quads,
        acc,
    };
    // SAFETY: checked above: row r spans w[r·stride .. r·stride + 4·quads] ⊂ w and x holds
    // 4·quads floats; `&[f32]` is 4-aligned, as VLDM needs.
    unsafe { dot4_f32_quads(&mut a) };
    Some(a.acc)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lanes_by_hand() {
        // bytes (little-endian) 0x80 = -128, 0x7f = 127, 0xff = -1, 0x01 = 1.
        let x = u32::from_le_bytes([0x80, 0x7f, 0xff, 0x01]);
        assert_eq!(ext_even(x), 0xffff_ff80); // lanes -128, -1
        assert_eq!(ext_odd(x), 0x0001_007f); // lanes 127, 1
        let off = pack2(128);
        assert_eq!(ext_even_add(off, x), 0x007f_0000); // 0, 127
        assert_eq!(ext_odd_add(off, x), 0x0081_00ff); // 255, 129
        assert_eq!(pack2(-1), 0xffff_ffff);
        // (-128)·(-128) + (-1)·(-1) + 5.
        assert_eq!(smlad(ext_even(x), ext_even(x), 5), 16384 + 1 + 5);
        assert_eq!(
            smlad(0x7fff_7fff, 0x7fff_7fff, i32::MAX),
            i32::MAX.wrapping_add(2 * 32767 * 32767)
        );
    }
}
