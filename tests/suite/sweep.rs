//! `floatdrop sweep` (issue #5): grids, presets, resumption, sharding over
//! separate processes, failed points.

use crate::common::{floatdrop, read_json};
use floatdrop::sweep::spec::{Sweep, paper_c_wall_angles};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

fn tempdir(name: &str) -> crate::common::TempDir {
    crate::common::tempdir(&format!("sweep-{name}"))
}

/// A small sweep (paper-a base at N = 60, the paper's model) over 3 × 2 points.
const SMALL: &str = r#"
target = 0.6
columns = "bond"
rows = "gamma2"

[config]
gamma1 = 2.5
density_ratio = 0.6
wall_angle = -0.12566370614359174
container_radius = 3.0
oil_depth = 2.0
young = 18.0
poisson = 0.5
elements = 60
contact = false

[axes]
bond = [0.5, 1.0, 2.0]
gamma2 = [2.7, 2.5]
"#;

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn run_sweep(file: &Path, out: &Path, extra: &[&str]) -> String {
    let mut args = vec!["sweep", file.to_str().unwrap(), "--out", out.to_str().unwrap()];
    args.extend(extra);
    let (code, stdout, err) = floatdrop(&args);
    assert_eq!(code, 0, "sweep failed: {err}");
    stdout
}

fn table(out: &Path) -> String {
    std::fs::read_to_string(out.join("table.csv")).unwrap()
}

#[test]
fn grid_ranges_presets_and_definition_errors() {
    let dir = Path::new(".");
    // The physics every point shares (bond and gamma2 come from the axes).
    let config = "[config]\ngamma1 = 2.5\ngamma2 = 1.8\ndensity_ratio = 0.6\nwall_angle = 0.0\n\
                  container_radius = 3.0\noil_depth = 2.0\nyoung = 18.0\npoisson = 0.5\n";
    let s = Sweep::from_toml(
        &format!("target = 0.5\n{config}[axes]\nbond = {{ from = 0.5, to = 2.0, count = 4 }}\ngamma2 = [2.5, 1.8]\n"),
        "s.toml",
        dir,
    )
    .unwrap();
    let pts = s.points();
    assert_eq!(pts.len(), 8);
    // Last axis fastest; range ends included.
    assert_eq!(pts[1].values[0].1.as_float(), Some(0.5));
    assert_eq!(pts[1].values[1].1.as_float(), Some(1.8));
    assert_eq!(pts[7].values[0].1.as_float(), Some(2.0));
    assert_eq!((s.columns.as_str(), s.rows.as_deref()), ("bond", Some("gamma2")));
    for (text, names) in [
        ("target = 0.5\n[axes]\nbondd = [1.0]\n", "bondd"),
        ("target = 0.5\n[config]\nvolume_ratios = [0.5]\n[axes]\nbond = [1.0]\n", "volume_ratios"),
        ("target = 0.5\n[config]\nsilhouette_volumes = true\n[axes]\nbond = [1.0]\n", "silhouette_volumes"),
        ("target = 0.5\nrows = \"gamma1\"\n[axes]\nbond = [1.0]\n", "gamma1"),
        ("target = 0.5\n[axes]\nbond = { from = 1.0, to = 2.0, count = 1 }\n", "count"),
        ("target = -1\n[axes]\nbond = [1.0]\n", "target"),
        ("target = 0.5\ncolumns = \"bond\"\nrows = \"bond\"\n[axes]\nbond = [1.0]\n", "columns = rows"),
        // A rule no point satisfies is the file's mistake, named before any work.
        ("target = 0.5\n[axes]\nbond = [1.0, 2.0]\n", "every point is invalid, point 0: missing key `gamma1`"),
        (format!("target = 1.5\n{config}[axes]\nbond = [1.0, 2.0]\n").as_str(), "allow_inflation"),
        (format!("target = 0.5\n{config}elements = 5\n[axes]\nbond = [1.0, 2.0]\n").as_str(), "elements[0] = 5"),
    ] {
        let e = Sweep::from_toml(text, "bad.toml", dir).unwrap_err().to_string();
        assert!(e.contains("bad.toml") && e.contains(names), "{e}");
        assert_eq!(e.lines().count(), 1, "{e}");
    }
    let a = Sweep::preset("paper-a").unwrap();
    let b = Sweep::preset("paper-b").unwrap();
    let c = Sweep::preset("paper-c").unwrap();
    assert_eq!((a.points().len(), b.points().len(), c.points().len()), (9, 9, 12));
    assert_eq!(a.config["density_ratio"].as_float(), Some(0.6));
    assert_eq!(b.config["density_ratio"].as_float(), Some(2.0));
    let angles: Vec<f64> = c.values("wall_angle").iter().map(|v| v.as_float().unwrap()).collect();
    assert_eq!(angles, paper_c_wall_angles());
    assert_eq!(c.target, 0.69);
    assert!(Sweep::preset("paper-d").is_none());
    // A range's values survive the JSON round trip exactly: a rerun of a
    // 40-value range claims its own directory again.
    let dir = tempdir("claim");
    let fine = Sweep::from_toml(
        &format!("target = 0.5\n{config}[axes]\nbond = {{ from = 0.5, to = 2.0, count = 40 }}\n"),
        "f.toml",
        &dir,
    )
    .unwrap();
    fine.claim(&dir).unwrap();
    fine.claim(&dir).unwrap();
    assert_eq!(Sweep::from_claim(&dir).unwrap().axes, fine.axes);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn shards_in_separate_processes_merge_to_the_unsharded_table() {
    let dir = tempdir("shards");
    let file = write(&dir, "small.toml", SMALL);
    let (whole, sharded) = (dir.join("whole"), dir.join("sharded"));
    run_sweep(&file, &whole, &[]);
    // Two shards at once, as a job array would run them, into one directory.
    let spawn = |k: &str| {
        Command::new(env!("CARGO_BIN_EXE_floatdrop"))
            .args(["sweep", file.to_str().unwrap(), "--out", sharded.to_str().unwrap(), "--shard", k, "--jobs", "1"])
            .stdout(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let children = [spawn("1/2"), spawn("2/2")];
    for child in children {
        let out = child.wait_with_output().unwrap();
        assert!(out.status.success());
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(text.contains("3 points in shard"), "{text}");
    }
    assert!(!sharded.join("table.csv").exists(), "a shard must not assemble");
    let (code, _, err) = floatdrop(&["sweep", "--merge", "--out", sharded.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(table(&sharded), table(&whole));
    assert_eq!(table(&whole).lines().count(), 1 + 6);
    for f in ["diagram.svg", "diagram.png", "regime_map.png"] {
        assert!(sharded.join(f).is_file(), "{f}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn reruns_skip_finished_points_resume_a_killed_run_and_refuse_another_sweep() {
    let dir = tempdir("resume");
    let file = write(&dir, "small.toml", SMALL);
    let reference = dir.join("reference");
    run_sweep(&file, &reference, &[]);
    let out = dir.join("out");
    // Kill a run once it has finished a point; the rerun computes only the rest.
    let mut child = Command::new(env!("CARGO_BIN_EXE_floatdrop"))
        .args(["sweep", file.to_str().unwrap(), "--out", out.to_str().unwrap(), "--jobs", "1"])
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let points = out.join("points");
    let count = || {
        std::fs::read_dir(&points)
            .map(|d| d.filter(|e| e.as_ref().unwrap().path().extension().is_some_and(|x| x == "json")).count())
            .unwrap_or(0)
    };
    while count() == 0 {
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    let _ = child.kill();
    child.wait().unwrap();
    let done = count();
    let text = run_sweep(&file, &out, &[]);
    assert!(
        text.contains(&format!("{} computed", 6 - done)) && text.contains(&format!("{done} already done")),
        "{text}"
    );
    assert_eq!(table(&out), table(&reference));
    // A second rerun does nothing.
    let text = run_sweep(&file, &out, &[]);
    assert!(text.contains("0 computed") && text.contains("6 already done"), "{text}");
    // A changed definition in the same directory is refused, naming what differs.
    let changed = write(&dir, "changed.toml", &SMALL.replace("target = 0.6", "target = 0.5"));
    let (code, _, err) = floatdrop(&["sweep", changed.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_ne!(code, 0);
    assert!(err.contains("sweep.json") && err.contains("target") && err.lines().count() == 1, "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn failed_points_are_recorded_with_their_reason_and_the_sweep_goes_on() {
    let dir = tempdir("failed");
    // D = 2 at Bo = 2 sinks (Bo* ≈ 0.6); γ2 = 4 violates Neumann's rule (γ2 < γ1 + 1).
    let text = SMALL
        .replace("density_ratio = 0.6\n", "")
        .replace("bond = [0.5, 1.0, 2.0]\ngamma2 = [2.7, 2.5]", "density_ratio = [0.6, 2.0]\ngamma2 = [1.8, 4.0]")
        .replace("columns = \"bond\"\nrows = \"gamma2\"", "columns = \"density_ratio\"\nrows = \"gamma2\"")
        .replace("[config]\n", "[config]\nbond = 2.0\n");
    let file = write(&dir, "failing.toml", &text);
    let out = dir.join("out");
    run_sweep(&file, &out, &[]);
    let t = table(&out);
    let rows: Vec<&str> = t.lines().skip(1).collect();
    assert_eq!(rows.len(), 4);
    let status = |i: usize| rows[i].split(',').nth(3).unwrap().to_string();
    assert_eq!(status(0), "complete");
    assert_eq!(status(1), "invalid");
    assert_eq!(status(2), "no_floating_state");
    assert_eq!(status(3), "invalid");
    assert!(rows[2].contains("Bo*"), "{}", rows[2]);
    assert!(rows[1].contains("gamma2"), "{}", rows[1]);
    assert!(out.join("diagram.png").is_file() && out.join("regime_map.png").is_file());
    // The invalid panel shows its rule whole (wrapped to the panel's width),
    // without the file and point its title already names.
    let svg = std::fs::read_to_string(out.join("diagram.svg")).unwrap();
    let record = read_json(&out.join("points/00001.json"));
    let reason = record["reason"].as_str().unwrap();
    let (prefix, rule) = reason.split_once("): ").expect("a reason naming its point");
    let last = rule.split_whitespace().last().unwrap();
    assert!(prefix.contains("point 1 (") && !svg.contains("point 1 ("), "{reason}");
    assert!(svg.contains(last), "{reason}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_sweep_of_measured_inputs_tabulates_every_point_in_its_own_units() {
    // Over the drop volume every point has its own length scale ℓ = V0^(1/3),
    // so its non-dimensional p, q and triple line are in different units:
    // the table adds ℓ, Bo and the pressures (Pa) and triple line (mm).
    let dir = tempdir("dimensional");
    let text = "target = 0.7\n[config]\nelements = 40\n[config.dimensional]\ntension_drop_air = 55\n\
                tension_drop_oil = 32\ntension_oil_air = 30\nyoung = 500\npoisson = 0.5\ndensity_drop = 1000\n\
                density_oil = 900\nvolume = 5\ncontainer_radius = 10\noil_depth = 4\nwall_angle = -0.1\n\
                [axes]\n\"dimensional.volume\" = [2, 10]\n\"dimensional.density_drop\" = [1000, 3000]\n";
    let out = dir.join("out");
    run_sweep(&write(&dir, "measured.toml", text), &out, &[]);
    let t = table(&out);
    let header: Vec<&str> = t.lines().next().unwrap().split(',').collect();
    let rows: Vec<Vec<&str>> = t.lines().skip(1).map(|l| l.split(',').collect()).collect();
    let cell = |row: &[&str], key: &str| -> f64 {
        let k = header.iter().position(|h| *h == key).unwrap_or_else(|| panic!("no column {key}: {header:?}"));
        row[k].parse().unwrap_or_else(|_| panic!("{key} = {:?}", row[k]))
    };
    assert_eq!(rows.len(), 4);
    for row in &rows {
        let volume = cell(row, "dimensional.volume");
        assert!((cell(row, "length_scale_mm") - volume.cbrt()).abs() < 1e-9, "10 decimals in the table");
        let status = row[header.iter().position(|h| *h == "status").unwrap()];
        if cell(row, "dimensional.density_drop") == 3000.0 {
            // The heavy drop sinks; its reason names the scales of its Bo*.
            assert_eq!(status, "no_floating_state");
            let scale = format!("ℓ = V0^(1/3) = {:.4} mm", volume.cbrt());
            assert!(row.join(",").contains(&scale), "{row:?}");
            continue;
        }
        assert_eq!(status, "complete");
        // Vertical force balance in SI at each point's own scale: the floor's
        // pressure carries the liquids' weight less the wall's pull,
        // q πR² = g (ρ_ℓ V_ℓ + ρ_d Ṽ V0) − 2πR γ3 sin θw (R = 10 mm, h = 4 mm).
        let (radius, area) = (10e-3, std::f64::consts::PI * 1e-4);
        let weight = floatdrop::config::units::GRAVITY * (900.0 * area * 4e-3 + 1000.0 * 0.7 * volume * 1e-9);
        let pull = 2.0 * std::f64::consts::PI * radius * 30e-3 * (-0.1f64).sin();
        let imbalance = (cell(row, "q_pa") * area - (weight - pull)) / weight;
        println!(
            "V0 = {volume} µL: q = {} Pa (q = {} in γ3/ℓ), imbalance {imbalance:.1e}",
            cell(row, "q_pa"),
            cell(row, "q")
        );
        assert!(imbalance.abs() < 1e-6, "{row:?}");
        assert!((cell(row, "triple_r_mm") - cell(row, "triple_r") * volume.cbrt()).abs() < 1e-9);
    }
    // The non-dimensional q of the two volumes differ by ≈ 70 %, the floor's
    // pressure in Pa by ≈ 0.5 % (the drop's weight).
    let (small, large) = (&rows[0], &rows[2]);
    assert!(
        cell(large, "q") / cell(small, "q") > 1.5 && (cell(large, "q_pa") / cell(small, "q_pa") - 1.0).abs() < 0.01
    );
    // Each point's record has its parameters, as summary.json's: the
    // non-dimensional set of its scale and the input with its scales.
    let record = read_json(&out.join("points/00000.json"));
    let parameters = &record["parameters"];
    assert_eq!(parameters["dimensional"]["volume"], 2.0, "{parameters}");
    assert!((parameters["bond"].as_f64().unwrap() - cell(&rows[0], "bond_number")).abs() < 1e-9, "{parameters}");
    // The diagram names the values in their units and draws every panel in
    // mm (the points' ℓ differ; in units of ℓ a 2 and a 10 µL drop look alike).
    let diagram = std::fs::read_to_string(out.join("diagram.svg")).unwrap();
    assert!(diagram.contains("V0 = 2 µL, ρd = 1000 kg/m³") && diagram.contains("r (mm)"));
    // A non-dimensional sweep has none of these columns.
    assert!(!floatdrop::sweep::table_columns(false).iter().any(|c| c.ends_with("_pa") || c.ends_with("_mm")));
}

#[test]
fn a_point_whose_path_snaps_through_a_fold_says_so_in_the_table() {
    // The soft-film set of the CLI's snap-through test, straight to
    // Ṽ = 0.4 (its branch then turns back near Ṽ = 0.57: where a contact
    // path's branch turns depends on its steps), with and without
    // `snap_through`: the first completes and its row names the fold, the
    // second stops there and says why.
    let dir = tempdir("snap");
    let text = "target = 0.4\ncolumns = \"solver.snap_through\"\nrows = \"young\"\n[config]\n\
                gamma1 = 1.3564\ngamma2 = 2.2668\nbond = 2.2765\ndensity_ratio = 1.2635\nwall_angle = 0.3316\n\
                container_radius = 3.8581\noil_depth = 1.825\npoisson = 0.776\nelements = 200\n\
                [axes]\n\"solver.snap_through\" = [true, false]\nyoung = [11.166]\n";
    let file = write(&dir, "snap.toml", text);
    let out = dir.join("out");
    run_sweep(&file, &out, &[]);
    let table = table(&out);
    let mut lines = table.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap_or_else(|| panic!("no {name} column"));
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    let (status, jumps) = (col("status"), col("snap_throughs"));
    assert_eq!(rows[0][status], "complete", "{table}");
    let fold: f64 =
        rows[0][jumps].strip_prefix("fold:").unwrap_or_else(|| panic!("{}", rows[0][jumps])).parse().unwrap();
    assert!((0.4..0.7).contains(&fold), "fold at Ṽ = {fold}");
    // The full mesh's path with contact passed it (the two-level path
    // failed at the stop and the full mesh's took over).
    assert_eq!(rows[0][col("path")], "200/200/200 contact", "{table}");
    assert_eq!(rows[1][status], "stopped", "{table}");
    assert_eq!(rows[1][jumps], "");
    assert!(table.lines().nth(2).unwrap().contains("folds back at the drop volume"), "{table}");
}
