//! The encapsulated (current) state: relaxed membrane, evaporation path,
//! crumpled patches and their regularisation (issue #3).

use crate::common::{orders, params, sci};
use floatdrop::assembly::{Caps, Model};
use floatdrop::energy::membrane::Regime;
use floatdrop::evaporation::{EvaporationOptions, evaporate, laws};
use floatdrop::geometry::{EXPOSED, SUBMERGED};
use floatdrop::reference::{ReferenceOptions, solve};
use floatdrop::state::{self, ElementState, cap_elements, curvatures, regime_intervals, triple_line_balance};
use std::f64::consts::PI;

/// A converged current state: model, unknowns and the caps' element states.
struct Current {
    model: Model,
    x: Vec<f64>,
    elements: [Vec<ElementState>; 2],
}

/// Evaporate `p` at `n` elements per curve through `ratios`, keeping every state.
fn path(p: &floatdrop::config::Parameters, n: usize, ratios: &[f64], opts: &EvaporationOptions) -> Vec<Current> {
    let reference = solve(p, &ReferenceOptions::new([n; 3])).unwrap();
    let mut out = Vec::new();
    evaporate(&reference, laws(p), ratios, opts, |s| {
        let mut model = floatdrop::evaporation::current_model(&reference, laws(p), opts.pinning).0;
        model.physics = s.model.physics.clone();
        let elements = std::array::from_fn(|c| cap_elements(s.model, s.x, c).unwrap());
        out.push(Current { model, x: s.x.to_vec(), elements });
    })
    .unwrap();
    out
}

fn worked() -> floatdrop::config::Parameters {
    floatdrop::config::Problem::worked_example().parameters
}

#[test]
fn identity_at_full_volume_is_the_reference_state() {
    // At Ṽ = 1 the membrane is stress-free: λ = 1, τ = γα, all taut. The
    // only departure is the tensile pinning's tension ~ η: it must scale
    // with η and not depend on the mesh.
    let p = worked();
    let mut deviations = Vec::new();
    for (eta, n) in [(1e-6, 100), (1e-7, 100), (1e-6, 50), (1e-6, 200)] {
        let opts = EvaporationOptions { pinning: eta, ..Default::default() };
        let states = path(&p, n, &[1.0], &opts);
        let els = &states[0].elements;
        let mut dev: f64 = 0.0;
        for (c, gamma) in [(0, p.gamma1), (1, p.gamma2)] {
            for e in &els[c] {
                assert_eq!(e.regime, Regime::Taut);
                dev = dev
                    .max((e.lambda_s - 1.0).abs())
                    .max((e.lambda_theta - 1.0).abs())
                    .max((e.tau_s - gamma).abs() / gamma)
                    .max((e.tau_theta - gamma).abs() / gamma);
            }
        }
        println!("η = {eta:e}, N = {n}: max |λ − 1|, |τ/γ − 1| = {dev:.3e}");
        deviations.push(dev);
    }
    assert!(deviations[0] < 1e-6, "identity violated beyond the pinning's effect");
    let ratio = deviations[0] / deviations[1];
    assert!((ratio - 10.0).abs() < 0.5, "deviation from the reference must scale with η (ratio {ratio:.2})");
    assert!((deviations[2] / deviations[3] - 1.0).abs() < 0.1, "deviation must not depend on the mesh");
}

/// Tension at the triple line: linear extrapolation from the last two elements.
fn end_tension(els: &[ElementState]) -> f64 {
    let (a, b) = (els[els.len() - 2], els[els.len() - 1]);
    b.tau_s + (1.0 - b.s0_mid) * (b.tau_s - a.tau_s) / (b.s0_mid - a.s0_mid)
}

#[test]
fn taut_state_satisfies_strong_form_equilibrium_under_refinement() {
    // Ṽ = 0.9 of the worked example is taut everywhere: the triple-line
    // balance τ1s t1 + τ2s t2 + t3 = 0, the Laplace law τs κs + τθ κθ = Δp
    // and the in-plane balance (r τs)' = r' τθ hold to discretisation error.
    let p = worked();
    let (mut neumann, mut laplace, mut inplane) = (Vec::new(), Vec::new(), Vec::new());
    for n in [50, 100, 200] {
        let s = &path(&p, n, &[0.9], &EvaporationOptions::default())[0];
        let shape = s.model.layout.shape(&s.x);
        for c in 0..2 {
            assert!(s.elements[c].iter().all(|e| e.regime == Regime::Taut));
        }
        let r = triple_line_balance(&shape, [end_tension(&s.elements[0]), end_tension(&s.elements[1])]);
        neumann.push(r[0].hypot(r[1]));
        let (mut lap, mut inp): (f64, f64) = (0.0, 0.0);
        for c in [EXPOSED, SUBMERGED] {
            let els = &s.elements[c];
            let pts = &shape.curves[c];
            // Interior nodes away from the axis and the triple line.
            for i in n / 10..n - n / 10 {
                let (a, b) = (els[i - 1], els[i]);
                let tension = (0.5 * (a.tau_s + b.tau_s), 0.5 * (a.tau_theta + b.tau_theta));
                lap = lap.max(state::laplace_residual(&s.model, &s.x, c, i, tension).abs());
                // (r τs)' − r' τθ between the midpoints of elements i−1 and i.
                let mid = |e: usize| {
                    floatdrop::geometry::Point::new(0.5 * (pts[e].r + pts[e + 1].r), 0.5 * (pts[e].z + pts[e + 1].z))
                };
                let (ma, mb) = (mid(i - 1), mid(i));
                let ds = ma.distance(mb);
                let d_rts = (mb.r * b.tau_s - ma.r * a.tau_s) / ds;
                let dr = (mb.r - ma.r) / ds;
                inp = inp.max((d_rts - dr * tension.1).abs());
            }
            let _ = curvatures(&shape, c, n / 2);
        }
        laplace.push(lap);
        inplane.push(inp);
    }
    let (on, ol, oi) = (orders(&neumann), orders(&laplace), orders(&inplane));
    println!(
        "Neumann {} {on:.2?}; Laplace {} {ol:.2?}; in-plane {} {oi:.2?}",
        sci(&neumann),
        sci(&laplace),
        sci(&inplane)
    );
    for o in on.iter().chain(&ol).chain(&oi) {
        assert!(*o >= 1.5, "strong-form residual converges at order {o:.2}");
    }
}

#[test]
fn worked_example_crumples_a_flat_tension_free_bottom_patch() {
    let p = worked();
    let s = &path(&p, 200, &[0.75], &EvaporationOptions::default())[0];
    let shape = s.model.layout.shape(&s.x);
    let els = &s.elements[1];
    let iv = regime_intervals(&laws(&p)[1], els);
    println!("Γ2 regimes at Ṽ = 0.75: {iv:?}");
    assert_eq!(iv[0].regime, Regime::Crumpled, "the bottom of Γ2 must crumple");
    let edge = iv[0].s0_end;
    assert!(edge > 0.2, "crumpled patch too small: s0 ∈ [0, {edge:.3}]");
    // Zero tensions and a horizontal, flat patch (elements well inside it).
    let inside: Vec<usize> = (0..els.len()).filter(|&e| els[e].s0_mid < 0.9 * edge).collect();
    let pts = &shape.curves[SUBMERGED];
    let z: Vec<f64> = inside.iter().map(|&e| pts[e].z).collect();
    let zmean = z.iter().sum::<f64>() / z.len() as f64;
    let flatness = z.iter().map(|v| (v - zmean).abs()).fold(0.0, f64::max);
    let tension = inside.iter().map(|&e| els[e].tau_s.abs().max(els[e].tau_theta.abs())).fold(0.0, f64::max);
    println!(
        "patch s0 < {edge:.3}: max tension {tension:.2e}, height spread {flatness:.2e} (patch radius {:.3})",
        pts[inside.len()].r
    );
    assert!(tension < 1e-12, "crumpled patch carries tension {tension:e}");
    assert!(flatness < 1e-5, "crumpled patch is not flat: height spread {flatness:e}");
    // The patch sits where the pressure jump vanishes: p − q − Bo(D − 1) z = 0.
    let (pp, q) = (s.x[s.model.layout.p_index()], s.x[s.model.layout.q_index()]);
    let z_star = (pp - q) / (p.bond * (p.density_ratio - 1.0));
    println!("patch height {zmean:.6}, zero-jump height {z_star:.6}");
    assert!((zmean - z_star).abs() < 1e-4);
}

/// Crumpled-patch edge on Γ2, Γ2 regime intervals, Γ1 tension at mid-cap, triple line (r, z).
type Signature = (f64, Vec<(Regime, f64, f64)>, f64, f64, f64);

/// The [`Signature`] of a state.
fn signature(s: &Current, p: &floatdrop::config::Parameters) -> Signature {
    let iv = regime_intervals(&laws(p)[1], &s.elements[1]);
    let edge = if iv[0].regime == Regime::Crumpled { iv[0].s0_end } else { 0.0 };
    let t = s.model.layout.shape(&s.x).triple();
    let mid = &s.elements[0][s.elements[0].len() / 2];
    (edge, iv.iter().map(|i| (i.regime, i.s0_start, i.s0_end)).collect(), mid.tau_s, t.r, t.z)
}

#[test]
fn the_lowering_at_a_stop_stays_on_the_branch_of_the_path() {
    // A heavy drop (D = 2, Bo = 0.05, γ2 = 2.7) at Ṽ = 0.4 has two nearby
    // minima: p = 0.28854 on the branch the path follows at the model's
    // ε and η throughout, and p = 0.28984 with its wrinkling boundaries
    // half an element away, 5.8e-6 lower in energy (the same at N = 200).
    // Lowering ε with η = 1e-5 holding the crumpled patch's spacing, then
    // η, stays on the branch; lowering η together with ε (measured, not
    // kept) ends on the other minimum.
    let mut p = worked();
    (p.density_ratio, p.bond, p.gamma2, p.young) = (2.0, 0.05, 2.7, Some([18.0, 18.0]));
    let base = EvaporationOptions::default();
    let mut plain = base.clone();
    plain.continuation.path_smoothing = base.smoothing;
    plain.continuation.path_pinning = base.pinning;
    let (fast, slow) = (&path(&p, 100, &[0.4], &base)[0], &path(&p, 100, &[0.4], &plain)[0]);
    let (pf, ps) = (fast.x[fast.model.layout.p_index()], slow.x[slow.model.layout.p_index()]);
    println!("p = {pf:.8} with the path regularisation lowered at the stop, {ps:.8} without it");
    assert!((ps - 0.28854).abs() < 1e-4, "the path at the model's regularisation moved: p = {ps}");
    assert!((pf - ps).abs() < 1e-5, "the lowering left the path's branch: p = {pf} against {ps}");
}

#[test]
fn crumpled_patch_regularisation_changes_results_below_discretisation_error() {
    // Pinning η and relaxation smoothing ε changed tenfold against the
    // difference between N = 200 and N = 400.
    let p = worked();
    let base = EvaporationOptions::default();
    let run = |n: usize, o: &EvaporationOptions| signature(&path(&p, n, &[0.75], o)[0], &p);
    let reference = run(200, &base);
    let fine = run(400, &base);
    let eta = run(200, &EvaporationOptions { pinning: base.pinning * 0.1, ..base.clone() });
    let eps = run(200, &EvaporationOptions { smoothing: base.smoothing * 0.1, ..base.clone() });
    let diff =
        |a: &Signature, b: &Signature| [(a.0 - b.0).abs(), (a.2 - b.2).abs(), (a.3 - b.3).abs().max((a.4 - b.4).abs())];
    let (dn, de, dp) = (diff(&reference, &fine), diff(&reference, &eta), diff(&reference, &eps));
    println!("N 200→400: patch edge {:.2e}, Γ1 τs {:.2e}, triple line {:.2e}", dn[0], dn[1], dn[2]);
    println!("η ÷10:     patch edge {:.2e}, Γ1 τs {:.2e}, triple line {:.2e}", de[0], de[1], de[2]);
    println!("ε ÷10:     patch edge {:.2e}, Γ1 τs {:.2e}, triple line {:.2e}", dp[0], dp[1], dp[2]);
    for k in 0..3 {
        assert!(
            de[k] <= dn[k].max(1e-9),
            "pinning changes quantity {k} by {:.2e}, more than the mesh ({:.2e})",
            de[k],
            dn[k]
        );
        assert!(
            dp[k] <= dn[k].max(1e-9),
            "smoothing changes quantity {k} by {:.2e}, more than the mesh ({:.2e})",
            dp[k],
            dn[k]
        );
    }
}

#[test]
fn smoothing_moves_every_regime_boundary_less_than_the_mesh() {
    // The benchmark case at Ṽ = 0.4 has a long stretch of Γ2 where τs is
    // nearly zero (between the crumpled patch and the taut band): there the
    // meridional-wrinkling/taut boundary moves linearly with ε (0.0064 in s0
    // from ε = 1e-9 to 1e-10 at N = 200, more than the mesh moves it), so the
    // model's ε must be small enough for every boundary, not only the
    // crumpled patch's edge: ε ÷ 10 must move each boundary of both caps
    // less than N = 200 → 400 does.
    let p = params(1.8, 1.0, -PI / 25.0, 0.6);
    let base = EvaporationOptions::default();
    let finer = EvaporationOptions { smoothing: base.smoothing * 0.1, ..base.clone() };
    let boundaries = |n: usize, o: &EvaporationOptions| -> Vec<Vec<(Regime, f64)>> {
        let s = path(&p, n, &[0.4], o).remove(0);
        let Caps::Membrane { laws, .. } = &s.model.caps else { unreachable!() };
        (0..2)
            .map(|c| regime_intervals(&laws[c], &s.elements[c]).iter().map(|i| (i.regime, i.s0_end)).collect())
            .collect()
    };
    let (coarse, smooth, fine) = (boundaries(200, &base), boundaries(200, &finer), boundaries(400, &base));
    for c in 0..2 {
        let regimes = |b: &[(Regime, f64)]| b.iter().map(|x| x.0).collect::<Vec<_>>();
        assert_eq!(regimes(&coarse[c]), regimes(&smooth[c]), "cap {c}: ε ÷ 10 changes the regime sequence");
        assert_eq!(regimes(&coarse[c]), regimes(&fine[c]), "cap {c}: N = 400 changes the regime sequence");
        let last = coarse[c].len() - 1;
        for k in 0..last {
            let (de, dn) = ((coarse[c][k].1 - smooth[c][k].1).abs(), (coarse[c][k].1 - fine[c][k].1).abs());
            println!(
                "cap {c} boundary {k} ({:?} → next) at s0 = {:.5}: ε ÷ 10 {de:.1e}, mesh {dn:.1e}",
                coarse[c][k].0, coarse[c][k].1
            );
            assert!(de <= dn.max(1e-5), "cap {c} boundary {k}: ε ÷ 10 moves it {de:.2e}, the mesh {dn:.2e}");
        }
    }
}

#[test]
fn crumpled_patch_boundary_converges_under_refinement() {
    // The patch edge in s0 at N = 100, 200, 400, 800; N = 200 within 0.01 of N = 800.
    let p = worked();
    let edges: Vec<f64> = [100, 200, 400, 800]
        .iter()
        .map(|&n| signature(&path(&p, n, &[0.75], &EvaporationOptions::default())[0], &p).0)
        .collect();
    println!("crumpled-patch edge s0 at N = 100, 200, 400, 800: {edges:.5?}");
    assert!((edges[1] - edges[3]).abs() < 0.01);
    assert!((edges[2] - edges[3]).abs() < (edges[0] - edges[3]).abs());
}

#[test]
fn source_paper_model_folds_the_submerged_cap_through_the_interfaces() {
    // Benchmark case of issue #3 without contact: at Ṽ = 0.4 the slack
    // submerged cap crosses itself or the other curves near the triple line,
    // and the state is flagged.
    let mut p = params(1.8, 1.0, -PI / 25.0, 0.6);
    p.young = Some([18.0, 18.0]);
    let states = path(&p, 200, &[0.4], &EvaporationOptions::default());
    let shape = states[0].model.layout.shape(&states[0].x);
    let crossings = state::crossings(&shape);
    println!("crossings at Ṽ = 0.4: {crossings:?}");
    assert!(!crossings.is_empty());
    assert!(crossings.iter().all(|c| c.curve_a == "gamma2" || c.curve_b == "gamma2"));
}

#[test]
fn path_regularisation_does_not_change_the_reported_states() {
    // Between stops the path runs at ε = 1e-3, η = 1e-5 and lowers both at
    // each stop; the states must be those of a path run at the model's
    // ε and η throughout (3–5× slower), far below the mesh effect (1e-3
    // in the patch edge, 6e-5 in p from N = 200 to 800). They are not
    // identical to solver tolerance: the reference-consistency load is
    // weighted by the tension of the path's states (measured: ≤ 8e-7).
    let p = worked();
    let base = EvaporationOptions::default();
    let mut plain = base.clone();
    plain.continuation.path_smoothing = base.smoothing;
    plain.continuation.path_pinning = base.pinning;
    let ratios = [0.82, 0.75];
    let (fast, slow) = (path(&p, 200, &ratios, &base), path(&p, 200, &ratios, &plain));
    for (f, s) in fast.iter().zip(&slow) {
        let (a, b) = (signature(f, &p), signature(s, &p));
        let dp = (f.x[f.model.layout.p_index()] - s.x[s.model.layout.p_index()]).abs();
        let d = [(a.0 - b.0).abs(), (a.2 - b.2).abs(), (a.3 - b.3).abs().max((a.4 - b.4).abs()), dp];
        println!(
            "Ṽ = {}: patch edge {:.1e}, Γ1 τs {:.1e}, triple line {:.1e}, p {:.1e}",
            f.model.physics.drop_volume, d[0], d[1], d[2], d[3]
        );
        assert_eq!(a.1.len(), b.1.len(), "different regime intervals: {:?} vs {:?}", a.1, b.1);
        for ((ra, s0a, e0a), (rb, s0b, e0b)) in a.1.iter().zip(&b.1) {
            assert_eq!(ra, rb);
            assert!((s0a - s0b).abs() < 1e-5 && (e0a - e0b).abs() < 1e-5, "interval moved: {:?} vs {:?}", a.1, b.1);
        }
        assert!(d.iter().all(|v| *v < 1e-5), "path regularisation changes a reported state: {d:?}");
    }
}

#[test]
fn the_two_level_path_reaches_the_states_of_the_full_mesh_path() {
    // Without contact at N = 200 the path, and each stop's first lowering
    // stage (to ε = 1e-4), run on a mesh of 25 elements per curve; each
    // requested state is mapped onto N = 200, converged there and lowered
    // to the model's ε and η. It must be the equilibrium the path on
    // N = 200 throughout reaches (measured on the benchmark case: p 1e-8
    // apart, nodes 1e-8), far closer than the mesh effect N = 100 → 200,
    // with every element in the same regime.
    let mut p = params(1.8, 1.0, -PI / 25.0, 0.6);
    p.young = Some([18.0, 18.0]);
    let reference = solve(&p, &ReferenceOptions::new([200; 3])).unwrap();
    let run = |two_level: bool| {
        let opts = EvaporationOptions { two_level, ..Default::default() };
        let mut out = Vec::new();
        let stats = evaporate(&reference, laws(&p), &[0.75, 0.4], &opts, |s| {
            out.push((
                s.x.to_vec(),
                std::array::from_fn::<_, 2, _>(|c| s.model.regimes(&s.model.layout.shape(s.x), c).unwrap()),
            ))
        })
        .unwrap();
        (out, stats)
    };
    let ((two, two_stats), (one, one_stats)) = (run(true), run(false));
    println!(
        "Newton iterations: two-level {} ({} of them on the coarser meshes), full mesh {}",
        two_stats.newton_iterations, two_stats.coarse_newton_iterations, one_stats.newton_iterations
    );
    assert!(two_stats.coarse_newton_iterations > 0 && one_stats.coarse_newton_iterations == 0);
    let coarse = &path(&p, 100, &[0.75, 0.4], &EvaporationOptions::default());
    let layout = floatdrop::evaporation::current_model(&reference, laws(&p), 1e-6).0.layout;
    let pi = layout.p_index();
    for (k, ((xa, ra), (xb, rb))) in two.iter().zip(&one).enumerate() {
        let (a, b) = (layout.shape(xa), layout.shape(xb));
        let nodes = (0..3)
            .flat_map(|c| a.curves[c].iter().zip(&b.curves[c]).map(|(u, v)| u.distance(*v)).collect::<Vec<_>>())
            .fold(0.0, f64::max);
        let dp = (xa[pi] - xb[pi]).abs();
        let mesh = (coarse[k].x[coarse[k].model.layout.p_index()] - xb[pi]).abs();
        println!("state {k}: nodes {nodes:.1e}, p {dp:.1e} (N = 100 → 200 moves p {mesh:.1e})");
        assert_eq!(ra, rb, "state {k}: an element's regime differs");
        assert!(nodes < 1e-6 && dp < 1e-7 && dp < 1e-3 * mesh, "state {k}: nodes {nodes:.2e}, p {dp:.2e}");
    }
}

#[test]
fn a_stiff_membrane_converges_where_its_residual_floor_lies_above_the_tolerance() {
    // E = 200 (γ1 = 1.81, γ2 = 2.32, Bo = 1.94, D = 1.14, a random scan's
    // case) at N = 200 on the single-level path: the residual's noise floor
    // (the change of F under a one-ulp change of the nodes, ≈ 6e-13 E here)
    // is 1.3e-10, above the tolerance 1e-10, and the state at Ṽ = 1 used to
    // run out of Newton iterations there (and with it the two-level path's
    // fallback at Ṽ = 0.1). With the stall floor it converges, and its
    // state at Ṽ = 0.9 is the two-level path's to the solves' tolerance.
    let p = floatdrop::config::Parameters {
        gamma1: 1.8118,
        gamma2: 2.3204,
        bond: 1.94,
        density_ratio: 1.142,
        wall_angle: -0.0264,
        young: Some([200.0, 200.0]),
        poisson: Some(0.6),
        ..params(2.3204, 1.94, -0.0264, 1.142)
    };
    let single = path(&p, 200, &[0.9], &EvaporationOptions { two_level: false, ..Default::default() });
    let two = path(&p, 200, &[0.9], &EvaporationOptions::default());
    let d = single[0].x.iter().zip(&two[0].x).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    println!("single-level against two-level state at Ṽ = 0.9: {d:.2e}");
    assert!(d < 1e-6, "the single-level state is {d:.2e} from the two-level one");
}

#[test]
fn a_state_is_found_by_the_volume_its_side_view_shows() {
    // A random scan's reference (γ1 = 2.61, γ2 = 2.50, Bo = 2.31, D = 1.11,
    // θw = 0.38, R = 2, h = 3) deflated to Ṽ = 0.5 crumples its exposed cap
    // into a dimple that a side view cannot see: the silhouette's volume of
    // revolution is 6 % above the drop's (at Ṽ = 0.7 there is none). Asked
    // for the silhouettes' volumes, the path must find Ṽ = 0.7 itself and
    // the dimpled state again, each to the silhouette tolerance.
    let p = floatdrop::config::Parameters {
        gamma1: 2.6135,
        container_radius: 2.0,
        oil_depth: 3.0,
        ..params(2.4992, 2.308, 0.3810, 1.112)
    };
    let opts = EvaporationOptions { contact: Some(Default::default()), ..Default::default() };
    let reference = solve(&p, &ReferenceOptions::new([100; 3])).unwrap();
    let mut seen = Vec::new();
    evaporate(&reference, laws(&p), &[0.7, 0.5], &opts, |s| {
        seen.push(s.model.layout.shape(s.x).silhouette_volume());
    })
    .unwrap();
    println!("V_sil/V0 at Ṽ = 0.7, 0.5: {seen:?}");
    assert!((seen[0] - 0.7).abs() < 1e-9 && seen[1] > 0.53, "{seen:?}");
    let mut found = Vec::new();
    let stats = floatdrop::evaporation::evaporate_to_silhouettes(&reference, laws(&p), &seen, &opts, |s| {
        found.push((s.index, s.model.physics.drop_volume, s.model.layout.shape(s.x).silhouette_volume()));
    })
    .unwrap();
    println!("found (index, Ṽ, V_sil/V0): {found:?}, {} Newton iterations", stats.newton_iterations);
    assert_eq!(found.len(), 2);
    // No dimple at Ṽ = 0.7: its stop is the target itself.
    assert_eq!((found[0].0, found[0].1), (Some(0), seen[0]));
    let (index, v, sil) = found[1];
    assert_eq!(index, Some(1));
    assert!((v - 0.5).abs() < 1e-4, "the dimpled state found at Ṽ = {v}");
    assert!((sil - seen[1]).abs() <= floatdrop::evaporation::SILHOUETTE_TOLERANCE, "V_sil/V0 = {sil}");
}
