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
//! Reference: SPEC §4 (quasi-static evaporation); source paper §3.4.2.

use crate::assembly::{Caps, Layout, Model, Parameter};
use crate::config::Parameters;
use crate::energy::contact::Barrier;
use crate::energy::membrane::Membrane;
use crate::energy::regularisation::Spacing;
use crate::geometry::{EXPOSED, MENISCUS, SUBMERGED};
use crate::reference::ReferenceState;
use crate::solver::continuation::{Continuation, ContinuationError, ContinuationSettings, Stats};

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
}

/// Follow the evaporation path through `volume_ratios` (ordered away from 1,
/// as [`crate::config::Problem`] keeps them), calling `on_state` for each.
pub fn evaporate(
    reference: &ReferenceState,
    laws: [Membrane; 2],
    volume_ratios: &[f64],
    opts: &EvaporationOptions,
    mut on_state: impl FnMut(CurrentState<'_>),
) -> Result<Stats, ContinuationError> {
    let (mut model, mut x) = current_model(reference, laws, opts.pinning);
    model.physics.smoothing = opts.smoothing;
    if let Some(c) = &opts.contact {
        let h = mean_cap_segment(&reference.shape());
        model.enable_contact(Barrier::new(c.distance * h, c.stiffness), c.margin * h, 0.5 * h, &x);
    }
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
            on_state(CurrentState { index: index_of(stops[k]), model: m, x, stats })
        });
        if let Err(e) = result {
            // The candidates may have been built around a later, failed
            // iterate: rebuild them at the state handed out.
            model.refresh_contact(&x);
            let stats = cont.stats.clone();
            on_state(CurrentState { index: None, model: &model, x: &x, stats: &stats });
            return Err(e);
        }
    }
    Ok(cont.stats.clone())
}
