//! Non-penetration of the meridian curves: a smooth log barrier on
//! node–segment distances (incremental potential contact, 2D).
//!
//! For every node p and segment [a, b] of Γ1, Γ2, Γ3 not sharing a node
//! with it, and d = dist(p, [a, b]) the point–segment distance,
//!
//! B = κ w_p b(d),   b(d) = −(d − d̂)² ln(d/d̂) for 0 < d < d̂, 0 beyond,
//!
//! with w_p = 2π (r_p⁰ + d̂) ℓ_p⁰ the node's area (reference radius and half
//! the adjacent reference segment lengths, fixed, so that the barrier is a
//! surface energy, consistent under refinement) and κ = κ₀/d̂: the barrier's
//! pressure κ w b'(d)/w at d ≈ d̂/2 is ≈ κ₀, of the order of the capillary
//! pressures, and it grows without bound as d → 0, so no step that keeps
//! d > 0 ever crosses. b is C² at d = d̂. Cap nodes also see the axis:
//! B = κ w b(r) for r < d̂ (nodes off the axis).
//!
//! The distance is the point–line distance when the projection falls inside
//! the segment, the point–end-point distance otherwise (C¹ across the switch,
//! like IPC's piecewise distance). Derivatives in closed form through the
//! squared distance q (quadratic, or c²/ℓ with c bilinear on the interior
//! branch): ∇B = B_q ∇q, ∇²B = B_qq ∇q∇qᵀ + B_q ∇²q, checked against
//! automatic differentiation (num-dual, tests) and finite differences.
//!
//! Reference: Li, Ferguson, Schneider, Langlois, Zorin, Panozzo, Jiang &
//! Kaufman, *Incremental Potential Contact*, ACM Trans. Graph. 39 (2020).

use crate::geometry::Point;
#[cfg(test)]
use nalgebra::SVector;
#[cfg(test)]
use num_dual::{Dual2SVec64, DualNum, hessian};

/// Barrier parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Barrier {
    /// Activation distance d̂.
    pub d_hat: f64,
    /// Stiffness κ (= κ₀/d̂).
    pub kappa: f64,
}

/// Which part of the segment is closest to the node.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Closest {
    /// The end point a.
    A,
    /// The interior (projection inside).
    Interior,
    /// The end point b.
    B,
}

/// Distance from `p` to the segment [a, b] and the closest feature.
pub fn point_segment(p: Point, a: Point, b: Point) -> (f64, Closest) {
    let (ur, uz) = (b.r - a.r, b.z - a.z);
    let l2 = ur * ur + uz * uz;
    let t = ((p.r - a.r) * ur + (p.z - a.z) * uz) / l2;
    if t <= 0.0 {
        (p.distance(a), Closest::A)
    } else if t >= 1.0 {
        (p.distance(b), Closest::B)
    } else {
        (((p.r - a.r) * uz - (p.z - a.z) * ur).abs() / l2.sqrt(), Closest::Interior)
    }
}

/// Energy, gradient and Hessian of one pair in (p_r, p_z, a_r, a_z, b_r, b_z).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PairJet {
    /// Barrier energy.
    pub value: f64,
    /// Gradient.
    pub grad: [f64; 6],
    /// Hessian.
    pub hess: [[f64; 6]; 6],
    /// The distance d.
    pub distance: f64,
}

/// b(d) in any number type (the AD reference of the tests).
#[cfg(test)]
fn barrier_of<D: DualNum<Primitive = f64>>(d: D, d_hat: f64) -> D {
    let g = d.clone() - d_hat;
    -(g.clone() * g) * (d / d_hat).ln()
}

/// Squared distance of the branch `closest` in any number type (the AD
/// reference of the tests).
#[cfg(test)]
fn squared_distance<D: DualNum<Primitive = f64>>(x: &SVector<D, 6>, closest: Closest) -> D {
    let [pr, pz, ar, az, br, bz]: [D; 6] = std::array::from_fn(|i| x[i].clone());
    let sq = |u: D| u.clone() * u;
    match closest {
        Closest::A => sq(pr - ar) + sq(pz - az),
        Closest::B => sq(pr - br) + sq(pz - bz),
        Closest::Interior => {
            let (ur, uz) = (br - ar.clone(), bz - az.clone());
            let c = (pr - ar) * uz.clone() - (pz - az) * ur.clone();
            sq(c) / (sq(ur) + sq(uz))
        }
    }
}

/// A scalar linear in x = (p_r, p_z, a_r, a_z, b_r, b_z): value and the
/// constant gradient (its entries ±1 or 0).
#[derive(Clone, Copy)]
struct Linear(f64, [f64; 6]);

impl Linear {
    /// x_i − x_j.
    fn difference(x: &[f64; 6], i: usize, j: usize) -> Self {
        let mut g = [0.0; 6];
        (g[i], g[j]) = (1.0, -1.0);
        Self(x[i] - x[j], g)
    }
}

type Mat6 = [[f64; 6]; 6];

/// The symmetric matrix with entries `f(i, j)` for i ≤ j, mirrored: exactly
/// symmetric, as the chains' L D Lᵀ (and the stability count) need — a
/// product like w gᵢ gⱼ rounds differently from w gⱼ gᵢ.
fn symmetric(f: impl Fn(usize, usize) -> f64) -> Mat6 {
    let mut m = [[0.0; 6]; 6];
    for i in 0..6 {
        for j in i..6 {
            m[i][j] = f(i, j);
            m[j][i] = m[i][j];
        }
    }
    m
}

/// m += w (g hᵀ + h gᵀ).
fn add_sym(m: &mut Mat6, w: f64, g: &[f64; 6], h: &[f64; 6]) {
    for i in 0..6 {
        for j in 0..6 {
            m[i][j] += w * (g[i] * h[j] + h[i] * g[j]);
        }
    }
}

/// Squared length of (u, v) with its gradient and Hessian (quadratic in x).
fn squared_norm(u: Linear, v: Linear) -> (f64, [f64; 6], Mat6) {
    let grad = std::array::from_fn(|i| 2.0 * (u.0 * u.1[i] + v.0 * v.1[i]));
    let mut hess = [[0.0; 6]; 6];
    add_sym(&mut hess, 1.0, &u.1, &u.1);
    add_sym(&mut hess, 1.0, &v.1, &v.1);
    (u.0 * u.0 + v.0 * v.0, grad, hess)
}

/// Squared distance q of the branch `closest` with its gradient and
/// Hessian in x (closed form; equal to the AD of [`squared_distance`] to
/// round-off, tested). Interior: q = c²/ℓ with c = (p − a) × (b − a)
/// (bilinear) and ℓ = |b − a|².
fn squared_distance_jet(x: &[f64; 6], closest: Closest) -> (f64, [f64; 6], Mat6) {
    match closest {
        Closest::A => squared_norm(Linear::difference(x, 0, 2), Linear::difference(x, 1, 3)),
        Closest::B => squared_norm(Linear::difference(x, 0, 4), Linear::difference(x, 1, 5)),
        Closest::Interior => {
            let (wr, wz) = (Linear::difference(x, 0, 2), Linear::difference(x, 1, 3));
            let (ur, uz) = (Linear::difference(x, 4, 2), Linear::difference(x, 5, 3));
            let c = wr.0 * uz.0 - wz.0 * ur.0;
            let gc: [f64; 6] =
                std::array::from_fn(|i| uz.0 * wr.1[i] + wr.0 * uz.1[i] - ur.0 * wz.1[i] - wz.0 * ur.1[i]);
            let mut hc = [[0.0; 6]; 6];
            add_sym(&mut hc, 1.0, &wr.1, &uz.1);
            add_sym(&mut hc, -1.0, &wz.1, &ur.1);
            let (l, gl, hl) = squared_norm(ur, uz);
            let m = 1.0 / l;
            let q = c * c * m;
            let grad = std::array::from_fn(|i| 2.0 * c * m * gc[i] - q * m * gl[i]);
            // ∇²q = (2∇c∇cᵀ + 2c∇²c)/ℓ − 2c(∇c∇ℓᵀ + ∇ℓ∇cᵀ)/ℓ² − c²∇²ℓ/ℓ² + 2c²∇ℓ∇ℓᵀ/ℓ³.
            let mut hess = symmetric(|i, j| {
                2.0 * m * (gc[i] * gc[j] + c * hc[i][j]) - q * m * hl[i][j] + 2.0 * q * m * m * gl[i] * gl[j]
            });
            add_sym(&mut hess, -2.0 * c * m * m, &gc, &gl);
            (q, grad, hess)
        }
    }
}

impl Barrier {
    /// Barrier with activation distance `d_hat` and pressure scale `kappa0`.
    pub fn new(d_hat: f64, kappa0: f64) -> Self {
        Self { d_hat, kappa: kappa0 / d_hat }
    }

    /// b(d) (zero beyond d̂, infinite at d ≤ 0).
    pub fn value(&self, d: f64) -> f64 {
        if d >= self.d_hat {
            0.0
        } else if d <= 0.0 {
            f64::INFINITY
        } else {
            self.profile(d, d * d)[0]
        }
    }

    /// b(d) = −(d − d̂)² ln(d/d̂) and its first two derivatives, for
    /// 0 < d < d̂, with `d2` = d² as the caller has it.
    fn profile(&self, d: f64, d2: f64) -> [f64; 3] {
        let (g, l) = (d - self.d_hat, (d / self.d_hat).ln());
        [-(g * g) * l, -2.0 * g * l - g * g / d, -2.0 * l - 4.0 * g / d + g * g / d2]
    }

    /// −b'(d) ≥ 0, the barrier's repulsion per unit κ w.
    pub fn repulsion(&self, d: f64) -> f64 {
        if d >= self.d_hat || d <= 0.0 {
            return 0.0;
        }
        -self.profile(d, d * d)[1]
    }

    /// κ w b(d(p, [a, b])) with its derivatives; `None` when d ≥ d̂.
    pub fn pair(&self, weight: f64, p: Point, a: Point, b: Point) -> Option<PairJet> {
        let (d, closest) = point_segment(p, a, b);
        if d >= self.d_hat {
            return None;
        }
        // B = s φ(√q): ∇B = B_q ∇q, ∇²B = B_qq ∇q∇qᵀ + B_q ∇²q with
        // B_q = s φ′/(2d), B_qq = s (φ″ − φ′/d)/(4d²).
        let (q, gq, hq) = squared_distance_jet(&[p.r, p.z, a.r, a.z, b.r, b.z], closest);
        let root = q.sqrt();
        let scale = self.kappa * weight;
        let [phi, dphi, d2phi] = self.profile(root, q);
        let bq = scale * dphi / (2.0 * root);
        let bqq = scale * (d2phi - dphi / root) / (4.0 * q);
        Some(PairJet {
            value: scale * phi,
            grad: std::array::from_fn(|i| bq * gq[i]),
            hess: symmetric(|i, j| bqq * gq[i] * gq[j] + bq * hq[i][j]),
            distance: d,
        })
    }

    /// κ w b(r) of a cap node near the axis: (value, ∂/∂r, ∂²/∂r²), `None` beyond d̂.
    pub fn axis(&self, weight: f64, r: f64) -> Option<[f64; 3]> {
        if r >= self.d_hat {
            return None;
        }
        let c = self.kappa * weight;
        let [b, db, d2b] = self.profile(r, r * r);
        Some([c * b, c * db, c * d2b])
    }
}

/// Time of impact t ∈ (0, 1] at which the node p + t dp first lies on the
/// moving segment [a + t da, b + t db], or `None` within the step.
pub fn time_of_impact(p: Point, dp: Point, a: Point, da: Point, b: Point, db: Point) -> Option<f64> {
    // cross(b(t) − a(t), p(t) − a(t)) = 0 is a quadratic in t.
    let (u0, u1) = ((b.r - a.r, b.z - a.z), (db.r - da.r, db.z - da.z));
    let (w0, w1) = ((p.r - a.r, p.z - a.z), (dp.r - da.r, dp.z - da.z));
    let cross = |x: (f64, f64), y: (f64, f64)| x.0 * y.1 - x.1 * y.0;
    let (c0, c1, c2) = (cross(u0, w0), cross(u0, w1) + cross(u1, w0), cross(u1, w1));
    let mut roots = Vec::with_capacity(2);
    if c2.abs() < 1e-14 * (c1.abs() + c0.abs()).max(1e-300) {
        if c1 != 0.0 {
            roots.push(-c0 / c1);
        }
    } else {
        let disc = c1 * c1 - 4.0 * c2 * c0;
        if disc >= 0.0 {
            let q = -0.5 * (c1 + c1.signum() * disc.sqrt());
            roots.push(q / c2);
            if q != 0.0 {
                roots.push(c0 / q);
            }
        }
    }
    roots.sort_by(f64::total_cmp);
    roots.into_iter().filter(|t| *t > 0.0 && *t <= 1.0).find(|&t| {
        // On the segment, not on its extension.
        let at = |x: Point, dx: Point| Point::new(x.r + t * dx.r, x.z + t * dx.z);
        let (pt, at_, bt) = (at(p, dp), at(a, da), at(b, db));
        let (ur, uz) = (bt.r - at_.r, bt.z - at_.z);
        let s = ((pt.r - at_.r) * ur + (pt.z - at_.z) * uz) / (ur * ur + uz * uz);
        (-1e-12..=1.0 + 1e-12).contains(&s)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn barrier_is_c2_at_the_activation_distance_and_repels() {
        let b = Barrier::new(0.01, 10.0);
        let h = 1e-7;
        assert!(b.value(0.01 - h).abs() < 1e-12);
        assert!(b.repulsion(0.01 - h) < 1e-6 && b.repulsion(0.005) > 0.0);
        assert!(b.value(1e-9) > b.value(1e-3) && b.value(1e-3) > b.value(5e-3));
    }

    #[test]
    fn pair_derivatives_match_finite_differences_on_every_branch() {
        let b = Barrier::new(0.05, 2.0);
        let (a, c) = (Point::new(0.0, 0.0), Point::new(1.0, 0.1));
        for p in [Point::new(0.4, 0.06), Point::new(-0.02, 0.02), Point::new(1.03, 0.12)] {
            let x0 = [p.r, p.z, a.r, a.z, c.r, c.z];
            let f = |x: &[f64; 6]| {
                b.pair(1.3, Point::new(x[0], x[1]), Point::new(x[2], x[3]), Point::new(x[4], x[5])).unwrap()
            };
            let jet = f(&x0);
            let h = 1e-7;
            for i in 0..6 {
                let (mut xp, mut xm) = (x0, x0);
                xp[i] += h;
                xm[i] -= h;
                let (fp, fm) = (f(&xp), f(&xm));
                let g = (fp.value - fm.value) / (2.0 * h);
                assert!((g - jet.grad[i]).abs() < 1e-5 * (1.0 + g.abs()), "{p:?} grad[{i}] {g} vs {}", jet.grad[i]);
                for j in 0..6 {
                    let hij = (fp.grad[j] - fm.grad[j]) / (2.0 * h);
                    assert!(
                        (hij - jet.hess[i][j]).abs() < 1e-4 * (1.0 + hij.abs()),
                        "{p:?} hess[{i}][{j}] {hij} vs {}",
                        jet.hess[i][j]
                    );
                }
            }
        }
        // Axis barrier.
        let [v, d, dd] = b.axis(0.7, 0.02).unwrap();
        let h = 1e-7;
        let (p, m) = (b.axis(0.7, 0.02 + h).unwrap(), b.axis(0.7, 0.02 - h).unwrap());
        assert!(((p[0] - m[0]) / (2.0 * h) - d).abs() < 1e-5 * d.abs());
        assert!(((p[1] - m[1]) / (2.0 * h) - dd).abs() < 1e-5 * dd.abs());
        assert!(v > 0.0);
    }

    /// The pair jet by forward-mode AD (second-order dual numbers in six
    /// variables), the reference of the closed form.
    fn pair_by_ad(barrier: &Barrier, weight: f64, p: Point, a: Point, b: Point) -> Option<PairJet> {
        let (d, closest) = point_segment(p, a, b);
        if d >= barrier.d_hat {
            return None;
        }
        let x = SVector::from([p.r, p.z, a.r, a.z, b.r, b.z]);
        let (d_hat, scale) = (barrier.d_hat, barrier.kappa * weight);
        let (v, g, h) = hessian(
            |x: SVector<Dual2SVec64<6>, 6>| barrier_of(squared_distance(&x, closest).sqrt(), d_hat) * scale,
            &x,
        );
        Some(PairJet {
            value: v,
            grad: std::array::from_fn(|i| g[i]),
            hess: std::array::from_fn(|i| std::array::from_fn(|j| h[(i, j)])),
            distance: d,
        })
    }

    #[test]
    fn the_closed_form_pair_jet_is_the_automatic_derivative_on_every_branch() {
        let barrier = Barrier::new(0.05, 2.0);
        // A deterministic scatter of nodes near segments of every slope.
        let mut seed = 0x9e37_79b9_7f4a_7c15_u64;
        let mut uniform = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut seen = [0; 3];
        for _ in 0..3000 {
            let a = Point::new(uniform(), uniform());
            let angle = std::f64::consts::TAU * uniform();
            let len = 0.01 + 0.2 * uniform();
            let b = Point::new(a.r + len * angle.cos(), a.z + len * angle.sin());
            let t = -0.3 + 1.6 * uniform();
            let off = 0.05 * (2.0 * uniform() - 1.0);
            let p = Point::new(a.r + t * (b.r - a.r) - off * angle.sin(), a.z + t * (b.z - a.z) + off * angle.cos());
            let (Some(jet), Some(ad)) = (barrier.pair(1.7, p, a, b), pair_by_ad(&barrier, 1.7, p, a, b)) else {
                assert_eq!(barrier.pair(1.7, p, a, b), None);
                continue;
            };
            seen[point_segment(p, a, b).1 as usize] += 1;
            let close = |x: f64, y: f64, scale: f64| (x - y).abs() <= 1e-11 * scale;
            assert!(close(jet.value, ad.value, ad.value.abs()), "{p:?} {a:?} {b:?}");
            assert_eq!(jet.distance, ad.distance);
            let gmax = ad.grad.iter().fold(0.0f64, |m, g| m.max(g.abs()));
            let hmax = ad.hess.iter().flatten().fold(0.0f64, |m, h| m.max(h.abs()));
            for i in 0..6 {
                assert!(close(jet.grad[i], ad.grad[i], gmax), "grad[{i}] {} vs {}", jet.grad[i], ad.grad[i]);
                for j in 0..6 {
                    let (h, r) = (jet.hess[i][j], ad.hess[i][j]);
                    assert!(close(h, r, hmax), "hess[{i}][{j}] {h} vs {r} at {p:?} {a:?} {b:?}");
                    // Exactly symmetric: the chains' L D Lᵀ needs it.
                    assert_eq!(h.to_bits(), jet.hess[j][i].to_bits(), "hess[{i}][{j}] at {p:?} {a:?} {b:?}");
                }
            }
        }
        assert!(seen.iter().all(|&n| n > 100), "branches seen {seen:?}");
    }

    #[test]
    fn time_of_impact_finds_the_crossing() {
        let zero = Point::new(0.0, 0.0);
        // A node falling onto a horizontal segment from z = 1 with speed 2: impact at t = 0.5.
        let t = time_of_impact(
            Point::new(0.5, 1.0),
            Point::new(0.0, -2.0),
            Point::new(0.0, 0.0),
            zero,
            Point::new(1.0, 0.0),
            zero,
        );
        assert!((t.unwrap() - 0.5).abs() < 1e-12);
        // Passing beside the segment's end: no impact.
        let t = time_of_impact(
            Point::new(1.5, 1.0),
            Point::new(0.0, -2.0),
            Point::new(0.0, 0.0),
            zero,
            Point::new(1.0, 0.0),
            zero,
        );
        assert!(t.is_none());
        // Moving away: none.
        assert!(
            time_of_impact(
                Point::new(0.5, 1.0),
                Point::new(0.0, 1.0),
                Point::new(0.0, 0.0),
                zero,
                Point::new(1.0, 0.0),
                zero
            )
            .is_none()
        );
    }
}
