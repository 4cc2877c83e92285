//! Post-processing of converged states: the summary scalars, and the
//! strong-form diagnostics that tests check a converged state against
//! (SPEC §4):
//!
//! - Laplace: Γ1: τs κs + τθ κθ = p − Bo·D·z; Γ2: = p − q − Bo(D − 1)z;
//!   Γ3: κs + κθ = q − Bo·z, normals drop→air, drop→oil, oil→air;
//! - in-plane membrane equilibrium (r τs)' = r' τθ (′ = d/d current arc length);
//! - Neumann balance τ1s t1 + τ2s t2 + t3 = 0 at the triple line (unit
//!   tangents pointing away from it) and the meniscus slope θw at the wall.
//!
//! Membrane caps are post-processed per element (stretches, tensions, regime
//! at the midpoint), into regime intervals in normalised reference arc length
//! and area fractions; every state is checked for crossings of its curves.
//!
//! End tangents are one-sided second-order (a parabola through the last
//! three nodes in chord length), curvatures those of the circle through
//! three consecutive nodes, both O(h²) on smooth curves.

use crate::assembly::{Caps, Evaluation, Model};
use crate::energy::membrane::{Membrane, Regime};
use crate::geometry::{CURVE_NAMES, EXPOSED, MENISCUS, Point, SUBMERGED, Shape};

/// Scalars of a converged state.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Summary {
    /// Energy (E0 or E*), without parametrisation terms.
    pub energy: f64,
    /// Drop pressure p (relative to air, at z = 0).
    pub p: f64,
    /// Oil pressure q.
    pub q: f64,
    /// Triple-line point.
    pub triple_line: Point,
    /// Where the drop appears to meet the oil surface
    /// ([`Shape::apparent_triple_line`] within the barrier's d̂, or without
    /// contact 0.1 of the mean cap segment, the default d̂): `triple_line`
    /// unless a fold of Γ2 pressed under Γ3 or a flap of Γ1 on it reaches
    /// further out, hiding it from a side view.
    pub apparent_triple_line: Point,
    /// Top apex height.
    pub apex_top: f64,
    /// Bottom apex height.
    pub apex_bottom: f64,
    /// Meniscus contact height on the wall.
    pub wall_height: f64,
    /// Drop volume.
    pub drop_volume: f64,
    /// Oil volume.
    pub oil_volume: f64,
    /// Volume of revolution of the side-view silhouette
    /// ([`Shape::silhouette_volume`]): what a photo's volume measures, above
    /// `drop_volume` where a dimple or a fold is hidden from the side.
    pub silhouette_volume: f64,
}

/// Summary of the state `x` of `model`.
pub fn summary(model: &Model, x: &[f64]) -> Summary {
    let mut f = vec![0.0; x.len()];
    let Evaluation { energy, drop_volume, oil_volume, .. } =
        model.evaluate(x, &mut f, None).expect("a converged state evaluates");
    let shape = model.layout.shape(x);
    Summary {
        energy,
        p: x[model.layout.p_index()],
        q: x[model.layout.q_index()],
        triple_line: shape.triple(),
        apparent_triple_line: shape.apparent_triple_line(touch_distance(model, &shape)),
        apex_top: shape.apex_top(),
        apex_bottom: shape.apex_bottom(),
        wall_height: shape.wall_height(),
        drop_volume,
        oil_volume,
        silhouette_volume: shape.silhouette_volume(),
    }
}

/// Distance within which a cap touches the meniscus: the barrier's d̂,
/// or without contact the default d̂ on this shape's mean cap segment.
fn touch_distance(model: &Model, shape: &Shape) -> f64 {
    model.contact().map_or_else(
        || crate::evaporation::ContactOptions::default().distance * crate::evaporation::mean_cap_segment(shape),
        |cm| cm.barrier.d_hat,
    )
}

/// Number of unstable modes of a converged state (0: a local minimum).
pub use crate::solver::stability::unstable_modes;

/// Unit tangent at the last node of `pts`, pointing back into the curve,
/// from the parabola through the last three nodes (chord-length parameter).
pub fn end_tangent(pts: &[Point]) -> [f64; 2] {
    let n = pts.len();
    let (p0, p1, p2) = (pts[n - 1], pts[n - 2], pts[n - 3]);
    let (h1, h2) = (p0.distance(p1), p1.distance(p2));
    // Derivative at s = 0 of the interpolant through s = 0, h1, h1 + h2.
    let (a, b) = (h1, h1 + h2);
    let c0 = -(a + b) / (a * b);
    let c1 = b / (a * (b - a));
    let c2 = -a / (b * (b - a));
    let d = [c0 * p0.r + c1 * p1.r + c2 * p2.r, c0 * p0.z + c1 * p1.z + c2 * p2.z];
    let l = d[0].hypot(d[1]);
    [d[0] / l, d[1] / l]
}

/// Unit tangent at the first node of `pts`, pointing into the curve.
pub fn start_tangent(pts: &[Point]) -> [f64; 2] {
    let rev: Vec<Point> = pts[..3].iter().rev().copied().collect();
    end_tangent(&rev)
}

/// Residual of the triple-line force balance τ1 t1 + τ2 t2 + t3 with the
/// meridional tensions `tension` = (τ1s, τ2s) at the triple line.
pub fn triple_line_balance(shape: &Shape, tension: [f64; 2]) -> [f64; 2] {
    let t1 = end_tangent(&shape.curves[EXPOSED]);
    let t2 = end_tangent(&shape.curves[SUBMERGED]);
    let t3 = end_tangent(&shape.curves[MENISCUS]);
    [tension[0] * t1[0] + tension[1] * t2[0] + t3[0], tension[0] * t1[1] + tension[1] * t2[1] + t3[1]]
}

/// Slope angle of the meniscus at the wall (> 0: rising towards the wall).
pub fn wall_slope(shape: &Shape) -> f64 {
    let t = start_tangent(&shape.curves[MENISCUS]);
    (-t[1]).atan2(-t[0])
}

/// Sign of the normal rotation per curve: n = s·(−t_z, t_r) with t along
/// the curve's node order (s = +1 on Γ1, −1 on Γ2 and Γ3).
fn normal_sign(curve: usize) -> f64 {
    if curve == EXPOSED { 1.0 } else { -1.0 }
}

/// Principal curvatures (κs, κθ) at interior node `i` of `curve`, with the
/// SPEC §4 normals (a sphere has κs = κθ = 1/a).
pub fn curvatures(shape: &Shape, curve: usize, i: usize) -> (f64, f64) {
    let pts = &shape.curves[curve];
    let (a, b, c) = (pts[i - 1], pts[i], pts[i + 1]);
    // Circle through three points: signed curvature 2·cross/(|ab||bc||ca|).
    let cross = (b.r - a.r) * (c.z - a.z) - (b.z - a.z) * (c.r - a.r);
    let k = 2.0 * cross / (a.distance(b) * b.distance(c) * c.distance(a));
    let (tr, tz) = (c.r - a.r, c.z - a.z);
    let l = tr.hypot(tz);
    let s = normal_sign(curve);
    let n_r = s * (-tz / l);
    // cross > 0 turns counter-clockwise, i.e. towards (−t_z, t_r); κs = −t'·n.
    (-s * k, n_r / b.r)
}

/// Normal-equilibrium residual at interior node `i` of `curve` with
/// tensions (τs, τθ) there (1 on Γ3): τs κs + τθ κθ − pressure jump.
pub fn laplace_residual(model: &Model, x: &[f64], curve: usize, i: usize, tension: (f64, f64)) -> f64 {
    let shape = model.layout.shape(x);
    let ph = &model.physics;
    let (p, q) = (x[model.layout.p_index()], x[model.layout.q_index()]);
    let z = shape.curves[curve][i].z;
    let jump = match curve {
        EXPOSED => p - ph.bond * ph.density_ratio * z,
        SUBMERGED => p - q - ph.bond * (ph.density_ratio - 1.0) * z,
        _ => q - ph.bond * z,
    };
    let (ks, kt) = curvatures(&shape, curve, i);
    tension.0 * ks + tension.1 * kt - jump
}

/// Per-element state of a membrane cap at the element midpoint.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct ElementState {
    /// Normalised reference arc length of the midpoint (0 on the axis, 1 at the triple line).
    pub s0_mid: f64,
    /// Meridional stretch λs.
    pub lambda_s: f64,
    /// Hoop stretch λθ at the midpoint.
    pub lambda_theta: f64,
    /// Meridional tension τs.
    pub tau_s: f64,
    /// Hoop tension τθ.
    pub tau_theta: f64,
    /// Regime at the midpoint.
    pub regime: Regime,
    /// Contact pressure: the barrier's normal force per unit reference area,
    /// mean of the element's two nodes (0 without contact).
    pub contact_pressure: f64,
}

/// A maximal run of one regime along a cap, in normalised reference arc length.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct RegimeInterval {
    /// The regime.
    pub regime: Regime,
    /// Start (s0).
    pub s0_start: f64,
    /// End (s0).
    pub s0_end: f64,
}

/// Cumulative reference arc length at the nodes of a cap, normalised to [0, 1].
pub fn reference_arclength(reference: &[Point]) -> Vec<f64> {
    let mut s = vec![0.0];
    for w in reference.windows(2) {
        s.push(s.last().unwrap() + w[0].distance(w[1]));
    }
    let total = *s.last().unwrap();
    s.iter_mut().for_each(|v| *v /= total);
    s
}

/// Element states of cap `cap` (0 = Γ1, 1 = Γ2) of a membrane model.
pub fn cap_elements(model: &Model, x: &[f64], cap: usize) -> Option<Vec<ElementState>> {
    let Caps::Membrane { laws, reference, .. } = &model.caps else { return None };
    let shape = model.layout.shape(x);
    let s0 = reference_arclength(&reference[cap]);
    let stretches = model.midpoint_stretches(&shape, cap)?;
    Some(
        stretches
            .into_iter()
            .enumerate()
            .map(|(e, (ls, lt))| {
                let (ts, tt, regime) = laws[cap].tensions(ls, lt);
                ElementState {
                    s0_mid: 0.5 * (s0[e] + s0[e + 1]),
                    lambda_s: ls,
                    lambda_theta: lt,
                    tau_s: ts,
                    tau_theta: tt,
                    regime,
                    contact_pressure: 0.0,
                }
            })
            .collect(),
    )
}

/// Regime intervals of a cap. Boundaries between elements of different
/// regimes are placed where the regime's indicator
/// ([`Membrane::boundary_indicator`]), linear between the two midpoints,
/// changes sign: sub-element accuracy.
pub fn regime_intervals(law: &Membrane, elements: &[ElementState]) -> Vec<RegimeInterval> {
    let mut out: Vec<RegimeInterval> = Vec::new();
    let mut start = 0.0;
    for e in 0..elements.len() {
        let here = elements[e];
        let end = match elements.get(e + 1) {
            None => 1.0,
            Some(next) if next.regime == here.regime => continue,
            Some(next) => {
                let f0 = law.boundary_indicator(here.regime, next.regime, here.lambda_s, here.lambda_theta);
                let f1 = law.boundary_indicator(here.regime, next.regime, next.lambda_s, next.lambda_theta);
                let t = if f0 > 0.0 && f1 < 0.0 { f0 / (f0 - f1) } else { 0.5 };
                here.s0_mid + t * (next.s0_mid - here.s0_mid)
            }
        };
        out.push(RegimeInterval { regime: here.regime, s0_start: start, s0_end: end });
        start = end;
    }
    out
}

/// Fraction of the cap's reference area in each regime (order of
/// [`Regime::ALL`]), from the intervals.
pub fn area_fractions(reference: &[Point], intervals: &[RegimeInterval]) -> [f64; 4] {
    let s0 = reference_arclength(reference);
    // Cumulative reference area at the nodes, linear in s0 inside an element.
    let mut area = vec![0.0];
    for w in reference.windows(2) {
        area.push(area.last().unwrap() + std::f64::consts::PI * (w[0].r + w[1].r) * w[0].distance(w[1]));
    }
    let total = *area.last().unwrap();
    let at = |s: f64| -> f64 {
        let k = s0.partition_point(|v| *v < s).clamp(1, s0.len() - 1);
        let t = (s - s0[k - 1]) / (s0[k] - s0[k - 1]);
        area[k - 1] + t * (area[k] - area[k - 1])
    };
    let mut out = [0.0; 4];
    for iv in intervals {
        let k = Regime::ALL.iter().position(|r| *r == iv.regime).unwrap();
        out[k] += (at(iv.s0_end) - at(iv.s0_start)) / total;
    }
    out
}

/// A place where two segments of the curves cross.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Crossing {
    /// First curve (name as in output files).
    pub curve_a: &'static str,
    /// Its normalised arc length at the crossing segment's midpoint.
    pub s_a: f64,
    /// Second curve.
    pub curve_b: &'static str,
    /// Its normalised arc length.
    pub s_b: f64,
    /// Radius of the crossing point.
    pub r: f64,
    /// Height of the crossing point.
    pub z: f64,
}

/// Contact of a converged state: the barrier's parameters, the pairs closer
/// than d̂ (recomputed from the state by the broad phase, not taken from the
/// solver's candidate set), and per cap the s0 intervals in contact with
/// the curves they touch ("self" for the cap itself).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct ContactReport {
    /// Barrier activation distance d̂.
    pub d_hat: f64,
    /// Barrier stiffness κ = κ₀/d̂.
    pub kappa: f64,
    /// Node–segment pairs closer than d̂.
    pub active_pairs: usize,
    /// Smallest node–segment distance among them.
    pub min_distance: Option<f64>,
    /// Contact intervals per cap.
    pub intervals: std::collections::BTreeMap<&'static str, Vec<crate::contact::ContactInterval>>,
    /// Largest barrier pressure.
    pub max_pressure: f64,
}

/// The contact report of `x` and the node pressures of the three curves
/// (None when the model has no contact).
pub fn contact_report(model: &Model, x: &[f64]) -> Option<(ContactReport, [Vec<f64>; 3])> {
    let cm = model.contact()?;
    let shape = model.layout.shape(x);
    let d_hat = cm.barrier.d_hat;
    let (mut pairs, watched) = crate::contact::candidates(&shape, d_hat, 0.0);
    pairs.extend(watched);
    let distance = |p: &crate::contact::Pair| p.distance(&shape);
    pairs.retain(|p| distance(p) < d_hat);
    let min_distance = pairs.iter().map(distance).reduce(f64::min);
    let nodes = crate::contact::node_pressures(&shape, &pairs, &cm.barrier);
    let mut intervals = std::collections::BTreeMap::new();
    if let Caps::Membrane { reference, .. } = &model.caps {
        for c in 0..2 {
            let s0 = reference_arclength(&reference[c]);
            intervals.insert(CURVE_NAMES[c], crate::contact::cap_intervals(c, &s0, &nodes[c]));
        }
    }
    let pressures: [Vec<f64>; 3] = std::array::from_fn(|c| nodes[c].iter().map(|n| n.0).collect());
    let max_pressure = pressures.iter().flatten().copied().fold(0.0, f64::max);
    let report = ContactReport {
        d_hat,
        kappa: cm.barrier.kappa,
        active_pairs: pairs.len(),
        min_distance,
        intervals,
        max_pressure,
    };
    Some((report, pressures))
}

/// Every crossing between non-adjacent segments of Γ1, Γ2, Γ3 (one curve
/// with itself or two curves), found by a sweep over the segments' height
/// ranges. Segments sharing a node (neighbours, and the three at the
/// triple line) are not compared.
pub fn crossings(shape: &Shape) -> Vec<Crossing> {
    struct Seg {
        curve: usize,
        index: usize,
        a: Point,
        b: Point,
        zmin: f64,
        zmax: f64,
    }
    let counts: Vec<usize> = shape.curves.iter().map(|c| c.len() - 1).collect();
    let mut segs: Vec<Seg> = Vec::new();
    for (c, pts) in shape.curves.iter().enumerate() {
        for (i, w) in pts.windows(2).enumerate() {
            segs.push(Seg { curve: c, index: i, a: w[0], b: w[1], zmin: w[0].z.min(w[1].z), zmax: w[0].z.max(w[1].z) });
        }
    }
    segs.sort_by(|x, y| x.zmin.total_cmp(&y.zmin));
    let shares_node = |x: &Seg, y: &Seg| {
        if x.curve == y.curve {
            return x.index.abs_diff(y.index) <= 1;
        }
        // Only the last segments of different curves meet (at the triple line).
        x.index == counts[x.curve] - 1 && y.index == counts[y.curve] - 1
    };
    let mut out = Vec::new();
    for i in 0..segs.len() {
        for j in i + 1..segs.len() {
            if segs[j].zmin > segs[i].zmax {
                break;
            }
            let (x, y) = (&segs[i], &segs[j]);
            if shares_node(x, y) {
                continue;
            }
            let (rx0, rx1) = (x.a.r.min(x.b.r), x.a.r.max(x.b.r));
            let (ry0, ry1) = (y.a.r.min(y.b.r), y.a.r.max(y.b.r));
            if rx1 < ry0 || ry1 < rx0 {
                continue;
            }
            if crate::geometry::segments_intersect(x.a, x.b, y.a, y.b) {
                let (p, q) = if (x.curve, x.index) <= (y.curve, y.index) { (x, y) } else { (y, x) };
                // Intersection point (midpoint of the first segment when parallel).
                let (d1, d2) = ((p.b.r - p.a.r, p.b.z - p.a.z), (q.b.r - q.a.r, q.b.z - q.a.z));
                let den = d1.0 * d2.1 - d1.1 * d2.0;
                let t = if den.abs() > 1e-300 {
                    (((q.a.r - p.a.r) * d2.1 - (q.a.z - p.a.z) * d2.0) / den).clamp(0.0, 1.0)
                } else {
                    0.5
                };
                out.push(Crossing {
                    curve_a: CURVE_NAMES[p.curve],
                    s_a: (p.index as f64 + 0.5) / counts[p.curve] as f64,
                    curve_b: CURVE_NAMES[q.curve],
                    s_b: (q.index as f64 + 0.5) / counts[q.curve] as f64,
                    r: p.a.r + t * d1.0,
                    z: p.a.z + t * d1.1,
                });
            }
        }
    }
    out.sort_by(|x, y| (x.curve_a, x.s_a).partial_cmp(&(y.curve_a, y.s_a)).unwrap());
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn circle_curvatures_and_tangents() {
        // Upper cap of a sphere of radius 2 centred at z = 1 (Γ1 orientation).
        let pts: Vec<Point> = (0..=40)
            .map(|i| {
                let phi = 1.2 * i as f64 / 40.0;
                Point::new(2.0 * phi.sin(), 1.0 + 2.0 * phi.cos())
            })
            .collect();
        let shape = Shape { curves: [pts.clone(), pts.clone(), pts.clone()] };
        let (ks, kt) = curvatures(&shape, EXPOSED, 20);
        assert!((ks - 0.5).abs() < 1e-12 && (kt - 0.5).abs() < 1e-3);
        let t = end_tangent(&pts);
        // At φ = 1.2 the tangent back along the curve is (−cos φ, sin φ).
        assert!((t[0] + 1.2f64.cos()).abs() < 1e-3 && (t[1] - 1.2f64.sin()).abs() < 1e-3);
    }
}
