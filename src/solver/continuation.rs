//! Continuation in one parameter (Bo, θw, Ṽ or log ε) with fold detection.
//!
//! **Pseudo-arclength** ([`Continuation::arclength_to`]): the branch (x(s), t(s)) is
//! followed in the arclength s of the weighted norm
//! ‖(δx, δt)‖² = (1/n) Σ_geometric δx_i² + δt². From a point with unit tangent
//! (ẋ, ṫ), the predictor (x + Δs ẋ, t + Δs ṫ) is corrected by Newton on the
//! bordered system
//!
//! F(x, t) = 0,   ⟨ẋ, x − x₀⟩ + ṫ (t − t₀) − Δs = 0,
//!
//! which stays regular at a turning point. The tangent solves
//! [[J, F_t], [ẋ_prevᵀ, ṫ_prev]] (ẋ, ṫ) = (0, 1), normalised, so its
//! orientation is carried along. A sign change of ṫ (dt/ds) is a fold: the
//! branch turns back and no state of it exists beyond t*. t* is bracketed by
//! bisection in Δs and read off the parabola matching the slopes ṫ at both
//! ends of the final bracket. When the predictor reaches the target, a plain
//! Newton solve at the target value finishes the path (the fast path when
//! the branch is nearly straight).
//!
//! **Natural parameter** ([`Continuation::natural_path`]): steps in t with the tangent
//! predictor x + Δt ẋ, ẋ = −J⁻¹ F_t, adaptive step length (grown after easy
//! steps, shrunk after hard ones, halved and retried on failure), landing
//! exactly on every requested value.
//!
//! **Membrane paths** ([`Continuation::natural_path`] on encapsulated caps)
//! step with regularisations above the model's — relaxation smoothing
//! ε = `path_smoothing`, pinning η = `path_pinning` — and at every stop
//! lower them to the model's values: natural
//! continuation in log ε (then log η) with adaptive stage factors, a
//! gradient-flow retry per stage, and pseudo-arclength in log ε (log η)
//! where the stages stall. Reported states are those of the model's ε and η; the
//! path's are starting points only. A path step that still cannot pass, or
//! a lowering that stops, is retried (at most [`PERTURBATIONS`] times per
//! path) with the path η perturbed: twice at 1e-9 relative (at folded
//! contact states the outcome depends on the iterates' last digits), then
//! tripled (another path to the same stops, where a fold's Newton basin
//! along the path has shrunk below the smallest step).
//!
//! **Contact candidates** are fixed inside one Newton solve. When the step
//! limit of the fixed set (not a collision) blocks a step
//! ([`NewtonError::Blocked`]), the candidates are rebuilt around the
//! current iterate and the solve resumes; every predictor is cut by the
//! collision check.
//!
//! Reference: Keller, in *Applications of Bifurcation Theory* (1977);
//! Allgower & Georg, *Introduction to Numerical Continuation Methods* (2003), ch. 2.

use super::newton::{Eval, Newton, NewtonError, NewtonSettings, Report, System};
use crate::assembly::{Caps, InvalidState, Model, Parameter, Physics};
use crate::config::Num;
use crate::linalg::{Pattern, Structure};
use std::cell::RefCell;

static VERBOSE: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Log every continuation step to stderr (`floatdrop --verbose`).
pub fn set_verbose(on: bool) {
    VERBOSE.store(on, std::sync::atomic::Ordering::Relaxed);
}

/// Print `msg` when verbose.
pub(crate) fn log(msg: impl FnOnce() -> String) {
    if VERBOSE.load(std::sync::atomic::Ordering::Relaxed) {
        eprintln!("{}", msg());
    }
}

/// Settings of a continuation run.
#[derive(Clone, Debug, PartialEq)]
pub struct ContinuationSettings {
    /// Newton settings of every corrector.
    pub newton: NewtonSettings,
    /// Limit on continuation steps.
    pub max_steps: usize,
    /// Smallest step (in the parameter) before giving up.
    pub min_step: f64,
    /// Initial step of the natural-parameter path.
    pub initial_step: f64,
    /// Largest step of the natural-parameter path.
    pub max_step: f64,
    /// Tolerance on the critical parameter of a fold.
    pub fold_tolerance: f64,
    /// Relaxation smoothing ε of a membrane path between its stops; at
    /// each stop the state is sharpened to the model's ε.
    pub path_smoothing: f64,
    /// Smallest pinning η of the membrane caps along a path; at each stop
    /// it is lowered back to the model's η (as the smoothing is).
    pub path_pinning: f64,
    /// Step below which a failed step is retried by a long gradient flow.
    pub rescue_step: f64,
    /// Iteration limit of that gradient flow.
    pub rescue_iterations: usize,
    /// Largest factor of a lowering stage from a state with contact pairs
    /// near (tenfold away from contact), where a fold's pairs reconfigure
    /// at every stage, chaotically in the last digits: fewer stages, fewer
    /// reconfigurations. A stage above tenfold gives up at its first
    /// refused step with Δt ≤ 10, and the lowering goes on in tenfold
    /// stages from the model and state it started from (where no fold is
    /// in play a big stage often stalls, and tenfold ones take 8–9
    /// iterations each). Eighteenth session, forty benchmark contact draws
    /// at N = 200, 1000 against 10: median 544 → 197 Newton iterations, and
    /// 30 of the 40 draws end on one state, the lowest-energy one most of
    /// them reach, where tenfold stages scatter.
    pub contact_stage_factor: f64,
    /// At a folded contact state (pairs pressed within d̂), one final stage
    /// from the last big stage's value to the model's ε and η at once: a
    /// big stage that would leave less than a tenfold one lands on the
    /// model's ε (1e-6 → 1e-10, not 1e-6 → 1e-9 → 1e-10), and the last
    /// stage, unless it is the first (where the fold forms), lowers η with
    /// ε (not in a solve of its own). Each solve restarts its pseudo-time
    /// from a step cut at the fold. Twenty-eighth session, forty benchmark
    /// contact draws at N = 200: median 206 → 180 Newton iterations, mean
    /// 217 → 197; `false` lowers as before (the tests compare).
    pub joint_final_stage: bool,
    /// Fewest pseudo-arclength steps of [`Continuation::arclength_to`]
    /// between its start and its target: no step changes the parameter
    /// by more than 1/`arclength_steps` of that range. 1 lets the first
    /// predictor aim at the target (the cheap route, which a reference
    /// solve retries with more steps where it ends on a saddle).
    pub arclength_steps: usize,
    /// Follow a membrane path through a fold of its branch in the drop
    /// volume, where the film snaps through, and past a point where it
    /// stalls for good ([`Continuation::snap_through`]); `false` ends the
    /// path there with [`ContinuationError::Fold`] or
    /// [`ContinuationError::Failed`].
    pub snap_through: bool,
}

impl Default for ContinuationSettings {
    fn default() -> Self {
        Self {
            newton: NewtonSettings::default(),
            max_steps: 400,
            min_step: 1e-7,
            initial_step: 0.05,
            max_step: 0.1,
            fold_tolerance: 1e-6,
            path_smoothing: 1e-3,
            path_pinning: 1e-5,
            rescue_step: 1e-3,
            rescue_iterations: 400,
            contact_stage_factor: 1000.0,
            joint_final_stage: true,
            arclength_steps: 1,
            snap_through: true,
        }
    }
}

/// Effort spent on a continuation.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Stats {
    /// Accepted continuation steps.
    pub steps: usize,
    /// Newton iterations over all correctors (failed ones included).
    pub newton_iterations: usize,
    /// Rejected steps.
    pub rejected: usize,
    /// Failures retried with the path pinning perturbed ([`PERTURBATIONS`]).
    pub retries: usize,
    /// Of `newton_iterations`, those on the coarser meshes of a two-level
    /// evaporation path ([`crate::evaporation`]).
    pub coarse_newton_iterations: usize,
    /// Two-level paths that failed and handed their remaining states to
    /// the single-level path.
    pub fallbacks: usize,
    /// Big lowering stages retried after stalling at a pressed fold
    /// (`Continuation::lower`).
    pub stage_retries: usize,
    /// Lowerings of a stop run again because it stayed a saddle
    /// (`Continuation::relower_saddle`).
    pub saddle_retries: usize,
    /// The folds the path passed by a snap-through, in order (a record of
    /// the path, not an effort: [`Stats::effort`] leaves it out).
    pub snaps: Vec<SnapThrough>,
    /// Rescues that converged only with the line-search filter's memory
    /// ([`NewtonSettings::remember`]).
    pub memory_rescues: usize,
    /// Lowerings whose branch turned back in ε and went on from a minimum
    /// beyond (`Continuation::lower`; the regularisation's fold, not the
    /// film's: no snap-through of the path).
    pub smoothing_jumps: usize,
    /// Landings beyond a fold (the film's in Ṽ or a lowering's in ε) that
    /// converged on a saddle and went on from the minimum its exit reached
    /// (`Continuation::land_beyond`).
    pub saddle_landings: usize,
}

impl Stats {
    fn count(&mut self, r: &Result<Report, NewtonError>) {
        self.newton_iterations += match r {
            Ok(rep) => rep.iterations,
            Err(NewtonError::MaximumIterations { iterations, .. }) => *iterations,
            Err(NewtonError::Stalled { iteration, .. } | NewtonError::Blocked { iteration, .. }) => *iteration,
            Err(_) => 1,
        };
    }

    /// Add another run's effort.
    pub fn absorb(&mut self, other: &Stats) {
        self.steps += other.steps;
        self.newton_iterations += other.newton_iterations;
        self.rejected += other.rejected;
        self.retries += other.retries;
        self.coarse_newton_iterations += other.coarse_newton_iterations;
        self.fallbacks += other.fallbacks;
        self.stage_retries += other.stage_retries;
        self.memory_rescues += other.memory_rescues;
        self.saddle_retries += other.saddle_retries;
        self.smoothing_jumps += other.smoothing_jumps;
        self.saddle_landings += other.saddle_landings;
        self.snaps.extend_from_slice(&other.snaps);
    }

    /// The effort alone, without the record of a path's snap-throughs: for
    /// the effort of an attempt whose states are not reported (a failed
    /// two-level path, an earlier round).
    pub fn effort(&self) -> Stats {
        Stats { snaps: Vec::new(), ..self.clone() }
    }
}

/// Where a membrane path could not go on along its branch in the drop
/// volume and went on from a landing beyond ([`Continuation::snap_through`]).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SnapThrough {
    /// Ṽ where the branch ended: a fold's Ṽ*, or where the path stalled.
    pub at: f64,
    /// Ṽ of the landing (a minimum).
    pub landed: f64,
    /// Why the branch ended there.
    pub cause: BranchEnd,
}

/// Why a path's branch ended ([`SnapThrough`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BranchEnd {
    /// Pseudo-arclength found the branch turning back: no state of it lies
    /// beyond, and the film snaps through to another.
    Fold,
    /// Every step beyond failed, pseudo-arclength and the retries too: a
    /// fold the probe did not resolve (the systematic stalls examined were
    /// turning points, docs/method.md §5) or a stall of the solver.
    Stall,
}

impl BranchEnd {
    /// Its name in outputs (`fold`, `stall`; also its serialised form).
    pub fn name(self) -> &'static str {
        match self {
            BranchEnd::Fold => "fold",
            BranchEnd::Stall => "stall",
        }
    }
}

/// Distances in Ṽ beyond a fold at which a snap-through lands, tried in
/// turn ([`Continuation::snap_through`]): just beyond, the projected flow
/// creeps through the fold's ghost (at 1e-3 and 2.6e-3 a soft-film fold
/// took more than 3000 iterations, 327 at 5e-3, 33 at 0.01, 78 at 0.03).
pub const SNAP_JUMPS: [f64; 2] = [0.01, 0.03];

/// First pseudo-time steps of a snap-through's flow, in units of the
/// rescue's ([`NewtonSettings::fallback_time_step`]), tried in turn at each
/// landing ([`SNAP_JUMPS`]): at a pressed fold (24 pairs within d̂) the flow
/// from Δt = 1 jams at both landings (every step cut by the collision
/// check and Δt with it), from 0.01 it reaches a minimum 0.03 beyond.
pub const SNAP_TIME_STEPS: [f64; 2] = [1.0, 0.01];

/// Decades of ε beyond a fold of a lowering's branch in log ε at which its
/// state is relaxed to a minimum, tried in turn (`Continuation::lower`):
/// the regularisation's homotopy, not the film's path, turns back there.
pub const SMOOTHING_JUMPS: [f64; 3] = [0.1, 0.3, 1.0];

/// Why a continuation ended short of its target.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ContinuationError {
    /// The branch folds back: no state beyond `critical`.
    #[error("the branch of equilibria folds back at {parameter} = {critical:.6}")]
    Fold {
        /// Continuation parameter.
        parameter: Parameter,
        /// Its critical (turning-point) value.
        critical: f64,
    },
    /// The steps became too small.
    #[error("continuation in {parameter} stopped at {} (target {}): {source}", Num(*reached), Num(*target))]
    Failed {
        /// Continuation parameter.
        parameter: Parameter,
        /// Last value reached with a converged state.
        reached: f64,
        /// Value aimed at.
        target: f64,
        /// The last corrector's failure.
        source: NewtonError,
    },
    /// Every step converged, but the steps allowed ran out short of the target.
    #[error("continuation in {parameter} ran out of its {steps} steps at {} (target {})", Num(*reached), Num(*target))]
    Steps {
        /// Continuation parameter.
        parameter: Parameter,
        /// Last value reached with a converged state.
        reached: f64,
        /// Value aimed at.
        target: f64,
        /// Steps allowed (`ContinuationSettings::max_steps`).
        steps: usize,
    },
    /// A stop was reached with the path's regularisation, but it could not
    /// be lowered there to the model's.
    #[error(
        "at {parameter} = {} the {regularisation} could be lowered only to {reached:.2e} (wanted {target:.0e}): {source}",
        Num(*at)
    )]
    Sharpen {
        /// Continuation parameter.
        parameter: Parameter,
        /// The stop.
        at: f64,
        /// Which regularisation: "relaxation smoothing ε" or "pinning η".
        regularisation: &'static str,
        /// Smallest value with a converged state.
        reached: f64,
        /// The model's value.
        target: f64,
        /// The last stage's failure.
        source: NewtonError,
    },
    /// No state of the path found whose side-view silhouette has the
    /// requested volume ([`crate::evaporation::evaporate_to_silhouettes`]).
    #[error(
        "no state found whose side-view silhouette has V_sil/V0 = {}: after {rounds} paths the nearest, at Ṽ = {}, has {}",
        Num(*target),
        Num(*volume_ratio),
        Num(*silhouette)
    )]
    Silhouette {
        /// The requested silhouette volume ratio.
        target: f64,
        /// Ṽ of the last state tried.
        volume_ratio: f64,
        /// Its silhouette volume ratio.
        silhouette: f64,
        /// Paths run.
        rounds: usize,
    },
    /// A contact path cannot start: its start state already crosses.
    #[error(
        "the reference state is not admissible ({curve_a} crosses {curve_b} at r = {r:.4}, z = {z:.4}): \
         a contact path needs an intersection-free start (contact = false follows the source paper's model from it)"
    )]
    CrossingStart {
        /// First curve's name.
        curve_a: &'static str,
        /// Second curve's name.
        curve_b: &'static str,
        /// Radius of the crossing.
        r: f64,
        /// Height of the crossing.
        z: f64,
    },
    /// The linearised system could not be solved for a tangent.
    #[error("no tangent at {parameter} = {}: {source}", Num(*at))]
    Tangent {
        /// Continuation parameter.
        parameter: Parameter,
        /// Where.
        at: f64,
        /// Why.
        source: NewtonError,
    },
}

impl System for Model {
    fn pattern(&self) -> &Pattern {
        Model::pattern(self)
    }
    fn step_limit(&self, x: &[f64], dx: &[f64]) -> f64 {
        self.contact_step_limit(x, dx)
    }
    fn structure(&self) -> Option<Structure> {
        Some(Model::structure(self))
    }
    fn evaluate(&self, x: &[f64], f: &mut [f64], jac: Option<&mut [f64]>) -> Result<Eval, InvalidState> {
        Model::evaluate(self, x, f, jac).map(|e| Eval {
            round_off: e.round_off,
            stall_floor: e.stall_floor,
            potential: Some(e.potential),
        })
    }
    fn evaluate_cleared(&self, x: &[f64], f: &mut [f64], jac: &mut [f64]) -> Result<Eval, InvalidState> {
        Model::evaluate_cleared(self, x, f, jac).map(|e| Eval {
            round_off: e.round_off,
            stall_floor: e.stall_floor,
            potential: Some(e.potential),
        })
    }
    fn multipliers(&self) -> &[usize] {
        Model::multipliers(self)
    }
    fn multiplier_metric(&self) -> f64 {
        crate::assembly::MULTIPLIER_METRIC
    }
    fn residual_norm(&self, f: &[f64]) -> f64 {
        Model::residual_norm(self, f)
    }
    fn add_metric(&self, jac: &mut [f64], scale: f64) {
        Model::add_metric(self, jac, scale)
    }
}

/// The factor of the stage that retries a failed one from `value` towards
/// `to`: its square root, repeated while a stage of that factor would
/// still end on `to` as the failed one did (the same solve from the same
/// start again: seen six times at 600 iterations each at an 8 × 8 sweep's
/// point), until it falls below the pseudo-arclength switch's 1.1.
fn shorter_factor(factor: f64, value: f64, to: f64) -> f64 {
    let mut f = factor.sqrt();
    while f >= 1.1 && lands_on(value, f, to) {
        f = f.sqrt();
    }
    f
}

/// Whether a stage of `factor` from `value` ends on `to` itself (landing
/// there exactly rather than a rounding error above it).
fn lands_on(value: f64, factor: f64, to: f64) -> bool {
    value / factor < to * (1.0 + 1e-9)
}

/// x + α dx with α the contact step limit of `model`: a predictor must not
/// jump through a contact any more than a Newton step may.
fn contact_limited(model: &Model, x: &[f64], dx: &[f64]) -> Vec<f64> {
    let alpha = model.contact_step_limit(x, dx);
    x.iter().zip(dx).map(|(x, d)| x + alpha * d).collect()
}

/// How often a membrane path retries a failure (a stalled path step, a
/// lowering that stops) with its path pinning η multiplied by the next of
/// [`PERTURBATION_FACTORS`]. With contact, whether the lowering at a folded
/// state succeeds depends on the last digits of the iterates (five such
/// perturbations of the N = 200 benchmark path: 819–1676 Newton
/// iterations, and a sixth stopped at ε = 7.3e-6); a retry draws again.
/// The last retry takes another path: where a hairpin of a pressed fold
/// makes the path's Newton basin smaller than the smallest volume step
/// (docs/method.md §5, "A third retry"), last digits change nothing. The
/// path η only shapes the starting points: reported states are at the model's η.
pub const PERTURBATIONS: usize = PERTURBATION_FACTORS.len();

/// Factors of the path pinning η at the successive retries of a path.
pub const PERTURBATION_FACTORS: [f64; 3] = [1.0 + 1e-9, 1.0 + 1e-9, 3.0];

/// Newton iterations a natural-continuation step aims at (the step length
/// adapts by √(target / iterations)).
const TARGET_ITERATIONS: f64 = 16.0;

/// Residual to which an intermediate stage of a lowering away from contact
/// is solved ([`Continuation::lower`]).
const INTERMEDIATE_TOLERANCE: f64 = 1e-7;

/// Factor of a lowering stage ([`Continuation::lower`]) away from contact.
const STAGE_FACTOR: f64 = 10.0;

/// Smallest pseudo-time step of a lowering stage above tenfold before it is
/// given up (10⁻¹⁰ for the others): such a stage stops at its first
/// refused Newton step with Δt ≤ 10. Its failure is a stall of the merit
/// that neither smaller Δt nor a gradient flow mends, and tenfold stages
/// avoid it: giving up at Δt < 10⁻² instead spent 16 iterations on it at
/// a point where tenfold stages take 8–9 each (40 × 40 contact sweep at
/// N = 100: 425.0k against 419.9k iterations, 155 against 130 CPU-s).
const BIG_STAGE_MIN_TIME_STEP: f64 = 1.0;

/// Rounds of a saddle exit ([`Continuation::leave_saddle`]): each starts
/// from the previous round's best trial, which has fewer unstable modes
/// or lower potential, so the exit ends where no trial improves.
pub const SADDLE_ROUNDS: usize = 8;

/// Factors of the path pinning η with which a stop that stays a saddle
/// after its exit is lowered again (`Continuation::relower_saddle`): two
/// draws of the last digits, then another path (as [`PERTURBATION_FACTORS`]).
pub const SADDLE_RETRY_FACTORS: [f64; 3] = [1.0 + 1e-9, 1.0 + 2e-9, 3.0];

/// Relative nudge of the target of a retried big lowering stage: it
/// changes the iterates in their last digits and nothing physical (the
/// next stage starts from the state at the nudged value).
const RETRY_NUDGE: f64 = 1e-9;

/// Whether a failed lowering stage got its residual below a tenth of the
/// residual at its start `good` (at the stage's target, held by `model`).
/// A big stage that stalls after such progress with contact pairs pressed
/// is in a fold's chaotic reconfiguration, one that stalls without either
/// in the round-off stall where no fold forms (docs/method.md §4,
/// "Retried thousandfold stages").
fn stage_progressed(model: &Model, good: &[f64], e: &NewtonError) -> bool {
    let reached = match e {
        NewtonError::Stalled { residual, .. }
        | NewtonError::MaximumIterations { residual, .. }
        | NewtonError::Blocked { residual, .. } => *residual,
        NewtonError::InvalidStart(_) | NewtonError::Linear(_) => return false,
    };
    let mut f = vec![0.0; good.len()];
    model.evaluate(good, &mut f, None).is_ok_and(|_| reached < 0.1 * model.residual_norm(&f))
}

/// A lowering ([`Continuation::lower`]) that stopped.
struct Stop {
    /// Why its last stage failed.
    source: NewtonError,
    /// The smallest value of the regularisation reached (the state's).
    reached: f64,
    /// Pseudo-arclength in the regularisation found its branch folding
    /// back: no state of this branch lies beyond.
    folds: bool,
}

/// The retries of one membrane path ([`PERTURBATIONS`]).
struct Retries {
    used: usize,
    /// The path pinning, perturbed by each retry.
    path_pinning: f64,
    final_pinning: f64,
}

impl Retries {
    /// Whether no retry is left (or none applies: the path pinning is the model's).
    fn exhausted(&self) -> bool {
        self.path_pinning <= self.final_pinning || self.used >= PERTURBATIONS
    }

    /// Leave out the round-off retries still left ([`PERTURBATION_FACTORS`]
    /// 1 + 1e-9): the next retry takes another path.
    fn skip_round_off(&mut self) {
        let round_off = PERTURBATION_FACTORS.iter().take_while(|&&f| f < 1.0 + 1e-6).count();
        self.used = self.used.max(round_off);
    }

    /// Perturb the path pinning of `model` for one more retry, counted in
    /// `stats`: the factor applied, `None` when none is left (or the path
    /// has no pinning above the model's).
    fn perturb(&mut self, model: &mut Model, stats: &mut Stats) -> Option<f64> {
        if self.exhausted() {
            return None;
        }
        let factor = PERTURBATION_FACTORS[self.used];
        self.used += 1;
        stats.retries += 1;
        self.path_pinning *= factor;
        model.set_pinning(self.path_pinning);
        Some(factor)
    }
}

/// A regularisation of membrane paths, lowered to the model's value at
/// every stop ([`Continuation::lower`]).
struct Regularisation {
    /// Name in messages.
    name: &'static str,
    /// Set its value in a model.
    set: fn(&mut Model, f64),
    /// Its logarithm as a continuation parameter, for pseudo-arclength where
    /// natural stages stall.
    arclength: Parameter,
}

/// The relaxation smoothing ε.
const SMOOTHING: Regularisation = Regularisation {
    name: "relaxation smoothing ε",
    set: |m, v| m.physics.smoothing = v,
    arclength: Parameter::LogSmoothing,
};

/// The pinning η of the caps.
const PINNING: Regularisation =
    Regularisation { name: "pinning η", set: |m, v| m.set_pinning(v), arclength: Parameter::LogPinning };

/// A second regularisation lowered to its target `to` together with the
/// last stage of a lowering at a folded contact state ([`Continuation::lower`]).
#[derive(Clone, Copy)]
struct Companion {
    reg: &'static Regularisation,
    /// Its current value in a model.
    get: fn(&Model) -> f64,
    to: f64,
}

/// The pinning η as the companion of the smoothing's lowering, lowered to `to`.
fn pinning_companion(to: f64) -> Option<Companion> {
    Some(Companion { reg: &PINNING, get: |m| m.pinning().unwrap_or(0.0), to })
}

/// Where η's own lowering starts: the path pinning `path`, or the model's
/// where ε's joint final stage has lowered η already.
fn pinning_left(model: &Model, path: f64) -> f64 {
    model.pinning().map_or(path, |v| v.min(path))
}

/// The bordered pattern of a model, built once per continuation.
struct Bordered {
    pattern: Pattern,
    map: Vec<usize>,
    /// Slots of the last column and the last row, (i, n) and (n, i) for i ≤ n.
    last_col: Vec<usize>,
    last_row: Vec<usize>,
}

impl Bordered {
    fn new(model: &Model) -> Self {
        let (pattern, map) = model.pattern().bordered();
        let n = pattern.dim() - 1;
        let last_col = (0..=n).map(|i| pattern.slot(i, n)).collect();
        let last_row = (0..=n).map(|i| pattern.slot(n, i)).collect();
        Self { pattern, map, last_col, last_row }
    }
}

/// The pseudo-arclength corrector system in y = (x, t).
struct ArcLength<'a> {
    model: &'a Model,
    param: Parameter,
    bordered: &'a Bordered,
    x0: &'a [f64],
    t0: f64,
    tx: &'a [f64],
    tt: f64,
    ds: f64,
    scratch: RefCell<(Vec<f64>, Vec<f64>)>,
}

impl ArcLength<'_> {
    fn physics(&self, t: f64) -> Physics {
        let mut ph = self.model.physics.clone();
        ph.set(self.param, t);
        ph
    }

    fn weight(&self) -> f64 {
        1.0 / self.model.layout.geometric_dim() as f64
    }
}

impl System for ArcLength<'_> {
    fn pattern(&self) -> &Pattern {
        &self.bordered.pattern
    }

    fn structure(&self) -> Option<Structure> {
        let mut s = self.model.structure();
        s.border.push(self.model.layout.dim());
        Some(s)
    }

    fn evaluate(&self, y: &[f64], f: &mut [f64], jac: Option<&mut [f64]>) -> Result<Eval, InvalidState> {
        let n = y.len() - 1;
        let t = y[n];
        let ph = self.physics(t);
        let (x, fx) = (&y[..n], &mut f[..n]);
        let mut s = self.scratch.borrow_mut();
        let (base, ft) = &mut *s;
        let want_jac = jac.is_some();
        let ev = self.model.evaluate_with(&ph, x, fx, want_jac.then_some(base.as_mut_slice()))?;
        let (round_off, stall_floor) = (ev.round_off, ev.stall_floor);
        let w = self.weight();
        let geo = self.model.layout.geometric_dim();
        let mut g = self.tt * (t - self.t0) - self.ds;
        for i in 0..geo {
            g += w * self.tx[i] * (x[i] - self.x0[i]);
        }
        f[n] = g;
        if let Some(jv) = jac {
            jv.fill(0.0);
            for (k, v) in base.iter().enumerate() {
                jv[self.bordered.map[k]] = *v;
            }
            self.model.parameter_derivative(&ph, self.param, x, ft);
            let b = self.bordered;
            for i in 0..n {
                jv[b.last_col[i]] = ft[i];
                jv[b.last_row[i]] = if i < geo { w * self.tx[i] } else { 0.0 };
            }
            jv[b.last_col[n]] = self.tt;
        }
        Ok(Eval { round_off, stall_floor, potential: None })
    }

    fn residual_norm(&self, f: &[f64]) -> f64 {
        let n = f.len() - 1;
        self.model.residual_norm(&f[..n]).max(f[n].abs())
    }

    fn step_limit(&self, y: &[f64], dy: &[f64]) -> f64 {
        let n = y.len() - 1;
        self.model.contact_step_limit(&y[..n], &dy[..n])
    }

    fn add_metric(&self, jac: &mut [f64], scale: f64) {
        let mut s = self.scratch.borrow_mut();
        let base = &mut s.0;
        base.fill(0.0);
        self.model.add_metric(base, scale);
        for (k, v) in base.iter().enumerate() {
            jac[self.bordered.map[k]] += v;
        }
    }
}

/// A point of a branch with its unit tangent.
#[derive(Clone)]
struct BranchPoint {
    x: Vec<f64>,
    t: f64,
    tx: Vec<f64>,
    tt: f64,
}

/// Continuation engine for one model shape: the bordered pattern and the
/// Newton solvers (with their symbolic analyses) are built once and reused
/// by every run.
pub struct Continuation {
    /// The bordered pattern, built on first use (as `aug`: a refresh of the
    /// contact candidates rebuilds the engine, ≈ 0.1 ms each time).
    bordered: std::cell::OnceCell<Bordered>,
    base: Newton,
    /// The pseudo-arclength solver, built on first use (most evaporation
    /// paths never need it).
    aug: Option<Newton>,
    /// Pattern version of the model the solvers were built for.
    version: u64,
    /// Settings.
    pub settings: ContinuationSettings,
    /// Effort spent so far.
    pub stats: Stats,
    /// The last point a pseudo-arclength run accepted (state, parameter),
    /// kept when the run fails so that a caller can go on from it.
    last_branch_point: Option<(Vec<f64>, f64)>,
}

impl Continuation {
    /// Engine for models shaped like `model`.
    pub fn new(model: &Model, settings: ContinuationSettings) -> Self {
        let base = Newton::new(model);
        Self {
            bordered: std::cell::OnceCell::new(),
            base,
            aug: None,
            version: model.pattern_version(),
            settings,
            stats: Stats::default(),
            last_branch_point: None,
        }
    }

    /// Rebuild the solvers when the model's pattern changed (contact candidates).
    fn sync(&mut self, model: &Model) {
        if model.pattern_version() != self.version {
            let settings = self.settings.clone();
            let stats = std::mem::take(&mut self.stats);
            let last = self.last_branch_point.take();
            *self = Self::new(model, settings);
            self.stats = stats;
            self.last_branch_point = last;
        }
    }

    /// Refresh the contact candidates of `model` at `x` and the solvers with
    /// them (a step is blocked). Not before every continuation step: along
    /// accepted iterates the step limit keeps every pair outside the
    /// candidates beyond d̂, and that refresh measured slower (two 12 × 12
    /// contact sweeps 181 → 155 CPU-s without it, 2 → 0 paths stopped).
    pub(crate) fn refresh(&mut self, model: &mut Model, x: &[f64]) {
        model.refresh_contact(x);
        self.sync(model);
    }

    /// Before iterating from a stored state (a retry, a rescue, a
    /// pseudo-arclength corrector, a tangent after a retry): refresh the
    /// candidates if they miss a pair within d̂ there — the refreshes of a
    /// failed solve follow iterates that moved away from it.
    fn restart(&mut self, model: &mut Model, x: &[f64]) {
        if !model.contact_covers(x) {
            self.refresh(model, x);
        }
    }

    /// ‖F(x)‖₂ of `model` (infinity where it cannot be evaluated).
    fn residual_l2(&self, model: &Model, x: &[f64]) -> f64 {
        let mut f = vec![0.0; x.len()];
        match model.evaluate(x, &mut f, None) {
            Ok(_) => f.iter().map(|v| v * v).sum::<f64>().sqrt(),
            Err(_) => f64::INFINITY,
        }
    }

    /// One Newton solve of `model` from `x` (in place).
    pub fn solve(&mut self, model: &mut Model, x: &mut [f64]) -> Result<Report, NewtonError> {
        let settings = self.settings.newton.clone();
        self.solve_with(model, x, &settings)
    }

    /// Newton solve of `model` from `x`, in place. Contact candidates are
    /// fixed during a Newton iteration and no step may bring a pair outside
    /// them within d̂; when such a pair, already within the search radius,
    /// blocks the iteration ([`NewtonError::Blocked`]) the candidates are
    /// rebuilt around the iterate and the iteration resumes from it. Effort
    /// is counted in the stats.
    fn solve_with(
        &mut self,
        model: &mut Model,
        x: &mut [f64],
        settings: &NewtonSettings,
    ) -> Result<Report, NewtonError> {
        const REFRESHES: usize = 50;
        let mut total = Report::default();
        for round in 0.. {
            let r = self.base.solve(&*model, x, settings);
            self.stats.count(&r);
            match r {
                Ok(rep) => {
                    total.iterations += rep.iterations;
                    total.residual = rep.residual;
                    total.history.extend(rep.history);
                    return Ok(total);
                }
                Err(NewtonError::Blocked { iteration, .. }) if round < REFRESHES => {
                    total.iterations += iteration;
                    log(|| format!("  contact candidates refreshed after {iteration} iterations"));
                    self.refresh(model, x);
                }
                Err(e) => return Err(e),
            }
        }
        unreachable!("the loop returns")
    }

    /// `base` turned into the long H¹ gradient flow of a rescue: it starts at
    /// the fallback pseudo-time step and may take `rescue_iterations`.
    fn rescue_settings(&self, base: &NewtonSettings) -> NewtonSettings {
        NewtonSettings {
            initial_time_step: base.fallback_time_step,
            max_iterations: self.settings.rescue_iterations,
            ..base.clone()
        }
    }

    /// The rescue of a failed solve: the long H¹ gradient flow of
    /// [`Self::rescue_settings`] from `start` (into `x`) and, should that
    /// fail too, once more from `start` with the line-search filter's
    /// memory ([`NewtonSettings::remember`]), which breaks the cycles
    /// between the faces of a kink that can keep semismooth Newton at a
    /// residual of 1e-7 for hundreds of iterations (an element at a
    /// crumpled–wrinkled transition near the triple line, where ε = 1e-10
    /// makes the relaxed energy all but a kink). Not on the first try: the
    /// memory also refuses some of the non-monotone steps by which a
    /// gradient flow leaves a fold (on in every rescue, it changed 99
    /// points of a 40 × 40 sweep, +19 % iterations over them), and a
    /// stalled flow, unlike a cycle, does not run out of iterations.
    fn rescue(
        &mut self,
        model: &mut Model,
        x: &mut [f64],
        start: &[f64],
        base: &NewtonSettings,
    ) -> Result<Report, NewtonError> {
        let rescue = self.rescue_settings(base);
        x.copy_from_slice(start);
        self.restart(model, x);
        log(|| format!("  rescue start: {}", model.worst_residual(x)));
        let first = self.solve_with(model, x, &rescue);
        let Err(e @ NewtonError::MaximumIterations { .. }) = first else { return first };
        log(|| format!("  rescue failed ({e}); once more with the filter's memory"));
        x.copy_from_slice(start);
        self.restart(model, x);
        let again = self.solve_with(model, x, &NewtonSettings { remember: true, ..rescue });
        log(|| format!("  rescue with memory: {:?}", again.as_ref().map(|r| r.iterations)));
        self.stats.memory_rescues += usize::from(again.is_ok());
        again
    }

    /// Unit tangent at a converged (x, t), oriented along (tx_prev, tt_prev).
    fn tangent(
        &mut self,
        model: &Model,
        param: Parameter,
        x: &[f64],
        t: f64,
        tx_prev: &[f64],
        tt_prev: f64,
    ) -> Result<(Vec<f64>, f64), NewtonError> {
        let n = x.len();
        let sys = ArcLength {
            model,
            param,
            bordered: self.bordered.get_or_init(|| Bordered::new(model)),
            x0: x,
            t0: t,
            tx: tx_prev,
            tt: tt_prev,
            ds: 0.0,
            scratch: RefCell::new((vec![0.0; model.pattern().nnz()], vec![0.0; n])),
        };
        let mut y = x.to_vec();
        y.push(t);
        let mut rhs = vec![0.0; n + 1];
        rhs[n] = 1.0;
        self.aug.get_or_insert_with(|| Newton::new(&sys)).solve_linearised(&sys, &y, &mut rhs)?;
        let geo = model.layout.geometric_dim();
        let w = 1.0 / geo as f64;
        let norm = (w * rhs[..geo].iter().map(|v| v * v).sum::<f64>() + rhs[n] * rhs[n]).sqrt();
        let tt = rhs[n] / norm;
        rhs.truncate(n);
        rhs.iter_mut().for_each(|v| *v /= norm);
        Ok((rhs, tt))
    }

    /// Follow the branch through the converged state `x` of `model` (at
    /// its current value of `param`) to `target`, by pseudo-arclength. On
    /// success `model.physics` holds `target` and the returned vector the
    /// state there; on a fold or a failure it holds the start value.
    pub fn arclength_to(
        &mut self,
        model: &mut Model,
        param: Parameter,
        target: f64,
        x: Vec<f64>,
    ) -> Result<Vec<f64>, ContinuationError> {
        let t_start = model.physics.get(param);
        if t_start == target {
            return Ok(x);
        }
        let n = x.len();
        let dir = (target - t_start).signum();
        let zeros = vec![0.0; n];
        let (tx, tt) = self
            .tangent(model, param, &x, t_start, &zeros, dir)
            .map_err(|source| ContinuationError::Tangent { parameter: param, at: t_start, source })?;
        let mut here = BranchPoint { x, t: t_start, tx, tt };
        self.last_branch_point = None;
        // Arclength per unit of the parameter changes along the branch; the
        // cap is applied to ds·|ṫ|, the parameter change of the predictor.
        // A cap below the smallest step would end the route before it starts.
        let max_dt =
            ((target - t_start).abs() / self.settings.arclength_steps.max(1) as f64).max(self.settings.min_step);
        let capped = |ds: f64, tt: f64| ds.min(max_dt / tt.abs());
        let mut ds = capped(((target - t_start) / here.tt).abs(), here.tt);
        let mut last_error = None;
        for _ in 0..self.settings.max_steps {
            let t_pred = here.t + ds * here.tt;
            // Within the smallest step of the target, only the target is tried.
            let tiny = ds * here.tt.abs() < self.settings.min_step;
            let near = (target - here.t).abs() <= self.settings.min_step;
            if tiny && !near {
                break;
            }
            if (t_pred - target) * dir >= 0.0 || near {
                // Finish with a plain Newton solve at the target.
                let h = (target - here.t) / here.tt;
                let dx: Vec<f64> = here.tx.iter().map(|d| h * d).collect();
                let mut xt = contact_limited(model, &here.x, &dx);
                model.physics.set(param, target);
                match self.solve(model, &mut xt) {
                    Ok(_) => {
                        self.stats.steps += 1;
                        return Ok(xt);
                    }
                    Err(e) => {
                        model.physics.set(param, here.t);
                        last_error = Some(e);
                        self.stats.rejected += 1;
                        if tiny {
                            break;
                        }
                        ds = 0.5 * ds.min(h.abs());
                        continue;
                    }
                }
            }
            self.restart(model, &here.x);
            match self.corrector(model, param, &here, ds) {
                Err(e) => {
                    last_error = Some(e);
                    self.stats.rejected += 1;
                    ds *= 0.5;
                }
                Ok((next, iterations)) => {
                    self.stats.steps += 1;
                    if next.tt * dir < 0.0 {
                        let critical = self.locate_fold(model, param, &here, ds);
                        model.physics.set(param, t_start);
                        return Err(ContinuationError::Fold { parameter: param, critical });
                    }
                    here = next;
                    model.physics.set(param, here.t);
                    self.last_branch_point = Some((here.x.clone(), here.t));
                    if iterations <= 3 {
                        ds = capped(2.0 * ds, here.tt);
                    } else if iterations > 6 {
                        ds *= 0.5;
                    }
                }
            }
        }
        model.physics.set(param, t_start);
        let Some(source) = last_error else {
            return Err(ContinuationError::Steps {
                parameter: param,
                reached: here.t,
                target,
                steps: self.settings.max_steps,
            });
        };
        Err(ContinuationError::Failed { parameter: param, reached: here.t, target, source })
    }

    /// One pseudo-arclength step of length `ds` from `from`: corrected
    /// point with its tangent, and the corrector's iteration count.
    fn corrector(
        &mut self,
        model: &Model,
        param: Parameter,
        from: &BranchPoint,
        ds: f64,
    ) -> Result<(BranchPoint, usize), NewtonError> {
        let n = from.x.len();
        let sys = ArcLength {
            model,
            param,
            bordered: self.bordered.get_or_init(|| Bordered::new(model)),
            x0: &from.x,
            t0: from.t,
            tx: &from.tx,
            tt: from.tt,
            ds,
            scratch: RefCell::new((vec![0.0; model.pattern().nnz()], vec![0.0; n])),
        };
        let dx: Vec<f64> = from.tx.iter().map(|d| ds * d).collect();
        let mut y = contact_limited(model, &from.x, &dx);
        y.push(from.t + ds * from.tt);
        let r = self.aug.get_or_insert_with(|| Newton::new(&sys)).solve(&sys, &mut y, &self.settings.newton);
        self.stats.count(&r);
        let report = r?;
        let t = y[n];
        y.truncate(n);
        let (tx, tt) = self.tangent(model, param, &y, t, &from.tx, from.tt)?;
        Ok((BranchPoint { x: y, t, tx, tt }, report.iterations))
    }

    /// Critical parameter of the fold between `left` (ṫ toward the target)
    /// and the point a step `ds` further on (ṫ reversed).
    fn locate_fold(&mut self, model: &Model, param: Parameter, left: &BranchPoint, ds: f64) -> f64 {
        let dir = left.tt.signum();
        let (mut lo, mut hi) = (0.0, ds);
        let (mut t_lo, mut tt_lo) = (left.t, left.tt);
        let mut tt_hi = f64::NAN;
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            match self.corrector(model, param, left, mid) {
                Ok((p, _)) if p.tt * dir > 0.0 => {
                    lo = mid;
                    t_lo = p.t;
                    tt_lo = p.tt;
                }
                Ok((p, _)) => {
                    hi = mid;
                    tt_hi = p.tt;
                }
                Err(_) => hi = mid,
            }
            let spread = (hi - lo) * tt_lo.abs().max(if tt_hi.is_nan() { 0.0 } else { tt_hi.abs() });
            if spread < self.settings.fold_tolerance && !tt_hi.is_nan() {
                break;
            }
        }
        if tt_hi.is_nan() {
            return t_lo;
        }
        // Parabola through the bracket with end slopes tt_lo, tt_hi: its maximum.
        let curvature = (tt_lo - tt_hi) / (hi - lo);
        t_lo + 0.5 * tt_lo * tt_lo / curvature
    }

    /// Follow `param` from the model's current value through every value of
    /// `stops` in turn (monotone), calling `at_stop(k, model, x)` on arrival at
    /// stop k. Returns the effort; on failure the states of the stops already
    /// reached have been handed to `at_stop`, and `x` holds the last converged state.
    pub fn natural_path(
        &mut self,
        model: &mut Model,
        param: Parameter,
        stops: &[f64],
        x: &mut Vec<f64>,
        mut at_stop: impl FnMut(usize, &Model, &[f64], &Stats),
    ) -> Result<(), ContinuationError> {
        let settings = self.settings.clone();
        let n = x.len();
        let mut ft = vec![0.0; n];
        let mut step = settings.initial_step;
        let mut previous: Option<(Vec<f64>, f64)> = None;
        // Membrane paths step with a smoother relaxation and a stronger
        // pinning, and lower both to the model's at the stops.
        let final_smoothing = model.physics.smoothing;
        let final_pinning = model.pinning().unwrap_or(0.0);
        let (path_smoothing, path_pinning) = match model.caps {
            Caps::Membrane { .. } => {
                (final_smoothing.max(settings.path_smoothing), final_pinning.max(settings.path_pinning))
            }
            _ => (final_smoothing, final_pinning),
        };
        model.physics.smoothing = path_smoothing;
        model.set_pinning(path_pinning);
        // Failures are retried with the path pinning perturbed ([`Retries::perturb`]).
        let mut retries = Retries { used: 0, path_pinning, final_pinning };
        // The direction of the path (Ṽ falls as the drop evaporates): a fold
        // met going back to a stop a snap-through landed beyond is not
        // followed (the other branch's own turn: hysteresis).
        let evaporating = stops.first().map_or(0.0, |&s| (s - model.physics.get(param)).signum());
        // Whether the path may go on from a landing beyond a fold or a stall
        // of its branch (once per stop, in the path's direction).
        let jumps =
            settings.snap_through && param == Parameter::DropVolume && matches!(model.caps, Caps::Membrane { .. });
        for (k, &stop) in stops.iter().enumerate() {
            let (mut arc_tried, mut snapped) = (false, false);
            loop {
                let t = model.physics.get(param);
                if t == stop {
                    break;
                }
                let dir = (stop - t).signum();
                let mut t_new = t + dir * step.min((stop - t).abs());
                if (stop - t_new).abs() < 0.25 * step {
                    t_new = stop;
                }
                // Predictor: secant through the last two states when there are
                // two (the tangent of a state with crumpled patches has huge
                // components along their nearly free directions), else the
                // tangent J ẋ = −F_t.
                let xt: Vec<f64> = match &previous {
                    Some((xp, tp)) => {
                        let s = (t_new - t) / (t - tp);
                        x.iter().zip(xp).map(|(x, xp)| x + s * (x - xp)).collect()
                    }
                    _ => {
                        // Candidates around x (a retry restarts from a state
                        // the last failed iterate had moved away from).
                        self.restart(model, x);
                        model.parameter_derivative(&model.physics, param, x, &mut ft);
                        ft.iter_mut().for_each(|v| *v = -*v);
                        let fail = |source| ContinuationError::Tangent { parameter: param, at: t, source };
                        self.base.solve_linearised(&*model, x, &mut ft).map_err(fail)?;
                        x.iter().zip(&ft).map(|(x, d)| x + (t_new - t) * d).collect()
                    }
                };
                model.physics.set(param, t_new);
                let dxp: Vec<f64> = xt.iter().zip(x.iter()).map(|(a, b)| a - b).collect();
                let xt = contact_limited(model, x, &dxp);
                // Keep the predictor only if it beats the previous state
                // itself. The previous state wins more often (benchmark
                // path: 6 of 8 steps), so Newton reuses its evaluation.
                self.sync(model);
                let last = self.base.prime(&*model, x);
                let mut xt = if self.residual_l2(model, &xt) <= last { xt } else { x.clone() };
                log(|| format!("  start: {}", model.worst_residual(&xt)));
                let mut result = self.solve(model, &mut xt);
                if result.is_err() && step <= settings.rescue_step {
                    // Small steps still failing: the robust, slow route of the
                    // source paper, a long H¹ gradient flow from the last state.
                    result = self.rescue(model, &mut xt, x, &settings.newton);
                }
                log(|| match &result {
                    Ok(r) => format!(
                        "{param:?} {t:.6} → {t_new:.6}: {} Newton iterations, residual {:.1e}",
                        r.iterations, r.residual
                    ),
                    Err(e) => {
                        format!("{param:?} {t:.6} → {t_new:.6}: failed ({e}); end: {}", model.worst_residual(&xt))
                    }
                });
                match result {
                    Ok(rep) => {
                        self.stats.steps += 1;
                        model.update_consistency_weights(&xt);
                        previous = Some((std::mem::replace(x, xt), t));
                        // Aim at about sixteen Newton iterations per step:
                        // a step's fixed cost (predictor, 3–4 iterations even
                        // when short) makes fewer, longer steps cheaper (8:
                        // benchmark path 166 Newton iterations, three contact
                        // sweeps 345k; 16: 149 and 200k).
                        let factor = (TARGET_ITERATIONS / rep.iterations.max(1) as f64).sqrt().clamp(0.5, 2.0);
                        step = (step * factor).min(settings.max_step);
                    }
                    Err(e) => {
                        model.physics.set(param, t);
                        self.stats.rejected += 1;
                        step *= 0.5;
                        if step < settings.min_step && !arc_tried {
                            // Natural steps cannot pass (a Newton basin
                            // smaller than the smallest step, or a fold):
                            // once per stop, pseudo-arclength to the stop,
                            // which also tells a fold from a stall.
                            arc_tried = true;
                            let r = self.arclength_to(model, param, stop, x.clone());
                            log(|| {
                                format!(
                                    "  pseudo-arclength to {stop}: {:?}",
                                    r.as_ref().map(|_| ()).map_err(|e| e.to_string())
                                )
                            });
                            match r {
                                Ok(xa) => {
                                    *x = xa;
                                    previous = None;
                                    step = settings.initial_step;
                                    continue;
                                }
                                Err(ContinuationError::Fold { critical, .. })
                                    if jumps && !snapped && dir == evaporating =>
                                {
                                    // The film snaps through: the path goes on from where it
                                    // lands (back to this stop if it landed beyond it).
                                    let from = self.last_branch_point.take().unwrap_or_else(|| (x.clone(), t));
                                    snapped = true;
                                    if let Some(xs) =
                                        self.snap_through(model, param, critical, dir, BranchEnd::Fold, from)
                                    {
                                        *x = xs;
                                        (previous, step, arc_tried) = (None, settings.initial_step, false);
                                        continue;
                                    }
                                    model.physics.set(param, t);
                                    return Err(ContinuationError::Fold { parameter: param, critical });
                                }
                                Err(fold @ ContinuationError::Fold { .. }) => return Err(fold),
                                Err(_) => {}
                            }
                        }
                        if step < settings.min_step {
                            if let Some(factor) = retries.perturb(model, &mut self.stats) {
                                log(|| format!("  path stalled at {t}: retried with path η × {factor}"));
                                (step, arc_tried, previous) = (settings.initial_step, false, None);
                                continue;
                            }
                            // Stalled for good: the path goes on from a landing
                            // beyond, as from a fold (the stall may be one).
                            if jumps && !snapped && dir == evaporating {
                                snapped = true;
                                if let Some(xs) =
                                    self.snap_through(model, param, t, dir, BranchEnd::Stall, (x.clone(), t))
                                {
                                    *x = xs;
                                    (previous, step, arc_tried) = (None, settings.initial_step, false);
                                    continue;
                                }
                            }
                            return Err(ContinuationError::Failed {
                                parameter: param,
                                reached: t,
                                target: stop,
                                source: e,
                            });
                        }
                    }
                }
            }
            if path_smoothing > final_smoothing || retries.path_pinning > final_pinning {
                let mut xr = x.clone();
                for (reg, from, to) in
                    [(&SMOOTHING, path_smoothing, final_smoothing), (&PINNING, retries.path_pinning, final_pinning)]
                {
                    // η may have been lowered with ε's last stage already.
                    let (from, companion) = if reg.name == PINNING.name {
                        (pinning_left(model, from), None)
                    } else {
                        (from, pinning_companion(final_pinning))
                    };
                    let mut lowered = self.lower(model, &mut xr, reg, (from, to), companion, retries.exhausted());
                    // Which regularisation a retry's failure is in, and its target.
                    let mut failed = (reg, to);
                    while let Err(stop) = &lowered {
                        // A lowering whose branch folds back ends there
                        // whatever the last digits: the retry takes another
                        // path at once (the round-off retries would follow
                        // it to the same fold, two thirds of a 23 s run of a
                        // random scan).
                        if stop.folds {
                            retries.skip_round_off();
                        }
                        let Some(factor) = retries.perturb(model, &mut self.stats) else { break };
                        // Re-solve the stop with the path pinning perturbed
                        // and lower again from there (ε first, then η).
                        log(|| format!("  lowering failed: retried with path η × {factor}"));
                        model.physics.smoothing = path_smoothing;
                        xr.copy_from_slice(x);
                        self.restart(model, &xr);
                        failed = (&SMOOTHING, final_smoothing);
                        if let Err(e) = self.solve(model, &mut xr) {
                            // Report the path state, at the path values now in the model.
                            xr.copy_from_slice(x);
                            lowered = Err(Stop { source: e, reached: path_smoothing, folds: false });
                            break;
                        }
                        let companion = pinning_companion(final_pinning);
                        let last = retries.exhausted();
                        lowered =
                            self.lower(model, &mut xr, &SMOOTHING, (path_smoothing, final_smoothing), companion, last);
                        if lowered.is_ok() && reg.name == PINNING.name {
                            failed = (&PINNING, final_pinning);
                            let from = pinning_left(model, retries.path_pinning);
                            lowered = self.lower(model, &mut xr, &PINNING, (from, final_pinning), None, last);
                        }
                    }
                    if let Err(Stop { source, reached, .. }) = lowered {
                        // Keep the most regularisation-free state, with its parameters.
                        *x = xr;
                        return Err(ContinuationError::Sharpen {
                            parameter: param,
                            at: stop,
                            regularisation: failed.0.name,
                            reached,
                            target: failed.1,
                            source,
                        });
                    }
                }
                // The lowering can end on a saddle of a fold's soft modes;
                // one its exit cannot leave is lowered again from the path
                // state on other last digits.
                if self.leave_saddle(model, &mut xr).is_some_and(|modes| modes > 0) {
                    let path = (path_smoothing, retries.path_pinning);
                    self.relower_saddle(model, x, &mut xr, path, (final_smoothing, final_pinning));
                }
                at_stop(k, model, &xr, &self.stats);
                model.physics.smoothing = path_smoothing;
                model.set_pinning(retries.path_pinning);
            } else {
                at_stop(k, model, x, &self.stats);
            }
        }
        model.physics.smoothing = final_smoothing;
        model.set_pinning(final_pinning);
        Ok(())
    }

    /// The modes of `x` ([`super::stability::modes`]) with the base Newton
    /// solver's factors and, where its last solve converged to `x`, its
    /// Jacobian there: no new evaluation or block structure. For models
    /// without contact, whose block structure never adapts (with contact
    /// the adapted structure would change the mode's last digits).
    pub fn modes_at(&mut self, model: &Model, x: &[f64]) -> Option<super::stability::Modes> {
        debug_assert!(model.contact().is_none(), "a contact chain may have adapted the solver's structure");
        let (kkt, jac) = self.base.solver_at(x);
        super::stability::modes_with(model, kkt, jac, x)
    }

    /// Move a converged state `x` that is a saddle off it, along its most
    /// unstable mode ([`super::stability::modes`]): steps of ±s along the
    /// mode (s = 1, 3, 0.3, 0.1 mean cap segments of largest node
    /// displacement), each start moved back onto the volume constraints,
    /// and from each a descent (Newton steps accepted only where they lower
    /// the merit), then Newton to convergence (where Newton fails below the
    /// saddle's potential, a rescue's long gradient flow from its last
    /// iterate, [`ContinuationSettings::rescue_iterations`]); the first equilibrium
    /// reached with no unstable mode whose potential is not above the
    /// saddle's beyond round-off is kept (else the one with fewest modes,
    /// no more than the saddle's, then lowest potential, strictly below),
    /// at most [`SADDLE_ROUNDS`] rounds. Returns the unstable
    /// modes left (`None`: unknown); `x` changes only to such a state.
    pub fn leave_saddle(&mut self, model: &mut Model, x: &mut Vec<f64>) -> Option<usize> {
        let potential = |m: &Model, x: &[f64]| {
            let mut f = vec![0.0; x.len()];
            m.evaluate(x, &mut f, None).map_or(f64::INFINITY, |e| e.potential)
        };
        let h = crate::evaporation::mean_cap_segment(&model.layout.shape(x));
        // A short descent: where it has not converged in 20 iterations,
        // Newton from its end is cheaper (paper-c 4375 → 3491 iterations
        // against 60, the same minima on the sweeps).
        let descent = NewtonSettings { descent_only: true, max_iterations: 20, ..self.settings.newton.clone() };
        for round in 0..SADDLE_ROUNDS {
            // The first round, at the lowered state, without contact: the
            // base solver and its last Jacobian ([`Self::modes_at`]).
            let found = if round == 0 && model.contact().is_none() {
                self.modes_at(model, x)?
            } else {
                super::stability::modes(model, x)?
            };
            let (modes, Some((lambda, w))) = (found.count, found.most_unstable) else { return Some(found.count) };
            let before = potential(model, x);
            // Round-off of the potential.
            let slack = 1e-13 * before.abs();
            let mut best: Option<(f64, usize, Vec<f64>)> = None;
            'trials: for s in [1.0, 3.0, 0.3, 0.1] {
                for sign in [1.0, -1.0] {
                    let dx: Vec<f64> = w.iter().map(|v| sign * s * h * v).collect();
                    let mut xt = contact_limited(model, x, &dx);
                    self.restart(model, &xt);
                    // The mode is tangent to the volume constraints only to
                    // first order: restore them, or the merit the descent
                    // follows may lie above the saddle's while Π lies below.
                    self.onto_constraints(model, &mut xt);
                    // Downhill first (a Newton solve alone may climb back
                    // over the saddle to a higher minimum), then Newton to
                    // convergence from wherever the descent got.
                    let mut r = match self.solve_with(model, &mut xt, &descent) {
                        Ok(r) => Ok(r),
                        Err(_) => self.solve(model, &mut xt),
                    };
                    let mut after = potential(model, &xt);
                    // Newton can fail from well below the saddle (a fold
                    // still reconfiguring): the long gradient flow of a
                    // rescue goes on from there.
                    if r.is_err() && after < before - slack {
                        let rescue = self.rescue_settings(&self.settings.newton);
                        r = self.solve_with(model, &mut xt, &rescue);
                        log(|| format!("  saddle: rescue from below it: {:?}", r.as_ref().map(|r| r.iterations)));
                        after = potential(model, &xt);
                    }
                    // The count (a factorisation) only for a converged trial.
                    let left = r.as_ref().ok().and_then(|_| super::stability::unstable_modes(model, &xt));
                    log(|| {
                        format!(
                            "  saddle ({modes} modes, λ = {lambda:.3e}): step {:+.1} h → {:?}, potential {:+.3e}, {left:?} modes",
                            sign * s,
                            r.as_ref().map(|r| r.iterations),
                            after - before
                        )
                    });
                    // A minimum is taken unless its potential is above the
                    // saddle's beyond round-off (the two can be that close
                    // along a fold's soft mode); fewer modes must descend.
                    let lower = if left == Some(0) { after < before + slack } else { after < before - slack };
                    // A lower saddle with as many modes is progress too (the
                    // next round leaves it): fewer modes first, then lower Π.
                    if r.is_ok() && lower && left.is_some_and(|l| l <= modes) {
                        if best.as_ref().is_none_or(|b| (left.unwrap(), after) < (b.1, b.0)) {
                            best = Some((after, left.unwrap(), xt));
                        }
                        if left == Some(0) {
                            break 'trials;
                        }
                    }
                }
            }
            match best {
                Some((_, left, xb)) => {
                    *x = xb;
                    self.restart(model, x);
                    if left == 0 {
                        return Some(0);
                    }
                }
                None => {
                    self.restart(model, x);
                    return Some(modes);
                }
            }
        }
        super::stability::unstable_modes(model, x)
    }

    /// A stop `xr` lowered onto a saddle its exit ([`Self::leave_saddle`])
    /// does not leave, lowered again from the path state `path_state` at the
    /// path regularisation `path` (ε, η) with η perturbed by each of
    /// [`SADDLE_RETRY_FACTORS`] in turn, for this stop only: the path goes
    /// on from its own state and pinning (the later stops move only as the
    /// contact candidates rebuilt at other states move their last digits,
    /// onto the fold's nearby minima). Where the
    /// lowered state settles is chaotic in the last digits of its start at
    /// a crumpled fold under pressure (docs/method.md §5, "Deep deflation");
    /// the first retry that ends on a minimum (after its own exit) replaces
    /// `xr`, else the saddle is kept. The model is left at the final
    /// regularisation `to` (ε, η). Returns whether `xr` was replaced.
    fn relower_saddle(
        &mut self,
        model: &mut Model,
        path_state: &[f64],
        xr: &mut Vec<f64>,
        path: (f64, f64),
        to: (f64, f64),
    ) -> bool {
        for factor in SADDLE_RETRY_FACTORS {
            self.stats.saddle_retries += 1;
            let pinning = path.1 * factor;
            model.physics.smoothing = path.0;
            model.set_pinning(pinning);
            let mut xt = path_state.to_vec();
            self.restart(model, &xt);
            let lowered = self.solve(model, &mut xt).is_ok()
                && self.lower(model, &mut xt, &SMOOTHING, (path.0, to.0), pinning_companion(to.1), false).is_ok()
                && self.lower(model, &mut xt, &PINNING, (pinning_left(model, pinning), to.1), None, false).is_ok();
            let modes = if lowered { self.leave_saddle(model, &mut xt) } else { None };
            log(|| format!("  saddle at the stop: lowered again with path η × {factor}: {modes:?} unstable modes"));
            if modes == Some(0) {
                *xr = xt;
                return true;
            }
        }
        model.physics.smoothing = to.0;
        model.set_pinning(to.1);
        self.restart(model, xr);
        false
    }

    /// Follow the film through a fold of its branch at Ṽ* = `critical`
    /// (approached from the branch's last point `from`, state and
    /// parameter): beyond the fold no state of the branch exists, and the
    /// film jumps to another — a snap-through, which a quasi-static path
    /// cannot follow along the branch. The parameter is set [`SNAP_JUMPS`]
    /// beyond the fold and the state relaxed by a gradient flow with exact
    /// constraint rows ([`NewtonSettings::exact_constraints`]: the relaxed
    /// rows' pseudo-time steps need not descend the merit, and their flow
    /// stalls next to a fold), as long as a rescue, from each of the first
    /// pseudo-time steps [`SNAP_TIME_STEPS`]; the first landing that
    /// converges to a minimum (no unstable mode; where none does, the
    /// minimum a saddle landing's exit reaches) is returned and recorded
    /// in the stats' [`Stats::snaps`] with `cause`. `None` (the model at
    /// `from`'s parameter) where none does. Also from a point where the
    /// path stalled for good (`critical` its parameter, `dir` the path's
    /// direction): such stalls examined were turning points the
    /// pseudo-arclength probe did not resolve.
    pub fn snap_through(
        &mut self,
        model: &mut Model,
        param: Parameter,
        critical: f64,
        dir: f64,
        cause: BranchEnd,
        (start, t): (Vec<f64>, f64),
    ) -> Option<Vec<f64>> {
        // Never beyond half the way to zero volume.
        let landings = SNAP_JUMPS.map(|j| critical + dir * j.min(0.5 * critical.abs()));
        let what = format!("snap-through at {param} = {critical:.6}");
        match self.land_beyond(model, &start, &landings, |m, v| m.physics.set(param, v), &what) {
            Some((x, landed)) => {
                self.stats.snaps.push(SnapThrough { at: critical, landed, cause });
                Some(x)
            }
            None => {
                model.physics.set(param, t);
                self.restart(model, &start);
                None
            }
        }
    }

    /// The state `start` at each parameter value of `landings` in turn (set
    /// by `set`), relaxed by the rescue's gradient flow with exact constraint
    /// rows from each first pseudo-time step of [`SNAP_TIME_STEPS`]: the
    /// first landing that is a minimum, with its value. Where none is but
    /// one converged on a saddle, the first such is left along its most
    /// unstable mode ([`Self::leave_saddle`]) and taken if that ends on a
    /// minimum — last, so that every landing a minimum reached before
    /// stays as it was. `None` (the model left at the last trial's) where
    /// neither is. `what` names the jump in the log.
    fn land_beyond(
        &mut self,
        model: &mut Model,
        start: &[f64],
        landings: &[f64],
        set: impl Fn(&mut Model, f64),
        what: &str,
    ) -> Option<(Vec<f64>, f64)> {
        let fallback = self.settings.newton.fallback_time_step;
        // Each landing from the rescue's first pseudo-time step, then from a
        // hundredth of it.
        let trials = landings.iter().flat_map(|&l| SNAP_TIME_STEPS.map(|f| (l, f)));
        // The first landing that converged on a saddle, and its value.
        let mut saddle: Option<(Vec<f64>, f64)> = None;
        for (landing, first) in trials {
            let flow = NewtonSettings {
                exact_constraints: true,
                initial_time_step: first * fallback,
                max_iterations: self.settings.rescue_iterations,
                ..self.settings.newton.clone()
            };
            let mut x = start.to_vec();
            set(model, landing);
            self.restart(model, &x);
            let r = self.solve_with(model, &mut x, &flow);
            let modes = r.as_ref().ok().and_then(|_| super::stability::unstable_modes(model, &x));
            log(|| {
                format!(
                    "  {what} to {landing:.6} from Δt = {:.0e}: {:?}, {modes:?} unstable modes",
                    flow.initial_time_step,
                    r.as_ref().map(|r| r.iterations)
                )
            });
            if modes == Some(0) {
                return Some((x, landing));
            }
            if saddle.is_none() && modes.is_some_and(|m| m > 0) {
                saddle = Some((x, landing));
            }
        }
        let (mut x, landing) = saddle?;
        set(model, landing);
        self.restart(model, &x);
        let left = self.leave_saddle(model, &mut x);
        log(|| {
            format!("  {what}: the landing at {landing:.6} on a saddle, left along its mode: {left:?} unstable modes")
        });
        self.stats.saddle_landings += usize::from(left == Some(0));
        (left == Some(0)).then_some((x, landing))
    }

    /// One Newton correction of the volume constraints alone at `x`
    /// ([`Newton::constraint_correction`], cut by the collision check); `x`
    /// unchanged where it cannot be evaluated or solved.
    fn onto_constraints(&mut self, model: &mut Model, x: &mut Vec<f64>) {
        let mut s = vec![0.0; x.len()];
        if self.base.constraint_correction(&*model, x, &mut s).is_ok() {
            *x = contact_limited(model, x, &s);
            self.restart(model, x);
        }
    }

    /// Continuation of a regularisation `reg` of `model` from `from` down
    /// to `to` in its logarithm: tenfold stages (from a contact state by
    /// [`ContinuationSettings::contact_stage_factor`] until one such stage
    /// fails), each a Newton solve from the last (then, if a tenfold one
    /// fails, a long gradient flow from the last good state), the
    /// intermediate ones away from contact to [`INTERMEDIATE_TOLERANCE`]
    /// only; a failed stage is retried from the last good state with the
    /// square root of its factor (repeated while the stage would still end
    /// on `to`, as the failed one did: the same solve again; a failed big one with tenfold stages; but
    /// once per lowering a big one that stalled with contact pairs pressed
    /// after lowering its residual tenfold is first retried to a target
    /// nudged by [`RETRY_NUDGE`]), and
    /// the factor regrows (squared, at most the stage factor) after a
    /// success. When the factor falls below 1.1 the branch is followed by
    /// pseudo-arclength in the log of the parameter (folds of the branch,
    /// basins too small for natural steps), and natural stages resume from
    /// its last point if it stops short (at most four such switches). With
    /// `may_jump` (the path has no retry left) a fold of ε's branch found
    /// so is passed once: the state relaxed from the branch's last point to
    /// a minimum [`SMOOTHING_JUMPS`] decades beyond ([`Stats::smoothing_jumps`]).
    /// With a `companion` (η for ε's lowering) the last stage at a folded
    /// contact state, but for the first, lowers it to its target as well
    /// ([`ContinuationSettings::joint_final_stage`]; set back where that
    /// stage fails). Nothing to do when `from <= to`. On success the model
    /// holds `to`; on failure the smallest value reached, which `x` is the
    /// state of, is returned with the error and left in the model.
    fn lower(
        &mut self,
        model: &mut Model,
        x: &mut [f64],
        reg: &Regularisation,
        (from, to): (f64, f64),
        companion: Option<Companion>,
        may_jump: bool,
    ) -> Result<Report, Stop> {
        let (name, set) = (reg.name, reg.set);
        let mut total = Report::default();
        let mut settings = self.settings.newton.clone();
        settings.max_iterations = settings.max_iterations.max(200);
        let mut max_factor = if model.contact_pairs_near() {
            self.settings.contact_stage_factor.max(STAGE_FACTOR)
        } else {
            STAGE_FACTOR
        };
        let (mut value, mut factor) = (from, max_factor);
        let mut good = x.to_vec();
        // The previous stage's state and value, for the predictor.
        let mut before: Option<(Vec<f64>, f64)> = None;
        let mut switches = 0;
        // Whether pseudo-arclength found the branch folding back.
        let mut folds = false;
        // Whether a failed big stage has been retried, and the factor of the
        // next stage's target (1 but for a retry).
        let (mut retried, mut nudge) = (false, 1.0);
        // The last fold of ε's branch pseudo-arclength found (log10 of the
        // value, the branch's last point) while a jump beyond it may follow,
        // and whether the lowering went on from beyond one already.
        let (mut fold_seen, mut jumped): (Option<(f64, Vec<f64>)>, bool) = (None, false);
        // The companion's value while it is not lowered with a stage.
        let companion_from = companion.map(|c| (c.get)(model));
        while value > to {
            // A big stage that would leave less than a tenfold one lands on
            // `to` (1e-6 → 1e-10 in one stage, not 1e-6 → 1e-9 → 1e-10).
            // (The margin takes in a retry's nudged start, 1e-9 above a value.)
            // Only at a folded state, with pairs pressed within d̂: where
            // they are only near, the separate stages' states are kept
            // (the crumpled patch's soft spacing would move by ≈ 2e-7).
            let joint_final = self.settings.joint_final_stage && model.pressed_pairs(x) > 0;
            let short_tail = joint_final && factor > STAGE_FACTOR && value / factor < to * STAGE_FACTOR * (1.0 + 1e-6);
            let last = lands_on(value, factor, to) || short_tail;
            let next = if last { to } else { value / factor };
            let next = next * std::mem::replace(&mut nudge, 1.0);
            let big = value / next > STAGE_FACTOR * (1.0 + 1e-9);
            // No contact pair near: the stages need no care for folds.
            let smooth = !model.contact_pairs_near();
            // At a folded state the last stage lowers the companion to its
            // target as well: one Newton solve instead of two, each of
            // which restarts its pseudo-time from a step cut at the fold —
            // but not the first stage, where the fold forms (with η lowered
            // in it twelve N = 400 draws took 424–5881 Newton iterations
            // against 259–524).
            let joint = companion.filter(|_| joint_final && next == to && !smooth && before.is_some());
            // Predictor, linear in the regularisation itself (on the
            // barrier's central path x(ε) = x* + O(ε)): the tangent
            // −J⁻¹ ∂F/∂ε for the first stage, the secant through the last
            // two stages after, cut by the collision check like every
            // predictor; not judged by ‖F‖, which it often raises while
            // shortening the stage (a residual test gave back the whole gain).
            let dx: Option<Vec<f64>> = match &before {
                Some((xb, vb)) => {
                    let w = (next - value) / (value - vb);
                    Some(x.iter().zip(xb).map(|(x, b)| w * (x - b)).collect())
                }
                // Not at a contact state: there the tangent moves the folds
                // along their soft modes (40 × 40 contact sweep: 7 stops
                // instead of 3, 18 % slower).
                None if smooth => {
                    self.sync(model);
                    let mut d = vec![0.0; x.len()];
                    model.parameter_derivative(&model.physics, reg.arclength, x, &mut d);
                    // ∂F/∂log10 ε: dx/dε = −J⁻¹ ∂F/∂log10 ε / (ε ln 10).
                    let w = -(next - value) / (value * std::f64::consts::LN_10);
                    self.base.solve_at_solution(&*model, x, &mut d).ok().map(|_| d.iter().map(|v| w * v).collect())
                }
                None => None,
            };
            set(model, next);
            if let Some(c) = joint {
                (c.reg.set)(model, c.to);
            }
            if let Some(dx) = dx {
                let xp = contact_limited(model, x, &dx);
                x.copy_from_slice(&xp);
            }
            // An intermediate stage's state only starts the next one: away
            // from contact it is solved to a residual of 1e-7, well below
            // the next predictor's error (at contact states the looser
            // starts moved the folds' chaotic efforts up: forty benchmark
            // draws median 438 → 636 iterations).
            let stage = if next > to && smooth {
                &NewtonSettings { tolerance: settings.tolerance.max(INTERMEDIATE_TOLERANCE), ..settings.clone() }
            } else if big {
                &NewtonSettings { min_time_step: BIG_STAGE_MIN_TIME_STEP, ..settings.clone() }
            } else {
                &settings
            };
            // A failed big stage hands back the model it started with (its
            // refreshed candidates would steer the tenfold stages elsewhere).
            let saved = big.then(|| model.clone());
            let mut r = self.solve_with(model, x, stage);
            if r.is_err() && !big {
                log(|| format!("  {name} stage to {next:.1e} failed: {}", r.as_ref().unwrap_err()));
                // As for a failed small path step: a long H¹ gradient flow
                // from the last good state before the stage is shortened.
                r = self.rescue(model, x, &good, &settings);
                log(|| format!("  rescue: {:?}; end: {}", r.as_ref().map(|r| r.iterations), model.worst_residual(x)));
            }
            log(|| {
                let also = joint.map(|c| format!(" with {} at {:.1e}", c.reg.name, c.to)).unwrap_or_default();
                format!("  {name} lowered to {next:.1e}{also}: {:?}", r.as_ref().map(|r| r.iterations))
            });
            match r {
                Ok(r) => {
                    total.iterations += r.iterations;
                    total.residual = r.residual;
                    total.history.extend(r.history);
                    before = Some((good.clone(), value));
                    value = next;
                    good.copy_from_slice(x);
                    factor = (factor * factor).min(max_factor);
                }
                Err(e) => {
                    // Pairs pressed at the failed iterate, counted only for a
                    // big stage that may still be retried.
                    let pressed = if saved.is_some() && !retried { model.pressed_pairs(x) } else { 0 };
                    x.copy_from_slice(&good);
                    if let Some(m) = saved {
                        *model = m;
                        self.sync(model);
                        if pressed > 0 && stage_progressed(model, &good, &e) {
                            // Stalled far into a pressed fold's
                            // reconfiguration: chaotic in the last digits,
                            // retried once to a target nudged by 1e-9.
                            log(|| format!("  {name}: big stage stalled with {pressed} pairs pressed: retried"));
                            retried = true;
                            nudge = 1.0 + RETRY_NUDGE;
                            self.stats.stage_retries += 1;
                        } else {
                            // A failed big stage: tenfold stages from here.
                            (max_factor, factor) = (STAGE_FACTOR, STAGE_FACTOR);
                        }
                    } else {
                        factor = shorter_factor(factor, value, to);
                    }
                    self.restart(model, x);
                    set(model, value);
                    if let (Some(c), Some(v)) = (joint, companion_from) {
                        (c.reg.set)(model, v);
                    }
                    if factor < 1.1 {
                        if switches < 4 {
                            // Natural continuation is stuck: follow the
                            // branch by pseudo-arclength instead, and where
                            // that stops go on naturally from its last point.
                            switches += 1;
                            let r = self.arclength_to(model, reg.arclength, to.log10(), good.clone());
                            log(|| {
                                format!(
                                    "  {name}: pseudo-arclength to {to:.0e}: {:?}",
                                    r.as_ref().map(|_| ()).map_err(|e| e.to_string())
                                )
                            });
                            match r {
                                Ok(xa) => {
                                    x.copy_from_slice(&xa);
                                    set(model, to);
                                    return Ok(total);
                                }
                                Err(e) => {
                                    folds |= matches!(e, ContinuationError::Fold { .. });
                                    let branch_end = self.last_branch_point.take();
                                    // Kept only where a jump beyond it could follow.
                                    if let (ContinuationError::Fold { critical, .. }, Some((xl, _))) = (&e, &branch_end)
                                        && may_jump
                                        && !jumped
                                        && reg.arclength == Parameter::LogSmoothing
                                    {
                                        fold_seen = Some((*critical, xl.clone()));
                                    }
                                    if let Some((xl, t)) = branch_end {
                                        let v = 10f64.powf(t);
                                        if v < value {
                                            value = v;
                                            good = xl;
                                            before = None;
                                            x.copy_from_slice(&good);
                                            self.restart(model, x);
                                            factor = max_factor;
                                            set(model, value);
                                            continue;
                                        }
                                    }
                                    set(model, value);
                                }
                            }
                        }
                        // The branch of the smoothing's homotopy turns back in
                        // ε, nothing above passes, and the path has no retry
                        // left: go on from a minimum just beyond its fold (once
                        // per lowering), as a snap-through does.
                        if let Some((critical, xl)) = fold_seen.take() {
                            jumped = true;
                            let set_log = |m: &mut Model, v: f64| set(m, 10f64.powf(v));
                            let what = format!("{name}: beyond its fold at log10 ε = {critical:.6}");
                            // Never below the target.
                            let landings = SMOOTHING_JUMPS.map(|j| (critical - j).max(to.log10()));
                            // A landing that fails hands back the model it started with.
                            let saved = model.clone();
                            if let Some((xs, landed)) = self.land_beyond(model, &xl, &landings, set_log, &what) {
                                self.stats.smoothing_jumps += 1;
                                value = 10f64.powf(landed);
                                good = xs;
                                before = None;
                                x.copy_from_slice(&good);
                                (factor, switches) = (max_factor, 0);
                                continue;
                            }
                            *model = saved;
                            self.sync(model);
                        }
                        return Err(Stop { source: e, reached: value, folds });
                    }
                }
            }
        }
        set(model, to);
        Ok(total)
    }
}

#[cfg(test)]
mod tests {
    use super::shorter_factor;

    #[test]
    fn a_retried_stage_never_repeats_the_failed_one() {
        // The failed stage from 1.033e-6 ended on 1e-6 (factor 1000): every
        // factor down to 1.033 would again, so the retry goes to the switch.
        assert!(shorter_factor(1000.0, 1.033e-6, 1e-6) < 1.1);
        // From 1e-4 the square root already stops short of 1e-6.
        let f = shorter_factor(1000.0, 1e-4, 1e-6);
        assert!((f - 1000f64.sqrt()).abs() < 1e-12 && 1e-4 / f > 1e-6);
        // From 5e-6, factor 10 (ended on 1e-6): its square root stops short.
        let f = shorter_factor(10.0, 5e-6, 1e-6);
        assert!(5e-6 / f > 1e-6 && f >= 1.1);
        // From 2e-6, factor 10: √10 would end on 1e-6 again, 10^¼ does not.
        let f = shorter_factor(10.0, 2e-6, 1e-6);
        assert!((f - 10f64.powf(0.25)).abs() < 1e-12 && 2e-6 / f > 1e-6, "{f}");
    }
}
