//! Nothing but the benches (`kernels.rs`); see `Cargo.toml`.
