//! The micro-interpreter: a validated zero-copy model view, a lifetime planner and kernels; no_std, no heap.
