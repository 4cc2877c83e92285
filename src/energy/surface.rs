//! Surface energy γ|Γ| of an interface without membrane (Γ1, Γ2 in the
//! reference state, Γ3 always): density γ per current area, measure
//! 2πr ds, exact on a P1 frustum: γ π (r_a + r_b) L.
//!
//! Reference: SPEC §3 (E0).

use crate::geometry::{Point, SegmentJet, area_with_length};

/// Add γ |Γ_e| of one segment to `out`, given the segment's length jet.
pub fn add_segment(out: &mut SegmentJet, gamma: f64, len: &SegmentJet, a: Point, b: Point) {
    out.add_scaled(&area_with_length(len, a, b), gamma);
}
