//! Relaxed (tension-field) membrane energy of the encapsulated caps Γ1, Γ2.
//!
//! Principal stretches of a cap element, from its reference curve σ0:
//! λs = |σ'|/|σ0'| (meridional), λθ = r/r0 (hoop); εs = λs − 1, εθ = λθ − 1.
//! Energy per reference area, Hookean plus surface tension (k = E/(1 − ν²)):
//!
//! W(λs, λθ) = k/2 (εs² + εθ² + 2ν εs εθ) + γ λs λθ
//!
//! Under the convexity rule E/(1 + ν) > γ, W is a strictly convex quadratic in
//! (εs, εθ), and its relaxation (wrinkles and crumples let each stretch grow
//! freely above its geometric value)
//!
//! W*(λs, λθ) = min over μs ≥ λs, μθ ≥ λθ of W(μs, μθ)
//!
//! is a box-constrained quadratic programme with exactly one of four active
//! sets: taut (both constraints active), circumferential wrinkling (μθ free,
//! μθ − 1 = b* = −ν εs − γ(1 + εs)/k), meridional wrinkling (μs free,
//! a* = −ν εθ − γ(1 + εθ)/k) and crumpled (both free, μ − 1 = c = −γ/(k(1 + ν) + γ)).
//! W* is C¹ and piecewise quadratic; its derivatives are those of W on the
//! active face (envelope theorem), so a Newton method on it is semismooth.
//! Cauchy tensions: τs = (∂W*/∂λs)/λθ, τθ = (∂W*/∂λθ)/λs.
//!
//! An element's energy is ∫ W* dA0 = ∫₀¹ W*(λs, λθ(ξ)) 2π r0(ξ) L0 dξ, with
//! two-point Gauss quadrature in ξ (λs is constant on a P1 element; λθ is
//! the ratio of two linear functions). Two points, not the midpoint rule:
//! midpoint hoop stretches leave an alternating radial mode of a vertical
//! side wall without stiffness.
//!
//! References: SPEC §3; Knoche et al., Langmuir 29, 12463 (2013) for the
//! four regimes; Mosler, CMAME 197, 1131 (2008) for the quasi-convexification.

use crate::geometry::{Point, SegmentJet, length};

/// Tension state of a membrane element (SPEC §8 names).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Regime {
    /// Both principal tensions positive.
    Taut,
    /// Hoop tension relaxed (τθ = 0): wrinkles along the meridians.
    CircumferentialWrinkling,
    /// Meridional tension relaxed (τs = 0).
    MeridionalWrinkling,
    /// Both tensions relaxed: a crumpled, tension-free patch.
    Crumpled,
}

impl Regime {
    /// All regimes, in the order of SPEC §8.
    pub const ALL: [Regime; 4] =
        [Regime::Taut, Regime::CircumferentialWrinkling, Regime::MeridionalWrinkling, Regime::Crumpled];

    /// The snake-case name used in every output file.
    pub fn name(self) -> &'static str {
        match self {
            Regime::Taut => "taut",
            Regime::CircumferentialWrinkling => "circumferential_wrinkling",
            Regime::MeridionalWrinkling => "meridional_wrinkling",
            Regime::Crumpled => "crumpled",
        }
    }
}

/// W* at one point with its derivatives in (λs, λθ).
#[derive(Clone, Copy, Debug)]
pub struct Relaxed {
    /// Energy density per reference area.
    pub w: f64,
    /// (∂W*/∂λs, ∂W*/∂λθ).
    pub dw: [f64; 2],
    /// Second derivatives in (λs, λθ) on the active face.
    pub d2w: [[f64; 2]; 2],
    /// Active set.
    pub regime: Regime,
    /// The minimising stretches (μs, μθ) of the relaxation.
    pub mu: [f64; 2],
}

/// Constitutive law of one cap: Hookean membrane plus surface tension.
/// Built by [`Membrane::new`] only, so that the derived constants cannot
/// fall out of step with k, ν, γ.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Membrane {
    /// Plane-stress modulus k = E/(1 − ν²).
    k: f64,
    /// Poisson ratio ν.
    nu: f64,
    /// Surface tension γα of the cap.
    gamma: f64,
    /// Constants of the law used at every Gauss point: the coupling
    /// kab = kν + γ of the Hessian
    /// [[k, kab], [kab, k]], its Schur complement k − kab²/k, 1/det, γ/k
    /// and the crumpled strain c.
    kab: f64,
    schur: f64,
    inv_hdet: f64,
    gamma_over_k: f64,
    crumple: f64,
}

impl Membrane {
    /// Law with 2D Young modulus `young`, Poisson ratio `poisson`, tension `gamma`.
    pub fn new(young: f64, poisson: f64, gamma: f64) -> Self {
        let k = young / (1.0 - poisson * poisson);
        let kab = k * poisson + gamma;
        Self {
            k,
            nu: poisson,
            gamma,
            kab,
            schur: k - kab * kab / k,
            inv_hdet: 1.0 / (k * k - kab * kab),
            gamma_over_k: gamma / k,
            crumple: -gamma / (k * (1.0 + poisson) + gamma),
        }
    }

    /// Surface tension γα of the cap.
    pub fn gamma(&self) -> f64 {
        self.gamma
    }

    /// The energy density the solver minimises: W*_ε for smoothing ε > 0
    /// (see [`Membrane::smoothed`]), W* for ε = 0.
    pub fn density(&self, ls: f64, lt: f64, eps: f64) -> Relaxed {
        if eps > 0.0 { self.smoothed(ls, lt, eps) } else { self.relaxed(ls, lt) }
    }

    /// Interior-point smoothing of the relaxation,
    ///
    /// W*_ε(λ) = min over y > 0 of W(λ + y) − ε (log y_s + log y_θ),
    ///
    /// a partial minimisation of a jointly convex function, hence convex and
    /// C∞ in λ. Its gradient is ∇W(λ + y) = ε/y (the barrier multipliers,
    /// → the exact tensions as ε → 0, |error| ≈ kε/τ in taut directions),
    /// its Hessian the harmonic combination (H⁻¹ + D⁻¹)⁻¹ of the elastic
    /// Hessian H and D = diag(ε/y²): H where the membrane is taut, the tiny
    /// residual stiffness D where it is relaxed, with a smooth transition over
    /// strains of width √(ε/k) instead of the jump of W*'s second derivative.
    /// Semismooth Newton on W* cycles between active sets across that jump
    /// (stiffness ratio 10⁷ between a taut element and a crumpled one); on
    /// W*_ε it converges. The inner problem is solved by Newton with a
    /// fraction-to-the-boundary rule, started from the barrier solution of
    /// each direction of the exact relaxation.
    ///
    /// Reference: Nocedal & Wright, *Numerical Optimization* (2006), ch. 19.
    pub fn smoothed(&self, ls: f64, lt: f64, eps: f64) -> Relaxed {
        let exact = self.relaxed(ls, lt);
        let (k, kab) = (self.k, self.kab);
        let s = [ls - 1.0, lt - 1.0];
        // Start from each direction's one-dimensional barrier problem,
        // k_i y² − (k_i δ_i − τ_i) y − ε = 0 (δ_i the exact slack, τ_i the
        // exact tension, k_i the stiffness with the other direction as in
        // W*), with one Jacobi sweep for the coupling kab·y_j when taut:
        // 2.2 inner Newton steps on average along the benchmark path, 3.4
        // from the exact slack alone.
        let slack = [exact.mu[0] - ls, exact.mu[1] - lt];
        let schur = self.schur;
        let mut y = [0.0; 2];
        for i in 0..2 {
            let ki = if slack[1 - i] > 0.0 { schur } else { k };
            y[i] = barrier_root(ki * slack[i] - exact.dw[i].max(0.0), ki, eps);
        }
        if slack == [0.0, 0.0] {
            let y0 = y;
            for i in 0..2 {
                y[i] = barrier_root(-exact.dw[i] - kab * y0[1 - i], k, eps);
            }
        }
        // Divisions dominate this loop (it runs at every Gauss point of
        // every evaluation): one reciprocal per unknown and one of the
        // determinant per step.
        for _ in 0..100 {
            let g = self.dw(s[0] + y[0], s[1] + y[1]);
            let inv = [1.0 / y[0], 1.0 / y[1]];
            let barrier = [eps * inv[0], eps * inv[1]];
            let r = [g[0] - barrier[0], g[1] - barrier[1]];
            let (a, b, c) = (k + barrier[0] * inv[0], kab, k + barrier[1] * inv[1]);
            let inv_det = 1.0 / (a * c - b * b);
            let step = [-(c * r[0] - b * r[1]) * inv_det, -(a * r[1] - b * r[0]) * inv_det];
            // Fraction to the boundary: only a step below −0.99 y is cut.
            let mut alpha: f64 = 1.0;
            for i in 0..2 {
                if step[i] < -0.99 * y[i] {
                    alpha = alpha.min(-0.99 * y[i] / step[i]);
                }
            }
            y[0] += alpha * step[0];
            y[1] += alpha * step[1];
            // Round-off level of r: terms of size k|strain| + γ.
            let noise = 1e-2 * (k + self.gamma);
            let scale = [g[0].abs() + barrier[0] + noise, g[1].abs() + barrier[1] + noise];
            // A full Newton step of relative size ≤ 1e-7 leaves an error of
            // ~1e-14 relative (quadratic convergence): converged without
            // another iteration to confirm it.
            if alpha == 1.0
                && (step[0].abs() <= 1e-7 * y[0] || r[0].abs() <= 1e-13 * scale[0])
                && (step[1].abs() <= 1e-7 * y[1] || r[1].abs() <= 1e-13 * scale[1])
            {
                break;
            }
        }
        let (a, b) = (s[0] + y[0], s[1] + y[1]);
        let dw = [eps / y[0], eps / y[1]];
        // (H⁻¹ + D⁻¹)⁻¹ with H = [[k, kab], [kab, k]], D = diag(ε/y²).
        let inv_hdet = self.inv_hdet;
        let inv_eps = 1.0 / eps;
        let m = [
            [k * inv_hdet + y[0] * y[0] * inv_eps, -kab * inv_hdet],
            [-kab * inv_hdet, k * inv_hdet + y[1] * y[1] * inv_eps],
        ];
        let inv_mdet = 1.0 / (m[0][0] * m[1][1] - m[0][1] * m[1][0]);
        let d2w = [[m[1][1] * inv_mdet, -m[0][1] * inv_mdet], [-m[1][0] * inv_mdet, m[0][0] * inv_mdet]];
        Relaxed {
            // One logarithm: y ≥ ε/(τ + √(εk)) keeps the product far from underflow.
            w: self.w(a, b) - eps * (y[0] * y[1]).ln(),
            dw,
            d2w,
            regime: exact.regime,
            mu: [1.0 + a, 1.0 + b],
        }
    }

    /// Unrelaxed W at strains (a, b).
    fn w(&self, a: f64, b: f64) -> f64 {
        0.5 * self.k * (a * a + b * b + 2.0 * self.nu * a * b) + self.gamma * (1.0 + a) * (1.0 + b)
    }

    /// (∂W/∂a, ∂W/∂b) at strains (a, b).
    fn dw(&self, a: f64, b: f64) -> [f64; 2] {
        [self.k * (a + self.nu * b) + self.gamma * (1.0 + b), self.k * (b + self.nu * a) + self.gamma * (1.0 + a)]
    }

    /// Unrelaxed energy density W(λs, λθ).
    pub fn unrelaxed(&self, ls: f64, lt: f64) -> f64 {
        self.w(ls - 1.0, lt - 1.0)
    }

    /// Strain c of the stress-free (crumpled) state, −γ/(k(1 + ν) + γ).
    pub fn crumple_strain(&self) -> f64 {
        self.crumple
    }

    /// b*(εs): the hoop strain that zeroes τθ at meridional strain `es`.
    pub fn free_hoop_strain(&self, es: f64) -> f64 {
        -self.nu * es - self.gamma_over_k * (1.0 + es)
    }

    /// a*(εθ): the meridional strain that zeroes τs at hoop strain `et`.
    pub fn free_meridional_strain(&self, et: f64) -> f64 {
        -self.nu * et - self.gamma_over_k * (1.0 + et)
    }

    /// Closed-form relaxation W*(λs, λθ), SPEC §3 table.
    pub fn relaxed(&self, ls: f64, lt: f64) -> Relaxed {
        let (es, et) = (ls - 1.0, lt - 1.0);
        let (k, kab) = (self.k, self.kab);
        let g0 = self.dw(es, et);
        if g0[0] >= 0.0 && g0[1] >= 0.0 {
            return Relaxed {
                w: self.w(es, et),
                dw: g0,
                d2w: [[k, kab], [kab, k]],
                regime: Regime::Taut,
                mu: [ls, lt],
            };
        }
        let schur = self.schur;
        let b = self.free_hoop_strain(es);
        if b >= et {
            let ga = self.dw(es, b)[0];
            if ga >= 0.0 {
                return Relaxed {
                    w: self.w(es, b),
                    dw: [ga, 0.0],
                    d2w: [[schur, 0.0], [0.0, 0.0]],
                    regime: Regime::CircumferentialWrinkling,
                    mu: [ls, 1.0 + b],
                };
            }
        }
        let a = self.free_meridional_strain(et);
        if a >= es {
            let gb = self.dw(a, et)[1];
            if gb >= 0.0 {
                return Relaxed {
                    w: self.w(a, et),
                    dw: [0.0, gb],
                    d2w: [[0.0, 0.0], [0.0, schur]],
                    regime: Regime::MeridionalWrinkling,
                    mu: [1.0 + a, lt],
                };
            }
        }
        let c = self.crumple_strain();
        Relaxed {
            w: self.w(c, c),
            dw: [0.0, 0.0],
            d2w: [[0.0; 2]; 2],
            regime: Regime::Crumpled,
            mu: [1.0 + c, 1.0 + c],
        }
    }

    /// Cauchy tensions (τs, τθ) and regime at stretches (λs, λθ).
    pub fn tensions(&self, ls: f64, lt: f64) -> (f64, f64, Regime) {
        let w = self.relaxed(ls, lt);
        (w.dw[0] / lt, w.dw[1] / ls, w.regime)
    }

    /// Signed distance-like indicator that changes sign where an element
    /// passes from regime `from` to regime `to`; zero on their boundary in
    /// (εs, εθ). Used to place regime boundaries between element midpoints.
    pub fn boundary_indicator(&self, from: Regime, to: Regime, ls: f64, lt: f64) -> f64 {
        use Regime::*;
        let (es, et) = (ls - 1.0, lt - 1.0);
        let c = self.crumple_strain();
        let (lo, hi) = if (from as u8) < (to as u8) { (from, to) } else { (to, from) };
        let f = match (lo, hi) {
            (Taut, CircumferentialWrinkling) => et - self.free_hoop_strain(es),
            (Taut, MeridionalWrinkling) => es - self.free_meridional_strain(et),
            (CircumferentialWrinkling, Crumpled) => es - c,
            (MeridionalWrinkling, Crumpled) => et - c,
            (Taut, Crumpled) => es.max(et) - c,
            _ => (et - self.free_hoop_strain(es)) - (es - self.free_meridional_strain(et)),
        };
        // f > 0 on the side of `lo`.
        if from == lo { f } else { -f }
    }

    /// ∫ W*_ε dA0 over one element, current end points `a`, `b`, reference
    /// end points `a0`, `b0`, smoothing `eps` (0: exact W*); two-point Gauss
    /// rule in ξ.
    pub fn element(&self, a: Point, b: Point, a0: Point, b0: Point, eps: f64) -> SegmentJet {
        self.element_with_length(&length(a, b), a, b, &ReferenceElement::new(a0, b0), eps)
    }

    /// [`Membrane::element`] from the segment's already computed length jet
    /// and its reference element.
    pub fn element_with_length(
        &self,
        len: &SegmentJet,
        a: Point,
        b: Point,
        reference: &ReferenceElement,
        eps: f64,
    ) -> SegmentJet {
        let k = Kinematics::new(len, a, b, reference);
        let mut out = SegmentJet::default();
        for g in &k.gauss {
            let w = self.density(k.ls, g.lt, eps);
            out.value += g.weight * w.w;
            // H = W_s ∂²λs + Σ_pq W_pq ∂λp ⊗ ∂λq, through t_p = Σ_q W_pq ∂λq
            // (the weight folded in), upper triangle then mirrored.
            let dl = [k.dls, g.dlt];
            let t: [[f64; 4]; 2] = std::array::from_fn(|p| {
                std::array::from_fn(|j| g.weight * (w.d2w[p][0] * dl[0][j] + w.d2w[p][1] * dl[1][j]))
            });
            let ws = g.weight * w.dw[0];
            for i in 0..4 {
                out.grad[i] += ws * k.dls[i] + g.weight * w.dw[1] * g.dlt[i];
                for j in i..4 {
                    out.hess[i][j] += ws * k.d2ls[i][j] + dl[0][i] * t[0][j] + dl[1][i] * t[1][j];
                }
            }
        }
        for i in 1..4 {
            for j in 0..i {
                out.hess[i][j] = out.hess[j][i];
            }
        }
        out
    }
}

/// The positive root of k y² − a y − ε = 0 (k, ε > 0), without cancellation.
fn barrier_root(a: f64, k: f64, eps: f64) -> f64 {
    let root = (a * a + 4.0 * k * eps).sqrt();
    if a >= 0.0 { (a + root) / (2.0 * k) } else { 2.0 * eps / (root - a) }
}

/// Gauss points of the element rule, in ξ ∈ [0, 1].
const XI: [f64; 2] = [0.5 - 0.288_675_134_594_812_9, 0.5 + 0.288_675_134_594_812_9];

/// The fixed reference geometry of one cap element (end points a0, b0):
/// 1/L0 and, at each Gauss point, 1/r0 and the weight 2π r0 L0 w_g —
/// computed once per path rather than at every evaluation (a square root
/// and three divisions per element).
#[derive(Clone, Debug, PartialEq)]
pub struct ReferenceElement {
    l0: f64,
    inv_l0: f64,
    /// (1/r0, weight) per Gauss point.
    gauss: [(f64, f64); 2],
}

impl ReferenceElement {
    /// The element with reference end points `a0`, `b0`.
    pub fn new(a0: Point, b0: Point) -> Self {
        let l0 = a0.distance(b0);
        let gauss = XI.map(|xi| {
            let r0 = a0.r * (1.0 - xi) + b0.r * xi;
            (1.0 / r0, 0.5 * 2.0 * std::f64::consts::PI * r0 * l0)
        });
        Self { l0, inv_l0: 1.0 / l0, gauss }
    }

    /// Reference length L0 = |b0 − a0|.
    pub fn length(&self) -> f64 {
        self.l0
    }

    /// The elements of a reference polyline, in order.
    pub fn of_polyline(points: &[Point]) -> Vec<Self> {
        points.windows(2).map(|w| Self::new(w[0], w[1])).collect()
    }
}

/// Kinematics of one cap element: λs and its derivatives, and at each
/// Gauss point λθ, ∂λθ/∂x and the weight 2π r0 L0 w_g.
struct Kinematics {
    ls: f64,
    dls: [f64; 4],
    d2ls: [[f64; 4]; 4],
    gauss: [GaussPoint; 2],
}

struct GaussPoint {
    lt: f64,
    dlt: [f64; 4],
    weight: f64,
}

impl Kinematics {
    fn new(len: &SegmentJet, a: Point, b: Point, reference: &ReferenceElement) -> Self {
        let gauss = std::array::from_fn(|g| {
            let (xi, (inv_r0, weight)) = (XI[g], reference.gauss[g]);
            let r = a.r * (1.0 - xi) + b.r * xi;
            GaussPoint { lt: r * inv_r0, dlt: [(1.0 - xi) * inv_r0, 0.0, xi * inv_r0, 0.0], weight }
        });
        let inv_l0 = reference.inv_l0;
        Self {
            ls: len.value * inv_l0,
            dls: std::array::from_fn(|i| len.grad[i] * inv_l0),
            d2ls: std::array::from_fn(|i| std::array::from_fn(|j| len.hess[i][j] * inv_l0)),
            gauss,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn law() -> Membrane {
        Membrane::new(18.0, 0.5, 2.5)
    }

    /// Brute-force relaxation: minimise W over a fine grid of μ ≥ λ, then
    /// polish with the exact 1D minimisers on each face.
    fn brute_force(m: &Membrane, ls: f64, lt: f64) -> f64 {
        let mut best = f64::INFINITY;
        let n = 400;
        for i in 0..=n {
            for j in 0..=n {
                let ms = ls + 0.6 * i as f64 / n as f64;
                let mt = lt + 0.6 * j as f64 / n as f64;
                best = best.min(m.unrelaxed(ms, mt));
            }
        }
        best
    }

    /// A grid of stretches covering the four regimes.
    fn stretch_grid() -> Vec<(f64, f64)> {
        let mut v = Vec::new();
        for i in 0..=24 {
            for j in 0..=24 {
                v.push((0.7 + 0.025 * i as f64, 0.7 + 0.025 * j as f64));
            }
        }
        v
    }

    #[test]
    fn relaxed_energy_matches_brute_force_minimisation() {
        let m = law();
        let mut seen = std::collections::HashSet::new();
        for (ls, lt) in stretch_grid() {
            let exact = m.relaxed(ls, lt);
            seen.insert(exact.regime);
            let brute = brute_force(&m, ls, lt);
            // The grid minimum is above the true one by at most O(grid step²).
            assert!(exact.w <= brute + 1e-12, "({ls}, {lt}): W* {} above grid minimum {brute}", exact.w);
            assert!(brute - exact.w < 2e-4, "({ls}, {lt}): W* {} vs grid {brute}", exact.w);
            assert!((m.unrelaxed(exact.mu[0], exact.mu[1]) - exact.w).abs() < 1e-13);
            assert!(exact.mu[0] >= ls - 1e-15 && exact.mu[1] >= lt - 1e-15);
        }
        assert_eq!(seen.len(), 4, "grid must cover all four regimes, saw {seen:?}");
    }

    #[test]
    fn relaxed_energy_is_c1_across_regime_boundaries() {
        let m = law();
        let h = 1e-7;
        // Walk lines that cross every regime boundary; W* and ∇W* must have
        // no jumps larger than their Lipschitz bound times the step.
        for t in 0..=2000 {
            let s = 0.6 + 0.0004 * t as f64;
            for (ls, lt) in [(s, 1.05 - 0.3 * (s - 0.6)), (1.0 + 0.2 * (s - 0.8), s), (s, s + 0.01)] {
                let (w0, w1) = (m.relaxed(ls, lt), m.relaxed(ls + h, lt + h));
                assert!((w1.w - w0.w).abs() < 100.0 * h);
                for k in 0..2 {
                    assert!((w1.dw[k] - w0.dw[k]).abs() < 100.0 * h, "gradient jump at ({ls}, {lt})");
                }
            }
        }
    }

    #[test]
    fn relaxed_derivatives_match_finite_differences() {
        let m = law();
        let h = 1e-6;
        for (ls, lt) in stretch_grid() {
            let w = m.relaxed(ls, lt);
            let (wp, wm) = (m.relaxed(ls + h, lt), m.relaxed(ls - h, lt));
            let (vp, vm) = (m.relaxed(ls, lt + h), m.relaxed(ls, lt - h));
            // Skip points within h of a regime boundary (second derivatives jump there).
            if [wp.regime, wm.regime, vp.regime, vm.regime].iter().any(|r| *r != w.regime) {
                continue;
            }
            assert!(((wp.w - wm.w) / (2.0 * h) - w.dw[0]).abs() < 1e-6);
            assert!(((vp.w - vm.w) / (2.0 * h) - w.dw[1]).abs() < 1e-6);
            assert!(((wp.dw[0] - wm.dw[0]) / (2.0 * h) - w.d2w[0][0]).abs() < 1e-5);
            assert!(((vp.dw[1] - vm.dw[1]) / (2.0 * h) - w.d2w[1][1]).abs() < 1e-5);
            assert!(((vp.dw[0] - vm.dw[0]) / (2.0 * h) - w.d2w[0][1]).abs() < 1e-5);
            assert!(((wp.dw[1] - wm.dw[1]) / (2.0 * h) - w.d2w[1][0]).abs() < 1e-5);
        }
    }

    #[test]
    fn smoothed_relaxation_converges_to_the_exact_one() {
        let m = law();
        for (ls, lt) in stretch_grid() {
            let exact = m.relaxed(ls, lt);
            let (mut prev_w, mut prev_g) = (f64::INFINITY, f64::INFINITY);
            for eps in [1e-4, 1e-6, 1e-8] {
                let sm = m.smoothed(ls, lt, eps);
                let (ew, eg) =
                    ((sm.w - exact.w).abs(), (sm.dw[0] - exact.dw[0]).abs().max((sm.dw[1] - exact.dw[1]).abs()));
                // O(ε log 1/ε) in the energy, O(√ε) at worst (at a regime boundary) in the gradient.
                assert!(ew <= 4.0 * eps * (1.0 / eps).ln() + 1e-14, "({ls}, {lt}), ε = {eps}: energy error {ew}");
                assert!(eg <= 10.0 * (eps * m.k).sqrt(), "({ls}, {lt}), ε = {eps}: gradient error {eg}");
                assert!(ew <= prev_w && eg <= prev_g + 1e-15);
                (prev_w, prev_g) = (ew, eg);
            }
        }
    }

    #[test]
    fn barrier_root_is_accurate_for_either_sign() {
        // Relative residual at round-off where the textbook formula
        // (a + √(a² + 4kε))/2k loses every digit (a ≪ 0, the taut side).
        for a in [-1e3, -2.5, -1e-4, 0.0, 1e-4, 2.5, 1e3] {
            for eps in [1e-3, 1e-10] {
                let (k, y) = (24.0, barrier_root(a, 24.0, eps));
                assert!(y > 0.0);
                let r = (k * y * y - a * y - eps).abs() / (k * y * y + a.abs() * y + eps);
                assert!(r < 1e-15, "a = {a}, ε = {eps}: relative residual {r}");
            }
        }
    }

    #[test]
    fn smoothed_relaxation_derivatives_match_finite_differences_everywhere() {
        // Smooth: no points to skip, regime boundaries included.
        let m = law();
        let eps = 1e-6;
        let h = 1e-7;
        for (ls, lt) in stretch_grid() {
            let w = m.smoothed(ls, lt, eps);
            let (wp, wm) = (m.smoothed(ls + h, lt, eps), m.smoothed(ls - h, lt, eps));
            let (vp, vm) = (m.smoothed(ls, lt + h, eps), m.smoothed(ls, lt - h, eps));
            let tol = |x: f64| 1e-5 * (1.0 + x.abs());
            assert!(((wp.w - wm.w) / (2.0 * h) - w.dw[0]).abs() < tol(w.dw[0]));
            assert!(((vp.w - vm.w) / (2.0 * h) - w.dw[1]).abs() < tol(w.dw[1]));
            assert!(((wp.dw[0] - wm.dw[0]) / (2.0 * h) - w.d2w[0][0]).abs() < 1e-3 * (1.0 + w.d2w[0][0].abs()));
            assert!(((vp.dw[1] - vm.dw[1]) / (2.0 * h) - w.d2w[1][1]).abs() < 1e-3 * (1.0 + w.d2w[1][1].abs()));
            assert!(((vp.dw[0] - vm.dw[0]) / (2.0 * h) - w.d2w[0][1]).abs() < 1e-3 * (1.0 + w.d2w[0][1].abs()));
        }
    }

    #[test]
    fn stress_free_reference_has_surface_tension_only() {
        let m = law();
        let (ts, tt, regime) = m.tensions(1.0, 1.0);
        assert_eq!(regime, Regime::Taut);
        assert!((ts - m.gamma).abs() < 1e-15 && (tt - m.gamma).abs() < 1e-15);
    }

    #[test]
    fn wrinkled_tension_agrees_with_small_strain_formula_to_first_order() {
        // Paper's linearisation under circumferential wrinkling:
        // τs ≈ E εs + γ(1 − ν). Scale strains and γ/E together by t: the
        // discrepancy must fall as t² (observed ratio ≈ 4 when t halves).
        let (young, nu) = (18.0, 0.5);
        let discrepancy = |t: f64| {
            let m = Membrane::new(young, nu, 0.1 * young * t);
            let (es, et) = (0.5 * t, -1.5 * t);
            let (ts, tt, regime) = m.tensions(1.0 + es, 1.0 + et);
            assert_eq!(regime, Regime::CircumferentialWrinkling);
            assert_eq!(tt, 0.0);
            (ts - (young * es + m.gamma * (1.0 - nu))).abs() / young
        };
        let ratio = discrepancy(0.02) / discrepancy(0.01);
        assert!((ratio - 4.0).abs() < 0.2, "discrepancy ratio {ratio}, expected second order");
        // And the same for meridional wrinkling, by symmetry of W.
        let m = Membrane::new(young, nu, 0.1 * young * 0.01);
        let (ts, tt, regime) = m.tensions(1.0 - 0.015, 1.0 + 0.005);
        assert_eq!(regime, Regime::MeridionalWrinkling);
        assert_eq!(ts, 0.0);
        assert!((tt - (young * 0.005 + m.gamma * (1.0 - nu))).abs() / young < 1e-3);
    }

    #[test]
    fn element_energy_derivatives_match_finite_differences_in_each_regime() {
        let m = law();
        let (a0, b0) = (Point::new(0.4, 1.0), Point::new(0.5, 0.7));
        let l0 = a0.distance(b0);
        let mut seen = std::collections::HashSet::new();
        // Current segments (hoop scale, length scale) that are taut, wrinkle
        // circumferentially, wrinkle meridionally, crumple.
        let cases = [
            (1.05, 1.05, Regime::Taut),
            (0.78, 1.06, Regime::CircumferentialWrinkling),
            (1.04, 0.8, Regime::MeridionalWrinkling),
            (0.8, 0.8, Regime::Crumpled),
        ];
        for (sr, ss, expected) in cases {
            let a = Point::new(sr * a0.r, a0.z);
            let dr = sr * (b0.r - a0.r);
            let b = Point::new(sr * b0.r, a.z - ((ss * l0).powi(2) - dr * dr).sqrt());
            // Both Gauss points in the same regime, so the element is smooth here.
            let ls = a.distance(b) / l0;
            for xi in [0.21, 0.79] {
                let lt = (a.r * (1.0 - xi) + b.r * xi) / (a0.r * (1.0 - xi) + b0.r * xi);
                assert_eq!(m.relaxed(ls, lt).regime, expected);
            }
            seen.insert(expected);
            crate::geometry::tests::check_jet(|p, q| m.element(p, q, a0, b0, 0.0), a, b, 2e-6);
            crate::geometry::tests::check_jet(|p, q| m.element(p, q, a0, b0, 1e-6), a, b, 2e-6);
        }
        assert!(seen.len() == 4, "elements must exercise several regimes, saw {seen:?}");
    }
}
