//! P1 meridian curves and the exact integrals of their surfaces of revolution.
//!
//! A meridian curve σ(s) = (r(s), z(s)) is a polyline; each segment from
//! a = (r_a, z_a) to b = (r_b, z_b) generates a frustum when revolved about
//! the z axis. For a linear segment the integrals of SPEC §3 are exact
//! polynomials of the end points (L = |b − a|, Δz = z_b − z_a):
//!
//! - area     |Γ_e| = ∫ 2π r |σ'| ds = π (r_a + r_b) L
//! - volume   V_e   = ∫ π r² z' ds   = π Δz (r_a² + r_a r_b + r_b²) / 3
//! - moment   M_e   = ∫ π r² z z' ds = π Δz [r_a²(3z_a + z_b) + 2 r_a r_b (z_a + z_b) + r_b²(z_a + 3z_b)] / 12
//!
//! Each function returns a [`SegmentJet`]: value, gradient and Hessian in the
//! local order (r_a, z_a, r_b, z_b). Volumes and moments are signed: Green's
//! theorem on the meridian plane turns the oriented sum over the curves
//! bounding a region into its volume (SPEC §3).

/// A point of the meridian half-plane (r ≥ 0 for the caps).
#[derive(Clone, Copy, Debug, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Point {
    /// Distance from the symmetry axis.
    pub r: f64,
    /// Height above the container floor.
    pub z: f64,
}

impl Point {
    /// A point at radius `r` and height `z`.
    pub const fn new(r: f64, z: f64) -> Self {
        Self { r, z }
    }

    /// Euclidean distance in the meridian plane.
    pub fn distance(self, other: Point) -> f64 {
        let (dr, dz) = (other.r - self.r, other.z - self.z);
        (dr * dr + dz * dz).sqrt()
    }
}

/// Value, gradient and Hessian of a function of one segment's end points,
/// local order (r_a, z_a, r_b, z_b).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SegmentJet {
    /// Function value.
    pub value: f64,
    /// Gradient.
    pub grad: [f64; 4],
    /// Hessian (symmetric).
    pub hess: [[f64; 4]; 4],
}

impl SegmentJet {
    /// `self += c · other`.
    pub fn add_scaled(&mut self, other: &SegmentJet, c: f64) {
        self.value += c * other.value;
        for i in 0..4 {
            self.grad[i] += c * other.grad[i];
            for j in 0..4 {
                self.hess[i][j] += c * other.hess[i][j];
            }
        }
    }

    /// `c · self`.
    pub fn scaled(&self, c: f64) -> SegmentJet {
        let mut out = SegmentJet::default();
        out.add_scaled(self, c);
        out
    }
}

/// Segment length L = |b − a| with its derivatives. Degenerate (zero-length)
/// segments have no defined tangent; callers reject such states.
pub fn length(a: Point, b: Point) -> SegmentJet {
    let (dr, dz) = (b.r - a.r, b.z - a.z);
    let l = (dr * dr + dz * dz).sqrt();
    let inv = 1.0 / l;
    let (tr, tz) = (dr * inv, dz * inv);
    let grad = [-tr, -tz, tr, tz];
    // ∇²L = [[P, −P], [−P, P]], P = (I − t tᵀ)/L.
    let p = [[(1.0 - tr * tr) * inv, -tr * tz * inv], [-tr * tz * inv, (1.0 - tz * tz) * inv]];
    let mut hess = [[0.0; 4]; 4];
    for i in 0..2 {
        for j in 0..2 {
            hess[i][j] = p[i][j];
            hess[i + 2][j + 2] = p[i][j];
            hess[i][j + 2] = -p[i][j];
            hess[i + 2][j] = -p[i][j];
        }
    }
    SegmentJet { value: l, grad, hess }
}

/// Area of the frustum, π (r_a + r_b) L.
pub fn area(a: Point, b: Point) -> SegmentJet {
    area_with_length(&length(a, b), a, b)
}

/// [`area`] from the segment's already computed length jet.
#[inline]
pub fn area_with_length(len: &SegmentJet, a: Point, b: Point) -> SegmentJet {
    let s = a.r + b.r;
    let ds = [1.0, 0.0, 1.0, 0.0];
    let pi = std::f64::consts::PI;
    let mut out = SegmentJet { value: pi * s * len.value, ..Default::default() };
    for i in 0..4 {
        out.grad[i] = pi * (ds[i] * len.value + s * len.grad[i]);
        for j in 0..4 {
            out.hess[i][j] = pi * (ds[i] * len.grad[j] + len.grad[i] * ds[j] + s * len.hess[i][j]);
        }
    }
    out
}

/// `π Δz · P(r_a, r_b, z_a, z_b)` for a polynomial P given with its
/// derivatives (in the local order); shared by the volume and the moment.
#[inline(always)]
fn pi_dz_times(a: Point, b: Point, p: f64, dp: [f64; 4], d2p: [[f64; 4]; 4]) -> SegmentJet {
    let pi = std::f64::consts::PI;
    let dz = b.z - a.z;
    let ddz = [0.0, -1.0, 0.0, 1.0];
    let mut out = SegmentJet { value: pi * dz * p, ..Default::default() };
    for i in 0..4 {
        out.grad[i] = pi * (ddz[i] * p + dz * dp[i]);
        for j in 0..4 {
            out.hess[i][j] = pi * (ddz[i] * dp[j] + dp[i] * ddz[j] + dz * d2p[i][j]);
        }
    }
    out
}

/// Signed volume swept by the segment, ∫ π r² dz.
#[inline]
pub fn volume(a: Point, b: Point) -> SegmentJet {
    let (ra, rb) = (a.r, b.r);
    let p = (ra * ra + ra * rb + rb * rb) / 3.0;
    let dp = [(2.0 * ra + rb) / 3.0, 0.0, (ra + 2.0 * rb) / 3.0, 0.0];
    let mut d2p = [[0.0; 4]; 4];
    d2p[0][0] = 2.0 / 3.0;
    d2p[2][2] = 2.0 / 3.0;
    d2p[0][2] = 1.0 / 3.0;
    d2p[2][0] = 1.0 / 3.0;
    pi_dz_times(a, b, p, dp, d2p)
}

/// Signed first moment swept by the segment, ∫ π r² z dz.
#[inline]
pub fn moment(a: Point, b: Point) -> SegmentJet {
    let (ra, za, rb, zb) = (a.r, a.z, b.r, b.z);
    let c = 1.0 / 12.0;
    let p = c * (ra * ra * (3.0 * za + zb) + 2.0 * ra * rb * (za + zb) + rb * rb * (za + 3.0 * zb));
    let dp = [
        c * (2.0 * ra * (3.0 * za + zb) + 2.0 * rb * (za + zb)),
        c * (3.0 * ra * ra + 2.0 * ra * rb + rb * rb),
        c * (2.0 * ra * (za + zb) + 2.0 * rb * (za + 3.0 * zb)),
        c * (ra * ra + 2.0 * ra * rb + 3.0 * rb * rb),
    ];
    let mut d2p = [[0.0; 4]; 4];
    d2p[0][0] = c * 2.0 * (3.0 * za + zb);
    d2p[0][2] = c * 2.0 * (za + zb);
    d2p[2][2] = c * 2.0 * (za + 3.0 * zb);
    d2p[0][1] = c * (6.0 * ra + 2.0 * rb);
    d2p[0][3] = c * (2.0 * ra + 2.0 * rb);
    d2p[2][1] = c * (2.0 * ra + 2.0 * rb);
    d2p[2][3] = c * (2.0 * ra + 6.0 * rb);
    for (i, j) in [(0, 2), (0, 1), (0, 3), (2, 1), (2, 3)] {
        d2p[j][i] = d2p[i][j];
    }
    pi_dz_times(a, b, p, dp, d2p)
}

/// Sum of `f` over the segments of a polyline.
pub fn polyline_sum(points: &[Point], f: impl Fn(Point, Point) -> SegmentJet) -> f64 {
    points.windows(2).map(|w| f(w[0], w[1]).value).sum()
}

/// The polyline through `points`, whose nodes sit at the increasing
/// parameters `from` (0 … 1), evaluated at the parameters `to`: linear
/// between nodes, so the end points are kept exactly and every new node
/// lies on the old polyline.
pub fn resample(from: &[f64], points: &[Point], to: &[f64]) -> Vec<Point> {
    assert_eq!(from.len(), points.len(), "one parameter per node");
    to.iter()
        .map(|&u| {
            let j = from.partition_point(|&v| v <= u).clamp(1, from.len() - 1) - 1;
            let t = ((u - from[j]) / (from[j + 1] - from[j])).clamp(0.0, 1.0);
            let (a, b) = (points[j], points[j + 1]);
            if t == 1.0 { b } else { Point::new(a.r + t * (b.r - a.r), a.z + t * (b.z - a.z)) }
        })
        .collect()
}

/// Whether the closed segments [a, b] and [c, d] intersect (touching counts).
pub fn segments_intersect(a: Point, b: Point, c: Point, d: Point) -> bool {
    let orient = |p: Point, q: Point, r: Point| (q.r - p.r) * (r.z - p.z) - (q.z - p.z) * (r.r - p.r);
    let on_segment = |p: Point, q: Point, r: Point| {
        r.r >= p.r.min(q.r) && r.r <= p.r.max(q.r) && r.z >= p.z.min(q.z) && r.z <= p.z.max(q.z)
    };
    let (d1, d2) = (orient(c, d, a), orient(c, d, b));
    let (d3, d4) = (orient(a, b, c), orient(a, b, d));
    if ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0)) && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0)) {
        return true;
    }
    (d1 == 0.0 && on_segment(c, d, a))
        || (d2 == 0.0 && on_segment(c, d, b))
        || (d3 == 0.0 && on_segment(a, b, c))
        || (d4 == 0.0 && on_segment(a, b, d))
}

/// Index of the exposed cap Γ1 (drop–air) in [`Shape::curves`].
pub const EXPOSED: usize = 0;
/// Index of the submerged cap Γ2 (drop–oil).
pub const SUBMERGED: usize = 1;
/// Index of the outer meniscus Γ3 (oil–air).
pub const MENISCUS: usize = 2;
/// Names of the three curves, as used in output files.
pub const CURVE_NAMES: [&str; 3] = ["gamma1", "gamma2", "gamma3"];

/// The three meridian polylines of a state. Γ1 and Γ2 run from the axis
/// (node 0, r = 0) to the triple line; Γ3 from the wall (node 0, r = R) to
/// the triple line. The last node of every curve is the same point.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Shape {
    /// Nodes of Γ1, Γ2, Γ3.
    pub curves: [Vec<Point>; 3],
}

impl Shape {
    /// Triple-line point (r_T, z_T).
    pub fn triple(&self) -> Point {
        *self.curves[EXPOSED].last().expect("empty curve")
    }

    /// The triple line as it appears from outside: the outermost node of the
    /// drop (Γ1 ∪ Γ2) within `touch` of the meniscus Γ3. A fold of Γ2
    /// pressed out under Γ3, or a flap of Γ1 lying on it, meets the oil
    /// surface beyond the triple line and hides it: a side view shows the
    /// drop meeting the surface there, and `extract` measures that. Without
    /// such a fold it is the triple line itself (at distance 0).
    pub fn apparent_triple_line(&self, touch: f64) -> Point {
        let triple = self.triple();
        let meniscus = &self.curves[MENISCUS];
        let touches = |p: Point| {
            meniscus.windows(2).any(|w| {
                let box_gap = (w[0].r.min(w[1].r) - p.r).max(p.r - w[0].r.max(w[1].r));
                box_gap <= touch && crate::energy::contact::point_segment(p, w[0], w[1]).0 <= touch
            })
        };
        self.curves[..2]
            .iter()
            .flatten()
            .filter(|p| p.r > triple.r && touches(**p))
            .fold(triple, |best, &p| if p.r > best.r { p } else { best })
    }

    /// Contact height of the meniscus on the wall, z_w = z3(0).
    pub fn wall_height(&self) -> f64 {
        self.curves[MENISCUS][0].z
    }

    /// Height of the top apex (Γ1 on the axis).
    pub fn apex_top(&self) -> f64 {
        self.curves[EXPOSED][0].z
    }

    /// Height of the bottom apex (Γ2 on the axis).
    pub fn apex_bottom(&self) -> f64 {
        self.curves[SUBMERGED][0].z
    }

    /// Drop volume V_d = ∫_Γ2 π r² z' ds − ∫_Γ1 π r² z' ds.
    pub fn drop_volume(&self) -> f64 {
        polyline_sum(&self.curves[SUBMERGED], volume) - polyline_sum(&self.curves[EXPOSED], volume)
    }

    /// Volume of revolution of the drop's side-view silhouette,
    /// V_sil = ∫ π R(z)² dz with R(z) the largest radius of Γ1 ∪ Γ2 at
    /// height z: what `extract` measures from a photo. Equal to
    /// [`Shape::drop_volume`] when every height cuts the drop in one disc;
    /// larger where a dimple of a cap or a fold of Γ2 leaves a ring, whose
    /// hole a side view cannot see. Exact for the polylines between node
    /// heights, where the outermost segment is one (curves that cross may
    /// switch it inside a slab).
    pub fn silhouette_volume(&self) -> f64 {
        silhouette_slabs(&self.curves[..2])
            .iter()
            .map(|&[lo, hi, ra, rb]| std::f64::consts::PI * (hi - lo) * (ra * ra + ra * rb + rb * rb) / 3.0)
            .sum()
    }

    /// Oil volume V_ℓ = π R² z_w + ∫_Γ3 π r² z' ds − ∫_Γ2 π r² z' ds.
    pub fn oil_volume(&self) -> f64 {
        let r = self.curves[MENISCUS][0].r;
        std::f64::consts::PI * r * r * self.wall_height() + polyline_sum(&self.curves[MENISCUS], volume)
            - polyline_sum(&self.curves[SUBMERGED], volume)
    }

    /// Lowest height reached by a curve.
    pub fn min_height(&self, curve: usize) -> f64 {
        self.curves[curve].iter().map(|p| p.z).fold(f64::INFINITY, f64::min)
    }

    /// Largest radius reached by the drop (Γ1 ∪ Γ2).
    pub fn drop_max_radius(&self) -> f64 {
        self.curves[..2].iter().flatten().map(|p| p.r).fold(0.0, f64::max)
    }
}

/// Whether a side view hides part of a drop: its silhouette volume exceeds
/// the drop's volume by more than 1e-4 of it (the silhouette of a drop cut
/// by every height in one disc equals its volume to round-off). Either
/// volumes or both divided by V0.
pub fn side_view_hides(volume: f64, silhouette_volume: f64) -> bool {
    silhouette_volume > (1.0 + 1e-4) * volume.abs()
}

/// The outline a side view shows of the drop bounded by the polylines
/// `caps` (Γ1 and Γ2): from the axis along the bottom, up the largest
/// radius R(z) of the caps at each height, and back to the axis along the
/// top — where a dimple dips below its rim, the flat lid at the rim's
/// height that hides it ([`Shape::silhouette_volume`]'s R(z)).
pub fn silhouette_outline(caps: &[Vec<Point>]) -> Vec<Point> {
    let slabs = silhouette_slabs(caps);
    let (Some(first), Some(last)) = (slabs.first(), slabs.last()) else { return Vec::new() };
    let mut out = vec![Point::new(0.0, first[0])];
    for &[lo, hi, ra, rb] in &slabs {
        for q in [Point::new(ra, lo), Point::new(rb, hi)] {
            if out.last() != Some(&q) {
                out.push(q);
            }
        }
    }
    out.push(Point::new(0.0, last[1]));
    out
}

/// The slabs [z_lo, z_hi] between consecutive node heights of `curves`
/// with the largest radius of their segments at both ends: the outermost
/// segment spanning the slab, the one outermost at its middle (exact for
/// curves that do not cross). Swept upwards with the set of segments
/// spanning the current slab: O(N log N).
fn silhouette_slabs(curves: &[Vec<Point>]) -> Vec<[f64; 4]> {
    let mut segments: Vec<(f64, f64, Point, Point)> = curves
        .iter()
        .flat_map(|c| c.windows(2))
        .filter(|w| w[0].z != w[1].z)
        .map(|w| (w[0].z.min(w[1].z), w[0].z.max(w[1].z), w[0], w[1]))
        .collect();
    segments.sort_by(|x, y| x.0.total_cmp(&y.0));
    let mut heights: Vec<f64> = curves.iter().flatten().map(|p| p.z).collect();
    heights.sort_by(f64::total_cmp);
    heights.dedup();
    let (mut next, mut spanning) = (0, Vec::new());
    let mut slabs = Vec::with_capacity(heights.len());
    for w in heights.windows(2) {
        let (lo, hi) = (w[0], w[1]);
        while next < segments.len() && segments[next].0 <= lo {
            spanning.push(segments[next]);
            next += 1;
        }
        spanning.retain(|s| s.1 >= hi);
        let mid = 0.5 * (lo + hi);
        let outer = spanning.iter().max_by(|x, y| radius_at(x.2, x.3, mid).total_cmp(&radius_at(y.2, y.3, mid)));
        if let Some(&(_, _, a, b)) = outer {
            slabs.push([lo, hi, radius_at(a, b, lo), radius_at(a, b, hi)]);
        }
    }
    slabs
}

/// Radius of the segment [a, b] (not horizontal) at height z.
fn radius_at(a: Point, b: Point, z: f64) -> f64 {
    a.r + (b.r - a.r) * (z - a.z) / (b.z - a.z)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn a_fold_lying_on_the_meniscus_is_where_the_drop_appears_to_meet_it() {
        // Triple line (1, 0); Γ3 falls to the wall, z = −0.1 (r − 1).
        let p = Point::new;
        let exposed = vec![p(0.0, 0.5), p(0.8, 0.4), p(1.0, 0.0)];
        let meniscus = vec![p(3.0, -0.2), p(1.0, 0.0)];
        let plain = vec![p(0.0, -0.6), p(0.9, -0.3), p(1.0, 0.0)];
        let shape = |exposed: &Vec<Point>, submerged: &Vec<Point>, meniscus: &Vec<Point>| Shape {
            curves: [exposed.clone(), submerged.clone(), meniscus.clone()],
        };
        assert_eq!(shape(&exposed, &plain, &meniscus).apparent_triple_line(1e-3), p(1.0, 0.0));
        // Γ2 folded out under Γ3, 5e-4 below it out to r = 1.3, then down:
        // it appears to meet the surface at the fold's tip, and only within
        // a distance it reaches.
        let gap = 5e-4;
        let under = |r: f64| p(r, -0.1 * (r - 1.0) - gap);
        let fold = vec![p(0.0, -0.6), p(1.2, -0.3), under(1.3), under(1.2), under(1.1), p(1.0, 0.0)];
        let s = shape(&exposed, &fold, &meniscus);
        assert_eq!(s.apparent_triple_line(1e-3), under(1.3));
        assert_eq!(s.apparent_triple_line(1e-4), p(1.0, 0.0));
        // A flap of Γ1 lying on Γ3 likewise.
        let over = |r: f64| p(r, -0.1 * (r - 1.0) + gap);
        let flap = vec![p(0.0, 0.5), p(0.8, 0.4), over(1.25), over(1.1), p(1.0, 0.0)];
        assert_eq!(shape(&flap, &plain, &meniscus).apparent_triple_line(1e-3), over(1.25));
        // A surface that rises towards the wall away from the drop: the
        // triple line, though a level camera sees the surface above it.
        let rising = vec![p(3.0, 0.2), p(1.0, 0.0)];
        assert_eq!(shape(&exposed, &plain, &rising).apparent_triple_line(1e-3), p(1.0, 0.0));
    }

    /// Central finite differences of `f`'s value and gradient against its jet.
    pub(crate) fn check_jet(f: impl Fn(Point, Point) -> SegmentJet, a: Point, b: Point, tol: f64) {
        let x = [a.r, a.z, b.r, b.z];
        let eval = |x: [f64; 4]| f(Point::new(x[0], x[1]), Point::new(x[2], x[3]));
        let jet = eval(x);
        let h = 1e-6;
        for i in 0..4 {
            let (mut xp, mut xm) = (x, x);
            xp[i] += h;
            xm[i] -= h;
            let (fp, fm) = (eval(xp), eval(xm));
            let g = (fp.value - fm.value) / (2.0 * h);
            assert!((g - jet.grad[i]).abs() < tol * (1.0 + g.abs()), "grad[{i}]: fd {g} vs {}", jet.grad[i]);
            for j in 0..4 {
                let hij = (fp.grad[j] - fm.grad[j]) / (2.0 * h);
                assert!(
                    (hij - jet.hess[i][j]).abs() < tol * (1.0 + hij.abs()),
                    "hess[{i}][{j}]: fd {hij} vs {}",
                    jet.hess[i][j]
                );
            }
        }
    }

    #[test]
    fn segment_derivatives_match_finite_differences() {
        let (a, b) = (Point::new(0.3, 1.1), Point::new(0.9, 0.4));
        check_jet(length, a, b, 1e-7);
        check_jet(area, a, b, 1e-7);
        check_jet(volume, a, b, 1e-7);
        check_jet(moment, a, b, 1e-7);
    }

    /// The drop bounded by `exposed` and `submerged` (axis → triple line),
    /// with a flat meniscus from the triple line out to r = 3.
    fn drop(exposed: Vec<Point>, submerged: Vec<Point>) -> Shape {
        let t = *exposed.last().unwrap();
        Shape { curves: [exposed, submerged, vec![Point::new(3.0, t.z), t]] }
    }

    #[test]
    fn a_side_view_fills_the_dimples_a_drops_volume_leaves_out() {
        // A unit cylinder whose top dips to a cone (axis at z = 0.5): a
        // side view sees the whole cylinder, π, the drop is 5π/6.
        let dimpled = drop(
            vec![Point::new(0.0, 0.5), Point::new(0.5, 0.75), Point::new(1.0, 1.0)],
            vec![Point::new(0.0, 0.0), Point::new(1.0, 0.0), Point::new(1.0, 1.0)],
        );
        println!("dimpled top: V = {:.15}, V_sil = {:.15}", dimpled.drop_volume(), dimpled.silhouette_volume());
        assert!((dimpled.drop_volume() - 5.0 * PI / 6.0).abs() < 1e-14);
        assert!((dimpled.silhouette_volume() - PI).abs() < 1e-14);
        // Its outline: the bottom, the side (at every node height), and the
        // lid over the dimple.
        let outline = silhouette_outline(&dimpled.curves[..2]);
        let corners =
            [(0.0, 0.0), (1.0, 0.0), (1.0, 0.5), (1.0, 0.75), (1.0, 1.0), (0.0, 1.0)].map(|(r, z)| Point::new(r, z));
        assert_eq!(outline, corners.to_vec());
        // The same dimple in the bottom, with the rim at the triple line.
        let bottom = drop(
            vec![Point::new(0.0, 1.0), Point::new(1.0, 1.0), Point::new(1.0, 0.0)],
            vec![Point::new(0.0, 0.5), Point::new(0.5, 0.25), Point::new(1.0, 0.0)],
        );
        assert!((bottom.drop_volume() - 5.0 * PI / 6.0).abs() < 1e-14);
        assert!((bottom.silhouette_volume() - PI).abs() < 1e-14);
        // A lens of two spherical caps (one disc per height): V_sil = V.
        let cap = |h: f64, sign: f64| -> Vec<Point> {
            let rho = 1.0;
            let big = (rho * rho + h * h) / (2.0 * h);
            (0..=64)
                .map(|k| {
                    let phi = (rho / big).asin() * k as f64 / 64.0;
                    Point::new(big * phi.sin(), sign * (h - big * (1.0 - phi.cos())))
                })
                .collect()
        };
        let lens = drop(cap(0.4, 1.0), cap(0.9, -1.0));
        let (v, v_sil) = (lens.drop_volume(), lens.silhouette_volume());
        println!("lens: V = {v:.15}, V_sil = {v_sil:.15}");
        assert!((v_sil - v).abs() < 1e-14 * v, "lens: V_sil {v_sil} against V {v}");
    }

    #[test]
    fn cylinder_is_exact() {
        let (rad, h) = (1.7, 2.3);
        let (a, b) = (Point::new(rad, 0.0), Point::new(rad, h));
        assert!((area(a, b).value - 2.0 * PI * rad * h).abs() < 1e-13);
        assert!((volume(a, b).value - PI * rad * rad * h).abs() < 1e-13);
        assert!((moment(a, b).value - PI * rad * rad * h * h / 2.0).abs() < 1e-12);
    }

    #[test]
    fn cone_is_exact() {
        // Cone of base radius ρ at z = 0 and apex at height h, traced apex → rim.
        let (rho, h) = (0.8, 1.5);
        let (apex, rim) = (Point::new(0.0, h), Point::new(rho, 0.0));
        assert!((area(apex, rim).value - PI * rho * rho.hypot(h)).abs() < 1e-13);
        // Traced downwards the swept volume is negative: −πρ²h/3.
        assert!((volume(apex, rim).value + PI * rho * rho * h / 3.0).abs() < 1e-13);
        // ∫ z dV of a cone with its base at z = 0 is πρ²h²/12.
        assert!((moment(apex, rim).value + PI * rho * rho * h * h / 12.0).abs() < 1e-13);
    }

    #[test]
    fn inscribed_sphere_converges_second_order() {
        // Meridian of the unit sphere centred at z = 2, traced bottom → top
        // (counter-clockwise), so volume and moment come out positive.
        let sphere = |n: usize| -> Vec<Point> {
            (0..=n)
                .map(|i| {
                    let phi = PI * i as f64 / n as f64;
                    Point::new(phi.sin(), 2.0 - phi.cos())
                })
                .collect()
        };
        let errors = |n: usize| {
            let p = sphere(n);
            [
                (polyline_sum(&p, area) - 4.0 * PI).abs(),
                (polyline_sum(&p, volume) - 4.0 * PI / 3.0).abs(),
                (polyline_sum(&p, moment) - 2.0 * 4.0 * PI / 3.0).abs(),
            ]
        };
        let (coarse, fine) = (errors(64), errors(128));
        for k in 0..3 {
            let order = (coarse[k] / fine[k]).log2();
            assert!((order - 2.0).abs() < 0.05, "quantity {k}: observed order {order}");
        }
    }

    #[test]
    fn intersection_of_segments() {
        let p = Point::new;
        assert!(segments_intersect(p(0.0, 0.0), p(1.0, 1.0), p(0.0, 1.0), p(1.0, 0.0)));
        assert!(!segments_intersect(p(0.0, 0.0), p(1.0, 0.0), p(0.0, 1.0), p(1.0, 1.0)));
        assert!(segments_intersect(p(0.0, 0.0), p(1.0, 0.0), p(1.0, 0.0), p(2.0, 1.0)));
        assert!(!segments_intersect(p(0.0, 0.0), p(1.0, 0.0), p(1.5, 0.0), p(2.0, 0.0)));
    }

    #[test]
    fn resampling_keeps_the_ends_and_places_nodes_on_the_polyline_to_second_order() {
        // A quarter circle at 32 equal chords resampled at 64: the ends
        // exact, every new node on the old polyline (within round-off of
        // one chord), its distance from the circle at most the chords'
        // sagitta 1 − √(1 − h²/4) ≈ h²/8 (unit radius).
        let arc = |n: usize| -> Vec<Point> {
            (0..=n).map(|i| (i as f64 / n as f64) * PI / 2.0).map(|t| Point::new(t.sin(), t.cos())).collect()
        };
        let coarse = arc(32);
        let fractions = |n: usize| -> Vec<f64> { (0..=n).map(|i| i as f64 / n as f64).collect() };
        let fine = resample(&fractions(32), &coarse, &fractions(64));
        assert_eq!((fine[0], fine[64]), (coarse[0], coarse[32]));
        let h = coarse[0].distance(coarse[1]);
        for (i, q) in fine.iter().enumerate() {
            let on_chord =
                coarse.windows(2).any(|w| (w[0].distance(*q) + q.distance(w[1]) - w[0].distance(w[1])).abs() < 1e-14);
            assert!(on_chord, "node {i} is off the polyline");
            let off = 1.0 - (q.r * q.r + q.z * q.z).sqrt();
            assert!((0.0..=h * h / 8.0 + h.powi(4) / 64.0).contains(&off), "node {i}: {off:.3e} from the circle");
        }
        // Even nodes are the old nodes (equal parameters), to round-off.
        for (j, c) in coarse.iter().enumerate() {
            assert!(fine[2 * j].distance(*c) < 1e-14, "node {j}");
        }
    }
}
