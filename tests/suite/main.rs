//! Verification and interface tests of floatdrop (SPEC §5), one module per theme.

mod cli;
mod common;
mod contact;
mod fit;
mod membrane;
mod reference;
mod sideview;
mod sweep;
