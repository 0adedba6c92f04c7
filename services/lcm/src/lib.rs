//! Pure-Rust LCM runtime.
