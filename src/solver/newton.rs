//! Newton's method on the KKT system, globalised by pseudo-transient
//! continuation of the H¹ gradient flow.
//!
//! Each step solves (J + M/Δt) δ = −F, where J is the KKT matrix, M the H¹
//! metric of the node coordinates (SPEC §4: the backward-Euler step of the
//! gradient flow ⟨∂ₜσ, δσ⟩_H¹ + DL·δσ = 0 linearised once) and Δt the
//! pseudo-time step. Δt = ∞ is Newton's method; the step starts there when
//! the initial guess is good (continuation) and a backtracking line search
//! safeguards it. When Newton's step is not acceptable, Δt drops to a finite
//! value and grows again by switched evolution relaxation,
//! Δt ← Δt ‖F_old‖/‖F_new‖, recovering Newton's quadratic convergence near
//! the solution.
//!
//! Line search (a two-criterion filter, after Fletcher & Leyffer, Math.
//! Program. 91, 239 (2002)). For a constrained minimisation (the equilibrium
//! problems: stationary points of Π − Σ λ_k c_k) a trial step is accepted when
//! it satisfies the Armijo condition on the ℓ1 exact penalty
//! φ = Π + μ Σ|c_k|, μ = 2 max|λ_k| + 1, with directional derivative
//! Dφ = ∇Π·δ − μ Σ|c_k| (∇Π·δ from the residual and the linearised
//! constraints), *or* when it reduces ‖F‖₂ by 1 %. The merit alone stalls
//! at round-off (φ ~ 10², changes ~ |F|² ≪ ε φ) and blocks the full steps
//! that move a membrane's regime front by many elements at once; the
//! residual alone lets steps climb away from a minimum. When the first
//! trial fails and has raised the constraint violation (their curvature
//! along a step tangent to the linearised constraints: the Maratos effect),
//! it is moved back onto them with the factors at hand and tested again
//! (second-order correction, Nocedal & Wright, *Numerical Optimization*
//! (2006), §15.6). A step that is no
//! descent direction of φ (an indefinite Hessian) sends the iteration to the
//! gradient flow. Systems without a potential (the pseudo-arclength
//! corrector) backtrack on ‖F‖₂ only.
//!
//! The two criteria are tested against the current iterate only, so a
//! sequence can cycle: near a kink of the residual (an element at a
//! crumpled–wrinkled transition at the model's ε) full steps alternate
//! between faces, one accepted by the merit while ‖F‖ grows, the next by
//! ‖F‖ while the merit grows back. With [`NewtonSettings::remember`] the
//! filter keeps the (φ, ‖F‖₂) of every iterate left by a step that only the
//! residual accepted (Fletcher & Leyffer's filter entries) and refuses a
//! trial at or above one of them in both (an exact return too); it is off
//! by default, because it also refuses non-monotone steps by which a
//! gradient flow leaves a fold, and used by the continuation's second
//! rescue of a solve that ran out of iterations.
//!
//! The energy of the membrane caps is C¹ and piecewise C² (see
//! [`crate::energy::membrane`]); J is then the Hessian on the active face,
//! which makes this a semismooth Newton method.
//!
//! Convergence: the residual norm ([`System::residual_norm`], nodal forces
//! and constraint defects) below [`NewtonSettings::tolerance`] (1e-10), or
//! below 16 × the round-off floor the evaluation reports when that is larger
//! (large containers and fine meshes: node forces are differences of terms of
//! size γ·2πr, computed from coordinates |x| over segments of length L, so
//! their rounding error is ≈ ε γ 2πr |x|/L).
//!
//! References: Kelley & Keyes, SIAM J. Numer. Anal. 35, 508 (1998) for ΨTC;
//! Qi & Sun, Math. Program. 58, 353 (1993) for semismooth Newton.

use crate::assembly::InvalidState;
use crate::linalg::{KktSolver, LinearError, Pattern, Structure};

/// A square nonlinear system F(x) = 0 with a sparse Jacobian.
pub trait System {
    /// Jacobian sparsity pattern.
    fn pattern(&self) -> &Pattern;
    /// Block structure of the Jacobian, if any (chains + border).
    fn structure(&self) -> Option<Structure> {
        None
    }
    /// Residual and, when asked, Jacobian values at `x`.
    fn evaluate(&self, x: &[f64], f: &mut [f64], jac: Option<&mut [f64]>) -> Result<Eval, InvalidState>;
    /// [`System::evaluate`] into Jacobian values that are zero already
    /// (cleared while a thread was idle), for a system that would clear
    /// them first; the same result.
    fn evaluate_cleared(&self, x: &[f64], f: &mut [f64], jac: &mut [f64]) -> Result<Eval, InvalidState> {
        self.evaluate(x, f, Some(jac))
    }
    /// For a constrained minimisation: the indices k whose residual is −c_k
    /// (a constraint) and whose unknown x_k is its multiplier. Together with
    /// [`Eval::potential`] they define the line-search merit.
    fn multipliers(&self) -> &[usize] {
        &[]
    }
    /// Weight of the pseudo-time relaxation [`System::add_metric`] puts on
    /// the multipliers' diagonal (as −weight·scale).
    fn multiplier_metric(&self) -> f64 {
        0.0
    }
    /// Norm used for convergence and the line search.
    fn residual_norm(&self, f: &[f64]) -> f64;
    /// Add `scale` × the pseudo-time metric to Jacobian values.
    fn add_metric(&self, jac: &mut [f64], scale: f64);
    /// Largest fraction of the step `dx` from `x` that stays admissible;
    /// 0 stops the iteration with [`NewtonError::Blocked`].
    fn step_limit(&self, _x: &[f64], _dx: &[f64]) -> f64 {
        1.0
    }
}

/// What an evaluation reports besides the residual.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Eval {
    /// Estimated round-off level of the residual norm (the attainable floor).
    pub round_off: f64,
    /// Residual level at which an iteration that has stopped making
    /// progress counts as converged: the residual's change under a one-ulp
    /// change of the state, ε |x| ‖∂F/∂x‖ per element, which `round_off`
    /// leaves out (it grows with the membrane's stiffness E/h: at N = 200
    /// the noise floor is ≈ 6e-13 E, above the 1e-10 tolerance from E ≈ 150
    /// on). 0: no such rule.
    pub stall_floor: f64,
    /// Potential Π whose gradient is the residual's primal part at zero
    /// multipliers, when the system is a constrained minimisation.
    pub potential: Option<f64>,
}

/// Settings of the Newton iteration (validated by [`NewtonSettings::validate`]).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NewtonSettings {
    /// Convergence tolerance on the residual max-norm.
    pub tolerance: f64,
    /// Iteration limit.
    pub max_iterations: usize,
    /// Initial pseudo-time step; infinity starts with pure Newton.
    pub initial_time_step: f64,
    /// Pseudo-time step taken when a Newton step fails to reduce the residual.
    pub fallback_time_step: f64,
    /// Step halvings in the line search.
    pub max_backtracks: usize,
    /// Accept a step only when it lowers the merit (a descent; not the
    /// residual alternative of the filter), e.g. to leave a saddle
    /// downhill. Ignored for systems without a potential.
    #[serde(skip)]
    pub descent_only: bool,
    /// Smallest pseudo-time step before a solve is given up as stalled.
    #[serde(skip)]
    pub min_time_step: f64,
    /// Give the line-search filter a memory (see the module docs): a trial
    /// at or above an earlier iterate left by a residual-only step in both
    /// the merit and the residual is refused, which breaks the cycles
    /// semismooth Newton can fall into between the faces of a kink. On in
    /// the continuation's second rescue, after the first ran out of
    /// iterations.
    #[serde(skip)]
    pub remember: bool,
    /// Keep the linearised constraint rows exact in pseudo-time steps (the
    /// factored matrix relaxes them; the Woodbury formula removes that, m
    /// more solves for m constraints): a small step is then the gradient
    /// flow projected onto the constraints, a descent of the merit, which
    /// the relaxed rows' steps need not be. For following a snap-through.
    #[serde(skip)]
    pub exact_constraints: bool,
}

impl Default for NewtonSettings {
    fn default() -> Self {
        Self {
            tolerance: 1e-10,
            max_iterations: 60,
            initial_time_step: f64::INFINITY,
            fallback_time_step: 1.0,
            max_backtracks: 8,
            descent_only: false,
            min_time_step: 1e-10,
            remember: false,
            exact_constraints: false,
        }
    }
}

impl NewtonSettings {
    /// Check the settings; the error names the offending field.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.tolerance > 0.0 && self.tolerance.is_finite()) {
            return Err(format!("solver.tolerance = {}: must be a positive number", self.tolerance));
        }
        if self.max_iterations == 0 {
            return Err("solver.max_iterations = 0: must be at least 1".into());
        }
        if self.initial_time_step.is_nan() || self.initial_time_step <= 0.0 {
            return Err(format!(
                "solver.initial_time_step = {}: must be positive (inf for Newton)",
                self.initial_time_step
            ));
        }
        if !(self.fallback_time_step > 0.0 && self.fallback_time_step.is_finite()) {
            return Err(format!("solver.fallback_time_step = {}: must be a positive number", self.fallback_time_step));
        }
        Ok(())
    }
}

/// How a successful solve went.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Report {
    /// Newton iterations taken.
    pub iterations: usize,
    /// Final scaled residual.
    pub residual: f64,
    /// Residual after each iteration (first entry: the initial guess).
    pub history: Vec<f64>,
}

/// Why Newton stopped without converging.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum NewtonError {
    /// Iteration limit reached.
    #[error("no convergence in {iterations} Newton iterations (residual {residual:.3e})")]
    MaximumIterations {
        /// Iterations taken.
        iterations: usize,
        /// Residual reached.
        residual: f64,
    },
    /// Even tiny pseudo-time steps could not reduce the residual or keep the state valid.
    #[error(
        "Newton stalled at iteration {iteration}: no admissible step even at pseudo-time step {time_step:.1e} (residual {residual:.3e}; last trial: {reason})"
    )]
    Stalled {
        /// Iteration at which it stalled.
        iteration: usize,
        /// Residual reached.
        residual: f64,
        /// Pseudo-time step at the failure.
        time_step: f64,
        /// What the last trial step ran into.
        reason: String,
    },
    /// [`System::step_limit`] allows no motion: the system's admissible
    /// region must be rebuilt around the current iterate (contact
    /// candidates) before the iteration can go on.
    #[error("step blocked at iteration {iteration} (residual {residual:.3e}): the contact candidates need a refresh")]
    Blocked {
        /// Iteration at which it was blocked.
        iteration: usize,
        /// Residual reached.
        residual: f64,
    },
    /// The initial guess cannot be evaluated.
    #[error("initial guess invalid: {0}")]
    InvalidStart(InvalidState),
    /// Backend failure of the linear solver.
    #[error("linear solver: {0}")]
    Linear(LinearError),
}

/// Reusable Newton solver for one sparsity pattern (the symbolic
/// factorisation is computed once, here).
pub struct Newton {
    lu: KktSolver,
    jac: Vec<f64>,
    jac_trial: Vec<f64>,
    /// Whether `jac_trial` is all zero (cleared beside the last solve).
    trial_cleared: bool,
    mat: Vec<f64>,
    f: Vec<f64>,
    f_trial: Vec<f64>,
    dx: Vec<f64>,
    x_trial: Vec<f64>,
    /// Second-order correction of a trial step.
    soc: Vec<f64>,
    potential: Option<f64>,
    /// The point of a [`Newton::prime`] evaluation held in `f` and `jac`.
    primed: Option<(Vec<f64>, Eval)>,
    /// The solution of the last successful [`Newton::solve`], whose
    /// Jacobian `jac` still holds (the accepted step's evaluation).
    solved: Option<Vec<f64>>,
}

impl Newton {
    /// Solver for systems shaped like `sys`.
    pub fn new(sys: &impl System) -> Self {
        let pattern = sys.pattern();
        let (n, nnz) = (pattern.dim(), pattern.nnz());
        Self {
            lu: KktSolver::new(pattern, sys.structure().as_ref()),
            jac: vec![0.0; nnz],
            jac_trial: vec![0.0; nnz],
            trial_cleared: true,
            mat: vec![0.0; nnz],
            f: vec![0.0; n],
            f_trial: vec![0.0; n],
            dx: vec![0.0; n],
            x_trial: vec![0.0; n],
            soc: vec![0.0; n],
            potential: None,
            primed: None,
            solved: None,
        }
    }

    /// Evaluate `sys` at `x` (residual and Jacobian) and return ‖F(x)‖₂,
    /// infinite where it cannot be evaluated. A [`Newton::solve`] of the same
    /// system from the same `x` that follows starts from this evaluation
    /// instead of repeating it (a continuation step compares its predictor
    /// with the last state and iterates from the better one). The system
    /// must not change in between.
    pub fn prime(&mut self, sys: &impl System, x: &[f64]) -> f64 {
        self.solved = None;
        match sys.evaluate(x, &mut self.f, Some(&mut self.jac)) {
            Ok(eval) => {
                self.primed = Some((x.to_vec(), eval));
                l2(&self.f)
            }
            Err(_) => {
                self.primed = None;
                f64::INFINITY
            }
        }
    }

    /// Solve F(x) = 0 from the initial guess in `x`; on success `x` holds the
    /// solution, on failure the last accepted iterate.
    pub fn solve(
        &mut self,
        sys: &impl System,
        x: &mut [f64],
        settings: &NewtonSettings,
    ) -> Result<Report, NewtonError> {
        self.solved = None;
        let first = match self.primed.take() {
            Some((xp, eval)) if xp == x => eval,
            _ => sys.evaluate(x, &mut self.f, Some(&mut self.jac)).map_err(NewtonError::InvalidStart)?,
        };
        let (mut floor, mut stall) = (first.round_off, first.stall_floor);
        self.potential = first.potential;
        let mut res = sys.residual_norm(&self.f);
        let mut history = vec![res];
        let mut dt = settings.initial_time_step;
        let mut last_reason = String::new();
        // The filter's memory (with `remember`): (Π, Σ|c_k|, ‖F‖₂) of the
        // iterates left by a step that only the residual accepted.
        let mut past: Vec<[f64; 3]> = Vec::new();
        for it in 1..=settings.max_iterations {
            if res <= settings.tolerance.max(16.0 * floor) || stalled_at(&history, 16.0 * stall) {
                self.solved = Some(x.to_vec());
                return Ok(Report { iterations: it - 1, residual: res, history });
            }
            let matrix = if dt.is_finite() {
                self.mat.copy_from_slice(&self.jac);
                sys.add_metric(&mut self.mat, 1.0 / dt);
                &self.mat
            } else {
                // Newton's step factors J itself.
                &self.jac
            };
            let solved = self.lu.factor(matrix).and_then(|_| {
                for (d, f) in self.dx.iter_mut().zip(&self.f) {
                    *d = -f;
                }
                // The solve is serial: the helper thread clears the trial
                // Jacobian meanwhile, off the evaluation's critical path.
                let (lu, dx, trial) = (&mut self.lu, &mut self.dx, &mut self.jac_trial);
                let mut solved = Ok(());
                if self.trial_cleared {
                    solved = lu.solve(dx);
                } else {
                    crate::parallel::join(|| solved = lu.solve(dx), || trial.fill(0.0));
                }
                self.trial_cleared = true;
                solved
            });
            let exact = settings.exact_constraints && dt.is_finite();
            let solved = match solved {
                Ok(()) if exact => {
                    unrelax(&mut self.lu, sys, dt, &mut self.dx).ok_or(LinearError::Singular(self.dx.len()))
                }
                r => r,
            };
            let accepted = match solved {
                Err(LinearError::Backend(e)) => return Err(NewtonError::Linear(LinearError::Backend(e))),
                Err(e) => {
                    last_reason = e.to_string();
                    None
                }
                // With exact rows the line search sees Δt = ∞ (its merit
                // slope without the relaxation); its second-order correction
                // then solves on the relaxed factors without their Woodbury
                // removal. Made consistent, which snap-through landings
                // succeed changed (docs/method.md §5): measured, not kept.
                Ok(()) => match self.line_search(
                    sys,
                    x,
                    if exact { f64::INFINITY } else { dt },
                    &past,
                    settings,
                    &mut last_reason,
                ) {
                    Ok(accepted) => accepted,
                    Err(()) => return Err(NewtonError::Blocked { iteration: it, residual: res }),
                },
            };
            match accepted {
                Some((res_new, eval, alpha, descent)) => {
                    if let Some(pot) = self.potential.filter(|_| settings.remember && !descent) {
                        let violation = sys.multipliers().iter().map(|&k| self.f[k].abs()).sum();
                        past.push([pot, violation, l2(&self.f)]);
                    }
                    (floor, stall) = (eval.round_off, eval.stall_floor);
                    self.potential = eval.potential;
                    x.copy_from_slice(&self.x_trial);
                    std::mem::swap(&mut self.f, &mut self.f_trial);
                    std::mem::swap(&mut self.jac, &mut self.jac_trial);
                    if alpha < 1.0 {
                        // A cut step means the linear model overshoots (soft
                        // directions next to stiff ones): damp the next step
                        // with the gradient-flow metric, a proximal term.
                        dt = if dt.is_finite() { dt * alpha } else { settings.fallback_time_step };
                    } else if dt.is_finite() {
                        // Switched evolution relaxation, at least tenfold after a full step.
                        dt *= (res / res_new).clamp(10.0, 1e3);
                        if dt > 1e12 {
                            dt = f64::INFINITY;
                        }
                    }
                    res = res_new;
                    history.push(res);
                }
                None => {
                    dt = if dt.is_finite() { dt * 0.1 } else { settings.fallback_time_step };
                    if dt < settings.min_time_step {
                        return Err(NewtonError::Stalled {
                            iteration: it,
                            residual: res,
                            time_step: dt,
                            reason: last_reason,
                        });
                    }
                }
            }
        }
        if res <= settings.tolerance.max(16.0 * floor) || stalled_at(&history, 16.0 * stall) {
            self.solved = Some(x.to_vec());
            return Ok(Report { iterations: settings.max_iterations, residual: res, history });
        }
        Err(NewtonError::MaximumIterations { iterations: settings.max_iterations, residual: res })
    }

    /// Backtracking along `dx` (its first trial second-order corrected when
    /// it raised the constraint violation), refusing trials the filter's
    /// memory `past` dominates; returns the accepted residual norm, the
    /// trial's evaluation, the step fraction and whether the merit (not
    /// only the residual) accepted it, with the trial state, residual and
    /// Jacobian left in the `*_trial` buffers; `Err` when
    /// [`System::step_limit`] allows no motion at all.
    fn line_search(
        &mut self,
        sys: &impl System,
        x: &[f64],
        dt: f64,
        past: &[[f64; 3]],
        settings: &NewtonSettings,
        reason: &mut String,
    ) -> Result<Option<(f64, Eval, f64, bool)>, ()> {
        let cons = sys.multipliers();
        let violation: f64 = cons.iter().map(|&k| self.f[k].abs()).sum();
        let merit = self.potential.filter(|_| !cons.is_empty()).map(|pot| {
            let mu = 2.0 * cons.iter().map(|&k| (x[k] + self.dx[k]).abs()).fold(0.0, f64::max) + 1.0;
            let mut slope: f64 = self.f.iter().zip(&self.dx).map(|(f, d)| f * d).sum();
            // The linearised constraint rows: ∇c_k·δx = F_k − (w/Δt) δ_k
            // (the pseudo-time relaxation of the multipliers, zero for Newton).
            let relax = if dt.is_finite() { sys.multiplier_metric() / dt } else { 0.0 };
            for &k in cons {
                let dc = self.f[k] - relax * self.dx[k];
                slope -= self.f[k] * self.dx[k];
                slope += x[k] * dc;
                // d|c_k|/dα with c_k = −F_k.
                slope += mu * (-self.f[k]).signum() * dc + mu * self.f[k].abs();
            }
            (mu, pot + mu * violation, slope - mu * violation)
        });
        let norm = l2(&self.f);
        let mut alpha = sys.step_limit(x, &self.dx).min(1.0);
        if alpha <= 0.0 {
            return Err(());
        }
        // Whether a trial passes the filter, whether it raised Σ|c_k|, and
        // whether the merit accepted it (not only the residual).
        let accepts = |f_trial: &[f64], eval: &Eval, alpha: f64, reason: &mut String| -> (bool, bool, bool) {
            let norm_new = l2(f_trial);
            let violation_new: f64 = cons.iter().map(|&k| f_trial[k].abs()).sum();
            let mut descent = false;
            let ok = match (merit, eval.potential) {
                (Some((mu, phi, slope)), Some(pot)) => {
                    let phi_new = pot + mu * violation_new;
                    *reason = format!("merit {phi_new:.12e} not below {phi:.12e}");
                    let dominated =
                        past.iter().any(|&[pot, violation, norm]| phi_new >= pot + mu * violation && norm_new >= norm);
                    if dominated {
                        *reason =
                            format!("merit {phi_new:.12e} and residual {norm_new:.3e} not below an earlier iterate's");
                    }
                    descent = slope < 0.0 && phi_new <= phi + 1e-4 * alpha * slope;
                    !dominated && (descent || (!settings.descent_only && norm_new <= 0.99 * norm))
                }
                _ => {
                    *reason = format!("residual norm {norm_new:.3e} not below {norm:.3e}");
                    // Newton must decrease ‖F‖ (Armijo); the gradient-flow
                    // step may let it grow moderately.
                    if dt.is_finite() { norm_new <= 2.0 * norm } else { norm_new <= (1.0 - 1e-4 * alpha) * norm }
                }
            };
            (ok && norm_new.is_finite(), violation_new > violation, descent)
        };
        for trial in 0..=settings.max_backtracks {
            for ((t, xi), di) in self.x_trial.iter_mut().zip(x).zip(&self.dx) {
                *t = xi + alpha * di;
            }
            let evaluated = if std::mem::take(&mut self.trial_cleared) {
                sys.evaluate_cleared(&self.x_trial, &mut self.f_trial, &mut self.jac_trial)
            } else {
                sys.evaluate(&self.x_trial, &mut self.f_trial, Some(&mut self.jac_trial))
            };
            match evaluated {
                Err(e) => *reason = e.to_string(),
                Ok(eval) => {
                    let (ok, violation_grew, descent) = accepts(&self.f_trial, &eval, alpha, reason);
                    if ok {
                        return Ok(Some((sys.residual_norm(&self.f_trial), eval, alpha, descent)));
                    }
                    // Second-order correction (Nocedal & Wright, §15.6):
                    // the constraints' curvature raised their violation
                    // (the Maratos effect of the ℓ1 merit).
                    if trial == 0
                        && violation_grew
                        && merit.is_some()
                        && let Some(eval) = self.corrected_trial(sys, x, alpha, dt)
                        && let (true, _, descent) = accepts(&self.f_trial, &eval, alpha, &mut String::new())
                    {
                        return Ok(Some((sys.residual_norm(&self.f_trial), eval, alpha, descent)));
                    }
                }
            }
            alpha *= 0.5;
        }
        Ok(None)
    }

    /// The trial x + αδ moved back onto the linearised constraints with the
    /// factors at hand: x + αδ + s with J s = −(0, F_c(x + αδ)), evaluated
    /// into the `*_trial` buffers; `None` where the solve fails, the step
    /// limit cuts x + αδ + s or it cannot be evaluated. J has the exact
    /// constraint rows also in a pseudo-time step, whose factored matrix
    /// relaxes them by −(w/Δt) on the multipliers' diagonal (the relaxed
    /// rows would restore only part of the violation): the relaxation is
    /// removed by the Woodbury formula, m more solves for m constraints.
    fn corrected_trial(&mut self, sys: &impl System, x: &[f64], alpha: f64, dt: f64) -> Option<Eval> {
        let cons = sys.multipliers();
        constraint_rhs(&self.f_trial, cons, &mut self.soc);
        self.lu.solve(&mut self.soc).ok()?;
        unrelax(&mut self.lu, sys, dt, &mut self.soc)?;
        self.soc.iter_mut().zip(&self.dx).for_each(|(s, d)| *s += alpha * d);
        if sys.step_limit(x, &self.soc) < 1.0 {
            return None;
        }
        for ((t, xi), si) in self.x_trial.iter_mut().zip(x).zip(&self.soc) {
            *t = xi + si;
        }
        sys.evaluate(&self.x_trial, &mut self.f_trial, Some(&mut self.jac_trial)).ok()
    }

    /// The Newton correction of the constraints alone at `x`: s with
    /// J(x) s = −(0, F_c(x)) (one evaluation and factorisation).
    pub fn constraint_correction(&mut self, sys: &impl System, x: &[f64], s: &mut [f64]) -> Result<(), NewtonError> {
        self.primed = None;
        self.solved = None;
        sys.evaluate(x, &mut self.f, Some(&mut self.jac)).map_err(NewtonError::InvalidStart)?;
        self.lu.factor(&self.jac).map_err(NewtonError::Linear)?;
        constraint_rhs(&self.f, sys.multipliers(), s);
        self.lu.solve(s).map_err(NewtonError::Linear)
    }

    /// The linear solver (its factors are overwritten by its next user)
    /// and, where `x` is the solution of the last successful
    /// [`Newton::solve`], J(x) from that solve's last evaluation (the
    /// caller vouches that the system's Jacobian is unchanged since: a
    /// constant load, such as the path's consistency load, may change).
    pub fn solver_at(&mut self, x: &[f64]) -> (&mut KktSolver, Option<&[f64]>) {
        let known = self.solved.as_deref() == Some(x);
        (&mut self.lu, known.then_some(self.jac.as_slice()))
    }

    /// Factor J(x) and solve J y = rhs in place (tangents, predictors).
    pub fn solve_linearised(&mut self, sys: &impl System, x: &[f64], rhs: &mut [f64]) -> Result<(), NewtonError> {
        self.solved = None;
        self.solve_at_solution(sys, x, rhs)
    }

    /// [`Newton::solve_linearised`], where x may be the solution of the
    /// last successful [`Newton::solve`] of `sys`, whose Jacobian is
    /// unchanged since (as for [`Newton::solver_at`]): J(x) is then that
    /// solve's last evaluation, bitwise the matrix a new one would give,
    /// and is not repeated.
    pub fn solve_at_solution(&mut self, sys: &impl System, x: &[f64], rhs: &mut [f64]) -> Result<(), NewtonError> {
        self.primed = None;
        if self.solved.take().is_none_or(|xs| xs != x) {
            sys.evaluate(x, &mut self.f, Some(&mut self.jac)).map_err(NewtonError::InvalidStart)?;
        }
        self.lu.factor(&self.jac).map_err(NewtonError::Linear)?;
        self.lu.solve(rhs).map_err(NewtonError::Linear)
    }
}

/// The right-hand side (0, −F_c) of a constraints-only correction: −F at
/// the constraint rows `cons`, zero elsewhere.
/// Whether the last five residuals of `history` are all at `level` or
/// below without the smallest reaching half the largest: Newton at the
/// residual's noise floor, where further steps only reshuffle round-off.
fn stalled_at(history: &[f64], level: f64) -> bool {
    let Some(last) = history.len().checked_sub(5).map(|k| &history[k..]) else { return false };
    let (lo, hi) = last.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), &r| (lo.min(r), hi.max(r)));
    hi <= level && lo >= 0.5 * hi
}

fn constraint_rhs(f: &[f64], cons: &[usize], rhs: &mut [f64]) {
    rhs.fill(0.0);
    for &k in cons {
        rhs[k] = -f[k];
    }
}

/// Euclidean norm.
fn l2(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// `y` = A⁻¹r solved with the factors `lu` of a pseudo-time step at `dt`,
/// which relax the constraint rows by −(w/Δt) on the multipliers'
/// diagonal, turned into (A + (w/Δt)·UUᵀ)⁻¹ r, the solution with the
/// exact rows (U the multipliers' unit columns): y − Z (I Δt/w + UᵀZ)⁻¹
/// Uᵀy with Z = A⁻¹U (Woodbury; m solves). Nothing to do at Δt = ∞.
fn unrelax(lu: &mut KktSolver, sys: &impl System, dt: f64, y: &mut [f64]) -> Option<()> {
    let cons = sys.multipliers();
    let relax = if dt.is_finite() { sys.multiplier_metric() / dt } else { 0.0 };
    if relax > 0.0 {
        let m = cons.len();
        let mut z = vec![vec![0.0; y.len()]; m];
        for (zj, &k) in z.iter_mut().zip(cons) {
            zj[k] = 1.0;
            lu.solve(zj).ok()?;
        }
        let capacitance =
            nalgebra::DMatrix::from_fn(m, m, |i, j| z[j][cons[i]] + if i == j { 1.0 / relax } else { 0.0 });
        let uy = nalgebra::DVector::from_iterator(m, cons.iter().map(|&k| y[k]));
        let w = capacitance.lu().solve(&uy)?;
        for (zj, wj) in z.iter().zip(w.iter()) {
            y.iter_mut().zip(zj).for_each(|(s, z)| *s -= wj * z);
        }
    }
    Some(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// F(x) = x³ − 8 in one unknown, with a step limit.
    struct Cubic {
        pattern: Pattern,
        limit: f64,
        evaluations: std::cell::Cell<usize>,
        /// Evaluations into a Jacobian the solver had cleared.
        cleared: std::cell::Cell<usize>,
    }

    impl System for Cubic {
        fn pattern(&self) -> &Pattern {
            &self.pattern
        }
        fn evaluate(&self, x: &[f64], f: &mut [f64], jac: Option<&mut [f64]>) -> Result<Eval, InvalidState> {
            self.evaluations.set(self.evaluations.get() + 1);
            f[0] = x[0].powi(3) - 8.0;
            if let Some(j) = jac {
                j[0] = 3.0 * x[0] * x[0];
            }
            Ok(Eval::default())
        }
        fn evaluate_cleared(&self, x: &[f64], f: &mut [f64], jac: &mut [f64]) -> Result<Eval, InvalidState> {
            assert!(jac.iter().all(|&v| v == 0.0), "a Jacobian said to be cleared holds {jac:?}");
            self.cleared.set(self.cleared.get() + 1);
            self.evaluate(x, f, Some(jac))
        }
        fn residual_norm(&self, f: &[f64]) -> f64 {
            f[0].abs()
        }
        fn add_metric(&self, jac: &mut [f64], scale: f64) {
            jac[0] += scale;
        }
        fn step_limit(&self, _x: &[f64], _dx: &[f64]) -> f64 {
            self.limit
        }
    }

    /// F(x) = x − 1, evaluable only at x = 0: every trial step is refused.
    struct Refusing(Pattern);

    impl System for Refusing {
        fn pattern(&self) -> &Pattern {
            &self.0
        }
        fn evaluate(&self, x: &[f64], f: &mut [f64], jac: Option<&mut [f64]>) -> Result<Eval, InvalidState> {
            if x[0] != 0.0 {
                return Err(InvalidState::NonFinite);
            }
            f[0] = x[0] - 1.0;
            if let Some(j) = jac {
                j[0] = 1.0;
            }
            Ok(Eval::default())
        }
        fn residual_norm(&self, f: &[f64]) -> f64 {
            f[0].abs()
        }
        fn add_metric(&self, jac: &mut [f64], scale: f64) {
            jac[0] += scale;
        }
    }

    /// F(x) = 1e6 (x − 1) plus a deterministic noise of ±5e-10 that changes
    /// with every bit of x: a stiff system whose residual floor lies above
    /// the tolerance 1e-10, with a stall floor `stall` in its evaluations.
    struct Noisy {
        pattern: Pattern,
        stall: f64,
    }

    impl System for Noisy {
        fn pattern(&self) -> &Pattern {
            &self.pattern
        }
        fn evaluate(&self, x: &[f64], f: &mut [f64], jac: Option<&mut [f64]>) -> Result<Eval, InvalidState> {
            let bits = x[0].to_bits().wrapping_mul(0x9E37_79B9_7F4A_7C15);
            let noise = 5e-10 * ((bits >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0).signum();
            f[0] = 1e6 * (x[0] - 1.0) + noise;
            if let Some(j) = jac {
                j[0] = 1e6;
            }
            Ok(Eval { round_off: 0.0, stall_floor: self.stall, potential: None })
        }
        fn residual_norm(&self, f: &[f64]) -> f64 {
            f[0].abs()
        }
        fn add_metric(&self, jac: &mut [f64], scale: f64) {
            jac[0] += scale;
        }
    }

    #[test]
    fn a_solve_stalled_at_its_stall_floor_is_converged_and_not_below_it() {
        // The residual's floor (5e-10) lies above the tolerance (1e-10):
        // without a stall floor Newton runs out of iterations there; with
        // one whose 16-fold covers the noise (ε|x|‖∂F/∂x‖ ≈ 2.2e-10) it
        // stops after five residuals without progress; with one below the
        // noise it runs out of iterations again.
        let settings = NewtonSettings { max_iterations: 40, ..NewtonSettings::default() };
        for (stall, converges) in [(0.0, false), (f64::EPSILON * 1e6, true), (1e-12, false)] {
            let sys = Noisy { pattern: Pattern::new(1, [(0, 0)]), stall };
            let mut x = [0.5];
            let r = Newton::new(&sys).solve(&sys, &mut x, &settings);
            match (&r, converges) {
                (Ok(rep), true) => {
                    assert!(rep.iterations < 12, "{} iterations", rep.iterations);
                    assert!((x[0] - 1.0).abs() < 1e-15, "x = {}", x[0]);
                }
                (Err(NewtonError::MaximumIterations { .. } | NewtonError::Stalled { .. }), false) => {}
                _ => panic!("stall floor {stall:e}: {r:?}"),
            }
        }
        assert!(!stalled_at(&[1.0, 1.0, 1.0, 1.0], 2.0), "fewer than five residuals");
        assert!(!stalled_at(&[4.0, 1.0, 1.0, 1.0, 1.9], 2.0) && stalled_at(&[1.0, 1.0, 1.0, 1.0, 1.9], 2.0));
        assert!(!stalled_at(&[1.0, 1.0, 0.4, 1.0, 1.0], 2.0), "a residual halved is progress");
    }

    #[test]
    fn a_solve_without_admissible_steps_stalls_at_the_smallest_pseudo_time_step() {
        // Pseudo-time steps ∞, 1, 0.1, … are refused in turn: the solve
        // gives up once Δt falls below `min_time_step` (10⁻¹⁰ unless set,
        // also when the settings are read from an empty table).
        let sys = Refusing(Pattern::new(1, [(0, 0)]));
        let read: NewtonSettings = toml::from_str("").unwrap();
        assert_eq!(read, NewtonSettings::default());
        for (min_time_step, iterations) in [(1e-10, 12), (1e-2, 4)] {
            let settings = NewtonSettings { min_time_step, ..NewtonSettings::default() };
            let mut x = [0.0];
            let r = Newton::new(&sys).solve(&sys, &mut x, &settings);
            match r {
                Err(NewtonError::Stalled { iteration, time_step, .. }) => {
                    assert_eq!(iteration, iterations, "Δt down to {time_step:e}");
                    assert!(time_step < min_time_step && time_step * 10.0 >= min_time_step * 0.999);
                }
                other => panic!("expected a stall, got {other:?}"),
            }
            assert_eq!(x[0], 0.0);
        }
    }

    #[test]
    fn converges_quadratically_and_a_zero_step_limit_blocks_instead_of_accepting_nothing() {
        let mut sys =
            Cubic { pattern: Pattern::new(1, [(0, 0)]), limit: 1.0, evaluations: 0.into(), cleared: 0.into() };
        let mut newton = Newton::new(&sys);
        let mut x = [3.0];
        let report = newton.solve(&sys, &mut x, &NewtonSettings::default()).unwrap();
        assert!((x[0] - 2.0).abs() < 1e-12);
        // Every iteration's first trial went into the Jacobian cleared beside
        // its solve (a stale one would have tripped the system's assertion).
        assert_eq!(sys.cleared.get(), report.iterations);
        // Quadratic convergence: each residual ≲ C × the previous squared.
        let h = &report.history;
        let tail = &h[h.len() - 3..];
        assert!(tail[2] < 10.0 * tail[1] * tail[1], "not quadratic: {h:?}");
        // A step limit of exactly 0 used to be "accepted" by the merit test
        // and drove the pseudo-time step to 0 (a non-finite matrix).
        sys.limit = 0.0;
        let mut x = [3.0];
        let r = newton.solve(&sys, &mut x, &NewtonSettings::default());
        assert!(matches!(r, Err(NewtonError::Blocked { iteration: 1, .. })), "{r:?}");
        assert_eq!(x[0], 3.0, "a blocked solve keeps the last accepted iterate");
    }

    #[test]
    fn a_primed_start_is_reused_only_from_the_same_point() {
        let sys = Cubic { pattern: Pattern::new(1, [(0, 0)]), limit: 1.0, evaluations: 0.into(), cleared: 0.into() };
        let mut newton = Newton::new(&sys);
        let settings = NewtonSettings::default();
        let (mut plain, mut primed, mut other) = ([3.0], [3.0], [3.0]);
        newton.solve(&sys, &mut plain, &settings).unwrap();
        let unprimed = sys.evaluations.replace(0);
        assert_eq!(newton.prime(&sys, &primed), 19.0);
        newton.solve(&sys, &mut primed, &settings).unwrap();
        assert_eq!(sys.evaluations.replace(0), unprimed, "the priming evaluation is the solve's first");
        assert_eq!(primed, plain);
        // Primed elsewhere: the solve evaluates its own start.
        newton.prime(&sys, &[2.5]);
        newton.solve(&sys, &mut other, &settings).unwrap();
        assert_eq!(sys.evaluations.get(), unprimed + 1);
        assert_eq!(other, plain);
    }

    #[test]
    fn the_jacobian_at_a_solution_is_reused_only_there_and_gives_the_same_solve() {
        let sys = Cubic { pattern: Pattern::new(1, [(0, 0)]), limit: 1.0, evaluations: 0.into(), cleared: 0.into() };
        let mut newton = Newton::new(&sys);
        let mut x = [3.0];
        newton.solve(&sys, &mut x, &NewtonSettings::default()).unwrap();
        let (mut fresh, mut reused) = ([1.0], [1.0]);
        let before = sys.evaluations.get();
        newton.solve_at_solution(&sys, &x, &mut reused).unwrap();
        assert_eq!(sys.evaluations.get(), before, "J at the solution is the solve's last evaluation");
        newton.solve_linearised(&sys, &x, &mut fresh).unwrap();
        assert_eq!(sys.evaluations.get(), before + 1);
        assert_eq!(reused, fresh, "bitwise the solve with a new evaluation");
        assert_eq!(newton.solver_at(&x).1, None, "a linearised solve leaves no solution behind");
        // Elsewhere, or once used, it evaluates.
        newton.solve(&sys, &mut x, &NewtonSettings::default()).unwrap();
        assert_eq!(newton.solver_at(&x).1, Some([3.0 * x[0] * x[0]].as_slice()));
        newton.solve_at_solution(&sys, &[2.5], &mut reused).unwrap();
        assert_eq!(sys.evaluations.get(), before + 3);
        newton.solve_at_solution(&sys, &x, &mut reused).unwrap();
        assert_eq!(sys.evaluations.get(), before + 4);
    }

    /// Nocedal & Wright's Example 15.4, the Maratos effect: minimise
    /// Π = 2(x₁² + x₂² − 1) − x₁ on the unit circle c = x₁² + x₂² − 1 = 0
    /// (solution (1, 0), λ = 3/2). Unknowns (x₁, x₂, λ), F = (∇Π − λ∇c, −c).
    struct Maratos {
        pattern: Pattern,
        /// Pseudo-time relaxation weight w of the multiplier's row.
        relax: f64,
    }

    impl Maratos {
        fn new(relax: f64) -> Self {
            Self { pattern: Pattern::new(3, (0..3).flat_map(|r| (0..3).map(move |c| (r, c)))), relax }
        }
        fn residual(z: &[f64]) -> [f64; 3] {
            let c = z[0] * z[0] + z[1] * z[1] - 1.0;
            [4.0 * z[0] - 1.0 - 2.0 * z[2] * z[0], 4.0 * z[1] - 2.0 * z[2] * z[1], -c]
        }
        fn jacobian(z: &[f64]) -> nalgebra::Matrix3<f64> {
            let h = 4.0 - 2.0 * z[2];
            nalgebra::Matrix3::new(h, 0.0, -2.0 * z[0], 0.0, h, -2.0 * z[1], -2.0 * z[0], -2.0 * z[1], 0.0)
        }
        fn potential(z: &[f64]) -> f64 {
            2.0 * (z[0] * z[0] + z[1] * z[1] - 1.0) - z[0]
        }
    }

    impl System for Maratos {
        fn pattern(&self) -> &Pattern {
            &self.pattern
        }
        fn evaluate(&self, x: &[f64], f: &mut [f64], jac: Option<&mut [f64]>) -> Result<Eval, InvalidState> {
            f.copy_from_slice(&Self::residual(x));
            if let Some(j) = jac {
                let m = Self::jacobian(x);
                for r in 0..3 {
                    for c in 0..3 {
                        j[self.pattern.slot(r, c)] = m[(r, c)];
                    }
                }
            }
            Ok(Eval { round_off: 0.0, stall_floor: 0.0, potential: Some(Self::potential(x)) })
        }
        fn multipliers(&self) -> &[usize] {
            &[2]
        }
        fn multiplier_metric(&self) -> f64 {
            self.relax
        }
        fn residual_norm(&self, f: &[f64]) -> f64 {
            l2(f)
        }
        fn add_metric(&self, jac: &mut [f64], scale: f64) {
            jac[self.pattern.slot(0, 0)] += scale;
            jac[self.pattern.slot(1, 1)] += scale;
            jac[self.pattern.slot(2, 2)] -= scale * self.relax;
        }
    }

    #[test]
    fn a_step_the_constraint_curvature_blocks_is_taken_with_its_second_order_correction() {
        let sys = Maratos::new(0.0);
        // On the circle at θ = 1.5 with the optimal multiplier, Newton's full
        // step raises the ℓ1 merit (μ = 2|λ⁺| + 1) and barely lowers ‖F‖:
        // both acceptance tests reject it.
        let z0 = [1.5f64.cos(), 1.5f64.sin(), 1.5];
        let lu = Maratos::jacobian(&z0).lu();
        let f0 = nalgebra::Vector3::from(Maratos::residual(&z0));
        let step = lu.solve(&-f0).unwrap();
        let z1: Vec<f64> = z0.iter().zip(step.iter()).map(|(z, d)| z + d).collect();
        let f1 = Maratos::residual(&z1);
        let mu = 2.0 * z1[2].abs() + 1.0;
        let merit = |z: &[f64], f: &[f64; 3]| Maratos::potential(z) + mu * f[2].abs();
        assert!(merit(&z1, &f1) > merit(&z0, &Maratos::residual(&z0)) + 1.0);
        assert!(l2(&f1) > 0.99 * f0.norm());
        // The correction J s = −(0, 0, F_c(z1)) with the same matrix.
        let soc = lu.solve(&nalgebra::Vector3::new(0.0, 0.0, -f1[2])).unwrap();
        let z2: Vec<f64> = z1.iter().zip(soc.iter()).map(|(z, s)| z + s).collect();
        assert!(l2(&Maratos::residual(&z2)) < 0.5 * f0.norm());

        let mut newton = Newton::new(&sys);
        let one = NewtonSettings { max_iterations: 1, tolerance: 1e-300, ..NewtonSettings::default() };
        let mut z = z0.to_vec();
        assert!(newton.solve(&sys, &mut z, &one).is_err());
        for (a, b) in z.iter().zip(&z2) {
            assert!((a - b).abs() < 1e-14, "first iterate {z:?}, corrected full step {z2:?}");
        }
        // And on to the solution, quadratically.
        let report = newton.solve(&sys, &mut z, &NewtonSettings::default()).unwrap();
        assert!((z[0] - 1.0).abs() < 1e-10 && z[1].abs() < 1e-10 && (z[2] - 1.5).abs() < 1e-10, "{z:?}");
        assert!(report.iterations <= 6, "{report:?}");
    }

    #[test]
    fn a_pseudo_time_correction_solves_the_exact_constraint_rows() {
        // In a pseudo-time step the factored matrix relaxes the constraint
        // row by −w/Δt; the correction must still satisfy the exact row,
        // −∇c·s = −F_c(x + αδ), with (H + M/Δt) s_x − ∇c s_λ = 0.
        let sys = Maratos::new(1.0);
        let (dt, alpha) = (0.5, 0.75);
        let z0 = [1.5f64.cos(), 1.5f64.sin(), 1.5];
        let mut newton = Newton::new(&sys);
        let mut mat = vec![0.0; sys.pattern.nnz()];
        sys.evaluate(&z0, &mut newton.f, Some(&mut mat)).unwrap();
        sys.add_metric(&mut mat, 1.0 / dt);
        newton.lu.factor(&mat).unwrap();
        newton.dx = newton.f.iter().map(|f| -f).collect();
        newton.lu.solve(&mut newton.dx).unwrap();
        let trial: Vec<f64> = z0.iter().zip(&newton.dx).map(|(z, d)| z + alpha * d).collect();
        let f_c = Maratos::residual(&trial)[2];
        newton.f_trial = Maratos::residual(&trial).to_vec();
        newton.corrected_trial(&sys, &z0, alpha, dt).expect("the corrected trial evaluates");
        let s: Vec<f64> = newton.soc.iter().zip(&newton.dx).map(|(c, d)| c - alpha * d).collect();
        let mut exact = Maratos::jacobian(&z0);
        exact[(0, 0)] += 1.0 / dt;
        exact[(1, 1)] += 1.0 / dt;
        let lhs = exact * nalgebra::Vector3::from_column_slice(&s);
        assert!(f_c.abs() > 1e-3, "the trial must violate the constraint ({f_c})");
        assert!(lhs[0].abs() < 1e-12 && lhs[1].abs() < 1e-12, "{lhs:?}");
        assert!((lhs[2] + f_c).abs() < 1e-12 * f_c.abs().max(1.0), "exact row {} against {}", lhs[2], -f_c);
        // The relaxed rows alone would leave part of the violation.
        let mut relaxed = vec![0.0, 0.0, -f_c];
        newton.lu.solve(&mut relaxed).unwrap();
        let partial = (exact * nalgebra::Vector3::from_column_slice(&relaxed))[2];
        assert!((partial + f_c).abs() > 1e-3 * f_c.abs(), "{partial} against {}", -f_c);
    }

    #[test]
    fn an_exact_constraint_step_solves_the_unrelaxed_rows_and_descends_the_merit() {
        // Off the circle (|z| = 1.1, the constraint violated) a pseudo-time
        // step with exact constraint rows must solve (J + M/Δt) δ = −F with
        // the row of c unrelaxed — the linearised violation removed in one
        // step — which the relaxed rows' step does not; and the first
        // iterate of a solve with `exact_constraints` is that step (or a
        // fraction of it) and lowers the ℓ1 merit.
        let sys = Maratos::new(1.0);
        let dt = 0.05;
        let z0 = [1.1 * 0.7f64.cos(), 1.1 * 0.7f64.sin(), 0.5];
        let f0 = Maratos::residual(&z0);
        let mut exact = Maratos::jacobian(&z0);
        exact[(0, 0)] += 1.0 / dt;
        exact[(1, 1)] += 1.0 / dt;
        let step = exact.lu().solve(&-nalgebra::Vector3::from(f0)).unwrap();
        let mut newton = Newton::new(&sys);
        let mut mat = vec![0.0; sys.pattern.nnz()];
        sys.evaluate(&z0, &mut newton.f, Some(&mut mat)).unwrap();
        sys.add_metric(&mut mat, 1.0 / dt);
        newton.lu.factor(&mat).unwrap();
        let mut relaxed: Vec<f64> = f0.iter().map(|f| -f).collect();
        newton.lu.solve(&mut relaxed).unwrap();
        let mut unrelaxed = relaxed.clone();
        unrelax(&mut newton.lu, &sys, dt, &mut unrelaxed).unwrap();
        for (a, b) in unrelaxed.iter().zip(step.iter()) {
            assert!((a - b).abs() < 1e-12, "{unrelaxed:?} against {step:?}");
        }
        let row = |d: &[f64]| (exact * nalgebra::Vector3::from_column_slice(d))[2];
        assert!((row(&unrelaxed) + f0[2]).abs() < 1e-12, "exact row {} against {}", row(&unrelaxed), -f0[2]);
        assert!((row(&relaxed) + f0[2]).abs() > 1e-2 * f0[2].abs(), "the relaxed step removes the violation too");
        // One iteration of a solve at that Δt.
        let settings = NewtonSettings {
            exact_constraints: true,
            initial_time_step: dt,
            max_iterations: 1,
            tolerance: 1e-300,
            ..NewtonSettings::default()
        };
        let mut z = z0.to_vec();
        assert!(newton.solve(&sys, &mut z, &settings).is_err());
        let moved: Vec<f64> = z.iter().zip(&z0).map(|(a, b)| a - b).collect();
        let alpha = moved[0] / step[0];
        assert!(alpha > 0.0 && alpha <= 1.0 + 1e-12, "α = {alpha}");
        for (m, d) in moved.iter().zip(step.iter()) {
            assert!((m - alpha * d).abs() < 1e-12, "{moved:?} is not α·{step:?}");
        }
        let mu = 2.0 * (z0[2] + step[2]).abs() + 1.0;
        let merit = |z: &[f64]| Maratos::potential(z) + mu * Maratos::residual(z)[2].abs();
        assert!(merit(&z) < merit(&z0), "merit {} not below {}", merit(&z), merit(&z0));
    }

    /// A semismooth two-cycle: minimise Π(u) + w²/2 subject to w = 0
    /// (unknowns u, w and the multiplier λ), with Π′ = F continuous and
    /// piecewise linear — slope 1 up to u = 0.9, 40 up to 0.95 (the root
    /// u* = 0.9025 on this steep face, a stiff transition), 2 beyond.
    /// Newton from u = 0 jumps to 1 (Π drops by 0.35: the merit accepts
    /// it while |F| doubles) and from 1 back to 0 (|F| halves: the
    /// residual accepts it while Π rises back).
    struct Kink(Pattern);

    impl Kink {
        fn force(u: f64) -> (f64, f64, f64) {
            // (F, F′, Π) on the three faces.
            if u <= 0.9 {
                (u - 1.0, 1.0, u * u / 2.0 - u)
            } else if u <= 0.95 {
                let v = u - 0.9;
                (40.0 * v - 0.1, 40.0, -0.495 - 0.1 * v + 20.0 * v * v)
            } else {
                (2.0 * u, 2.0, -0.45 + u * u - 0.9025)
            }
        }
    }

    impl System for Kink {
        fn pattern(&self) -> &Pattern {
            &self.0
        }
        fn evaluate(&self, x: &[f64], f: &mut [f64], jac: Option<&mut [f64]>) -> Result<Eval, InvalidState> {
            let (force, stiffness, potential) = Self::force(x[0]);
            f.copy_from_slice(&[force, x[1] - x[2], -x[1]]);
            if let Some(j) = jac {
                for (r, c, v) in [(0, 0, stiffness), (1, 1, 1.0), (1, 2, -1.0), (2, 1, -1.0)] {
                    j[self.0.slot(r, c)] = v;
                }
            }
            Ok(Eval { round_off: 0.0, stall_floor: 0.0, potential: Some(potential + x[1] * x[1] / 2.0) })
        }
        fn multipliers(&self) -> &[usize] {
            &[2]
        }
        fn residual_norm(&self, f: &[f64]) -> f64 {
            f.iter().fold(0.0, |m, v| m.max(v.abs()))
        }
        fn add_metric(&self, jac: &mut [f64], scale: f64) {
            jac[self.0.slot(0, 0)] += scale;
            jac[self.0.slot(1, 1)] += scale;
        }
    }

    #[test]
    fn the_filters_memory_breaks_a_semismooth_two_cycle() {
        let sys = Kink(Pattern::new(3, [(0, 0), (1, 1), (1, 2), (2, 1)]));
        // The faces' potentials join continuously (Π is C¹).
        for u in [0.9, 0.95] {
            let (lo, hi) = (Kink::force(u).2, Kink::force(u + 1e-12).2);
            assert!((lo - hi).abs() < 1e-11, "Π jumps at {u}: {lo} / {hi}");
        }
        let settings = NewtonSettings { max_iterations: 100, ..NewtonSettings::default() };
        let mut x = [0.0; 3];
        let r = Newton::new(&sys).solve(&sys, &mut x, &settings);
        assert!(matches!(r, Err(NewtonError::MaximumIterations { .. })), "{r:?}");
        assert!(x[0] == 0.0 || x[0] == 1.0, "the cycle left its two iterates: u = {}", x[0]);
        let mut x = [0.0; 3];
        let r = Newton::new(&sys).solve(&sys, &mut x, &NewtonSettings { remember: true, ..settings });
        let report = r.expect("with the memory the cycle is refused");
        println!("converged in {} iterations: u = {}", report.iterations, x[0]);
        assert!((x[0] - 0.9025).abs() < 1e-12 && x[1] == 0.0 && x[2] == 0.0, "{x:?}");
    }
}
