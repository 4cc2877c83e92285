//! Volume constraints V_d = V̄_d (multiplier p) and V_ℓ = V̄_ℓ (multiplier
//! q), with V = ∮ π r² dz by Green's theorem (SPEC §3):
//!
//! - V_d = ∫_Γ2 π r² z' ds − ∫_Γ1 π r² z' ds
//! - V_ℓ = π R² z_w + ∫_Γ3 π r² z' ds − ∫_Γ2 π r² z' ds
//!
//! Reference: SPEC §3–§4.

use std::f64::consts::PI;

/// Signs (in V_d, in V_ℓ) of a segment of curve `curve` (0 = Γ1, 1 = Γ2, 2 = Γ3).
pub fn curve_signs(curve: usize) -> (f64, f64) {
    match curve {
        0 => (-1.0, 0.0),
        1 => (1.0, -1.0),
        _ => (0.0, 1.0),
    }
}

/// Volume of the oil column under the wall contact point, π R² z_w, and its derivative in z_w.
pub fn wall_column(radius: f64, z_w: f64) -> [f64; 2] {
    let c = PI * radius * radius;
    [c * z_w, c]
}
