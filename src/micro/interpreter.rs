//! The interpreter: a model, an arena, and a straight loop over the planned kernels.

use core::ops::Range;

use super::double::product_ratio;
use super::fixed_point::{quantize_multiplier, single_word_range};
#[cfg(feature = "elementwise")]
use super::kernels::Broadcast;
use super::kernels::{
    self, FloatActivation, FloatData, FloatUnary, Int8FcParams, Requantize, WeightScales,
};
use super::model::{Fc, Kernel, Location, LutFunction, Model, Requant, TensorMeta, ARENA_ALIGN};
use super::types::{ElementType, InterpreterError, MAX_OPERATORS, MAX_TENSORS};

/// Runs a validated [`Model`] in a caller-provided arena; allocates nothing.
///
/// The arena holds the planned activations, the scratch of hybrid kernels and the
/// per-channel multipliers; its start is aligned internally, so any `&mut [u8]` of at least
/// [`Model::arena_size`] bytes works. Graph inputs keep their values across `invoke`.
///
/// `T` and `O` are the model view's capacity (see [`Model`]); they default to the library's.
#[derive(Debug)]
pub struct Interpreter<'m, 'a, const T: usize = MAX_TENSORS, const O: usize = MAX_OPERATORS> {
    model: &'m Model<'m, T, O>,
    pub(crate) arena: &'a mut [u8],
    /// Bit i: operator i (< 64) is a per-channel int8 FC whose every multiplier and shift
    /// lies in the single-word range ([`kernels::fully_connected_i8_in_range`]).
    in_range: u64,
}

/// Splits `arena` into disjoint mutable regions, one per range (empty ranges give empty
/// slices); `None` if two non-empty ranges overlap or one runs past the end.
fn carve<const N: usize>(arena: &mut [u8], ranges: [Range<usize>; N]) -> Option<[&mut [u8]; N]> {
    carve_inline(arena, ranges)
}

/// [`carve`] in its caller's frame: for the float FC whose weights are in the arena (a
/// DEQUANTIZE's output), where a frame of its own made the deepest stack of the inference.
#[inline(always)]
fn carve_inline<'x, const N: usize>(
    arena: &'x mut [u8],
    ranges: [Range<usize>; N],
) -> Option<[&'x mut [u8]; N]> {
    // The ranges' indices by start (insertion sort: N is at most four, and no sort routine
    // gets linked), then one pass that cuts each non-empty range off the rest.
    let mut order = [0usize; N];
    for k in 0..N {
        let mut j = k;
        while j > 0 && ranges[order[j - 1]].start > ranges[k].start {
            order[j] = order[j - 1];
            j -= 1;
        }
        order[j] = k;
    }
    let mut out: [&'x mut [u8]; N] = core::array::from_fn(|_| <&mut [u8]>::default());
    let mut rest: &'x mut [u8] = arena;
    let mut pos = 0usize;
    for &i in order.iter() {
        let r = &ranges[i];
        if r.is_empty() {
            continue;
        }
        let skip = r.start.checked_sub(pos)?;
        let (_, after) = core::mem::take(&mut rest).split_at_mut_checked(skip)?;
        let (mine, after) = after.split_at_mut_checked(r.len())?;
        out[i] = mine;
        rest = after;
        pos = r.end;
    }
    Some(out)
}

/// [`carve`] for two ranges, without sorting (`None` if both are non-empty and overlap, or
/// one runs past the end).
#[inline(always)]
fn split2(arena: &mut [u8], a: Range<usize>, b: Range<usize>) -> Option<[&mut [u8]; 2]> {
    if a.is_empty() || b.is_empty() {
        let r = if a.is_empty() { b.clone() } else { a.clone() };
        let one: &mut [u8] = if r.is_empty() {
            &mut []
        } else {
            arena.get_mut(r)?
        };
        return Some(if a.is_empty() {
            [&mut [], one]
        } else {
            [one, &mut []]
        });
    }
    if a.end <= b.start {
        let (lo, hi) = arena.split_at_mut_checked(b.start)?;
        Some([lo.get_mut(a)?, hi.get_mut(..b.len())?])
    } else if b.end <= a.start {
        let (lo, hi) = arena.split_at_mut_checked(a.start)?;
        Some([hi.get_mut(..a.len())?, lo.get_mut(b)?])
    } else {
        None
    }
}

fn f32s(op: usize, b: &[u8]) -> Result<&[f32], InterpreterError> {
    bytemuck::try_cast_slice(b).map_err(|_| InterpreterError::Internal { op })
}

fn f32s_mut(op: usize, b: &mut [u8]) -> Result<&mut [f32], InterpreterError> {
    bytemuck::try_cast_slice_mut(b).map_err(|_| InterpreterError::Internal { op })
}

/// The float function a lookup table holds.
fn lut_function(func: LutFunction) -> fn(f32) -> f32 {
    match func {
        LutFunction::Logistic => kernels::logistic_plain,
        LutFunction::Tanh => super::math::tanh_f32,
        #[cfg(feature = "elementwise")]
        LutFunction::Gelu(false) => |x| kernels::gelu(x, false),
        #[cfg(feature = "elementwise")]
        LutFunction::Gelu(true) => |x| kernels::gelu(x, true),
        #[cfg(feature = "elementwise")]
        LutFunction::Exp => super::math::exp_f32,
        #[cfg(feature = "elementwise")]
        LutFunction::Log => super::math::log_f32,
        #[cfg(feature = "elementwise")]
        LutFunction::Elu => kernels::elu_table_f32,
    }
}

impl<'m, 'a, const T: usize, const O: usize> Interpreter<'m, 'a, T, O> {
    /// Prepares `model` to run in `arena`. Fails with
    /// [`ArenaTooSmall`](InterpreterError::ArenaTooSmall) if the arena (after aligning its
    /// start) cannot hold the plan; computes the per-channel multipliers into the arena.
    pub fn new(model: &'m Model<'m, T, O>, arena: &'a mut [u8]) -> Result<Self, InterpreterError> {
        let plan = model.plan_bytes;
        let given = arena.len();
        let pad = arena.as_ptr().align_offset(ARENA_ALIGN);
        let needed = pad.saturating_add(plan);
        if pad >= ARENA_ALIGN || given < needed {
            return Err(InterpreterError::ArenaTooSmall {
                needed: if pad >= ARENA_ALIGN {
                    model.arena_size()
                } else {
                    needed
                },
                given,
            });
        }
        let arena = &mut arena[pad..pad + plan];
        arena.fill(0);
        let mut in_range = 0u64;
        for (i, op) in model.ops.iter().enumerate() {
            if let Kernel::LutI8 {
                input,
                output,
                func,
                table_at,
            } = op.kernel
            {
                let (qi, qo) = (
                    model.tensors[input as usize].quant,
                    model.tensors[output as usize].quant,
                );
                let f = lut_function(func);
                let at = table_at as usize;
                let table = arena
                    .get_mut(at..at + 256)
                    .ok_or(InterpreterError::Internal { op: i })?;
                kernels::build_int8_table(
                    table,
                    f,
                    qi.scale,
                    qi.zero_point,
                    qo.scale,
                    qo.zero_point,
                );
            }
            #[cfg(all(feature = "elementwise", feature = "int16"))]
            if let Kernel::LutI16 {
                input,
                output,
                func,
                table_at,
            } = op.kernel
            {
                let (qi, qo) = (
                    model.tensors[input as usize].quant,
                    model.tensors[output as usize].quant,
                );
                let at = table_at as usize;
                let internal = InterpreterError::Internal { op: i };
                let bytes = arena
                    .get_mut(at..at + 2 * kernels::LUT_I16_LEN)
                    .ok_or(internal)?;
                kernels::build_int16_table(
                    bytemuck::try_cast_slice_mut(bytes).map_err(|_| internal)?,
                    lut_function(func),
                    qi.scale,
                    qi.zero_point,
                    qo.scale,
                    qo.zero_point,
                );
            }
            let per_channel = match op.kernel {
                Kernel::FcI8 {
                    fc,
                    requant:
                        Requant::PerChannel {
                            multipliers_at,
                            shifts_at,
                        },
                    ..
                } => Some((fc, multipliers_at, shifts_at, true)),
                #[cfg(feature = "int16")]
                Kernel::FcI16 {
                    fc,
                    requant:
                        Requant::PerChannel {
                            multipliers_at,
                            shifts_at,
                        },
                    ..
                } => Some((fc, multipliers_at, shifts_at, false)),
                _ => None,
            };
            // The same multipliers for int8 and int16 layers (TFLite's
            // `PopulateConvolutionQuantizationParams`); the single-word range is the int8
            // assembly's.
            if let Some((fc, multipliers_at, shifts_at, int8)) = per_channel {
                let n = fc.out_dim as usize;
                let (s_x, s_y) = (
                    model.tensors[fc.input as usize].quant.scale,
                    model.tensors[fc.output as usize].quant.scale,
                );
                let w = model
                    .tensor(fc.weights as usize)
                    .and_then(|t| t.quantization())
                    .ok_or(InterpreterError::Internal { op: i })?;
                let mut all = i < 64;
                for c in 0..n {
                    let s_w = w.channel_scale(c).unwrap_or(0.0);
                    // TFLite: `double(s_x) · double(s_w) / double(s_y)`, here from the bits.
                    let (m, s) = quantize_multiplier(product_ratio(s_x, s_w, s_y));
                    all &= single_word_range(m, s);
                    let at = multipliers_at as usize + 4 * c;
                    arena
                        .get_mut(at..at + 4)
                        .ok_or(InterpreterError::Internal { op: i })?
                        .copy_from_slice(&m.to_ne_bytes());
                    *arena
                        .get_mut(shifts_at as usize + c)
                        .ok_or(InterpreterError::Internal { op: i })? = s as i8 as u8;
                }
                if all && int8 {
                    in_range |= 1 << i;
                }
            }
        }
        Ok(Interpreter {
            model,
            arena,
            in_range,
        })
    }

    /// The model this interpreter runs.
    pub fn model(&self) -> &'m Model<'m, T, O> {
        self.model
    }

    fn range(&self, t: usize) -> Range<usize> {
        let meta = &self.model.tensors[t];
        match meta.location {
            Location::Arena { offset } => offset as usize..offset as usize + meta.bytes as usize,
            _ => 0..0,
        }
    }

    fn io_tensor(
        &self,
        i: usize,
        output: bool,
        ty: ElementType,
    ) -> Result<Range<usize>, InterpreterError> {
        let list = if output {
            &self.model.outputs
        } else {
            &self.model.inputs
        };
        let t = *list.get(i).ok_or(if output {
            InterpreterError::NoSuchOutput {
                index: i,
                count: list.len(),
            }
        } else {
            InterpreterError::NoSuchInput {
                index: i,
                count: list.len(),
            }
        })? as usize;
        let found = self.model.tensors[t].ty;
        if found != ty {
            return Err(InterpreterError::WrongType {
                tensor: t,
                expected: ty,
                found,
            });
        }
        Ok(self.range(t))
    }

    /// Input `i` as f32 values, to fill before [`invoke`](Self::invoke).
    pub fn input_f32_mut(&mut self, i: usize) -> Result<&mut [f32], InterpreterError> {
        let r = self.io_tensor(i, false, ElementType::F32)?;
        f32s_mut(0, &mut self.arena[r])
    }

    /// Input `i` as int8 values (quantize with [`quant::quantize_i8`](super::quant::quantize_i8)).
    pub fn input_i8_mut(&mut self, i: usize) -> Result<&mut [i8], InterpreterError> {
        let r = self.io_tensor(i, false, ElementType::I8)?;
        Ok(bytemuck::cast_slice_mut(&mut self.arena[r]))
    }

    /// Output `i` as f32 values.
    pub fn output_f32(&self, i: usize) -> Result<&[f32], InterpreterError> {
        let r = self.io_tensor(i, true, ElementType::F32)?;
        f32s(0, &self.arena[r])
    }

    /// Output `i` as int8 values.
    pub fn output_i8(&self, i: usize) -> Result<&[i8], InterpreterError> {
        let r = self.io_tensor(i, true, ElementType::I8)?;
        Ok(bytemuck::cast_slice(&self.arena[r]))
    }

    /// Input `i` as uint8 values (a file with uint8 inputs: its first operator requantizes
    /// them; quantize with [`quant::quantize_u8`](super::quant::quantize_u8)).
    pub fn input_u8_mut(&mut self, i: usize) -> Result<&mut [u8], InterpreterError> {
        let r = self.io_tensor(i, false, ElementType::U8)?;
        Ok(&mut self.arena[r])
    }

    /// Output `i` as uint8 values.
    pub fn output_u8(&self, i: usize) -> Result<&[u8], InterpreterError> {
        let r = self.io_tensor(i, true, ElementType::U8)?;
        Ok(&self.arena[r])
    }

    /// Input `i` as int16 values (a 16x8 file with int16 inputs; zero point 0).
    pub fn input_i16_mut(&mut self, i: usize) -> Result<&mut [i16], InterpreterError> {
        let r = self.io_tensor(i, false, ElementType::I16)?;
        bytemuck::try_cast_slice_mut(&mut self.arena[r])
            .map_err(|_| InterpreterError::Internal { op: 0 })
    }

    /// Output `i` as int16 values.
    pub fn output_i16(&self, i: usize) -> Result<&[i16], InterpreterError> {
        let r = self.io_tensor(i, true, ElementType::I16)?;
        bytemuck::try_cast_slice(&self.arena[r]).map_err(|_| InterpreterError::Internal { op: 0 })
    }

    /// Input `i` as raw bytes (any element type; native byte order).
    pub fn input_bytes_mut(&mut self, i: usize) -> Result<&mut [u8], InterpreterError> {
        let t = *self
            .model
            .inputs
            .get(i)
            .ok_or(InterpreterError::NoSuchInput {
                index: i,
                count: self.model.inputs.len(),
            })? as usize;
        let r = self.range(t);
        Ok(&mut self.arena[r])
    }

    /// Output `i` as raw bytes.
    pub fn output_bytes(&self, i: usize) -> Result<&[u8], InterpreterError> {
        let t = *self
            .model
            .outputs
            .get(i)
            .ok_or(InterpreterError::NoSuchOutput {
                index: i,
                count: self.model.outputs.len(),
            })? as usize;
        Ok(&self.arena[self.range(t)])
    }

    /// Runs every operator once, in order. Everything was checked at load time, so this
    /// only computes.
    pub fn invoke(&mut self) -> Result<(), InterpreterError> {
        let model = self.model;
        for (i, op) in model.ops.iter().enumerate() {
            self.run_op(i, &op.kernel)?;
        }
        Ok(())
    }

    fn constant(&self, t: usize) -> &'m [u8] {
        view(self.model).constant(t)
    }

    /// Dispatches one operator to its kernel. Each kernel's set-up (splitting the arena,
    /// resolving constants) is a function of its own, kept out of line: their frames then
    /// never add up, and the deepest inference stack is this dispatch plus one of them.
    fn run_op(&mut self, i: usize, kernel: &Kernel) -> Result<(), InterpreterError> {
        match *kernel {
            Kernel::Folded => Ok(()),
            Kernel::FcF32 { fc, activation } => self.fc_f32(i, fc, activation),
            Kernel::FcHybrid { .. } => self.fc_hybrid_dispatch(i, kernel),
            Kernel::FcI8 {
                fc,
                ref params,
                requant,
            } => self.fc_i8(i, fc, params, requant),
            _ => self.elementwise(i, kernel),
        }
    }

    /// The comparisons, SELECT_V2, ZEROS_LIKE and CAST, out of line, reached by a tail call
    /// from [`elementwise`](Self::elementwise) (so not under its frame: SELECT_V2's operands
    /// and three-way broadcast are the deepest of the element-wise paths).
    #[cfg(feature = "elementwise")]
    #[inline(never)]
    fn compare_select(&mut self, i: usize, kernel: &Kernel) -> Result<(), InterpreterError> {
        match *kernel {
            Kernel::Compare {
                a,
                b,
                output,
                op,
                ref int8,
            } => self
                .compare(a, b, output, op, int8.as_ref())
                .ok_or(InterpreterError::Internal { op: i }),
            Kernel::Select { .. } => self.select(i, kernel),
            Kernel::SquaredDifferenceF32 { a, b, output } => self
                .squared_difference(a, b, output)
                .ok_or(InterpreterError::Internal { op: i }),
            Kernel::MeanF32 {
                input,
                output,
                rows,
            } => self
                .read_write(input, output)
                .map(|(x, y)| kernels::mean_f32(x, y, rows))
                .ok_or(InterpreterError::Internal { op: i }),
            Kernel::MeanI8 {
                input,
                output,
                rows,
                ref params,
            } => self.map_i8(i, input, output, |x, y| {
                kernels::mean_i8(x, y, rows, params)
            }),
            Kernel::Slice { .. } => self.slice(i, kernel),
            Kernel::ReduceF32 {
                input,
                output,
                rows,
                op,
            } => self
                .read_write(input, output)
                .map(|(x, y)| kernels::reduce_f32(x, y, rows, op))
                .ok_or(InterpreterError::Internal { op: i }),
            Kernel::SumI8 {
                input,
                output,
                rows,
                ref params,
            } => self.map_i8(i, input, output, |x, y| kernels::sum_i8(x, y, rows, params)),
            Kernel::ReduceI8 {
                input,
                output,
                rows,
                op,
            } => self.map_i8(i, input, output, |x, y| kernels::reduce_i8(x, y, rows, op)),
            Kernel::ZerosLike { output } => {
                let r = self.range(output as usize);
                let z = self.arena.get_mut(r);
                z.map(|z| z.fill(0))
                    .ok_or(InterpreterError::Internal { op: i })
            }
            Kernel::Cast {
                input,
                output,
                from,
                to,
            } => self
                .read_write(input, output)
                .map(|(x, y)| kernels::cast(x, from, y, to))
                .ok_or(InterpreterError::Internal { op: i }),
            _ => Err(InterpreterError::Internal { op: i }),
        }
    }

    /// The operators other than FULLY_CONNECTED (element-wise, small frames), out of line
    /// together.
    #[inline(never)]
    fn elementwise(&mut self, i: usize, kernel: &Kernel) -> Result<(), InterpreterError> {
        match *kernel {
            Kernel::UnaryF32 {
                input,
                output,
                func,
            } => self.unary_f32(i, input, output, func),
            Kernel::ClampI8 {
                input,
                output,
                params,
            } => self.map_i8(i, input, output, |x, y| {
                kernels::activation_i8(x, y, params)
            }),
            #[cfg(feature = "int16")]
            Kernel::ClampI16 {
                input,
                output,
                params,
            } => self.map_i16(i, input, output, |x, y| {
                kernels::activation_i16(x, y, params)
            }),
            #[cfg(feature = "elementwise")]
            Kernel::LeakyI8 {
                input,
                output,
                ref params,
            } => self.map_i8(i, input, output, |x, y| {
                kernels::leaky_relu_i8(x, y, params)
            }),
            #[cfg(all(feature = "elementwise", feature = "int16"))]
            Kernel::LeakyI16 {
                input,
                output,
                ref params,
            } => self.map_i16(i, input, output, |x, y| {
                kernels::leaky_relu_i16(x, y, params)
            }),
            Kernel::LutI8 {
                input,
                output,
                table_at,
                ..
            } => self.lut_i8(i, input, output, table_at),
            #[cfg(all(feature = "elementwise", feature = "int16"))]
            Kernel::LutI16 {
                input,
                output,
                table_at,
                ..
            } => self.lut_i16(i, input, output, table_at),
            Kernel::Quantize {
                input,
                output,
                scale,
                zero_point,
            } => self.quantize(i, input, output, scale, zero_point),
            #[cfg(all(feature = "elementwise", feature = "int16"))]
            Kernel::RequantizeI16 {
                input,
                output,
                ref params,
            } => self.map_i16(i, input, output, |x, y| {
                kernels::requantize_i16(x, y, params)
            }),
            #[cfg(feature = "elementwise")]
            Kernel::Concatenation {
                ref inputs,
                count,
                output,
                outer,
            } => self.concatenation(i, &inputs[..count as usize], output, outer),
            #[cfg(feature = "elementwise")]
            Kernel::SoftmaxF32 {
                input,
                output,
                depth,
                beta,
                log,
            } => {
                let [x, y] = self
                    .pair(input, output)
                    .ok_or(InterpreterError::Internal { op: i })?;
                if log {
                    kernels::log_softmax_f32(f32s(i, x)?, f32s_mut(i, y)?, depth as usize);
                } else {
                    kernels::softmax_f32(
                        f32s(i, x)?,
                        f32s_mut(i, y)?,
                        depth as usize,
                        f32::from_bits(beta),
                    );
                }
                Ok(())
            }
            #[cfg(feature = "elementwise")]
            Kernel::AbsI8 {
                input,
                output,
                input_zero_point,
                output_zero_point,
                rescale,
            } => self.map_i8(i, input, output, |x, y| {
                kernels::abs_i8(x, y, input_zero_point, output_zero_point, rescale)
            }),
            #[cfg(feature = "elementwise")]
            Kernel::RootI8 {
                input,
                output,
                ref params,
            } => {
                let mut defined = true;
                self.map_i8(i, input, output, |x, y| {
                    defined = kernels::root_i8(x, y, params)
                })?;
                if defined {
                    Ok(())
                } else {
                    Err(InterpreterError::NegativeRoot {
                        op: i,
                        rsqrt: matches!(params, kernels::RootI8::Rsqrt { .. }),
                    })
                }
            }
            #[cfg(feature = "elementwise")]
            Kernel::HardSwishI8 {
                input,
                output,
                ref params,
            } => self.map_i8(i, input, output, |x, y| {
                kernels::hard_swish_i8(x, y, params)
            }),
            #[cfg(feature = "elementwise")]
            Kernel::SoftmaxI8 {
                input,
                output,
                depth,
                ref params,
            } => self.map_i8(i, input, output, |x, y| {
                kernels::softmax_i8(x, y, depth as usize, params)
            }),
            #[cfg(feature = "elementwise")]
            Kernel::LogSoftmaxI8 {
                input,
                output,
                depth,
                ref params,
            } => self.map_i8(i, input, output, |x, y| {
                kernels::log_softmax_i8(x, y, depth as usize, params)
            }),
            #[cfg(all(feature = "elementwise", feature = "int16"))]
            Kernel::SoftmaxI16 {
                input,
                output,
                depth,
                multiplier,
                shift,
            } => self.map_i16(i, input, output, |x, y| {
                kernels::softmax_i16(x, y, depth as usize, multiplier, shift)
            }),
            #[cfg(feature = "elementwise")]
            Kernel::Requantize {
                input,
                output,
                ref params,
            } => {
                let [x, y] = self
                    .pair(input, output)
                    .ok_or(InterpreterError::Internal { op: i })?;
                kernels::requantize_8bit(x, y, params);
                Ok(())
            }
            Kernel::DequantizeI8 {
                input,
                output,
                scale,
                zero_point,
            } => self.dequantize_i8(i, input, output, scale, zero_point),
            Kernel::DequantizeI8Channels {
                input,
                output,
                inner,
            } => self.dequantize_i8_channels(i, input, output, inner),
            Kernel::DequantizeF16 { input, output } => self.dequantize_f16(i, input, output),
            Kernel::Reshape { input, output } => self.reshape(i, input, output),
            #[cfg(feature = "int16")]
            Kernel::FcI16 { .. }
            | Kernel::SigmoidI16 { .. }
            | Kernel::QuantizeI16 { .. }
            | Kernel::DequantizeI16 { .. } => self.int16(i, kernel),
            #[cfg(feature = "elementwise")]
            Kernel::BinaryF32 { .. }
            | Kernel::BinaryI8 { .. }
            | Kernel::PreluF32 { .. }
            | Kernel::PreluI8 { .. } => self.binary(i, kernel),
            #[cfg(feature = "elementwise")]
            Kernel::MinMax {
                a,
                b,
                output,
                max,
                width,
            } => self.min_max(i, [a, b, output], max, width),
            #[cfg(all(feature = "elementwise", feature = "int16"))]
            Kernel::BinaryI16 { .. } => self.binary(i, kernel),
            // A tail call: `compare_select`'s frames are not under this one.
            #[cfg(feature = "elementwise")]
            _ => self.compare_select(i, kernel),
            #[cfg(not(feature = "elementwise"))]
            _ => Err(InterpreterError::Internal { op: i }),
        }
    }

    /// A hybrid FULLY_CONNECTED: the usual layer straight from its offsets
    /// ([`fc_hybrid_fast`](Self::fc_hybrid_fast), on the Cortex-M4F), any other through its
    /// resolved operands ([`fc_hybrid`](Self::fc_hybrid)). Out of line with the kernel by
    /// reference, so the dispatch loop's frame stays as small as before.
    #[inline(never)]
    fn fc_hybrid_dispatch(&mut self, i: usize, kernel: &Kernel) -> Result<(), InterpreterError> {
        #[cfg(all(tflite_arm_dsp, target_abi = "eabihf"))]
        if self.fc_hybrid_fast::<false>(kernel) || self.fc_hybrid_fast::<true>(kernel) {
            return Ok(());
        }
        // A tail call: the general path's frames are not under this one.
        self.fc_hybrid(i, kernel)
    }

    /// Where tensor `t` lies in the arena, if it is an arena tensor of exactly `bytes` bytes
    /// (one batch row of a layer).
    #[cfg(all(tflite_arm_dsp, target_abi = "eabihf"))]
    #[inline(always)]
    fn row_at(&self, t: u16, bytes: usize) -> Option<usize> {
        let meta = &self.model.tensors[t as usize];
        match meta.location {
            Location::Arena { offset } if meta.bytes as usize == bytes => Some(offset as usize),
            _ => None,
        }
    }

    /// The usual hybrid layer (one input row, a constant f32 bias, per-channel scales or with
    /// `PER_TENSOR` one scale for the tensor) straight from the arena offsets and the model's
    /// constants: `false` for any other, which then takes [`fc_hybrid`](Self::fc_hybrid).
    #[cfg(all(tflite_arm_dsp, target_abi = "eabihf"))]
    #[inline(never)]
    fn fc_hybrid_fast<const PER_TENSOR: bool>(&mut self, kernel: &Kernel) -> bool {
        let Kernel::FcHybrid {
            fc,
            activation,
            mode,
            per_channel,
            scratch,
        } = *kernel
        else {
            return false;
        };
        if per_channel == PER_TENSOR {
            return false;
        }
        let model = self.model;
        let (n_in, n_out) = (fc.in_dim as usize, fc.out_dim as usize);
        let (Some(x), Some(y), Some(b)) = (
            self.row_at(fc.input, 4 * n_in),
            self.row_at(fc.output, 4 * n_out),
            fc.bias,
        ) else {
            return false;
        };
        if model.tensors[b as usize].ty != ElementType::F32 {
            return false;
        }
        let this = view(model);
        // Per tensor: the one scale's 4 bytes.
        let Some(scales) = this.channel_scales(fc.weights as usize) else {
            return false;
        };
        kernels::fully_connected_hybrid_at::<PER_TENSOR>(
            self.arena,
            [x, y, scratch as usize],
            (this.constant(fc.weights as usize), n_in, n_out),
            (this.constant(b as usize), scales),
            mode,
            activation,
        )
    }

    #[inline(never)]
    fn fc_f32(
        &mut self,
        i: usize,
        fc: Fc,
        activation: FloatActivation,
    ) -> Result<(), InterpreterError> {
        let (x, weights, bias, y) = self.fc_f32_operands(i, fc)?;
        kernels::fully_connected_f32(
            x,
            weights,
            bias,
            y,
            fc.in_dim as usize,
            fc.out_dim as usize,
            activation,
        );
        Ok(())
    }

    /// [`fc_f32`](Self::fc_f32)'s operands, resolved out of line: splitting the arena and
    /// viewing the constants then take no room on the stack under the kernel.
    #[inline(never)]
    #[allow(clippy::type_complexity)]
    fn fc_f32_operands(
        &mut self,
        i: usize,
        fc: Fc,
    ) -> Result<(&[f32], FloatData<'_>, Option<FloatData<'_>>, &mut [f32]), InterpreterError> {
        let internal = InterpreterError::Internal { op: i };
        let model = self.model;
        let bias_t = fc.bias.map(usize::from);
        let (wr, br) = (
            self.range(fc.weights as usize),
            bias_t.map_or(0..0, |b| self.range(b)),
        );
        // Constant weights and bias (the usual case): only x and y are in the arena.
        let [x, w, b, y] = if wr.is_empty() && br.is_empty() {
            let [x, y] = self.pair(fc.input, fc.output).ok_or(internal)?;
            [x, &mut [][..], &mut [][..], y]
        } else {
            let ranges = [
                self.range(fc.input as usize),
                wr,
                br,
                self.range(fc.output as usize),
            ];
            carve_inline(&mut *self.arena, ranges).ok_or(internal)?
        };
        let (x, w, b) = (&*x, &*w, &*b);
        let this = view(model);
        let weights = this.float_data(fc.weights as usize, w, i)?;
        let bias = match bias_t {
            Some(t) => Some(this.float_data(t, b, i)?),
            None => None,
        };
        Ok((f32s(i, x)?, weights, bias, f32s_mut(i, y)?))
    }

    #[inline(never)]
    fn fc_hybrid(&mut self, i: usize, kernel: &Kernel) -> Result<(), InterpreterError> {
        let Kernel::FcHybrid {
            fc,
            activation,
            mode,
            per_channel,
            scratch,
        } = *kernel
        else {
            return Err(InterpreterError::Internal { op: i });
        };
        let (x, weights, scales, bias, y, s) =
            self.fc_hybrid_operands(i, fc, per_channel, scratch)?;
        let layer = kernels::HybridFc {
            weights,
            scales,
            bias,
            in_dim: fc.in_dim as usize,
            out_dim: fc.out_dim as usize,
            mode,
            activation,
        };
        // On the Cortex-M4F the usual layer took `fc_hybrid_fast` before this.
        kernels::hybrid_general(x, y, s, &layer);
        Ok(())
    }

    /// [`fc_hybrid`](Self::fc_hybrid)'s operands, resolved out of line (as for
    /// [`fc_f32`](Self::fc_f32)).
    #[inline(never)]
    #[allow(clippy::type_complexity)]
    fn fc_hybrid_operands(
        &mut self,
        i: usize,
        fc: Fc,
        per_channel: bool,
        scratch: u32,
    ) -> Result<
        (
            &[f32],
            &[i8],
            WeightScales<'_>,
            Option<FloatData<'_>>,
            &mut [f32],
            &mut [i8],
        ),
        InterpreterError,
    > {
        let internal = InterpreterError::Internal { op: i };
        let model = self.model;
        let bias_t = fc.bias.map(usize::from);
        let (xr, br, yr) = (
            self.range(fc.input as usize),
            bias_t.map_or(0..0, |b| self.range(b)),
            self.range(fc.output as usize),
        );
        let sr = scratch as usize..scratch as usize + fc.in_dim as usize;
        // A constant bias (the usual case) is not in the arena: x, y and the scratch row only.
        let [x, b, y, s] = if br.is_empty() {
            let [x, y, s] = carve(&mut *self.arena, [xr, yr, sr]).ok_or(internal)?;
            [x, &mut [][..], y, s]
        } else {
            carve(&mut *self.arena, [xr, br, yr, sr]).ok_or(internal)?
        };
        let this = view(model);
        let bias = match bias_t {
            Some(t) => Some(this.float_data(t, b, i)?),
            None => None,
        };
        let scales = if per_channel {
            WeightScales::PerChannel(this.channel_scales(fc.weights as usize).ok_or(internal)?)
        } else {
            WeightScales::PerTensor(model.tensors[fc.weights as usize].quant.scale)
        };
        Ok((
            f32s(i, x)?,
            bytemuck::cast_slice(this.constant(fc.weights as usize)),
            scales,
            bias,
            f32s_mut(i, y)?,
            bytemuck::cast_slice_mut(s),
        ))
    }

    #[inline(never)]
    fn fc_i8(
        &mut self,
        i: usize,
        fc: Fc,
        params: &Int8FcParams,
        requant: Requant,
    ) -> Result<(), InterpreterError> {
        let params = *params;
        let internal = InterpreterError::Internal { op: i };
        let model = self.model;
        let n = fc.out_dim as usize;
        let (mr, sr) = match requant {
            Requant::PerChannel {
                multipliers_at,
                shifts_at,
            } => (
                multipliers_at as usize..multipliers_at as usize + 4 * n,
                shifts_at as usize..shifts_at as usize + n,
            ),
            Requant::PerTensor { .. } => (0..0, 0..0),
        };
        // x and y lie in the planned region, the multipliers and shifts after it (persistent
        // data): one split and two disjoint views, without a general carve of four ranges.
        let (xr, yr) = (
            self.range(fc.input as usize),
            self.range(fc.output as usize),
        );
        let planned = model.arena_layout().planned;
        let (activations, persistent) = self.arena.split_at_mut_checked(planned).ok_or(internal)?;
        let [x, y] = split2(activations, xr, yr).ok_or(internal)?;
        let persistent = &*persistent;
        let tail = |r: Range<usize>| -> Option<&[u8]> {
            if r.is_empty() {
                Some(&[])
            } else {
                persistent.get(r.start.checked_sub(planned)?..r.end.checked_sub(planned)?)
            }
        };
        let (m, s) = (tail(mr).ok_or(internal)?, tail(sr).ok_or(internal)?);
        let this = view(model);
        let (x, w) = (
            bytemuck::cast_slice(&*x),
            bytemuck::cast_slice(this.constant(fc.weights as usize)),
        );
        let bias = fc.bias.map_or(&[][..], |b| this.constant(b as usize));
        let (y, in_dim) = (bytemuck::cast_slice_mut(y), fc.in_dim as usize);
        if self
            .in_range
            .checked_shr(i as u32)
            .is_some_and(|b| b & 1 == 1)
        {
            let m = bytemuck::try_cast_slice(m).map_err(|_| internal)?;
            let s = bytemuck::cast_slice(s);
            if kernels::fully_connected_i8_in_range(x, w, bias, y, in_dim, n, params, (m, s)) {
                return Ok(());
            }
        }
        let requantize = match requant {
            Requant::PerTensor { multiplier, shift } => Requantize::PerTensor { multiplier, shift },
            Requant::PerChannel { .. } => Requantize::PerChannel {
                multipliers: bytemuck::try_cast_slice(m).map_err(|_| internal)?,
                shifts: bytemuck::cast_slice(s),
            },
        };
        kernels::fully_connected_i8(x, w, bias, y, in_dim, n, params, requantize);
        Ok(())
    }

    /// The int16 operators (FULLY_CONNECTED, TANH, LOGISTIC, QUANTIZE, DEQUANTIZE), out of
    /// line together.
    #[cfg(feature = "int16")]
    #[inline(never)]
    fn int16(&mut self, i: usize, kernel: &Kernel) -> Result<(), InterpreterError> {
        let internal = InterpreterError::Internal { op: i };
        match *kernel {
            Kernel::QuantizeI16 {
                input,
                output,
                scale,
                zero_point,
            } => {
                let [x, y] = self.pair(input, output).ok_or(internal)?;
                let y = bytemuck::try_cast_slice_mut(y).map_err(|_| internal)?;
                kernels::quantize_f32_to_i16(f32s(i, x)?, y, scale, zero_point);
            }
            Kernel::DequantizeI16 {
                input,
                output,
                scale,
                zero_point,
            } => {
                let (x, y) = self.read_write(input, output).ok_or(internal)?;
                let x = bytemuck::try_cast_slice(x).map_err(|_| internal)?;
                kernels::dequantize_i16_to_f32(x, f32s_mut(i, y)?, scale, zero_point);
            }
            Kernel::SigmoidI16 {
                input,
                output,
                func,
                multiplier,
                shift,
            } => {
                let (x, y) = self.read_write(input, output).ok_or(internal)?;
                let x = bytemuck::try_cast_slice(x).map_err(|_| internal)?;
                let y = bytemuck::try_cast_slice_mut(y).map_err(|_| internal)?;
                kernels::sigmoid_i16(x, y, func, multiplier, u32::from(shift));
            }
            Kernel::FcI16 {
                fc,
                act_min,
                act_max,
                requant,
            } => {
                let n = fc.out_dim as usize;
                let model = self.model;
                let planned = model.arena_layout().planned;
                let (xr, yr) = (
                    self.range(fc.input as usize),
                    self.range(fc.output as usize),
                );
                let (activations, persistent) =
                    self.arena.split_at_mut_checked(planned).ok_or(internal)?;
                let [x, y] = split2(activations, xr, yr).ok_or(internal)?;
                let persistent = &*persistent;
                let tail = |at: u32, len: usize| {
                    let start = (at as usize).checked_sub(planned)?;
                    persistent.get(start..start + len)
                };
                let requantize = match requant {
                    Requant::PerTensor { multiplier, shift } => {
                        Requantize::PerTensor { multiplier, shift }
                    }
                    Requant::PerChannel {
                        multipliers_at,
                        shifts_at,
                    } => Requantize::PerChannel {
                        multipliers: bytemuck::try_cast_slice(
                            tail(multipliers_at, 4 * n).ok_or(internal)?,
                        )
                        .map_err(|_| internal)?,
                        shifts: bytemuck::cast_slice(tail(shifts_at, n).ok_or(internal)?),
                    },
                };
                let this = view(model);
                let bias = fc.bias.map_or(&[][..], |b| this.constant(b as usize));
                kernels::fully_connected_i16(
                    bytemuck::try_cast_slice(&*x).map_err(|_| internal)?,
                    bytemuck::cast_slice(this.constant(fc.weights as usize)),
                    bias,
                    bytemuck::try_cast_slice_mut(y).map_err(|_| internal)?,
                    fc.in_dim as usize,
                    n,
                    (act_min, act_max),
                    requantize,
                );
            }
            _ => return Err(internal),
        }
        Ok(())
    }

    fn unary_f32(
        &mut self,
        i: usize,
        input: u16,
        output: u16,
        func: FloatUnary,
    ) -> Result<(), InterpreterError> {
        let internal = InterpreterError::Internal { op: i };
        let [x, y] = self.pair(input, output).ok_or(internal)?;
        kernels::activation_f32(f32s(i, x)?, f32s_mut(i, y)?, func);
        Ok(())
    }

    /// An int8 → int8 operator of the same element count: `f(input, output)`.
    fn map_i8(
        &mut self,
        i: usize,
        input: u16,
        output: u16,
        f: impl FnOnce(&[i8], &mut [i8]),
    ) -> Result<(), InterpreterError> {
        let internal = InterpreterError::Internal { op: i };
        let [x, y] = self.pair(input, output).ok_or(internal)?;
        f(bytemuck::cast_slice(&*x), bytemuck::cast_slice_mut(y));
        Ok(())
    }

    /// [`map_i8`](Self::map_i8) for int16 (arena tensors are aligned; checked anyway).
    #[cfg(feature = "int16")]
    fn map_i16(
        &mut self,
        i: usize,
        input: u16,
        output: u16,
        f: impl FnOnce(&[i16], &mut [i16]),
    ) -> Result<(), InterpreterError> {
        let internal = InterpreterError::Internal { op: i };
        let [x, y] = self.pair(input, output).ok_or(internal)?;
        f(
            bytemuck::try_cast_slice(&*x).map_err(|_| internal)?,
            bytemuck::try_cast_slice_mut(y).map_err(|_| internal)?,
        );
        Ok(())
    }

    fn lut_i8(
        &mut self,
        i: usize,
        input: u16,
        output: u16,
        table_at: u32,
    ) -> Result<(), InterpreterError> {
        let internal = InterpreterError::Internal { op: i };
        let t = table_at as usize;
        let ranges = [
            self.range(input as usize),
            self.range(output as usize),
            t..t + 256,
        ];
        let [x, y, table] = carve(&mut *self.arena, ranges).ok_or(internal)?;
        kernels::lookup_i8(
            bytemuck::cast_slice(&*x),
            bytemuck::cast_slice_mut(y),
            table,
        );
        Ok(())
    }

    #[cfg(all(feature = "elementwise", feature = "int16"))]
    fn lut_i16(
        &mut self,
        i: usize,
        input: u16,
        output: u16,
        table_at: u32,
    ) -> Result<(), InterpreterError> {
        let internal = InterpreterError::Internal { op: i };
        let t = table_at as usize;
        let ranges = [
            self.range(input as usize),
            self.range(output as usize),
            t..t + 2 * kernels::LUT_I16_LEN,
        ];
        let [x, y, table] = carve(&mut *self.arena, ranges).ok_or(internal)?;
        kernels::lookup_i16(
            bytemuck::try_cast_slice(&*x).map_err(|_| internal)?,
            bytemuck::try_cast_slice_mut(y).map_err(|_| internal)?,
            bytemuck::try_cast_slice(&*table).map_err(|_| internal)?,
        );
        Ok(())
    }

    fn quantize(
        &mut self,
        i: usize,
        input: u16,
        output: u16,
        scale: f32,
        zero_point: i32,
    ) -> Result<(), InterpreterError> {
        let internal = InterpreterError::Internal { op: i };
        let [x, y] = self.pair(input, output).ok_or(internal)?;
        kernels::quantize_f32_to_i8(f32s(i, x)?, bytemuck::cast_slice_mut(y), scale, zero_point);
        Ok(())
    }

    /// CONCATENATION: for each of the `outer` blocks of the output, every input's block in
    /// turn (arena inputs moved within the arena, constants copied from the model).
    #[cfg(feature = "elementwise")]
    fn concatenation(
        &mut self,
        i: usize,
        inputs: &[u16],
        output: u16,
        outer: u32,
    ) -> Result<(), InterpreterError> {
        let internal = InterpreterError::Internal { op: i };
        let out = self.range(output as usize);
        let outer = outer as usize;
        if outer == 0 {
            return Ok(());
        }
        let block = out.len() / outer;
        let mut at = 0;
        for &t in inputs {
            let src = self.range(t as usize);
            let constant = self.constant(t as usize);
            let len = if src.is_empty() {
                constant.len()
            } else {
                src.len()
            };
            let chunk = len / outer;
            if at + chunk > block || chunk * outer != len {
                return Err(internal);
            }
            for o in 0..outer {
                let dst = out.start + o * block + at;
                if src.is_empty() {
                    self.arena
                        .get_mut(dst..dst + chunk)
                        .ok_or(internal)?
                        .copy_from_slice(&constant[o * chunk..(o + 1) * chunk]);
                } else {
                    // Input and output are distinct arena tensors, so the two ranges do not
                    // overlap: a plain copy between the two halves of a split (`copy_within`
                    // would link a 1.5 KB memmove on the board).
                    let from = src.start + o * chunk;
                    let (to_slot, from_slot) = if from < dst {
                        let (a, b) = self.arena.split_at_mut(dst);
                        (b.get_mut(..chunk), a.get(from..from + chunk))
                    } else {
                        let (a, b) = self.arena.split_at_mut(from);
                        (a.get_mut(dst..dst + chunk), b.get(..chunk))
                    };
                    match (to_slot, from_slot) {
                        (Some(to), Some(from)) => to.copy_from_slice(from),
                        _ => return Err(internal),
                    }
                }
            }
            at += chunk;
        }
        Ok(())
    }

    fn dequantize_i8(
        &mut self,
        i: usize,
        input: u16,
        output: u16,
        scale: f32,
        zero_point: i32,
    ) -> Result<(), InterpreterError> {
        let internal = InterpreterError::Internal { op: i };
        let (x, y) = self.read_write(input, output).ok_or(internal)?;
        kernels::dequantize_i8_to_f32(bytemuck::cast_slice(x), f32s_mut(i, y)?, scale, zero_point);
        Ok(())
    }

    /// Per-channel DEQUANTIZE with the input's scales and zero points, read in place from
    /// the model (`inner` elements per channel in turn).
    #[inline(never)]
    fn dequantize_i8_channels(
        &mut self,
        i: usize,
        input: u16,
        output: u16,
        inner: u32,
    ) -> Result<(), InterpreterError> {
        let internal = InterpreterError::Internal { op: i };
        let m = view(self.model);
        let (x, y) = self.read_write(input, output).ok_or(internal)?;
        let scales = m.channel_scales(input as usize).ok_or(internal)?;
        let zero_points = m.channel_zero_points(input as usize);
        kernels::dequantize_i8_channels_to_f32(
            bytemuck::cast_slice(x),
            f32s_mut(i, y)?,
            scales,
            zero_points,
            inner as usize,
        );
        Ok(())
    }

    fn dequantize_f16(
        &mut self,
        i: usize,
        input: u16,
        output: u16,
    ) -> Result<(), InterpreterError> {
        let internal = InterpreterError::Internal { op: i };
        let (x, y) = self.read_write(input, output).ok_or(internal)?;
        kernels::dequantize_f16_to_f32(FloatData::Half(x), f32s_mut(i, y)?);
        Ok(())
    }

    fn reshape(&mut self, i: usize, input: u16, output: u16) -> Result<(), InterpreterError> {
        let internal = InterpreterError::Internal { op: i };
        let (x, y) = self.read_write(input, output).ok_or(internal)?;
        if x.len() != y.len() {
            return Err(internal);
        }
        y.copy_from_slice(x);
        Ok(())
    }

    /// ADD, SUB or MUL: the broadcast from the operands' shapes (checked at load), both
    /// inputs read (either may be a constant, or both the same tensor), the output written.
    /// Out of line: its broadcast state is on no other operator's stack.
    #[cfg(feature = "elementwise")]
    #[inline(never)]
    fn binary(&mut self, i: usize, kernel: &Kernel) -> Result<(), InterpreterError> {
        let internal = InterpreterError::Internal { op: i };
        let (a, b, output) = match *kernel {
            Kernel::BinaryF32 { a, b, output, .. } | Kernel::BinaryI8 { a, b, output, .. } => {
                (a, b, output)
            }
            Kernel::PreluF32 {
                input,
                alpha,
                output,
            }
            | Kernel::PreluI8 {
                input,
                alpha,
                output,
                ..
            } => (input, alpha, output),
            #[cfg(feature = "int16")]
            Kernel::BinaryI16 { a, b, output, .. } => (a, b, output),
            _ => return Err(internal),
        };
        let model = self.model;
        let shape = |t: u16| {
            let m = &model.tensors[t as usize];
            &m.dims[..m.rank as usize]
        };
        let broadcast = Broadcast::new(shape(a), shape(b), shape(output)).ok_or(internal)?;
        let (x, y, z) = self.read2_write(a, b, output).ok_or(internal)?;
        match *kernel {
            Kernel::BinaryF32 { op, activation, .. } => {
                kernels::binary_f32(op, activation, x, y, f32s_mut(i, z)?, &broadcast)
            }
            Kernel::PreluF32 { .. } => kernels::prelu_f32(x, y, f32s_mut(i, z)?, &broadcast),
            Kernel::PreluI8 { ref params, .. } => kernels::prelu_i8(
                bytemuck::cast_slice(x),
                y,
                bytemuck::cast_slice_mut(z),
                params,
                &broadcast,
            ),
            Kernel::BinaryI8 { ref params, .. } => {
                // TFLite refuses a quantized divisor at its zero point before dividing.
                let zero = -i32::from(params.b_offset);
                if params.op == kernels::BinaryOp::Div
                    && y.iter().any(|&v| i32::from(v as i8) == zero)
                {
                    return Err(InterpreterError::DivisionByZero { op: i });
                }
                kernels::binary_i8(
                    bytemuck::cast_slice(x),
                    bytemuck::cast_slice(y),
                    bytemuck::cast_slice_mut(z),
                    params,
                    &broadcast,
                )
            }
            // The inputs as bytes (a constant in place in the model need not be aligned).
            #[cfg(feature = "int16")]
            Kernel::BinaryI16 {
                ref params, pot, ..
            } => {
                let z = bytemuck::try_cast_slice_mut(z).map_err(|_| internal)?;
                if pot {
                    kernels::binary_i16_pot(x, y, z, params, &broadcast)
                } else {
                    kernels::binary_i16(x, y, z, params, &broadcast)
                }
            }
            _ => return Err(internal),
        }
        Ok(())
    }

    /// The shape of tensor `t`.
    #[cfg(feature = "elementwise")]
    fn shape(&self, t: u16) -> &'m [u32] {
        let m = &self.model.tensors[t as usize];
        &m.dims[..m.rank as usize]
    }

    /// A broadcasting two-input operator's operands: how the shapes meet, then
    /// [`read2_write`](Self::read2_write)'s bytes (MAXIMUM, MINIMUM, the comparisons,
    /// SQUARED_DIFFERENCE).
    #[cfg(feature = "elementwise")]
    #[inline(always)]
    fn broadcast2_write(
        &mut self,
        a: u16,
        b: u16,
        output: u16,
    ) -> Option<BroadcastOperands<'m, '_>> {
        let broadcast = Broadcast::new(self.shape(a), self.shape(b), self.shape(output))?;
        let (x, y, z) = self.read2_write(a, b, output)?;
        Some((broadcast, x, y, z))
    }

    /// A comparison's operands and kernel.
    #[cfg(feature = "elementwise")]
    #[inline(never)]
    fn compare(
        &mut self,
        a: u16,
        b: u16,
        output: u16,
        op: kernels::CompareOp,
        int8: Option<&kernels::CompareI8Params>,
    ) -> Option<()> {
        let (broadcast, x, y, z) = self.broadcast2_write(a, b, output)?;
        kernels::compare(x, y, z, op, int8, &broadcast);
        Some(())
    }

    /// SQUARED_DIFFERENCE's operands and kernel.
    #[cfg(feature = "elementwise")]
    #[inline(never)]
    fn squared_difference(&mut self, a: u16, b: u16, output: u16) -> Option<()> {
        let (broadcast, x, y, z) = self.broadcast2_write(a, b, output)?;
        kernels::squared_difference_f32(x, y, z, &broadcast);
        Some(())
    }

    /// SELECT_V2's operands and kernel.
    #[cfg(feature = "elementwise")]
    #[inline(never)]
    fn select(&mut self, i: usize, kernel: &Kernel) -> Result<(), InterpreterError> {
        let internal = InterpreterError::Internal { op: i };
        let Kernel::Select {
            condition,
            x,
            y,
            output,
            width,
        } = *kernel
        else {
            return Err(internal);
        };
        let shapes = kernels::SelectShapes {
            condition: self.shape(condition),
            x: self.shape(x),
            y: self.shape(y),
            out: self.shape(output),
        };
        let ([c, v, w], z) = self
            .read3_write([condition, x, y], output)
            .ok_or(internal)?;
        kernels::select(c, v, w, z, width as usize, &shapes);
        Ok(())
    }

    /// SLICE, out of line (the box checked against the shapes when the model was loaded).
    #[cfg(feature = "elementwise")]
    #[inline(never)]
    fn slice(&mut self, i: usize, kernel: &Kernel) -> Result<(), InterpreterError> {
        let internal = InterpreterError::Internal { op: i };
        let Kernel::Slice {
            input,
            output,
            ref begin,
            width,
        } = *kernel
        else {
            return Err(internal);
        };
        let (in_dims, out_dims) = (self.shape(input), self.shape(output));
        let begin = &begin[..in_dims.len()];
        let (x, y) = self.read_write(input, output).ok_or(internal)?;
        kernels::slice(x, y, in_dims, out_dims, begin, usize::from(width));
        Ok(())
    }

    /// MAXIMUM or MINIMUM, out of line (its frame stays off the other operators' path).
    #[cfg(feature = "elementwise")]
    #[inline(never)]
    fn min_max(
        &mut self,
        i: usize,
        [a, b, output]: [u16; 3],
        max: bool,
        width: u8,
    ) -> Result<(), InterpreterError> {
        let internal = InterpreterError::Internal { op: i };
        let (broadcast, x, y, z) = self.broadcast2_write(a, b, output).ok_or(internal)?;
        match width {
            1 => kernels::min_max::<1>(x, y, z, max, &broadcast),
            #[cfg(feature = "int16")]
            2 => kernels::min_max::<2>(x, y, z, max, &broadcast),
            _ => kernels::min_max::<4>(x, y, z, max, &broadcast),
        }
        Ok(())
    }

    /// A two-input operator's operands: each input's bytes (in the arena, or a constant in
    /// place in the model; the two may be the same tensor) and the output's arena bytes,
    /// which must overlap neither.
    #[cfg(feature = "elementwise")]
    fn read2_write(&mut self, a: u16, b: u16, output: u16) -> Option<(&[u8], &[u8], &mut [u8])> {
        let (ca, cb) = (self.constant(a as usize), self.constant(b as usize));
        let (ra, rb) = (self.range(a as usize), self.range(b as usize));
        let ro = self.range(output as usize);
        let (lo, out, hi) = split_around(self.arena, &ro, [&ra, &rb])?;
        Some((pick(lo, hi, &ro, ra, ca)?, pick(lo, hi, &ro, rb, cb)?, out))
    }

    /// SELECT_V2's three inputs' bytes and the output's, as [`read2_write`](Self::read2_write)'s.
    /// Out of line: its ranges and constants are off the stack before the kernel runs.
    #[cfg(feature = "elementwise")]
    #[inline(never)]
    fn read3_write(&mut self, t: [u16; 3], output: u16) -> Option<(Inputs3<'_>, &mut [u8])> {
        let [a, b, c] = t.map(|t| t as usize);
        let (ca, cb, cc) = (self.constant(a), self.constant(b), self.constant(c));
        let (ra, rb, rc) = (self.range(a), self.range(b), self.range(c));
        let ro = self.range(output as usize);
        let (lo, out, hi) = split_around(self.arena, &ro, [&ra, &rb, &rc])?;
        let inputs = [
            pick(lo, hi, &ro, ra, ca)?,
            pick(lo, hi, &ro, rb, cb)?,
            pick(lo, hi, &ro, rc, cc)?,
        ];
        Some((inputs, out))
    }

    fn pair(&mut self, input: u16, output: u16) -> Option<[&mut [u8]; 2]> {
        let (a, b) = (self.range(input as usize), self.range(output as usize));
        split2(&mut *self.arena, a, b)
    }

    /// A one-input operator's operands: the input's bytes (in the arena, or a constant in
    /// place in the model) and the output's arena bytes.
    #[inline(always)]
    fn read_write(&mut self, input: u16, output: u16) -> Option<(&[u8], &mut [u8])> {
        let constant = self.constant(input as usize);
        let [x, y] = self.pair(input, output)?;
        Some((if x.is_empty() { constant } else { x }, y))
    }
}

/// How two inputs' shapes meet the output's, the inputs' bytes and the output's.
#[cfg(feature = "elementwise")]
type BroadcastOperands<'m, 's> = (Broadcast<'m>, &'s [u8], &'s [u8], &'s mut [u8]);

/// Three inputs' bytes.
#[cfg(feature = "elementwise")]
type Inputs3<'s> = [&'s [u8]; 3];

/// The arena split around the output's range `ro` (before, the output, after), if the output
/// is an arena tensor that overlaps none of the `inputs`' arena ranges.
#[cfg(feature = "elementwise")]
#[inline(always)]
fn split_around<'s, const N: usize>(
    arena: &'s mut [u8],
    ro: &Range<usize>,
    inputs: [&Range<usize>; N],
) -> Option<(&'s [u8], &'s mut [u8], &'s [u8])> {
    let overlaps = |r: &&Range<usize>| !r.is_empty() && r.start < ro.end && ro.start < r.end;
    if ro.is_empty() || inputs.iter().any(overlaps) {
        return None;
    }
    let (lo, rest) = arena.split_at_mut_checked(ro.start)?;
    let (out, hi) = rest.split_at_mut_checked(ro.len())?;
    Some((lo, out, hi))
}

/// An input's bytes: the model's `constant` where it has no arena range `r`, else its range in
/// the part of the arena before (`lo`) or after (`hi`) the output's range `ro`.
#[cfg(feature = "elementwise")]
#[inline(always)]
fn pick<'s>(
    lo: &'s [u8],
    hi: &'s [u8],
    ro: &Range<usize>,
    r: Range<usize>,
    constant: &'s [u8],
) -> Option<&'s [u8]> {
    if r.is_empty() {
        Some(constant)
    } else if r.end <= ro.start {
        lo.get(r)
    } else {
        hi.get(r.start - ro.end..r.end - ro.end)
    }
}

/// A read-only view used to resolve constants while the arena is mutably split.
fn view<'m, const T: usize, const O: usize>(model: &'m Model<'m, T, O>) -> ModelView<'m> {
    ModelView {
        bytes: model.bytes(),
        tensors: &model.tensors,
    }
}

/// Resolves tensor data from the model alone (constants, folded float16), or from an
/// already split arena slot.
struct ModelView<'m> {
    bytes: &'m [u8],
    tensors: &'m [TensorMeta<'m>],
}

impl<'m> ModelView<'m> {
    fn float_data<'x>(
        &self,
        t: usize,
        slot: &'x [u8],
        op: usize,
    ) -> Result<FloatData<'x>, InterpreterError>
    where
        'm: 'x,
    {
        let m = self;
        Ok(match m.tensors[t].location {
            Location::Arena { .. } => FloatData::Native(f32s(op, slot)?),
            Location::Constant { start, len } => {
                let b = &m.bytes[start as usize..(start + len) as usize];
                match m.tensors[t].ty {
                    ElementType::F16 => FloatData::Half(b),
                    _ => FloatData::LittleEndian(b),
                }
            }
            Location::FoldedHalf { source } => match m.tensors[source as usize].location {
                Location::Constant { start, len } => {
                    FloatData::Half(&m.bytes[start as usize..(start + len) as usize])
                }
                _ => return Err(InterpreterError::Internal { op }),
            },
            Location::Unused => return Err(InterpreterError::Internal { op }),
        })
    }

    /// Tensor `t`'s per-channel scales: little-endian f32 bytes in place in the model.
    fn channel_scales(&self, t: usize) -> Option<&'m [u8]> {
        let q = &self.tensors[t].quant;
        let at = q.scales_at as usize;
        self.bytes.get(at..at + 4 * q.channels as usize)
    }

    /// Tensor `t`'s per-channel zero points: little-endian i64 bytes in place in the
    /// model (as many as its scales: loading checks it).
    fn channel_zero_points(&self, t: usize) -> &'m [u8] {
        let q = &self.tensors[t].quant;
        let at = q.zero_points_at as usize;
        self.bytes
            .get(at..at + 8 * q.zero_points as usize)
            .unwrap_or(&[])
    }

    fn constant(&self, t: usize) -> &'m [u8] {
        match self.tensors[t].location {
            Location::Constant { start, len } => {
                &self.bytes[start as usize..(start + len) as usize]
            }
            _ => &[],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Ranges over a 12-byte arena: empty ones (inside, at its end, past it), overlapping
    /// and adjacent pairs, one running past the end, the whole arena.
    const RANGES: [Range<usize>; 13] = [
        0..0,
        0..4,
        2..6,
        4..8,
        8..8,
        5..5,
        6..10,
        9..12,
        12..13,
        0..12,
        3..4,
        10..12,
        13..13,
    ];

    /// A 12-byte arena whose byte `i` is `i`.
    fn numbered() -> [u8; 12] {
        core::array::from_fn(|i| i as u8)
    }

    #[test]
    fn split2_gives_what_carve_gives() {
        for a in RANGES.iter() {
            for b in RANGES.iter() {
                let (mut m1, mut m2) = (numbered(), numbered());
                let c = carve(&mut m1, [a.clone(), b.clone()]);
                let s = split2(&mut m2, a.clone(), b.clone());
                match (c, s) {
                    (Some([c0, c1]), Some([s0, s1])) => {
                        assert_eq!((&*c0, &*c1), (&*s0, &*s1), "{a:?} {b:?}");
                    }
                    (None, None) => {}
                    (c, s) => panic!("{a:?} {b:?}: carve {c:?}, split2 {s:?}"),
                }
            }
        }
    }

    /// `carve` of three ranges against the definition: every non-empty range inside the
    /// arena and no two of them overlapping give those slices (empty ranges empty ones);
    /// anything else gives `None`.
    #[test]
    fn carve_of_three_is_the_definition() {
        let mut cut = 0;
        for a in RANGES.iter() {
            for b in RANGES.iter() {
                for c in RANGES.iter() {
                    let rs = [a.clone(), b.clone(), c.clone()];
                    let inside = rs.iter().all(|r| r.is_empty() || r.end <= 12);
                    let disjoint = (0..3).all(|i| {
                        (0..i).all(|j| {
                            let (p, q) = (&rs[i], &rs[j]);
                            p.is_empty() || q.is_empty() || p.end <= q.start || q.end <= p.start
                        })
                    });
                    let mut m = numbered();
                    let expected: std::vec::Vec<std::vec::Vec<u8>> = rs
                        .iter()
                        .map(|r| {
                            if r.is_empty() {
                                std::vec![]
                            } else {
                                m.get(r.clone()).map_or(std::vec![], |s| s.to_vec())
                            }
                        })
                        .collect();
                    match carve(&mut m, rs.clone()) {
                        Some(got) => {
                            assert!(inside && disjoint, "{rs:?}");
                            for (g, e) in got.iter().zip(&expected) {
                                assert_eq!(&g[..], &e[..], "{rs:?}");
                            }
                            cut += 1;
                        }
                        None => assert!(!(inside && disjoint), "{rs:?}"),
                    }
                }
            }
        }
        assert!(cut > 100, "{cut}");
    }
}
