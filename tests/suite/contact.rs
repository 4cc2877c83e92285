//! Non-penetration (issue #4): the contact barrier's states against the
//! source paper's model on the benchmark case (D = 0.6, γ2 = 1.8, Bo = 1,
//! θw = −π/25, E = 18, ν = 0.5), at N = 100 elements per curve.

use crate::common::{orders, params, sci};
use floatdrop::assembly::Model;
use floatdrop::evaporation::{ContactOptions, EvaporationOptions, evaporate, laws};
use floatdrop::geometry::{Point, Shape};
use floatdrop::reference::{ReferenceOptions, solve};
use floatdrop::solver::continuation::{BranchEnd, ContinuationError, SNAP_JUMPS, Stats};
use floatdrop::state;
use std::f64::consts::PI;

/// The converged states of a path, with their models.
struct Current {
    model: Model,
    x: Vec<f64>,
}

impl Current {
    fn shape(&self) -> Shape {
        self.model.layout.shape(&self.x)
    }
}

fn path(p: &floatdrop::config::Parameters, n: usize, ratios: &[f64], opts: &EvaporationOptions) -> Vec<Current> {
    let reference = solve(p, &ReferenceOptions::new([n; 3])).unwrap();
    let mut out = Vec::new();
    evaporate(&reference, laws(p), ratios, opts, |s| {
        if s.index.is_some() {
            out.push(Current { model: s.model.clone(), x: s.x.to_vec() });
        }
    })
    .unwrap();
    out
}

fn benchmark() -> floatdrop::config::Parameters {
    params(1.8, 1.0, -PI / 25.0, 0.6)
}

fn with_contact(distance: f64) -> EvaporationOptions {
    EvaporationOptions { contact: Some(ContactOptions { distance, ..Default::default() }), ..Default::default() }
}

/// Brute-force check, independent of the library's sweep: every pair of
/// segments of the three curves not sharing a node, by orientation tests.
fn brute_force_crossings(shape: &Shape) -> usize {
    let orient = |a: Point, b: Point, c: Point| (b.r - a.r) * (c.z - a.z) - (b.z - a.z) * (c.r - a.r);
    let cross = |a: Point, b: Point, c: Point, d: Point| {
        let (o1, o2, o3, o4) = (orient(a, b, c), orient(a, b, d), orient(c, d, a), orient(c, d, b));
        if o1 == 0.0 && o2 == 0.0 {
            // Collinear (a flat crumpled patch): they cross only if they overlap.
            let key = |p: Point| if (b.r - a.r).abs() >= (b.z - a.z).abs() { p.r } else { p.z };
            let (lo1, hi1) = (key(a).min(key(b)), key(a).max(key(b)));
            let (lo2, hi2) = (key(c).min(key(d)), key(c).max(key(d)));
            return lo1.max(lo2) <= hi1.min(hi2);
        }
        o1 * o2 <= 0.0 && o3 * o4 <= 0.0
    };
    let mut segs = Vec::new();
    for (c, pts) in shape.curves.iter().enumerate() {
        for i in 0..pts.len() - 1 {
            segs.push((c, i, pts[i], pts[i + 1]));
        }
    }
    let last = |c: usize| shape.curves[c].len() - 2;
    let mut count = 0;
    for (k, &(c1, i1, a, b)) in segs.iter().enumerate() {
        for &(c2, i2, p, q) in &segs[k + 1..] {
            let adjacent = if c1 == c2 { i1.abs_diff(i2) <= 1 } else { i1 == last(c1) && i2 == last(c2) };
            if !adjacent && cross(a, b, p, q) {
                count += 1;
            }
        }
    }
    count
}

#[test]
fn contact_removes_the_crossings_of_the_paper_model() {
    // Without contact Γ2 folds through Γ1/Γ3 near the triple line from
    // Ṽ ≈ 0.7 on; the benchmark path with contact must reach Ṽ = 0.4
    // (issue #4) with every state admissible.
    let p = benchmark();
    for (n, v) in [(100, 0.69), (200, 0.4)] {
        let free = path(&p, n, &[v], &EvaporationOptions::default());
        let constrained = path(&p, n, &[v], &with_contact(0.1));
        let (fs, cs) = (free[0].shape(), constrained[0].shape());
        let (nf, nc) = (brute_force_crossings(&fs), brute_force_crossings(&cs));
        println!("N = {n}, Ṽ = {v}: crossing segment pairs: contact off {nf}, contact on {nc}");
        assert!(nf > 0, "the paper model must cross at Ṽ = {v} (the case exercises contact)");
        assert_eq!(nc, 0, "contact = true must give an intersection-free state at Ṽ = {v}");
        assert_eq!(state::crossings(&cs).len(), 0);
        let (report, _) = state::contact_report(&constrained[0].model, &constrained[0].x).unwrap();
        println!("contact: {report:?}");
        assert!(report.active_pairs > 0, "the admissible state must press somewhere");
        assert!(!report.intervals["gamma2"].is_empty());
        // A quasi-static state is a local minimum (a stop that lowers onto a
        // saddle of the fold is moved off it).
        assert_eq!(state::unstable_modes(&constrained[0].model, &constrained[0].x), Some(0));
        // Energy: the constrained minimum is not below the unconstrained one.
        let (ef, ec) = (
            state::summary(&free[0].model, &free[0].x).energy,
            state::summary(&constrained[0].model, &constrained[0].x).energy,
        );
        println!("E* contact off {ef:.10}, on {ec:.10}, difference {:.3e}", ec - ef);
        assert!(ec >= ef - 1e-9, "constrained energy {ec} below the unconstrained {ef} at Ṽ = {v}");
    }
}

#[test]
fn contact_states_that_end_on_saddles_leave_them_for_minima() {
    // At N = 200 the benchmark's lowering to Ṽ = 0.69 ends on a saddle with
    // two unstable modes: its exit needs the trial starts moved back onto
    // the volume constraints (from the raw starts the descents return to
    // the saddle). At (γ2, Bo) = (1.85, 1.6), Ṽ = 0.4 (a point of the 8 × 8
    // sweep) every trial from the one-mode saddle reaches another one-mode
    // saddle or none: the exit must pass through the lowest of them. Before
    // both (twelfth session) the two states were reported as saddles. At
    // (γ2, Bo) = (1.8, 1.4818), Ṽ = 0.4 (a point of the 12 × 12 sweep at
    // N = 200) the lowering ends on a two-mode saddle; of the eight trials
    // six descend 5.8e-6 … 6.1e-6 below it but Newton does not converge from
    // there in 60 iterations, two reach saddles, and the second round ends
    // on a one-mode saddle: the exit needs the long gradient flow of a
    // rescue from below (its first trial's converges in 40 iterations to a
    // minimum 5.9e-6 below; twenty-sixth session; which points lower onto
    // such a saddle moves with the iterates' last bits).
    let cases =
        [(benchmark(), 0.69), (params(1.85, 1.6, -PI / 25.0, 0.6), 0.4), (params(1.8, 1.4818, -PI / 25.0, 0.6), 0.4)];
    for (p, v) in cases {
        let states = path(&p, 200, &[v], &with_contact(0.1));
        let modes = state::unstable_modes(&states[0].model, &states[0].x);
        assert_eq!(modes, Some(0), "γ2 = {}, Bo = {}, Ṽ = {v}", p.gamma2, p.bond);
    }
}

#[test]
fn contact_states_reached_along_different_paths_differ_by_less_than_the_mesh_error() {
    // With contact a discrete state is one of several nearby equilibria (the
    // fold's patch edges can settle an element apart), and which one a path
    // reaches depends on its steps. At (γ2, Bo) = (1.85, 1.3), Ṽ = 0.4 (a
    // point of the 8 × 8 sweep) the default steps and coarse ones (ΔṼ from
    // 0.1, at most 0.2) reach states 2.9e-4 apart in p at N = 200, with
    // different regime maps next to the contact, both 1.5e-4 from N = 400,
    // where the two paths agree to 1e-5 (thirteenth session). The spread is
    // a discretisation effect: it must stay below the coarser mesh's error
    // and shrink under refinement. Which paths split moves with the last
    // digits of the iterates; a failure here means the path dependence at
    // N = 400 has grown to the size of the N = 200 error.
    let p = params(1.85, 1.3, -PI / 25.0, 0.6);
    let mut coarse = with_contact(0.1);
    coarse.continuation.initial_step = 0.1;
    coarse.continuation.max_step = 0.2;
    let pressure = |n: usize, opts: &EvaporationOptions| {
        let s = path(&p, n, &[0.4], opts);
        assert_eq!(state::crossings(&s[0].shape()).len(), 0);
        state::summary(&s[0].model, &s[0].x).p
    };
    let fine = [pressure(400, &with_contact(0.1)), pressure(400, &coarse)];
    let mid = [pressure(200, &with_contact(0.1)), pressure(200, &coarse)];
    let spread_fine = (fine[0] - fine[1]).abs();
    let error_mid = mid.iter().map(|m| (m - fine[0]).abs()).fold(0.0, f64::max);
    println!(
        "p at N = 200: {:.8} / {:.8} (spread {:.2e}), N = 400: {:.8} / {:.8} (spread {spread_fine:.2e}); N = 200 error {error_mid:.2e}",
        mid[0],
        mid[1],
        (mid[0] - mid[1]).abs(),
        fine[0],
        fine[1],
    );
    assert!(error_mid < 5e-4, "N = 200 states {error_mid:.2e} from N = 400");
    assert!(
        spread_fine < 0.25 * error_mid,
        "the paths' spread at N = 400 ({spread_fine:.2e}) is not well below the N = 200 error ({error_mid:.2e})"
    );
}

#[test]
fn a_path_that_stops_is_retried_with_a_perturbed_path_pinning() {
    // Whether a contact path passes its stalls depends on the last digits
    // of the iterates, so a failure is retried with the path pinning
    // η × (1 + 1e-9). This point (γ2 = 1.7, Bo = 1.85, N = 100) stalls on
    // its first attempt and completes on the first retry (the twelfth
    // session's second-order correction let the points used before,
    // (1.75, 1.031) and (1.725, 1.25), pass without, the fifteenth
    // session's symmetric Schur complement (1.7, 1.9), the sixteenth's
    // cost-balanced segment loop (1.7, 1.85, which needs one again now),
    // the twenty-seventh's rescue with the filter's memory (1.7, 1.9)
    // once more). Which points
    // need a retry moves with any change of the iterates' last digits: if
    // one lets it pass without, pick another that needs one (the test must
    // exercise the retry; the γ2 ≤ 1.75 rows of that sweep have a few).
    let p = params(1.7, 1.85, -PI / 25.0, 0.6);
    let reference = solve(&p, &ReferenceOptions::new([100; 3])).unwrap();
    let opts = with_contact(0.1);
    let mut last = None;
    let stats = evaporate(&reference, laws(&p), &[0.4], &opts, |s| {
        if s.index.is_some() {
            last = Some(s.model.layout.shape(s.x));
        }
    })
    .unwrap_or_else(|e| panic!("the path stopped even with retries: {e}"));
    println!("{} Newton iterations, {} retries", stats.newton_iterations, stats.retries);
    assert!(stats.retries >= 1, "the path needed no retry: the test no longer exercises one");
    assert!(stats.retries <= floatdrop::solver::continuation::PERTURBATIONS);
    let shape = last.expect("the state at Ṽ = 0.4");
    assert_eq!(brute_force_crossings(&shape), 0);
}

#[test]
fn a_lowering_whose_branch_folds_back_is_retried_on_another_path_at_once() {
    // Found by a random scan of wide containers (R = 5.85, D = 1.01, γ2 > γ1,
    // N = 200): at Ṽ = 0.4 the exposed cap Γ1 folds onto itself next to the
    // triple line, and the lowering of ε from the path's 1e-3 stalls near
    // 2.7e-5, where pseudo-arclength in log ε finds its branch folding back
    // (log10 ε = −4.5604). The two round-off retries (path η × (1 + 1e-9))
    // followed it to the same fold (16942 Newton iterations, 11 s); the
    // retry on another path (η × 3) is taken at once and reaches the same
    // state.
    use floatdrop::config::Parameters;
    let p = Parameters {
        gamma1: 2.2675,
        gamma2: 2.9358,
        bond: 2.2970,
        density_ratio: 1.0077,
        wall_angle: 0.1889,
        container_radius: 5.848,
        oil_depth: 5.356,
        young: Some([46.973, 46.973]),
        poisson: Some(0.5),
    };
    let reference = solve(&p, &ReferenceOptions::new([200; 3])).unwrap();
    let mut last = None;
    let stats = evaporate(&reference, laws(&p), &[0.4], &with_contact(0.1), |s| {
        if s.index.is_some() {
            let report = state::contact_report(s.model, s.x).map(|(r, _)| r);
            last = Some((s.model.layout.shape(s.x), state::unstable_modes(s.model, s.x), report));
        }
    })
    .unwrap_or_else(|e| panic!("the path stopped: {e}"));
    println!("{} Newton iterations, {} retries", stats.newton_iterations, stats.retries);
    assert_eq!(stats.retries, 1, "a folding lowering is retried once, on another path");
    let (shape, modes, report) = last.expect("the state at Ṽ = 0.4");
    assert_eq!(brute_force_crossings(&shape), 0);
    assert_eq!(modes, Some(0), "the state is not a minimum");
    // The fold the retry passes: Γ1 in contact with itself.
    let report = report.expect("contact on");
    assert!(report.intervals["gamma1"].iter().any(|i| i.with.contains(&"self")), "{:?}", report.intervals);
}

#[test]
fn a_lowering_whose_branch_folds_back_in_epsilon_for_good_goes_on_from_a_minimum_beyond() {
    // Found by a random scan (thirty-seventh session; a soft film, E about
    // 1.5 γ2 (1 + ν), N = 200): at Ṽ = 0.4 the lowering of ε stalls at
    // 1.85e-5 with Γ1's last element all but collapsed at the triple line;
    // pseudo-arclength in log ε finds the branch folding back there (log10 ε
    // = −4.7329) on every retry of the path η, and the path stopped after
    // 28 s. The fold is the smoothing's homotopy's, not the film's: with no
    // retry left the state is relaxed from the branch's last point to a
    // minimum 0.3 decades beyond (0.1 jams) and the lowering goes on to the
    // model's ε.
    use floatdrop::config::Parameters;
    let p = Parameters {
        gamma1: 1.5578,
        gamma2: 2.3685,
        bond: 2.4159,
        density_ratio: 0.8610,
        wall_angle: 0.3686,
        container_radius: 3.6391,
        oil_depth: 2.8273,
        young: Some([5.4097, 5.4097]),
        poisson: Some(0.5234),
    };
    let reference = solve(&p, &ReferenceOptions::new([200; 3])).unwrap();
    let mut states = Vec::new();
    let stats = evaporate(&reference, laws(&p), &[0.8, 0.6, 0.4], &with_contact(0.1), |s| {
        if s.index.is_some() {
            states.push((s.model.physics.drop_volume, s.model.layout.shape(s.x), state::unstable_modes(s.model, s.x)));
        }
    })
    .unwrap_or_else(|e| panic!("the path stopped: {e}"));
    println!("{} Newton iterations, {} retries", stats.newton_iterations, stats.retries);
    assert_eq!(stats.smoothing_jumps, 1, "one lowering passes its fold in ε");
    assert!(stats.snaps.is_empty(), "no snap-through of the film: {:?}", stats.snaps);
    assert_eq!(states.len(), 3);
    for (v, shape, modes) in &states {
        assert_eq!(brute_force_crossings(shape), 0, "Ṽ = {v} crosses");
        assert_eq!(*modes, Some(0), "Ṽ = {v} is not a minimum");
    }
}

#[test]
fn a_rescue_that_cycles_at_a_kink_converges_with_the_filters_memory() {
    // At this point of the 40 × 40 sweep (γ2 = 1.9295, Bo = 0.8462,
    // N = 100) the last stage of the η lowering at Ṽ = 0.4 (to 1e-6) runs
    // into a two-cycle: Newton's full steps alternate between two iterates
    // (residuals 7.84e-8 and 8.64e-8, largest at r of Γ2's node 96, where Γ2
    // turns from crumpled to meridionally wrinkled and ε = 1e-10 makes the
    // relaxed energy all but a kink), one step accepted by the merit, the
    // next by the residual, for the stage's 200 iterations and its rescue's
    // 400; every retry (shorter stages, pseudo-arclength, perturbed path η)
    // ran into it and the point stopped at η = 1.1e-6. The second rescue,
    // with the filter's memory, refuses the return to an iterate that is
    // no worse in both merit and residual, and converges.
    let p = params(1.9294871794871795, 0.8461538461538463, -PI / 25.0, 0.6);
    let reference = solve(&p, &ReferenceOptions::new([100; 3])).unwrap();
    let mut last = None;
    let stats = evaporate(&reference, laws(&p), &[0.4], &with_contact(0.1), |s| {
        if s.index.is_some() {
            last = Some((s.model.layout.shape(s.x), state::unstable_modes(s.model, s.x)));
        }
    })
    .unwrap_or_else(|e| panic!("the path stopped: {e}"));
    println!("{} Newton iterations, {} rescues with memory", stats.newton_iterations, stats.memory_rescues);
    assert!(
        stats.memory_rescues >= 1,
        "no rescue needed the memory: the test no longer exercises it (pick a point that stops without it)"
    );
    let (shape, modes) = last.expect("the state at Ṽ = 0.4");
    assert_eq!(brute_force_crossings(&shape), 0);
    assert_eq!(modes, Some(0), "the state is not a minimum");
}

/// The contact path of `p` at N = 200 through `ratios` completes, and
/// every state it reports is intersection-free and a minimum.
fn every_state_is_an_intersection_free_minimum(p: &floatdrop::config::Parameters, ratios: &[f64]) {
    every_state_is_an_intersection_free_minimum_at(p, ratios, 200);
}

/// [`every_state_is_an_intersection_free_minimum`] on `n` elements per curve.
fn every_state_is_an_intersection_free_minimum_at(p: &floatdrop::config::Parameters, ratios: &[f64], n: usize) {
    let reference = solve(p, &ReferenceOptions::new([n; 3])).unwrap();
    let mut states = Vec::new();
    evaporate(&reference, laws(p), ratios, &with_contact(0.1), |s| {
        if let Some(k) = s.index {
            let shape = s.model.layout.shape(s.x);
            states.push((ratios[k], brute_force_crossings(&shape), state::unstable_modes(s.model, s.x)));
        }
    })
    .unwrap_or_else(|e| panic!("the path stopped: {e}"));
    println!("(Ṽ, crossings, unstable modes): {states:?}");
    assert_eq!(states.len(), ratios.len());
    for (v, crossings, modes) in states {
        assert_eq!(crossings, 0, "the state at Ṽ = {v} crosses");
        assert_eq!(modes, Some(0), "the state at Ṽ = {v} is not a minimum");
    }
}

#[test]
fn a_saddle_whose_exits_end_below_it_unconverged_is_left_by_their_rescues() {
    // A random scan's set (thirty-first session, N = 200, a soft film
    // E = 8, ν = 0.058, Γ1 taut throughout): its path to Ṽ = 0.15 (stops
    // 0.7, 0.5, 0.3) lands on a saddle, one unstable mode. Of the exit's
    // trials along the mode, several end below the saddle without
    // converging (a fold still reconfiguring); only the first two were
    // rescued by a long gradient flow, and the saddle was reported. Every
    // trial that ends below it is rescued now, and one of them reaches a
    // minimum: the reported state must be one, and intersection-free.
    let mut p = params(2.2615, 2.384, 0.0672, 0.766);
    p.gamma1 = 1.4843;
    p.oil_depth = 3.0;
    p.young = Some([8.0; 2]);
    p.poisson = Some(0.058);
    every_state_is_an_intersection_free_minimum(&p, &[0.7, 0.5, 0.3, 0.15]);
}

#[test]
fn a_saddle_exit_goes_on_while_its_rounds_make_progress() {
    // A random scan's set (twenty-ninth session's seed, N = 200, E = 18):
    // at Ṽ = 0.2 its lowering ends on a saddle with five unstable modes;
    // the exit's rounds leave it for a lower two-mode saddle, a lower
    // two-mode one again, then a one-mode one — each round's best trial
    // has fewer modes or lower potential — and with three rounds the exit
    // stopped there and the one-mode saddle was reported. A fourth round
    // reaches a minimum: the reported state must be one.
    let mut p = params(1.6023, 0.282, 0.0974, 0.656);
    p.gamma1 = 2.4438;
    p.poisson = Some(0.486);
    every_state_is_an_intersection_free_minimum(&p, &[0.5, 0.3, 0.2]);
}

#[test]
fn a_deep_stop_that_stays_a_saddle_is_lowered_again_to_a_minimum() {
    // Two sets of a deep-deflation scan (thirty-fifth session, N = 100,
    // stiff films, stops 0.6, 0.3, 0.15, 0.1): at Ṽ = 0.15 the lowering
    // ends on a crumpled fold's saddle (three and one unstable modes) whose
    // exit finds only equilibria with more modes or above it. Where a
    // lowering settles there is chaotic in the last digits of its start:
    // lowered again from the path state with the path η × (1 + 1e-9) the
    // first set ends on a minimum, the second needs × (1 + 2e-9) (the first
    // redraw ends on a one-mode saddle). Every reported state must be a
    // minimum, intersection-free.
    let set = |gamma: [f64; 2], bond: f64, density_ratio: f64, wall_angle: f64, radius_depth: [f64; 2], young: f64| {
        let mut p = params(gamma[1], bond, wall_angle, density_ratio);
        p.gamma1 = gamma[0];
        (p.container_radius, p.oil_depth) = (radius_depth[0], radius_depth[1]);
        p.young = Some([young; 2]);
        p
    };
    let mut first = set([2.5952, 2.8705], 0.6453, 0.7529, 0.2773, [2.844, 3.983], 175.317);
    first.poisson = Some(0.3);
    let second = set([2.6497, 2.7986], 0.3805, 1.2308, -0.2948, [4.299, 1.742], 113.574);
    for p in [first, second] {
        every_state_is_an_intersection_free_minimum_at(&p, &[0.6, 0.3, 0.15], 100);
    }
}

/// The path of `p` on `n` elements per curve through `ratios` with
/// contact: per state (crossings by brute force, unstable modes, the
/// path's jumps before it), and the path's effort with its jumps.
fn path_with_jumps(
    p: &floatdrop::config::Parameters,
    n: usize,
    ratios: &[f64],
) -> (Vec<(usize, Option<usize>, usize)>, Stats) {
    let reference = solve(p, &ReferenceOptions::new([n; 3])).unwrap();
    let mut states = Vec::new();
    let stats = evaporate(&reference, laws(p), ratios, &with_contact(0.1), |s| {
        if s.index.is_some() {
            let shape = s.model.layout.shape(s.x);
            states.push((brute_force_crossings(&shape), state::unstable_modes(s.model, s.x), s.stats.snaps.len()));
        }
    })
    .unwrap_or_else(|e| panic!("the path stopped: {e}"));
    println!("(crossings, unstable modes, jumps before): {states:?}; {:?}", stats.snaps);
    (states, stats)
}

#[test]
fn a_path_that_stalls_for_good_goes_on_from_a_minimum_beyond_the_stall() {
    // The soft-film set whose branch turns back at Ṽ = 0.6026 on 200
    // elements (the CLI's snap-through test) passes that turn on 100 and
    // stalls at Ṽ = 0.4316: every step beyond fails, and pseudo-arclength
    // and the retries do not pass either (with the stops 0.8, 0.6, 0.4: the
    // stops set the steps, and whether a path stalls is chaotic in them —
    // with 0.5, 0.4, 0.3 it passes). With `snap_through` the path goes on
    // from a minimum 0.01 beyond the stall (a projected gradient flow, as
    // from a fold, recorded as a stall) to 0.4; without it the path stops.
    let mut p = params(2.2668, 2.2765, 0.3316, 1.2635);
    (p.gamma1, p.container_radius, p.oil_depth) = (1.3564, 3.8581, 1.825);
    (p.young, p.poisson) = (Some([11.166; 2]), Some(0.776));
    let ratios = [0.8, 0.6, 0.4];
    let (states, stats) = path_with_jumps(&p, 100, &ratios);
    assert_eq!(states, [(0, Some(0), 0), (0, Some(0), 0), (0, Some(0), 1)]);
    let [jump] = stats.snaps[..] else { panic!("one jump expected: {:?}", stats.snaps) };
    assert_eq!(jump.cause, BranchEnd::Stall);
    assert!((0.42..0.44).contains(&jump.at) && (jump.at - jump.landed - SNAP_JUMPS[0]).abs() < 1e-12, "{jump:?}");
    let mut stops = with_contact(0.1);
    stops.continuation.snap_through = false;
    let reference = solve(&p, &ReferenceOptions::new([100; 3])).unwrap();
    let e = evaporate(&reference, laws(&p), &ratios, &stops, |_| {}).expect_err("without snap-through it stalls");
    assert!(matches!(e, ContinuationError::Failed { reached, .. } if (reached - jump.at).abs() < 1e-9), "{e}");
}

#[test]
fn a_snap_through_at_a_pressed_fold_lands_from_a_smaller_first_time_step() {
    // A set of the scan around the soft-film fold (thirty-sixth session,
    // N = 200): its branch turns back at Ṽ = 0.3123 with Γ1 folded onto
    // itself and pressed on Γ3 and Γ2 (24 pairs within d̂). From Δt = 1 the
    // flow jams at both landings (every step cut by the collision check,
    // Δt with it: the residual stays at 3e-4 for 400 or 4000 iterations);
    // from Δt = 0.01 it reaches a minimum 0.03 beyond the fold, and the
    // path completes, every state an intersection-free minimum.
    let mut p = params(2.191, 2.5758, 0.3692, 1.1272);
    (p.gamma1, p.container_radius, p.oil_depth) = (1.241, 3.9303, 1.6397);
    (p.young, p.poisson) = (Some([12.4878; 2]), Some(0.7028));
    let (states, stats) = path_with_jumps(&p, 200, &[0.8, 0.6, 0.4, 0.25]);
    assert_eq!(states, [(0, Some(0), 0), (0, Some(0), 0), (0, Some(0), 0), (0, Some(0), 1)]);
    let [jump] = stats.snaps[..] else { panic!("one jump expected: {:?}", stats.snaps) };
    assert_eq!(jump.cause, BranchEnd::Fold);
    assert!((0.30..0.32).contains(&jump.at) && (jump.at - jump.landed - SNAP_JUMPS[1]).abs() < 1e-12, "{jump:?}");
}

#[test]
fn a_snap_through_whose_landing_is_a_saddle_goes_on_from_the_minimum_its_exit_reaches() {
    // Found by a random scan (thirty-eighth session, 100 sets, N = 200,
    // contact): this film's branch turns back at Ṽ = 0.4666, Γ1 crumpled
    // from the axis and folded near the triple line. Of the four landings
    // (0.01 and 0.03 beyond, each from Δt = 1 and 0.01) three stall and one
    // converges on a saddle (one unstable mode, λ = −1.0e-2), and the path
    // stopped at the fold. The saddle is now left along its mode (one step
    // of a mean cap segment, then Newton) to a minimum, from which the path
    // goes on: every state an intersection-free minimum.
    let mut p = params(2.7979, 3.1343, -0.5710, 0.3607);
    (p.gamma1, p.container_radius, p.oil_depth) = (1.8793, 5.6844, 3.0913);
    (p.young, p.poisson) = (Some([10.1175; 2]), Some(0.3156));
    let (states, stats) = path_with_jumps(&p, 200, &[0.6, 0.4]);
    assert_eq!(states, [(0, Some(0), 0), (0, Some(0), 1)]);
    assert_eq!(stats.saddle_landings, 1, "the landing was not a saddle: the test no longer exercises its exit");
    let [jump] = stats.snaps[..] else { panic!("one jump expected: {:?}", stats.snaps) };
    assert_eq!(jump.cause, BranchEnd::Fold);
    assert!((0.46..0.47).contains(&jump.at) && (jump.at - jump.landed - SNAP_JUMPS[1]).abs() < 1e-12, "{jump:?}");
}

#[test]
fn a_path_stopped_at_a_deep_contact_state_hands_out_a_state_that_evaluates() {
    // Deep in contact, with a tight budget of 4 Newton iterations per
    // solve and path steps of at least 0.005, the path stops (at Ṽ = 0.0925
    // in the eighteenth session; with the default budget Ṽ = 0.05 and even
    // 0.01 are reached and lowered, and since the compensated sums of the
    // potential (thirteenth session) even with 8, since the symmetric Schur
    // complement (fifteenth) with 5, since the cost-balanced segment loop
    // (sixteenth) with 4, since thousandfold contact lowering stages
    // (eighteenth) with 2 if the steps may shrink freely — whether a budget
    // this small suffices is chaotic in the last digits); the
    // state handed out for `last_converged` (index None) must evaluate with
    // the model it comes with (its candidates rebuilt around it), since the
    // CLI and the sweeps summarise it (a stale candidate set made that
    // summary panic after a failed tangent).
    let p = benchmark();
    let reference = solve(&p, &ReferenceOptions::new([100; 3])).unwrap();
    let mut opts = with_contact(0.1);
    opts.continuation.newton.max_iterations = 4;
    opts.continuation.rescue_iterations = 4;
    opts.continuation.min_step = 0.005;
    let mut handed_out = None;
    let result = evaporate(&reference, laws(&p), &[0.01], &opts, |s| {
        if s.index.is_none() {
            let mut f = vec![0.0; s.x.len()];
            handed_out = Some(s.model.evaluate(s.x, &mut f, None).map(|_| s.model.physics.drop_volume));
        }
    });
    let e = result
        .expect_err("the path cannot reach Ṽ = 0.01 on 4 iterations per solve (if it now can, tighten the budget)");
    println!("stopped: {e}");
    let v = handed_out.expect("the stopped path hands out its last state").expect("that state evaluates");
    assert!(v < 1.0, "stopped at Ṽ = {v}");
}

#[test]
fn inactive_contact_changes_nothing() {
    // The worked example never brings curves within d̂ down to Ṽ = 0.75:
    // contact on and off must agree to solver tolerance.
    let p = floatdrop::config::Problem::worked_example().parameters;
    let ratios = [0.84, 0.75];
    // Contact paths are single-level, so is the path compared with (the
    // two-level one's states differ by ≈ 1e-7: its consistency-load weights
    // come from the state handed over at ε = 1e-4, not from the path's at
    // 1e-3).
    let free = path(&p, 100, &ratios, &EvaporationOptions { two_level: false, ..Default::default() });
    let constrained = path(&p, 100, &ratios, &with_contact(0.1));
    for (f, c) in free.iter().zip(&constrained) {
        let (report, _) = state::contact_report(&c.model, &c.x).unwrap();
        assert_eq!(report.active_pairs, 0);
        let (fs, cs) = (f.shape(), c.shape());
        let mut diff: f64 = 0.0;
        for (a, b) in fs.curves.iter().flatten().zip(cs.curves.iter().flatten()) {
            diff = diff.max(a.distance(*b));
        }
        let (ef, ec) = (state::summary(&f.model, &f.x), state::summary(&c.model, &c.x));
        println!("Ṽ = {}: max node distance {diff:.3e}, |Δp| {:.3e}", f.model.physics.drop_volume, (ef.p - ec.p).abs());
        assert!(diff < 1e-7 && (ef.p - ec.p).abs() < 1e-8);
    }
}

#[test]
fn a_path_that_never_touches_costs_about_what_it_costs_without_contact() {
    // Bo = 1, γ2 = 2.7 stays clear of contact down to Ṽ = 0.4, but its apex
    // moves several segment lengths per path step: the candidate set must
    // stay valid without cutting or blocking those steps (a travel bound on
    // every node used to: 2× the Newton iterations at N = 200).
    let p = params(2.7, 1.0, -PI / 25.0, 0.6);
    let reference = solve(&p, &ReferenceOptions::new([100; 3])).unwrap();
    let run = |opts: &EvaporationOptions| {
        let mut active = 0;
        let stats = evaporate(&reference, laws(&p), &[0.4], opts, |s| {
            if s.index.is_some() {
                active = state::contact_report(s.model, s.x).map_or(0, |(r, _)| r.active_pairs);
            }
        })
        .unwrap();
        (stats.newton_iterations, active)
    };
    let (free, _) = run(&EvaporationOptions::default());
    let (constrained, active) = run(&with_contact(0.1));
    println!("Newton iterations: {free} without contact, {constrained} with");
    assert_eq!(active, 0);
    assert!(constrained as f64 <= 1.25 * free as f64, "{constrained} against {free}");
}

#[test]
fn shapes_converge_as_the_barrier_distance_vanishes() {
    // At fixed mesh the barrier keeps pressed surfaces ~d̂ apart, so the
    // state converges to the contact-constrained one at first order in d̂.
    let p = benchmark();
    // Ṽ = 0.72: Γ2 folds onto itself and onto Γ1 near the triple line.
    let distances = [0.2, 0.1, 0.05, 0.025, 0.0125];
    let states: Vec<Current> = distances.iter().map(|&d| path(&p, 100, &[0.72], &with_contact(d)).remove(0)).collect();
    let shapes: Vec<Shape> = states.iter().map(Current::shape).collect();
    let mut node_diffs = Vec::new();
    let mut pressure_diffs = Vec::new();
    for k in 0..shapes.len() - 1 {
        let mut d: f64 = 0.0;
        for (a, b) in shapes[k].curves.iter().flatten().zip(shapes[k + 1].curves.iter().flatten()) {
            d = d.max(a.distance(*b));
        }
        node_diffs.push(d);
        let (s0, s1) =
            (state::summary(&states[k].model, &states[k].x), state::summary(&states[k + 1].model, &states[k + 1].x));
        pressure_diffs.push((s0.p - s1.p).abs());
    }
    for s in &shapes {
        assert_eq!(brute_force_crossings(s), 0);
    }
    let (on, op) = (orders(&node_diffs), orders(&pressure_diffs));
    println!(
        "d̂/h = {distances:?}: successive max node differences {} (orders {on:.2?}), |Δp| {} (orders {op:.2?})",
        sci(&node_diffs),
        sci(&pressure_diffs)
    );
    assert!(on.iter().all(|o| *o > 0.7), "node differences must shrink at about first order: {on:?}");
    assert!(op.iter().all(|o| *o > 0.7), "pressure differences must shrink at about first order: {op:?}");
}

/// The path of `p` from `reference` to its one stop Ṽ = `v` with `opts`:
/// the stop's unknowns and summary, checked free of crossings by
/// [`brute_force_crossings`], and the path's effort.
fn admissible_stop(
    reference: &floatdrop::reference::ReferenceState,
    p: &floatdrop::config::Parameters,
    v: f64,
    opts: &EvaporationOptions,
) -> (Vec<f64>, state::Summary, Stats) {
    let mut out = None;
    let stats = evaporate(reference, laws(p), &[v], opts, |s| {
        if s.index.is_some() {
            assert_eq!(brute_force_crossings(&s.model.layout.shape(s.x)), 0, "the state at Ṽ = {v} crosses");
            out = Some((s.x.to_vec(), state::summary(s.model, s.x)));
        }
    })
    .unwrap();
    let (x, summary) = out.unwrap_or_else(|| panic!("no state at Ṽ = {v}"));
    (x, summary, stats)
}

/// The state at Ṽ = 0.4 of a path at N elements per curve with the contact
/// lowering's stage factor `factor`, its p and the path's Newton iterations.
fn lowered_with(p: &floatdrop::config::Parameters, n: usize, factor: f64) -> (Vec<f64>, f64, usize) {
    let reference = solve(p, &ReferenceOptions::new([n; 3])).unwrap();
    let mut opts = with_contact(0.1);
    opts.continuation.contact_stage_factor = factor;
    let (x, summary, stats) = admissible_stop(&reference, p, 0.4, &opts);
    (x, summary.p, stats.newton_iterations)
}

#[test]
fn a_failed_thousandfold_lowering_stage_goes_on_in_tenfold_stages() {
    // At (γ2, Bo) = (2.52, 1.47) the contact pairs stay near but no fold
    // forms: the thousandfold stage ε = 1e-3 → 1e-6 stalls, and the
    // lowering must go on from the path's state and model exactly as
    // tenfold stages do (same state; the failed stage's iterations spent on
    // top). If the
    // big stage passes here one day, pick a point where it stalls (a
    // quarter of the cheap points of the 12 × 12 contact sweeps do).
    let p = params(2.5182, 1.4682, -PI / 25.0, 0.6);
    let (x_big, p_big, its_big) = lowered_with(&p, 200, 1000.0);
    let (x_ten, p_ten, its_ten) = lowered_with(&p, 200, 10.0);
    let diff = x_big.iter().zip(&x_ten).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    println!("p = {p_big:.10} / {p_ten:.10}, max |Δx| {diff:.2e}, {its_big} / {its_ten} Newton iterations");
    assert!(its_big > its_ten, "the thousandfold stage did not fail here: the test no longer exercises the fallback");
    assert!(diff < 1e-12, "the fallback left the tenfold lowering: max |Δx| = {diff:.2e}");
}

#[test]
fn a_contact_path_whose_coarse_path_without_contact_crosses_falls_back_to_the_single_level_path() {
    // From N = 200 a contact path's coarser meshes run without contact up
    // to each stop; deep enough (benchmark, Ṽ = 0.05) the coarse state's Γ2
    // folds through itself already at the path ε, the state mapped onto
    // the full mesh crosses, and the stop must come from the single-level
    // contact path instead: intersection-free, with the fallback counted.
    let p = benchmark();
    let reference = solve(&p, &ReferenceOptions::new([200; 3])).unwrap();
    let mut crossings = None;
    let stats = evaporate(&reference, laws(&p), &[0.05], &with_contact(0.1), |s| {
        if s.index.is_some() {
            crossings = Some(brute_force_crossings(&s.model.layout.shape(s.x)));
        }
    })
    .unwrap();
    println!(
        "{} Newton iterations, {} on the coarser meshes, {} fallbacks",
        stats.newton_iterations, stats.coarse_newton_iterations, stats.fallbacks
    );
    assert_eq!(stats.fallbacks, 1, "the coarse path's state at Ṽ = 0.05 no longer crosses: pick a deeper stop");
    assert!(stats.coarse_newton_iterations > 0);
    assert_eq!(crossings, Some(0), "the reported state crosses");
}

#[test]
fn a_path_whose_basin_shrinks_below_the_smallest_step_passes_on_the_last_retry() {
    // A random scan's set (twenty-ninth session): a stiff film (E = 200) at
    // N = 200, whose contact path to Ṽ = 0.5 stalls at Ṽ = 0.6064: Γ2's
    // pressed fold has a hairpin at the triple line (its node 196 within d̂
    // of the segment after next), whose soft, strongly nonlinear mode
    // leaves Newton a basin smaller than the smallest volume step (1e-7),
    // and pseudo-arclength fails there too. Perturbing the path η in its
    // last digits (the first two retries) repeats the stall; the last retry
    // triples the path η — another path to the same stop — and passes.
    // The stop's state must not cross, and must be the state of a path run
    // at the tripled η from the start (the path η only shapes starting
    // points; nearby folded minima differ by a few 1e-6 in p; that path
    // passes after two retries of its own).
    let mut p = params(1.7465, 1.948, -0.1958, 0.693);
    p.gamma1 = 2.5129;
    p.young = Some([200.0; 2]);
    p.poisson = Some(0.303);
    let reference = solve(&p, &ReferenceOptions::new([200; 3])).unwrap();
    let run = |factor: f64| {
        let mut opts = with_contact(0.1);
        opts.continuation.path_pinning *= factor;
        let (_, end, stats) = admissible_stop(&reference, &p, 0.5, &opts);
        (end, stats)
    };
    let (retried, stats) = run(1.0);
    let (tripled, tripled_stats) = run(3.0);
    println!(
        "p = {:.9} after {} retries ({} Newton iterations); from a tripled path η p = {:.9} ({} retries, {} iterations)",
        retried.p,
        stats.retries,
        stats.newton_iterations,
        tripled.p,
        tripled_stats.retries,
        tripled_stats.newton_iterations
    );
    assert_eq!(
        stats.retries,
        floatdrop::solver::continuation::PERTURBATIONS,
        "the path no longer needs the last retry: the test no longer exercises it"
    );
    assert!((retried.p - tripled.p).abs() < 1e-5);
}

#[test]
fn a_thousandfold_stage_that_stalls_at_a_pressed_fold_is_retried_and_ends_on_the_usual_state() {
    // Draw k = 20 of the bench's perturbations of the benchmark path (path
    // η × (1 + 20e-9), N = 200): its thousandfold stage ε = 1e-3 → 1e-6
    // stalls after 79 iterations and four candidate refreshes, the residual
    // lowered from ≈ 0.2 to 1.9e-4 with 36 pairs pressed — the fold's
    // chaotic reconfiguration, not the round-off stall where no fold forms
    // (the test above, no pair pressed: not retried). Retried once to a
    // target nudged by 1e-9 it passes and ends on the state most draws
    // reach, the unperturbed draw's. Which draws stall moves with the last
    // bits of the iterates: with the closed-form barrier jets (twenty-sixth
    // session) 7 of the draws k = 0…80 retry, 4 of them ending on the usual
    // state, one 1.6e-7 below it and two above (this test's draw was 27,
    // then 2, before). If this draw's big stage passes one day, pick another
    // that stalls.
    let p = benchmark();
    let reference = solve(&p, &ReferenceOptions::new([200; 3])).unwrap();
    let run = |k: f64| {
        let mut opts = with_contact(0.1);
        opts.continuation.path_pinning *= 1.0 + k * 1e-9;
        let (_, end, stats) = admissible_stop(&reference, &p, 0.4, &opts);
        (end.energy, stats)
    };
    let (usual, usual_stats) = run(0.0);
    let (retried, stats) = run(20.0);
    println!(
        "unperturbed E = {usual:.10} ({} its), draw 20 E = {retried:.10} ({} its, {} stage retries)",
        usual_stats.newton_iterations, stats.newton_iterations, stats.stage_retries
    );
    assert_eq!(usual_stats.stage_retries, 0);
    assert_eq!(stats.stage_retries, 1, "draw 20's big stage did not stall: the test no longer exercises the retry");
    assert!(retried < usual + 1e-9, "the retried draw ends {:.2e} above the usual state", retried - usual);
}

#[test]
fn contact_states_lowered_in_thousandfold_or_tenfold_stages_differ_by_less_than_the_mesh_error() {
    // The benchmark case at Ṽ = 0.4 folds Γ2 under Γ1 at the triple line;
    // the lowering's stages reconfigure the fold, and tenfold and
    // thousandfold stages end on different nearby equilibria (eighteenth
    // session: p 4.2e-6 apart at N = 200, 8.7e-6 at N = 100, 5.7e-7 at
    // N = 400; energies either way by < 1e-6). That spread is a
    // discretisation effect: it must stay below the coarser mesh's error,
    // and the thousandfold N = 200 state must be closer to N = 400 than
    // N = 100 is.
    let p = benchmark();
    let (_, p_big, its_big) = lowered_with(&p, 200, 1000.0);
    let (_, p_ten, its_ten) = lowered_with(&p, 200, 10.0);
    let (_, p_coarse, _) = lowered_with(&p, 100, 10.0);
    let (_, p_fine, _) = lowered_with(&p, 400, 1000.0);
    let (spread, error_coarse) = ((p_big - p_ten).abs(), (p_coarse - p_fine).abs());
    println!(
        "N = 200: p = {p_big:.9} (thousandfold, {its_big} its) / {p_ten:.9} (tenfold, {its_ten} its); N = 100: {p_coarse:.9}; N = 400: {p_fine:.9}"
    );
    println!("spread {spread:.2e}, N = 100 error {error_coarse:.2e}, N = 200 error {:.2e}", (p_big - p_fine).abs());
    assert!(
        spread < error_coarse,
        "the stage factor moves p by {spread:.2e}, more than the N = 100 mesh ({error_coarse:.2e})"
    );
    assert!(
        (p_big - p_fine).abs() < error_coarse,
        "the thousandfold N = 200 state is no closer to N = 400 than N = 100 is"
    );
}

#[test]
fn a_two_level_contact_path_ends_on_a_full_mesh_state_as_low_as_the_single_level_one() {
    // From N = 400 a contact path runs on 200 elements per curve and lowers
    // ε there to 1e-6, the first thousandfold stage, where the fold forms;
    // the full mesh takes the state from there (at N = 200 the coarse path
    // runs without contact, the full mesh takes it at the path ε). The reported state must be
    // an intersection-free equilibrium of the full mesh, with contact, whose
    // energy differs from the single-level path's by a small fraction of the
    // N = 200 → 400 change. Both end on one of the fold's nearby minima,
    // chosen by the last digits of the iterates (twenty-fourth session, ten
    // draws: the two-level state lower in energy in nine, by up to 2.3e-7,
    // higher by 8.3e-8 in one; p 1.4e-7 … 6.0e-6 apart, while N = 100 → 400
    // moves it by 2.5e-5).
    let p = benchmark();
    let run = |n: usize, two_level: bool| {
        let reference = solve(&p, &ReferenceOptions::new([n; 3])).unwrap();
        let opts = EvaporationOptions { two_level, ..with_contact(0.1) };
        let mut out = None;
        let stats = evaporate(&reference, laws(&p), &[0.4], &opts, |s| {
            if s.index.is_some() {
                assert_eq!(brute_force_crossings(&s.model.layout.shape(s.x)), 0, "N = {n}, two-level {two_level}");
                let mut f = vec![0.0; s.x.len()];
                s.model.evaluate(s.x, &mut f, None).unwrap();
                let residual = f.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                out = Some((state::summary(s.model, s.x), residual));
            }
        })
        .unwrap();
        let (summary, residual) = out.expect("the state at Ṽ = 0.4");
        (summary, residual, stats)
    };
    let (two, residual, stats) = run(400, true);
    let (single, _, single_stats) = run(400, false);
    let (mid, mid_residual, mid_stats) = run(200, true);
    let (mid_single, _, _) = run(200, false);
    let (coarse, _, _) = run(100, true);
    println!(
        "N = 400: two-level E = {:.10}, p = {:.9} ({} Newton iterations, {} on 200 elements), single-level E = {:.10}, \
         p = {:.9} ({} iterations); N = 200: two-level E = {:.10} ({} on coarser meshes), single-level E = {:.10}; \
         N = 100: p = {:.9}",
        two.energy,
        two.p,
        stats.newton_iterations,
        stats.coarse_newton_iterations,
        single.energy,
        single.p,
        single_stats.newton_iterations,
        mid.energy,
        mid_stats.coarse_newton_iterations,
        mid_single.energy,
        coarse.p
    );
    assert_eq!(stats.fallbacks, 0, "the two-level path fell back: the test no longer exercises it");
    assert!(stats.coarse_newton_iterations > 0 && single_stats.coarse_newton_iterations == 0);
    assert!(residual < 1e-8, "the reported state is not an equilibrium of the full mesh: |F| = {residual:.2e}");
    let (route, mesh) = ((two.energy - single.energy).abs(), (single.energy - mid.energy).abs());
    assert!(route < 0.05 * mesh, "energies {route:.2e} apart, the mesh N = 200 → 400 changes it by {mesh:.2e}");
    let (dp, mesh_p) = ((two.p - single.p).abs(), (single.p - coarse.p).abs());
    assert!(dp < mesh_p, "p {dp:.2e} apart, more than N = 100 → 400 moves it ({mesh_p:.2e})");
    // N = 200: the coarse levels without contact up to the stop (the full
    // mesh switches contact on at the path ε and lowers it all). Measured:
    // the same state as the single-level path (E 1.4e-14 apart).
    assert_eq!(mid_stats.fallbacks, 0, "the N = 200 two-level contact path fell back");
    assert!(mid_stats.coarse_newton_iterations > 0, "N = 200 with contact is no longer two-level");
    assert!(mid_residual < 1e-8, "N = 200: |F| = {mid_residual:.2e} at the reported state");
    let (route, mesh) = ((mid.energy - mid_single.energy).abs(), (mid_single.energy - single.energy).abs());
    assert!(
        route < 0.05 * mesh,
        "N = 200: energies {route:.2e} apart, the mesh N = 200 → 400 changes it by {mesh:.2e}"
    );
}

#[test]
fn the_joint_final_stage_ends_on_the_state_of_the_separate_stages_in_fewer_iterations() {
    // The benchmark path, N = 200, to Ṽ = 0.4: after the thousandfold
    // stage ε = 1e-3 → 1e-6 that forms the fold, one stage lowers ε to the
    // model's 1e-10 and η to its 1e-6 together
    // (`ContinuationSettings::joint_final_stage`) where the separate
    // stages went 1e-6 → 1e-9 → 1e-10 and then η 1e-5 → 1e-6, each solve
    // restarting its pseudo-time from a step cut at the fold. Both must end
    // on the same equilibrium (this draw's, the most frequent state of the
    // bench's draws), intersection-free, the joint one in fewer Newton
    // iterations; and without contact nothing may change (no stage is
    // joint away from contact: bitwise the same path).
    let p = benchmark();
    let reference = solve(&p, &ReferenceOptions::new([200; 3])).unwrap();
    let run = |joint: bool, contact: bool| {
        let mut opts = if contact { with_contact(0.1) } else { EvaporationOptions::default() };
        opts.continuation.joint_final_stage = joint;
        let mut out = None;
        let stats = evaporate(&reference, laws(&p), &[0.4], &opts, |s| {
            if s.index.is_some() {
                out = Some((s.x.to_vec(), state::summary(s.model, s.x).energy, s.model.layout.shape(s.x)));
            }
        })
        .unwrap();
        let (x, energy, shape) = out.expect("the state at Ṽ = 0.4");
        (x, energy, shape, stats.newton_iterations)
    };
    let (x_joint, e_joint, shape, its_joint) = run(true, true);
    let (x_apart, e_apart, _, its_apart) = run(false, true);
    let dx = x_joint.iter().zip(&x_apart).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    println!(
        "with contact: E = {e_joint:.10} / {e_apart:.10} (joint / separate), max |Δx| {dx:.2e}, {its_joint} / {its_apart} Newton iterations"
    );
    assert_eq!(brute_force_crossings(&shape), 0, "the joint stage's state crosses");
    assert!((e_joint - e_apart).abs() < 1e-9, "the joint stage ends on another state: ΔE = {:.2e}", e_joint - e_apart);
    assert!(dx < 1e-9, "the joint stage's nodes are {dx:.2e} from the separate stages'");
    assert!(its_joint < its_apart, "the joint stage took {its_joint} against {its_apart} Newton iterations");
    let (x_joint, _, _, its_joint) = run(true, false);
    let (x_apart, _, _, its_apart) = run(false, false);
    println!("without contact: {its_joint} / {its_apart} Newton iterations");
    assert!(x_joint == x_apart && its_joint == its_apart, "the path without contact changed");
}
