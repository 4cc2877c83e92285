//! The energy terms of SPEC §3, one module per term. Each gives the value,
//! gradient and Hessian of one P1 meridian segment (or one node) as a
//! [`SegmentJet`](crate::geometry::SegmentJet); [`crate::assembly`] scatters
//! them into the global KKT system.
//!
//! Reference state:  E0 = γ1|Γ1| + γ2|Γ2| + |Γ3| − 2πR sin θw z_w + Bo·D·M_d + Bo·M_ℓ
//! Current state:    E* = Σα ∫_Γ0α W*α dA0 + |Γ3| − 2πR sin θw z_w + Bo·D·M_d + Bo·M_ℓ
//!
//! subject to V_d = V̄_d and V_ℓ = V̄_ℓ (multipliers p, q) and the
//! parametrisation constraints of [`regularisation`].

pub mod contact;
pub mod gravity;
pub mod membrane;
pub mod regularisation;
pub mod surface;
pub mod volume;
pub mod wall;
