//! The authors' data grid, the standardiser and the seeded train/test split.
