//! The arena planner: places every buffer that is needed at run time so that buffers alive
//! at the same time never overlap, reusing the memory of dead ones.
//!
//! Greedy by size, as TFLM's `GreedyMemoryPlanner`: buffers are taken largest first and each
//! goes to the lowest offset that does not collide with an already placed buffer whose
//! lifetime overlaps. Fixed capacity, no allocation.

/// Alignment of every planned buffer (enough for f32 and i32 elements).
pub const BUFFER_ALIGN: usize = 4;

/// One buffer to place: its size and the first and last operator that touch it (inclusive).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Request {
    /// Size in bytes.
    pub size: usize,
    /// First operator index at which the buffer must hold data.
    pub first: usize,
    /// Last operator index at which the buffer is read.
    pub last: usize,
}

impl Request {
    fn overlaps_in_time(&self, other: &Request) -> bool {
        self.first <= other.last && other.first <= self.last
    }
}

fn align_up(x: usize) -> usize {
    x.div_ceil(BUFFER_ALIGN) * BUFFER_ALIGN
}

/// The buffers of one plan, as the planner sees them: `count` slots, each with a request
/// (or none: not an arena buffer) and an offset once placed.
pub trait Buffers {
    /// Number of slots.
    fn count(&self) -> usize;
    /// Slot `k`'s buffer, `None` when the slot needs no arena memory.
    fn request(&self, k: usize) -> Option<Request>;
    /// Slot `k`'s offset, `None` until [`set_offset`](Self::set_offset) placed it.
    fn offset(&self, k: usize) -> Option<usize>;
    /// Places slot `k` at `offset`.
    fn set_offset(&mut self, k: usize, offset: usize);
}

/// Places every requested buffer of `buffers` (none may be placed yet) and returns the total
/// bytes needed.
///
/// Buffers are taken largest first, ties in slot order, by selection rather than a sort: a
/// plan has at most about a hundred buffers, and no sort routine is linked into firmware.
#[inline(never)]
pub fn plan_buffers(buffers: &mut impl Buffers) -> usize {
    let n = buffers.count();
    let mut total = 0usize;
    loop {
        // The largest unplaced buffer (the first of equals).
        let mut next: Option<(usize, Request)> = None;
        for k in 0..n {
            if buffers.offset(k).is_some() {
                continue;
            }
            if let Some(req) = buffers.request(k) {
                if next.is_none_or(|(_, best)| req.size > best.size) {
                    next = Some((k, req));
                }
            }
        }
        let Some((i, req)) = next else {
            return total;
        };
        let size = align_up(req.size);
        // Live neighbours: placed, non-empty and overlapping in time.
        let neighbour = |buffers: &dyn Buffers, j: usize| -> Option<(usize, usize)> {
            let other = buffers.request(j)?;
            let at = buffers.offset(j)?;
            (req.overlaps_in_time(&other) && other.size > 0)
                .then(|| (at, at + align_up(other.size)))
        };
        let fits = |buffers: &dyn Buffers, at: usize| {
            (0..n).all(|j| match neighbour(buffers, j) {
                Some((o_start, o_end)) => at + size <= o_start || o_end <= at,
                None => true,
            })
        };
        // Candidate offsets: 0 and the end of each live neighbour; take the lowest that fits.
        let mut best = usize::MAX;
        if size == 0 || fits(buffers, 0) {
            best = 0;
        } else {
            for j in 0..n {
                if let Some((_, candidate)) = neighbour(buffers, j) {
                    if candidate < best && fits(buffers, candidate) {
                        best = candidate;
                    }
                }
            }
        }
        buffers.set_offset(i, best);
        total = total.max(best + size);
    }
}

/// `requests` with an offset each, as [`Buffers`].
#[cfg(test)]
struct Slices<'x, const N: usize> {
    requests: &'x [Request],
    offsets: &'x mut [usize],
    placed: [bool; N],
}

#[cfg(test)]
impl<const N: usize> Buffers for Slices<'_, N> {
    fn count(&self) -> usize {
        self.requests.len().min(N).min(self.offsets.len())
    }
    fn request(&self, k: usize) -> Option<Request> {
        Some(self.requests[k])
    }
    fn offset(&self, k: usize) -> Option<usize> {
        self.placed[k].then(|| self.offsets[k])
    }
    fn set_offset(&mut self, k: usize, offset: usize) {
        self.offsets[k] = offset;
        self.placed[k] = true;
    }
}

/// Places `requests`; writes each buffer's offset into `offsets` (same order) and returns the
/// total bytes needed. `N` bounds the number of requests.
#[cfg(test)]
pub fn plan<const N: usize>(requests: &[Request], offsets: &mut [usize]) -> usize {
    debug_assert!(requests.len() <= N && offsets.len() >= requests.len());
    plan_buffers(&mut Slices::<N> {
        requests,
        offsets,
        placed: [false; N],
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn r(size: usize, first: usize, last: usize) -> Request {
        Request { size, first, last }
    }

    #[test]
    fn chain_reuses_dead_buffers() {
        // input(0..=0) → a(0..=1) → b(1..=2) → out(2..=3): at most two live at once.
        let reqs = [r(24, 0, 0), r(400, 0, 1), r(200, 1, 2), r(16, 2, 3)];
        let mut off = [0; 4];
        let total = plan::<8>(&reqs, &mut off);
        assert_eq!(total, 600, "the widest pair (400 + 200) bounds the arena");
        assert_eq!(off[1], 0);
        assert_eq!(off[2], 400);
        // The input is dead before `b` is born, so it shares `b`'s place; the output reuses `a`'s.
        assert_eq!(off[0], 400);
        assert_eq!(off[3], 0);
    }

    #[test]
    fn simultaneous_buffers_never_overlap() {
        let reqs = [r(10, 0, 3), r(7, 1, 2), r(33, 2, 2), r(5, 0, 0), r(9, 3, 3)];
        let mut off = [0; 5];
        let total = plan::<8>(&reqs, &mut off);
        for i in 0..reqs.len() {
            assert!(off[i] % BUFFER_ALIGN == 0);
            assert!(off[i] + reqs[i].size <= total);
            for j in 0..i {
                if reqs[i].overlaps_in_time(&reqs[j]) {
                    let (a, b) = (off[i]..off[i] + reqs[i].size, off[j]..off[j] + reqs[j].size);
                    assert!(a.end <= b.start || b.end <= a.start, "{i} and {j} collide");
                }
            }
        }
        // 36 (33 aligned) + 12 (10 aligned) + 8 (7 aligned) live together at op 2.
        assert_eq!(total, 56);
    }
}
