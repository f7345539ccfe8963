//! Training the MLP in Rust.
