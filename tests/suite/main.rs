//! Verification and interface tests of floatdrop (SPEC §5), one module per theme.

mod common;
mod reference;
