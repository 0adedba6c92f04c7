//! LCM code generator.
