//! The `floatdrop` binary: configuration errors, solver outcomes and output files.

use std::path::{Path, PathBuf};

use crate::common::{floatdrop, read_json};

/// A fresh, empty directory for one test (named by its line).
macro_rules! tempdir {
    () => {
        crate::common::tempdir(&format!("cli-{}", line!()))
    };
}

/// The worked example with `replace` applied (pairs of old, new text).
fn config(dir: &Path, name: &str, replace: &[(&str, &str)]) -> PathBuf {
    let mut text = floatdrop::config::WORKED_EXAMPLE.to_string();
    for (old, new) in replace {
        assert!(text.contains(old), "{old} not in the worked example");
        text = text.replace(old, new);
    }
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

/// Run `solve` on a config that must be rejected; return stderr.
fn rejected(path: &Path) -> String {
    let out = path.parent().unwrap().join("out");
    let (code, _, err) = floatdrop(&["solve", path.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_ne!(code, 0, "{} was accepted", path.display());
    assert_eq!(err.lines().count(), 1, "one error line expected, got:\n{err}");
    assert!(err.contains(path.file_name().unwrap().to_str().unwrap()), "the error must name the file: {err}");
    err
}

#[test]
fn bench_refuses_zero_contact_draws() {
    let (code, _, err) = floatdrop(&["bench", "--draws", "0"]);
    assert_ne!(code, 0);
    assert!(err.contains("--draws"), "the error must name the option: {err}");
}

/// The worked example as measured, a 5 µL water drop (1000 kg/m³, γ1 =
/// 55 mN/m) on Fomblin (1900 kg/m³, γ3 = 22 mN/m), γ2 = 39.6 mN/m, with the
/// drop volume `volume` µL and the oil depth `depth` mm.
fn measured_config(volume: f64, depth: f64, volume_ratios: &str) -> String {
    format!(
        "volume_ratios = {volume_ratios}\nelements = 200\n[dimensional]\ntension_drop_air = 55.0\n\
         tension_drop_oil = 39.6\ntension_oil_air = 22.0\nyoung = 400.0\npoisson = 0.5\ndensity_drop = 1000.0\n\
         density_oil = 1900.0\nvolume = {volume}\ncontainer_radius = 5.13\noil_depth = {depth}\nwall_angle = -0.1257\n"
    )
}

/// Solve `text` (a configuration) in `dir/name`: the summary.json and the
/// printed table.
fn solved(dir: &Path, name: &str, text: &str) -> (serde_json::Value, String) {
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, text).unwrap();
    let out = dir.join(name);
    let (code, stdout, err) = floatdrop(&["solve", path.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    (read_json(&out.join("summary.json")), stdout)
}

#[test]
fn a_dimensional_run_reports_its_states_in_its_own_units() {
    let dir = tempdir!();
    let (summary, table) = solved(&dir, "measured", &measured_config(5.0, 3.42, "[0.75]"));
    let at = |s: &serde_json::Value, k: usize, key: &str| {
        let v = &s["states"][k]["in_units"];
        v[key].as_f64().unwrap_or_else(|| panic!("no {key} in {v}"))
    };
    // The printed table gives the pressures and the triple line in Pa, mm.
    assert!(table.contains("p [Pa]") && table.contains("r_T [mm]"), "{table}");
    let reference_row = table.lines().find(|l| l.starts_with("reference")).unwrap();
    assert!(reference_row.contains(&format!("{:.5}", at(&summary, 0, "p_pa"))), "{table}");
    // The volumes are the drop's: 5 µL, then 3/4 of it.
    assert!((at(&summary, 0, "drop_volume_ul") - 5.0).abs() < 1e-9);
    assert!((at(&summary, 1, "drop_volume_ul") - 3.75).abs() < 1e-9);
    // Vertical force balance in SI: the floor's pressure q carries the
    // liquids' weight less the wall's pull, q πR² = g (ρ_ℓ V_ℓ + ρ_d V_d) −
    // 2πR γ3 sin θw (SPEC §4) — to round-off in the reference state, to the
    // net vertical part of the membrane's reference-consistency load, O(h²),
    // in the current one (2.0e-7, 5.0e-8, 1.3e-8 of the weight at N = 100,
    // 200, 400).
    let (radius, g) = (5.13e-3, floatdrop::config::units::GRAVITY);
    for (k, tolerance) in [(0, 1e-12), (1, 1e-6)] {
        let weight =
            g * (1900.0 * at(&summary, k, "oil_volume_ul") + 1000.0 * at(&summary, k, "drop_volume_ul")) * 1e-9;
        let pull = 2.0 * std::f64::consts::PI * radius * 22e-3 * (-0.1257f64).sin();
        let floor = at(&summary, k, "q_pa") * std::f64::consts::PI * radius * radius;
        let imbalance = (floor - (weight - pull)) / weight;
        println!("state {k}: floor force − (weight − pull) = {imbalance:.2e} of the weight");
        assert!(imbalance.abs() < tolerance, "{floor} N against {} N", weight - pull);
    }
    // The multipliers are the energy's derivatives in SI (nJ/µL = Pa): p by
    // the drop volume, q by the oil's (the depth over the container's
    // area), central differences of the reference state's energy.
    let energy = |volume: f64, depth: f64| {
        let name = format!("v{volume}-h{depth}");
        at(&solved(&dir, &name, &measured_config(volume, depth, "[]")).0, 0, "energy_nj")
    };
    let (dv, dh) = (1e-3, 1e-3);
    let p = (energy(5.0 + dv, 3.42) - energy(5.0 - dv, 3.42)) / (2.0 * dv);
    let oil = std::f64::consts::PI * 5.13 * 5.13 * 2.0 * dh;
    let q = (energy(5.0, 3.42 + dh) - energy(5.0, 3.42 - dh)) / oil;
    let (p_pa, q_pa) = (at(&summary, 0, "p_pa"), at(&summary, 0, "q_pa"));
    println!("p = {p_pa:.6} Pa, dE/dV_d = {p:.6}; q = {q_pa:.6} Pa, dE/dV_ℓ = {q:.6}");
    assert!((p / p_pa - 1.0).abs() < 1e-6 && (q / q_pa - 1.0).abs() < 1e-6);
    // A run without a [dimensional] table has no such block.
    let plain = floatdrop::config::WORKED_EXAMPLE.replace("volume_ratios = [0.84, 0.82, 0.75]", "volume_ratios = []");
    assert!(plain.contains("volume_ratios = []"));
    let (summary, _) = solved(&dir, "plain", &plain);
    assert!(summary["states"][0].get("in_units").is_none());
}

#[test]
fn a_dimensional_runs_csvs_and_figures_carry_lengths_tensions_and_pressures_in_its_units() {
    // The membrane forms stress-free on the reference state, so at Ṽ = 1 its
    // tensions are the surface tensions as given (55 and 39.6 mN/m, up to
    // the pinning's O(η) load); the meniscus meets the wall at R = 5.13 mm.
    let dir = tempdir!();
    let text = measured_config(5.0, 3.42, "[1.0]").replace("elements = 200", "elements = 100");
    let (summary, _) = solved(&dir, "formed", &text);
    let rows = |key: &str| -> (Vec<String>, Vec<Vec<String>>) {
        let file = dir.join("formed").join(summary["states"][1]["files"][key].as_str().unwrap());
        let text = std::fs::read_to_string(file).unwrap();
        let mut lines = text.lines().map(|l| l.split(',').map(String::from).collect::<Vec<_>>());
        (lines.next().unwrap(), lines.collect())
    };
    let column =
        |header: &[String], key: &str| header.iter().position(|h| h == key).unwrap_or_else(|| panic!("no {key}"));
    let (header, elements) = rows("elements");
    for (cap, tension) in [("gamma1", 55.0), ("gamma2", 39.6)] {
        for key in ["tau_s_mn_per_m", "tau_theta_mn_per_m"] {
            let worst = elements
                .iter()
                .filter(|e| e[0] == cap)
                .map(|e| (e[column(&header, key)].parse::<f64>().unwrap() / tension - 1.0).abs())
                .fold(0.0, f64::max);
            println!("{cap} {key}: largest relative departure from {tension} mN/m {worst:.1e}");
            assert!(worst < 1e-5, "{cap} {key}: {worst}");
        }
    }
    // The contact pressure is converted by the pressure scale γ3/ℓ (Pa).
    let (p, p_pa) =
        (summary["states"][1]["p"].as_f64().unwrap(), summary["states"][1]["in_units"]["p_pa"].as_f64().unwrap());
    for e in &elements {
        let (dimless, pa): (f64, f64) = (
            e[column(&header, "contact_pressure")].parse().unwrap(),
            e[column(&header, "contact_pressure_pa")].parse().unwrap(),
        );
        assert!((pa - dimless * p_pa / p).abs() <= 1e-6 * pa.abs().max(1e-12));
    }
    let (header, nodes) = rows("nodes");
    let mm = |n: &[String], key: &str| n[column(&header, key)].parse::<f64>().unwrap();
    // Γ3 runs from the wall to the triple line.
    let wall = nodes.iter().find(|n| n[0] == "gamma3").unwrap();
    assert!((mm(wall, "r_mm") - 5.13).abs() < 1e-9 && (mm(wall, "r0_mm") - 5.13).abs() < 1e-9, "{wall:?}");
    let triple = nodes.iter().rfind(|n| n[0] == "gamma1").unwrap();
    let units = &summary["states"][1]["in_units"];
    assert!((mm(triple, "r_mm") - units["triple_line_r_mm"].as_f64().unwrap()).abs() < 1e-9);
    assert!((mm(triple, "z_mm") - units["triple_line_z_mm"].as_f64().unwrap()).abs() < 1e-9);
    // The figures are drawn in mm and mN/m: the profile's axis reaches the
    // wall at 5.13 mm (3.0 in units of ℓ = 1.71 mm).
    let svg = |key: &str| {
        let file = dir.join("formed").join(summary["states"][1]["files"][key].as_str().unwrap());
        std::fs::read_to_string(file).unwrap()
    };
    let profile = svg("profile");
    assert!(profile.contains("r (mm)") && profile.contains("z (mm)") && profile.contains("\n5.0\n"));
    assert!(svg("triple_line").contains("r (mm)"));
    assert!(svg("tensions").contains("tension (mN/m)"));
}

#[test]
fn paper_table_tensions_violate_neumann() {
    let dir = tempdir!();
    let path = dir.join("paper.toml");
    std::fs::write(
        &path,
        "volume_ratios = [0.84]\n[dimensional]\ntension_drop_air = 55.0\ntension_drop_oil = 32.0\ntension_oil_air = 22.0\n\
         young = 400.0\npoisson = 0.5\ndensity_drop = 1000.0\ndensity_oil = 1900.0\nvolume = 5.0\n\
         container_radius = 5.13\noil_depth = 3.42\nwall_angle = -0.1257\n",
    )
    .unwrap();
    let err = rejected(&path);
    assert!(err.contains("Neumann") && err.contains("55") && err.contains("32"), "{err}");
}

#[test]
fn dimensional_values_are_named_in_their_own_units() {
    let dir = tempdir!();
    let table = "volume_ratios = [0.84]\n[dimensional]\ntension_drop_air = 55.0\ntension_drop_oil = 39.6\n\
                 tension_oil_air = 22.0\nyoung = 400.0\npoisson = 0.5\ndensity_drop = 1000.0\ndensity_oil = 1900.0\n\
                 volume = 5.0\ncontainer_radius = 5.13\noil_depth = 3.42\nwall_angle = -0.1257\n";
    for (old, new, named) in [
        ("young = 400.0", "young = -5.0", "[dimensional] young = -5 mN/m"),
        ("poisson = 0.5", "poisson = 1.5", "[dimensional] poisson = 1.5"),
        ("wall_angle = -0.1257", "wall_angle = 2.0", "[dimensional] wall_angle = 2"),
        // The convexity rule E/(1+ν) > γ in mN/m, not in units of γ3.
        (
            "young = 400.0",
            "young = 60.0",
            "[dimensional] young = 60 mN/m, poisson = 0.5 on Γ1: membrane convexity violated, \
             E/(1+ν) = 40.0000 mN/m ≤ tension_drop_air = 55 mN/m",
        ),
    ] {
        let path = dir.join("dim.toml");
        std::fs::write(&path, table.replace(old, new)).unwrap();
        let err = rejected(&path);
        assert!(err.contains(named), "{err}");
    }
    // A drop five times as dense as water sinks; the reason's values are
    // non-dimensional, so the error names the scales that convert them.
    let path = dir.join("sinks.toml");
    std::fs::write(&path, table.replace("density_drop = 1000.0", "density_drop = 5000.0")).unwrap();
    let out = dir.join("out");
    let (code, _, err) = floatdrop(&["solve", path.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_ne!(code, 0);
    assert!(
        err.contains("the drop sinks") && err.contains("ℓ = V0^(1/3) = 1.7100 mm, Bo = ℓ²ρ_ℓg/γ3 = 2.4773"),
        "{err}"
    );
    // Bo* is one of this geometry (R, h in units of ℓ): the error says it as
    // a factor on both densities — the drop floats just below it, sinks just above.
    let factor: f64 = err
        .split("at most ")
        .nth(1)
        .and_then(|rest| rest.split(' ').next())
        .and_then(|f| f.parse().ok())
        .unwrap_or_else(|| panic!("no factor in {err}"));
    assert!(factor > 0.0 && factor < 1.0, "{err}");
    for (scale, floats) in [(0.99, true), (1.01, false)] {
        let (drop, oil) = (5000.0 * factor * scale, 1900.0 * factor * scale);
        let text = table
            .replace("density_drop = 1000.0", &format!("density_drop = {drop}"))
            .replace("density_oil = 1900.0", &format!("density_oil = {oil}"));
        let path = dir.join("scaled.toml");
        std::fs::write(&path, text).unwrap();
        let (code, _, err) = floatdrop(&["solve", path.to_str().unwrap(), "--out", out.to_str().unwrap()]);
        assert_eq!(code == 0, floats, "densities × {factor} × {scale}: {err}");
    }
}

#[test]
fn bad_values_and_keys_are_named() {
    let dir = tempdir!();
    type Case<'a> = (&'a str, &'a [(&'a str, &'a str)], &'a str);
    let cases: &[Case] = &[
        ("radius.toml", &[("container_radius = 3.0", "container_radius = -3.0")], "container_radius"),
        ("nan.toml", &[("bond = 2.4773075737522574", "bond = nan")], "bond"),
        ("missing.toml", &[("gamma2 = 1.8\n", "")], "gamma2"),
        ("unknown.toml", &[("poisson = 0.5", "poisson = 0.5\nyoung_modulus = 3.0")], "young_modulus"),
        ("convexity.toml", &[("young = 18.181818181818183", "young = 3.0")], "convexity"),
        ("poisson.toml", &[("poisson = 0.5", "poisson = 1.0")], "poisson"),
        ("zero.toml", &[("volume_ratios = [0.84, 0.82, 0.75]", "volume_ratios = [0.0]")], "volume_ratios"),
        ("inflate.toml", &[("volume_ratios = [0.84, 0.82, 0.75]", "volume_ratios = [1.1]")], "allow_inflation"),
        (
            "path_pinning.toml",
            &[("contact = true", "contact = true\n[solver]\npath_pinning = 0.5")],
            "solver.path_pinning",
        ),
        // A value of the wrong type: the line, the key and what it must be.
        ("type.toml", &[("gamma1 = 2.5", "gamma1 = \"2.5\"")], "line 7, gamma1 = \"2.5\": invalid type"),
        ("young_type.toml", &[("young = 18.181818181818183", "young = [18.0]")], "young = [18.0]: a number, or a pair"),
        ("elements_type.toml", &[("elements = [200, 200, 200]", "elements = [200, 200]")], "elements = [200, 200]"),
        ("elements_max.toml", &[("elements = [200, 200, 200]", "elements = [200, 200000000, 200]")], "elements[1]"),
        ("table.toml", &[("contact = true", "contact = true\n[solver]\nsmoothing = 1e-9")], "[solver] smoothing"),
        // The solver table's ranges (these ran, or failed deep in a solve).
        (
            "eps.toml",
            &[("contact = true", "contact = true\n[solver]\nrelaxation_smoothing = 0.0")],
            "solver.relaxation_smoothing",
        ),
        (
            "dhat.toml",
            &[("contact = true", "contact = true\n[solver]\ncontact_distance = 100.0")],
            "solver.contact_distance",
        ),
        (
            "path.toml",
            &[("contact = true", "contact = true\n[solver]\npath_smoothing = 1e-12")],
            "solver.path_smoothing",
        ),
        ("tol.toml", &[("contact = true", "contact = true\n[solver]\ntolerance = 1.0")], "solver.tolerance"),
        // A huge value is echoed as 1e300, not 301 digits.
        ("huge.toml", &[("poisson = 0.5", "poisson = 1e300")], "poisson = 1e300: must satisfy"),
    ];
    for (name, replace, key) in cases {
        let err = rejected(&config(&dir, name, replace));
        assert!(err.contains(key), "{name}: error does not name `{key}`: {err}");
    }
}

#[test]
fn heavy_drop_past_its_fold_reports_the_critical_bond_number_and_no_shape() {
    let dir = tempdir!();
    let path = config(
        &dir,
        "heavy.toml",
        &[
            ("density_ratio = 0.5263157894736842", "density_ratio = 2.0"),
            ("bond = 2.4773075737522574", "bond = 1.0"),
            ("elements = [200, 200, 200]", "elements = 100"),
        ],
    );
    let out = dir.join("out");
    let (code, _, err) = floatdrop(&["solve", path.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_ne!(code, 0);
    assert!(err.contains("no floating equilibrium beyond Bo* = 0.6"), "{err}");
    let summary = read_json(&out.join("summary.json"));
    assert_eq!(summary["status"], "failed");
    assert!(summary["states"].as_array().unwrap().is_empty(), "a failed reference solve must not report a shape");
}

#[test]
fn an_evaporation_path_through_a_fold_follows_the_film_as_it_snaps_through() {
    // A soft film on a nearly sunk drop (a random scan's set, thirty-sixth
    // session): the paper's model crosses at Ṽ = 0.6 (Γ1 through Γ3 and Γ2
    // next to the triple line); with contact the branch of equilibria turns
    // back in Ṽ just above 0.6 (at 0.6026 on 200 elements, 0.6058 on 400),
    // Γ1 slack from the axis to the triple line: the film snaps through
    // onto a branch where Γ1 folds onto itself and rests on the oil
    // surface. The path must follow it — land beyond the fold on a minimum,
    // come back up to the stop at 0.6 and go on to 0.4, every state an
    // intersection-free minimum with the snap-through recorded — and with
    // `snap_through = false` stop at the fold, say so and keep the branch's
    // last state.
    let dir = tempdir!();
    let text = "gamma1 = 1.3564\ngamma2 = 2.2668\nbond = 2.2765\ndensity_ratio = 1.2635\nwall_angle = 0.3316\n\
                container_radius = 3.8581\noil_depth = 1.825\nyoung = 11.166\npoisson = 0.776\n\
                volume_ratios = [0.8, 0.6, 0.4]\nelements = 200\n[output]\nfigures = false\n";
    let run = |name: &str, text: &str| {
        let path = dir.join(format!("{name}.toml"));
        std::fs::write(&path, text).unwrap();
        let out = dir.join(name);
        let (code, stdout, err) = floatdrop(&["solve", path.to_str().unwrap(), "--out", out.to_str().unwrap()]);
        (code, stdout, err, read_json(&out.join("summary.json")), out)
    };
    let (code, stdout, err, summary, _) = run("snaps", text);
    assert_eq!(code, 0, "{err}");
    let states = summary["states"].as_array().unwrap();
    assert_eq!(states.len(), 4);
    for s in &states[1..] {
        let v = s["volume_ratio"].as_f64().unwrap();
        assert_eq!(s["admissible"], true, "Ṽ = {v} crosses");
        assert_eq!(s["unstable_modes"], 0, "Ṽ = {v} is not a minimum");
        let snaps = s["snap_throughs"].as_array().unwrap();
        assert_eq!(snaps.len(), usize::from(v < 0.7), "Ṽ = {v}: {snaps:?}");
        // Each state says what its path ran on: Ṽ = 0.8 the two-level
        // path's coarse mesh (25 elements without contact, which has no
        // fold here); after its handover at 0.6 failed, the full mesh's
        // path with contact, which follows the film.
        let path = if v > 0.7 { ([25; 3], false) } else { ([200; 3], true) };
        assert_eq!(s["path"], serde_json::json!({"elements": path.0, "contact": path.1}), "Ṽ = {v}");
        if let Some(snap) = snaps.first() {
            assert_eq!(snap["cause"], "fold");
            let (fold, landed) = (snap["at"].as_f64().unwrap(), snap["landed"].as_f64().unwrap());
            assert!((0.6..0.61).contains(&fold), "fold at Ṽ = {fold}");
            assert!((fold - landed - floatdrop::solver::continuation::SNAP_JUMPS[0]).abs() < 1e-12, "{landed}");
        }
    }
    assert!(stdout.contains("the film snaps through at Ṽ = 0.60"), "{stdout}");
    // The branch before the fold and the one the film lands on differ:
    // Γ1 has no taut band at the fold, and a taut one at Ṽ = 0.6.
    let taut = |s: &serde_json::Value| s["regimes"]["gamma1"].as_array().unwrap().iter().any(|r| r["regime"] == "taut");
    assert!(taut(&states[2]));

    let (code, _, err, summary, out) = run("stops", &format!("{text}[solver]\nsnap_through = false\n"));
    assert_ne!(code, 0);
    assert_eq!(err.lines().count(), 1, "one error line expected, got:\n{err}");
    assert!(
        err.contains("stopped after 1 of 3 states: the branch of equilibria folds back at the drop volume"),
        "{err}"
    );
    assert!(err.contains("snaps through") && err.contains("last_converged/"), "{err}");
    let fold: f64 = err.split("Ṽ = ").nth(1).unwrap().split_whitespace().next().unwrap().parse().unwrap();
    assert!((0.6..0.61).contains(&fold), "fold at Ṽ = {fold}");
    assert_eq!(summary["status"], "failed");
    assert_eq!(summary["states"].as_array().unwrap().len(), 2, "the reference and Ṽ = 0.8");
    // The last state of the branch lies on its side of the fold, next to it.
    let last = &summary["last_converged"];
    let v = last["volume_ratio"].as_f64().unwrap();
    assert!(v > fold && v - fold < 1e-4, "last state at Ṽ = {v}, fold at {fold}");
    assert!(!taut(last), "Γ1 at the fold: {}", last["regimes"]["gamma1"]);
    assert!(out.join("last_converged/nodes.csv").is_file());
}

#[test]
fn a_rerun_into_the_same_directory_leaves_only_its_own_states() {
    let dir = tempdir!();
    let out = dir.join("out");
    let run = |name: &str, replace: &[(&str, &str)]| {
        let path = config(&dir, name, replace);
        floatdrop(&["solve", path.to_str().unwrap(), "--out", out.to_str().unwrap()]).0
    };
    let coarse = ("elements = [200, 200, 200]", "elements = 50");
    assert_eq!(run("a.toml", &[coarse, ("volume_ratios = [0.84, 0.82, 0.75]", "volume_ratios = [0.9, 0.8]")]), 0);
    assert!(out.join("v0.9000/nodes.csv").is_file() && out.join("v0.8000/nodes.csv").is_file());
    // The user's own files next to ours.
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    std::fs::create_dir_all(out.join("v_mine")).unwrap();
    assert_eq!(run("b.toml", &[coarse, ("volume_ratios = [0.84, 0.82, 0.75]", "volume_ratios = [0.85]")]), 0);
    let listed = |out: &Path| {
        let mut names: Vec<String> =
            std::fs::read_dir(out).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
        names.sort();
        names
    };
    let names = listed(&out);
    assert!(names.contains(&"v0.8500".to_string()) && names.contains(&"reference".to_string()), "{names:?}");
    assert!(!names.iter().any(|n| n == "v0.9000" || n == "v0.8000"), "stale states kept: {names:?}");
    assert!(names.contains(&"notes.txt".to_string()) && names.contains(&"v_mine".to_string()), "{names:?}");
    // A run that fails before its first state leaves none of the last run's.
    let heavy = [coarse, ("density_ratio = 0.5263157894736842", "density_ratio = 2.0")];
    assert_ne!(run("c.toml", &heavy), 0);
    let names = listed(&out);
    assert!(!names.iter().any(|n| n == "reference" || n == "v0.8500" || n.starts_with("profiles")), "{names:?}");
}

#[test]
fn a_fold_on_the_meniscus_is_reported_where_the_drop_appears_to_meet_the_surface() {
    // A random scan's film at Ṽ = 0.4: Γ2's fold pressed under the nearly
    // flat meniscus from the triple line (r = 0.503) to r ≈ 0.61. The
    // summary's apparent triple line (within d̂ of Γ3) is there, the
    // reference's is its triple line, the table says so in a line, and the
    // rendered side view's truth (within a pixel of Γ3) agrees to 2 px.
    let dir = tempdir!();
    let text = "gamma1 = 2.3952\ngamma2 = 1.6048\nbond = 0.2819\ndensity_ratio = 0.5108\nwall_angle = -0.2017\n\
                container_radius = 5.8118\noil_depth = 2.3710\nyoung = 51.7549\npoisson = 0.4707\n\
                volume_ratios = [0.4]\nelements = 100\n";
    let (summary, stdout) = solved(&dir, "fold", text);
    let states = summary["states"].as_array().unwrap();
    let r = |s: &serde_json::Value, key: &str| s[key]["r"].as_f64().unwrap();
    assert_eq!(states[0]["apparent_triple_line"], states[0]["triple_line"]);
    let (triple, apparent) = (r(&states[1], "triple_line"), r(&states[1], "apparent_triple_line"));
    assert!(apparent - triple > 0.08, "the fold reaches {:.4} beyond r_T = {triple:.4}", apparent - triple);
    assert!(stdout.contains(&format!("the film touches the oil surface out to r = {apparent:.4}")), "{stdout}");
    let [config, image] = ["fold.toml", "fold.png"].map(|f| dir.join(f).to_str().unwrap().to_string());
    let (code, _, err) = floatdrop(&["render", &config, "--out", &image, "--volume-ratio", "0.4"]);
    assert_eq!(code, 0, "{err}");
    let truth = &read_json(&dir.join("fold.json"))["truth"];
    let seen = truth["apparent_triple_radius"].as_f64().unwrap();
    let scale = truth["scale"].as_f64().unwrap();
    assert!(((seen - apparent) * scale).abs() < 2.0, "render {seen:.4}, summary {apparent:.4}");
}

#[test]
fn solve_writes_summary_nodes_elements_and_figures() {
    let dir = tempdir!();
    let path = config(
        &dir,
        "coarse.toml",
        &[
            ("elements = [200, 200, 200]", "elements = 60"),
            ("volume_ratios = [0.84, 0.82, 0.75]", "volume_ratios = [0.8, 0.75]"),
        ],
    );
    let out = dir.join("out");
    let (code, stdout, err) = floatdrop(&["solve", path.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert!(stdout.contains("reference") && stdout.contains("0.800"), "{stdout}");
    // The table's columns stay aligned when Γ2 has three regime intervals
    // (crumpled, meridional wrinkling, taut at Ṽ = 0.75).
    let rows: Vec<Vec<char>> =
        stdout.lines().filter(|l| !l.starts_with("wrote")).map(|l| l.chars().collect()).collect();
    let column = rows[0].iter().collect::<String>().find("admissible").unwrap();
    let column = rows[0].iter().collect::<String>()[..column].chars().count();
    assert!(rows[3].iter().collect::<String>().contains("crumpled"), "{stdout}");
    for row in &rows[1..] {
        assert_eq!(row[column..column + 3].iter().collect::<String>(), "yes", "{stdout}");
    }
    let summary = read_json(&out.join("summary.json"));
    assert_eq!(summary["status"], "complete");
    let states = summary["states"].as_array().unwrap();
    assert_eq!(states.len(), 3);
    for key in [
        "p",
        "q",
        "triple_line",
        "apex_top",
        "apex_bottom",
        "wall_height",
        "regimes",
        "area_fraction",
        "admissible",
        "unstable_modes",
    ] {
        assert!(states[1].get(key).is_some(), "state lacks `{key}`");
    }
    // Both states are stable minima (the stability count is in the
    // reference suite); the table says so.
    assert!(states.iter().all(|s| s["unstable_modes"] == 0), "{states:?}");
    let fractions = &states[1]["area_fraction"]["gamma2"];
    let total: f64 = ["taut", "circumferential_wrinkling", "meridional_wrinkling", "crumpled"]
        .iter()
        .map(|k| fractions[k].as_f64().unwrap())
        .sum();
    assert!((total - 1.0).abs() < 1e-12);
    for file in [
        "reference/nodes.csv",
        "reference/profile.svg",
        "reference/profile.png",
        "v0.8000/nodes.csv",
        "v0.8000/elements.csv",
        "v0.8000/tensions.png",
        "v0.8000/triple_line.svg",
        "v0.8000/triple_line.png",
        "profiles.png",
        "tensions.svg",
    ] {
        assert!(out.join(file).is_file(), "{file} not written");
    }
    assert_eq!(states[1]["files"]["triple_line"], "v0.8000/triple_line.svg");
    let elements = std::fs::read_to_string(out.join("v0.8000/elements.csv")).unwrap();
    assert!(elements.starts_with("curve,s0_mid,lambda_s,lambda_theta,tau_s,tau_theta,regime,contact_pressure\n"));
    assert_eq!(elements.lines().count(), 1 + 2 * 60);
    // Contact is on by default; the summary says so and reports it per state.
    assert_eq!(summary["parameters"]["contact"], true);
    assert!(states[0]["contact"].is_null(), "the reference state has no membrane to press");
    let contact = &states[1]["contact"];
    for key in ["d_hat", "kappa", "active_pairs", "intervals", "max_pressure"] {
        assert!(contact.get(key).is_some(), "contact report lacks `{key}`");
    }
}

#[test]
fn examples_are_valid_configurations() {
    // Every file in examples/ loads (the worked example is also built in).
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples");
    let mut count = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            floatdrop::config::Problem::from_file(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            count += 1;
        }
    }
    assert!(count >= 2);
}

#[test]
fn render_then_extract_a_sequence() {
    let dir = tempdir!();
    let (a, b) = (dir.join("frame_01.png"), dir.join("frame_02.png"));
    for (path, v) in [(&a, "0.84"), (&b, "0.75")] {
        let args =
            ["render", "--out", path.to_str().unwrap(), "--size", "640x512", "--scale", "150", "--volume-ratio", v];
        let (code, _, err) = floatdrop(&args);
        assert_eq!(code, 0, "{err}");
    }
    let truth = read_json(&dir.join("frame_02.json"));
    assert!(truth["truth"]["flat_bottom"].as_f64().unwrap() > 0.0);
    let out = dir.join("out");
    let scale = format!("{}", 1.0 / 150.0);
    let missing = dir.join("frame_03.png");
    let args = [
        "extract",
        a.to_str().unwrap(),
        b.to_str().unwrap(),
        missing.to_str().unwrap(),
        "--scale",
        &scale,
        "--out",
        out.to_str().unwrap(),
    ];
    let (code, stdout, err) = floatdrop(&args);
    assert_eq!(code, 0, "{err}");
    assert!(stdout.contains("3 images: 2 measured, 1 failed"), "{stdout}");
    assert!(err.contains("frame_03.png") && err.contains("cannot read"), "{err}");
    let measures = std::fs::read_to_string(out.join("measures.csv")).unwrap();
    let volume = |line: &str| line.split(',').nth(4).unwrap().parse::<f64>().unwrap();
    let lines: Vec<&str> = measures.lines().collect();
    assert!(
        (volume(lines[1]) - 0.84).abs() < 0.84 * 5e-3 && (volume(lines[2]) - 0.75).abs() < 0.75 * 5e-3,
        "{measures}"
    );
    for f in ["frame_01.png.profile.csv", "frame_02.png.overlay.png", "timeseries.png", "timeseries.svg"] {
        assert!(out.join(f).is_file(), "{f}");
    }
    // Nothing measurable: a clear error and a non-zero exit.
    let (code, _, err) =
        floatdrop(&["extract", missing.to_str().unwrap(), "--scale", "0.01", "--out", out.to_str().unwrap()]);
    assert_ne!(code, 0);
    assert!(err.contains("no image could be measured"), "{err}");
}

/// `floatdrop compare` of `profiles` against the `predicted` run with the
/// fit's `fit_json`, into `out`: compare.csv's rows, split at commas.
fn compare_rows(profiles: &[&Path], fit_json: &Path, predicted: &Path, out: &Path) -> Vec<Vec<String>> {
    let mut args = vec!["compare"];
    args.extend(profiles.iter().map(|p| p.to_str().unwrap()));
    args.extend(["--fit", fit_json.to_str().unwrap(), "--predicted", predicted.to_str().unwrap()]);
    args.extend(["--out", out.to_str().unwrap()]);
    let (code, stdout, err) = floatdrop(&args);
    assert_eq!(code, 0, "{err}");
    println!("{stdout}{err}");
    let csv = std::fs::read_to_string(out.join("compare.csv")).unwrap();
    csv.lines().skip(1).map(|l| l.split(',').map(String::from).collect()).collect()
}

#[test]
fn a_photo_fitted_with_measured_tensions_and_densities_gives_the_tension_in_mn_per_m() {
    // A researcher's input: the tensions, densities and container in SI,
    // and a side view whose scale is known. The drop's volume is the
    // photo's (the configuration's 4 µL is replaced, with a warning), so ℓ
    // and with it Bo, R and h follow from the photo; the fitted
    // drop–oil tension is reported in mN/m and written into fitted.toml's
    // [dimensional] table.
    let dir = tempdir!();
    let truth = measured_config(5.0, 3.42, "[]").replace("elements = 200", "elements = 100");
    let truth = truth.replace("tension_drop_oil = 39.6", "tension_drop_oil = 42.9");
    std::fs::write(dir.join("truth.toml"), &truth).unwrap();
    let start = measured_config(4.0, 3.42, "[]").replace("elements = 200", "elements = 100");
    std::fs::write(dir.join("start.toml"), &start).unwrap();
    let image = dir.join("ref.png");
    let path = |p: &Path| p.to_str().unwrap().to_string();
    let (code, _, err) = floatdrop(&["render", &path(&dir.join("truth.toml")), "--out", &path(&image), "--noise", "2"]);
    assert_eq!(code, 0, "{err}");
    // render's 300 px per ℓ, ℓ = (5 µL)^(1/3) mm: the image's scale, which
    // render records for a [dimensional] input.
    let truth = read_json(&dir.join("ref.json"));
    let mm_per_px = truth["mm_per_px"].as_f64().expect("mm_per_px");
    assert!((mm_per_px - 5f64.cbrt() / 300.0).abs() < 1e-15, "{mm_per_px}");
    // Or a camera's scale given in mm per px: px per ℓ follow.
    let camera = dir.join("camera.png");
    let (code, _, err) =
        floatdrop(&["render", &path(&dir.join("truth.toml")), "--out", &path(&camera), "--mm-per-px", "0.006"]);
    assert_eq!(code, 0, "{err}");
    let side = read_json(&dir.join("camera.json"));
    assert!((side["mm_per_px"].as_f64().unwrap() - 0.006).abs() < 1e-15);
    assert!((side["render"]["scale"].as_f64().unwrap() - 5f64.cbrt() / 0.006).abs() < 1e-9, "{side}");
    let scale = format!("{mm_per_px}");
    let ex = dir.join("ex");
    let (code, _, err) = floatdrop(&["extract", &path(&image), "--scale", &scale, "--out", &path(&ex)]);
    assert_eq!(code, 0, "{err}");
    let (profile, out) = (path(&ex.join("ref.png.profile.csv")), dir.join("fit"));
    let fit_with = |free: &str| {
        floatdrop(&["fit", &profile, "--config", &path(&dir.join("start.toml")), "--free", free, "--out", &path(&out)])
    };
    let (code, stdout, err) = fit_with("tension_drop_oil");
    assert_eq!(code, 0, "{err}");
    println!("{stdout}{err}");
    assert!(err.contains("replaces the configuration's volume = 4 µL"), "{err}");
    let fit = read_json(&out.join("fit.json"));
    let tension = &fit["in_units"][0];
    assert_eq!(tension["name"], "tension_drop_oil");
    let (value, start) = (tension["value"].as_f64().unwrap(), tension["start"].as_f64().unwrap());
    println!("tension_drop_oil = {value} mN/m (truth 42.9, start {start})");
    assert!((value - 42.9).abs() < 0.05 && (start - 39.6).abs() < 1e-12, "{tension}");
    // fitted.toml is the [dimensional] input at the photo's volume, whose
    // non-dimensional values are the fit's.
    let fitted = floatdrop::config::Problem::from_file(&out.join("fitted.toml")).unwrap();
    let d = fitted.dimensional.as_ref().expect("a [dimensional] table");
    assert!((d.volume / 5.0 - 1.0).abs() < 5e-3 && (d.tension_drop_oil - value).abs() < 1e-9, "{d:?}");
    let gamma2 = fit["fit"]["estimates"][0]["value"].as_f64().unwrap();
    assert!((fitted.parameters.gamma2 - gamma2).abs() < 1e-12);
    let ell = fit["fit"]["length_unit_mm"].as_f64().unwrap() * 1e-3;
    let bond = ell * ell * 1900.0 * floatdrop::config::units::GRAVITY / 22e-3;
    assert!((fitted.parameters.bond / bond - 1.0).abs() < 1e-9, "Bo {} against {bond}", fitted.parameters.bond);
    // Its keys are the table's: a non-dimensional one is refused, naming them.
    let (code, _, err) = fit_with("gamma2");
    assert_ne!(code, 0);
    assert!(err.lines().count() == 1 && err.contains("[dimensional]") && err.contains("tension_drop_oil"), "{err}");
}

#[test]
fn render_extract_fit_then_solve_the_fitted_configuration() {
    // SPEC §7's chain through the binary: a side view of the worked
    // example's reference state at γ2 = 1.95, extracted, fitted from the
    // example's γ2 = 1.8; the fitted configuration solves.
    let dir = tempdir!();
    let truth = config(&dir, "truth.toml", &[("gamma2 = 1.8", "gamma2 = 1.95"), ("[0.84, 0.82, 0.75]", "[]")]);
    let later = config(&dir, "later.toml", &[("gamma2 = 1.8", "gamma2 = 1.95"), ("[0.84, 0.82, 0.75]", "[0.84]")]);
    let start = config(&dir, "start.toml", &[("[0.84, 0.82, 0.75]", "[0.9]")]);
    let (image, frame) = (dir.join("ref.png"), dir.join("later.png"));
    for (cfg, img) in [(&truth, &image), (&later, &frame)] {
        let (code, _, err) =
            floatdrop(&["render", cfg.to_str().unwrap(), "--out", img.to_str().unwrap(), "--noise", "2"]);
        assert_eq!(code, 0, "{err}");
    }
    let ex = dir.join("ex");
    let args = [
        "extract",
        image.to_str().unwrap(),
        frame.to_str().unwrap(),
        "--scale",
        "0.004",
        "--out",
        ex.to_str().unwrap(),
    ];
    let (code, _, err) = floatdrop(&args);
    assert_eq!(code, 0, "{err}");
    let profile = ex.join("ref.png.profile.csv");
    let (out, measures) = (dir.join("fit"), ex.join("measures.csv"));
    let args = [
        "fit",
        profile.to_str().unwrap(),
        "--config",
        start.to_str().unwrap(),
        "--free",
        "gamma2",
        "--out",
        out.to_str().unwrap(),
        "--volumes",
        measures.to_str().unwrap(),
    ];
    let (code, stdout, err) = floatdrop(&args);
    assert_eq!(code, 0, "{err}");
    println!("{stdout}");
    let fit = read_json(&out.join("fit.json"));
    let g2 = fit["fit"]["estimates"][0]["value"].as_f64().unwrap();
    assert!((g2 - 1.95).abs() < 2e-3, "fitted γ2 = {g2}");
    // ℓ: 300 px per ℓ (render's default) at 0.004 mm per px.
    assert!((fit["fit"]["length_unit_mm"].as_f64().unwrap() - 1.2).abs() < 5e-3);
    for f in ["fit.svg", "fit.png", "fitted.toml"] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let fitted = floatdrop::config::Problem::from_file(&out.join("fitted.toml")).unwrap();
    assert!((fitted.parameters.gamma2 - g2).abs() < 1e-12);
    // The later frame's measured V/V0 replaces the configuration's [0.9].
    assert_eq!(fitted.volume_ratios.len(), 1, "{:?}", fitted.volume_ratios);
    assert!((fitted.volume_ratios[0] - 0.84).abs() < 5e-3, "{:?}", fitted.volume_ratios);
    assert!(fitted.silhouette_volumes, "a photo's volume is its silhouette's");
    let (code, _, err) =
        floatdrop(&["solve", out.join("fitted.toml").to_str().unwrap(), "--out", dir.join("pred").to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    // The prediction against both frames: sub-pixel where the fitted γ2
    // predicts them, pixels off where the start's γ2 = 1.8 would have.
    let later_profile = ex.join("later.png.profile.csv");
    let compare = |predicted: &Path, name: &str| {
        compare_rows(&[&profile, &later_profile], &out.join("fit.json"), predicted, &dir.join(name))
    };
    let rows = compare(&dir.join("pred"), "cmp");
    let rms_px = |row: &Vec<String>| row[10].parse::<f64>().unwrap();
    let fitted_rms: Vec<f64> = rows.iter().map(rms_px).collect();
    assert!(rows[0][5] == "reference" && rows[1][5].starts_with("v0.84"), "{rows:?}");
    assert!(rows.iter().all(|r| r[1] == "ok" && rms_px(r) < 0.5), "{rows:?}");
    // The oil surface beside each drop, at the outline's offset: where the
    // prediction puts it too (hundreds of points, sub-pixel).
    let surface = |row: &Vec<String>| (row[14].parse::<usize>().unwrap(), row[17].parse::<f64>().unwrap());
    assert!(rows.iter().all(|r| surface(r).0 > 200 && surface(r).1 < 0.5), "{rows:?}");
    assert!(dir.join("cmp/later.png.compare.png").is_file() && dir.join("cmp/compare.png").is_file());
    let wrong = config(&dir, "wrong.toml", &[("[0.84, 0.82, 0.75]", &format!("{:?}", fitted.volume_ratios))]);
    let (code, _, err) = floatdrop(&["solve", wrong.to_str().unwrap(), "--out", dir.join("wrong").to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    let rows = compare(&dir.join("wrong"), "cmp_wrong");
    // Every frame an order of magnitude further from it than from the fitted γ2's.
    assert!(rows.iter().zip(&fitted_rms).all(|(r, f)| r[1] == "ok" && rms_px(r) > 10.0 * f), "{rows:?}");
    // γ2 = 1.8 sits the drop deeper: its surface misses by more than its outline.
    assert!(rows.iter().all(|r| surface(r).1 > 2.0 * rms_px(r)), "{rows:?}");
    // A prediction without the frame's volume: that row says so, the other is compared.
    let (code, _, err) = floatdrop(&["solve", start.to_str().unwrap(), "--out", dir.join("other").to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    let rows = compare(&dir.join("other"), "cmp_other");
    assert_eq!(rows[1][1], "failed", "{rows:?}");
    assert!(rows[1][2].contains("no predicted state whose silhouette is within"), "{rows:?}");
    // Bad input: one line naming the problem.
    for (args, needle) in [
        (vec!["--free", "young"], "`young` is not a fittable key"),
        (vec!["--free", "gamma2", "--config", "/nonexistent.toml"], "/nonexistent.toml"),
    ] {
        let mut all = vec!["fit", profile.to_str().unwrap(), "--out", out.to_str().unwrap()];
        if !args.contains(&"--config") {
            all.extend(["--config", start.to_str().unwrap()]);
        }
        all.extend(args.iter());
        let (code, _, err) = floatdrop(&all);
        assert_ne!(code, 0);
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(err.contains(needle), "{err}");
    }
    let bad = dir.join("bad.csv");
    std::fs::write(&bad, "curve,side,r,z\nexposed,left,0.1\n").unwrap();
    let (code, _, err) =
        floatdrop(&["fit", bad.to_str().unwrap(), "--config", start.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_ne!(code, 0);
    assert!(err.contains("bad.csv") && err.contains("line 2"), "{err}");
}

#[test]
fn a_frame_whose_dimple_the_side_view_hides_is_predicted_by_its_silhouette() {
    // A random scan's reference (γ1 = 2.61, γ2 = 2.50, Bo = 2.31, D = 1.11,
    // θw = 0.38, R = 2, h = 3) whose Ṽ = 0.5 crumples the exposed cap into
    // a dimple below its rim: the photo's volume is the silhouette's, 6 %
    // above the drop's. Through the binary: render both frames, extract,
    // fit γ2 (from 2.55) with the frames' volumes, solve, compare. The
    // deflated frame must be predicted to sub-pixel by the state found at
    // its true Ṽ (the state at the measured one missed it by 2.7 px).
    let dir = tempdir!();
    let body = "gamma1 = 2.6135\nbond = 2.308\ndensity_ratio = 1.112\nwall_angle = 0.381\ncontainer_radius = 2.0\n\
                oil_depth = 3.0\nyoung = 18.0\npoisson = 0.5\nelements = 100\n";
    let truth = dir.join("truth.toml");
    std::fs::write(&truth, format!("gamma2 = 2.4992\nvolume_ratios = [0.5]\n{body}")).unwrap();
    let start = dir.join("start.toml");
    std::fs::write(&start, format!("gamma2 = 2.55\nvolume_ratios = []\n{body}")).unwrap();
    let (image, frame) = (dir.join("ref.png"), dir.join("dimpled.png"));
    for (v, img) in [("1", &image), ("0.5", &frame)] {
        let args = ["render", truth.to_str().unwrap(), "--volume-ratio", v, "--out", img.to_str().unwrap()];
        let (code, _, err) = floatdrop(&[&args[..], &["--noise", "3", "--blur", "1"]].concat());
        assert_eq!(code, 0, "{err}");
    }
    let ex = dir.join("ex");
    let (p0, p1) = (image.to_str().unwrap(), frame.to_str().unwrap());
    let (code, _, err) = floatdrop(&["extract", p0, p1, "--scale", "0.01", "--out", ex.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("flat top's rim"), "the hidden top is warned: {err}");
    let (fit, measures, profile) = (dir.join("fit"), ex.join("measures.csv"), ex.join("ref.png.profile.csv"));
    let args = ["fit", profile.to_str().unwrap(), "--config", start.to_str().unwrap(), "--free", "gamma2"];
    let more = ["--volumes", measures.to_str().unwrap(), "--out", fit.to_str().unwrap()];
    let (code, _, err) = floatdrop(&[&args[..], &more[..]].concat());
    assert_eq!(code, 0, "{err}");
    let pred = dir.join("pred");
    let (code, _, err) =
        floatdrop(&["solve", fit.join("fitted.toml").to_str().unwrap(), "--out", pred.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    let profiles = [ex.join("ref.png.profile.csv"), ex.join("dimpled.png.profile.csv")];
    let rows = compare_rows(&[&profiles[0], &profiles[1]], &fit.join("fit.json"), &pred, &dir.join("cmp"));
    let num = |row: &Vec<String>, k: usize| row[k].parse::<f64>().unwrap();
    let dimpled = &rows[1];
    println!("dimpled frame: measured Ṽ {}, state Ṽ {}, rms {} px", dimpled[3], dimpled[4], dimpled[10]);
    assert!(rows.iter().all(|r| r[1] == "ok" && num(r, 10) < 0.2), "{rows:?}");
    assert!(num(dimpled, 3) > 0.52 && (num(dimpled, 4) - 0.5).abs() < 2e-3, "{dimpled:?}");
}
