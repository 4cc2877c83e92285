//! floatdrop: equilibrium shapes of droplets floating at an oil–air
//! interface, bare or encapsulated by a thin elastic membrane that wrinkles
//! and crumples as the droplet evaporates.

// Numerical kernels index several small arrays (gradients, Hessians, band
// columns) in lockstep; index loops read like the formulas they implement.
#![allow(clippy::needless_range_loop)]
// Every public item says what it is (STYLE.md); CI denies warnings.
#![warn(missing_docs)]

pub mod analytic;
pub mod assembly;
pub mod bench;
pub mod compare;
pub mod config;
pub mod contact;
pub mod energy;
pub mod evaporation;
pub mod fit;
pub mod geometry;
pub mod linalg;
pub mod output;
pub mod parallel;
pub mod reference;
pub mod run;
pub mod sideview;
pub mod solver;
pub mod state;
pub mod sweep;
