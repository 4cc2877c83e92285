//! The reference (membrane-free) state against analytic solutions and
//! consistency conditions (SPEC §5).

use crate::common::{orders, params, sci};
use floatdrop::analytic::{Lens, planar_meniscus_rise};
use floatdrop::config::Parameters;
use floatdrop::energy::regularisation::Spacing;
use floatdrop::reference::{ReferenceOptions, resampled, solve};
use floatdrop::state::{crossings, summary, triple_line_balance, wall_slope};
use std::f64::consts::PI;

#[test]
fn analytic_lens_converges_second_order() {
    // Triple-line radius and pressure converge as h²; the apex heights carry
    // an h² log(1/h) term from the axis, where the measure 2πr vanishes
    // (e·N² grows by a constant per doubling), so their observed order tends
    // to 2 from below: measured on N = 200 … 1600 and the log form checked.
    for gamma2 in [1.8, 2.5, 2.7] {
        let p = params(gamma2, 0.0, 0.0, 0.6);
        let lens = Lens::new(p.gamma1, p.gamma2, 1.0, p.container_radius, p.oil_volume());
        let meshes = [200, 400, 800, 1600];
        let mut errors = vec![[0.0; 4]; 0];
        for n in meshes {
            let s = solve(&p, &ReferenceOptions::new([n; 3])).unwrap();
            let sm = summary(&s.model, &s.x);
            assert!(sm.q.abs() < 1e-9, "q = {} must vanish on a flat oil surface", sm.q);
            errors.push([
                (sm.triple_line.r - lens.radius).abs(),
                (sm.p - lens.pressure).abs(),
                (sm.apex_top - lens.apex_top()).abs(),
                (sm.apex_bottom - lens.apex_bottom()).abs(),
            ]);
        }
        for (k, name) in ["triple-line radius", "pressure p", "top apex", "bottom apex"].iter().enumerate() {
            let e: Vec<f64> = errors.iter().map(|e| e[k]).collect();
            let ord = orders(&e);
            let scaled: Vec<f64> = e.iter().zip(meshes).map(|(e, n)| e * (n * n) as f64).collect();
            println!("γ2 = {gamma2}: {name} errors {}, observed orders {ord:.3?}, e·N² {scaled:.4?}", sci(&e));
            for o in &ord {
                assert!(*o >= 1.8, "γ2 = {gamma2}: {name} converges at order {o:.3} < 1.8");
            }
            // e·N² = A + B log N: equal increments per doubling (B ≥ 0 small for r_T, p).
            let inc: Vec<f64> = scaled.windows(2).map(|w| w[1] - w[0]).collect();
            let spread = inc.iter().fold(0.0f64, |m, d| m.max((d - inc[0]).abs()));
            assert!(spread <= 0.05 * scaled[0], "γ2 = {gamma2}: {name} error is not of the form h²(A + B log h)");
        }
    }
}

#[test]
fn spacing_does_not_change_the_shape_beyond_discretisation_error() {
    // Uniform against graded equidistribution weights (element lengths
    // varying threefold along each curve): the shapes differ by less than the
    // uniform mesh's own discretisation error (estimated from N and 2N), and
    // the difference decays with it.
    let p = params(1.8, 1.0, -PI / 25.0, 0.6);
    let key = |n: usize, spacing: Option<[Spacing; 3]>| {
        let mut opts = ReferenceOptions::new([n; 3]);
        if let Some(s) = spacing {
            opts.spacing = s;
        }
        let s = solve(&p, &opts).unwrap();
        let sm = summary(&s.model, &s.x);
        [sm.triple_line.r, sm.triple_line.z, sm.apex_top, sm.apex_bottom, sm.p, sm.q]
    };
    let dist = |a: &[f64; 6], b: &[f64; 6]| a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
    let graded = || Some([Spacing::Graded(0.5), Spacing::Graded(-0.4), Spacing::Graded(0.5)]);
    let (mut influence, mut error) = (Vec::new(), Vec::new());
    for n in [100, 200, 400] {
        let (u, u2, g) = (key(n, None), key(2 * n, None), key(n, graded()));
        influence.push(dist(&u, &g));
        error.push(dist(&u, &u2) * 4.0 / 3.0);
    }
    println!("spacing influence {}, discretisation error {}", sci(&influence), sci(&error));
    for (d, e) in influence.iter().zip(&error) {
        assert!(d < e, "the spacing changes the shape by {d:.3e}, more than the discretisation error {e:.3e}");
    }
    for o in orders(&influence) {
        assert!(o >= 1.7, "spacing influence decays at order {o:.3}");
    }
}

#[test]
fn multipliers_p_and_q_are_energy_derivatives_in_the_volumes() {
    // Central differences of the minimum energy in the prescribed volumes,
    // at Bo > 0 and θw ≠ 0.
    let p = params(1.8, 1.5, 0.2, 0.7);
    let n = 200;
    let energy_at = |vd: f64, depth: f64| {
        let mut pp = p.clone();
        pp.oil_depth = depth;
        let mut opts = ReferenceOptions::new([n; 3]);
        opts.drop_volume = vd;
        let s = solve(&pp, &opts).unwrap();
        summary(&s.model, &s.x)
    };
    let base = energy_at(1.0, p.oil_depth);
    let dv = 1e-4;
    let dp = (energy_at(1.0 + dv, p.oil_depth).energy - energy_at(1.0 - dv, p.oil_depth).energy) / (2.0 * dv);
    let area = PI * p.container_radius.powi(2);
    let dh = dv / area;
    let dq = (energy_at(1.0, p.oil_depth + dh).energy - energy_at(1.0, p.oil_depth - dh).energy) / (2.0 * dv);
    println!("p = {:.10}, dE/dV_d = {dp:.10}; q = {:.10}, dE/dV_l = {dq:.10}", base.p, base.q);
    assert!((dp - base.p).abs() < 1e-6 * base.p.abs(), "p = {} but dE/dV_d = {dp}", base.p);
    assert!((dq - base.q).abs() < 1e-6 * base.q.abs(), "q = {} but dE/dV_l = {dq}", base.q);
}

#[test]
fn global_vertical_force_balance_gives_q() {
    for (bond, angle, d) in [(1.0, -PI / 25.0, 0.6), (2.5, PI / 6.0, 0.8), (0.5, 0.0, 1.5)] {
        let p = params(1.8, bond, angle, d);
        let s = solve(&p, &ReferenceOptions::new([100; 3])).unwrap();
        let sm = summary(&s.model, &s.x);
        let area = PI * p.container_radius.powi(2);
        let q = (bond * (sm.oil_volume + d * sm.drop_volume) - 2.0 * PI * p.container_radius * angle.sin()) / area;
        assert!((sm.q - q).abs() < 1e-10, "q = {} vs force balance {q}", sm.q);
    }
}

#[test]
fn neumann_balance_and_wall_angle_residuals_fall_under_refinement() {
    let p = params(1.8, 1.0, -PI / 25.0, 0.6);
    let (mut neumann, mut wall) = (Vec::new(), Vec::new());
    for n in [50, 100, 200, 400] {
        let s = solve(&p, &ReferenceOptions::new([n; 3])).unwrap();
        let shape = s.shape();
        let r = triple_line_balance(&shape, [p.gamma1, p.gamma2]);
        neumann.push(r[0].hypot(r[1]));
        wall.push((wall_slope(&shape) - p.wall_angle).abs());
    }
    let (on, ow) = (orders(&neumann), orders(&wall));
    println!("Neumann residual {} (orders {on:.3?}); wall-angle error {} (orders {ow:.3?})", sci(&neumann), sci(&wall));
    for o in on.iter().chain(&ow) {
        assert!(*o >= 1.5, "boundary residual converges at order {o:.3}");
    }
}

#[test]
fn planar_meniscus_limit_in_a_wide_container() {
    // Rise of the wall contact point above the level halfway to the axis,
    // against 2 sin(θw/2)/√Bo; the cylinder's hoop curvature adds a relative
    // correction ~ 1/(2R√Bo), so the error must fall like 1/R.
    let (bond, angle) = (4.0, PI / 6.0);
    let exact = planar_meniscus_rise(angle, bond);
    let mut errors = Vec::new();
    for radius in [10.0, 20.0, 40.0] {
        let mut p = params(1.8, bond, angle, 0.6);
        p.container_radius = radius;
        p.oil_depth = 2.0;
        // Keep the meniscus resolved: about 100 elements per unit length on Γ3.
        let n3 = (100.0 * radius) as usize;
        let s = solve(&p, &ReferenceOptions::new([100, 100, n3])).unwrap();
        let shape = s.shape();
        let mid = shape.curves[2]
            .iter()
            .min_by(|a, b| (a.r - radius / 2.0).abs().total_cmp(&(b.r - radius / 2.0).abs()))
            .unwrap();
        let rise = shape.wall_height() - mid.z;
        let rel = (rise - exact) / exact;
        println!(
            "R = {radius}: rise {rise:.6}, planar {exact:.6}, relative deviation {rel:.3e}, × 2R√Bo = {:.3}",
            rel * 2.0 * radius * bond.sqrt()
        );
        errors.push(rel.abs());
    }
    let ord = orders(&errors);
    println!("orders in R: {ord:.3?}");
    for o in &ord {
        assert!((o - 1.0).abs() < 0.15, "deviation from the planar meniscus should fall like 1/R, order {o:.3}");
    }
    assert!(
        errors[1] < 0.015 && errors[2] < 0.007,
        "rise within 1.5 % (R = 20) and 0.7 % (R = 40) of the planar value"
    );
    // Richardson extrapolation in 1/R recovers the planar limit.
    let (r20, r40) = ((1.0 + errors[1]) * exact, (1.0 + errors[2]) * exact);
    let limit = 2.0 * r40 - r20;
    println!("extrapolated rise {limit:.6} vs planar {exact:.6}");
    assert!((limit - exact).abs() < 1e-3 * exact);
}

#[test]
fn heavy_drop_sinks_past_a_fold_located_to_1e_3() {
    // D = 2, γ2 = 1.8: the drop hangs on a shrinking triple line and the
    // branch of floating states folds back. Bo* must not depend on the
    // continuation's step or fold tolerance, must converge with the mesh, and
    // solves just below it must float while just above they must not.
    use floatdrop::reference::ReferenceError;
    let p = params(1.8, 1.0, 0.0, 2.0);
    let critical = |n: usize, tol: f64, target: f64| {
        let mut pp = p.clone();
        pp.bond = target;
        let mut opts = ReferenceOptions::new([n; 3]);
        opts.continuation.fold_tolerance = tol;
        match solve(&pp, &opts) {
            Err(ReferenceError::NoFloatingEquilibrium { critical }) => critical,
            other => panic!("expected a fold, got {:?}", other.map(|s| s.shape().triple())),
        }
    };
    let base = critical(100, 1e-6, 1.0);
    let tight = critical(100, 1e-9, 1.0);
    let far = critical(100, 1e-6, 5.0);
    let meshes: Vec<f64> = [50, 100, 200].iter().map(|&n| critical(n, 1e-6, 1.0)).collect();
    println!("Bo*: {base:.6} (tol 1e-9: {tight:.6}, target Bo 5: {far:.6}); N = 50, 100, 200: {meshes:.6?}");
    assert!((base - tight).abs() < 1e-4 && (base - far).abs() < 1e-4, "fold location depends on the continuation");
    assert!((meshes[1] - meshes[2]).abs() < 1e-3 && (meshes[1] - meshes[2]).abs() < (meshes[0] - meshes[1]).abs());
    let mut below = p.clone();
    below.bond = base - 1e-3;
    assert!(solve(&below, &ReferenceOptions::new([100; 3])).is_ok(), "no floating state just below Bo*");
}

#[test]
fn n200_is_within_1e_4_of_the_converged_limit() {
    // Worked example (Bo ≈ 2.48, θw = −π/25) and a D > 1 case: N = 200
    // against N = 1600 (≈ the limit: its own error is 64× smaller).
    for (gamma2, bond, angle, d) in [(1.8, 2.4773075737522574, -PI / 25.0, 0.5263157894736842), (2.5, 0.5, 0.0, 1.5)] {
        let p = params(gamma2, bond, angle, d);
        let key = |n: usize| {
            let s = solve(&p, &ReferenceOptions::new([n; 3])).unwrap();
            let sm = summary(&s.model, &s.x);
            [sm.triple_line.r, sm.triple_line.z, sm.apex_top, sm.apex_bottom, sm.p, sm.q]
        };
        let (coarse, fine) = (key(200), key(1600));
        let rel: Vec<f64> = coarse.iter().zip(&fine).map(|(a, b)| ((a - b) / b).abs()).collect();
        println!("γ2 = {gamma2}, Bo = {bond:.3}: relative N = 200 errors (r_T, z_T, top, bottom, p, q) {}", sci(&rel));
        assert!(rel.iter().all(|e| *e < 1e-4));
    }
}

/// D = 2, γ2 = 1.8, N = 100, Bo = Bo* − 0.002: the continued floating
/// state and its mirror across the fold (model and unknowns). Near the fold
/// x(Bo* − δ) ≈ x* − a√δ φ, so the continued states at δ and 4δ give the
/// far one as 3 x(δ) − 2 x(4δ), from where Newton converges onto it.
fn fold_pair() -> (floatdrop::reference::ReferenceState, floatdrop::assembly::Model, Vec<f64>) {
    use floatdrop::reference::ReferenceError;
    use floatdrop::solver::continuation::{Continuation, ContinuationSettings};
    let p = params(1.8, 1.0, 0.0, 2.0);
    let opts = ReferenceOptions::new([100; 3]);
    let critical = match solve(&p, &opts) {
        Err(ReferenceError::NoFloatingEquilibrium { critical }) => critical,
        other => panic!("expected a fold, got {:?}", other.map(|s| s.shape().triple())),
    };
    let delta = 2e-3;
    let at = |bond: f64| {
        let mut pp = p.clone();
        pp.bond = bond;
        solve(&pp, &opts).expect("floating below the fold")
    };
    let (near, far) = (at(critical - delta), at(critical - 4.0 * delta));
    let mut model = near.model.clone();
    let mut x: Vec<f64> = near.x.iter().zip(&far.x).map(|(a, b)| 3.0 * a - 2.0 * b).collect();
    let mut cont = Continuation::new(&model, ContinuationSettings::default());
    cont.solve(&mut model, &mut x).expect("Newton converges onto the far branch");
    (near, model, x)
}

#[test]
fn the_branch_past_the_fold_is_unstable_and_the_floating_one_stable() {
    // Below Bo* two floating states meet at the fold: the stability count
    // must see one unstable mode on the mirror and none on the continued
    // state, and the mirror's mode must be a direction of negative
    // curvature of the Lagrangian that keeps both volumes (first order).
    use floatdrop::solver::stability;
    use floatdrop::state::unstable_modes;
    let (near, model, x) = fold_pair();
    let (stable, mirror) = (summary(&near.model, &near.x), summary(&model, &x));
    let modes = (unstable_modes(&near.model, &near.x), unstable_modes(&model, &x));
    println!(
        "r_T = {:.6} ({:?} unstable modes), mirror r_T = {:.6} ({:?}), energies {:.8} / {:.8}",
        stable.triple_line.r, modes.0, mirror.triple_line.r, modes.1, stable.energy, mirror.energy
    );
    assert!((stable.triple_line.r - mirror.triple_line.r).abs() > 1e-3, "Newton returned to the continued state");
    assert_eq!(modes, (Some(0), Some(1)));
    let found = stability::modes(&near.model, &near.x).map(|m| (m.count, m.most_unstable.is_none()));
    assert_eq!(found, Some((0, true)));
    let (lambda, w) = stability::modes(&model, &x).and_then(|m| m.most_unstable).expect("the mirror's mode");
    // A Newton solver that has just converged there gives the same modes,
    // bit for bit, from its own factors and last Jacobian.
    use floatdrop::solver::newton::{Newton, NewtonSettings};
    let mut newton = Newton::new(&model);
    let mut at = x.clone();
    newton.solve(&model, &mut at, &NewtonSettings::default()).expect("converged already");
    let (kkt, jac) = newton.solver_at(&at);
    assert!(jac.is_some(), "the solve's Jacobian at its solution");
    assert_eq!(stability::modes_with(&model, kkt, jac, &at), stability::modes(&model, &at));
    let (p, q) = (x[model.layout.p_index()], x[model.layout.q_index()]);
    let along = |t: f64| {
        let xt: Vec<f64> = x.iter().zip(&w).map(|(a, b)| a + t * b).collect();
        let mut f = vec![0.0; xt.len()];
        let e = model.evaluate(&xt, &mut f, None).unwrap();
        // The Lagrangian at the state's multipliers, and the volumes.
        (e.potential - p * e.drop_volume - q * e.oil_volume, e.drop_volume, e.oil_volume)
    };
    let t = 1e-3;
    let (l0, l1, l2) = (along(0.0), along(t), along(-t));
    let curvature = (l1.0 + l2.0 - 2.0 * l0.0) / (t * t);
    // Central differences of the volumes at a smaller step (their O(t²) error).
    let (v1, v2) = (along(1e-6), along(-1e-6));
    let volume_rates = ((v1.1 - v2.1) / 2e-6, (v1.2 - v2.2) / 2e-6);
    println!(
        "λ = {lambda:.4e}; along the mode: Lagrangian curvature {curvature:.4e}, volume rates {:.1e} {:.1e}",
        volume_rates.0, volume_rates.1
    );
    assert!(lambda < 0.0 && curvature < 0.0, "the mode must lower the energy at fixed volumes");
    // A generic direction of unit node displacement changes them at O(1);
    // 1e-7 is the round-off of the differences (V_ℓ ≈ 57, step 1e-6).
    assert!(volume_rates.0.abs() < 1e-7 && volume_rates.1.abs() < 1e-7, "the mode must keep the volumes");
}

#[test]
fn a_saddle_is_left_along_its_unstable_mode_for_the_minimum() {
    // From the mirror state the continuation's saddle exit must reach the
    // floating minimum (no unstable mode, lower energy): the continued state.
    use floatdrop::solver::continuation::{Continuation, ContinuationSettings};
    let (near, mut model, mut x) = fold_pair();
    let before = summary(&model, &x).energy;
    let mut cont = Continuation::new(&model, ContinuationSettings::default());
    let left = cont.leave_saddle(&mut model, &mut x);
    let (after, stable) = (summary(&model, &x), summary(&near.model, &near.x));
    println!(
        "left: {left:?} unstable modes, energy {before:.10} → {:.10} (minimum {:.10}), r_T {:.6} (minimum {:.6})",
        after.energy, stable.energy, after.triple_line.r, stable.triple_line.r
    );
    assert_eq!(left, Some(0));
    assert!(after.energy < before);
    assert!((after.triple_line.r - stable.triple_line.r).abs() < 1e-8 && (after.energy - stable.energy).abs() < 1e-9);
}

#[test]
fn a_resampled_reference_is_the_reference_solved_on_its_mesh() {
    // The coarse level of a two-level evaporation path: the N = 200
    // reference resampled at N = 100 and converged by Newton is the N = 100
    // reference solved from the lens (the equilibrium is unique), to solver
    // tolerance, in a few Newton iterations; with graded spacing as well.
    for spacing in [Spacing::Uniform, Spacing::Graded(0.5)] {
        let p = params(1.8, 1.0, -PI / 25.0, 0.6);
        let opts = |n: usize| ReferenceOptions {
            spacing: [Spacing::Uniform, spacing.clone(), spacing.clone()],
            ..ReferenceOptions::new([n; 3])
        };
        let fine = solve(&p, &opts(200)).unwrap();
        let direct = solve(&p, &opts(100)).unwrap();
        let coarse = resampled(&fine, [100; 3], opts(100).continuation).unwrap();
        let (a, b) = (coarse.shape(), direct.shape());
        let d = (0..3)
            .flat_map(|c| a.curves[c].iter().zip(&b.curves[c]).map(|(u, v)| u.distance(*v)).collect::<Vec<_>>())
            .fold(0.0, f64::max);
        let pi = coarse.model.layout.p_index();
        let dp = (coarse.x[pi] - direct.x[pi]).abs();
        println!("{spacing:?}: nodes {d:.1e}, p {dp:.1e}, {} Newton iterations", coarse.stats.newton_iterations);
        assert!(d < 1e-9 && dp < 1e-9, "the resampled reference is another state: nodes {d:.2e}, p {dp:.2e}");
        assert!(coarse.stats.newton_iterations <= 6);
    }
}

#[test]
fn a_route_that_lands_on_a_saddle_is_retried_in_smaller_steps_and_ends_on_the_minimum() {
    // γ1 = 1.39, γ2 = 2.14, Bo = 3 (found by a random scan): the direct
    // route's Bo step from 0 jumped at N = 75 … 200 onto a saddle (one
    // unstable mode) whose Γ1 passes through the meniscus, p = 11.3026,
    // r_T = 0.415, while N = 50 and 400 followed the minimum, p = 11.181,
    // r_T = 0.677. Every mesh must end on the minimum, free of crossings,
    // and converge there.
    use floatdrop::solver::stability::unstable_modes;
    let p = Parameters { gamma1: 1.39, gamma2: 2.1426, ..params(2.1426, 3.0, -0.1128, 0.996) };
    let mut ps = Vec::new();
    for n in [50, 100, 200, 400] {
        let s = solve(&p, &ReferenceOptions::new([n; 3])).unwrap();
        let (sm, modes, crossings) = (summary(&s.model, &s.x), unstable_modes(&s.model, &s.x), crossings(&s.shape()));
        println!(
            "N = {n}: p = {:.6}, r_T = {:.4}, unstable modes {modes:?}, {} crossings",
            sm.p,
            sm.triple_line.r,
            crossings.len()
        );
        assert_eq!(modes, Some(0), "N = {n}: the reference must be a minimum");
        assert!(crossings.is_empty(), "N = {n}: the reference crosses at {crossings:?}");
        ps.push(sm.p);
    }
    let steps: Vec<f64> = ps.windows(2).map(|w| (w[1] - w[0]).abs()).collect();
    println!("p changes under refinement {}", sci(&steps));
    // One branch: the changes shrink (≈ fourfold, second order) under halving h.
    assert!(steps.windows(2).all(|w| w[1] < 0.5 * w[0]), "p jumps between meshes: {steps:?}");
}

#[test]
fn drops_in_wide_containers_are_not_declared_sunk_by_the_baths_soft_mode() {
    // Found by random scans: in a wide container the bath's longest mode is
    // soft at Bo = 0 and turns at Bo ≈ −(3.83/R)², and the direct route's
    // first Bo step converged past that turn — buoyant drops were declared
    // sunk at "Bo* = −0.0305" (R = 13.8, D = 0.635, a 1.1 µL drop of a
    // [dimensional] scan) or −0.0034 (R = 41.6, D = 0.23), and one route
    // stopped with Γ1 across the axis at Bo = −0.0095 (R = 37.8). Each floats
    // on a minimum; the first converges under refinement (one branch).
    use floatdrop::reference::ReferenceError;
    use floatdrop::solver::stability::unstable_modes;
    let wide = |gamma1: f64, gamma2: f64, bond: f64, density_ratio: f64, wall_angle: f64, radius: f64, depth: f64| {
        Parameters {
            gamma1,
            container_radius: radius,
            oil_depth: depth,
            ..params(gamma2, bond, wall_angle, density_ratio)
        }
    };
    let floating = |p: &Parameters, n: usize| {
        let s = solve(p, &ReferenceOptions::new([n; 3]))
            .unwrap_or_else(|e| panic!("R = {}, N = {n}: {e}", p.container_radius));
        let (sm, modes) = (summary(&s.model, &s.x), unstable_modes(&s.model, &s.x));
        println!(
            "R = {}, N = {n}: p = {:.6}, r_T = {:.4}, unstable modes {modes:?}",
            p.container_radius, sm.p, sm.triple_line.r
        );
        assert_eq!(modes, Some(0), "R = {}, N = {n}: the reference must be a minimum", p.container_radius);
        assert!(crossings(&s.shape()).is_empty());
        sm.p
    };
    let first = wide(2.3116, 1.8781, 1.0082, 0.63466, -0.1117, 13.806, 5.7236);
    let ps: Vec<f64> = [50, 100, 200].iter().map(|&n| floating(&first, n)).collect();
    let steps: Vec<f64> = ps.windows(2).map(|w| (w[1] - w[0]).abs()).collect();
    println!("p changes under refinement {}", sci(&steps));
    assert!(steps[1] < 0.5 * steps[0], "p jumps between meshes: {steps:?}");
    floating(&wide(2.6116, 2.9856, 1.5286, 0.2323, 0.1257, 41.616, 1.816), 100);
    floating(&wide(1.4784, 2.3041, 0.5399, 1.3257, -0.0661, 37.815, 1.421), 100);
    // A heavy drop (D = 1.41) of that scan does sink, at a Bo* ahead of the
    // start (the other routes' "folds" lay behind it) that converges under
    // refinement.
    let heavy = wide(1.5120, 0.5655, 1.8636, 1.4110, 0.2284, 26.199, 4.980);
    let sinks = |p: &Parameters, n: usize| match solve(p, &ReferenceOptions::new([n; 3])) {
        Err(ReferenceError::NoFloatingEquilibrium { critical }) => Some(critical),
        Ok(_) => None,
        Err(e) => panic!("Bo = {}, N = {n}: {e}", p.bond),
    };
    let critical: Vec<f64> =
        [50, 100, 200].iter().map(|&n| sinks(&heavy, n).unwrap_or_else(|| panic!("N = {n}: it must sink"))).collect();
    println!("heavy drop: Bo* = {critical:?}");
    assert!(critical.iter().all(|&c| c > 0.0 && c < heavy.bond));
    assert!((critical[1] - critical[2]).abs() < 0.5 * (critical[0] - critical[1]).abs(), "{critical:?}");
    // Bo* is the fold of the drop's own parameters, θw = 0.228 included:
    // it floats just below and sinks just above. (The ladder once reported
    // its fold on the flat bath, θw = 0: 0.2585 at N = 100, where the drop
    // floats up to 0.2603.)
    let at = |bond: f64| Parameters { bond, ..heavy.clone() };
    assert_eq!(sinks(&at(critical[1] * (1.0 - 2e-3)), 100), None, "just below Bo* = {}", critical[1]);
    assert!(sinks(&at(critical[1] * (1.0 + 2e-3)), 100).is_some(), "just above Bo* = {}", critical[1]);
}

#[test]
fn a_buoyant_drop_deeper_than_its_bath_at_bo_0_floats_clear_of_the_floor_under_gravity() {
    // A random scan of narrow, shallow containers (h = 0.78): the Bo = 0
    // lens reaches 0.11 below the floor, so the route, which starts there,
    // refused it; but the drop is buoyant (D = 0.37) and at Bo = 3.65 floats
    // clear. The route now starts in a bath deep enough for the lens and
    // drains it to the oil volume last. A heavy drop (D = 2.4) whose lens
    // reaches the floor is still refused, at its start.
    use floatdrop::reference::ReferenceError;
    use floatdrop::solver::stability::unstable_modes;
    let shallow =
        |gamma1: f64, gamma2: f64, bond: f64, density_ratio: f64, wall_angle: f64, radius: f64, depth: f64| {
            Parameters {
                gamma1,
                container_radius: radius,
                oil_depth: depth,
                ..params(gamma2, bond, wall_angle, density_ratio)
            }
        };
    let p = shallow(2.3903, 1.5610, 3.6475, 0.3663, 0.1662, 1.282, 0.778);
    let lens = Lens::new(p.gamma1, p.gamma2, 1.0, p.container_radius, p.oil_volume());
    assert!(lens.apex_bottom() < -0.1, "the Bo = 0 lens must reach below the floor: {}", lens.apex_bottom());
    let mut ps = Vec::new();
    for n in [50, 100, 200] {
        let s = solve(&p, &ReferenceOptions::new([n; 3])).unwrap_or_else(|e| panic!("N = {n}: {e}"));
        let sm = summary(&s.model, &s.x);
        println!("N = {n}: p = {:.6}, bottom apex {:.4}, oil volume {:.6}", sm.p, sm.apex_bottom, sm.oil_volume);
        assert_eq!(unstable_modes(&s.model, &s.x), Some(0));
        assert!(sm.apex_bottom > 0.1, "N = {n}: the drop must float clear of the floor");
        assert!((sm.oil_volume - p.oil_volume()).abs() < 1e-10, "N = {n}: the bath is not drained");
        ps.push(sm.p);
    }
    let steps: Vec<f64> = ps.windows(2).map(|w| (w[1] - w[0]).abs()).collect();
    println!("p changes under refinement {}", sci(&steps));
    assert!(steps[1] < 0.5 * steps[0], "p jumps between meshes: {steps:?}");
    let heavy = shallow(2.6069, 1.7220, 2.5100, 2.4041, 0.4774, 1.007, 0.556);
    match solve(&heavy, &ReferenceOptions::new([100; 3])) {
        Err(ReferenceError::TouchesFloor { at, .. }) => assert!(at.contains("Bo = 0 lens"), "{at}"),
        r => panic!("the heavy drop must touch the floor, got {:?}", r.map(|s| summary(&s.model, &s.x).p)),
    }
}

#[test]
fn the_careful_route_ends_where_the_direct_one_does_on_a_mild_branch() {
    // The retry's route (at least 16 pseudo-arclength steps per
    // continuation) is a route to the same state where the direct one is
    // right: the benchmark case, N = 100.
    let p = params(1.8, 1.0, -PI / 25.0, 0.6);
    let direct = solve(&p, &ReferenceOptions::new([100; 3])).unwrap();
    let mut opts = ReferenceOptions::new([100; 3]);
    opts.continuation.arclength_steps = 16;
    let careful = solve(&p, &opts).unwrap();
    let (a, b) = (direct.shape(), careful.shape());
    let d = (0..3)
        .flat_map(|c| a.curves[c].iter().zip(&b.curves[c]).map(|(u, v)| u.distance(*v)).collect::<Vec<_>>())
        .fold(0.0, f64::max);
    println!("nodes within {d:.1e}; {} against {} continuation steps", careful.stats.steps, direct.stats.steps);
    assert!(d < 1e-9, "the careful route ends elsewhere: {d:.2e}");
    assert!(careful.stats.steps >= 32 && direct.stats.steps < careful.stats.steps);
}

#[test]
fn a_bond_number_or_wall_angle_below_the_smallest_continuation_step_is_solved() {
    // Routes to Bo = 1e-9 (below the continuation's 1e-7 smallest step) or
    // to Bo = 1e-6 in 16 steps (each below it) ended before their first
    // step. Solved, their p lies on the slope dp/dBo of the branch at Bo = 0.
    let n = [50; 3];
    let p_at = |bond: f64, wall_angle: f64, steps: usize| {
        let mut opts = ReferenceOptions::new(n);
        opts.continuation.arclength_steps = steps;
        let s = solve(&params(1.8, bond, wall_angle, 0.6), &opts).unwrap();
        summary(&s.model, &s.x).p
    };
    let p0 = p_at(0.0, 0.0, 1);
    let slope = (p_at(1e-3, 0.0, 1) - p0) / 1e-3;
    for (bond, steps) in [(1e-9, 1), (1e-6, 16)] {
        let s = (p_at(bond, 0.0, steps) - p0) / bond;
        println!("Bo = {bond:e} in {steps} steps: (p − p0)/Bo = {s:.6}, dp/dBo ≈ {slope:.6}");
        assert!((s - slope).abs() < 1e-3 * slope.abs(), "Bo = {bond:e}: {s} against {slope}");
    }
    let slope = (p_at(0.0, 1e-3, 1) - p0) / 1e-3;
    let s = (p_at(0.0, 1e-9, 1) - p0) / 1e-9;
    println!("θw = 1e-9: (p − p0)/θw = {s:.6}, dp/dθw ≈ {slope:.6}");
    assert!((s - slope).abs() < 1e-3 * slope.abs(), "θw = 1e-9: {s} against {slope}");
}

#[test]
fn a_heavy_drop_that_reaches_the_floor_before_its_fold_is_refused_where_it_touches() {
    // A random scan of narrow, shallow containers (R = 1.99, h = 1.35,
    // D = 1.68): the branch of floating states folds at Bo* = 0.3675
    // (N = 100), and the drop was reported sunk there, but its lowest point
    // reaches the floor at Bo = 0.2234 — the branch's states beyond lie
    // below the floor (5 of 16 such "sinking" drops of that scan). It is now
    // refused at the Bo where it touches: it floats just below, touches
    // just above, and that Bo converges under refinement.
    use floatdrop::reference::ReferenceError;
    let p = Parameters {
        gamma1: 2.8904,
        container_radius: 1.991,
        oil_depth: 1.348,
        ..params(2.0316, 1.8577, 0.4793, 1.6779)
    };
    let touches: Vec<(f64, f64)> = [50, 100]
        .iter()
        .map(|&n| match solve(&p, &ReferenceOptions::new([n; 3])) {
            Err(ReferenceError::FloorBeforeFold { bond, critical }) => (bond, critical),
            r => panic!(
                "N = {n}: the drop must reach the floor before its fold, got {:?}",
                r.map(|_| ()).map_err(|e| e.to_string())
            ),
        })
        .collect();
    println!("(Bo at the floor, Bo*) = {touches:?}");
    assert!(touches.iter().all(|&(bond, critical)| 0.0 < bond && bond < critical));
    let (bond, _) = touches[1];
    assert!((touches[0].0 - bond).abs() < 1e-3 * bond, "{touches:?}");
    let at = |bond: f64| solve(&Parameters { bond, ..p.clone() }, &ReferenceOptions::new([100; 3]));
    let below = at(bond * (1.0 - 2e-3)).unwrap_or_else(|e| panic!("just below Bo = {bond}: {e}"));
    let z = below.shape().min_height(floatdrop::geometry::SUBMERGED);
    assert!(z > 0.0 && z < 1e-2, "just below, the drop floats just above the floor: z = {z}");
    assert!(
        matches!(at(bond * (1.0 + 2e-3)), Err(ReferenceError::TouchesFloor { .. })),
        "just above Bo = {bond} the drop must touch the floor"
    );
}
