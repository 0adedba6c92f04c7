//! Generated LCM types.
