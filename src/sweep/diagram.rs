//! Figures of a sweep: the panel grid in the paper's layout (columns and
//! rows the two figure axes; each panel the reference profile in blue and
//! the current one coloured by regime, SPEC §6) and, for two axes, the
//! regime map: one cell per grid point coloured by the dominant relaxed
//! regime of Γ1 and of Γ2 (the relaxed regime with the largest area
//! fraction; taut where the cap has none).
//!
//! Panels of failed points say why (no floating state, stopped, invalid);
//! a stopped point shows its last converged state; states whose curves
//! cross (the paper's model, `contact = false`) are marked NOT ADMISSIBLE,
//! saddles (`unstable_modes` ≥ 1) SADDLE.
//! Grids larger than 10 × 10 draw every k-th value in the panel grid (the
//! regime map has every point).

use super::{PointRecord, Status, SweepError};
use crate::energy::membrane::Regime;
use crate::output::figures::{REFERENCE, View, draw_profiles, regime_colour, render_both};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

use super::spec::Sweep;

/// Most panels drawn along one direction of the grid.
const MAX_PANELS: usize = 10;

/// Short label of a configuration key.
pub fn symbol(key: &str) -> &str {
    match key {
        "bond" => "Bo",
        "gamma1" => "γ1",
        "gamma2" => "γ2",
        "wall_angle" => "θw",
        "density_ratio" => "D",
        "young" => "E",
        "poisson" => "ν",
        "container_radius" => "R",
        "oil_depth" => "h",
        "elements" => "N",
        "dimensional.tension_drop_air" => "γ1",
        "dimensional.tension_drop_oil" => "γ2",
        "dimensional.tension_oil_air" => "γ3",
        "dimensional.density_drop" => "ρd",
        "dimensional.density_oil" => "ρℓ",
        "dimensional.volume" => "V0",
        "dimensional.young" => "E",
        "dimensional.poisson" => "ν",
        "dimensional.container_radius" => "R",
        "dimensional.oil_depth" => "h",
        "dimensional.wall_angle" => "θw",
        other => other,
    }
}

/// The unit of a `[dimensional]` key's values (SPEC §2), "" for the others.
fn unit(key: &str) -> &'static str {
    match key.strip_prefix("dimensional.") {
        Some("tension_drop_air" | "tension_drop_oil" | "tension_oil_air" | "young") => " mN/m",
        Some("density_drop" | "density_oil") => " kg/m³",
        Some("volume") => " µL",
        Some("container_radius" | "oil_depth") => " mm",
        _ => "",
    }
}

/// The factor that draws a point's profile (in units of its ℓ) in the
/// sweep's length unit: ℓ in mm for a sweep of `[dimensional]` inputs,
/// whose points' ℓ differ, else 1.
fn length_scale(rec: &PointRecord) -> f64 {
    rec.row.get("length_scale_mm").and_then(|v| v.as_f64()).unwrap_or(1.0)
}

/// A value for labels: numbers to 4 significant digits, θw also in units
/// of π, a `[dimensional]` key's with its unit.
fn label(key: &str, v: &toml::Value) -> String {
    let x = match v {
        toml::Value::Float(x) => *x,
        toml::Value::Integer(i) => return format!("{i}{}", unit(key)),
        other => return other.to_string(),
    };
    if key == "wall_angle" && x != 0.0 {
        let k = std::f64::consts::PI / x;
        if (k - k.round()).abs() < 1e-9 {
            let k = k.round() as i64;
            return if k < 0 { format!("−π/{}", -k) } else { format!("π/{k}") };
        }
    }
    format!("{}{}", (x * 1e4).round() / 1e4, unit(key)).replace('-', "−")
}

/// Indices of at most `MAX_PANELS` evenly spread values out of `n`.
fn subsample(n: usize) -> Vec<usize> {
    if n <= MAX_PANELS {
        return (0..n).collect();
    }
    (0..MAX_PANELS).map(|i| (i * (n - 1) + (MAX_PANELS - 1) / 2) / (MAX_PANELS - 1)).collect()
}

/// The grid cell (column, row) of each record.
fn cells(sweep: &Sweep, records: &[PointRecord]) -> Vec<(usize, usize, usize)> {
    let col_vals = sweep.values(&sweep.columns);
    let row_vals = sweep.rows.as_deref().map_or(&[][..], |r| sweep.values(r));
    records
        .iter()
        .enumerate()
        .filter_map(|(k, rec)| {
            let find = |key: &str, vals: &[toml::Value]| {
                rec.values.iter().find(|(kk, _)| kk == key).and_then(|(_, v)| vals.iter().position(|w| w == v))
            };
            let c = find(&sweep.columns, col_vals)?;
            let r = match &sweep.rows {
                Some(rk) => find(rk, row_vals)?,
                None => 0,
            };
            Some((c, r, k))
        })
        .collect()
}

/// Draw `diagram.*` and, for two axes, `regime_map.*` into `out`; returns
/// the files written (none for more than two axes).
pub fn draw(sweep: &Sweep, records: &[PointRecord], out: &Path) -> Result<Vec<String>, SweepError> {
    if sweep.axes.len() > 2 {
        return Ok(Vec::new());
    }
    let mut files = Vec::new();
    panel_grid(sweep, records, &out.join("diagram"))?;
    files.extend(["diagram.svg".to_string(), "diagram.png".to_string()]);
    if sweep.rows.is_some() {
        regime_map(sweep, records, &out.join("regime_map"))?;
        files.extend(["regime_map.svg".to_string(), "regime_map.png".to_string()]);
    }
    Ok(files)
}

fn panel_grid(sweep: &Sweep, records: &[PointRecord], base: &Path) -> Result<(), SweepError> {
    let ncol_all = sweep.values(&sweep.columns).len();
    let nrow_all = sweep.rows.as_deref().map_or(1, |r| sweep.values(r).len());
    let (cols, rows) = (subsample(ncol_all), subsample(nrow_all));
    let at = cells(sweep, records);
    // One window for all panels: the drops with their reference shapes and
    // the meniscus near them, equal axes.
    let (mut rmax, mut zlo, mut zhi, mut radius) = (0.0f64, f64::INFINITY, f64::NEG_INFINITY, 0.0f64);
    for rec in records {
        if let Some(p) = &rec.profile {
            let l = length_scale(rec);
            radius = radius.max(p.container_radius * l);
            for c in p.current.curves[..2].iter().chain(&p.reference.curves[..2]) {
                for q in c {
                    rmax = rmax.max(q.r * l);
                    zlo = zlo.min(q.z * l);
                    zhi = zhi.max(q.z * l);
                }
            }
        }
    }
    if rmax == 0.0 {
        (rmax, zlo, zhi, radius) = (1.0, 0.0, 1.0, 3.0);
    }
    let pad = 0.15 * (zhi - zlo).max(rmax);
    let view = View::symmetric((1.4 * rmax).min(radius), (zlo - pad, zhi + pad));
    let pw = if cols.len() > 5 { 300u32 } else { 420 };
    let ph = ((pw - 60) as f64 * (view.z.1 - view.z.0) / (view.r.1 - view.r.0)) as u32 + 80;
    let ph = ph.clamp(200, 600);
    let legend_h = 72u32;
    let size = (pw * cols.len() as u32, ph * rows.len() as u32 + legend_h + 36);
    let title = {
        let mut t = format!("V/V₀ = {}", sweep.target);
        if ncol_all > cols.len() || nrow_all > rows.len() {
            t += &format!(" (panels: {} of {} × {} points)", cols.len() * rows.len(), ncol_all, nrow_all);
        }
        t
    };
    let grid = Grid { sweep, records, at: &at, cols: &cols, rows: &rows, ph, radius, view, title: &title };
    render_both(base, size, |a| draw_grid(a, &grid), |a| draw_grid(a, &grid))?;
    Ok(())
}

/// What the panel grid draws.
struct Grid<'a> {
    sweep: &'a Sweep,
    records: &'a [PointRecord],
    at: &'a [(usize, usize, usize)],
    cols: &'a [usize],
    rows: &'a [usize],
    ph: u32,
    radius: f64,
    view: View,
    title: &'a str,
}

fn draw_grid<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, g: &Grid) -> Result<(), String> {
    let e = |x: &dyn std::fmt::Display| x.to_string();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let (head, rest) = root.split_vertically(36);
    head.draw(&Text::new(g.title.to_string(), (12, 8), ("sans-serif", 20))).map_err(|x| e(&x))?;
    let (grid, legend) = rest.split_vertically(g.ph * g.rows.len() as u32);
    let areas = grid.split_evenly((g.rows.len(), g.cols.len()));
    for (ri, &r) in g.rows.iter().enumerate() {
        for (ci, &c) in g.cols.iter().enumerate() {
            let area = &areas[ri * g.cols.len() + ci];
            let rec = g.at.iter().find(|(cc, rr, _)| *cc == c && *rr == r).map(|(_, _, k)| &g.records[*k]);
            draw_panel(area, g.sweep, rec, c, r, g.radius, g.view)?;
        }
    }
    draw_legend(&legend)
}

fn panel_title(sweep: &Sweep, c: usize, r: usize) -> String {
    let mut t = format!("{} = {}", symbol(&sweep.columns), label(&sweep.columns, &sweep.values(&sweep.columns)[c]));
    if let Some(rk) = &sweep.rows {
        t += &format!(", {} = {}", symbol(rk), label(rk, &sweep.values(rk)[r]));
    }
    t
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    sweep: &Sweep,
    rec: Option<&PointRecord>,
    c: usize,
    r: usize,
    radius: f64,
    view: View,
) -> Result<(), String> {
    let e = |x: &dyn std::fmt::Display| x.to_string();
    let mut title = panel_title(sweep, c, r);
    let Some(rec) = rec else {
        area.fill(&WHITE).map_err(|x| e(&x))?;
        area.draw(&Text::new(title, (10, 8), ("sans-serif", 16))).map_err(|x| e(&x))?;
        area.draw(&Text::new("not computed yet", (10, 40), ("sans-serif", 14))).map_err(|x| e(&x))?;
        return Ok(());
    };
    match (&rec.profile, rec.status) {
        (Some(p), status) => {
            if status == Status::Stopped {
                title += &format!(" — stopped at V/V₀ = {:.3}", p.volume_ratio);
            }
            if !p.admissible {
                title += " — NOT ADMISSIBLE";
            }
            // A saddle is an equilibrium but not a state the quasi-static
            // path can hold: said as plainly as a crossing.
            if let Some(k) = rec.row.get("unstable_modes").and_then(|v| v.as_u64()).filter(|k| *k > 0) {
                title += &format!(" — SADDLE ({k} unstable)");
            }
            // Where the path left its branch (a fold's snap-through, a stall).
            if let Some(jumps) = rec.row.get("snap_throughs").and_then(|v| v.as_str()).filter(|j| !j.is_empty()) {
                for jump in jumps.split(';') {
                    let (cause, at) = jump.split_once(':').unwrap_or(("", jump));
                    let at: f64 = at.parse().unwrap_or(f64::NAN);
                    title += &if cause == crate::solver::continuation::BranchEnd::Fold.name() {
                        format!(" — snapped at V/V₀ = {at:.3}")
                    } else {
                        format!(" — jumped a stall at V/V₀ = {at:.3}")
                    };
                }
            }
            // A [dimensional] sweep's panels in mm: its points' ℓ differ.
            let unit = sweep.is_dimensional().then_some("mm");
            let panel = p.panel().scaled(length_scale(rec));
            draw_profiles(area, &[panel], radius, &title, false, Some(view), unit)?;
        }
        (None, status) => {
            area.fill(&RGBColor(245, 245, 245)).map_err(|x| e(&x))?;
            area.draw(&Text::new(title, (10, 8), ("sans-serif", 16))).map_err(|x| e(&x))?;
            let head = match status {
                Status::NoFloatingState => "no floating state",
                Status::Invalid => "invalid parameters",
                _ => "failed",
            };
            area.draw(&Text::new(head, (10, 40), ("sans-serif", 18))).map_err(|x| e(&x))?;
            let reason = rec.reason.as_deref().unwrap_or("");
            // An invalid point's reason names the file and the point, which
            // the panel's title already says.
            let reason = match status {
                Status::Invalid => reason.split_once("): ").map_or(reason, |(_, rule)| rule),
                _ => reason,
            };
            // As many characters as the panel holds (≈ 6.8 px each at 13 px).
            let width = ((area.dim_in_pixel().0.saturating_sub(20)) as f64 / 6.8) as usize;
            for (k, line) in wrap(reason, width.clamp(24, 80)).iter().take(6).enumerate() {
                area.draw(&Text::new(line.clone(), (10, 70 + 18 * k as i32), ("sans-serif", 13))).map_err(|x| e(&x))?;
            }
        }
    }
    Ok(())
}

fn wrap(text: &str, width: usize) -> Vec<String> {
    let mut lines: Vec<String> = Vec::new();
    let mut line = String::new();
    for word in text.split_whitespace() {
        if !line.is_empty() && line.chars().count() + word.chars().count() + 1 > width {
            lines.push(std::mem::take(&mut line));
        }
        if !line.is_empty() {
            line.push(' ');
        }
        line += word;
    }
    if !line.is_empty() {
        lines.push(line);
    }
    lines
}

fn draw_legend<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>) -> Result<(), String> {
    let e = |x: &dyn std::fmt::Display| x.to_string();
    let width = area.dim_in_pixel().0 as i32;
    let (mut x, mut y) = (12, 16);
    // Entries flow left to right and wrap at the figure's width.
    let mut entry = |mark: &dyn Fn(i32, i32) -> Result<(), String>, text: &str| -> Result<(), String> {
        let w = 30 + 8 * text.chars().count() as i32 + 16;
        if x + w > width && x > 12 {
            (x, y) = (12, y + 24);
        }
        mark(x, y)?;
        area.draw(&Text::new(text.to_string(), (x + 26, y - 8), ("sans-serif", 14))).map_err(|v| e(&v))?;
        x += w;
        Ok(())
    };
    let line = |colour: RGBColor| {
        move |x: i32, y: i32| -> Result<(), String> {
            area.draw(&PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(3))).map_err(|v| v.to_string())
        }
    };
    entry(&line(REFERENCE), "reference")?;
    for r in Regime::ALL {
        entry(&line(regime_colour(r)), &r.name().replace('_', " "))?;
    }
    entry(
        &|x, y| area.draw(&Circle::new((x + 9, y), 4, RGBColor(140, 20, 190).filled())).map_err(|v| v.to_string()),
        "in contact",
    )?;
    entry(
        &|x, y| area.draw(&Cross::new((x + 9, y), 6, RED.stroke_width(2))).map_err(|v| v.to_string()),
        "curves cross",
    )?;
    Ok(())
}

/// The dominant relaxed regime of cap `cap` in a record's row: the relaxed
/// regime with the largest area fraction, taut if the cap has none.
pub fn dominant(rec: &PointRecord, cap: &str) -> Option<Regime> {
    let frac = |r: Regime| rec.row.get(&format!("{cap}_{}_fraction", r.name())).and_then(|v| v.as_f64());
    frac(Regime::Taut)?;
    let best = super::RELAXED
        .iter()
        .map(|&r| (r, frac(r).unwrap_or(0.0)))
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .filter(|(_, f)| *f > 0.0);
    Some(best.map_or(Regime::Taut, |(r, _)| r))
}

fn regime_map(sweep: &Sweep, records: &[PointRecord], base: &Path) -> Result<(), SweepError> {
    let rows_key = sweep.rows.clone().expect("two axes");
    let (cv, rv) = (sweep.values(&sweep.columns).to_vec(), sweep.values(&rows_key).to_vec());
    let at = cells(sweep, records);
    let map = Map { sweep, records, at: &at, cv: &cv, rv: &rv, rows_key: &rows_key };
    render_both(base, (1300, 620), |a| draw_map(a, &map), |a| draw_map(a, &map))?;
    Ok(())
}

/// What the regime map draws.
struct Map<'a> {
    sweep: &'a Sweep,
    records: &'a [PointRecord],
    at: &'a [(usize, usize, usize)],
    cv: &'a [toml::Value],
    rv: &'a [toml::Value],
    rows_key: &'a str,
}

fn draw_map<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, m: &Map) -> Result<(), String> {
    let (sweep, records, at, cv, rv, rows_key) = (m.sweep, m.records, m.at, m.cv, m.rv, m.rows_key);
    let e = |x: &dyn std::fmt::Display| x.to_string();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let (maps, legend) = root.split_vertically(560);
    let halves = maps.split_evenly((1, 2));
    for (k, cap) in ["gamma1", "gamma2"].iter().enumerate() {
        let caption = if k == 0 {
            "Γ1 (drop–air): dominant relaxed regime"
        } else {
            "Γ2 (drop–oil): dominant relaxed regime"
        };
        let (nc, nr) = (cv.len(), rv.len());
        let mut chart = ChartBuilder::on(&halves[k])
            .caption(format!("{caption}, V/V₀ = {}", sweep.target), ("sans-serif", 17))
            .margin(14)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(-0.5..nc as f64 - 0.5, -0.5..nr as f64 - 0.5)
            .map_err(|x| e(&x))?;
        let xl = |x: &f64| {
            let i = x.round();
            if (x - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < nc {
                label(&sweep.columns, &cv[i as usize])
            } else {
                String::new()
            }
        };
        let yl = |y: &f64| {
            let i = y.round();
            if (y - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < nr {
                label(rows_key, &rv[nr - 1 - i as usize])
            } else {
                String::new()
            }
        };
        chart
            .configure_mesh()
            .disable_mesh()
            .x_labels(nc.min(8))
            .y_labels(nr.min(10))
            .x_label_formatter(&xl)
            .y_label_formatter(&yl)
            .x_desc(symbol(&sweep.columns))
            .y_desc(symbol(rows_key))
            .label_style(("sans-serif", 13))
            .draw()
            .map_err(|x| e(&x))?;
        for &(c, r, i) in at {
            let rec = &records[i];
            // Row 0 at the top, as in the panel grid.
            let (x, y) = (c as f64, (nr - 1 - r) as f64);
            let colour = match (rec.status, dominant(rec, cap)) {
                (Status::Complete, Some(reg)) => regime_colour(reg),
                (Status::Stopped, _) => RGBColor(170, 170, 170),
                _ => RGBColor(255, 255, 255),
            };
            chart
                .draw_series([Rectangle::new([(x - 0.5, y - 0.5), (x + 0.5, y + 0.5)], colour.filled())])
                .map_err(|x| e(&x))?;
            let admissible = rec.row.get("admissible").and_then(|v| v.as_bool()).unwrap_or(true);
            if rec.status == Status::Complete && !admissible {
                chart
                    .draw_series([Cross::new((x, y), 4, RGBColor(255, 255, 255).stroke_width(1))])
                    .map_err(|x| e(&x))?;
            }
            if matches!(rec.status, Status::NoFloatingState | Status::Invalid) {
                chart.draw_series([Cross::new((x, y), 4, BLACK.stroke_width(1))]).map_err(|x| e(&x))?;
            }
        }
    }
    let e2 = |x: &dyn std::fmt::Display| x.to_string();
    let mut x = 16;
    let y = 22;
    let mut entry = |colour: RGBColor, text: &str| -> Result<(), String> {
        legend.draw(&Rectangle::new([(x, y - 8), (x + 16, y + 8)], colour.filled())).map_err(|v| e2(&v))?;
        legend.draw(&Rectangle::new([(x, y - 8), (x + 16, y + 8)], BLACK.stroke_width(1))).map_err(|v| e2(&v))?;
        legend.draw(&Text::new(text.to_string(), (x + 22, y - 8), ("sans-serif", 14))).map_err(|v| e2(&v))?;
        x += 22 + 8 * text.chars().count() as i32 + 18;
        Ok(())
    };
    for r in Regime::ALL {
        entry(regime_colour(r), &r.name().replace('_', " "))?;
    }
    entry(RGBColor(170, 170, 170), "path stopped")?;
    entry(RGBColor(255, 255, 255), "× no floating state or invalid parameters")?;
    legend
        .draw(&Text::new(
            "white × on a colour: curves cross (contact = false)".to_string(),
            (16, 40),
            ("sans-serif", 13),
        ))
        .map_err(|v| e2(&v))?;
    Ok(())
}
