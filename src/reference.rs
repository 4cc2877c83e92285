//! The reference (membrane-free) state: a liquid lens floating on the oil
//! with its outer meniscus, stationary point of
//!
//! L0 = γ1|Γ1| + γ2|Γ2| + |Γ3| − 2πR sin θw z_w + Bo·D·M_d + Bo·M_ℓ − p(V_d − 1) − q(V_ℓ − πR²h)
//!
//! with every curve equidistributed (see [`crate::energy::regularisation`]).
//!
//! Route (SPEC §4): the exact lens at Bo = 0, θw = 0 ([`crate::analytic::Lens`])
//! sampled at equal arc length, one Newton solve to the discrete lens, then
//! pseudo-arclength continuation in θw at Bo = 0 and in Bo at the target θw
//! (again with at least 16 steps each where that ends on a saddle).
//! A turning point of the Bo branch means the drop sinks: no floating state
//! exists past the critical Bond number, which is reported instead of a
//! shape. Final states are checked against the floor and the wall.
//!
//! Reference: SPEC §3–§5; source paper §3.4.1.

use crate::analytic::Lens;
use crate::assembly::{Caps, Layout, Model, Parameter, Physics};
use crate::config::Parameters;
use crate::energy::regularisation::Spacing;
use crate::geometry::{MENISCUS, Point, SUBMERGED, Shape};
use crate::solver::continuation::{Continuation, ContinuationError, ContinuationSettings, Stats};
use crate::solver::newton::NewtonError;

/// Why no reference state is returned.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ReferenceError {
    /// The Bo branch folds: a heavy drop sinks past Bo*.
    #[error(
        "no floating equilibrium beyond Bo* = {critical:.4}: the branch of floating states folds back there (the drop sinks)"
    )]
    NoFloatingEquilibrium {
        /// Critical Bond number of the fold.
        critical: f64,
    },
    /// The Bo branch folds, but the drop reaches the floor before the fold:
    /// it rests on the floor from `bond` on, and the fold's states lie below it.
    #[error(
        "no floating equilibrium beyond Bo = {bond:.4}: the drop reaches the floor there, before the branch of floating states folds back (at Bo* = {critical:.4})"
    )]
    FloorBeforeFold {
        /// Bond number at which the drop's lowest point reaches the floor
        /// (to 1e-4 relative).
        bond: f64,
        /// Critical Bond number of the fold beyond it.
        critical: f64,
    },
    /// The drop reaches the container floor.
    #[error("the drop touches the floor (lowest point z = {z:.4}){at}")]
    TouchesFloor {
        /// Lowest height of Γ2.
        z: f64,
        /// Where along the route.
        at: String,
    },
    /// The drop reaches the container wall.
    #[error("the drop touches the wall (widest radius {r:.4} ≥ R = {}){at}", crate::config::Num(*radius))]
    TouchesWall {
        /// Widest radius of the drop.
        r: f64,
        /// Container radius.
        radius: f64,
        /// Where along the route.
        at: String,
    },
    /// The oil surface reaches the floor: not enough oil.
    #[error("the oil surface reaches the floor (lowest point z = {z:.4}): the oil layer is too thin")]
    OilDewets {
        /// Lowest height of Γ3.
        z: f64,
    },
    /// Newton or continuation failed.
    #[error("reference solve failed during {stage}: {source}")]
    Solver {
        /// Which stage of the route.
        stage: &'static str,
        /// The failure.
        source: SolverFailure,
    },
}

/// A Newton or continuation failure.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum SolverFailure {
    /// One Newton solve.
    #[error(transparent)]
    Newton(#[from] NewtonError),
    /// A continuation.
    #[error(transparent)]
    Continuation(#[from] ContinuationError),
}

/// A converged reference state.
pub struct ReferenceState {
    /// The model at the target parameters.
    pub model: Model,
    /// Converged unknowns.
    pub x: Vec<f64>,
    /// Continuation effort.
    pub stats: Stats,
}

impl ReferenceState {
    /// The three curves.
    pub fn shape(&self) -> Shape {
        self.model.layout.shape(&self.x)
    }
}

/// Physics of the reference state of `params` (V_d = `drop_volume`).
pub fn physics(params: &Parameters, drop_volume: f64) -> Physics {
    Physics {
        gamma: [params.gamma1, params.gamma2],
        bond: params.bond,
        density_ratio: params.density_ratio,
        wall_angle: params.wall_angle,
        container_radius: params.container_radius,
        drop_volume,
        oil_volume: params.oil_volume(),
        smoothing: 0.0,
        pinning: 0.0,
    }
}

/// Options of a reference solve beyond the physical parameters.
#[derive(Clone, Debug)]
pub struct ReferenceOptions {
    /// Element counts.
    pub elements: [usize; 3],
    /// Equidistribution weights of Γ1, Γ2, Γ3.
    pub spacing: [Spacing; 3],
    /// Prescribed drop volume (1 by the scaling; other values for tests of p = ∂E/∂V_d).
    pub drop_volume: f64,
    /// Continuation settings.
    pub continuation: ContinuationSettings,
}

impl ReferenceOptions {
    /// Uniform spacing, unit volume, default continuation.
    pub fn new(elements: [usize; 3]) -> Self {
        Self {
            elements,
            spacing: [Spacing::Uniform, Spacing::Uniform, Spacing::Uniform],
            drop_volume: 1.0,
            continuation: ContinuationSettings::default(),
        }
    }
}

/// Pseudo-arclength steps of the careful route (see [`solve`]).
const CAREFUL_STEPS: usize = 16;

/// Solve the reference state of `params`.
///
/// The route's first predictor aims at the target (one Newton solve per
/// continuation where the branch is mild). A big step can land on another
/// branch: with γ1 = 1.39, γ2 = 2.14, Bo = 3 the Bo step from 0 jumped at
/// N = 75…200 onto a saddle whose Γ1 passes through the meniscus, while
/// N = 50 and 400 followed the minimum. So a route that ends on a state
/// that is not a minimum is run again with at least 16 (`CAREFUL_STEPS`)
/// steps per continuation; its result is taken where it is a minimum, or
/// where it finds the fold the direct route jumped past (the drop sinks).
/// A fold (or a failure) of the direct route is confirmed before a drop is
/// declared sunk: a wide container's bath has a soft longest mode, whose
/// stiffness (j₁/R)² + Bo vanishes at Bo ≈ −(j₁/R)² next to the Bo = 0
/// start, and the direct and careful routes' first Bo steps converged past
/// that turn, "folds" at Bo* = −0.003 … −0.03 (25 of 100 random sets with
/// R = 6 … 44 stopped, every buoyant drop among them). So the Bo ladder on a flat
/// bath (`Order::BondLadder`) is tried, whose minimum is the answer; then
/// the careful route, whose state or fold ahead of the start is; a fold
/// behind the start, or a failure, gives way to the ladder's fold ahead.
///
/// A fold is a sinking drop's only where the states before it float: a
/// heavy drop in a shallow bath reaches the floor first (a random scan of
/// narrow containers: 5 of 16 "sinking" drops touched it at 0.997 Bo*),
/// and is then reported where it does ([`ReferenceError::FloorBeforeFold`],
/// [`floor_before_fold`]).
pub fn solve(params: &Parameters, opts: &ReferenceOptions) -> Result<ReferenceState, ReferenceError> {
    match solve_routes(params, opts) {
        Err(ReferenceError::NoFloatingEquilibrium { critical }) if critical > 0.0 => {
            Err(floor_before_fold(params, opts, critical).unwrap_or(ReferenceError::NoFloatingEquilibrium { critical }))
        }
        r => r,
    }
}

/// Where the drop of `params`, whose floating branch folds at `critical`,
/// reaches the floor before it: `None` if the state at 0.999 Bo* floats
/// clear of it; else the Bo at which its lowest point z_min reaches the
/// floor, by the Illinois method (regula falsi) on z_min(Bo) with a
/// reference solve per trial, to 1e-4 relative, between 0.999 Bo* and the
/// first of Bo*/2, Bo*/4, … (ten) at which it floats; where it floats at
/// none, the floor at every Bo below the fold. (z_min need not be monotone:
/// at Bo = 0 the wall angle bends a wide bath into a cap that may leave
/// too little oil under a drop that gravity's flatter bath floats.)
pub fn floor_before_fold(params: &Parameters, opts: &ReferenceOptions, critical: f64) -> Option<ReferenceError> {
    // The lowest point's height at `bond` (negative below the floor); None
    // where the state fails otherwise.
    let z_min = |bond: f64| match solve_routes(&Parameters { bond, ..params.clone() }, opts) {
        Ok(state) => Some(state.shape().min_height(SUBMERGED)),
        Err(ReferenceError::TouchesFloor { z, .. }) => Some(z),
        Err(_) => None,
    };
    let mut hi = critical * (1.0 - 1e-3);
    let mut z_hi = z_min(hi).filter(|&z| z <= 0.0)?;
    let (mut lo, mut z_lo) = (hi, z_hi);
    for _ in 0..10 {
        lo *= 0.5;
        z_lo = z_min(lo)?;
        if z_lo > 0.0 {
            break;
        }
        (hi, z_hi) = (lo, z_lo);
    }
    if z_lo <= 0.0 {
        let at = format!(" at every Bo tried below the floating branch's fold at Bo* = {critical:.4}");
        return Some(ReferenceError::TouchesFloor { z: z_hi, at });
    }
    // Illinois: the retained end's value is halved when the same end is
    // kept twice, so the bracket shrinks from both sides.
    let mut side = 0;
    for _ in 0..40 {
        if hi - lo <= 1e-4 * hi {
            break;
        }
        let mid = (lo * z_hi - hi * z_lo) / (z_hi - z_lo);
        let Some(z) = z_min(mid) else { break };
        if z > 0.0 {
            (lo, z_lo) = (mid, z);
            if side == -1 {
                z_hi *= 0.5;
            }
            side = -1;
        } else {
            (hi, z_hi) = (mid, z);
            if side == 1 {
                z_lo *= 0.5;
            }
            side = 1;
        }
    }
    Some(ReferenceError::FloorBeforeFold { bond: 0.5 * (lo + hi), critical })
}

/// [`solve`] without the floor check of a fold.
fn solve_routes(params: &Parameters, opts: &ReferenceOptions) -> Result<ReferenceState, ReferenceError> {
    let careful = ContinuationSettings { arclength_steps: CAREFUL_STEPS, ..opts.continuation.clone() };
    let (direct, modes) = match route(params, opts, &opts.continuation, Order::WallAngleFirst) {
        // A fold found by a big step may be another branch's, or the wide
        // bath's turn at Bo < 0 next to the Bo = 0 start: confirmed by the
        // Bo ladder on a flat bath (its minimum is the answer), then by the
        // careful route (its state, or its fold ahead of the start; a fold
        // behind the start gives way to the ladder's ahead of it).
        Err(ReferenceError::NoFloatingEquilibrium { .. } | ReferenceError::Solver { .. })
            if opts.continuation.arclength_steps < CAREFUL_STEPS =>
        {
            let ladder = route(params, opts, &opts.continuation, Order::BondLadder);
            if let Ok((state, Some(0))) = ladder {
                return Ok(state);
            }
            let careful_route = route(params, opts, &careful, Order::WallAngleFirst);
            let gives_way = match &careful_route {
                Err(ReferenceError::NoFloatingEquilibrium { critical }) => *critical <= 0.0,
                Err(ReferenceError::Solver { .. }) => true,
                _ => false,
            };
            return match (careful_route, ladder) {
                (_, Err(ahead @ ReferenceError::NoFloatingEquilibrium { critical })) if gives_way && critical > 0.0 => {
                    Err(ahead)
                }
                (r, _) => r.map(|(state, _)| state),
            };
        }
        r => r?,
    };
    if modes == Some(0) {
        return Ok(direct);
    }
    match route(params, opts, &careful, Order::WallAngleFirst) {
        Ok((mut state, Some(0))) => {
            state.stats.absorb(&direct.stats);
            Ok(state)
        }
        Err(e @ ReferenceError::NoFloatingEquilibrium { .. }) => Err(e),
        _ => Ok(direct),
    }
}

/// The order of a route's two continuations from the Bo = 0, θw = 0 lens.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Order {
    /// θw at Bo = 0, then Bo: the default. At Bo = 0 the wall angle bends
    /// the whole bath into a spherical cap (sag ≈ R θw/2), which gravity
    /// then flattens.
    WallAngleFirst,
    /// Bo on the flat bath (θw = 0) to a first leg below 1/R², θw there,
    /// then Bo in legs that double it to the target (so a fold on the way
    /// is at the drop's own θw). The route for a wide container: its
    /// bath's longest mode has the stiffness (j₁/R)² + Bo (j₁ ≈ 3.83), so
    /// the first order starts next to its turn at Bo ≈ −(j₁/R)², and a step
    /// in Bo much larger than Bo + (j₁/R)² overshoots a response that
    /// changes on that scale.
    BondLadder,
}

/// The route of [`solve`] with `settings` for its continuations, in
/// `order`: the state and its unstable modes (counted with the route's
/// last factors).
fn route(
    params: &Parameters,
    opts: &ReferenceOptions,
    settings: &ContinuationSettings,
    order: Order,
) -> Result<(ReferenceState, Option<usize>), ReferenceError> {
    let target = physics(params, opts.drop_volume);
    let lens = Lens::new(params.gamma1, params.gamma2, opts.drop_volume, params.container_radius, params.oil_volume());
    let at_start = " already in the Bo = 0 lens";
    if lens.max_radius() >= params.container_radius {
        return Err(ReferenceError::TouchesWall {
            r: lens.max_radius(),
            radius: params.container_radius,
            at: at_start.into(),
        });
    }
    // A lens deeper than the bath starts in a bath deep enough to clear the
    // floor by a quarter of its height, drained to the oil volume last:
    // gravity may lift a buoyant drop clear of a floor the Bo = 0 lens
    // reaches (where it does not, the last check says it touches).
    let clearance = 0.25 * (lens.apex_top() - lens.apex_bottom());
    let area = std::f64::consts::PI * params.container_radius * params.container_radius;
    let floor = lens.apex_bottom();
    let (lens, deeper) = if floor <= 0.0 {
        let oil = params.oil_volume() + area * (clearance - floor);
        (Lens::new(params.gamma1, params.gamma2, opts.drop_volume, params.container_radius, oil), Some(oil))
    } else {
        (lens, None)
    };
    let layout = Layout::new(opts.elements, [true; 3], params.container_radius);
    let mut start = target.clone();
    start.bond = 0.0;
    start.wall_angle = 0.0;
    start.oil_volume = deeper.unwrap_or(target.oil_volume);
    let mut model = Model::new(layout, start, Caps::Liquid, opts.spacing.clone());
    let mut x = vec![0.0; model.layout.dim()];
    model.layout.set_shape(&lens.shape(opts.elements), &mut x);
    x[model.layout.p_index()] = lens.pressure;
    model.init_means(&mut x);

    let mut cont = Continuation::new(&model, settings.clone());
    let continued = continuations(&mut cont, &mut model, x, params, &target, order, deeper.is_some());
    // From a deeper bath only a state reached at the oil volume counts; a
    // fold or a failure on the way is the Bo = 0 lens's floor.
    let x = match (continued, deeper) {
        (Ok(x), _) => x,
        (Err(_), Some(_)) => return Err(ReferenceError::TouchesFloor { z: floor, at: at_start.into() }),
        (Err(e), None) => return Err(e),
    };
    let modes = cont.modes_at(&model, &x).map(|m| m.count);
    let stats = cont.stats.clone();
    let state = ReferenceState { model, x, stats };
    check_container(&state.shape(), params.container_radius, "")?;
    Ok((state, modes))
}

/// The continuations of [`route`] from the converged Bo = 0, θw = 0 lens
/// `x` of `model` to the target parameters, in `order`, and last, from a
/// deeper starting bath (`drain`), in the oil volume.
fn continuations(
    cont: &mut Continuation,
    model: &mut Model,
    mut x: Vec<f64>,
    params: &Parameters,
    target: &Physics,
    order: Order,
    drain: bool,
) -> Result<Vec<f64>, ReferenceError> {
    cont.solve(model, &mut x).map_err(|e| ReferenceError::Solver { stage: "the Bo = 0 lens", source: e.into() })?;
    let in_wall_angle = |cont: &mut Continuation, model: &mut Model, x, stage| {
        cont.arclength_to(model, Parameter::WallAngle, target.wall_angle, x)
            .map_err(|e| ReferenceError::Solver { stage, source: e.into() })
    };
    let in_bond = |cont: &mut Continuation, model: &mut Model, x, bond| {
        cont.arclength_to(model, Parameter::Bond, bond, x).map_err(|e| match e {
            ContinuationError::Fold { critical, .. } => ReferenceError::NoFloatingEquilibrium { critical },
            e => ReferenceError::Solver { stage: "continuation in the Bond number", source: e.into() },
        })
    };
    let x = match order {
        Order::WallAngleFirst => {
            let x = in_wall_angle(cont, model, x, "continuation in the wall angle at Bo = 0")?;
            in_bond(cont, model, x, target.bond)?
        }
        Order::BondLadder => {
            let legs = (target.bond * params.container_radius.powi(2)).log2().ceil().max(0.0) as i32;
            x = in_bond(cont, model, x, target.bond * 0.5f64.powi(legs))?;
            x = in_wall_angle(cont, model, x, "continuation in the wall angle at the ladder's first Bo")?;
            for k in (0..legs).rev() {
                x = in_bond(cont, model, x, target.bond * 0.5f64.powi(k))?;
            }
            x
        }
    };
    if !drain {
        return Ok(x);
    }
    cont.arclength_to(model, Parameter::OilVolume, target.oil_volume, x).map_err(|e| ReferenceError::Solver {
        stage: "draining the deeper starting bath to the oil volume",
        source: e.into(),
    })
}

/// The reference state of `reference`'s model on a mesh of `elements` per
/// curve: its curves resampled at that mesh's equidistributed nodes (by the
/// weights of [`Spacing::fractions`], linearly in between), its multipliers
/// kept, and converged there by Newton (the lens continuation of [`solve`]
/// is not repeated). The coarse level of a two-level evaporation path
/// ([`crate::evaporation`]).
pub fn resampled(
    reference: &ReferenceState,
    elements: [usize; 3],
    settings: ContinuationSettings,
) -> Result<ReferenceState, NewtonError> {
    let rm = &reference.model;
    let layout = Layout::new(elements, [true; 3], rm.layout.container_radius);
    let mut model = Model::new(layout, rm.physics.clone(), Caps::Liquid, rm.spacing.clone());
    let fine = reference.shape();
    let curves: [Vec<Point>; 3] = std::array::from_fn(|c| {
        let from = rm.spacing[c].fractions(rm.layout.elements[c]);
        crate::geometry::resample(&from, &fine.curves[c], &rm.spacing[c].fractions(elements[c]))
    });
    let mut x = vec![0.0; model.layout.dim()];
    model.layout.set_shape(&Shape { curves }, &mut x);
    x[model.layout.p_index()] = reference.x[rm.layout.p_index()];
    x[model.layout.q_index()] = reference.x[rm.layout.q_index()];
    model.init_means(&mut x);
    let mut cont = Continuation::new(&model, settings);
    cont.solve(&mut model, &mut x)?;
    Ok(ReferenceState { model, x, stats: cont.stats })
}

/// Floor, wall and oil-layer checks of a converged state.
pub fn check_container(shape: &Shape, radius: f64, at: &str) -> Result<(), ReferenceError> {
    let z = shape.min_height(SUBMERGED);
    if z <= 0.0 {
        return Err(ReferenceError::TouchesFloor { z, at: at.into() });
    }
    let r = shape.drop_max_radius();
    if r >= radius {
        return Err(ReferenceError::TouchesWall { r, radius, at: at.into() });
    }
    let z = shape.min_height(MENISCUS);
    if z <= 0.0 {
        return Err(ReferenceError::OilDewets { z });
    }
    Ok(())
}
