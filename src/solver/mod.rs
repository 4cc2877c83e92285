//! Solvers of the discrete equilibrium problem: [`newton`] for one state
//! (KKT Newton with H¹ pseudo-time globalisation) and [`continuation`] for
//! branches of states in one parameter (Bo, θw, Ṽ) with fold detection;
//! [`stability`] for the unstable modes of a converged state.

pub mod continuation;
pub mod newton;
pub mod stability;
