//! The arena planner: places every buffer that is needed at run time so that buffers alive
//! at the same time never overlap, reusing the memory of dead ones.
//!
//! Greedy by size, as TFLM's `GreedyMemoryPlanner`: buffers are taken largest first and each
//! goes to the lowest offset that does not collide with an already placed buffer whose
//! lifetime overlaps. Fixed capacity, no allocation.

use heapless::Vec;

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

/// Places `requests`; writes each buffer's offset into `offsets` (same order) and returns the
/// total bytes needed. `N` bounds the number of requests.
pub fn plan<const N: usize>(requests: &[Request], offsets: &mut [usize]) -> usize {
    debug_assert!(requests.len() <= N && offsets.len() >= requests.len());
    let mut order: Vec<usize, N> = Vec::new();
    for i in 0..requests.len().min(N) {
        let _ = order.push(i);
    }
    // Largest first; ties keep model order so the plan is deterministic.
    order.sort_unstable_by(|&a, &b| requests[b].size.cmp(&requests[a].size).then(a.cmp(&b)));
    let mut placed: Vec<usize, N> = Vec::new();
    let mut total = 0usize;
    for &i in order.iter() {
        let req = &requests[i];
        let size = align_up(req.size);
        // Candidate offsets: 0 and the end of each live neighbour; take the lowest that fits.
        let mut best = usize::MAX;
        let fits = |at: usize| {
            placed.iter().all(|&j| {
                let other = &requests[j];
                if !req.overlaps_in_time(other) || other.size == 0 {
                    return true;
                }
                let (o_start, o_end) = (offsets[j], offsets[j] + align_up(other.size));
                at + size <= o_start || o_end <= at
            })
        };
        if size == 0 || fits(0) {
            best = 0;
        } else {
            for &j in placed.iter() {
                if !req.overlaps_in_time(&requests[j]) {
                    continue;
                }
                let candidate = offsets[j] + align_up(requests[j].size);
                if candidate < best && fits(candidate) {
                    best = candidate;
                }
            }
        }
        offsets[i] = best;
        total = total.max(best + size);
        let _ = placed.push(i);
    }
    total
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
