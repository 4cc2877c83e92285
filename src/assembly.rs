//! Element → global assembly of the KKT system of SPEC §4.
//!
//! Unknowns, ordered curve by curve (axis or wall end first), then the shared
//! triple-line node, then the multipliers:
//!
//! x = [ Γ1: z_0, (r_i, z_i)_{i=1..N1−1} | Γ2: … | Γ3: … | r_T, z_T | m (mean lengths) | p, q ]
//!
//! (r is fixed on the axis, r = 0, and on the wall, r = R). The residual is
//! the gradient of the Lagrangian
//!
//! L = E + P − p (V_d − V̄_d) − q (V_ℓ − V̄_ℓ)
//!
//! (P the parametrisation terms of [`crate::energy::regularisation`], with
//! one mean-length unknown m per equidistributed curve):
//! F = [∇ₓL; −(V_d − V̄_d); −(V_ℓ − V̄_ℓ)], whose Jacobian is the symmetric
//! KKT matrix [[∇²L, −∇V_d, −∇V_ℓ], [−∇V_dᵀ, 0, 0], [−∇V_ℓᵀ, 0, 0]].
//! Element contributions (one P1 segment: energy term, volume, moment,
//! equidistribution) are scattered through slot tables computed once with
//! the pattern.

use crate::contact::{Pair, PairSet};
use crate::energy::contact::Barrier;
use crate::energy::membrane::{Membrane, ReferenceElement, Regime};
use crate::energy::regularisation::{Spacing, compression_floor_with_length, equidistribution_with_length, pinning};
use crate::energy::{gravity, surface, volume, wall};
use crate::geometry::{CURVE_NAMES, MENISCUS, Point, SegmentJet, Shape, length};
use crate::linalg::{Pattern, Structure};
use std::sync::atomic::{AtomicU64, Ordering};

const FIXED: usize = usize::MAX;

/// A step cut below this fraction by the fixed contact candidate set (not by
/// an actual collision) asks for a refresh of the candidates instead.
pub const REFRESH_FRACTION: f64 = 0.1;

/// Weight of the pseudo-time relaxation of the volume constraints.
pub const MULTIPLIER_METRIC: f64 = 1.0;

/// κ_λ of the caps' compression floor (see [`crate::energy::regularisation`]).
const COMPRESSION_FLOOR_WEIGHT: f64 = 1e-3;

/// Degrees of freedom of a three-curve state.
#[derive(Clone, Debug, PartialEq)]
pub struct Layout {
    /// Element counts N1, N2, N3.
    pub elements: [usize; 3],
    /// Whether each curve carries the equidistribution penalty.
    pub equidistributed: [bool; 3],
    /// Container radius R (the fixed r of Γ3's wall node).
    pub container_radius: f64,
    curve_offset: [usize; 3],
    triple: usize,
    mean: [usize; 3],
    p: usize,
    n: usize,
}

impl Layout {
    /// Layout for `elements` per curve; `equidistributed` selects the curves
    /// whose node spacing is penalised (all three in the reference state,
    /// Γ3 only in the current state, where the caps' nodes are material).
    pub fn new(elements: [usize; 3], equidistributed: [bool; 3], container_radius: f64) -> Self {
        let mut offset = 0;
        let mut curve_offset = [0; 3];
        for c in 0..3 {
            assert!(elements[c] >= 2, "each curve needs at least two elements");
            curve_offset[c] = offset;
            offset += 2 * elements[c] - 1;
        }
        let triple = offset;
        offset += 2;
        let mut mean = [FIXED; 3];
        for c in 0..3 {
            if equidistributed[c] {
                mean[c] = offset;
                offset += 1;
            }
        }
        let p = offset;
        Self { elements, equidistributed, container_radius, curve_offset, triple, mean, p, n: p + 2 }
    }

    /// Number of unknowns.
    pub fn dim(&self) -> usize {
        self.n
    }

    /// Number of node coordinates (the geometric unknowns, before the multipliers).
    pub fn geometric_dim(&self) -> usize {
        self.triple + 2
    }

    /// Index of the drop-pressure multiplier p (q is the next one).
    pub fn p_index(&self) -> usize {
        self.p
    }

    /// Index of the oil-pressure multiplier q.
    pub fn q_index(&self) -> usize {
        self.p + 1
    }

    /// Index of the mean-length unknown m of an equidistributed curve.
    pub fn mean_index(&self, curve: usize) -> Option<usize> {
        self.equidistributed[curve].then_some(self.mean[curve])
    }

    /// Index of the wall contact height z_w.
    pub fn wall_index(&self) -> usize {
        self.curve_offset[MENISCUS]
    }

    /// (r, z) unknowns of node `i` of `curve`; `None` where r is fixed.
    pub fn node_dofs(&self, curve: usize, i: usize) -> [Option<usize>; 2] {
        let n = self.elements[curve];
        if i == n {
            [Some(self.triple), Some(self.triple + 1)]
        } else if i == 0 {
            [None, Some(self.curve_offset[curve])]
        } else {
            let k = self.curve_offset[curve] + 2 * i - 1;
            [Some(k), Some(k + 1)]
        }
    }

    /// Fixed radius of node 0 of `curve` (the axis or the wall).
    fn end_radius(&self, curve: usize) -> f64 {
        if curve == MENISCUS { self.container_radius } else { 0.0 }
    }

    /// The three polylines encoded in `x`.
    pub fn shape(&self, x: &[f64]) -> Shape {
        let curve = |c: usize| -> Vec<Point> {
            (0..=self.elements[c])
                .map(|i| {
                    let [r, z] = self.node_dofs(c, i);
                    Point::new(r.map_or(self.end_radius(c), |k| x[k]), x[z.unwrap()])
                })
                .collect()
        };
        Shape { curves: [curve(0), curve(1), curve(2)] }
    }

    /// Write the node coordinates of `shape` into `x` (multipliers untouched).
    pub fn set_shape(&self, shape: &Shape, x: &mut [f64]) {
        for c in 0..3 {
            assert_eq!(shape.curves[c].len(), self.elements[c] + 1, "curve {c} has the wrong node count");
            for (i, p) in shape.curves[c].iter().enumerate() {
                let [r, z] = self.node_dofs(c, i);
                if let Some(k) = r {
                    x[k] = p.r;
                }
                x[z.unwrap()] = p.z;
            }
        }
    }
}

/// Physical parameters the energy sees (non-dimensional, SPEC §2).
#[derive(Clone, Debug, PartialEq)]
pub struct Physics {
    /// Cap tensions (γ1, γ2); γ3 = 1.
    pub gamma: [f64; 2],
    /// Bond number Bo.
    pub bond: f64,
    /// Density ratio D = ρ_d/ρ_ℓ.
    pub density_ratio: f64,
    /// Meniscus slope at the wall θw.
    pub wall_angle: f64,
    /// Container radius R.
    pub container_radius: f64,
    /// Prescribed drop volume V̄_d.
    pub drop_volume: f64,
    /// Prescribed oil volume V̄_ℓ = π R² h.
    pub oil_volume: f64,
    /// Interior-point smoothing ε_b of the membrane relaxation (0: exact W*).
    pub smoothing: f64,
    /// Tensile pinning η of membrane caps (unused by liquid caps).
    pub pinning: f64,
}

/// Continuation parameters with an exact residual derivative.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Parameter {
    /// Bond number.
    Bond,
    /// Wall angle θw.
    WallAngle,
    /// Prescribed drop volume V̄_d (Ṽ in the current state).
    DropVolume,
    /// Prescribed oil volume V̄_ℓ (a reference route that starts in a
    /// deeper bath).
    OilVolume,
    /// log10 of the relaxation smoothing ε (lowering the regularisation of
    /// a membrane state).
    LogSmoothing,
    /// log10 of the pinning η.
    LogPinning,
}

impl std::fmt::Display for Parameter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Parameter::Bond => "the Bond number Bo",
            Parameter::WallAngle => "the wall angle θw",
            Parameter::DropVolume => "the drop volume Ṽ",
            Parameter::OilVolume => "the oil volume V_ℓ",
            Parameter::LogSmoothing => "log10 ε",
            Parameter::LogPinning => "log10 η",
        })
    }
}

impl Physics {
    /// Value of a continuation parameter.
    pub fn get(&self, p: Parameter) -> f64 {
        match p {
            Parameter::Bond => self.bond,
            Parameter::WallAngle => self.wall_angle,
            Parameter::DropVolume => self.drop_volume,
            Parameter::OilVolume => self.oil_volume,
            Parameter::LogSmoothing => self.smoothing.log10(),
            Parameter::LogPinning => self.pinning.log10(),
        }
    }

    /// Set a continuation parameter.
    pub fn set(&mut self, p: Parameter, value: f64) {
        match p {
            Parameter::Bond => self.bond = value,
            Parameter::WallAngle => self.wall_angle = value,
            Parameter::DropVolume => self.drop_volume = value,
            Parameter::OilVolume => self.oil_volume = value,
            Parameter::LogSmoothing => self.smoothing = 10f64.powf(value),
            Parameter::LogPinning => self.pinning = 10f64.powf(value),
        }
    }
}

/// What the caps carry.
#[derive(Clone, Debug)]
pub enum Caps {
    /// Reference state: surface tension γα only, node spacing by equidistribution.
    Liquid,
    /// Current state: relaxed membrane with material points tied to the reference nodes.
    Membrane {
        /// Constitutive laws of Γ1 and Γ2.
        laws: [Membrane; 2],
        /// Reference polylines of Γ1 and Γ2.
        reference: [Vec<Point>; 2],
        /// Their elements' fixed reference geometry ([`Caps::membrane`]).
        elements: Box<[Vec<ReferenceElement>; 2]>,
    },
}

impl Caps {
    /// Membrane caps with `laws` on the reference polylines of Γ1 and Γ2.
    pub fn membrane(laws: [Membrane; 2], reference: [Vec<Point>; 2]) -> Self {
        let elements =
            Box::new([ReferenceElement::of_polyline(&reference[0]), ReferenceElement::of_polyline(&reference[1])]);
        Caps::Membrane { laws, reference, elements }
    }
}

/// Scalars of one evaluation.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Evaluation {
    /// Energy E0 or E* (without the parametrisation terms).
    pub energy: f64,
    /// Drop volume V_d.
    pub drop_volume: f64,
    /// Oil volume V_ℓ.
    pub oil_volume: f64,
    /// Estimated round-off level of the nodal residual: max over segments of
    /// ε · |∇ segment Lagrangian| · (|a| + |b|)/L.
    pub round_off: f64,
    /// Residual change under a one-ulp change of the nodes: max over
    /// segments of ε · (|a| + |b|) · max row sum of |∇² segment Lagrangian|
    /// ([`crate::solver::newton::Eval::stall_floor`]; contact pairs left
    /// out: their stalls are cycles to be broken, not noise).
    pub stall_floor: f64,
    /// Π = energy + parametrisation terms (penalty, pinning): the function
    /// whose gradient is the residual's primal part at p = q = 0.
    pub potential: f64,
    /// Neumaier compensations of `energy` and `potential` while summing.
    compensation: [f64; 2],
}

/// `*sum += x` with Neumaier's compensation accumulated in `*comp`.
fn compensated(sum: &mut f64, comp: &mut f64, x: f64) {
    let t = *sum + x;
    *comp += if sum.abs() >= x.abs() { (*sum - t) + x } else { (x - t) + *sum };
    *sum = t;
}

impl Evaluation {
    fn add_energy(&mut self, x: f64) {
        compensated(&mut self.energy, &mut self.compensation[0], x);
    }
    fn add_potential(&mut self, x: f64) {
        compensated(&mut self.potential, &mut self.compensation[1], x);
    }
}

/// The totals one segment adds to an [`Evaluation`], kept so that they are
/// summed in segment order after a split loop.
#[derive(Clone, Copy, Default)]
struct SegmentTotals {
    /// The energy term and gravity, in that order.
    energy: [f64; 2],
    /// Pinning, compression floor, equidistribution: the ones present.
    potential: [f64; 3],
    potentials: usize,
    drop_volume: f64,
    oil_volume: f64,
    round_off: f64,
    stall_floor: f64,
    /// The equidistribution's ∂/∂m and ∂²/∂m², for the curve's shared
    /// mean-length row.
    mean: [f64; 2],
}

impl SegmentTotals {
    fn add_potential(&mut self, x: f64) {
        self.potential[self.potentials] = x;
        self.potentials += 1;
    }
}

/// The residual and the KKT values as cells that both halves of the
/// segment loop write at once: relaxed atomic loads and stores (plain moves
/// on x86-64), never to the same slot from two threads (the halves share no
/// slot: see the comment in `Model::assemble_cut`).
struct Sink<'a> {
    f: &'a [AtomicU64],
    jac: Option<&'a [AtomicU64]>,
}

/// `x` as cells, for the duration of its borrow.
fn cells(x: &mut [f64]) -> &[AtomicU64] {
    const { assert!(size_of::<AtomicU64>() == size_of::<f64>() && align_of::<AtomicU64>() == align_of::<f64>()) };
    // SAFETY: same size and alignment, every bit pattern valid for both, and
    // the exclusive borrow makes the cells the only access while they live.
    unsafe { std::slice::from_raw_parts(x.as_mut_ptr().cast::<AtomicU64>(), x.len()) }
}

impl<'a> Sink<'a> {
    fn new(f: &'a mut [f64], jac: Option<&'a mut [f64]>) -> Self {
        Self { f: cells(f), jac: jac.map(cells) }
    }

    fn has_jac(&self) -> bool {
        self.jac.is_some()
    }

    fn add(cell: &AtomicU64, v: f64) {
        cell.store((f64::from_bits(cell.load(Ordering::Relaxed)) + v).to_bits(), Ordering::Relaxed);
    }

    fn add_f(&self, i: usize, v: f64) {
        Self::add(&self.f[i], v);
    }

    fn add_j(&self, i: usize, v: f64) {
        if let Some(j) = self.jac {
            Self::add(&j[i], v);
        }
    }

    /// The segment's gradient and Hessian through its slot table.
    fn scatter(&self, s: &SegmentSlots, lag: &SegmentJet) {
        for k in 0..4 {
            if s.dofs[k] != FIXED {
                self.add_f(s.dofs[k], lag.grad[k]);
            }
        }
        if let Some(j) = self.jac {
            for k in 0..16 {
                if s.hess[k] != FIXED {
                    Self::add(&j[s.hess[k]], lag.hess[k / 4][k % 4]);
                }
            }
        }
    }
}

/// Why a state cannot be evaluated.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum InvalidState {
    /// A segment collapsed to a point.
    #[error("segment {element} of {curve} has zero length")]
    DegenerateSegment {
        /// Curve name.
        curve: &'static str,
        /// Element index.
        element: usize,
    },
    /// A cap node crossed the symmetry axis.
    #[error("node {node} of {curve} crossed the symmetry axis (r = {r:.3e})")]
    CrossedAxis {
        /// Curve name.
        curve: &'static str,
        /// Node index.
        node: usize,
        /// Its radius.
        r: f64,
    },
    /// NaN or infinity in the unknowns.
    #[error("non-finite unknowns")]
    NonFinite,
    /// A cap element was compressed to a quarter of its reference length.
    #[error("element {element} of {curve} collapsed (λs ≤ 0.25)")]
    Collapsed {
        /// Curve name.
        curve: &'static str,
        /// Element index.
        element: usize,
    },
    /// A fold brought a watched pair within the barrier distance: the
    /// contact candidates must be refreshed.
    #[error("{curve} folded onto itself beyond the contact candidates")]
    StaleContacts {
        /// Curve name.
        curve: &'static str,
    },
    /// A node reached a segment of the curves (contact barrier infinite).
    #[error("node {node} of {curve} reached another interface")]
    Penetration {
        /// Curve name.
        curve: &'static str,
        /// Node index.
        node: usize,
    },
    /// Two segments of the curves cross (a state mapped from another mesh).
    #[error("{curve_a} crosses {curve_b}")]
    Crossing {
        /// First curve's name.
        curve_a: &'static str,
        /// Second curve's name.
        curve_b: &'static str,
    },
}

/// Slots of one segment: its four unknowns and where its Hessian and its
/// volume-constraint couplings go in the value array.
#[derive(Clone, Debug)]
struct SegmentSlots {
    dofs: [usize; 4],
    hess: [usize; 16],
    /// (dof, p), (p, dof), (dof, q), (q, dof) for the four unknowns.
    border: [[usize; 4]; 4],
    /// (dof, m), (m, dof) for the four unknowns and (m, m), when equidistributed.
    mean: [[usize; 2]; 4],
    mean_diag: usize,
}

/// The discrete Lagrangian of one state kind with its sparsity pattern.
#[derive(Clone)]
pub struct Model {
    /// Unknown layout.
    pub layout: Layout,
    /// Physical parameters.
    pub physics: Physics,
    /// Liquid caps (reference) or membrane caps (current).
    pub caps: Caps,
    /// Equidistribution weights per curve.
    pub spacing: [Spacing; 3],
    pattern: Pattern,
    segments: [Vec<SegmentSlots>; 3],
    wall_slots: [usize; 3],
    multiplier_indices: [usize; 2],
    /// Consistency load of a membrane model, see [`Model::set_consistency_load`].
    consistency: Option<Consistency>,
    /// Non-penetration barrier and its candidate pairs.
    contact: Option<ContactModel>,
    pattern_version: u64,
    /// Where the segment loop is cut, balanced by the halves' times.
    cut: AdaptiveCut,
}

/// The segment loop's cut, moved after each evaluation towards equal
/// times of its two halves (their costs per segment differ from machine
/// to machine: the inner W*_ε solves are division-bound). The evaluation's
/// result does not depend on the cut, so neither does anything else.
#[derive(Debug, Default)]
struct AdaptiveCut(std::sync::atomic::AtomicUsize);

impl Clone for AdaptiveCut {
    fn clone(&self) -> Self {
        Self(std::sync::atomic::AtomicUsize::new(self.get()))
    }
}

impl AdaptiveCut {
    fn get(&self) -> usize {
        self.0.load(std::sync::atomic::Ordering::Relaxed)
    }

    /// Move the cut from `cut` (of `segments`) by a quarter of the segments
    /// the halves' times `here` and `there` say are misplaced (at most 8,
    /// none within 2 % of balance).
    fn balance(&self, cut: usize, segments: usize, here: f64, there: f64) {
        let imbalance = (here - there) / (here + there);
        // (NaN too: an empty loop or a clock that did not move.)
        if imbalance.is_nan() || imbalance.abs() <= 0.02 {
            return;
        }
        let moved = (0.25 * imbalance * segments as f64).round().clamp(-8.0, 8.0) as isize;
        let next = cut.saturating_add_signed(-moved).clamp(1, segments.saturating_sub(1).max(1));
        self.0.store(next, std::sync::atomic::Ordering::Relaxed);
    }
}

/// Non-penetration state of a model (see [`crate::energy::contact`]).
#[derive(Clone, Debug)]
pub struct ContactModel {
    /// The barrier.
    pub barrier: Barrier,
    /// Extra search distance for candidates.
    pub margin: f64,
    /// Distance within which pairs along one curve join the barrier
    /// candidates even without a fold (d̂ + near).
    pub near: f64,
    /// Node areas w_p per curve.
    pub weights: [Vec<f64>; 3],
    /// Candidate node–segment pairs (barrier terms in the pattern).
    pub candidates: PairSet,
    /// Close pairs along one curve, only watched: by the collision check
    /// and, should one come within d̂, by a stale-candidates error.
    pub watched: PairSet,
    /// Watched pairs a step wanted to bring within d̂ (promoted at the next refresh).
    approaching: Approaching,
    /// The shape the lists were made at (see [`crate::contact::step_bounds`]).
    listed_at: Shape,
    slots: Vec<PairSlots>,
}

/// One thread's share of an evaluation's contact terms (see
/// [`Model::contact_share`]): (candidate index, jet, round-off) in
/// candidate order, the first penetrating candidate, the first watched
/// pair within d̂.
#[derive(Default)]
struct ContactShare {
    jets: Vec<(usize, crate::energy::contact::PairJet, f64)>,
    penetration: Option<usize>,
    stale: Option<usize>,
}

/// The watched pairs a step wanted to bring within d̂, recorded by the step
/// bounds through a shared model (a mutex so the model can be shared by the
/// two halves of an evaluation, see [`crate::parallel`]).
#[derive(Debug, Default)]
struct Approaching(std::sync::Mutex<std::collections::BTreeSet<Pair>>);

impl Approaching {
    fn lock(&self) -> std::sync::MutexGuard<'_, std::collections::BTreeSet<Pair>> {
        self.0.lock().unwrap_or_else(|e| e.into_inner())
    }
}

impl Clone for Approaching {
    fn clone(&self) -> Self {
        Self(std::sync::Mutex::new(self.lock().clone()))
    }
}

/// Slots of one contact pair.
#[derive(Clone, Debug)]
struct PairSlots {
    dofs: [usize; 6],
    hess: [usize; 36],
}

/// The load g = −F(x0) that makes the reference state x0 an exact
/// equilibrium of the membrane model, with per-unknown weights w ∈ [0, 1]
/// (the meridional tension of the adjacent cap elements relative to γα,
/// lagged: updated between solves): F += w∘g, Π += (w∘g)·(x − x0).
#[derive(Clone, Debug)]
struct Consistency {
    g: Vec<f64>,
    x0: Vec<f64>,
    w: Vec<f64>,
}

impl Model {
    /// Model of `layout` with `physics` and `caps`; builds the pattern.
    pub fn new(layout: Layout, physics: Physics, caps: Caps, spacing: [Spacing; 3]) -> Self {
        let mut model = Self {
            layout,
            physics,
            caps,
            spacing,
            pattern: Pattern::new(0, []),
            segments: [Vec::new(), Vec::new(), Vec::new()],
            wall_slots: [FIXED; 3],
            multiplier_indices: [0, 0],
            consistency: None,
            contact: None,
            pattern_version: 0,
            cut: AdaptiveCut::default(),
        };
        model.build_pattern();
        model.cut = AdaptiveCut(model.balanced_cut().into());
        model
    }

    /// Unknowns (local order r_a, z_a, r_b, z_b) of segment `e` of `curve`.
    fn seg_dofs(&self, c: usize, e: usize) -> [usize; 4] {
        let [ra, za] = self.layout.node_dofs(c, e);
        let [rb, zb] = self.layout.node_dofs(c, e + 1);
        [ra.unwrap_or(FIXED), za.unwrap(), rb.unwrap_or(FIXED), zb.unwrap()]
    }

    /// Unknowns of a contact pair: the node's (r, z), then the segment's.
    fn pair_dofs(&self, pair: &Pair) -> [usize; 6] {
        let [nr, nz] = self.layout.node_dofs(pair.node.0, pair.node.1);
        let s = self.seg_dofs(pair.segment.0, pair.segment.1);
        [nr.unwrap_or(FIXED), nz.unwrap(), s[0], s[1], s[2], s[3]]
    }

    /// (Re)build the sparsity pattern and every slot table: segments, the
    /// wall, and the candidate contact pairs.
    fn build_pattern(&mut self) {
        let layout = &self.layout;
        let n = layout.dim();
        let (p, q) = (layout.p_index(), layout.q_index());
        // The multipliers of the volumes curve c bounds (FIXED for the
        // other): Γ1 has no q column, Γ3 no p column (fewer border columns
        // per chain).
        let volume_multipliers = |c: usize| {
            let (sd, sl) = volume::curve_signs(c);
            [if sd != 0.0 { p } else { FIXED }, if sl != 0.0 { q } else { FIXED }]
        };
        let mut entries = Vec::new();
        for c in 0..3 {
            let border = volume_multipliers(c).into_iter().chain(layout.mean_index(c)).filter(|&m| m != FIXED);
            for e in 0..layout.elements[c] {
                let d = self.seg_dofs(c, e);
                for &i in d.iter().filter(|&&i| i != FIXED) {
                    for &j in d.iter().filter(|&&j| j != FIXED) {
                        entries.push((i, j));
                    }
                    for m in border.clone() {
                        entries.push((i, m));
                        entries.push((m, i));
                    }
                }
            }
        }
        let zw = layout.wall_index();
        entries.extend([(zw, q), (q, zw)]);
        if let Some(cm) = &self.contact {
            // Only the node–segment couplings: the segment's own block and
            // the node's are among the segments' entries above (every node
            // ends a segment).
            for pair in cm.candidates.iter() {
                let d = self.pair_dofs(pair);
                for &i in d[..2].iter().filter(|&&i| i != FIXED) {
                    for &j in d[2..].iter().filter(|&&j| j != FIXED) {
                        entries.extend([(i, j), (j, i)]);
                    }
                }
            }
        }
        let pattern = Pattern::new(n, entries);
        let slot = |i: usize, j: usize| if i == FIXED || j == FIXED { FIXED } else { pattern.slot(i, j) };
        self.segments = std::array::from_fn(|c| {
            (0..self.layout.elements[c])
                .map(|e| {
                    let dofs = self.seg_dofs(c, e);
                    let m = self.layout.mean_index(c).unwrap_or(FIXED);
                    let [p, q] = volume_multipliers(c);
                    SegmentSlots {
                        dofs,
                        hess: std::array::from_fn(|k| slot(dofs[k / 4], dofs[k % 4])),
                        border: std::array::from_fn(|k| {
                            [slot(dofs[k], p), slot(p, dofs[k]), slot(dofs[k], q), slot(q, dofs[k])]
                        }),
                        mean: std::array::from_fn(|k| [slot(dofs[k], m), slot(m, dofs[k])]),
                        mean_diag: slot(m, m),
                    }
                })
                .collect()
        });
        if let Some(cm) = &self.contact {
            let slots = cm
                .candidates
                .iter()
                .map(|pair| {
                    let dofs = self.pair_dofs(pair);
                    PairSlots { dofs, hess: std::array::from_fn(|k| slot(dofs[k / 6], dofs[k % 6])) }
                })
                .collect();
            self.contact.as_mut().unwrap().slots = slots;
        }
        self.wall_slots = [pattern.slot(zw, zw), pattern.slot(zw, q), pattern.slot(q, zw)];
        self.multiplier_indices = [self.layout.p_index(), self.layout.q_index()];
        self.pattern = pattern;
        self.pattern_version += 1;
    }

    /// Switch on non-penetration with `barrier`; candidate pairs are those
    /// within d̂ + `margin` (see [`Model::refresh_contact`]).
    pub fn enable_contact(&mut self, barrier: Barrier, margin: f64, near: f64, x: &[f64]) {
        let shape = self.layout.shape(x);
        let reference = match &self.caps {
            Caps::Membrane { reference, .. } => {
                [reference[0].clone(), reference[1].clone(), shape.curves[MENISCUS].clone()]
            }
            Caps::Liquid => shape.curves.clone(),
        };
        // Node areas 2π (r⁰ + d̂) ℓ⁰ (ℓ⁰: half the adjacent reference segments).
        let weights = std::array::from_fn(|c| {
            let pts = &reference[c];
            (0..pts.len())
                .map(|i| {
                    let left = if i > 0 { pts[i].distance(pts[i - 1]) } else { 0.0 };
                    let right = if i + 1 < pts.len() { pts[i].distance(pts[i + 1]) } else { 0.0 };
                    2.0 * std::f64::consts::PI * (pts[i].r + barrier.d_hat) * 0.5 * (left + right)
                })
                .collect()
        });
        self.contact = Some(ContactModel {
            barrier,
            margin,
            near,
            weights,
            candidates: PairSet::default(),
            watched: PairSet::default(),
            approaching: Default::default(),
            listed_at: self.layout.shape(x),
            slots: Vec::new(),
        });
        self.refresh_contact(x);
    }

    /// Recompute the candidate pairs at `x` (pairs within d̂ + margin) and
    /// rebuild the pattern if they changed; returns whether it did.
    pub fn refresh_contact(&mut self, x: &[f64]) -> bool {
        let Some(cm) = &mut self.contact else { return false };
        let shape = self.layout.shape(x);
        let near = cm.barrier.d_hat + cm.near;
        let (mut candidates, mut watched) = crate::contact::candidates(&shape, cm.barrier.d_hat + cm.margin, near);
        let approaching = std::mem::take(&mut *cm.approaching.lock());
        watched.retain(|p| {
            let promote = approaching.contains(p);
            if promote {
                candidates.push(*p);
            }
            !promote
        });
        cm.watched = PairSet::new(watched, &shape);
        let candidates = PairSet::new(candidates, &shape);
        cm.listed_at = shape;
        if candidates == cm.candidates {
            return false;
        }
        cm.candidates = candidates;
        self.build_pattern();
        true
    }

    /// Whether the contact candidates hold every pair within d̂ at `x`
    /// (true without contact). Along accepted Newton iterates the step limit
    /// keeps it so; a state restored after a failed solve, whose refreshes
    /// followed iterates that moved away, may not be.
    pub fn contact_covers(&self, x: &[f64]) -> bool {
        self.contact
            .as_ref()
            .is_none_or(|cm| crate::contact::covers(&self.layout.shape(x), &cm.candidates, cm.barrier.d_hat))
    }

    /// What unknown `i` is, for messages: "r of node 7 of gamma2", "p", ….
    pub fn describe_unknown(&self, i: usize) -> String {
        let l = &self.layout;
        if i == l.p_index() {
            return "p".into();
        }
        if i == l.q_index() {
            return "q".into();
        }
        for c in 0..3 {
            for n in 0..=l.elements[c] {
                let [r, z] = l.node_dofs(c, n);
                if r == Some(i) {
                    return format!("r of node {n} of {}", CURVE_NAMES[c]);
                }
                if z == Some(i) {
                    return format!("z of node {n} of {}", CURVE_NAMES[c]);
                }
            }
        }
        format!("auxiliary unknown {i}")
    }

    /// The largest residual entry at `x` and what it is.
    pub fn worst_residual(&self, x: &[f64]) -> String {
        let mut f = vec![0.0; x.len()];
        match self.evaluate(x, &mut f, None) {
            Err(e) => e.to_string(),
            Ok(_) => {
                let (k, v) =
                    f.iter().enumerate().fold((0, 0.0f64), |b, (i, v)| if v.abs() > b.1.abs() { (i, *v) } else { b });
                let mut msg = format!("largest residual {v:.3e} at {}", self.describe_unknown(k));
                if let Some(cm) = &self.contact {
                    let shape = self.layout.shape(x);
                    let closest =
                        cm.candidates.iter().map(|p| (p.distance(&shape), p)).min_by(|a, b| a.0.total_cmp(&b.0));
                    if let Some((d, p)) = closest {
                        msg += &format!("; closest pair {p:?} at d = {d:.3e} (d̂ = {:.3e})", cm.barrier.d_hat);
                    }
                }
                msg
            }
        }
    }

    /// Counter bumped whenever the pattern is rebuilt.
    pub fn pattern_version(&self) -> u64 {
        self.pattern_version
    }

    /// The barrier and candidate pairs, when contact is on.
    pub fn contact(&self) -> Option<&ContactModel> {
        self.contact.as_ref()
    }

    /// Whether contact is on and has candidate pairs (some pair within the
    /// search radius): the KKT structure adapts, and the lowering treats
    /// the state as a contact state.
    pub fn contact_pairs_near(&self) -> bool {
        self.contact.as_ref().is_some_and(|cm| !cm.candidates.is_empty())
    }

    /// Number of candidate pairs within the barrier distance d̂ at `x` (the
    /// pairs the barrier presses; 0 without contact).
    pub fn pressed_pairs(&self, x: &[f64]) -> usize {
        self.contact.as_ref().map_or(0, |cm| {
            let shape = self.layout.shape(x);
            cm.candidates.iter().filter(|p| p.distance(&shape) < cm.barrier.d_hat).count()
        })
    }

    /// Largest step fraction along `dx` from `x` that keeps the curves
    /// apart (0.8 of the first time of impact of a candidate pair), cap nodes
    /// off the axis, watched pairs and every pair outside the candidates
    /// beyond d̂ (so the barrier misses none; see
    /// [`crate::contact::step_bounds`]).
    ///
    /// The last two limits are artefacts of a fixed candidate set, not of
    /// the physics, and a refresh lifts them: the limit is then 0, which asks
    /// the caller to rebuild the candidates around `x`
    /// ([`crate::solver::newton::NewtonError::Blocked`]). A watched pair
    /// that should join the barrier does so when it would cut the step
    /// below [`REFRESH_FRACTION`] on a step that moves no node further than
    /// margin/2; a pair outside both lists that has come within the search
    /// radius whenever it limits the step at all. Its bound is linear in α,
    /// so a pair that keeps limiting approaches d̂ geometrically and never
    /// reaches the barrier: a Zeno sequence of steps cut to ≈ 0.49 with the
    /// pseudo-time step halving each time (seen for 70 iterations at
    /// d = d̂ (1 + 1e-9) in a benchmark draw), whereas listed it meets the
    /// barrier's repulsion. Measured when introduced, refreshing at once
    /// (rather than below 0.1) took the median benchmark draw with contact
    /// from 1619 to 909 Newton iterations (40 draws) and two 12 × 12 contact
    /// sweeps from 109.9k / 103.3k to 76.7k / 92.9k iterations, typical
    /// points unchanged (median ratio 1.00).
    pub fn contact_step_limit(&self, x: &[f64], dx: &[f64]) -> f64 {
        let Some(cm) = &self.contact else { return 1.0 };
        let geo = self.layout.geometric_dim();
        let mut zero = vec![0.0; x.len()];
        zero[..geo].copy_from_slice(&dx[..geo]);
        let (from, step) = (self.layout.shape(x), self.displacement_shape(&zero));
        let radius = cm.barrier.d_hat + cm.margin;
        let bounds = crate::contact::step_bounds(
            &from,
            &step,
            &cm.listed_at,
            &cm.candidates,
            &cm.watched,
            cm.barrier.d_hat,
            radius,
        );
        let mut alpha = bounds.impact.min(1.0);
        for c in 0..2 {
            for (p, d) in from.curves[c].iter().zip(&step.curves[c]).skip(1) {
                if d.r < 0.0 {
                    alpha = alpha.min(0.8 * p.r / -d.r);
                }
            }
        }
        // A step that moves some node further than the candidates reach is
        // an overshoot for the line search to cut, not a reason to refresh.
        let moderate = dx[..geo].iter().all(|d| d.abs() <= 0.5 * cm.margin);
        if bounds.watched < alpha {
            // Pairs that a step wanted to bring within d̂ join the barrier at the next refresh.
            cm.approaching.lock().extend(bounds.approaching);
            if moderate && bounds.watched < REFRESH_FRACTION * alpha {
                return 0.0;
            }
            alpha = bounds.watched;
        }
        if bounds.unlisted < alpha {
            if bounds.refreshable {
                return 0.0;
            }
            alpha = bounds.unlisted;
        }
        alpha
    }

    /// The node displacements of an unknown increment, as a Shape.
    fn displacement_shape(&self, dx: &[f64]) -> Shape {
        let curve = |c: usize| -> Vec<Point> {
            (0..=self.layout.elements[c])
                .map(|i| {
                    let [r, z] = self.layout.node_dofs(c, i);
                    Point::new(r.map_or(0.0, |k| dx[k]), dx[z.unwrap()])
                })
                .collect()
        };
        Shape { curves: [curve(0), curve(1), curve(2)] }
    }

    /// Pinning weight η of the membrane caps (`None` for liquid caps).
    pub fn pinning(&self) -> Option<f64> {
        match &self.caps {
            Caps::Membrane { .. } => Some(self.physics.pinning),
            _ => None,
        }
    }

    /// Set the pinning weight η of membrane caps (no effect on liquid caps).
    pub fn set_pinning(&mut self, value: f64) {
        if let Caps::Membrane { .. } = self.caps {
            self.physics.pinning = value;
        }
    }

    /// Make `x0` an exact equilibrium: add the load g = −F(x0) on the node
    /// coordinates. Used when the membrane forms on the discrete reference
    /// state: that state is in equilibrium with the reference's
    /// equidistribution forces on the caps, which the current model (caps'
    /// nodes material) does not have. The missing forces are the discrete
    /// tangential residuals of the surface energy, O(h²): without this load
    /// Ṽ = 1 relaxes them into λ − 1 = O(h²) instead of reproducing λ = 1.
    /// The membrane carries them as it carries tension, so the load is
    /// weighted by the meridional tension (see
    /// [`Model::update_consistency_weights`]) and vanishes on a crumpled
    /// patch, whose nodes it would otherwise push around.
    pub fn set_consistency_load(&mut self, x0: &[f64]) {
        self.consistency = None;
        let mut f = vec![0.0; x0.len()];
        self.evaluate(x0, &mut f, None).expect("the reference state evaluates");
        let geo = self.layout.geometric_dim();
        let g: Vec<f64> = f.iter().enumerate().map(|(i, v)| if i < geo { -v } else { 0.0 }).collect();
        self.consistency = Some(Consistency { g, x0: x0.to_vec(), w: vec![1.0; x0.len()] });
    }

    /// Weights of the consistency load from the state `x`: on each cap node
    /// the adjacent elements' mean meridional tension over γα, clamped to
    /// [0, 1] (held fixed during a solve, so the load stays conservative).
    pub fn update_consistency_weights(&mut self, x: &[f64]) {
        let Caps::Membrane { laws, .. } = &self.caps else { return };
        let Some(cl) = &self.consistency else { return };
        let shape = self.layout.shape(x);
        let mut w = cl.w.clone();
        let mut triple = Vec::new();
        for c in 0..2 {
            let Some(st) = self.midpoint_stretches(&shape, c) else { return };
            let ratio: Vec<f64> =
                st.iter().map(|&(ls, lt)| (laws[c].tensions(ls, lt).0 / laws[c].gamma()).clamp(0.0, 1.0)).collect();
            let n = ratio.len();
            for i in 0..n {
                let wi = if i == 0 { ratio[0] } else { 0.5 * (ratio[i - 1] + ratio[i]) };
                for k in self.layout.node_dofs(c, i).into_iter().flatten() {
                    w[k] = wi;
                }
            }
            triple.push(ratio[n - 1]);
        }
        for k in self.layout.node_dofs(0, self.layout.elements[0]).into_iter().flatten() {
            w[k] = 0.5 * (triple[0] + triple[1]);
        }
        if let Some(cl) = &mut self.consistency {
            cl.w = w;
        }
    }

    /// Set the mean-length unknowns m of `x` to the mean weighted segment
    /// length of their curves (their value at stationarity).
    pub fn init_means(&self, x: &mut [f64]) {
        let shape = self.layout.shape(x);
        for c in 0..3 {
            if let Some(mi) = self.layout.mean_index(c) {
                let n = self.layout.elements[c];
                let pts = &shape.curves[c];
                x[mi] =
                    (0..n).map(|e| pts[e].distance(pts[e + 1]) / self.spacing[c].weight(e, n)).sum::<f64>() / n as f64;
            }
        }
    }

    /// The KKT sparsity pattern.
    pub fn pattern(&self) -> &Pattern {
        &self.pattern
    }

    /// Indices of the volume multipliers (p, q), whose residual rows are the
    /// negated constraints.
    pub fn multipliers(&self) -> &[usize] {
        &self.multiplier_indices
    }

    /// Block structure of the KKT matrix: the three curves' unknowns are
    /// independent chains of half-bandwidth 3 (node i couples to nodes
    /// i ± 1); the triple-line node, the auxiliary unknowns and the
    /// multipliers are the dense border. With contact candidates the
    /// structure is adaptive: the pairs' couplings are optional, and at each
    /// factorisation the unknowns of the pairs within d̂ (nonzero couplings)
    /// form a fourth chain in reverse Cuthill–McKee order (see
    /// [`crate::linalg::KktSolver`]). Band LU costs ~4 n b² flops for n
    /// unknowns of bandwidth b against 2n³/3 for the dense border; taking
    /// every candidate's unknowns, as before, made that chain 212 unknowns
    /// of bandwidth 51 at the N = 200 benchmark state, where the 1051
    /// candidates within d̂ + margin have 58 unknowns in pairs within d̂
    /// (bandwidth 19): factor 256 → 121 µs, solve 64 → 39 µs.
    pub fn structure(&self) -> Structure {
        let l = &self.layout;
        let ranges: Vec<_> = (0..3).map(|c| l.curve_offset[c]..l.curve_offset[c] + 2 * l.elements[c] - 1).collect();
        let mut base = Structure::from_ranges(l.dim(), &ranges, 3);
        base.adaptive = self.contact_pairs_near();
        base
    }

    /// Max-norm of a residual: nodal forces (the energy's gradient per
    /// node, i.e. force density integrated over the node's cell) and volume
    /// defects. Not scaled by N: the round-off floor of the nodal forces,
    /// about 10 ε γ max|x| N from differencing node coordinates over segments of
    /// length ~1/N, stays near 1e-12 up to N ≈ 1000, below the default tolerance.
    /// NaN when an entry is (`f64::max` would drop it, and a NaN residual
    /// must never count as converged).
    pub fn residual_norm(&self, f: &[f64]) -> f64 {
        crate::linalg::abs_max(std::iter::once(f))
    }

    /// Check that the nodes can be evaluated: finite, cap nodes off the far
    /// side of the axis (zero-length segments are caught during assembly).
    fn check_points(&self, shape: &Shape) -> Result<(), InvalidState> {
        for (c, pts) in shape.curves.iter().enumerate() {
            for (i, p) in pts.iter().enumerate() {
                if !p.r.is_finite() || !p.z.is_finite() {
                    return Err(InvalidState::NonFinite);
                }
                if c < 2 && p.r < 0.0 {
                    return Err(InvalidState::CrossedAxis { curve: CURVE_NAMES[c], node: i, r: p.r });
                }
            }
        }
        Ok(())
    }

    /// Evaluate the residual `f` and, when `jac` is given, the KKT matrix
    /// values (in [`Model::pattern`] order) at `x`.
    pub fn evaluate(&self, x: &[f64], f: &mut [f64], jac: Option<&mut [f64]>) -> Result<Evaluation, InvalidState> {
        self.evaluate_with(&self.physics, x, f, jac)
    }

    /// [`Model::evaluate`] with other physical parameters (continuation).
    pub fn evaluate_with(
        &self,
        ph: &Physics,
        x: &[f64],
        f: &mut [f64],
        jac: Option<&mut [f64]>,
    ) -> Result<Evaluation, InvalidState> {
        self.assemble_cut(ph, x, f, jac.map(|j| (j, false)), self.cut.get())
    }

    /// [`Model::evaluate`] into Jacobian values that are already zero (a
    /// caller that cleared them where a thread was idle): the same bits.
    pub fn evaluate_cleared(&self, x: &[f64], f: &mut [f64], jac: &mut [f64]) -> Result<Evaluation, InvalidState> {
        debug_assert!(jac.iter().all(|&v| v == 0.0), "the Jacobian values must be zero");
        self.assemble_cut(&self.physics, x, f, Some((jac, true)), self.cut.get())
    }

    /// [`Model::evaluate_with`] with the segment loop cut at `cut`; the
    /// Jacobian values with whether they are zero already.
    fn assemble_cut(
        &self,
        ph: &Physics,
        x: &[f64],
        f: &mut [f64],
        jac: Option<(&mut [f64], bool)>,
        cut: usize,
    ) -> Result<Evaluation, InvalidState> {
        let shape = self.layout.shape(x);
        self.check_points(&shape)?;
        f.fill(0.0);
        let mut jac = jac.map(|(j, cleared)| {
            if !cleared {
                j.fill(0.0);
            }
            j
        });
        let (pi, qi) = (self.layout.p_index(), self.layout.q_index());
        let q = x[qi];
        let mut ev = Evaluation::default();

        // The segment terms in two halves of about equal cost, the first
        // here and the second on the helper thread (`crate::parallel`), with
        // the segment at the cut between them added after the join, so that
        // the halves share no node. Each segment adds to a slot of F or J at
        // most once, so a node, shared by two segments, receives two
        // additions, which commute; the last segment of each curve, ending
        // at the triple-line node that all three share, is added after the
        // join too, in curve order; and the totals (energy, potential,
        // volumes, the mean-length entries) are replayed in segment order.
        // The result does not depend on the cut or on who runs which half:
        // bitwise the serial one. So the cut may follow the halves' times
        // ([`AdaptiveCut`]).
        let n = self.layout.elements;
        let offset = [0, n[0], n[0] + n[1]];
        let segments = offset[2] + n[2];
        let mut totals = vec![SegmentTotals::default(); segments];
        let mut shares: [Option<ContactShare>; 2] = [None, None];
        let first_error = {
            let out = Sink::new(f, jac.as_deref_mut());
            // Segments [lo, hi) of the concatenated curves but the last of each.
            let half = |lo: usize, hi: usize, totals: &mut [SegmentTotals]| -> Result<(), (usize, InvalidState)> {
                for c in 0..3 {
                    let (a, b) = (lo.max(offset[c]), hi.min(offset[c] + n[c] - 1));
                    if a < b {
                        let t = &mut totals[a - lo..b - lo];
                        self.add_segments(ph, &shape, x, c, a - offset[c]..b - offset[c], &out, t)
                            .map_err(|(e, err)| (offset[c] + e, err))?;
                    }
                }
                Ok(())
            };
            let cut = cut.min(segments);
            let (here, rest) = totals.split_at_mut(cut);
            let there = rest.get_mut(1..).unwrap_or_default();
            let (mut r_here, mut r_there) = (Ok(()), Ok(()));
            // Each half takes every other contact pair too.
            let share = |first| self.contact.as_ref().map(|cm| Self::contact_share(cm, &shape, first));
            let [share_here, share_there] = &mut shares;
            let (mut t_here, mut t_there) = (0.0, 0.0);
            crate::parallel::join(
                || {
                    let start = std::time::Instant::now();
                    r_here = half(0, cut, here);
                    *share_here = share(0);
                    t_here = start.elapsed().as_secs_f64();
                },
                || {
                    let start = std::time::Instant::now();
                    r_there = if cut < segments { half(cut + 1, segments, there) } else { Ok(()) };
                    *share_there = share(1);
                    t_there = start.elapsed().as_secs_f64();
                },
            );
            self.cut.balance(cut, segments, t_here, t_there);
            let mut errors = [r_here.err(), r_there.err()].into_iter().flatten().collect::<Vec<_>>();
            let lasts = (0..3).map(|c| offset[c] + n[c] - 1);
            let mut deferred: Vec<usize> = lasts.chain((cut < segments).then_some(cut)).collect();
            deferred.sort_unstable();
            deferred.dedup();
            for g in deferred {
                let c = (0..3).rfind(|&c| offset[c] <= g).expect("curve 0 starts at 0");
                let e = g - offset[c];
                if let Err((_, err)) = self.add_segments(ph, &shape, x, c, e..e + 1, &out, &mut totals[g..g + 1]) {
                    errors.push((g, err));
                }
            }
            errors.into_iter().min_by_key(|(g, _)| *g)
        };
        // The first invalid segment in segment order, as a serial loop stops.
        if let Some((_, e)) = first_error {
            return Err(e);
        }
        let mut k = 0;
        for c in 0..3 {
            let mean = self.layout.mean_index(c).map(|mi| (mi, self.segments[c][0].mean_diag));
            for t in &totals[k..k + n[c]] {
                ev.add_energy(t.energy[0]);
                ev.add_energy(t.energy[1]);
                for &v in &t.potential[..t.potentials] {
                    ev.add_potential(v);
                }
                ev.drop_volume += t.drop_volume;
                ev.oil_volume += t.oil_volume;
                ev.round_off = ev.round_off.max(t.round_off);
                ev.stall_floor = ev.stall_floor.max(t.stall_floor);
                if let Some((mi, diag)) = mean {
                    f[mi] += t.mean[0];
                    if let Some(j) = jac.as_deref_mut() {
                        j[diag] += t.mean[1];
                    }
                }
            }
            k += n[c];
        }
        if let (Some(cm), [Some(a), Some(b)]) = (&self.contact, shares) {
            self.add_contact(cm, [a, b], &shape, f, jac.as_deref_mut(), &mut ev)?;
        }
        // Wall: wetting energy, the oil column's moment and volume.
        let zw_i = self.layout.wall_index();
        let zw = x[zw_i];
        let [ew, dew] = wall::energy(ph.container_radius, ph.wall_angle, zw);
        let [mw, dmw, d2mw] = gravity::wall_column_moment(ph.container_radius, zw);
        let [vw, dvw] = volume::wall_column(ph.container_radius, zw);
        ev.add_energy(ew + ph.bond * mw);
        ev.oil_volume += vw;
        f[zw_i] += dew + ph.bond * dmw - q * dvw;
        if let Some(j) = jac {
            j[self.wall_slots[0]] += ph.bond * d2mw;
            j[self.wall_slots[1]] -= dvw;
            j[self.wall_slots[2]] -= dvw;
        }
        f[pi] = -(ev.drop_volume - ph.drop_volume);
        f[qi] = -(ev.oil_volume - ph.oil_volume);
        ev.energy += ev.compensation[0];
        ev.add_potential(ev.energy);
        if let Some(cl) = &self.consistency {
            for i in 0..self.layout.geometric_dim() {
                let load = cl.w[i] * cl.g[i];
                f[i] += load;
                ev.add_potential(load * (x[i] - cl.x0[i]));
            }
        }
        ev.potential += ev.compensation[1];
        Ok(ev)
    }

    /// Where the segment loop is first cut into two halves of about equal
    /// cost (then [`AdaptiveCut`] moves it): a position in the curves'
    /// concatenated segments. A membrane segment (two inner W*_ε solves)
    /// costs about 2.25 liquid ones (profile of the benchmark path, N = 200,
    /// on an Intel Xeon; on an AMD EPYC the calling thread's half was 5 %
    /// the longer at this cut).
    fn balanced_cut(&self) -> usize {
        let cost = |c: usize| match (&self.caps, c) {
            (Caps::Membrane { .. }, 0 | 1) => 9,
            _ => 4,
        };
        let n = self.layout.elements;
        let total: usize = (0..3).map(|c| cost(c) * n[c]).sum();
        let (mut at, mut acc) = (0, 0);
        for c in 0..3 {
            if 2 * (acc + cost(c) * n[c]) >= total {
                return at + (total / 2 - acc).div_ceil(cost(c)).min(n[c]);
            }
            acc += cost(c) * n[c];
            at += n[c];
        }
        at
    }

    /// The terms of segments `range` of curve `c`, scattered into `out` with
    /// one addition per slot and segment, their totals into `totals` (one
    /// per segment); stops at the first invalid one.
    #[allow(clippy::too_many_arguments)]
    fn add_segments(
        &self,
        ph: &Physics,
        shape: &Shape,
        x: &[f64],
        c: usize,
        range: std::ops::Range<usize>,
        out: &Sink,
        totals: &mut [SegmentTotals],
    ) -> Result<(), (usize, InvalidState)> {
        let pts = &shape.curves[c];
        let n = self.layout.elements[c];
        let (p, q) = (x[self.layout.p_index()], x[self.layout.q_index()]);
        let (sd, sl) = volume::curve_signs(c);
        let weight = ph.bond * gravity::curve_weight(c, ph.density_ratio);
        for (e, t) in range.zip(totals) {
            let (a, b) = (pts[e], pts[e + 1]);
            let len = length(a, b);
            if len.value.is_nan() || len.value <= 1e-14 {
                return Err((e, InvalidState::DegenerateSegment { curve: CURVE_NAMES[c], element: e }));
            }
            let mut lag = SegmentJet::default();
            match (&self.caps, c) {
                (Caps::Membrane { laws, reference, elements }, 0 | 1) => {
                    let (a0, b0) = (reference[c][e], reference[c][e + 1]);
                    let j = laws[c].element_with_length(&len, a, b, &elements[c][e], ph.smoothing);
                    t.energy[0] = j.value;
                    lag.add_scaled(&j, 1.0);
                    let pin = pinning(ph.pinning, n, a, b);
                    t.add_potential(pin.value);
                    lag.add_scaled(&pin, 1.0);
                    if let Some(floor) =
                        compression_floor_with_length(COMPRESSION_FLOOR_WEIGHT, &len, a0, b0, elements[c][e].length())
                    {
                        if !floor.value.is_finite() {
                            return Err((e, InvalidState::Collapsed { curve: CURVE_NAMES[c], element: e }));
                        }
                        t.add_potential(floor.value);
                        lag.add_scaled(&floor, 1.0);
                    }
                }
                _ => {
                    let gamma = if c < 2 { ph.gamma[c] } else { 1.0 };
                    surface::add_segment(&mut lag, gamma, &len, a, b);
                    t.energy[0] = lag.value;
                }
            }
            t.energy[1] = gravity::add_segment(&mut lag, weight, a, b);
            let v = crate::geometry::volume(a, b);
            t.drop_volume = sd * v.value;
            t.oil_volume = sl * v.value;
            lag.add_scaled(&v, -(p * sd + q * sl));
            let s = &self.segments[c][e];
            let gmax = lag.grad.iter().fold(0.0f64, |m, g| m.max(g.abs()));
            let size = a.r.abs().max(a.z.abs()) + b.r.abs().max(b.z.abs());
            t.round_off = f64::EPSILON * gmax * size / len.value;
            let hmax = lag.hess.iter().map(|row| row.iter().map(|h| h.abs()).sum::<f64>()).fold(0.0, f64::max);
            t.stall_floor = f64::EPSILON * size * hmax;
            let mean = self.layout.mean_index(c).map(|mi| {
                let w = self.spacing[c].weight(e, n);
                let (value, g, h) = equidistribution_with_length(n as f64, w, x[mi], &len);
                t.add_potential(value);
                for i in 0..4 {
                    lag.grad[i] += g[i];
                    for j in 0..4 {
                        lag.hess[i][j] += h[i][j];
                    }
                }
                t.mean = [g[4], h[4][4]];
                h
            });
            out.scatter(s, &lag);
            if out.has_jac() {
                for k in 0..4 {
                    if s.dofs[k] == FIXED {
                        continue;
                    }
                    if let Some(h) = &mean {
                        out.add_j(s.mean[k][0], h[k][4]);
                        out.add_j(s.mean[k][1], h[4][k]);
                    }
                    let [dp, pd, dq, qd] = s.border[k];
                    if dp != FIXED {
                        out.add_j(dp, -sd * v.grad[k]);
                        out.add_j(pd, -sd * v.grad[k]);
                    }
                    if dq != FIXED {
                        out.add_j(dq, -sl * v.grad[k]);
                        out.add_j(qd, -sl * v.grad[k]);
                    }
                }
            }
        }
        Ok(())
    }

    /// The barrier jets of every other candidate pair from `first` (the
    /// two shares of an evaluation's halves), and the first of those pairs
    /// that penetrates and of every other watched pair within d̂.
    fn contact_share(cm: &ContactModel, shape: &Shape, first: usize) -> ContactShare {
        let mut share = ContactShare::default();
        for (k, pair) in cm.candidates.iter().enumerate().skip(first).step_by(2) {
            // Most candidates lie beyond d̂: the box gap (a lower bound of
            // the distance) passes them without the distance.
            if pair.box_gap(shape) >= cm.barrier.d_hat {
                continue;
            }
            let [p, a, b] = pair.points(shape);
            let w = cm.weights[pair.node.0][pair.node.1];
            let (d, _) = crate::energy::contact::point_segment(p, a, b);
            if d <= 0.0 {
                share.penetration = Some(k);
                break;
            }
            // Within d̂ of the segment's box, not of the segment: no barrier.
            if d >= cm.barrier.d_hat {
                continue;
            }
            let Some(jet) = cm.barrier.pair(w, p, a, b) else { continue };
            // Round-off of a barrier force: its terms are ~|∇| |x|/d.
            let gmax = jet.grad.iter().fold(0.0f64, |m, g| m.max(g.abs()));
            let size = p.r.abs().max(p.z.abs()) + a.r.abs().max(a.z.abs()) + b.r.abs().max(b.z.abs());
            share.jets.push((k, jet, f64::EPSILON * gmax * size / d));
        }
        share.stale = cm.watched.iter().enumerate().skip(first).step_by(2).find_map(|(k, pair)| {
            (pair.box_gap(shape) < cm.barrier.d_hat && pair.distance(shape) < cm.barrier.d_hat).then_some(k)
        });
        share
    }

    /// Barrier terms of the candidate pairs (the jets of both shares, added
    /// in candidate order: bitwise one serial loop) and of cap nodes near
    /// the axis.
    fn add_contact(
        &self,
        cm: &ContactModel,
        shares: [ContactShare; 2],
        shape: &Shape,
        f: &mut [f64],
        mut jac: Option<&mut [f64]>,
        ev: &mut Evaluation,
    ) -> Result<(), InvalidState> {
        // A serial loop stops at the first penetrating pair, then checks
        // the watched ones in order.
        if let Some(k) = shares.iter().filter_map(|s| s.penetration).min() {
            let node = cm.candidates[k].node;
            return Err(InvalidState::Penetration { curve: CURVE_NAMES[node.0], node: node.1 });
        }
        if let Some(k) = shares.iter().filter_map(|s| s.stale).min() {
            return Err(InvalidState::StaleContacts { curve: CURVE_NAMES[cm.watched[k].segment.0] });
        }
        // The two shares' jets back in candidate order (the indices differ).
        let [even, odd] = shares;
        let mut jets = even.jets;
        jets.extend(odd.jets);
        jets.sort_unstable_by_key(|&(k, _, _)| k);
        for (k, jet, round_off) in jets {
            let ps = &cm.slots[k];
            ev.add_potential(jet.value);
            ev.round_off = ev.round_off.max(round_off);
            for k in 0..6 {
                if ps.dofs[k] != FIXED {
                    f[ps.dofs[k]] += jet.grad[k];
                }
            }
            if let Some(j) = jac.as_deref_mut() {
                for k in 0..36 {
                    if ps.hess[k] != FIXED {
                        j[ps.hess[k]] += jet.hess[k / 6][k % 6];
                    }
                }
            }
        }
        for c in 0..2 {
            for (i, p) in shape.curves[c].iter().enumerate().skip(1) {
                let Some([v, d, d2]) = cm.barrier.axis(cm.weights[c][i], p.r) else { continue };
                let [Some(k), _] = self.layout.node_dofs(c, i) else { continue };
                ev.add_potential(v);
                f[k] += d;
                if let Some(j) = jac.as_deref_mut() {
                    j[self.pattern.slot(k, k)] += d2;
                }
            }
        }
        Ok(())
    }

    /// ∂F/∂(parameter) at `x` with parameters `ph`: exact, except in log ε
    /// and log η (central differences).
    pub fn parameter_derivative(&self, ph: &Physics, param: Parameter, x: &[f64], out: &mut [f64]) {
        out.fill(0.0);
        match param {
            Parameter::DropVolume => out[self.layout.p_index()] = 1.0,
            Parameter::OilVolume => out[self.layout.q_index()] = 1.0,
            Parameter::LogSmoothing | Parameter::LogPinning => {
                // Central difference in log10 ε or log10 η.
                let h = 1e-4;
                let (mut lo, mut hi) = (ph.clone(), ph.clone());
                lo.set(param, ph.get(param) - h);
                hi.set(param, ph.get(param) + h);
                let mut f = vec![0.0; x.len()];
                if self.evaluate_with(&hi, x, out, None).is_ok() && self.evaluate_with(&lo, x, &mut f, None).is_ok() {
                    out.iter_mut().zip(&f).for_each(|(o, l)| *o = (*o - l) / (2.0 * h));
                } else {
                    out.fill(0.0);
                }
            }
            Parameter::WallAngle => {
                out[self.layout.wall_index()] = wall::d_gradient_d_angle(ph.container_radius, ph.wall_angle)
            }
            Parameter::Bond => {
                let shape = self.layout.shape(x);
                for c in 0..3 {
                    let w = gravity::curve_weight(c, ph.density_ratio);
                    for (e, s) in self.segments[c].iter().enumerate() {
                        let m = gravity::segment(w, shape.curves[c][e], shape.curves[c][e + 1]);
                        for k in 0..4 {
                            if s.dofs[k] != FIXED {
                                out[s.dofs[k]] += m.grad[k];
                            }
                        }
                    }
                }
                let zw = self.layout.wall_index();
                out[zw] += gravity::wall_column_moment(ph.container_radius, x[zw])[1];
            }
        }
    }

    /// Add `scale` × the H¹(0,1) metric of each curve, ∫ (σ·δσ + σ'·δσ') ds
    /// on the uniform parameter mesh, to the geometric block of `jac`, and
    /// −`scale` × [`MULTIPLIER_METRIC`] to the diagonal of p, q.
    pub fn add_metric(&self, jac: &mut [f64], scale: f64) {
        // Volume constraints relaxed by the same pseudo-time: −(1/Δt) on the
        // multipliers' diagonal, so a short step corrects a volume defect only
        // partly instead of with a multiplier jump ∝ 1/Δt.
        for &k in &self.multiplier_indices {
            jac[self.pattern.slot(k, k)] -= scale * MULTIPLIER_METRIC;
        }
        for c in 0..3 {
            let n = self.layout.elements[c] as f64;
            let ds = 1.0 / n;
            let (diag, off) = (scale * (ds / 3.0 + 1.0 / ds), scale * (ds / 6.0 - 1.0 / ds));
            for s in &self.segments[c] {
                // Local (ra, za, rb, zb): couple ra–rb and za–zb.
                for (k, v) in [(0, diag), (5, diag), (10, diag), (15, diag), (2, off), (8, off), (7, off), (13, off)] {
                    if s.hess[k] != FIXED {
                        jac[s.hess[k]] += v;
                    }
                }
            }
        }
    }

    /// Per-element (λs, λθ at the midpoint) of a membrane cap.
    pub fn midpoint_stretches(&self, shape: &Shape, cap: usize) -> Option<Vec<(f64, f64)>> {
        let Caps::Membrane { reference, .. } = &self.caps else { return None };
        let (cur, refc) = (&shape.curves[cap], &reference[cap]);
        Some(
            (0..cur.len() - 1)
                .map(|e| {
                    let ls = length(cur[e], cur[e + 1]).value / refc[e].distance(refc[e + 1]);
                    let lt = (cur[e].r + cur[e + 1].r) / (refc[e].r + refc[e + 1].r);
                    (ls, lt)
                })
                .collect(),
        )
    }

    /// Regime of each element of a membrane cap at its midpoint.
    pub fn regimes(&self, shape: &Shape, cap: usize) -> Option<Vec<Regime>> {
        let Caps::Membrane { laws, .. } = &self.caps else { return None };
        Some(
            self.midpoint_stretches(shape, cap)?.into_iter().map(|(ls, lt)| laws[cap].relaxed(ls, lt).regime).collect(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analytic::Lens;

    /// A smooth, non-equilibrium state: the lens with a wavy perturbation.
    fn perturbed(model: &Model, lens: &Lens) -> Vec<f64> {
        let mut x = vec![0.0; model.layout.dim()];
        let mut shape = lens.shape(model.layout.elements);
        for (c, pts) in shape.curves.iter_mut().enumerate() {
            let n = pts.len();
            for (i, p) in pts.iter_mut().enumerate().take(n - 1).skip(1) {
                let s = i as f64 / n as f64;
                p.r += 0.01 * (7.0 * s + c as f64).sin();
                p.z += 0.02 * (5.0 * s - c as f64).cos();
            }
        }
        model.layout.set_shape(&shape, &mut x);
        model.init_means(&mut x);
        x[model.layout.p_index()] = 3.0;
        x[model.layout.q_index()] = 0.7;
        x
    }

    fn physics() -> Physics {
        Physics {
            gamma: [2.5, 1.8],
            bond: 1.3,
            density_ratio: 0.6,
            wall_angle: 0.3,
            container_radius: 3.0,
            drop_volume: 1.0,
            oil_volume: 18.0 * std::f64::consts::PI,
            smoothing: 0.0,
            pinning: 1e-3,
        }
    }

    /// Every Jacobian entry against central differences of the residual,
    /// and every residual entry of the parameter derivative likewise.
    fn check_jacobian(model: &Model, x: &[f64]) {
        let n = x.len();
        let mut f = vec![0.0; n];
        let mut jac = vec![0.0; model.pattern().nnz()];
        model.evaluate(x, &mut f, Some(&mut jac)).unwrap();
        let mut dense = vec![vec![0.0; n]; n];
        for (i, j, k) in model.pattern().entries() {
            dense[i][j] = jac[k];
        }
        let (mut fp, mut fm) = (vec![0.0; n], vec![0.0; n]);
        let mut worst: f64 = 0.0;
        for j in 0..n {
            let h = 1e-6 * (1.0 + x[j].abs());
            let mut xp = x.to_vec();
            xp[j] += h;
            model.evaluate(&xp, &mut fp, None).unwrap();
            xp[j] -= 2.0 * h;
            model.evaluate(&xp, &mut fm, None).unwrap();
            for i in 0..n {
                let fd = (fp[i] - fm[i]) / (2.0 * h);
                let err = (fd - dense[i][j]).abs() / (1.0 + fd.abs());
                worst = worst.max(err);
                assert!(err < 1e-5, "J[{i}][{j}] = {} but finite differences give {fd}", dense[i][j]);
            }
        }
        for param in [Parameter::Bond, Parameter::WallAngle, Parameter::DropVolume, Parameter::OilVolume] {
            let mut d = vec![0.0; n];
            model.parameter_derivative(&model.physics, param, x, &mut d);
            let h = 1e-6;
            let (mut pp, mut pm) = (model.physics.clone(), model.physics.clone());
            pp.set(param, pp.get(param) + h);
            pm.set(param, pm.get(param) - h);
            model.evaluate_with(&pp, x, &mut fp, None).unwrap();
            model.evaluate_with(&pm, x, &mut fm, None).unwrap();
            for i in 0..n {
                let fd = (fp[i] - fm[i]) / (2.0 * h);
                assert!((fd - d[i]).abs() < 1e-6 * (1.0 + fd.abs()), "dF/d{param:?}[{i}] = {} vs {fd}", d[i]);
            }
        }
        println!("worst relative Jacobian discrepancy {worst:.2e}");
    }

    #[test]
    fn reference_jacobian_matches_finite_differences() {
        let ph = physics();
        let lens = Lens::new(2.5, 1.8, 1.0, 3.0, ph.oil_volume);
        let layout = Layout::new([12, 10, 14], [true; 3], 3.0);
        let spacing = [Spacing::Uniform, Spacing::Graded(0.3), Spacing::Uniform];
        let model = Model::new(layout, ph, Caps::Liquid, spacing);
        let x = perturbed(&model, &lens);
        check_jacobian(&model, &x);
    }

    /// A coarse liquid model (uniform spacing) at a perturbed lens, for the contact tests.
    fn coarse_lens_model() -> (Model, Vec<f64>) {
        let ph = physics();
        let lens = Lens::new(2.5, 1.8, 1.0, 3.0, ph.oil_volume);
        let layout = Layout::new([12, 10, 14], [true; 3], 3.0);
        let model = Model::new(layout, ph, Caps::Liquid, [Spacing::Uniform, Spacing::Uniform, Spacing::Uniform]);
        let x = perturbed(&model, &lens);
        (model, x)
    }

    #[test]
    fn contact_jacobian_matches_finite_differences() {
        // A large barrier distance makes many node–segment pairs active,
        // across curves (near the triple line) and along one curve.
        let (mut model, x) = coarse_lens_model();
        model.enable_contact(Barrier::new(0.12, 1.0), 0.2, 0.12, &x);
        let cm = model.contact().unwrap();
        let shape = model.layout.shape(&x);
        let active = cm.candidates.iter().filter(|p| p.distance(&shape) < 0.12).count();
        println!("{} candidates, {active} active", cm.candidates.len());
        assert!(active >= 4);
        check_jacobian(&model, &x);
    }

    /// The error of a serial pass over the pairs at `x`: the first
    /// penetrating candidate, else the first watched pair within d̂.
    fn serial_contact_error(model: &Model, x: &[f64]) -> Option<String> {
        let (cm, shape) = (model.contact().unwrap(), model.layout.shape(x));
        let first = cm.candidates.iter().find(|p| p.distance(&shape) <= 0.0);
        let stale = cm.watched.iter().find(|p| p.distance(&shape) < cm.barrier.d_hat);
        first
            .map(|p| InvalidState::Penetration { curve: CURVE_NAMES[p.node.0], node: p.node.1 })
            .or(stale.map(|p| InvalidState::StaleContacts { curve: CURVE_NAMES[p.segment.0] }))
            .map(|e| e.to_string())
    }

    #[test]
    fn an_evaluation_names_the_first_penetrating_pair_then_the_first_stale_watched_one() {
        // The two halves of an evaluation take every other pair: the error
        // must be that of one serial pass, whichever half finds it.
        let (mut model, x) = coarse_lens_model();
        model.enable_contact(Barrier::new(0.12, 1.0), 0.2, 0.12, &x);
        let (cm, shape) = (model.contact().unwrap().clone(), model.layout.shape(&x));
        let evaluate = |x: &[f64]| {
            let mut f = vec![0.0; x.len()];
            let mut j = vec![0.0; model.pattern().nnz()];
            model.evaluate(x, &mut f, Some(&mut j)).err().map(|e| e.to_string())
        };
        assert_eq!(evaluate(&x), None);
        // Two free nodes each put onto a segment end of a candidate, chosen
        // so that the first penetrating candidates of the two halves' shares
        // have different nodes.
        let onto = |x: &mut [f64], pair: &Pair| {
            let [Some(kr), Some(kz)] = model.layout.node_dofs(pair.node.0, pair.node.1) else { return false };
            let a = shape.curves[pair.segment.0][pair.segment.1];
            (x[kr], x[kz]) = (a.r, a.z);
            true
        };
        let touching = |x: &[f64]| {
            let shape = model.layout.shape(x);
            cm.candidates
                .iter()
                .enumerate()
                .filter(|(_, p)| p.distance(&shape) <= 0.0)
                .map(|(k, _)| k)
                .collect::<Vec<_>>()
        };
        let x2 = (0..cm.candidates.len())
            .flat_map(|i| (i + 1..cm.candidates.len()).map(move |j| (i, j)))
            .find_map(|(i, j)| {
                let mut x2 = x.clone();
                let t =
                    (onto(&mut x2, &cm.candidates[i]) && onto(&mut x2, &cm.candidates[j])).then(|| touching(&x2))?;
                let first = |parity| t.iter().find(|&&k| k % 2 == parity).map(|&k| cm.candidates[k].node);
                let shape2 = model.layout.shape(&x2);
                let collapsed = shape2.curves.iter().any(|c| c.windows(2).any(|w| w[0].distance(w[1]) == 0.0));
                (!collapsed && first(0).is_some() && first(1).is_some() && first(0) != first(1)).then_some(x2)
            })
            .expect("two moves that make candidates of both parities and different nodes penetrate");
        let expect = serial_contact_error(&model, &x2);
        assert!(expect.as_deref().is_some_and(|e| e.contains("reached another interface")), "{expect:?}");
        assert_eq!(evaluate(&x2), expect);
        // A watched pair brought within d̂ (no candidate penetrating).
        let (k, pair) = cm
            .watched
            .iter()
            .enumerate()
            .find(|(_, p)| model.layout.node_dofs(p.node.0, p.node.1)[0].is_some())
            .expect("a watched pair of a free node");
        let [Some(kr), Some(kz)] = model.layout.node_dofs(pair.node.0, pair.node.1) else { unreachable!() };
        let [_, a, b] = pair.points(&shape);
        let mut x3 = x.clone();
        (x3[kr], x3[kz]) = (0.5 * (a.r + b.r) + 0.01 * cm.barrier.d_hat, 0.5 * (a.z + b.z));
        let expect = serial_contact_error(&model, &x3);
        println!("watched {k} {pair:?}: {expect:?}");
        assert!(expect.as_deref().is_some_and(|e| e.contains("folded onto itself")), "{expect:?}");
        assert_eq!(evaluate(&x3), expect);
    }

    #[test]
    fn a_step_limited_by_a_pair_a_refresh_would_list_asks_for_the_refresh() {
        // Candidates listed at x; at x2 a node of the meniscus has come
        // within the search radius of a far segment of its own curve, unlisted
        // (the list is stale). A step carrying it onto that segment is bounded
        // by the unlisted pair (linear in α: repeated, such cuts only approach
        // d̂), so the limit must be 0, the request for a refresh; after the
        // refresh the pair is a candidate and the collision check cuts the
        // step short of impact instead.
        let (mut model, x) = coarse_lens_model();
        let (d_hat, margin) = (0.002, 0.02);
        model.enable_contact(Barrier::new(d_hat, 1.0), margin, d_hat, &x);
        let shape = model.layout.shape(&x);
        let (a, b) = (shape.curves[2][10], shape.curves[2][11]);
        let (t, len) = (Point::new(b.r - a.r, b.z - a.z), a.distance(b));
        let normal = Point::new(-t.z / len, t.r / len);
        let mid = Point::new(0.5 * (a.r + b.r), 0.5 * (a.z + b.z));
        let [Some(kr), Some(kz)] = model.layout.node_dofs(2, 3) else { panic!("node 3 of Γ3 is free") };
        let gap = 0.5 * (d_hat + margin);
        let mut x2 = x.clone();
        (x2[kr], x2[kz]) = (mid.r + gap * normal.r, mid.z + gap * normal.z);
        let mut dx = vec![0.0; x.len()];
        (dx[kr], dx[kz]) = (-2.0 * gap * normal.r, -2.0 * gap * normal.z);
        let pair = Pair { node: (2, 3), segment: (2, 10) };
        assert!(!model.contact().unwrap().candidates.contains(&pair), "listed at x already");
        assert_eq!(
            model.contact_step_limit(&x2, &dx),
            0.0,
            "an unlisted pair within the search radius bounded the step"
        );
        model.refresh_contact(&x2);
        assert!(model.contact().unwrap().candidates.contains(&pair));
        let alpha = model.contact_step_limit(&x2, &dx);
        // Impact at α = 1/2: 0.8 of it.
        assert!((alpha - 0.4).abs() < 1e-9, "collision check of the listed pair: α = {alpha}");
    }

    #[test]
    fn the_potential_is_summed_with_its_rounding_errors_compensated() {
        // Terms whose naive sum loses the small ones entirely; the merit's
        // differences at a stall are of the order of the total's last digit.
        let terms = [1e16, 1.0, -1e16, 3.0, 1e-3, -1e-3];
        let (mut sum, mut comp) = (0.0, 0.0);
        terms.iter().for_each(|&t| compensated(&mut sum, &mut comp, t));
        assert_eq!(terms.iter().sum::<f64>(), 3.0, "the naive sum drops the 1");
        assert_eq!(sum + comp, 4.0);
        // 98 plus a thousand terms of 1e-15 (each below half an ulp of 98).
        let (mut sum, mut comp) = (98.0, 0.0);
        (0..1000).for_each(|_| compensated(&mut sum, &mut comp, 1e-15));
        assert!((sum + comp - (98.0 + 1e-12)).abs() < 2e-14, "{}", sum + comp - 98.0);
    }

    /// A membrane model at a radially deflated lens whose cap elements are
    /// taut, wrinkled and crumpled.
    fn deflated_membrane_model(equidistributed: [bool; 3]) -> (Model, Vec<f64>) {
        let ph = physics();
        let lens = Lens::new(2.5, 1.8, 1.0, 3.0, ph.oil_volume);
        let elements = [12, 10, 14];
        let reference = lens.shape(elements);
        let laws = [Membrane::new(18.0, 0.5, 2.5), Membrane::new(18.0, 0.5, 1.8)];
        let caps = Caps::membrane(laws, [reference.curves[0].clone(), reference.curves[1].clone()]);
        let layout = Layout::new(elements, equidistributed, 3.0);
        let model = Model::new(layout, ph, caps, [Spacing::Uniform, Spacing::Uniform, Spacing::Uniform]);
        let mut x = perturbed(&model, &lens);
        let mut shape = model.layout.shape(&x);
        for pts in shape.curves[..2].iter_mut() {
            let n = pts.len() - 1;
            for (i, p) in pts.iter_mut().enumerate().take(n).skip(1) {
                p.r *= 0.8 + 0.3 * (i as f64 / n as f64);
            }
        }
        model.layout.set_shape(&shape, &mut x);
        (model, x)
    }

    #[test]
    fn the_split_segment_loop_gives_the_same_sums_bitwise_wherever_it_is_cut() {
        // Cut at every segment boundary (0 and the end: one half empty, the
        // serial loop), run here or on the helper thread (whoever claims the
        // job first), or inside a rayon pool (always serial): every bit of F,
        // J and the totals must agree, with every curve equidistributed (its
        // mean-length slots written too) and membrane caps in all regimes.
        // Many rounds: two halves that shared a node would lose an addition
        // now and then (racing read–add–write), as a first version did.
        let (model, x) = deflated_membrane_model([true; 3]);
        let n = model.layout.dim();
        let eval = |cut: usize| {
            let (mut f, mut j) = (vec![0.0; n], vec![0.0; model.pattern().nnz()]);
            let ev = model.assemble_cut(&model.physics, &x, &mut f, Some((&mut j, false)), cut).unwrap();
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            let totals = [ev.energy, ev.potential, ev.drop_volume, ev.oil_volume, ev.round_off];
            (bits(&f), bits(&j), bits(&totals))
        };
        let segments: usize = model.layout.elements.iter().sum();
        let serial = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap().install(|| eval(0));
        for round in 0..200 {
            for cut in 0..=segments {
                assert!(eval(cut) == serial, "cut at {cut} (round {round}) differs from the serial loop");
            }
        }
    }

    #[test]
    fn the_adaptive_cut_balances_the_halves_and_stays_inside_the_loop() {
        // Halves timed by a cost per segment that is three times higher in
        // the first 200 segments (membrane) than in the last 100: from
        // either end the cut settles where the costs are within the 2 %
        // dead band, and never leaves [1, segments − 1].
        let cost = |e: usize| if e < 200 { 3.0 } else { 1.0 };
        let segments = 300;
        let times = |cut: usize| ((0..cut).map(cost).sum::<f64>(), (cut + 1..segments).map(cost).sum::<f64>());
        for start in [1, 150, 299] {
            let cut = AdaptiveCut(start.into());
            for _ in 0..100 {
                let (here, there) = times(cut.get());
                cut.balance(cut.get(), segments, here, there);
                assert!((1..segments).contains(&cut.get()), "cut {} from {start}", cut.get());
            }
            let (here, there) = times(cut.get());
            assert!(
                (here - there).abs() / (here + there) <= 0.02 + 3.0 / 700.0,
                "from {start}: {here} against {there}"
            );
        }
        // An empty loop's cut stays put.
        let cut = AdaptiveCut(1.into());
        cut.balance(1, 1, 1.0, 0.0);
        assert_eq!(cut.get(), 1);
    }

    #[test]
    fn an_evaluation_into_a_cleared_jacobian_gives_the_same_bits() {
        // `evaluate_cleared` skips the zero fill of a Jacobian its caller
        // cleared: the same F, J and totals as `evaluate` into a stale one.
        let (model, x) = deflated_membrane_model([true; 3]);
        let (n, nnz) = (model.layout.dim(), model.pattern().nnz());
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let (mut f, mut j) = (vec![0.5; n], vec![0.5; nnz]);
        let ev = model.evaluate(&x, &mut f, Some(&mut j)).unwrap();
        let (mut fc, mut jc) = (vec![0.5; n], vec![0.0; nnz]);
        let evc = model.evaluate_cleared(&x, &mut fc, &mut jc).unwrap();
        assert_eq!((bits(&f), bits(&j)), (bits(&fc), bits(&jc)));
        assert_eq!(ev, evc);
    }

    #[test]
    fn membrane_jacobian_matches_finite_differences() {
        // Deflated radially so that elements are taut, wrinkled and crumpled.
        let (model, x) = deflated_membrane_model([false, false, true]);
        let regimes: std::collections::HashSet<_> =
            (0..2).flat_map(|c| model.regimes(&model.layout.shape(&x), c).unwrap()).collect();
        println!("regimes present: {regimes:?}");
        assert!(regimes.len() >= 2, "the test state must mix regimes");
        check_jacobian(&model, &x);
    }
}
