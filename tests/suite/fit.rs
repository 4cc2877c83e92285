//! Parameter identification (SPEC §7): profiles of known reference states,
//! sampled exactly or through render → extract, give back their parameters.

use floatdrop::config::Problem;
use floatdrop::fit::{Free, fit};
use floatdrop::geometry::{EXPOSED, SUBMERGED};
use floatdrop::reference::{ReferenceOptions, solve};
use floatdrop::sideview::{Profile, ProfilePoint};

/// A reference-state problem (no deflated states) with γ2 and θw given.
fn problem(gamma2: f64, wall_angle: f64, n: usize) -> Problem {
    let text = format!(
        "gamma1 = 2.5\ngamma2 = {gamma2}\nbond = 1.0\ndensity_ratio = 0.6\nwall_angle = {wall_angle}\n\
         container_radius = 3.0\noil_depth = 2.0\nvolume_ratios = []\nelements = [{n}, {n}, {n}]\n"
    );
    Problem::from_toml(&text, "test").unwrap()
}

/// The reference state at γ2 = 1.9, θw = −0.1 and N = 400 as a profile in
/// mm: ℓ = 2 mm, the cut line 0.01 mm off the triple line.
fn data() -> Profile {
    let truth = problem(1.9, -0.1, 400);
    let s = solve(&truth.parameters, &ReferenceOptions::new([400; 3])).unwrap().shape();
    let (ell, zt) = (2.0, s.triple().z);
    let mut points = Vec::new();
    for (c, name) in [(EXPOSED, "exposed"), (SUBMERGED, "submerged")] {
        for q in &s.curves[c] {
            for side in ["left", "right"] {
                points.push(ProfilePoint {
                    curve: name.into(),
                    side: side.into(),
                    r: ell * q.r,
                    z: ell * (q.z - zt) + 0.01,
                });
            }
        }
    }
    Profile { points, meniscus: Vec::new(), volume_mm3: None }
}

#[test]
fn exact_profiles_give_back_gamma2_and_the_wall_angle_with_second_order_mesh_error() {
    // Fitted from the benchmark's γ2 = 1.8, θw = −π/25. On the data's own
    // mesh the fit must recover the parameters and the offset (the cut
    // line 0.01 mm off) to solver accuracy; on coarser meshes the error is
    // the discretisation's, second order (the offset's 1.1e-4 / 2.2e-5 mm at
    // N = 100 / 200, held to a fixed 1e-4 before the outline points were
    // measured to the nearer cap: 8.8e-5 / 1.8e-5 then).
    let profile = data();
    let mut errors = Vec::new();
    for n in [100, 200, 400] {
        let start = problem(1.8, -std::f64::consts::PI / 25.0, n);
        let f = fit(&start, &profile, &[Free::Gamma2, Free::WallAngle]).unwrap();
        let (g2, tw, off) = (&f.estimates[0], &f.estimates[1], &f.estimates[2]);
        println!(
            "N = {n}: γ2 = {:.7} ± {:.1e}, θw = {:.7} ± {:.1e}, offset {:.3e} ℓ, ℓ = {:.7} mm, rms {:.2e} mm, {} iterations, {} solves",
            g2.value,
            g2.standard_error,
            tw.value,
            tw.standard_error,
            off.value,
            f.length_unit_mm,
            f.rms_mm,
            f.iterations,
            f.solves
        );
        assert!((f.length_unit_mm - 2.0).abs() < 1e-5, "ℓ = {}", f.length_unit_mm);
        errors.push([(g2.value - 1.9).abs(), (tw.value + 0.1).abs(), (off.value * f.length_unit_mm + 0.01).abs()]);
    }
    let (e100, e200, e400) = (errors[0], errors[1], errors[2]);
    assert!(e400[0] < 1e-6 && e400[1] < 1e-5 && e400[2] < 1e-7, "own mesh: errors {e400:?}");
    for (k, name) in [(0, "γ2"), (1, "θw"), (2, "offset (mm)")] {
        let (a, b) = (e100[k], e200[k]);
        let order = (a / b).log2();
        println!("{name}: error {a:.2e} (N = 100), {b:.2e} (N = 200), order {order:.2}");
        assert!((1.5..2.6).contains(&order), "{name}: observed order {order}");
    }
}

#[test]
fn render_extract_fit_gives_back_gamma2_from_a_noisy_image() {
    // The pipeline of SPEC §7: a side view of the reference state at
    // γ2 = 1.9 (300 px per ℓ, blur 1 px, noise σ = 3), extracted with
    // "mm" = ℓ, fitted from γ2 = 1.8 with the wall angle known. The outline
    // is placed to ~0.1 px; γ2 must come back to 0.1 % (measured 0.02 %)
    // and the rms residual
    // be sub-pixel.
    let (profile, scale) = rendered(&problem(1.9, -0.1, 200), 5);
    let f = fit(&problem(1.8, -0.1, 200), &profile, &[Free::Gamma2]).unwrap();
    let both = fit(&problem(1.8, -0.12, 200), &profile, &[Free::Gamma2, Free::WallAngle]).unwrap();
    let (bg, bw) = (&both.estimates[0], &both.estimates[1]);
    println!(
        "γ2 and θw free: γ2 = {:.5} ± {:.1e}, θw = {:.4} ± {:.1e} (true −0.1)",
        bg.value, bg.standard_error, bw.value, bw.standard_error
    );
    // θw acts on the drop only through the meniscus: weakly determined, but
    // within its (lower-bound) standard error of the truth.
    assert!((bg.value - 1.9).abs() < 2e-3, "γ2 = {}", bg.value);
    assert!((bw.value + 0.1).abs() < 3.0 * bw.standard_error, "θw = {} ± {}", bw.value, bw.standard_error);
    let (g2, off) = (&f.estimates[0], &f.estimates[1]);
    let px = |mm: f64| mm * scale;
    println!(
        "γ2 = {:.5} ± {:.1e}, offset {:.2} px, ℓ = {:.5}, rms {:.3} px, max {:.2} px, {} points, {} iterations",
        g2.value,
        g2.standard_error,
        px(off.value * f.length_unit_mm),
        f.length_unit_mm,
        px(f.rms_mm),
        px(f.max_mm),
        f.points,
        f.iterations
    );
    assert!((g2.value - 1.9).abs() < 2e-3, "γ2 = {}", g2.value);
    assert!((f.length_unit_mm - 1.0).abs() < 5e-3, "ℓ = {}", f.length_unit_mm);
    assert!(px(f.rms_mm) < 0.5, "rms residual {} px", px(f.rms_mm));
}

#[test]
fn a_point_labelled_for_the_other_cap_is_fitted_to_its_own() {
    // A flat top or bottom at the triple line's height straddles the cut
    // line, and its points on the far side carry the other cap's label.
    // Here Γ2's points within 0.2 mm below the cut line are labelled
    // `exposed`: γ2 must still come back to solver accuracy on the data's
    // own mesh (measured to their label's cap it came back as 2.013).
    let mut profile = data();
    let mut moved = 0;
    for p in profile.points.iter_mut().filter(|p| p.curve == "submerged" && p.z > -0.2) {
        p.curve = "exposed".into();
        moved += 1;
    }
    let f = fit(&problem(1.8, -0.1, 400), &profile, &[Free::Gamma2]).unwrap();
    let g2 = &f.estimates[0];
    println!("{moved} points relabelled: γ2 = {:.9}, rms {:.2e} mm", g2.value, f.rms_mm);
    assert!(moved >= 10, "{moved} relabelled");
    assert!((g2.value - 1.9).abs() < 1e-6 && f.rms_mm < 1e-6, "γ2 = {}, rms {} mm", g2.value, f.rms_mm);
}

#[test]
fn a_start_without_a_floating_state_is_refused_naming_it() {
    // D = 2 sinks beyond Bo* ≈ 0.61 (the reference suite's fold case).
    let mut start = problem(1.8, 0.0, 100);
    start.parameters.density_ratio = 2.0;
    start.parameters.bond = 1.0;
    let e = fit(&start, &data(), &[Free::Gamma2]).unwrap_err().to_string();
    assert!(e.contains("starting parameters") && e.contains("gamma2 = 1.8"), "{e}");
}

/// The reference state of `truth` rendered (300 px per ℓ, blur 1 px,
/// noise σ = 3 with `seed`) and extracted with "mm" = ℓ: the profile and
/// the image's px per ℓ.
fn rendered(truth: &Problem, seed: u64) -> (Profile, f64) {
    use floatdrop::sideview::extract::{ExtractOptions, Geometry, extract};
    use floatdrop::sideview::render::RenderOptions;
    let opts = RenderOptions { blur: 1.0, noise: 3.0, seed, ..RenderOptions::default() };
    let (img, t) = floatdrop::run::render(truth, None, &opts).unwrap();
    let eo = ExtractOptions { scale: 1.0 / t.scale, geometry: Geometry::Floating, threshold: None, cut_line: None };
    (Profile::of(&extract(&img, &eo).unwrap(), 1.0 / t.scale), t.scale)
}

/// The reference problem of `case` (γ1, γ2, Bo, D, θw, R, h) at N = 100.
fn case_problem(case: [f64; 7]) -> Problem {
    let [g1, g2, bo, d, tw, r, h] = case;
    let text = format!(
        "gamma1 = {g1}\ngamma2 = {g2}\nbond = {bo}\ndensity_ratio = {d}\nwall_angle = {tw}\n\
         container_radius = {r}\noil_depth = {h}\nvolume_ratios = []\nelements = 100\n"
    );
    Problem::from_toml(&text, "test").unwrap()
}

#[test]
fn with_the_wall_angle_free_gamma2_comes_back_from_a_start_off_by_a_tenth() {
    // References of a random render → extract → fit scan, fitted with γ2
    // and θw free from γ2 + 0.1 and θw = 0. Jointly from the start the
    // first (θw = −0.318) ended at θw = 1.09 with an rms residual of 8 px
    // and γ2 6 % high, the second left (−π/2, π/2) (θw ≡ 2.8 mod 2π) and
    // stopped without a state; fitted first without θw, then jointly, all
    // come back to sub-pixel residuals and γ2 within 0.2 %. θw is another
    // matter for the drop's outline alone: the first profile does not
    // determine it (it trades off against γ2, correlation 0.998, standard
    // error 0.22, 0.17 off) and the warnings say so; the second ends 0.036
    // off with a standard error of 0.029 and no warning (the standard
    // errors are lower bounds: pixel-scale errors shared by neighbouring
    // points); the third (Bo = 3.3 in a narrow container) gives θw to 1e-4.
    // With the oil surface beside the drop (the profile's meniscus points,
    // ≈ 850 columns) all three give θw within 0.006, standard errors
    // 5e-5 … 1.7e-3, without a warning.
    for (case, determined) in [
        ([1.4462, 1.3827, 2.241, 1.769, -0.3176, 5.0, 3.0], Some(false)),
        ([1.2934, 2.178, 1.111, 0.515, -0.0556, 5.0, 2.0], None),
        ([1.6567, 1.66, 3.324, 0.619, -0.1745, 2.0, 2.0], Some(true)),
    ] {
        let truth = case_problem(case);
        let (mut profile, scale) = rendered(&truth, 1);
        let mut start = truth.clone();
        start.parameters.gamma2 += 0.1;
        start.parameters.wall_angle = 0.0;
        // With the oil surface beside the drop θw is determined in all three.
        let with = fit(&start, &profile, &[Free::Gamma2, Free::WallAngle]).unwrap();
        println!(
            "with the meniscus ({} points): γ2 = {:.5} ± {:.1e}, θw = {:.5} ± {:.1e}, rms {:.2} px, warnings {:?}",
            with.meniscus_points,
            with.estimates[0].value,
            with.estimates[0].standard_error,
            with.estimates[1].value,
            with.estimates[1].standard_error,
            with.rms_mm * scale,
            with.warnings
        );
        assert!(with.meniscus_points > 500, "{} surface points", with.meniscus_points);
        assert!(with.warnings.is_empty(), "{:?}", with.warnings);
        assert!(with.rms_mm * scale < 0.5, "rms residual {:.2} px", with.rms_mm * scale);
        assert!(
            (with.estimates[1].value - case[4]).abs() < 0.01,
            "θw = {} against {}",
            with.estimates[1].value,
            case[4]
        );
        assert!((with.estimates[0].value / case[1] - 1.0).abs() < 2e-3);
        profile.meniscus.clear();
        let f = fit(&start, &profile, &[Free::Gamma2, Free::WallAngle]).unwrap();
        let (g2, tw) = (&f.estimates[0], &f.estimates[1]);
        let rms_px = f.rms_mm * scale;
        println!(
            "γ2 = {:.5} ± {:.1e} (true {}), θw = {:.4} ± {:.1e} (true {}), correlation {:.3}, rms {rms_px:.2} px, \
             {} iterations; warnings {:?}",
            g2.value,
            g2.standard_error,
            case[1],
            tw.value,
            tw.standard_error,
            case[4],
            f.correlations[0][1],
            f.iterations,
            f.warnings
        );
        assert!(rms_px < 0.5, "rms residual {rms_px:.2} px");
        assert!((g2.value / case[1] - 1.0).abs() < 2e-3, "γ2 = {} against {}", g2.value, case[1]);
        assert!(tw.value.abs() < std::f64::consts::FRAC_PI_2, "θw = {} outside the rule", tw.value);
        if let Some(determined) = determined {
            assert_eq!(f.warnings.iter().any(|w| w.starts_with("wall_angle")), !determined, "{:?}", f.warnings);
        }
        if determined == Some(true) {
            assert!((tw.value - case[4]).abs() < 0.01, "θw = {} against {}", tw.value, case[4]);
        }
    }
}

#[test]
fn the_oil_surface_beside_the_drop_is_measured_where_lines_of_sight_see_it() {
    // A level camera sees, at lateral offset x, the highest meniscus point
    // the line of sight passes: z3(|x|) where the surface falls towards the
    // wall (θw < 0), the wall's height where it rises to it (θw > 0, the dip
    // next to the drop hidden). Rendered that way (blur 1 px, noise 3), the
    // extracted surface points lie on the model's visible surface to a
    // fraction of a pixel on both sides, across the frame, and they fix θw
    // in a fit from γ2 + 0.1 and θw = 0.
    use floatdrop::geometry::MENISCUS;
    use floatdrop::sideview::render::visible_meniscus_height;
    for wall_angle in [-0.2, 0.2] {
        let truth = problem(1.9, wall_angle, 100);
        let (profile, scale) = rendered(&truth, 2);
        let shape = solve(&truth.parameters, &ReferenceOptions::new([100; 3])).unwrap().shape();
        // ℓ in mm (the profile's volume is ℓ³ at Ṽ = 1), heights from the triple line.
        let ell = profile.volume().cbrt();
        let zt = shape.triple().z;
        let px: Vec<f64> = profile
            .meniscus
            .iter()
            .map(|p| (p.z / ell - (visible_meniscus_height(&shape.curves[MENISCUS], p.r / ell) - zt)) * ell * scale)
            .collect();
        let sides = ["left", "right"].map(|s| profile.meniscus.iter().filter(|p| p.side == s).count());
        // The cut line (the extracted triple line) has its own sub-pixel
        // error, shared by every point: the fit's offset takes it.
        let mean = px.iter().sum::<f64>() / px.len() as f64;
        let rms = (px.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / px.len() as f64).sqrt();
        let reach = profile.meniscus.iter().map(|p| p.r).fold(0.0, f64::max) / ell;
        let mut start = truth.clone();
        start.parameters.gamma2 += 0.1;
        start.parameters.wall_angle = 0.0;
        let f = fit(&start, &profile, &[Free::Gamma2, Free::WallAngle]).unwrap();
        println!(
            "θw = {wall_angle}: {sides:?} surface points out to r = {reach:.2} ℓ, {rms:.3} px rms about {mean:+.3} px from the \
             visible surface; fitted θw = {:.5} ± {:.1e}, γ2 = {:.5}",
            f.estimates[1].value, f.estimates[1].standard_error, f.estimates[0].value
        );
        assert!(sides.iter().all(|&n| n > 300), "{sides:?} surface points");
        assert!(reach > 2.0, "the surface traced to r = {reach} ℓ only");
        assert!(rms < 0.3 && mean.abs() < 0.5, "{rms} px rms about {mean} px from the visible surface");
        assert!((f.estimates[1].value - wall_angle).abs() < 2e-3, "θw = {}", f.estimates[1].value);
        assert!((f.estimates[0].value / 1.9 - 1.0).abs() < 1e-3, "γ2 = {}", f.estimates[0].value);
    }
}
