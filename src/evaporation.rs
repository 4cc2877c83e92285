//! Quasi-static evaporation of the encapsulated drop (SPEC §3–§4): the
//! membrane forms stress-free on the reference state; the current state at
//! drop volume Ṽ is a stationary point of
//!
//! L* = Σα ∫_Γ0α W*α dA0 + |Γ3| − 2πR sin θw z_w + Bo·D·M_d + Bo·M_ℓ − p(V_d − Ṽ) − q(V_ℓ − πR²h)
//!
//! with the caps' nodes material points of the reference mesh (stretches
//! λs = |σ'|/|σ0'|, λθ = r/r0), Γ3 equidistributed, and the pinning term of
//! [`crate::energy::regularisation`]. The path runs from Ṽ = 1, where the
//! reference state is the solution, down (or up) through every requested Ṽ by
//! natural-parameter continuation with tangent predictor, adaptive steps and
//! retries ([`crate::solver::continuation`]); each requested state is handed
//! over as soon as it converges, so a path that cannot go on keeps them.
//!
//! Two-level path (without contact, every curve ≥ 4 × [`COARSE_ELEMENTS`]):
//! the path, and each stop's first lowering stage to ε =
//! [`HANDOVER_SMOOTHING`], run on a mesh of [`COARSE_ELEMENTS`] per curve
//! (its reference resampled from the full one); each stop's state is
//! mapped ([`prolong`]) up nested meshes of twice the elements, converged
//! on each, and on the full mesh lowered to the model's ε and η. With
//! contact (every curve ≥ 2 × [`CONTACT_COARSE_ELEMENTS`]) likewise from
//! [`CONTACT_COARSE_ELEMENTS`] per curve, handing over at ε =
//! [`CONTACT_HANDOVER_SMOOTHING`], each mesh with its own barrier; with
//! fewer (every curve ≥ [`CONTACT_COARSE_ELEMENTS`]) the path of
//! [`COARSE_ELEMENTS`] per curve runs without contact and hands each stop
//! over at the path ε, where no pair is within d̂ yet (the fold forms in
//! the lowering): the full mesh switches contact on there and lowers. The
//! reported states are equilibria of the full mesh, as on the single-level
//! path; only the route to them is coarse (docs/method.md §4).
//!
//! Reference: SPEC §4 (quasi-static evaporation); source paper §3.4.2.

use crate::assembly::{Caps, InvalidState, Layout, Model, Parameter};
use crate::config::Parameters;
use crate::energy::contact::Barrier;
use crate::energy::membrane::Membrane;
use crate::energy::regularisation::Spacing;
use crate::geometry::{EXPOSED, MENISCUS, Point, SUBMERGED, Shape, resample};
use crate::reference::ReferenceState;
use crate::solver::continuation::{Continuation, ContinuationError, ContinuationSettings, Stats, log};
use crate::solver::newton::NewtonError;

/// Options of an evaporation path.
#[derive(Clone, Debug)]
pub struct EvaporationOptions {
    /// Pinning weight η of the caps.
    pub pinning: f64,
    /// Interior-point smoothing ε_b of the relaxed energy.
    pub smoothing: f64,
    /// Continuation settings (initial and largest step in Ṽ, Newton settings).
    pub continuation: ContinuationSettings,
    /// Non-penetration, when on (`None`, the default here, is the source
    /// paper's model; configurations default to `contact = true`).
    pub contact: Option<ContactOptions>,
    /// Follow the path on a coarse mesh — of [`COARSE_ELEMENTS`] per curve
    /// without contact (where the full mesh has at least four times as
    /// many; with contact, where it has at least
    /// [`CONTACT_COARSE_ELEMENTS`], the coarse path without contact), of
    /// [`CONTACT_COARSE_ELEMENTS`] with contact (where it has at least
    /// twice as many) — and sharpen each requested state on the full mesh
    /// (the module's two-level path).
    pub two_level: bool,
}

/// Non-penetration settings of an evaporation path.
#[derive(Clone, Debug, PartialEq)]
pub struct ContactOptions {
    /// Barrier activation distance d̂ in units of the caps' mean reference segment length.
    pub distance: f64,
    /// Pressure scale κ₀ of the barrier (κ = κ₀/d̂).
    pub stiffness: f64,
    /// Candidate search margin in units of the caps' mean reference segment length.
    pub margin: f64,
}

impl Default for ContactOptions {
    fn default() -> Self {
        Self { distance: 0.1, stiffness: 1.0, margin: 3.0 }
    }
}

impl Default for EvaporationOptions {
    fn default() -> Self {
        Self {
            pinning: 1e-6,
            smoothing: 1e-10,
            continuation: ContinuationSettings { initial_step: 0.02, max_step: 0.1, ..Default::default() },
            contact: None,
            two_level: true,
        }
    }
}

/// Constitutive laws (Γ1, Γ2) from the parameters.
pub fn laws(params: &Parameters) -> [Membrane; 2] {
    let young = params.young.expect("a membrane law is needed for deflated states");
    let nu = params.poisson.expect("a membrane law is needed for deflated states");
    [Membrane::new(young[0], nu, params.gamma1), Membrane::new(young[1], nu, params.gamma2)]
}

/// The current-state model on the reference state `reference`, with its
/// unknowns initialised to the reference solution (the state at Ṽ = 1).
pub fn current_model(reference: &ReferenceState, laws: [Membrane; 2], pinning: f64) -> (Model, Vec<f64>) {
    let rm = &reference.model;
    let shape = reference.shape();
    let layout = Layout::new(rm.layout.elements, [false, false, true], rm.layout.container_radius);
    let caps = Caps::membrane(laws, [shape.curves[EXPOSED].clone(), shape.curves[SUBMERGED].clone()]);
    let spacing = [Spacing::Uniform, Spacing::Uniform, rm.spacing[2].clone()];
    let mut model = Model::new(layout, rm.physics.clone(), caps, spacing);
    let mut x = vec![0.0; model.layout.dim()];
    model.layout.set_shape(&shape, &mut x);
    x[model.layout.p_index()] = reference.x[rm.layout.p_index()];
    x[model.layout.q_index()] = reference.x[rm.layout.q_index()];
    if let Some(m) = rm.layout.mean_index(MENISCUS) {
        x[model.layout.mean_index(MENISCUS).expect("Γ3 equidistributed")] = reference.x[m];
    }
    // The reference is the state at Ṽ = 1 exactly, up to the pinning's
    // tension: the consistency load is taken without it.
    model.set_pinning(0.0);
    model.set_consistency_load(&x);
    model.set_pinning(pinning);
    (model, x)
}

/// Mean segment length of the caps of `shape` (the reference one sets the
/// contact scales).
pub fn mean_cap_segment(shape: &crate::geometry::Shape) -> f64 {
    let (mut total, mut count) = (0.0, 0);
    for pts in &shape.curves[..2] {
        for w in pts.windows(2) {
            total += w[0].distance(w[1]);
            count += 1;
        }
    }
    total / count as f64
}

/// A converged current state handed to the caller.
pub struct CurrentState<'a> {
    /// Index of the requested Ṽ; `None` for the last converged state of a
    /// path that stopped short (handed over for diagnosis, at its own Ṽ).
    pub index: Option<usize>,
    /// The model (its physics holds this Ṽ).
    pub model: &'a Model,
    /// Converged unknowns.
    pub x: &'a [f64],
    /// Effort since the start of the path.
    pub stats: &'a Stats,
    /// What the path between the stops ran on.
    pub path: PathRecord,
}

/// The mesh and model an evaporation path followed between its stops (a
/// two-level path: its coarse mesh's; each stop is then converged and
/// sharpened on the full mesh). Its snap-throughs ([`Stats::snaps`]) are
/// those of this path: a fold that only a finer mesh or non-penetration
/// makes is not on it (docs/method.md §5, "Where a snap-through is seen").
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub struct PathRecord {
    /// Elements per curve (Γ1, Γ2, Γ3).
    pub elements: [usize; 3],
    /// Whether it had non-penetration.
    pub contact: bool,
}

/// Follow the evaporation path through `volume_ratios` (ordered away from 1,
/// as [`crate::config::Problem`] keeps them), calling `on_state` for each.
/// With [`EvaporationOptions::two_level`] and a fine enough mesh, the path
/// runs on a coarse mesh; should that fail anywhere, the requested
/// states not yet handed over are computed by the path on the full mesh.
/// With contact the reference state must be intersection-free
/// ([`ContinuationError::CrossingStart`] otherwise).
pub fn evaporate(
    reference: &ReferenceState,
    laws: [Membrane; 2],
    volume_ratios: &[f64],
    opts: &EvaporationOptions,
    on_state: impl FnMut(CurrentState<'_>),
) -> Result<Stats, ContinuationError> {
    // The barrier keeps pairs apart that start apart; it cannot undo a
    // crossing it is handed (the reference solve has no contact).
    if opts.contact.is_some()
        && let Some(c) = crate::state::crossings(&reference.shape()).first()
    {
        return Err(ContinuationError::CrossingStart { curve_a: c.curve_a, curve_b: c.curve_b, r: c.r, z: c.z });
    }
    evaporate_on(reference, coarse_elements(reference, opts), laws, volume_ratios, opts, on_state)
}

/// Largest |V_sil/V0 − target| of a state reported by
/// [`evaporate_to_silhouettes`]: the Ṽ that `fit --volumes` writes are
/// rounded to 1e-4 (a photo's volume is measured to ≈ 2e-4), and where a
/// contact fold hides volume its V_sil varies by ≈ 3e-5 from one path to
/// the next (the fold's nearby minima), which a tolerance of 1e-6 chased
/// for eight paths in 4 of 34 scan cases.
pub const SILHOUETTE_TOLERANCE: f64 = 1e-4;

/// Most paths [`evaporate_to_silhouettes`] runs before it gives up.
pub const SILHOUETTE_ROUNDS: usize = 8;

/// [`evaporate`] to the states whose side-view silhouettes have the volume
/// ratios `targets` (ordered away from 1): V_sil/V0 =
/// [`Shape::silhouette_volume`] / V0, what `extract` measures from a photo,
/// above Ṽ where a dimple or a fold is hidden from the side. Each target's
/// Ṽ is found by the secant method on whole paths: the first path stops
/// at Ṽ = the targets; where a state's silhouette misses its target by
/// more than [`SILHOUETTE_TOLERANCE`], the path runs again to the secant's
/// Ṽ (the first correction Ṽ − (V_sil/V0 − target)), at most
/// [`SILHOUETTE_ROUNDS`] times. `on_state` sees each state once, when it
/// and every state before it on its path hit their targets (`index` is
/// the target's); the stats passed along and returned are the sums over
/// the paths run.
pub fn evaporate_to_silhouettes(
    reference: &ReferenceState,
    laws: [Membrane; 2],
    targets: &[f64],
    opts: &EvaporationOptions,
    mut on_state: impl FnMut(CurrentState<'_>),
) -> Result<Stats, ContinuationError> {
    let v0 = reference.model.physics.drop_volume;
    let mut guesses = targets.to_vec();
    // (Ṽ, V_sil/V0) of each target's states so far.
    let mut tried: Vec<Vec<(f64, f64)>> = vec![Vec::new(); targets.len()];
    let (mut spent, mut reported) = (Stats::default(), 0);
    for round in 1..=SILHOUETTE_ROUNDS {
        let mut all_hit = true;
        // The earlier rounds' effort, not their paths' snap-throughs.
        let before = spent.effort();
        let stats = evaporate(reference, laws, &guesses, opts, |s| {
            let mut stats = s.stats.clone();
            stats.absorb(&before);
            let Some(i) = s.index else {
                // A stopped path's last state, for diagnosis.
                return on_state(CurrentState { stats: &stats, ..s });
            };
            let silhouette = s.model.layout.shape(s.x).silhouette_volume() / v0;
            tried[i].push((guesses[i], silhouette));
            all_hit &= (silhouette - targets[i]).abs() <= SILHOUETTE_TOLERANCE;
            if all_hit && i >= reported {
                reported = i + 1;
                on_state(CurrentState { stats: &stats, ..s });
            }
        });
        spent = before;
        spent.absorb(&stats?);
        if reported == targets.len() {
            return Ok(spent);
        }
        for (i, t) in tried.iter().enumerate().skip(reported) {
            let &(v, sil) = t.last().expect("every target's state was reached");
            let step = match t.len() {
                1 => sil - targets[i],
                n => {
                    let (v_prev, sil_prev) = t[n - 2];
                    let slope = (sil - sil_prev) / (v - v_prev);
                    // A secant outside [0.2, 5] (noise, a jump of the fold)
                    // falls back to the first correction.
                    (sil - targets[i]) / if (0.2..=5.0).contains(&slope) { slope } else { 1.0 }
                }
            };
            guesses[i] = v - step;
        }
        // The stops stay ordered away from 1 and distinct.
        for i in 1..guesses.len() {
            let gap = 1e-9 * (guesses[i - 1] - 1.0).signum();
            if (guesses[i] - guesses[i - 1]) * gap.signum() <= 0.0 {
                guesses[i] = guesses[i - 1] + gap;
            }
        }
        log(|| format!("  silhouette round {round}: stops {guesses:?}"));
    }
    let i = reported;
    let &(volume_ratio, silhouette) = tried[i].last().expect("a target tried");
    Err(ContinuationError::Silhouette { target: targets[i], volume_ratio, silhouette, rounds: SILHOUETTE_ROUNDS })
}

/// [`evaporate`] with the two-level path's plan given (`None`: the
/// single-level path).
fn evaporate_on(
    reference: &ReferenceState,
    plan: Option<Plan>,
    laws: [Membrane; 2],
    volume_ratios: &[f64],
    opts: &EvaporationOptions,
    mut on_state: impl FnMut(CurrentState<'_>),
) -> Result<Stats, ContinuationError> {
    let mut done = vec![false; volume_ratios.len()];
    let mut spent = Stats::default();
    if let Some(plan) = plan {
        match two_level(reference, &plan, laws, volume_ratios, opts, &mut on_state, &mut done) {
            Ok(stats) => return Ok(stats),
            Err(stats) => {
                log(|| "  two-level path failed: the path on the full mesh takes over".into());
                spent = Stats { fallbacks: stats.fallbacks + 1, ..stats.effort() };
            }
        }
    }
    let rest: Vec<f64> = volume_ratios.iter().zip(&done).filter(|(_, d)| !**d).map(|(v, _)| *v).collect();
    let index_of = |j: usize| volume_ratios.iter().position(|v| *v == rest[j]);
    let mut stats = single_level(reference, laws, &rest, opts, |st| {
        let mut stats = st.stats.clone();
        stats.absorb(&spent);
        on_state(CurrentState { index: st.index.and_then(index_of), stats: &stats, ..st })
    })?;
    stats.absorb(&spent);
    Ok(stats)
}

/// Smoothing ε at which a two-level path hands a requested state from the
/// coarse mesh to the full one: after the lowering's first stage below the
/// path ε, its costly part (at ε = 1e-3 the slack of Γ2 sits in a few
/// compressed elements at the triple line, at 1e-4 it has formed the fold:
/// 39 of the benchmark path's 151 Newton iterations at N = 200), done on
/// the coarse mesh. At 1e-5 the benchmark path is as fast, but the full
/// mesh failed to converge the handed-over state at 4 of 144 sweep points
/// (D = 0.6, γ2 = 1.96), which 1e-4 converges in 9–12 iterations.
pub const HANDOVER_SMOOTHING: f64 = 1e-4;

/// Elements per curve of a two-level path's coarse mesh.
pub const COARSE_ELEMENTS: usize = 25;

/// Smoothing ε at which a two-level contact path hands a requested state
/// to the full mesh: after the lowering's first (thousandfold) stage, the
/// costly one, where the slack of Γ2 folds and presses against itself, Γ1
/// and Γ3. At ε = 1e-4 the pressed fold of the coarser mesh (d̂ scales with
/// it) is not the full mesh's, and the full mesh took as long to lower it
/// again (docs/method.md §4, "Two-level contact path").
pub const CONTACT_HANDOVER_SMOOTHING: f64 = 1e-6;

/// Fewest elements per curve of a two-level contact path's coarser mesh
/// with contact: from 200 on the single-level contact path's lowering
/// takes its thousandfold stages (from 100 onto 200, handed over as from
/// 200, the benchmark path took 0.8 of the time and every state ended
/// 4.4e-7 … 6.2e-7 higher in energy; from 50 or 25 the full mesh did not
/// converge the mapped state). Also the fewest elements of a full mesh on
/// which a contact path's coarse levels run without contact: at N = 100
/// that saves nothing (the path's iterations are cheap there: 0.050 against
/// 0.048 s on four draws of the benchmark).
pub const CONTACT_COARSE_ELEMENTS: usize = 200;

/// The coarser meshes of a two-level path and the smoothing ε at which
/// each requested state is handed from one to the next.
#[derive(Clone, Debug, PartialEq)]
struct Plan {
    /// Elements per curve of each mesh below the full one, coarsest first.
    meshes: Vec<usize>,
    /// ε of the handover ([`HANDOVER_SMOOTHING`], or
    /// [`CONTACT_HANDOVER_SMOOTHING`] with contact on the coarser meshes,
    /// or the path ε with contact on the full mesh only).
    handover: f64,
    /// Whether the coarse mesh lowers the pinning η to the model's too, so
    /// that the full mesh lowers ε only (with contact on the coarser
    /// meshes: lowering η at a pressed fold of the full mesh after the
    /// handover stalled for thousands of iterations at some points; on the
    /// coarse mesh it takes a few). With contact on the full mesh only, the
    /// full mesh lowers both, as the single-level path does (η lowered on
    /// the coarse path first: twenty draws median 103 against 72 ms).
    lower_pinning: bool,
    /// Whether the coarser meshes carry non-penetration too (without it,
    /// only the full mesh does).
    coarse_contact: bool,
}

/// The two-level path of `opts` on `reference`, if it asks for one and the
/// mesh allows it (each mesh list: doubled while at most half the full
/// mesh's smallest curve). Without contact, when every curve has at least
/// four times [`COARSE_ELEMENTS`]: the path's mesh of [`COARSE_ELEMENTS`]
/// per curve, handing over at [`HANDOVER_SMOOTHING`]. With contact, when
/// every curve has at least twice [`CONTACT_COARSE_ELEMENTS`]: the path's
/// mesh of [`CONTACT_COARSE_ELEMENTS`], handing over at
/// [`CONTACT_HANDOVER_SMOOTHING`]; below that, down to
/// [`CONTACT_COARSE_ELEMENTS`], the path of [`COARSE_ELEMENTS`] without
/// contact, handing over at the path ε, where the path's states have no
/// contact pair within d̂ yet (the fold forms in the lowering's first
/// stage, on the full mesh; a mapped state that crosses falls back). A
/// handover below the path ε there (a coarse lowering without contact to
/// 3e-4 or 1e-4) left the full mesh ≈ 190 iterations against 141.
fn coarse_elements(reference: &ReferenceState, opts: &EvaporationOptions) -> Option<Plan> {
    let smallest = *reference.model.layout.elements.iter().min().expect("three curves");
    let path_smoothing = opts.continuation.path_smoothing;
    if !opts.two_level || path_smoothing <= opts.smoothing {
        return None;
    }
    let doubled =
        |c: usize| std::iter::successors(Some(c), |n| Some(2 * n)).take_while(|n| 2 * n <= smallest).collect();
    let contact = opts.contact.is_some();
    // A path at (or below) the handover ε throughout is the plain path; at
    // the full mesh a lowering follows the handover.
    let smoothed_path = |handover: f64| opts.smoothing < handover && path_smoothing > handover;
    if !contact {
        let fits = smoothed_path(HANDOVER_SMOOTHING) && smallest >= 4 * COARSE_ELEMENTS;
        let plan = Plan {
            meshes: doubled(COARSE_ELEMENTS),
            handover: HANDOVER_SMOOTHING,
            lower_pinning: false,
            coarse_contact: false,
        };
        return fits.then_some(plan);
    }
    if smallest >= 2 * CONTACT_COARSE_ELEMENTS {
        let plan = Plan {
            meshes: doubled(CONTACT_COARSE_ELEMENTS),
            handover: CONTACT_HANDOVER_SMOOTHING,
            lower_pinning: true,
            coarse_contact: true,
        };
        return smoothed_path(CONTACT_HANDOVER_SMOOTHING).then_some(plan);
    }
    let plan = Plan {
        meshes: doubled(COARSE_ELEMENTS),
        handover: path_smoothing,
        lower_pinning: false,
        coarse_contact: false,
    };
    (smallest >= CONTACT_COARSE_ELEMENTS).then_some(plan)
}

/// One mesh of a two-level path that converges the handed-over states:
/// its model (the unknowns at Ṽ = 1 beside it), its solver and its
/// reference curves.
struct Level {
    model: Model,
    start: Vec<f64>,
    cont: Continuation,
    reference: Shape,
}

impl Level {
    fn new(
        reference: &ReferenceState,
        laws: [Membrane; 2],
        opts: &EvaporationOptions,
        settings: ContinuationSettings,
        contact: bool,
    ) -> Self {
        let (mut model, start) = current_model(reference, laws, opts.pinning);
        if let Some(c) = opts.contact.as_ref().filter(|_| contact) {
            enable_contact(&mut model, reference, c, &start);
        }
        let cont = Continuation::new(&model, settings);
        Self { model, start, cont, reference: reference.shape() }
    }

    /// The state `x` of `from` (on the reference curves `from_ref`) mapped
    /// onto this mesh and converged at the handover ε and `pinning`; the
    /// consistency load's weights from it, as the single-level path takes
    /// them from its last path state (at Ṽ = 1 the path has not moved and
    /// they stay 1). With contact the mapped state must not cross, the
    /// candidates are rebuilt at it, and a solve that does not converge
    /// hands on its last iterate.
    fn converge(&mut self, from: &Model, x: &[f64], from_ref: &Shape, pinning: f64) -> Result<Vec<f64>, NewtonError> {
        let volume = from.physics.drop_volume;
        let mut y = self.start.clone();
        prolong(from, x, from_ref, &self.model, &self.reference, &mut y);
        if self.model.contact().is_some() {
            // The finer polyline is inscribed in the coarser one: it can
            // cut a corner through a pressed neighbour.
            if let Some(c) = crate::state::crossings(&self.model.layout.shape(&y)).first() {
                let crossing = InvalidState::Crossing { curve_a: c.curve_a, curve_b: c.curve_b };
                log(|| format!("  two-level: the mapped state is invalid: {crossing}"));
                return Err(NewtonError::InvalidStart(crossing));
            }
            self.cont.refresh(&mut self.model, &y);
        }
        self.model.physics.set(Parameter::DropVolume, volume);
        // The level's path ε is the handover's.
        self.model.physics.smoothing = self.cont.settings.path_smoothing;
        self.model.set_pinning(pinning);
        if volume != 1.0 {
            self.model.update_consistency_weights(&y);
        }
        let converged = self.cont.solve(&mut self.model, &mut y);
        log(|| {
            let n = self.model.layout.elements;
            format!(
                "  two-level: state at {volume} converged on {n:?} elements: {:?}",
                converged.as_ref().map(|r| r.iterations)
            )
        });
        match converged {
            // A fold mapped onto a finer mesh has a small Newton basin at
            // the handover ε; the next mesh, or the full mesh's lowering
            // with its retries, starts from the last iterate instead (a
            // failure there falls back to the single-level path). A state
            // that cannot be evaluated is no start.
            Err(e) if self.model.contact().is_some() && !matches!(e, NewtonError::InvalidStart(_)) => {
                log(|| format!("  two-level: not converged at the handover ({e}): handed on from the last iterate"));
            }
            converged => {
                converged?;
            }
        }
        if volume != 1.0 {
            self.model.update_consistency_weights(&y);
        }
        Ok(y)
    }
}

/// The two-level path: the whole path, and each requested state's lowering
/// down to the plan's handover ε (at the path pinning, or lowered to the
/// model's with `lower_pinning`), on the
/// coarsest of its meshes; each such state mapped onto the next mesh
/// ([`prolong`]) and converged there, up to the full mesh, where it is
/// lowered to the model's ε and η (nested iteration: each mapping doubles
/// the elements, the last one onto the full mesh less than quadruples
/// them). `done` marks the requested states handed over;
/// `Err` carries the effort when the path failed on any mesh.
fn two_level(
    reference: &ReferenceState,
    plan: &Plan,
    laws: [Membrane; 2],
    volume_ratios: &[f64],
    opts: &EvaporationOptions,
    on_state: &mut impl FnMut(CurrentState<'_>),
    done: &mut [bool],
) -> Result<Stats, Stats> {
    let (meshes, handover) = (&plan.meshes, plan.handover);
    let resampled = |n: usize| crate::reference::resampled(reference, [n; 3], opts.continuation.clone());
    let coarse = resampled(meshes[0]).map_err(|_| Stats::default())?;
    // The pinning of the coarse path's stops and of the handover: the
    // path's, or with `lower_pinning` the model's.
    let pinning = if plan.lower_pinning { opts.pinning } else { opts.continuation.path_pinning.max(opts.pinning) };
    let coarse_opts = EvaporationOptions {
        smoothing: handover,
        pinning,
        two_level: false,
        contact: opts.contact.clone().filter(|_| plan.coarse_contact),
        ..opts.clone()
    };
    let settings =
        ContinuationSettings { path_smoothing: handover, path_pinning: pinning, ..opts.continuation.clone() };
    let mut between = Vec::new();
    for &n in &meshes[1..] {
        let r = resampled(n).map_err(|_| Stats::default())?;
        between.push(Level::new(&r, laws, opts, settings.clone(), plan.coarse_contact));
    }
    let mut full = Level::new(reference, laws, opts, settings, true);
    let coarse_shape = coarse.shape();
    let mut between_effort = Stats::default();
    let mut failed = false;
    let coarse_stats = single_level(&coarse, laws, volume_ratios, &coarse_opts, |st| {
        let Some(k) = st.index.filter(|_| !failed) else { return };
        // Up the meshes to the full one.
        let mut state = (st.model, st.x.to_vec(), &coarse_shape);
        for level in &mut between {
            let before = level.cont.stats.newton_iterations;
            let converged = level.converge(state.0, &state.1, state.2, pinning);
            between_effort.newton_iterations += level.cont.stats.newton_iterations - before;
            let Ok(y) = converged else {
                failed = true;
                return;
            };
            state = (&level.model, y, &level.reference);
        }
        let Ok(mut x) = full.converge(state.0, &state.1, state.2, pinning) else {
            failed = true;
            return;
        };
        full.model.physics.smoothing = opts.smoothing;
        full.model.set_pinning(opts.pinning);
        let coarse_effort = on_coarser_meshes(st.stats, &between_effort);
        let volume = st.model.physics.drop_volume;
        let lowered =
            full.cont.natural_path(&mut full.model, Parameter::DropVolume, &[volume], &mut x, |_, m, x, s| {
                let mut stats = s.clone();
                stats.absorb(&coarse_effort);
                on_state(CurrentState { index: Some(k), model: m, x, stats: &stats, path: st.path });
                done[k] = true;
            });
        failed = lowered.is_err();
    });
    let mut stats = full.cont.stats.clone();
    stats.absorb(&on_coarser_meshes(&coarse_stats.unwrap_or_default(), &between_effort));
    if failed || done.iter().any(|d| !d) { Err(stats) } else { Ok(stats) }
}

/// The effort of the coarse path and of the convergences between it and
/// the full mesh, all counted as on the coarser meshes.
fn on_coarser_meshes(path: &Stats, between: &Stats) -> Stats {
    let mut effort = path.clone();
    effort.absorb(between);
    effort.coarse_newton_iterations = effort.newton_iterations;
    effort
}

/// The coarse current state `xc` of the model `coarse` (on the reference
/// curves `coarse_ref`) mapped onto the unknowns `x` of `fine` (on
/// `fine_ref`): the caps' nodes are material points and are placed by
/// reference arc length, Γ3's by its equidistribution weights, linearly
/// between coarse nodes; p and q are copied and Γ3's mean length reset.
pub fn prolong(coarse: &Model, xc: &[f64], coarse_ref: &Shape, fine: &Model, fine_ref: &Shape, x: &mut [f64]) {
    let shape = coarse.layout.shape(xc);
    let curves: [Vec<Point>; 3] = std::array::from_fn(|c| {
        if c == MENISCUS {
            let (nc, nf) = (coarse.layout.elements[c], fine.layout.elements[c]);
            resample(&coarse.spacing[c].fractions(nc), &shape.curves[c], &fine.spacing[c].fractions(nf))
        } else {
            let s0 = crate::state::reference_arclength;
            resample(&s0(&coarse_ref.curves[c]), &shape.curves[c], &s0(&fine_ref.curves[c]))
        }
    });
    fine.layout.set_shape(&Shape { curves }, x);
    x[fine.layout.p_index()] = xc[coarse.layout.p_index()];
    x[fine.layout.q_index()] = xc[coarse.layout.q_index()];
    fine.init_means(x);
}

/// Switch on non-penetration in `model` (on the mesh of `reference`, at
/// the state `x`): d̂, the search margin and the near distance scale with
/// the caps' mean reference segment length.
fn enable_contact(model: &mut Model, reference: &ReferenceState, c: &ContactOptions, x: &[f64]) {
    let h = mean_cap_segment(&reference.shape());
    model.enable_contact(Barrier::new(c.distance * h, c.stiffness), c.margin * h, 0.5 * h, x);
}

/// The path on the mesh of `reference` ([`evaporate`] without the coarse level).
fn single_level(
    reference: &ReferenceState,
    laws: [Membrane; 2],
    volume_ratios: &[f64],
    opts: &EvaporationOptions,
    mut on_state: impl FnMut(CurrentState<'_>),
) -> Result<Stats, ContinuationError> {
    let (mut model, mut x) = current_model(reference, laws, opts.pinning);
    model.physics.smoothing = opts.smoothing;
    if let Some(c) = &opts.contact {
        enable_contact(&mut model, reference, c, &x);
    }
    let path = PathRecord { elements: model.layout.elements, contact: opts.contact.is_some() };
    let mut cont = Continuation::new(&model, opts.continuation.clone());
    // Ṽ = 1: the reference is the solution up to the pinning's tension;
    // converge it in the current model.
    cont.solve(&mut model, &mut x).map_err(|source| ContinuationError::Failed {
        parameter: Parameter::DropVolume,
        reached: 1.0,
        target: 1.0,
        source,
    })?;
    // Two monotone legs from Ṽ = 1: deflation, then inflation if asked.
    let below: Vec<f64> = volume_ratios.iter().copied().filter(|v| *v <= 1.0).collect();
    let above: Vec<f64> = volume_ratios.iter().copied().filter(|v| *v > 1.0).collect();
    let start = x.clone();
    for (leg, stops) in [below, above].into_iter().enumerate() {
        if stops.is_empty() {
            continue;
        }
        if leg == 1 {
            x = start.clone();
            model.physics.set(Parameter::DropVolume, 1.0);
        }
        let index_of = |v: f64| volume_ratios.iter().position(|w| *w == v);
        let result = cont.natural_path(&mut model, Parameter::DropVolume, &stops, &mut x, |k, m, x, stats| {
            on_state(CurrentState { index: index_of(stops[k]), model: m, x, stats, path })
        });
        if let Err(e) = result {
            // The candidates may have been built around a later, failed
            // iterate: rebuild them at the state handed out.
            model.refresh_contact(&x);
            let stats = cont.stats.clone();
            on_state(CurrentState { index: None, model: &model, x: &x, stats: &stats, path });
            return Err(e);
        }
    }
    Ok(cont.stats.clone())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reference::{ReferenceOptions, solve};

    #[test]
    fn below_400_elements_the_contact_path_hands_over_the_single_level_contact_state_at_the_path_smoothing() {
        // Below 2 × CONTACT_COARSE_ELEMENTS the coarse path runs without
        // contact and hands each stop to the full mesh at the path ε: that
        // is the contact path only while no pair is within d̂ there (the
        // fold forms in the lowering, on the full mesh). With the model's ε
        // and η set to the path's (nothing lowered after the handover), the
        // handed-over state of the benchmark at Ṽ = 0.4, N = 200, must be
        // the single-level contact path's to solver tolerance, and its
        // closest pair outside d̂.
        let p = crate::bench::evaporation_case();
        let reference = solve(&p, &ReferenceOptions::new([200; 3])).unwrap();
        let mut opts = EvaporationOptions { contact: Some(ContactOptions::default()), ..Default::default() };
        let plan = coarse_elements(&reference, &opts).expect("a two-level plan at N = 200 with contact");
        assert_eq!((&plan.meshes[..], plan.coarse_contact), (&[25, 50, 100][..], false));
        assert_eq!(plan.handover, opts.continuation.path_smoothing);
        opts.smoothing = opts.continuation.path_smoothing;
        opts.pinning = opts.continuation.path_pinning;
        let run = |plan: Option<Plan>| {
            let mut out = None;
            let stats = evaporate_on(&reference, plan, laws(&p), &[0.4], &opts, |s| {
                let cm = s.model.contact().expect("contact on the full mesh");
                let shape = s.model.layout.shape(s.x);
                let closest = cm.candidates.iter().map(|q| q.distance(&shape)).fold(f64::INFINITY, f64::min);
                out = Some((s.x.to_vec(), closest / cm.barrier.d_hat, s.path));
            })
            .unwrap();
            (out.expect("the state at Ṽ = 0.4"), stats)
        };
        let ((two, closest, path), stats) = run(Some(plan));
        let ((single, _, single_path), _) = run(None);
        // Each state says what its path ran on: here the coarse mesh
        // without contact, on which no contact event can be seen.
        assert_eq!(path, PathRecord { elements: [25; 3], contact: false });
        assert_eq!(single_path, PathRecord { elements: [200; 3], contact: true });
        let dx = two.iter().zip(&single).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        println!(
            "handed over with {} Newton iterations on the full mesh ({} coarse); closest pair at {closest:.3} d̂; \
             the single-level state {dx:.2e} away",
            stats.newton_iterations - stats.coarse_newton_iterations,
            stats.coarse_newton_iterations
        );
        assert_eq!(stats.fallbacks, 0);
        assert!(closest > 1.0, "a pair within d̂ at the path ε: {closest:.3} d̂");
        // Measured: 1.7e-9 (both are path states, converged to the path
        // steps' tolerance; the mesh N = 200 → 400 moves the nodes by 1e-3).
        assert!(dx < 1e-7, "the handed-over state is {dx:.2e} from the single-level contact path's");
    }

    #[test]
    fn a_contact_path_refuses_a_reference_that_crosses_and_the_paper_model_takes_it() {
        // The benchmark reference (N = 50) with Γ3's last free node (next
        // to the triple line) moved into the drop, through Γ1 or Γ2: the
        // barrier could not undo that crossing, so a contact path stops at
        // once naming it, before any state; without contact (the source
        // paper's model) it starts.
        let p = crate::bench::evaporation_case();
        let mut reference = solve(&p, &ReferenceOptions::new([50; 3])).unwrap();
        let mut shape = reference.shape();
        let m = shape.curves[MENISCUS].len();
        let t = shape.curves[MENISCUS][m - 1];
        shape.curves[MENISCUS][m - 2] = Point { r: 0.5 * t.r, z: t.z };
        reference.model.layout.set_shape(&shape, &mut reference.x);
        assert!(!crate::state::crossings(&reference.shape()).is_empty(), "the moved node must cross");
        let mut called = false;
        let opts = EvaporationOptions { contact: Some(ContactOptions::default()), ..Default::default() };
        let r = evaporate(&reference, laws(&p), &[0.9], &opts, |_| called = true);
        let Err(e @ ContinuationError::CrossingStart { .. }) = r else { panic!("not refused: {r:?}") };
        println!("{e}");
        assert!(e.to_string().contains("gamma3") && !called);
        let r = evaporate(&reference, laws(&p), &[0.99], &EvaporationOptions::default(), |_| {});
        assert!(!matches!(r, Err(ContinuationError::CrossingStart { .. })), "the paper's model was refused: {r:?}");
    }

    #[test]
    fn a_failing_two_level_path_hands_the_remaining_states_to_the_single_level_one() {
        // Coarse meshes too coarse to carry the benchmark path (3 and 6
        // elements per curve): the two-level path reaches Ṽ = 0.75 and
        // fails on the way to 0.4; every requested state must still come,
        // once, in order, the rest from the single-level path, with the
        // failed attempt's effort counted.
        let p = crate::bench::evaporation_case();
        let reference = solve(&p, &ReferenceOptions::new([100; 3])).unwrap();
        let ratios = [0.75, 0.4];
        let run = |plan: Option<Plan>| {
            let mut states = Vec::new();
            let stats = evaporate_on(&reference, plan, laws(&p), &ratios, &EvaporationOptions::default(), |s| {
                states.push((s.index, s.x.to_vec()))
            })
            .unwrap();
            (states, stats)
        };
        let (single, single_stats) = run(None);
        let (fallen, fallen_stats) = run(Some(Plan {
            meshes: vec![3, 6],
            handover: HANDOVER_SMOOTHING,
            lower_pinning: false,
            coarse_contact: false,
        }));
        assert_eq!(fallen.iter().map(|s| s.0).collect::<Vec<_>>(), vec![Some(0), Some(1)]);
        assert!(fallen_stats.coarse_newton_iterations > 0, "the coarse attempt's effort is counted");
        assert_eq!((fallen_stats.fallbacks, single_stats.fallbacks), (1, 0));
        assert!(fallen_stats.newton_iterations > single_stats.newton_iterations);
        let d: Vec<f64> = fallen
            .iter()
            .zip(&single)
            .map(|((_, a), (_, b))| a.iter().zip(b).map(|(u, v)| (u - v).abs()).fold(0.0, f64::max))
            .collect();
        println!("states differ from the single-level ones by {:.2e} and {:.2e}", d[0], d[1]);
        // Measured: Ṽ = 0.75 handed over by the two-level path (6e-8, its
        // usual difference), Ṽ = 0.4 by the single-level path after the
        // fallback (2e-14: the same path but for the stop at 0.75).
        assert!(d[0] < 1e-6, "the two-level state differs by {:.2e}", d[0]);
        assert!(d[1] < 1e-10, "Ṽ = 0.4 did not come from the single-level path: {:.2e}", d[1]);
    }
}
