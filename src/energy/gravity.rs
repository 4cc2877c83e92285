//! Gravitational potential energy Bo·D·M_d + Bo·M_ℓ, with the first moments
//! M = ∫ z dV written on the bounding curves by Green's theorem,
//! ∫ z dV = ∮ π r² z dz (SPEC §3):
//!
//! - M_d = ∫_Γ2 π r² z z' ds − ∫_Γ1 π r² z z' ds
//! - M_ℓ = π R² z_w²/2 + ∫_Γ3 π r² z z' ds − ∫_Γ2 π r² z z' ds
//!
//! so a segment of Γ1 carries the weight −Bo·D, of Γ2 Bo·(D − 1), of Γ3 Bo,
//! and the wall column Bo·πR² z_w²/2.
//!
//! Reference: SPEC §3.

use crate::geometry::{Point, SegmentJet, moment};
use std::f64::consts::PI;

/// Weight of a segment of curve `curve` (0 = Γ1, 1 = Γ2, 2 = Γ3) in Bo·D·M_d + Bo·M_ℓ, per unit Bo.
pub fn curve_weight(curve: usize, density_ratio: f64) -> f64 {
    match curve {
        0 => -density_ratio,
        1 => density_ratio - 1.0,
        _ => 1.0,
    }
}

/// `weight · ∫ π r² z dz` of one segment.
pub fn segment(weight: f64, a: Point, b: Point) -> SegmentJet {
    moment(a, b).scaled(weight)
}

/// Add `weight · ∫ π r² z dz` of one segment to `out` (nothing when the weight is zero).
pub fn add_segment(out: &mut SegmentJet, weight: f64, a: Point, b: Point) -> f64 {
    if weight == 0.0 {
        return 0.0;
    }
    let m = moment(a, b);
    out.add_scaled(&m, weight);
    weight * m.value
}

/// First moment of the oil column under the wall contact point, π R² z_w²/2,
/// with its first and second derivative in z_w.
pub fn wall_column_moment(radius: f64, z_w: f64) -> [f64; 3] {
    let c = PI * radius * radius;
    [0.5 * c * z_w * z_w, c * z_w, c]
}
