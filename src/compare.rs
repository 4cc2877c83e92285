//! Measured against predicted shapes: the validation step after a fit
//! (SPEC §7, "the fitted parameters then predict the deflated shapes at
//! the measured volumes with no further tuning").
//!
//! Each extracted profile (mm, z up from its cut line) is matched to the
//! predicted state of the same volume, Ṽ = V/ℓ³ with V the profile's
//! volume of revolution ([`Profile::volume`], as the fit reads ℓ) and ℓ
//! the fit's length unit, the state whose side view's volume V_sil/V0 is
//! nearest, within [`VOLUME_MATCH`] (a photo's volume is its
//! silhouette's). The state's caps are put in the profile's frame, r ↦ ℓ r
//! and z ↦ ℓ (z − z_T) (z_T the triple line), and the misfit is the signed
//! distance d_i of each outline point to the state's side-view outline
//! ([`crate::geometry::silhouette_outline`]: the caps, with a lid over a
//! dimple the side view cannot see) after the one
//! vertical offset δ that minimises Σ d_i(δ)², as the fit has one for the
//! reference: rms and largest |d_i| in mm and in pixels. The oil-surface
//! points beside the drop (the profile's `meniscus` curve, where the frame
//! shows the surface) are compared at that δ, not fitted with it: each
//! point's height above the surface a level line of sight at its r sees
//! on the state's Γ3, e_j = z_j − (ℓ z̄3(r_j/ℓ) + δ) with z̄3(r) =
//! max_{r′ ≥ r} z3(r′) ([`visible_meniscus_height`]). The surface carries
//! what the outline barely does — θw and the triple line's height in the
//! interface — so a prediction can match the drop and miss the surface.

use crate::geometry::Point;
use crate::output::{OutputError, write_file};
use crate::sideview::Profile;
use crate::sideview::render::visible_meniscus_height;
use std::path::{Path, PathBuf};

/// Largest |Ṽ_profile − Ṽ_state| of a match (the profile's volume is the
/// measures' one, from which `fit --volumes` took Ṽ; a profile without
/// it, by frusta through its points, is off by up to ≈ 0.5 %).
pub const VOLUME_MATCH: f64 = 2e-3;

/// A predicted state read back from a `solve` directory.
#[derive(Clone, Debug)]
pub struct PredictedState {
    /// Ṽ.
    pub volume_ratio: f64,
    /// V_sil/V0 of its side view (summary.json's `silhouette_volume`;
    /// Ṽ where a run has none): what a photo's volume measures.
    pub silhouette_volume_ratio: f64,
    /// Its directory, relative to the run's.
    pub dir: String,
    /// Γ1 and Γ2, axis → triple line, with the triple line at z = 0.
    pub caps: [Vec<Point>; 2],
    /// Γ3, wall → triple line, in the same frame (empty where the nodes
    /// file has none).
    pub meniscus: Vec<Point>,
}

/// The states of a `solve` directory (its `summary.json` and nodes files).
pub fn predicted_states(dir: &Path) -> Result<Vec<PredictedState>, String> {
    let path = dir.join("summary.json");
    let name = path.display();
    let text = std::fs::read_to_string(&path).map_err(|e| format!("{name}: cannot read: {e}"))?;
    let summary: serde_json::Value = serde_json::from_str(&text).map_err(|e| format!("{name}: not JSON: {e}"))?;
    let states = summary["states"].as_array().ok_or_else(|| format!("{name}: no `states`"))?;
    let mut out = Vec::new();
    for s in states {
        let (Some(v), Some(nodes)) = (s["volume_ratio"].as_f64(), s["files"]["nodes"].as_str()) else {
            return Err(format!("{name}: a state without volume_ratio or files.nodes"));
        };
        let file = dir.join(nodes);
        let text = std::fs::read_to_string(&file).map_err(|e| format!("{}: cannot read: {e}", file.display()))?;
        let mut caps = [Vec::new(), Vec::new(), Vec::new()];
        for (k, line) in text.lines().enumerate().skip(1) {
            let f: Vec<&str> = line.split(',').collect();
            let cap = match f.first() {
                Some(&"gamma1") => 0,
                Some(&"gamma2") => 1,
                Some(&"gamma3") => 2,
                _ => continue,
            };
            let num = |i: usize| f.get(i).and_then(|x| x.parse::<f64>().ok());
            let (Some(r), Some(z)) = (num(2), num(3)) else {
                return Err(format!("{}: line {}: r, z are not numbers", file.display(), k + 1));
            };
            caps[cap].push(Point::new(r, z));
        }
        let Some(triple) = caps[0].last().copied() else {
            return Err(format!("{}: no gamma1 nodes", file.display()));
        };
        if caps[1].len() < 2 {
            return Err(format!("{}: no gamma2 nodes", file.display()));
        }
        let [exposed, submerged, meniscus] = caps.map(|c| c.iter().map(|q| Point::new(q.r, q.z - triple.z)).collect());
        out.push(PredictedState {
            volume_ratio: v,
            silhouette_volume_ratio: s["silhouette_volume"].as_f64().unwrap_or(v),
            dir: nodes.rsplit_once('/').map_or("", |x| x.0).into(),
            caps: [exposed, submerged],
            meniscus,
        });
    }
    Ok(out)
}

/// One profile against its predicted state.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Comparison {
    /// The profile file.
    pub profile: PathBuf,
    /// Ṽ of the profile.
    pub volume_ratio: f64,
    /// Ṽ of the matched state.
    pub state_volume_ratio: f64,
    /// V_sil/V0 of the matched state, the volume matched to the profile's.
    pub state_silhouette_volume_ratio: f64,
    /// The matched state's directory.
    pub state: String,
    /// Outline points compared.
    pub points: usize,
    /// The vertical offset δ, mm (profile z = state z + δ).
    pub offset_mm: f64,
    /// Root-mean-square distance, mm.
    pub rms_mm: f64,
    /// Largest distance, mm.
    pub max_mm: f64,
    /// Root-mean-square distance of the points on Γ1 (above the cut) and
    /// on Γ2 (below), mm: which cap the prediction misses (after the one
    /// offset fitted to all points, which passes a part of one cap's misfit
    /// to the other).
    pub rms_caps_mm: [f64; 2],
    /// The profile's scale, mm per px, when its header gives it.
    pub mm_per_px: Option<f64>,
    /// Oil-surface points compared (0 where the profile has none or the
    /// state no Γ3).
    pub meniscus_points: usize,
    /// Root-mean-square and largest height of the surface points above the
    /// predicted visible surface at δ, mm (0 without points).
    pub meniscus_rms_mm: f64,
    /// See `meniscus_rms_mm`.
    pub meniscus_max_mm: f64,
}

/// The predicted caps in mm in the profile's frame, lowered by `offset`.
fn caps_mm(state: &PredictedState, ell: f64, offset: f64) -> [Vec<Point>; 2] {
    state.caps.clone().map(|c| c.iter().map(|q| Point::new(ell * q.r, ell * q.z + offset)).collect())
}

/// The visible surface of `state` in mm in the profile's frame at the radii
/// of the profile's surface points (sorted, for the figure; lowered by
/// `offset` as the caps are).
fn surface_mm(state: &PredictedState, profile: &Profile, ell: f64, offset: f64) -> Vec<Point> {
    if state.meniscus.len() < 2 {
        return Vec::new();
    }
    let visible = crate::fit::visible_surface(&state.meniscus, profile, ell);
    visible.iter().map(|q| Point::new(ell * q.r, ell * q.z + offset)).collect()
}

/// Heights of the profile's surface points above the visible surface of
/// `state` lowered by `offset` (mm; empty without Γ3).
fn surface_heights(profile: &Profile, state: &PredictedState, ell: f64, offset: f64) -> Vec<f64> {
    if state.meniscus.len() < 2 {
        return Vec::new();
    }
    let seen = |r: f64| ell * visible_meniscus_height(&state.meniscus, r.abs() / ell) + offset;
    profile.meniscus.iter().map(|p| p.z - seen(p.r)).collect()
}

/// Signed distances of the profile's points to `outline`, the predicted
/// state's side view in mm ([`crate::fit::outline_distance`]).
fn distances(profile: &Profile, outline: &[Point]) -> Vec<f64> {
    profile.points.iter().map(|p| crate::fit::outline_distance(outline, Point::new(p.r.abs(), p.z))).collect()
}

/// Compare the profile CSV at `profile_path` with the state of `states`
/// at its volume, ℓ = `ell_mm`; also the profile and the matched state.
pub fn compare<'a>(
    profile_path: &Path,
    ell_mm: f64,
    states: &'a [PredictedState],
) -> Result<(Comparison, Profile, &'a PredictedState), String> {
    let name = profile_path.display();
    let text = std::fs::read_to_string(profile_path).map_err(|e| format!("{name}: cannot read: {e}"))?;
    let profile = Profile::parse(&text, &name.to_string())?;
    let (c, state) = compare_profile(&profile, profile_path, mm_per_px(&text), ell_mm, states)?;
    Ok((c, profile, state))
}

/// [`compare`] of a parsed profile (`profile_path` names it; its scale
/// `mm_per_px` when known): δ by Newton's method on Σ d_i(δ)² (central
/// differences in δ; d_i is piecewise smooth in it).
pub fn compare_profile<'a>(
    profile: &Profile,
    profile_path: &Path,
    mm_per_px: Option<f64>,
    ell_mm: f64,
    states: &'a [PredictedState],
) -> Result<(Comparison, &'a PredictedState), String> {
    let v = profile.volume() / ell_mm.powi(3);
    let state = states
        .iter()
        .min_by(|a, b| (a.silhouette_volume_ratio - v).abs().total_cmp(&(b.silhouette_volume_ratio - v).abs()))
        .filter(|s| (s.silhouette_volume_ratio - v).abs() <= VOLUME_MATCH)
        .ok_or_else(|| {
            let have: Vec<String> = states.iter().map(|s| format!("{:.4}", s.silhouette_volume_ratio)).collect();
            format!(
                "{}: Ṽ = {v:.4}: no predicted state whose silhouette is within {VOLUME_MATCH} (the run's \
                 silhouettes have {}; `silhouette_volumes = true` solves for them)",
                profile_path.display(),
                have.join(", ")
            )
        })?;
    let outline = crate::geometry::silhouette_outline(&caps_mm(state, ell_mm, 0.0));
    let lifted = |delta: f64| -> Vec<Point> { outline.iter().map(|q| Point::new(q.r, q.z + delta)).collect() };
    let cost = |delta: f64| distances(profile, &lifted(delta)).iter().map(|d| d * d).sum::<f64>();
    let delta = best_offset(profile, &outline, cost);
    let d = distances(profile, &lifted(delta));
    let n = d.len();
    let e = surface_heights(profile, state, ell_mm, delta);
    let comparison = Comparison {
        profile: profile_path.to_path_buf(),
        volume_ratio: v,
        state_volume_ratio: state.volume_ratio,
        state_silhouette_volume_ratio: state.silhouette_volume_ratio,
        state: state.dir.clone(),
        points: n,
        offset_mm: delta,
        rms_mm: (d.iter().map(|x| x * x).sum::<f64>() / n as f64).sqrt(),
        max_mm: d.iter().fold(0.0, |m: f64, x| m.max(x.abs())),
        rms_caps_mm: ["exposed", "submerged"].map(|cap| {
            let on: Vec<f64> = profile.points.iter().zip(&d).filter(|(p, _)| p.curve == cap).map(|(_, x)| *x).collect();
            (on.iter().map(|x| x * x).sum::<f64>() / on.len().max(1) as f64).sqrt()
        }),
        mm_per_px,
        meniscus_points: e.len(),
        meniscus_rms_mm: (e.iter().map(|x| x * x).sum::<f64>() / e.len().max(1) as f64).sqrt(),
        meniscus_max_mm: e.iter().fold(0.0, |m: f64, x| m.max(x.abs())),
    };
    Ok((comparison, state))
}

/// The vertical offset δ (mm) minimising `cost`, the profile's squared
/// distances to the predicted `outline` lifted by δ. The cut line a
/// profile's z starts from need not be the state's triple line (a flat top
/// flush with the oil surface, a misplaced corner: 0.65 mm off in a scan
/// frame), and the cost has kinks wherever a point's nearest segment
/// changes, so a Newton iteration from δ = 0 ended in another local
/// minimum after a 1e-10 change of the state (66 px rms against 0.07).
/// Started from the best of δ = 0 and the offsets that put the profile's
/// top or bottom on the state's, a golden-section search within 5 % of the
/// profile's height of it, to 1e-12 of that height, and Newton's polish.
fn best_offset(profile: &Profile, outline: &[Point], cost: impl Fn(f64) -> f64) -> f64 {
    let range = |z: &mut dyn Iterator<Item = f64>| {
        z.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), z| (lo.min(z), hi.max(z)))
    };
    let (plo, phi) = range(&mut profile.points.iter().map(|p| p.z));
    let (slo, shi) = range(&mut outline.iter().map(|q| q.z));
    let start = [0.0, plo - slo, phi - shi]
        .into_iter()
        .filter(|d| d.is_finite())
        .map(|d| (d, cost(d)))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map_or(0.0, |(d, _)| d);
    let width = 0.05 * (phi - plo);
    if width.is_nan() || width <= 0.0 {
        return start;
    }
    let golden = (5f64.sqrt() - 1.0) / 2.0;
    let (mut a, mut b) = (start - width, start + width);
    let (mut c, mut d) = (b - golden * (b - a), a + golden * (b - a));
    let (mut fc, mut fd) = (cost(c), cost(d));
    while b - a > 1e-12 * (phi - plo) {
        if fc <= fd {
            (b, d, fd) = (d, c, fc);
            c = b - golden * (b - a);
            fc = cost(c);
        } else {
            (a, c, fc) = (c, d, fd);
            d = a + golden * (b - a);
            fd = cost(d);
        }
    }
    // Newton's polish on the bracket's middle (central differences), kept
    // while it lowers the cost: the golden section ends at the cost's
    // round-off in δ, the square root of the misfit's.
    let (mut x, mut fx) = (0.5 * (a + b), cost(0.5 * (a + b)));
    let h = 1e-6 * (phi - plo);
    for _ in 0..3 {
        let (fm, fp) = (cost(x - h), cost(x + h));
        let curvature = (fp - 2.0 * fx + fm) / (h * h);
        if curvature.is_nan() || curvature <= 0.0 {
            break;
        }
        let trial = x - (fp - fm) / (2.0 * h) / curvature;
        let ft = cost(trial);
        if ft.is_nan() || ft >= fx {
            break;
        }
        (x, fx) = (trial, ft);
    }
    x
}

/// `scale_mm_per_px=` from an extracted profile's header.
fn mm_per_px(text: &str) -> Option<f64> {
    crate::sideview::header_value(text, "scale_mm_per_px")?.parse().ok()
}

/// Compare every profile, writing `DIR/compare.csv` (one row per profile;
/// a profile without a state at its volume is a row with its reason), per
/// profile `DIR/<name>.compare.svg/png` (the profile under the state) and
/// `DIR/compare.svg/png` (the distances against V/V0).
pub fn compare_all(
    profiles: &[PathBuf],
    ell_mm: f64,
    states: &[PredictedState],
    out: &Path,
) -> Result<Vec<Result<Comparison, String>>, OutputError> {
    let mut rows = Vec::new();
    let mut csv = String::from(
        "profile,status,error,volume_ratio,state_volume_ratio,state,points,offset_mm,rms_mm,max_mm,rms_px,max_px,rms_exposed_mm,rms_submerged_mm,\
         meniscus_points,meniscus_rms_mm,meniscus_max_mm,meniscus_rms_px,state_silhouette_volume_ratio\n",
    );
    for path in profiles {
        let name = path.display().to_string();
        match compare(path, ell_mm, states) {
            Ok((c, profile, state)) => {
                let stem = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
                let stem = stem.trim_end_matches(".csv").trim_end_matches(".profile");
                let seen = if crate::geometry::side_view_hides(c.state_volume_ratio, c.state_silhouette_volume_ratio) {
                    format!(" (its side view's {:.4})", c.state_silhouette_volume_ratio)
                } else {
                    String::new()
                };
                let title = format!(
                    "{stem}: V/V0 = {:.4} against the state at {:.4}{seen}; rms {:.2e} mm",
                    c.volume_ratio, c.state_volume_ratio, c.rms_mm
                );
                crate::output::figures::profile_overlay(
                    &out.join(format!("{stem}.compare")),
                    &title,
                    &profile,
                    &caps_mm(state, ell_mm, c.offset_mm),
                    &surface_mm(state, &profile, ell_mm, c.offset_mm),
                    "predicted state",
                )?;
                let px = |mm: f64| c.mm_per_px.map_or(String::new(), |s| format!("{:.3}", mm / s));
                csv += &format!(
                    "{name},ok,,{:.6},{:.4},{},{},{:.6e},{:.6e},{:.6e},{},{},{:.6e},{:.6e},{},{:.6e},{:.6e},{},{:.6}\n",
                    c.volume_ratio,
                    c.state_volume_ratio,
                    c.state,
                    c.points,
                    c.offset_mm,
                    c.rms_mm,
                    c.max_mm,
                    px(c.rms_mm),
                    px(c.max_mm),
                    c.rms_caps_mm[0],
                    c.rms_caps_mm[1],
                    c.meniscus_points,
                    c.meniscus_rms_mm,
                    c.meniscus_max_mm,
                    if c.meniscus_points > 0 { px(c.meniscus_rms_mm) } else { String::new() },
                    c.state_silhouette_volume_ratio
                );
                rows.push(Ok(c));
            }
            Err(e) => {
                csv += &format!("{name},failed,\"{}\",,,,,,,,,,,,,,,,\n", e.replace('"', "'"));
                rows.push(Err(e));
            }
        }
    }
    write_file(&out.join("compare.csv"), csv.as_bytes())?;
    let done: Vec<&Comparison> = rows.iter().filter_map(|r| r.as_ref().ok()).collect();
    if !done.is_empty() {
        summary_figure(&out.join("compare"), &done)?;
    }
    Ok(rows)
}

/// `base.svg/png`: rms and largest distance against V/V0 (px where every
/// profile gives its scale, else mm).
fn summary_figure(base: &Path, rows: &[&Comparison]) -> Result<(), OutputError> {
    let px = rows.iter().all(|c| c.mm_per_px.is_some());
    let unit = |c: &Comparison, mm: f64| if px { mm / c.mm_per_px.unwrap_or(1.0) } else { mm };
    let mut pts: Vec<[f64; 4]> = rows
        .iter()
        .map(|c| {
            let surface = if c.meniscus_points > 0 { unit(c, c.meniscus_rms_mm) } else { f64::NAN };
            [c.volume_ratio, unit(c, c.rms_mm), unit(c, c.max_mm), surface]
        })
        .collect();
    pts.sort_by(|a, b| b[0].total_cmp(&a[0]));
    let label = if px { "distance to the prediction (px)" } else { "distance to the prediction (mm)" };
    crate::output::figures::render_both(
        base,
        (900, 520),
        |a| draw_summary(a, &pts, label),
        |a| draw_summary(a, &pts, label),
    )
}

fn draw_summary<DB: plotters::prelude::DrawingBackend>(
    area: &plotters::prelude::DrawingArea<DB, plotters::coord::Shift>,
    pts: &[[f64; 4]],
    label: &str,
) -> Result<(), String> {
    use plotters::prelude::*;
    let e = |x: &dyn std::fmt::Display| x.to_string();
    area.fill(&WHITE).map_err(|x| e(&x))?;
    let (v0, v1) = (pts[pts.len() - 1][0], pts[0][0]);
    let pad = 0.05 * (v1 - v0).max(0.02);
    // f64::max passes over the NaN of frames without surface points.
    let ymax = pts.iter().map(|p| p[2].max(p[3])).fold(0.0, f64::max) * 1.15 + 1e-12;
    let mut chart = ChartBuilder::on(area)
        .caption(label, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(60)
        .build_cartesian_2d((v1 + pad)..(v0 - pad), 0.0..ymax)
        .map_err(|x| e(&x))?;
    chart.configure_mesh().x_desc("V/V0").label_style(("sans-serif", 13)).draw().map_err(|x| e(&x))?;
    for (name, colour, k) in [
        ("outline rms", RGBColor(31, 119, 180), 1),
        ("outline largest", RGBColor(215, 25, 28), 2),
        ("oil surface rms", RGBColor(0, 170, 190), 3),
    ] {
        let line: Vec<(f64, f64)> = pts.iter().filter(|p| p[k].is_finite()).map(|p| (p[0], p[k])).collect();
        if line.is_empty() {
            continue;
        }
        chart
            .draw_series(LineSeries::new(line.clone(), colour.stroke_width(2)))
            .map_err(|x| e(&x))?
            .label(name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2)));
        chart.draw_series(line.iter().map(|p| Circle::new(*p, 3, colour.filled()))).map_err(|x| e(&x))?;
    }
    crate::output::figures::draw_legend(&mut chart, 13, None)?;
    Ok(())
}

/// ℓ in mm from a fit's `fit.json`.
pub fn length_unit_from_fit(path: &Path) -> Result<f64, String> {
    let name = path.display();
    let text = std::fs::read_to_string(path).map_err(|e| format!("{name}: cannot read: {e}"))?;
    let json: serde_json::Value = serde_json::from_str(&text).map_err(|e| format!("{name}: not JSON: {e}"))?;
    json["fit"]["length_unit_mm"]
        .as_f64()
        .filter(|l| *l > 0.0)
        .ok_or_else(|| format!("{name}: no fit.length_unit_mm (not a floatdrop fit.json)"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sideview::ProfilePoint;

    /// A lens of two spherical caps (unit triple radius; apex heights 0.4
    /// above, 0.7 below), axis → triple line, triple line at z = 0.
    fn lens() -> PredictedState {
        let cap = |h: f64, sign: f64| -> Vec<Point> {
            let rho = (1.0 + h * h) / (2.0 * h);
            (0..=60)
                .map(|k| {
                    let r = k as f64 / 60.0;
                    Point::new(r, sign * (h - rho + (rho * rho - r * r).sqrt()))
                })
                .collect()
        };
        PredictedState {
            volume_ratio: 0.0,
            silhouette_volume_ratio: 0.0,
            dir: "v".into(),
            caps: [cap(0.4, 1.0), cap(0.7, -1.0)],
            meniscus: Vec::new(),
        }
    }

    /// The lens in mm (ℓ = 2) sampled at its segments' midpoints, raised by `lift`.
    fn photo(state: &PredictedState, lift: f64) -> Profile {
        let mut points = Vec::new();
        for (cap, curve) in state.caps.iter().zip(["exposed", "submerged"]) {
            for w in cap.windows(2) {
                let q = Point::new(0.5 * (w[0].r + w[1].r), 0.5 * (w[0].z + w[1].z));
                for side in ["left", "right"] {
                    points.push(ProfilePoint {
                        curve: curve.into(),
                        side: side.into(),
                        r: 2.0 * q.r,
                        z: 2.0 * q.z + lift,
                    });
                }
            }
        }
        Profile { points, meniscus: Vec::new(), volume_mm3: None }
    }

    impl PredictedState {
        /// Put the state at `profile`'s Ṽ (ℓ = 2 mm), its side view's too
        /// (the lens hides nothing).
        fn at_volume_of(&mut self, profile: &Profile) {
            self.volume_ratio = profile.volume() / 8.0;
            self.silhouette_volume_ratio = self.volume_ratio;
        }
    }

    #[test]
    fn the_offset_starts_where_the_tops_or_bottoms_align_not_in_the_nearest_basin() {
        // A profile spanning z ∈ [−1, 1] against an outline spanning
        // [−1.65, 0.35]: aligned at δ = 0.65, where the cost vanishes;
        // it has a second, shallower minimum near δ = 0.2, the one a
        // descent from δ = 0 finds.
        let point = |z: f64| ProfilePoint { curve: "exposed".into(), side: "left".into(), r: 0.5, z };
        let profile = Profile { points: vec![point(-1.0), point(1.0)], meniscus: Vec::new(), volume_mm3: None };
        let outline = [Point::new(0.0, -1.65), Point::new(1.0, -1.65), Point::new(0.0, 0.35)];
        let cost = |d: f64| (d - 0.65).powi(2) * ((d - 0.2).powi(2) + 0.01);
        let delta = best_offset(&profile, &outline, cost);
        assert!((delta - 0.65).abs() < 1e-9, "δ = {delta}");
    }

    #[test]
    fn the_offset_of_a_shifted_profile_is_found_and_its_misfit_vanishes() {
        let mut state = lens();
        // Near the triple line, and far from it (a cut line misplaced by
        // half the drop's height, as at a flat top flush with the surface).
        for lift in [0.013, -0.9, 1.3] {
            let profile = photo(&state, lift);
            state.at_volume_of(&profile);
            let c = compare_profile(&profile, Path::new("p.csv"), None, 2.0, &[state.clone()]).unwrap().0;
            println!("offset {:.6e} mm ({lift}), rms {:.2e} mm", c.offset_mm, c.rms_mm);
            // The points lie on the state's polylines: no misfit but round-off.
            assert!((c.offset_mm - lift).abs() < 1e-12, "offset {} against {lift}", c.offset_mm);
            assert!(c.rms_mm < 1e-12, "rms {}", c.rms_mm);
        }
        // A profile of another shape is not: a lens 10 % taller below.
        let mut other = lens();
        other.caps[1].iter_mut().for_each(|q| q.z *= 1.1);
        let taller = photo(&other, 0.0);
        state.at_volume_of(&taller);
        let c = compare_profile(&taller, Path::new("p.csv"), None, 2.0, &[state.clone()]).unwrap().0;
        println!(
            "a lens 10 % taller below: rms {:.2e} mm (Γ1 {:.2e}, Γ2 {:.2e})",
            c.rms_mm, c.rms_caps_mm[0], c.rms_caps_mm[1]
        );
        assert!(c.rms_mm > 1e-2, "rms {}", c.rms_mm);
        // A bulge of Γ2's flank (moved out by up to 0.05): the misfit is
        // mostly Γ2's (the shared offset, fitted to all points, passes a
        // part of it to Γ1).
        let mut bulged = lens();
        bulged.caps[1]
            .iter_mut()
            .filter(|q| q.r > 0.3)
            .for_each(|q| q.r += 0.05 * (std::f64::consts::PI * (q.r - 0.3) / 0.7).sin());
        let flank = photo(&bulged, 0.0);
        state.at_volume_of(&flank);
        let c = compare_profile(&flank, Path::new("p.csv"), None, 2.0, &[state]).unwrap().0;
        println!(
            "Γ2's flank bulged: rms {:.2e} mm (Γ1 {:.2e}, Γ2 {:.2e})",
            c.rms_mm, c.rms_caps_mm[0], c.rms_caps_mm[1]
        );
        assert!(c.rms_caps_mm[1] > 2.0 * c.rms_caps_mm[0], "{:?}", c.rms_caps_mm);
    }

    #[test]
    fn the_oil_surface_is_compared_where_a_line_of_sight_sees_it_at_the_outlines_offset() {
        // Γ3 from the wall (r = 3) to the triple line (r = 1, z = 0): it
        // dips to −0.1 at r = 1.5 and rises to 0.2 at the wall, so a level
        // line of sight at r < 1.5 sees the wall's height, not z3 there.
        let z3 = |r: f64| if r < 1.5 { -0.2 * (r - 1.0) } else { -0.1 + 0.2 * (r - 1.5) / 1.5 };
        let mut state = lens();
        state.meniscus = (0..=80).map(|k| 3.0 - 2.0 * k as f64 / 80.0).map(|r| Point::new(r, z3(r))).collect();
        let mut profile = photo(&state, 0.013);
        state.at_volume_of(&profile);
        // The frame's surface points (mm, ℓ = 2) at what the camera sees.
        let seen = |r: f64| visible_meniscus_height(&state.meniscus, r);
        let surface = |lift: f64| -> Vec<ProfilePoint> {
            (1..=40)
                .map(|k| 1.0 + 2.0 * k as f64 / 41.0)
                .map(|r| ProfilePoint {
                    curve: "meniscus".into(),
                    side: "right".into(),
                    r: 2.0 * r,
                    z: 2.0 * seen(r) + lift,
                })
                .collect()
        };
        profile.meniscus = surface(0.013);
        let c = compare_profile(&profile, Path::new("p.csv"), None, 2.0, &[state.clone()]).unwrap().0;
        println!("surface at the visible height: {} points, rms {:.2e} mm", c.meniscus_points, c.meniscus_rms_mm);
        assert_eq!(c.meniscus_points, 40);
        assert!(c.meniscus_rms_mm < 1e-12 && c.meniscus_max_mm < 1e-12, "{c:?}");
        assert!(seen(1.2) > z3(1.2) + 0.1, "the wall hides the dip");
        // The surface 0.02 mm higher than predicted: that misfit, while the
        // outline's offset and misfit stay what they were.
        profile.meniscus = surface(0.033);
        let lifted = compare_profile(&profile, Path::new("p.csv"), None, 2.0, &[state.clone()]).unwrap().0;
        println!("surface lifted by 0.02 mm: rms {:.6e} mm, outline rms {:.2e}", lifted.meniscus_rms_mm, lifted.rms_mm);
        assert!((lifted.meniscus_rms_mm - 0.02).abs() < 1e-12 && (lifted.meniscus_max_mm - 0.02).abs() < 1e-12);
        assert_eq!((lifted.offset_mm, lifted.rms_mm), (c.offset_mm, c.rms_mm));
        // Without Γ3 in the prediction (or surface points) nothing is compared.
        state.meniscus.clear();
        let none = compare_profile(&profile, Path::new("p.csv"), None, 2.0, &[state]).unwrap().0;
        assert_eq!((none.meniscus_points, none.meniscus_rms_mm), (0, 0.0));
    }

    #[test]
    fn a_point_labelled_for_the_other_cap_is_measured_to_its_own() {
        // A flat bottom at the triple line's height straddles the cut line:
        // its points above the cut are labelled `exposed`. Here the lens's
        // Γ2 points within 0.1 mm of the triple line are relabelled so.
        let mut state = lens();
        let mut profile = photo(&state, 0.0);
        let mut moved = 0;
        for p in profile.points.iter_mut().filter(|p| p.curve == "submerged" && p.r > 1.9) {
            p.curve = "exposed".into();
            moved += 1;
        }
        state.at_volume_of(&profile);
        let c = compare_profile(&profile, Path::new("p.csv"), None, 2.0, &[state]).unwrap().0;
        println!("{moved} points relabelled: rms {:.2e} mm", c.rms_mm);
        assert!(moved >= 4 && c.rms_mm < 1e-12, "{moved} relabelled, rms {}", c.rms_mm);
    }

    #[test]
    fn a_profile_is_matched_to_the_state_whose_silhouette_has_its_volume() {
        // A photo measures the silhouette's volume: a state whose dimple the
        // side view hides has a silhouette above its Ṽ. Of a state at the
        // profile's Ṽ with a larger silhouette and one 4 % below it whose
        // silhouette is the profile's, the second is the match.
        let profile = photo(&lens(), 0.0);
        let v = profile.volume() / 8.0;
        let at_volume =
            PredictedState { volume_ratio: v, silhouette_volume_ratio: v + 0.04, dir: "a".into(), ..lens() };
        let seen = PredictedState { volume_ratio: v - 0.04, silhouette_volume_ratio: v, dir: "b".into(), ..lens() };
        let c = compare_profile(&profile, Path::new("p.csv"), None, 2.0, &[at_volume.clone(), seen]).unwrap().0;
        assert_eq!((c.state.as_str(), c.state_volume_ratio, c.state_silhouette_volume_ratio), ("b", v - 0.04, v));
        let e = compare_profile(&profile, Path::new("p.csv"), None, 2.0, &[at_volume]).unwrap_err();
        assert!(e.contains("silhouette") && e.contains(&format!("{:.4}", v + 0.04)), "{e}");
    }

    #[test]
    fn a_profile_without_a_state_at_its_volume_is_refused_naming_the_volumes() {
        let state = PredictedState { volume_ratio: 0.5, silhouette_volume_ratio: 0.5, ..lens() };
        let e = compare_profile(&photo(&lens(), 0.0), Path::new("p.csv"), None, 2.0, &[state]).unwrap_err();
        assert!(e.contains("p.csv") && e.contains("no predicted state") && e.contains("0.5000"), "{e}");
    }
}
