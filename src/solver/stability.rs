//! Stability of a converged state and its most unstable mode.
//!
//! At a stationary point x of the energy Π on the volume constraints c = 0,
//! with KKT matrix K = [[H, A], [Aᵀ, 0]] and the H¹ metric M̃ of the
//! pseudo-time steps (zero on the multipliers), the modes are the pencil
//! K w = λ M̃ w: its finite eigenvalues are those of the reduced Hessian
//! Zᵀ H Z in the metric Zᵀ M Z, and w = (v, δp, δq) has v tangent to the
//! constraints. By Sylvester's law the negative eigenvalues of K − σ M̃
//! are the m multipliers plus the modes below σ (Gould 1985), counted by
//! [`KktSolver::negative_eigenvalues`]; zero modes below σ = 0 is a local
//! minimum. The most unstable mode is found by bracketing its eigenvalue
//! with that count (spectrum slicing) and inverse iteration just below it.

use crate::assembly::Model;
use crate::linalg::KktSolver;

/// Modes below σ of the state whose KKT matrix is `jac`, with `metric`
/// the values of M̃; `None` where the factorisation cannot tell.
fn modes_below(model: &Model, kkt: &mut KktSolver, jac: &[f64], metric: &[f64], sigma: f64) -> Option<usize> {
    let shifted: Vec<f64> = jac.iter().zip(metric).map(|(j, m)| j - sigma * m).collect();
    kkt.negative_eigenvalues(&shifted).ok()??.checked_sub(model.multipliers().len())
}

/// The KKT matrix of `model` at `x` and the values of M̃, in pattern order.
fn matrices(model: &Model, x: &[f64]) -> Option<(Vec<f64>, Vec<f64>)> {
    let (mut f, mut jac) = (vec![0.0; x.len()], vec![0.0; model.pattern().nnz()]);
    model.evaluate(x, &mut f, Some(&mut jac)).ok()?;
    Some((jac, metric(model)))
}

/// The values of M̃ in pattern order.
fn metric(model: &Model) -> Vec<f64> {
    let mut metric = vec![0.0; model.pattern().nnz()];
    model.add_metric(&mut metric, 1.0);
    // add_metric also relaxes the multipliers; the pencil has none there.
    for &k in model.multipliers() {
        metric[model.pattern().slot(k, k)] = 0.0;
    }
    metric
}

/// Number of unstable modes of the converged state `x` (see the module
/// docs); `None` where the factorisation cannot tell.
pub fn unstable_modes(model: &Model, x: &[f64]) -> Option<usize> {
    let (jac, metric) = matrices(model, x)?;
    let mut kkt = KktSolver::new(model.pattern(), Some(&model.structure()));
    modes_below(model, &mut kkt, &jac, &metric, 0.0)
}

/// A state's unstable modes and the most unstable one.
#[derive(Clone, Debug, PartialEq)]
pub struct Modes {
    /// Number of unstable modes (0: a local minimum).
    pub count: usize,
    /// The most unstable mode of a saddle, where inverse iteration found
    /// it: its eigenvalue λ < 0 and direction w (all unknowns, multipliers
    /// included) scaled to a largest node displacement of 1.
    pub most_unstable: Option<(f64, Vec<f64>)>,
}

/// The unstable modes of the converged state `x`, with the most unstable
/// one of a saddle (see the module docs); `None` where the count fails.
pub fn modes(model: &Model, x: &[f64]) -> Option<Modes> {
    modes_with(model, &mut KktSolver::new(model.pattern(), Some(&model.structure())), None, x)
}

/// [`modes`] with a solver `kkt` of the model's pattern and structure (a
/// Newton solver's, whose factors it overwrites) and, where known, the KKT
/// matrix `jac` at `x` (a Newton solve's last evaluation there): the same
/// count without a new evaluation and block structure.
pub fn modes_with(model: &Model, kkt: &mut KktSolver, jac: Option<&[f64]>, x: &[f64]) -> Option<Modes> {
    let (evaluated, metric) = match jac {
        Some(_) => (None, metric(model)),
        None => matrices(model, x).map(|(j, m)| (Some(j), m))?,
    };
    let jac = jac.or(evaluated.as_deref()).expect("given or evaluated");
    let count = modes_below(model, kkt, jac, &metric, 0.0)?;
    let most_unstable = if count == 0 { None } else { most_unstable(model, kkt, jac, &metric, x) };
    Some(Modes { count, most_unstable })
}

/// The most unstable mode of the saddle `x` (KKT values `jac`, metric
/// values `metric`), by spectrum slicing and inverse iteration.
fn most_unstable(
    model: &Model,
    kkt: &mut KktSolver,
    jac: &[f64],
    metric: &[f64],
    x: &[f64],
) -> Option<(f64, Vec<f64>)> {
    // Bracket: no mode below `lo`, at least one below `hi` (< 0 after the
    // first bisection), shrunk geometrically to a factor 1.2.
    let mut lo = -1.0;
    while modes_below(model, kkt, jac, metric, lo)? > 0 {
        lo *= 10.0;
        if lo < -1e12 {
            return None;
        }
    }
    let mut hi = 0.0f64;
    for _ in 0..60 {
        if hi < 0.0 && lo / hi < 1.2 {
            break;
        }
        let mid = if hi == 0.0 { lo * 1e-3 } else { -(lo * hi).sqrt() };
        if modes_below(model, kkt, jac, metric, mid)? > 0 {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    // Inverse iteration with the shift just below the eigenvalue.
    let shifted: Vec<f64> = jac.iter().zip(metric).map(|(j, m)| j - lo * m).collect();
    kkt.factor(&shifted).ok()?;
    let pattern = model.pattern();
    let g = model.layout.geometric_dim();
    let n = x.len();
    let mut w: Vec<f64> = (0..n).map(|i| if i < g { ((i as f64 + 1.0) * 0.618).fract() - 0.5 } else { 0.0 }).collect();
    let mut lambda = lo;
    for _ in 0..50 {
        let mut rhs = vec![0.0; n];
        pattern.mul_add(metric, &w, &mut rhs);
        kkt.solve(&mut rhs).ok()?;
        let scale = rhs[..g].iter().fold(0.0f64, |a, b| a.max(b.abs()));
        if !(scale > 0.0 && scale.is_finite()) {
            return None;
        }
        rhs.iter_mut().for_each(|v| *v /= scale);
        // Rayleigh quotient of the pencil.
        let (mut kw, mut mw) = (vec![0.0; n], vec![0.0; n]);
        pattern.mul_add(jac, &rhs, &mut kw);
        pattern.mul_add(metric, &rhs, &mut mw);
        let (num, den): (f64, f64) = (dot(&rhs, &kw), dot(&rhs, &mw));
        let next = num / den;
        let converged = (next - lambda).abs() <= 1e-8 * next.abs();
        (w, lambda) = (rhs, next);
        if converged {
            break;
        }
    }
    (lambda < 0.0).then_some((lambda, w))
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}
