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

/// The int8 dot product's loop (label 1): one input word (r2, advancing to r3) widened with
/// the packed offset (r5) against one weight word of each of four rows (r0 for row 0, which
/// advances, rows 1..3 at r0 + r1, r0 + 2·r1, r0 + r4), summed into r6..r9 (rows 0..3) by
/// SMLAD; r10..r12 and lr are scratch. 25 instructions per 16 multiply-accumulates.
#[cfg(tflite_arm_dsp)]
macro_rules! dot4_loop {
    () => {
        concat!(
            "1:\n",
            "ldr lr, [r2], #4\n",
            "sxtab16 r10, r5, lr\n",
            "sxtab16 r11, r5, lr, ror #8\n",
            "ldr r12, [r0, r1]\n",
            "sxtb16 lr, r12\n",
            "sxtb16 r12, r12, ror #8\n",
            "smlad r7, lr, r10, r7\n",
            "smlad r7, r12, r11, r7\n",
            "ldr r12, [r0, r1, lsl #1]\n",
            "sxtb16 lr, r12\n",
            "sxtb16 r12, r12, ror #8\n",
            "smlad r8, lr, r10, r8\n",
            "smlad r8, r12, r11, r8\n",
            "ldr r12, [r0, r4]\n",
            "sxtb16 lr, r12\n",
            "sxtb16 r12, r12, ror #8\n",
            "smlad r9, lr, r10, r9\n",
            "smlad r9, r12, r11, r9\n",
            "ldr r12, [r0], #4\n",
            "sxtb16 lr, r12\n",
            "sxtb16 r12, r12, ror #8\n",
            "smlad r6, lr, r10, r6\n",
            "smlad r6, r12, r11, r6\n",
            "cmp r2, r3\n",
            "bne 1b\n",
        )
    };
}

/// Four sums over the input words from r2 to r3 words (r3 the word count on entry): r4 =
/// 3·stride (r1), r3 the input's end, r6-r9 zero, then [`dot4_loop`] unless there is no
/// word; label 2 follows.
#[cfg(tflite_arm_dsp)]
macro_rules! dot4_run {
    () => {
        concat!(
            "add r4, r1, r1, lsl #1\n",
            "add r3, r2, r3, lsl #2\n",
            "movs r6, #0\n",
            "movs r7, #0\n",
            "mov r8, #0\n",
            "mov r9, #0\n",
            "cmp r2, r3\n",
            "beq 2f\n",
            dot4_loop!(),
            "2:\n",
        )
    };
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
        dot4_run!(),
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

/// The frame and the passes of a whole-layer routine ([`fc_i8_layer`] and the hybrid
/// `fc_hybrid_layer`, whose arguments begin with the same eight words: w, stride, x,
/// words, off, tail, back, rows): saves the registers; [sp] the arguments, [sp+4] the pass's
/// first row c0, [sp+8] the tail step still to take. Label 10 starts a pass at c0 = min(c,
/// rows − 4), runs [`dot4_loop`] and the tail word's turn as [`dot4_words`] does; at label 3
/// the four sums are in r6-r9, r12 holds the arguments' address and r1 c0, for the epilogue.
#[cfg(tflite_arm_dsp)]
macro_rules! layer_passes {
    () => {
        concat!(
            "push {{r4-r11, lr}}\n",
            "sub sp, sp, #12\n",
            "str r0, [sp]\n",
            "movs r1, #0\n",
            "str r1, [sp, #4]\n",
            "10:\n",
            "ldr r12, [sp]\n",
            "ldr r1, [sp, #4]\n",
            "ldr r2, [r12, #28]\n",
            "subs r2, r2, #4\n",
            "cmp r1, r2\n",
            "it hi\n",
            "movhi r1, r2\n",
            "str r1, [sp, #4]\n",
            "ldr r3, [r12, #4]\n",
            "ldr r0, [r12, #0]\n",
            "mla r0, r1, r3, r0\n",
            "mov r1, r3\n",
            "ldr r2, [r12, #8]\n",
            "ldr r3, [r12, #12]\n",
            "ldr r5, [r12, #16]\n",
            "ldr r6, [r12, #24]\n",
            "str r6, [sp, #8]\n",
            dot4_run!(),
            "ldr lr, [sp, #8]\n",
            "cmp lr, #0\n",
            "beq 3f\n",
            "sub r0, r0, lr\n",
            "mov r10, #0\n",
            "str r10, [sp, #8]\n",
            "ldr r12, [sp]\n",
            "add r2, r12, #20\n",
            "add r3, r12, #24\n",
            "b 1b\n",
            "3:\n",
            "ldr r12, [sp]\n",
            "ldr r1, [sp, #4]\n",
        )
    };
}

/// After a pass's epilogue of a [`layer_passes`] routine (r1 = c0, r12 the arguments): the
/// next pass at c0 + 4, or the end.
#[cfg(tflite_arm_dsp)]
macro_rules! layer_next {
    () => {
        concat!(
            "adds r1, r1, #4\n",
            "str r1, [sp, #4]\n",
            "ldr r2, [r12, #28]\n",
            "cmp r1, r2\n",
            "blo 10b\n",
            "add sp, sp, #12\n",
            "pop {{r4-r11, pc}}\n",
        )
    };
}

/// Arguments of [`fc_i8_layer`]: a whole int8 FULLY_CONNECTED row block (one input row),
/// the dot products of [`dot4_words`] and the per-channel requantization after each pass.
#[cfg(tflite_arm_dsp)]
#[repr(C)]
struct FcI8Layer {
    /// Row 0's first weight; row r at `w + r · stride`.
    w: *const u8,
    /// Bytes per row (`n`, the input length).
    stride: usize,
    /// The input row.
    x: *const u8,
    /// Whole input words, `n / 4`.
    words: usize,
    /// The input offset in both 16-bit lanes ([`pack2`]).
    off: u32,
    /// The tail word ([`tail_word`]).
    tail: u32,
    /// 0, or `4 − n mod 4` (see [`Dot4::back`]).
    back: usize,
    /// Rows, at least 4.
    rows: usize,
    /// One i32 bias per row.
    bias: *const i32,
    /// One Q31 multiplier per row.
    multipliers: *const i32,
    /// One shift per row, each in −31..=−1.
    shifts: *const i8,
    /// One output per row.
    y: *mut i8,
    /// `zp_output`.
    output_offset: i32,
    /// The clamp's bounds.
    act_min: i32,
    act_max: i32,
}

/// One row's requantization in [`fc_i8_layer`]: the accumulator register plus the bias
/// (r2 advancing), TFLite's single-rounding `MultiplyByQuantizedMultiplier` for a shift s in
/// −31..=−1 as `⌊(⌊acc·M / 2^31⌋ >> (−1 − s)) + 1) / 2⌋` (SMULL, the high 33 bits' low word,
/// ASR, the rounding step; [`multiply_by_quantized_multiplier`]'s fast arm, which shows that
/// no step wraps for a multiplier above i32::MIN + 1), the output offset saturating (QADD,
/// r10), the clamp (r11, lr) and the byte store (r5 advancing). Multipliers at r3, shifts at
/// r4, both advancing; r0, r1 and r12 scratch.
///
/// [`multiply_by_quantized_multiplier`]: crate::micro::fixed_point::multiply_by_quantized_multiplier
#[cfg(tflite_arm_dsp)]
macro_rules! requantize_row {
    ($acc:literal) => {
        concat!(
            "ldr r0, [r2], #4\n",
            "add ",
            $acc,
            ", ",
            $acc,
            ", r0\n",
            "ldr r12, [r3], #4\n",
            "smull r0, r1, ",
            $acc,
            ", r12\n",
            "lsr r0, r0, #31\n",
            "orr r0, r0, r1, lsl #1\n",
            "ldrsb r1, [r4], #1\n",
            "mvn r1, r1\n",
            "asr r0, r0, r1\n",
            "adds r0, r0, #1\n",
            "asr r0, r0, #1\n",
            "qadd r0, r0, r10\n",
            "cmp r0, r11\n",
            "it lt\n",
            "movlt r0, r11\n",
            "cmp r0, lr\n",
            "it gt\n",
            "movgt r0, lr\n",
            "strb r0, [r5], #1\n",
        )
    };
}

/// The whole layer for one input row: four-row passes (rows c0..c0 + 4, c0 = min(c, rows −
/// 4), so when `rows` is not a multiple of 4 the last pass overlaps the one before and
/// writes its shared rows again, with the same values), each the loop of [`dot4_words`]
/// and its tail word, then the four rows requantized ([`requantize_row`]) and stored. Frame:
/// [sp] the arguments, [sp+4] c0, [sp+8] the tail step still to take.
///
/// # Safety
/// For every r < `a.rows` (at least 4): row r's `n = a.stride` weights at `a.w + r · n`
/// readable (`n ≥ 4`, `a.words = n / 4`, `a.back` as for [`dot4_words`]), `a.bias`,
/// `a.multipliers` and `a.shifts` readable and `a.y` writable for `a.rows` entries, `a.x`
/// readable for `4 · a.words` bytes; every shift in −31..=−1.
#[cfg(tflite_arm_dsp)]
#[unsafe(naked)]
unsafe extern "C" fn fc_i8_layer(a: *const FcI8Layer) {
    core::arch::naked_asm!(
        layer_passes!(),
        "ldr r2, [r12, #32]",
        "add r2, r2, r1, lsl #2",
        "ldr r3, [r12, #36]",
        "add r3, r3, r1, lsl #2",
        "ldr r4, [r12, #40]",
        "add r4, r4, r1",
        "ldr r5, [r12, #44]",
        "add r5, r5, r1",
        "ldr r10, [r12, #48]",
        "ldr r11, [r12, #52]",
        "ldr lr, [r12, #56]",
        requantize_row!("r6"),
        requantize_row!("r7"),
        requantize_row!("r8"),
        requantize_row!("r9"),
        "ldr r12, [sp]",
        "ldr r1, [sp, #4]",
        layer_next!(),
    )
}

/// One int8 FULLY_CONNECTED layer for [`fc_i8_layer`], its shapes checked once:
/// `y[r] = clamp(MBQM(Σ_d W[r, d] · (x[d] + offset) + bias[r], m[r], s[r]) + zp_out)` for
/// every row r of the `[rows, n]` int8 matrix, input row by input row ([`Self::run`]).
#[cfg(tflite_arm_dsp)]
pub(crate) struct FcI8Rows<'a> {
    a: FcI8Layer,
    offset: i32,
    /// The weights, bias, multipliers and shifts `a` points into.
    _borrows: core::marker::PhantomData<&'a [u8]>,
}

#[cfg(tflite_arm_dsp)]
impl<'a> FcI8Rows<'a> {
    /// `None` unless rows ≥ 4, n ≥ 4, the offset is in −127..=128 (it then has a
    /// [`tail_word`]), `w` holds `rows · n` bytes and `bias`, `multipliers` and `shifts`
    /// `rows` entries. The caller has checked that every (multiplier, shift) lies in the
    /// single-word range (shift −31..=−1, multiplier > i32::MIN + 1; outside it the results
    /// are wrong, though nothing outside the output row is written).
    #[inline(always)]
    pub(crate) fn new(
        (w, n, rows): (&'a [u8], usize, usize),
        offset: i32,
        (bias, multipliers, shifts): (&'a [i32], &'a [i32], &'a [i8]),
        (output_offset, act_min, act_max): (i32, i32, i32),
    ) -> Option<Self> {
        if rows < 4
            || n < 4
            || !(-127..=128).contains(&offset)
            || w.len() / n < rows
            || bias.len() < rows
            || multipliers.len() < rows
            || shifts.len() < rows
        {
            return None;
        }
        Some(FcI8Rows {
            a: FcI8Layer {
                w: w.as_ptr(),
                stride: n,
                x: core::ptr::null(),
                words: n / 4,
                off: pack2(offset),
                tail: 0,
                back: if n.is_multiple_of(4) { 0 } else { 4 - n % 4 },
                rows,
                bias: bias.as_ptr(),
                multipliers: multipliers.as_ptr(),
                shifts: shifts.as_ptr(),
                y: core::ptr::null_mut(),
                output_offset,
                act_min,
                act_max,
            },
            offset,
            _borrows: core::marker::PhantomData,
        })
    }

    /// One input row `x` (n bytes) into `y` (rows outputs); `false`, nothing written, for
    /// other lengths.
    #[inline(always)]
    pub(crate) fn run(&mut self, x: &[u8], y: &mut [i8]) -> bool {
        let Some(tail) = tail_word(x, self.offset) else {
            return false;
        };
        if x.len() != self.a.stride || y.len() != self.a.rows {
            return false;
        }
        self.a.x = x.as_ptr();
        self.a.y = y.as_mut_ptr();
        self.a.tail = tail;
        // SAFETY: `new` checked rows ≥ 4, n ≥ 4 and rows·n ≤ w.len(), so each row r < rows
        // spans w[r·n .. (r + 1)·n] (the words read its first 4·(n/4) bytes, the tail word
        // its last 4); bias, multipliers and shifts hold ≥ rows entries, all borrowed for
        // 'a; x holds n bytes and y exactly rows (checked here); the call writes only y (a
        // shift outside −31..=−1 only gives a wrong value: ASR takes any amount).
        unsafe { fc_i8_layer(&self.a) };
        true
    }
}

/// `start..start + bytes` lies inside `0..len` (no overflow).
#[cfg(all(tflite_arm_dsp, target_abi = "eabihf"))]
#[inline(always)]
pub(crate) fn fits(len: usize, start: usize, bytes: usize) -> bool {
    start <= len && bytes <= len - start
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
        let back = if n.is_multiple_of(4) { 0 } else { 4 - n % 4 };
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

/// Arguments of [`fc4_f32_groups`].
#[cfg(all(tflite_arm_dsp, target_abi = "eabihf"))]
#[repr(C)]
#[derive(Clone, Copy)]
struct FcF32 {
    /// Row 0 of the first group; rows follow at `n` values.
    w: *const u8,
    /// The `n` inputs.
    x: *const f32,
    /// Inputs per row.
    n: usize,
    /// Groups of four rows.
    groups: usize,
    /// Out: four values per group.
    y: *mut f32,
    /// Four bias values per group (advanced by `bias_step` bytes per group).
    bias: *const u8,
    /// 16 (8 for a float16 bias), or 0 to add the same four values (zeros) to every group.
    bias_step: usize,
    /// Bit 0: clamp below at `lo`; bit 1: clamp above at `hi`; bit 2 (float16 weights
    /// only): the bias is float16; bit 3 (with bit 1 clear, `hi` = `FLT_MAX` and `lo` =
    /// `−FLT_MAX` or 0): clamp to `[lo, hi]` where a result is not finite, tested once per
    /// group (`|y0 + y1 + y2 + y3| ≤ FLT_MAX` only when all four are finite), so that an
    /// overflow becomes `±FLT_MAX` as in TFLite's float FC for about 2 instructions a row
    /// instead of 4; after a group that fails the test the rest of the layer takes both
    /// exact clamps.
    clamp: u32,
    lo: f32,
    hi: f32,
}

/// Whole float FULLY_CONNECTED rows, four per group and then the `clamp >> 8` rows left
/// one by one (same order, loads and epilogue): for each group the four row sums
/// from +0.0 in ascending input order (eight inputs per VLDM, then blocks of 4, 2 and 1),
/// VMLA after VMLA, which rounds after the multiply and after the add (not fused), so each
/// sum is bit for bit the reference `acc += x[d] · w[d]`; then `+ bias` (VADD) and the
/// clamp `x < lo → lo`, then `x > hi → hi` (VCMP: a NaN compares false and passes; with
/// clamp bit 3, only for a group that is not all finite), four stores. 39 instructions per
/// 32 multiply-accumulates in the main loop.
///
/// # Safety
/// With `rows = 4 · groups + (clamp >> 8)`: `x` readable for `n ≥ 1` floats, `w` for
/// `rows · n`, `y` writable for `rows`, `bias` readable for `rows` floats when `bias_step`
/// is 16 (4 when it is 0); all 4-aligned (VLDM/VSTM).
#[cfg(all(tflite_arm_dsp, target_abi = "eabihf"))]
#[unsafe(naked)]
unsafe extern "C" fn fc4_f32_groups(a: *const FcF32) {
    core::arch::naked_asm!(
        ".fpu fpv4-sp-d16",
        "push {{r4-r11, lr}}",
        "vpush {{s16-s21}}",
        "ldr r1, [r0, #4]",
        "ldr r3, [r0, #8]",
        "ldr r4, [r0, #0]",
        "ldr r11, [r0, #12]",
        "ldr r8, [r0, #16]",
        "ldr r9, [r0, #20]",
        "ldr r10, [r0, #24]",
        "ldr lr, [r0, #28]",
        "vldr s20, [r0, #32]",
        "vldr s21, [r0, #36]",
        "movs r12, #0",
        "bic r0, r3, #7",
        "add r0, r1, r0, lsl #2",
        "lsls r3, r3, #2",
        "cmp r11, #0",
        "beq 10f",
        "1:",
        "add r5, r4, r3",
        "add r6, r5, r3",
        "add r7, r6, r3",
        "mov r2, r1",
        "vmov s0, s1, r12, r12",
        "vmov s2, s3, r12, r12",
        "cmp r2, r0",
        "beq 3f",
        "2:",
        "vldmia r2!, {{s4-s11}}",
        "vldmia r4!, {{s12-s19}}",
        "vmla.f32 s0, s4, s12",
        "vmla.f32 s0, s5, s13",
        "vmla.f32 s0, s6, s14",
        "vmla.f32 s0, s7, s15",
        "vmla.f32 s0, s8, s16",
        "vmla.f32 s0, s9, s17",
        "vmla.f32 s0, s10, s18",
        "vmla.f32 s0, s11, s19",
        "vldmia r5!, {{s12-s19}}",
        "vmla.f32 s1, s4, s12",
        "vmla.f32 s1, s5, s13",
        "vmla.f32 s1, s6, s14",
        "vmla.f32 s1, s7, s15",
        "vmla.f32 s1, s8, s16",
        "vmla.f32 s1, s9, s17",
        "vmla.f32 s1, s10, s18",
        "vmla.f32 s1, s11, s19",
        "vldmia r6!, {{s12-s19}}",
        "vmla.f32 s2, s4, s12",
        "vmla.f32 s2, s5, s13",
        "vmla.f32 s2, s6, s14",
        "vmla.f32 s2, s7, s15",
        "vmla.f32 s2, s8, s16",
        "vmla.f32 s2, s9, s17",
        "vmla.f32 s2, s10, s18",
        "vmla.f32 s2, s11, s19",
        "vldmia r7!, {{s12-s19}}",
        "vmla.f32 s3, s4, s12",
        "vmla.f32 s3, s5, s13",
        "vmla.f32 s3, s6, s14",
        "vmla.f32 s3, s7, s15",
        "vmla.f32 s3, s8, s16",
        "vmla.f32 s3, s9, s17",
        "vmla.f32 s3, s10, s18",
        "vmla.f32 s3, s11, s19",
        "cmp r2, r0",
        "bne 2b",
        "3:",
        "tst r3, #16",
        "beq 4f",
        "vldmia r2!, {{s4-s7}}",
        "vldmia r4!, {{s12-s15}}",
        "vmla.f32 s0, s4, s12",
        "vmla.f32 s0, s5, s13",
        "vmla.f32 s0, s6, s14",
        "vmla.f32 s0, s7, s15",
        "vldmia r5!, {{s12-s15}}",
        "vmla.f32 s1, s4, s12",
        "vmla.f32 s1, s5, s13",
        "vmla.f32 s1, s6, s14",
        "vmla.f32 s1, s7, s15",
        "vldmia r6!, {{s12-s15}}",
        "vmla.f32 s2, s4, s12",
        "vmla.f32 s2, s5, s13",
        "vmla.f32 s2, s6, s14",
        "vmla.f32 s2, s7, s15",
        "vldmia r7!, {{s12-s15}}",
        "vmla.f32 s3, s4, s12",
        "vmla.f32 s3, s5, s13",
        "vmla.f32 s3, s6, s14",
        "vmla.f32 s3, s7, s15",
        "4:",
        "tst r3, #8",
        "beq 5f",
        "vldmia r2!, {{s4-s5}}",
        "vldmia r4!, {{s12-s13}}",
        "vmla.f32 s0, s4, s12",
        "vmla.f32 s0, s5, s13",
        "vldmia r5!, {{s12-s13}}",
        "vmla.f32 s1, s4, s12",
        "vmla.f32 s1, s5, s13",
        "vldmia r6!, {{s12-s13}}",
        "vmla.f32 s2, s4, s12",
        "vmla.f32 s2, s5, s13",
        "vldmia r7!, {{s12-s13}}",
        "vmla.f32 s3, s4, s12",
        "vmla.f32 s3, s5, s13",
        "5:",
        "tst r3, #4",
        "beq 6f",
        "vldr s4, [r2]",
        "vldmia r4!, {{s12}}",
        "vmla.f32 s0, s4, s12",
        "vldmia r5!, {{s12}}",
        "vmla.f32 s1, s4, s12",
        "vldmia r6!, {{s12}}",
        "vmla.f32 s2, s4, s12",
        "vldmia r7!, {{s12}}",
        "vmla.f32 s3, s4, s12",
        "6:",
        "vldm r9, {{s4-s7}}",
        "add r9, r9, r10",
        "vadd.f32 s0, s0, s4",
        "vadd.f32 s1, s1, s5",
        "vadd.f32 s2, s2, s6",
        "vadd.f32 s3, s3, s7",
        "tst lr, #1",
        "beq 7f",
        "71:",
        "vcmp.f32 s0, s20",
        "vmrs APSR_nzcv, fpscr",
        "it mi",
        "vmovmi.f32 s0, s20",
        "vcmp.f32 s1, s20",
        "vmrs APSR_nzcv, fpscr",
        "it mi",
        "vmovmi.f32 s1, s20",
        "vcmp.f32 s2, s20",
        "vmrs APSR_nzcv, fpscr",
        "it mi",
        "vmovmi.f32 s2, s20",
        "vcmp.f32 s3, s20",
        "vmrs APSR_nzcv, fpscr",
        "it mi",
        "vmovmi.f32 s3, s20",
        "7:",
        "tst lr, #2",
        "bne 72f",
        "tst lr, #8",
        "beq 8f",
        "vadd.f32 s8, s0, s1",
        "vadd.f32 s9, s2, s3",
        "vadd.f32 s8, s8, s9",
        "vabs.f32 s8, s8",
        "vcmp.f32 s8, s21",
        "vmrs APSR_nzcv, fpscr",
        "bls 8f",
        // Not all finite: both exact clamps, for this group and (bits 0 and 1 set
        // from here on) the rest of the layer.
        "orr lr, lr, #3",
        "b 71b",
        "72:",
        "vcmp.f32 s0, s21",
        "vmrs APSR_nzcv, fpscr",
        "it gt",
        "vmovgt.f32 s0, s21",
        "vcmp.f32 s1, s21",
        "vmrs APSR_nzcv, fpscr",
        "it gt",
        "vmovgt.f32 s1, s21",
        "vcmp.f32 s2, s21",
        "vmrs APSR_nzcv, fpscr",
        "it gt",
        "vmovgt.f32 s2, s21",
        "vcmp.f32 s3, s21",
        "vmrs APSR_nzcv, fpscr",
        "it gt",
        "vmovgt.f32 s3, s21",
        "8:",
        "vstmia r8!, {{s0-s3}}",
        "mov r4, r7",
        "subs r11, r11, #1",
        "bne 1b",
        "10:",
        "lsrs r11, lr, #8",
        "beq 19f",
        "lsr r10, r10, #2",
        "11:",
        "mov r2, r1",
        "vmov s0, r12",
        "cmp r2, r0",
        "beq 13f",
        "12:",
        "vldmia r2!, {{s4-s11}}",
        "vldmia r4!, {{s12-s19}}",
        "vmla.f32 s0, s4, s12",
        "vmla.f32 s0, s5, s13",
        "vmla.f32 s0, s6, s14",
        "vmla.f32 s0, s7, s15",
        "vmla.f32 s0, s8, s16",
        "vmla.f32 s0, s9, s17",
        "vmla.f32 s0, s10, s18",
        "vmla.f32 s0, s11, s19",
        "cmp r2, r0",
        "bne 12b",
        "13:",
        "tst r3, #16",
        "beq 14f",
        "vldmia r2!, {{s4-s7}}",
        "vldmia r4!, {{s12-s15}}",
        "vmla.f32 s0, s4, s12",
        "vmla.f32 s0, s5, s13",
        "vmla.f32 s0, s6, s14",
        "vmla.f32 s0, s7, s15",
        "14:",
        "tst r3, #8",
        "beq 15f",
        "vldmia r2!, {{s4-s5}}",
        "vldmia r4!, {{s12-s13}}",
        "vmla.f32 s0, s4, s12",
        "vmla.f32 s0, s5, s13",
        "15:",
        "tst r3, #4",
        "beq 16f",
        "vldr s4, [r2]",
        "vldmia r4!, {{s12}}",
        "vmla.f32 s0, s4, s12",
        "16:",
        "vldr s4, [r9]",
        "add r9, r9, r10",
        "vadd.f32 s0, s0, s4",
        "tst lr, #1",
        "beq 17f",
        "vcmp.f32 s0, s20",
        "vmrs APSR_nzcv, fpscr",
        "it mi",
        "vmovmi.f32 s0, s20",
        "17:",
        "tst lr, #10",
        "beq 18f",
        "vcmp.f32 s0, s20",
        "vmrs APSR_nzcv, fpscr",
        "it mi",
        "vmovmi.f32 s0, s20",
        "vcmp.f32 s0, s21",
        "vmrs APSR_nzcv, fpscr",
        "it gt",
        "vmovgt.f32 s0, s21",
        "18:",
        "vstmia r8!, {{s0}}",
        "subs r11, r11, #1",
        "bne 11b",
        "19:",
        "vpop {{s16-s21}}",
        "pop {{r4-r11, pc}}",
    )
}

/// [`fc4_f32_groups`] with float16 weights, widened in the loop by VCVTB/VCVTT (exact:
/// FPSCR.AHP is cleared for the call, IEEE half, and restored after), eight inputs per
/// VLDM of four weight words, then blocks of 4 and 2 (`n` is even). Clamp bit 2: the bias
/// is float16 too (`bias_step` 8), read with word loads that may be unaligned (LDR, as
/// ARMv7-M allows with CCR.UNALIGN_TRP clear, its reset state) and widened the same way.
/// 71 instructions per 32 multiply-accumulates in the main loop.
///
/// # Safety
/// As [`fc4_f32_groups`] with `w` the words of `4 · groups · n / 2` halves, 4-aligned, `n`
/// even and ≥ 2; a float16 bias readable for 8 bytes plus `bias_step` per further group.
#[cfg(all(tflite_arm_dsp, target_abi = "eabihf"))]
#[unsafe(naked)]
unsafe extern "C" fn fc4_f16_groups(a: *const FcF32) {
    core::arch::naked_asm!(
        ".fpu fpv4-sp-d16",
        "push {{r4-r11, lr}}",
        "vpush {{s16-s25}}",
        "vmrs r12, fpscr",
        "str r12, [sp, #-8]!",
        "bic r12, r12, #0x4000000",
        "vmsr fpscr, r12",
        "ldr r1, [r0, #4]",
        "ldr r3, [r0, #8]",
        "ldr r4, [r0, #0]",
        "ldr r11, [r0, #12]",
        "ldr r8, [r0, #16]",
        "ldr r9, [r0, #20]",
        "ldr r10, [r0, #24]",
        "ldr lr, [r0, #28]",
        "vldr s24, [r0, #32]",
        "vldr s25, [r0, #36]",
        "bic r0, r3, #7",
        "add r0, r1, r0, lsl #2",
        "lsls r3, r3, #1",
        "1:",
        "movs r12, #0",
        "add r5, r4, r3",
        "add r6, r5, r3",
        "add r7, r6, r3",
        "mov r2, r1",
        "vmov s0, s1, r12, r12",
        "vmov s2, s3, r12, r12",
        "cmp r2, r0",
        "beq 3f",
        "2:",
        "vldmia r2!, {{s4-s11}}",
        "vldmia r4!, {{s12-s15}}",
        "vcvtb.f32.f16 s16, s12",
        "vcvtt.f32.f16 s17, s12",
        "vcvtb.f32.f16 s18, s13",
        "vcvtt.f32.f16 s19, s13",
        "vcvtb.f32.f16 s20, s14",
        "vcvtt.f32.f16 s21, s14",
        "vcvtb.f32.f16 s22, s15",
        "vcvtt.f32.f16 s23, s15",
        "vmla.f32 s0, s4, s16",
        "vmla.f32 s0, s5, s17",
        "vmla.f32 s0, s6, s18",
        "vmla.f32 s0, s7, s19",
        "vmla.f32 s0, s8, s20",
        "vmla.f32 s0, s9, s21",
        "vmla.f32 s0, s10, s22",
        "vmla.f32 s0, s11, s23",
        "vldmia r5!, {{s12-s15}}",
        "vcvtb.f32.f16 s16, s12",
        "vcvtt.f32.f16 s17, s12",
        "vcvtb.f32.f16 s18, s13",
        "vcvtt.f32.f16 s19, s13",
        "vcvtb.f32.f16 s20, s14",
        "vcvtt.f32.f16 s21, s14",
        "vcvtb.f32.f16 s22, s15",
        "vcvtt.f32.f16 s23, s15",
        "vmla.f32 s1, s4, s16",
        "vmla.f32 s1, s5, s17",
        "vmla.f32 s1, s6, s18",
        "vmla.f32 s1, s7, s19",
        "vmla.f32 s1, s8, s20",
        "vmla.f32 s1, s9, s21",
        "vmla.f32 s1, s10, s22",
        "vmla.f32 s1, s11, s23",
        "vldmia r6!, {{s12-s15}}",
        "vcvtb.f32.f16 s16, s12",
        "vcvtt.f32.f16 s17, s12",
        "vcvtb.f32.f16 s18, s13",
        "vcvtt.f32.f16 s19, s13",
        "vcvtb.f32.f16 s20, s14",
        "vcvtt.f32.f16 s21, s14",
        "vcvtb.f32.f16 s22, s15",
        "vcvtt.f32.f16 s23, s15",
        "vmla.f32 s2, s4, s16",
        "vmla.f32 s2, s5, s17",
        "vmla.f32 s2, s6, s18",
        "vmla.f32 s2, s7, s19",
        "vmla.f32 s2, s8, s20",
        "vmla.f32 s2, s9, s21",
        "vmla.f32 s2, s10, s22",
        "vmla.f32 s2, s11, s23",
        "vldmia r7!, {{s12-s15}}",
        "vcvtb.f32.f16 s16, s12",
        "vcvtt.f32.f16 s17, s12",
        "vcvtb.f32.f16 s18, s13",
        "vcvtt.f32.f16 s19, s13",
        "vcvtb.f32.f16 s20, s14",
        "vcvtt.f32.f16 s21, s14",
        "vcvtb.f32.f16 s22, s15",
        "vcvtt.f32.f16 s23, s15",
        "vmla.f32 s3, s4, s16",
        "vmla.f32 s3, s5, s17",
        "vmla.f32 s3, s6, s18",
        "vmla.f32 s3, s7, s19",
        "vmla.f32 s3, s8, s20",
        "vmla.f32 s3, s9, s21",
        "vmla.f32 s3, s10, s22",
        "vmla.f32 s3, s11, s23",
        "cmp r2, r0",
        "bne 2b",
        "3:",
        "tst r3, #8",
        "beq 4f",
        "vldmia r2!, {{s4-s7}}",
        "vldmia r4!, {{s12-s13}}",
        "vcvtb.f32.f16 s16, s12",
        "vcvtt.f32.f16 s17, s12",
        "vcvtb.f32.f16 s18, s13",
        "vcvtt.f32.f16 s19, s13",
        "vmla.f32 s0, s4, s16",
        "vmla.f32 s0, s5, s17",
        "vmla.f32 s0, s6, s18",
        "vmla.f32 s0, s7, s19",
        "vldmia r5!, {{s12-s13}}",
        "vcvtb.f32.f16 s16, s12",
        "vcvtt.f32.f16 s17, s12",
        "vcvtb.f32.f16 s18, s13",
        "vcvtt.f32.f16 s19, s13",
        "vmla.f32 s1, s4, s16",
        "vmla.f32 s1, s5, s17",
        "vmla.f32 s1, s6, s18",
        "vmla.f32 s1, s7, s19",
        "vldmia r6!, {{s12-s13}}",
        "vcvtb.f32.f16 s16, s12",
        "vcvtt.f32.f16 s17, s12",
        "vcvtb.f32.f16 s18, s13",
        "vcvtt.f32.f16 s19, s13",
        "vmla.f32 s2, s4, s16",
        "vmla.f32 s2, s5, s17",
        "vmla.f32 s2, s6, s18",
        "vmla.f32 s2, s7, s19",
        "vldmia r7!, {{s12-s13}}",
        "vcvtb.f32.f16 s16, s12",
        "vcvtt.f32.f16 s17, s12",
        "vcvtb.f32.f16 s18, s13",
        "vcvtt.f32.f16 s19, s13",
        "vmla.f32 s3, s4, s16",
        "vmla.f32 s3, s5, s17",
        "vmla.f32 s3, s6, s18",
        "vmla.f32 s3, s7, s19",
        "4:",
        "tst r3, #4",
        "beq 5f",
        "vldmia r2!, {{s4-s5}}",
        "vldmia r4!, {{s12}}",
        "vcvtb.f32.f16 s16, s12",
        "vcvtt.f32.f16 s17, s12",
        "vmla.f32 s0, s4, s16",
        "vmla.f32 s0, s5, s17",
        "vldmia r5!, {{s12}}",
        "vcvtb.f32.f16 s16, s12",
        "vcvtt.f32.f16 s17, s12",
        "vmla.f32 s1, s4, s16",
        "vmla.f32 s1, s5, s17",
        "vldmia r6!, {{s12}}",
        "vcvtb.f32.f16 s16, s12",
        "vcvtt.f32.f16 s17, s12",
        "vmla.f32 s2, s4, s16",
        "vmla.f32 s2, s5, s17",
        "vldmia r7!, {{s12}}",
        "vcvtb.f32.f16 s16, s12",
        "vcvtt.f32.f16 s17, s12",
        "vmla.f32 s3, s4, s16",
        "vmla.f32 s3, s5, s17",
        "5:",
        "tst lr, #4",
        "bne 6f",
        "vldm r9, {{s4-s7}}",
        "b 7f",
        "6:",
        "ldr r2, [r9]",
        "ldr r12, [r9, #4]",
        "vmov s6, s7, r2, r12",
        "vcvtb.f32.f16 s4, s6",
        "vcvtt.f32.f16 s5, s6",
        "vcvtb.f32.f16 s6, s7",
        "vcvtt.f32.f16 s7, s7",
        "7:",
        "add r9, r9, r10",
        "vadd.f32 s0, s0, s4",
        "vadd.f32 s1, s1, s5",
        "vadd.f32 s2, s2, s6",
        "vadd.f32 s3, s3, s7",
        "tst lr, #1",
        "beq 8f",
        "81:",
        "vcmp.f32 s0, s24",
        "vmrs APSR_nzcv, fpscr",
        "it mi",
        "vmovmi.f32 s0, s24",
        "vcmp.f32 s1, s24",
        "vmrs APSR_nzcv, fpscr",
        "it mi",
        "vmovmi.f32 s1, s24",
        "vcmp.f32 s2, s24",
        "vmrs APSR_nzcv, fpscr",
        "it mi",
        "vmovmi.f32 s2, s24",
        "vcmp.f32 s3, s24",
        "vmrs APSR_nzcv, fpscr",
        "it mi",
        "vmovmi.f32 s3, s24",
        "8:",
        "tst lr, #2",
        "bne 82f",
        "tst lr, #8",
        "beq 9f",
        "vadd.f32 s8, s0, s1",
        "vadd.f32 s9, s2, s3",
        "vadd.f32 s8, s8, s9",
        "vabs.f32 s8, s8",
        "vcmp.f32 s8, s25",
        "vmrs APSR_nzcv, fpscr",
        "bls 9f",
        // Not all finite: both exact clamps, for this group and (bits 0 and 1 set
        // from here on) the rest of the layer.
        "orr lr, lr, #3",
        "b 81b",
        "82:",
        "vcmp.f32 s0, s25",
        "vmrs APSR_nzcv, fpscr",
        "it gt",
        "vmovgt.f32 s0, s25",
        "vcmp.f32 s1, s25",
        "vmrs APSR_nzcv, fpscr",
        "it gt",
        "vmovgt.f32 s1, s25",
        "vcmp.f32 s2, s25",
        "vmrs APSR_nzcv, fpscr",
        "it gt",
        "vmovgt.f32 s2, s25",
        "vcmp.f32 s3, s25",
        "vmrs APSR_nzcv, fpscr",
        "it gt",
        "vmovgt.f32 s3, s25",
        "9:",
        "vstmia r8!, {{s0-s3}}",
        "mov r4, r7",
        "subs r11, r11, #1",
        "bne 1b",
        "ldr r12, [sp], #8",
        "vmsr fpscr, r12",
        "vpop {{s16-s25}}",
        "pop {{r4-r11, pc}}",
    )
}

/// Added to every row when a layer has no bias: `total + 0.0`, as the reference loop.
#[cfg(all(tflite_arm_dsp, target_abi = "eabihf"))]
static ZEROS: [f32; 4] = [0.0; 4];

/// A clamp for the assembly epilogues: `(flags, lo, hi)` with bit 0 for a lower bound, bit
/// 1 for an upper one.
#[cfg(all(tflite_arm_dsp, target_abi = "eabihf"))]
pub(crate) type Clamp = (u32, f32, f32);

/// The bias of a layer, as the assembly reads it.
#[cfg(all(tflite_arm_dsp, target_abi = "eabihf"))]
#[derive(Clone, Copy)]
pub(crate) enum Bias<'b> {
    /// No bias: `+ 0.0`.
    None,
    /// Native f32.
    F32(&'b [f32]),
    /// Little-endian float16 bytes, any alignment (float16 weights only).
    F16(&'b [u8]),
}

/// The weights of a layer, as the assembly reads them.
#[cfg(all(tflite_arm_dsp, target_abi = "eabihf"))]
#[derive(Clone, Copy)]
pub(crate) enum Weights<'w> {
    /// Native f32.
    F32(&'w [f32]),
    /// Little-endian float16 bytes (4-aligned start for the assembly).
    F16(&'w [u8]),
}

/// The bias fields of [`FcF32`]: pointer, bytes per value, step per group, clamp bit.
#[cfg(all(tflite_arm_dsp, target_abi = "eabihf"))]
#[inline(always)]
fn bias_fields(bias: Bias<'_>, rows: usize) -> Option<(*const u8, usize, usize, u32)> {
    match bias {
        Bias::None => Some((ZEROS.as_ptr().cast(), 0, 0, 0)),
        Bias::F32(b) => (b.len() >= rows).then_some((b.as_ptr().cast(), 4, 16, 0)),
        Bias::F16(b) => (b.len() >= 2 * rows).then_some((b.as_ptr(), 2, 8, 4)),
    }
}

/// One float FULLY_CONNECTED layer checked once for the assembly, then run per batch row:
/// `y[c] = clamp(Σ_d x[d] · w[c, d] + bias[c])` with `w` `[rows, n]`.
#[cfg(all(tflite_arm_dsp, target_abi = "eabihf"))]
pub(crate) struct Fc<'w> {
    a: FcF32,
    kernel: unsafe extern "C" fn(*const FcF32),
    rows: usize,
    /// Float16 layers with `rows % 4 != 0`: the last four rows again (the overlap is
    /// written twice, with the same bits), at these byte offsets of weights and bias.
    overlap: Option<(usize, usize)>,
    _data: core::marker::PhantomData<&'w [u8]>,
}

#[cfg(all(tflite_arm_dsp, target_abi = "eabihf"))]
impl<'w> Fc<'w> {
    /// `None` when the assembly does not take the layer: short slices, a float16 bias with
    /// f32 weights, float16 weights not 4-aligned, with odd `n` or fewer than four rows.
    #[inline(always)]
    pub(crate) fn new(
        w: Weights<'w>,
        bias: Bias<'w>,
        n: usize,
        rows: usize,
        clamp: Clamp,
    ) -> Option<Self> {
        if n == 0 || rows == 0 {
            return None;
        }
        let (b, bias_bytes, bias_step, half) = bias_fields(bias, rows)?;
        let last = rows - rows.min(4);
        let (kernel, wp, groups, rest, overlap) = match w {
            Weights::F32(w) if half == 0 && w.len() / n >= rows => (
                fc4_f32_groups as unsafe extern "C" fn(*const FcF32),
                w.as_ptr().cast::<u8>(),
                rows / 4,
                rows % 4,
                None,
            ),
            Weights::F16(w)
                if n.is_multiple_of(2)
                    && rows >= 4
                    && w.len() / (2 * n) >= rows
                    && (w.as_ptr() as usize).is_multiple_of(4) =>
            {
                let o = (!rows.is_multiple_of(4)).then_some((last * 2 * n, last * bias_bytes));
                (
                    fc4_f16_groups as unsafe extern "C" fn(*const FcF32),
                    w.as_ptr(),
                    rows / 4,
                    0,
                    o,
                )
            }
            _ => return None,
        };
        Some(Fc {
            a: FcF32 {
                w: wp,
                x: core::ptr::null(),
                n,
                groups,
                y: core::ptr::null_mut(),
                bias: b,
                bias_step,
                clamp: clamp.0 | half | (rest as u32) << 8,
                lo: clamp.1,
                hi: clamp.2,
            },
            kernel,
            rows,
            overlap,
            _data: core::marker::PhantomData,
        })
    }

    /// One batch row; nothing happens unless `x.len() == n` and `y.len() == rows`.
    #[inline(always)]
    pub(crate) fn run(&mut self, x: &[f32], y: &mut [f32]) {
        if x.len() != self.a.n || y.len() != self.rows {
            return;
        }
        self.a.x = x.as_ptr();
        self.a.y = y.as_mut_ptr();
        // SAFETY: `new` checked w (rows · n values, 4-aligned; n even for float16) and the
        // bias (rows values, or ZEROS with step 0) for `rows = 4 · groups + rest`; x and y
        // have n and rows values, f32 slices 4-aligned.
        unsafe { (self.kernel)(&self.a) };
        if let Some((wo, bo)) = self.overlap {
            // The arguments moved to the last four rows in place (not copied: the copy
            // would be one more block on the stack) and put back.
            let (w, bias, groups) = (self.a.w, self.a.bias, self.a.groups);
            self.a.w = w.wrapping_add(wo);
            self.a.bias = bias.wrapping_add(bo);
            self.a.y = self.a.y.wrapping_add(self.rows - 4);
            self.a.groups = 1;
            // SAFETY: as above, for the last four rows (rows ≥ 4 for float16).
            unsafe { (self.kernel)(&self.a) };
            (self.a.w, self.a.bias, self.a.groups) = (w, bias, groups);
        }
    }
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
