//! Parametrisation of the meridian curves.
//!
//! The surface energy only sees the shape of a curve: moving nodes along it
//! costs nothing in the continuum and, on P1 polylines, the discrete area is
//! even concave along the curve, so node spacing must be fixed by something
//! else without biasing the shape. Two devices:
//!
//! - **Equidistribution penalty** (reference caps, and Γ3 always): for a
//!   curve of N segments with lengths L_j and positive weights w_j, and an
//!   auxiliary unknown m per curve (the mean weighted length),
//!
//!   P = N Σ_j (L_j/w_j − m)²
//!
//!   Stationarity in m makes m the mean of L_j/w_j, so P is N times the
//!   variance of the weighted lengths. Unlike the arc-length penalty
//!   ε∫|σ'|² ds of the source paper, whose gradient is a tension ε σ''
//!   pulling every node along the normal (a shape bias ∝ ε κ that must
//!   exceed the discrete area's concavity along the curve, ε ≳ 3/N²), P and
//!   its gradient vanish on every polyline with the prescribed length
//!   ratios; its stiffness against any tangential redistribution u(s) is
//!   ≈ ∫ u'² ds (high-frequency modes: ≈ 4N per node, the order of the
//!   surface energy's normal stiffness). At the minimiser the ratios are off
//!   only by the energy's discrete tangential force over that stiffness, so
//!   the shape bias is of higher order than the O(h²) discretisation error.
//!   (Penalising only consecutive differences (L_j − L_{j+1})² would leave
//!   smooth redistributions nearly free, ~h²∫u''², and Newton stalls.)
//!   Uniform weights give arc-length spacing; the tests show graded weights
//!   give the same shape to O(h²).
//! - **Tensile pinning of the membrane caps** (current state):
//!   η ∫ |σ'|² ds = η N Σ_e L_e², a tension ≈ 2η|Γ| that holds nodes where W*
//!   has no stiffness (crumpled patches; the meridian spacing along a
//!   meridionally wrinkled wall). Being tensile it pulls a crumpled patch's
//!   nodes to uniform spacing *inside* the crumpled set (λθ falls towards the
//!   axis), whereas a pinning towards the reference (η∫|σ' − σ0'|²) pushes
//!   them onto the crumpled/meridional boundary, where the Hessian jumps and
//!   Newton crawls. With η = 1e-6 its tension is ~1e-6 γ: the Ṽ = 1 state
//!   differs from the reference by that much (tests measure it).
//!
//! - **Compression floor of the membrane caps** (current state): W* lets a
//!   crumpled or meridionally slack element shorten without limit, and the
//!   tensile pinning then bunches the slack material of a fold into elements
//!   of vanishing length (λs → 0), where ∇²L ~ 1/L wrecks the Newton system.
//!   A barrier on λs = L/L0 below λ̂ = 0.5, κ_λ A0 b(λs − 0.25) with the
//!   contact barrier's b and A0 = 2π r̄0 L0, keeps λs > 0.25: a fold stores at
//!   most a fourfold meridional compression per element. It is inactive
//!   (exactly zero) wherever λs > 0.5, i.e. everywhere but in such folds.
//!
//! Reference: SPEC §4 (reference-state parametrisation, crumpled patches).

use crate::geometry::{Point, SegmentJet, length};

/// Equidistribution penalty c (L/w − m)² of one segment: value, gradient
/// and Hessian in (r_a, z_a, r_b, z_b, m). `c` is the curve's factor N.
pub fn equidistribution(c: f64, w: f64, m: f64, a: Point, b: Point) -> (f64, [f64; 5], [[f64; 5]; 5]) {
    equidistribution_with_length(c, w, m, &length(a, b))
}

/// [`equidistribution`] from the segment's already computed length jet.
pub fn equidistribution_with_length(c: f64, w: f64, m: f64, l: &SegmentJet) -> (f64, [f64; 5], [[f64; 5]; 5]) {
    let e = l.value / w - m;
    let mut de = [0.0; 5];
    for i in 0..4 {
        de[i] = l.grad[i] / w;
    }
    de[4] = -1.0;
    let grad = std::array::from_fn(|i| 2.0 * c * e * de[i]);
    let hess = std::array::from_fn(|i| {
        std::array::from_fn(|j| {
            let curv = if i < 4 && j < 4 { l.hess[i][j] / w } else { 0.0 };
            2.0 * c * (de[i] * de[j] + e * curv)
        })
    });
    (c * e * e, grad, hess)
}

/// Tensile pinning η N L² of one cap segment (N elements on the cap).
pub fn pinning(eta: f64, elements: usize, a: Point, b: Point) -> SegmentJet {
    let c = eta * elements as f64;
    let (dr, dz) = (b.r - a.r, b.z - a.z);
    let mut hess = [[0.0; 4]; 4];
    for i in 0..2 {
        hess[i][i] = 2.0 * c;
        hess[i + 2][i + 2] = 2.0 * c;
        hess[i][i + 2] = -2.0 * c;
        hess[i + 2][i] = -2.0 * c;
    }
    SegmentJet {
        value: c * (dr * dr + dz * dz),
        grad: [-2.0 * c * dr, -2.0 * c * dz, 2.0 * c * dr, 2.0 * c * dz],
        hess,
    }
}

/// Compression floor of one cap element (see the module docs): `None`
/// where λs ≥ 0.5.
pub fn compression_floor(weight: f64, a: Point, b: Point, a0: Point, b0: Point) -> Option<SegmentJet> {
    compression_floor_with_length(weight, &length(a, b), a0, b0, a0.distance(b0))
}

/// [`compression_floor`] from the segment's length jet `len` and its
/// reference length `l0` = |b0 − a0|, both already at hand in the assembly.
pub fn compression_floor_with_length(
    weight: f64,
    len: &SegmentJet,
    a0: Point,
    b0: Point,
    l0: f64,
) -> Option<SegmentJet> {
    const FLOOR: f64 = 0.25;
    const ONSET: f64 = 0.5;
    // Inactive almost everywhere.
    if len.value >= ONSET * l0 {
        return None;
    }
    let ls = len.value / l0;
    let (s, sh) = (ls - FLOOR, ONSET - FLOOR);
    if s <= 0.0 {
        return Some(SegmentJet { value: f64::INFINITY, ..Default::default() });
    }
    let c = weight * std::f64::consts::PI * (a0.r + b0.r) * l0;
    let (g, lg) = (s - sh, (s / sh).ln());
    let (v, d1, d2) = (-(g * g) * lg, -2.0 * g * lg - g * g / s, -2.0 * lg - 4.0 * g / s + g * g / (s * s));
    // Chain rule through λs = L/L0.
    let mut out = SegmentJet { value: c * v, ..Default::default() };
    for i in 0..4 {
        out.grad[i] = c * d1 * len.grad[i] / l0;
        for j in 0..4 {
            out.hess[i][j] = c * (d2 * len.grad[i] * len.grad[j] / (l0 * l0) + d1 * len.hess[i][j] / l0);
        }
    }
    Some(out)
}

/// Uniform or graded equidistribution weights of a curve.
#[derive(Clone, Debug, PartialEq)]
pub enum Spacing {
    /// Equal segment lengths (arc-length parametrisation).
    Uniform,
    /// Segment j of N has length ∝ 1 + a·cos(π (j − ½)/N), |a| < 1: finer at
    /// one end, coarser at the other. Used to show shape independence.
    Graded(f64),
}

impl Spacing {
    /// Weight of segment `j` (0-based) of `n`.
    pub fn weight(&self, j: usize, n: usize) -> f64 {
        match self {
            Spacing::Uniform => 1.0,
            Spacing::Graded(a) => 1.0 + a * (std::f64::consts::PI * (j as f64 + 0.5) / n as f64).cos(),
        }
    }

    /// Normalised cumulative weights of the nodes of `n` segments: where
    /// the equidistributed nodes sit along their curve's arc length (0 … 1).
    pub fn fractions(&self, n: usize) -> Vec<f64> {
        let mut s = vec![0.0; n + 1];
        for j in 0..n {
            s[j + 1] = s[j] + self.weight(j, n);
        }
        s.iter().map(|v| v / s[n]).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::tests::check_jet;

    #[test]
    fn equidistribution_derivatives_match_finite_differences() {
        let x0 = [0.1, 0.9, 0.35, 0.8, 0.2];
        let f = |x: &[f64; 5]| equidistribution(40.0, 1.1, x[4], Point::new(x[0], x[1]), Point::new(x[2], x[3]));
        let (_, g, hs) = f(&x0);
        let h = 1e-6;
        for i in 0..5 {
            let (mut xp, mut xm) = (x0, x0);
            xp[i] += h;
            xm[i] -= h;
            let (fp, gp, _) = f(&xp);
            let (fm, gm, _) = f(&xm);
            assert!(((fp - fm) / (2.0 * h) - g[i]).abs() < 1e-6 * (1.0 + g[i].abs()));
            for j in 0..5 {
                let fd = (gp[j] - gm[j]) / (2.0 * h);
                assert!((fd - hs[i][j]).abs() < 1e-5 * (1.0 + fd.abs()), "hess[{i}][{j}] {fd} vs {}", hs[i][j]);
            }
        }
        // Zero value and gradient when the weighted length equals m.
        let (v, g, _) = equidistribution(40.0, 2.0, 0.25, Point::new(0.0, 0.0), Point::new(0.3, 0.4));
        assert!(v.abs() < 1e-30 && g.iter().all(|x| x.abs() < 1e-12));
    }

    #[test]
    fn compression_floor_is_inactive_above_onset_and_smooth_below() {
        let (a0, b0) = (Point::new(0.3, 1.0), Point::new(0.4, 0.9));
        let l0 = a0.distance(b0);
        let at = |ls: f64| (Point::new(0.3, 1.0), Point::new(0.3 + ls * l0 * 0.6, 1.0 - ls * l0 * 0.8));
        let (a, b) = at(0.6);
        assert!(compression_floor(1e-3, a, b, a0, b0).is_none());
        let (a, b) = at(0.35);
        assert!(compression_floor(1e-3, a, b, a0, b0).unwrap().value > 0.0);
        check_jet(|p, q| compression_floor(1e-3, p, q, a0, b0).unwrap(), a, b, 1e-6);
    }

    #[test]
    fn pinning_derivatives_match_finite_differences() {
        check_jet(|a, b| pinning(1e-3, 50, a, b), Point::new(0.2, 0.5), Point::new(0.7, -0.1), 1e-7);
    }
}
