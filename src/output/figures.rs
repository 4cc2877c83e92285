//! Figures (SVG and PNG, same drawing): meridian profiles on equal axes
//! with the container's wall and floor, the reference state in blue and the
//! current state coloured by membrane regime (taut black, crumpled light
//! blue, circumferential wrinkling orange, meridional wrinkling red; SPEC
//! §6), crossings marked; a close-up of a state's triple line (a window
//! of the meridian plane, curves clipped to it); and the tension profiles
//! τs(s0), τθ(s0) of Γ1, Γ2. Lengths are in units of ℓ and tensions of
//! γ3, or, for a `[dimensional]` run, in mm and mN/m.
//!
//! Text uses an embedded DejaVu Sans subset (`assets/`), registered with
//! plotters' ab_glyph backend, so figures render identically on a machine
//! without fonts.

use super::{OutputError, StateOutput, write_file};
use crate::config::units::Scales;
use crate::energy::membrane::Regime;
use crate::geometry::{EXPOSED, MENISCUS, Point, SUBMERGED, Shape};
use crate::state::ElementState;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

static FONT: &[u8] = include_bytes!("../../assets/DejaVuSans-subset.ttf");

fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, FONT)
            .unwrap_or_else(|_| panic!("the embedded font is valid"));
    });
}

/// The legend box of every figure: white, framed, `size`-pt labels.
pub fn draw_legend<'a, DB: DrawingBackend + 'a, CT: plotters::coord::CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    size: u32,
    position: Option<SeriesLabelPosition>,
) -> Result<(), String> {
    let mut labels = chart.configure_series_labels();
    labels.background_style(WHITE.mix(0.85)).border_style(BLACK).label_font(("sans-serif", size));
    if let Some(p) = position {
        labels.position(p);
    }
    labels.draw().map_err(|x| x.to_string())
}

/// Colour of a regime (SPEC §6).
pub fn regime_colour(r: Regime) -> RGBColor {
    match r {
        Regime::Taut => RGBColor(0, 0, 0),
        Regime::Crumpled => RGBColor(90, 180, 250),
        Regime::CircumferentialWrinkling => RGBColor(255, 140, 0),
        Regime::MeridionalWrinkling => RGBColor(215, 25, 28),
    }
}

/// Colour of the reference profile.
pub const REFERENCE: RGBColor = RGBColor(30, 60, 220);
const MENISCUS_COLOUR: RGBColor = RGBColor(110, 110, 110);
const CONTAINER: RGBColor = RGBColor(160, 160, 160);
const CONTACT: RGBColor = RGBColor(140, 20, 190);
/// Marker of the apparent triple line.
const APPARENT: RGBColor = RGBColor(0, 140, 70);

/// What one profile panel shows.
#[derive(Clone, Debug)]
pub struct ProfileState {
    /// Current curves.
    pub shape: Shape,
    /// Reference curves (drawn when the state is a current one).
    pub reference: Option<Shape>,
    /// Regime of each cap element, when the caps carry a membrane.
    pub regimes: Option<[Vec<Regime>; 2]>,
    /// Crossing points to mark.
    pub crossings: Vec<Point>,
    /// Cap nodes pressed by the contact barrier.
    pub contacts: Vec<Point>,
    /// Where the drop appears to meet the oil surface, when that is not
    /// the triple line (`Summary::apparent_triple_line`: a fold on Γ3).
    pub apparent: Option<Point>,
}

impl ProfileState {
    /// The panel of a post-processed state.
    pub fn of(s: &StateOutput) -> Self {
        Self {
            shape: s.shape.clone(),
            reference: s.elements.as_ref().map(|_| s.reference.clone()),
            regimes: s.elements.as_ref().map(|e| std::array::from_fn(|c| e[c].iter().map(|x| x.regime).collect())),
            crossings: s.record.crossings.iter().map(|c| Point::new(c.r, c.z)).collect(),
            contacts: s
                .elements
                .as_ref()
                .map(|els| {
                    (0..2)
                        .flat_map(|c| {
                            els[c].iter().enumerate().filter(|(_, e)| e.contact_pressure > 0.0).map(move |(i, _)| {
                                let (a, b) = (s.shape.curves[c][i], s.shape.curves[c][i + 1]);
                                Point::new(0.5 * (a.r + b.r), 0.5 * (a.z + b.z))
                            })
                        })
                        .collect()
                })
                .unwrap_or_default(),
            apparent: Some(s.record.scalars.apparent_triple_line).filter(|a| *a != s.shape.triple()),
        }
    }
}

impl ProfileState {
    /// This panel with every length × `l` (a `[dimensional]` run's figures
    /// in mm).
    pub fn scaled(&self, l: f64) -> Self {
        let pts = |v: &[Point]| v.iter().map(|p| Point::new(p.r * l, p.z * l)).collect::<Vec<_>>();
        let shape = |s: &Shape| Shape { curves: std::array::from_fn(|c| pts(&s.curves[c])) };
        Self {
            shape: shape(&self.shape),
            reference: self.reference.as_ref().map(shape),
            regimes: self.regimes.clone(),
            crossings: pts(&self.crossings),
            contacts: pts(&self.contacts),
            apparent: self.apparent.map(|p| Point::new(p.r * l, p.z * l)),
        }
    }
}

/// The panels `states` and the `radius` in the units of `scales` (unchanged
/// without), with the length unit's name for the axes.
fn in_units(
    states: &[ProfileState],
    radius: f64,
    scales: Option<Scales>,
) -> (Vec<ProfileState>, f64, Option<&'static str>) {
    match scales {
        Some(u) => (states.iter().map(|s| s.scaled(u.length_mm)).collect(), radius * u.length_mm, Some("mm")),
        None => (states.to_vec(), radius, None),
    }
}

/// Render `draw` to `base.svg` and `base.png` at `size` pixels.
pub fn render_both(
    base: &Path,
    size: (u32, u32),
    draw: impl Fn(&DrawingArea<SVGBackend, Shift>) -> Result<(), String> + Copy,
    draw_png: impl Fn(&DrawingArea<BitMapBackend, Shift>) -> Result<(), String>,
) -> Result<(), OutputError> {
    register_font();
    let err =
        |path: &Path, e: String| OutputError { path: path.display().to_string(), source: std::io::Error::other(e) };
    // Appended, not replaced: a base may hold dots (`frame_0.75.png.compare`).
    let named = |ext: &str| {
        let mut name = base.as_os_str().to_owned();
        name.push(".");
        name.push(ext);
        std::path::PathBuf::from(name)
    };
    let svg_path = named("svg");
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        draw(&root).map_err(|e| err(&svg_path, e))?;
        root.present().map_err(|e| err(&svg_path, e.to_string()))?;
    }
    write_file(&svg_path, svg.as_bytes())?;
    let png_path = named("png");
    let mut buf = vec![0u8; (size.0 * size.1 * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, size).into_drawing_area();
        draw_png(&root).map_err(|e| err(&png_path, e))?;
        root.present().map_err(|e| err(&png_path, e.to_string()))?;
    }
    let img = image::RgbImage::from_raw(size.0, size.1, buf).expect("buffer size");
    let mut png = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .map_err(|e| err(&png_path, e.to_string()))?;
    write_file(&png_path, &png)
}

/// Vertical extent of a set of profiles, with a margin.
fn z_range(states: &[ProfileState]) -> (f64, f64) {
    let mut zmax: f64 = 0.0;
    for s in states {
        for c in &s.shape.curves {
            zmax = zmax.max(c.iter().map(|p| p.z).fold(0.0, f64::max));
        }
        if let Some(r) = &s.reference {
            zmax = zmax.max(r.curves[EXPOSED][0].z);
        }
    }
    (0.0, zmax * 1.08 + 0.05)
}

/// A window of the meridian plane: r0 ≤ r ≤ r1, z0 ≤ z ≤ z1 (the mirrored
/// half r < 0 is drawn where the window reaches it).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct View {
    /// Radius range.
    pub r: (f64, f64),
    /// Height range.
    pub z: (f64, f64),
}

impl View {
    /// The window |r| ≤ r_max, z0 ≤ z ≤ z1.
    pub fn symmetric(r_max: f64, z: (f64, f64)) -> Self {
        Self { r: (-r_max, r_max), z }
    }

    /// Whether the point (r, z) lies in the window (edges included).
    pub fn contains(&self, (r, z): (f64, f64)) -> bool {
        (self.r.0..=self.r.1).contains(&r) && (self.z.0..=self.z.1).contains(&z)
    }

    /// The parts of the polyline `pts` inside the window, each segment cut
    /// at the window's edges (Liang–Barsky): consecutive inside pieces form
    /// one run.
    pub fn clip(&self, pts: &[(f64, f64)]) -> Vec<Vec<(f64, f64)>> {
        let mut runs: Vec<Vec<(f64, f64)>> = Vec::new();
        let mut open = false;
        for w in pts.windows(2) {
            let ((ar, az), (br, bz)) = (w[0], w[1]);
            let (dr, dz) = (br - ar, bz - az);
            let (mut t0, mut t1) = (0.0f64, 1.0f64);
            for (p, q) in [(-dr, ar - self.r.0), (dr, self.r.1 - ar), (-dz, az - self.z.0), (dz, self.z.1 - az)] {
                if p == 0.0 {
                    if q < 0.0 {
                        t1 = -1.0;
                    }
                } else if p < 0.0 {
                    t0 = t0.max(q / p);
                } else {
                    t1 = t1.min(q / p);
                }
            }
            // Outside, or touching the window in a point only.
            if t0 >= t1 {
                open = false;
                continue;
            }
            let at = |t: f64| (ar + t * dr, az + t * dz);
            if !(open && t0 == 0.0) {
                runs.push(vec![at(t0)]);
            }
            runs.last_mut().expect("a run is open").push(at(t1));
            open = t1 == 1.0;
        }
        runs
    }
}

/// Draw profiles into `area` (used by the single-state figure and by the
/// sweep panels). Without a `view`: the whole container, with its wall and
/// floor; a view narrower than the container omits them (a zoom on the drop).
/// The axes name the `length_unit` of the data where it has one.
pub fn draw_profiles<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    states: &[ProfileState],
    container_radius: f64,
    title: &str,
    legend: bool,
    view: Option<View>,
    length_unit: Option<&str>,
) -> Result<(), String> {
    let e = |x: &dyn std::fmt::Display| x.to_string();
    area.fill(&WHITE).map_err(|x| e(&x))?;
    let view = view.unwrap_or_else(|| View::symmetric(container_radius * 1.02, z_range(states)));
    let ((r0, r1), (z0, z1)) = (view.r, view.z);
    let r = container_radius;
    // A long title (a sweep panel's axis values and notes) in a smaller
    // font rather than cut at the panel's edges (≈ 0.55 em per character).
    let width = area.dim_in_pixel().0.saturating_sub(24) as f64;
    let fit = (width / (0.55 * title.chars().count().max(1) as f64)).floor() as u32;
    let size = (if legend { 22 } else { 16 }).min(fit).max(10);
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", size))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(48)
        .build_cartesian_2d(r0..r1, z0..z1)
        .map_err(|x| e(&x))?;
    let (x_desc, y_desc) = match length_unit {
        Some(u) => (format!("r ({u})"), format!("z ({u})")),
        None => ("r".to_string(), "z".to_string()),
    };
    chart.configure_mesh().x_desc(x_desc).y_desc(y_desc).label_style(("sans-serif", 14)).draw().map_err(|x| e(&x))?;
    if r1 >= r && -r0 >= r && z0 <= 0.0 {
        // Container: floor and wall.
        let wall = ShapeStyle::from(&CONTAINER).stroke_width(2);
        chart.draw_series(LineSeries::new([(-r, z1), (-r, 0.0), (r, 0.0), (r, z1)], wall)).map_err(|x| e(&x))?;
    }
    // Both halves of a curve, clipped to the window (plotters would clamp
    // what lies outside onto the window's edges).
    let mirrored = |pts: &[Point]| -> Vec<Vec<(f64, f64)>> {
        [1.0, -1.0]
            .into_iter()
            .flat_map(|sign| view.clip(&pts.iter().map(|p| (sign * p.r, p.z)).collect::<Vec<_>>()))
            .collect()
    };
    let mut labelled = std::collections::HashSet::new();
    for s in states {
        if let Some(reference) = &s.reference {
            for c in [EXPOSED, SUBMERGED] {
                for side in mirrored(&reference.curves[c]) {
                    let series = chart
                        .draw_series(LineSeries::new(side, ShapeStyle::from(&REFERENCE).stroke_width(1)))
                        .map_err(|x| e(&x))?;
                    if legend && labelled.insert("reference") {
                        series
                            .label("reference")
                            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], REFERENCE));
                    }
                }
            }
        }
        for side in mirrored(&s.shape.curves[MENISCUS]) {
            chart
                .draw_series(LineSeries::new(side, ShapeStyle::from(&MENISCUS_COLOUR).stroke_width(2)))
                .map_err(|x| e(&x))?;
        }
        for c in [EXPOSED, SUBMERGED] {
            let pts = &s.shape.curves[c];
            for e_idx in 0..pts.len() - 1 {
                let regime = s.regimes.as_ref().map(|r| r[c][e_idx]);
                let colour = regime.map_or(REFERENCE, regime_colour);
                for side in mirrored(&pts[e_idx..e_idx + 2]) {
                    let series = chart
                        .draw_series(LineSeries::new(side, ShapeStyle::from(&colour).stroke_width(3)))
                        .map_err(|x| e(&x))?;
                    if let Some(reg) = regime
                        && legend
                        && labelled.insert(reg.name())
                    {
                        let col = regime_colour(reg);
                        series
                            .label(reg.name().replace('_', " "))
                            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], col.stroke_width(3)));
                    }
                }
            }
        }
        for p in &s.contacts {
            for at in [(p.r, p.z), (-p.r, p.z)].into_iter().filter(|&q| view.contains(q)) {
                chart.draw_series([Circle::new(at, 3, CONTACT.filled())]).map_err(|x| e(&x))?;
            }
        }
        if legend && !s.contacts.is_empty() && labelled.insert("contact") {
            chart
                .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())
                .map_err(|x| e(&x))?
                .label("in contact")
                .legend(|(x, y)| Circle::new((x + 9, y), 3, CONTACT.filled()));
        }
        if let Some(p) = s.apparent {
            for at in [(p.r, p.z), (-p.r, p.z)].into_iter().filter(|&q| view.contains(q)) {
                chart.draw_series([TriangleMarker::new(at, 7, APPARENT.stroke_width(2))]).map_err(|x| e(&x))?;
            }
            if legend && labelled.insert("apparent") {
                chart
                    .draw_series(std::iter::empty::<TriangleMarker<(f64, f64), i32>>())
                    .map_err(|x| e(&x))?
                    .label("drop seen to meet the surface")
                    .legend(|(x, y)| TriangleMarker::new((x + 9, y), 6, APPARENT.stroke_width(2)));
            }
        }
        for p in &s.crossings {
            for at in [(p.r, p.z), (-p.r, p.z)].into_iter().filter(|&q| view.contains(q)) {
                chart.draw_series([Cross::new(at, 7, RED.stroke_width(2))]).map_err(|x| e(&x))?;
            }
        }
        if legend && !s.crossings.is_empty() && labelled.insert("crossing") {
            chart
                .draw_series(std::iter::empty::<Cross<(f64, f64), i32>>())
                .map_err(|x| e(&x))?
                .label("curves cross (not admissible)")
                .legend(|(x, y)| Cross::new((x + 9, y), 6, RED.stroke_width(2)));
        }
    }
    if legend {
        draw_legend(&mut chart, 14, Some(SeriesLabelPosition::UpperRight))?;
    }
    Ok(())
}

/// Pixel size for equal axes: width 1200, height from the data's aspect.
fn profile_size(states: &[ProfileState], container_radius: f64) -> (u32, u32) {
    let (z0, z1) = z_range(states);
    let aspect = (z1 - z0) / (2.04 * container_radius);
    let w = 1200u32;
    // Plot area ≈ width − 60 px of labels and margins; height adds 80 px of caption and labels.
    let h = ((w - 60) as f64 * aspect) as u32 + 80;
    (w, h.clamp(240, 1600))
}

/// Profile figure `base.svg`/`base.png` of one or more states (in mm with
/// the `scales` of a `[dimensional]` run).
pub fn profile(
    base: &Path,
    states: &[ProfileState],
    container_radius: f64,
    title: &str,
    scales: Option<Scales>,
) -> Result<(), OutputError> {
    let (states, radius, unit) = in_units(states, container_radius, scales);
    let size = profile_size(&states, radius);
    render_both(
        base,
        size,
        |a| draw_profiles(a, &states, radius, title, true, None, unit),
        |a| draw_profiles(a, &states, radius, title, true, None, unit),
    )
}

/// Close-up `base.svg`/`base.png` of one state's triple line, where the
/// slack submerged cap wrinkles, folds and presses on the other curves: a
/// square window centred on the triple point (r_T, z_T) holding every
/// contact point and crossing with a quarter of their extent to spare, at
/// least 0.12 r_T across each way and at most r_T (equal axes; in mm with
/// the `scales` of a `[dimensional]` run).
pub fn triple_line(base: &Path, state: &ProfileState, title: &str, scales: Option<Scales>) -> Result<(), OutputError> {
    let (states, _, unit) = in_units(std::slice::from_ref(state), 0.0, scales);
    let state = &states[0];
    let t = *state.shape.curves[EXPOSED].last().expect("Γ1 has nodes");
    let extent = state
        .contacts
        .iter()
        .chain(&state.crossings)
        .chain(&state.apparent)
        .map(|p| (p.r.abs() - t.r).abs().max((p.z - t.z).abs()))
        .fold(0.0, f64::max);
    let h = (1.25 * extent).max(0.12 * t.r).min(t.r);
    let view = View { r: (t.r - h, t.r + h), z: (t.z - h, t.z + h) };
    render_both(
        base,
        (660, 690),
        |a| draw_profiles(a, &states, f64::INFINITY, title, true, Some(view), unit),
        |a| draw_profiles(a, &states, f64::INFINITY, title, true, Some(view), unit),
    )
}

/// Tension profiles τs(s0), τθ(s0) on Γ1 and Γ2 for each (Ṽ, elements),
/// the paper's stress figure: one panel per cap, τs solid, τθ dashed; in
/// units of γ3, or in mN/m with the `scales` of a `[dimensional]` run.
pub fn tensions(
    base: &Path,
    states: &[(f64, &[Vec<ElementState>; 2])],
    scales: Option<Scales>,
) -> Result<(), OutputError> {
    let g = scales.map_or(1.0, |u| u.tension_mn_per_m);
    let scaled: Vec<(f64, [Vec<ElementState>; 2])> = states
        .iter()
        .map(|(v, els)| {
            let cap = |c: usize| {
                els[c].iter().map(|e| ElementState { tau_s: e.tau_s * g, tau_theta: e.tau_theta * g, ..*e }).collect()
            };
            (*v, [cap(0), cap(1)])
        })
        .collect();
    let states: Vec<(f64, &[Vec<ElementState>; 2])> = scaled.iter().map(|(v, els)| (*v, els)).collect();
    let unit = if scales.is_some() { "tension (mN/m)" } else { "tension (units of γ3)" };
    render_both(base, (1200, 520), |a| draw_tensions(a, &states, unit), |a| draw_tensions(a, &states, unit))
}

fn draw_tensions<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    states: &[(f64, &[Vec<ElementState>; 2])],
    y_desc: &str,
) -> Result<(), String> {
    let e = |x: &dyn std::fmt::Display| x.to_string();
    area.fill(&WHITE).map_err(|x| e(&x))?;
    let panels = area.split_evenly((1, 2));
    let palette = [
        RGBColor(31, 119, 180),
        RGBColor(214, 39, 40),
        RGBColor(44, 160, 44),
        RGBColor(148, 103, 189),
        RGBColor(255, 127, 14),
        RGBColor(23, 190, 207),
    ];
    for (c, panel) in panels.iter().enumerate() {
        let tmax =
            states.iter().flat_map(|(_, els)| els[c].iter().map(|x| x.tau_s.max(x.tau_theta))).fold(0.0, f64::max)
                * 1.08
                + 1e-3;
        let mut chart = ChartBuilder::on(panel)
            .caption(if c == 0 { "Γ1 (drop–air)" } else { "Γ2 (drop–oil)" }, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(52)
            .build_cartesian_2d(0.0..1.0, 0.0..tmax)
            .map_err(|x| e(&x))?;
        chart
            .configure_mesh()
            .x_desc("s0 (reference arc length, axis → triple line)")
            .y_desc(y_desc)
            .label_style(("sans-serif", 13))
            .draw()
            .map_err(|x| e(&x))?;
        for (k, (v, els)) in states.iter().enumerate() {
            let col = palette[k % palette.len()];
            let ts: Vec<(f64, f64)> = els[c].iter().map(|x| (x.s0_mid, x.tau_s)).collect();
            let tt: Vec<(f64, f64)> = els[c].iter().map(|x| (x.s0_mid, x.tau_theta)).collect();
            chart
                .draw_series(LineSeries::new(ts, col.stroke_width(2)))
                .map_err(|x| e(&x))?
                .label(format!("τs, V/V₀ = {v:.3}"))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], col.stroke_width(2)));
            chart
                .draw_series(DashedLineSeries::new(tt, 6, 4, col.stroke_width(2)))
                .map_err(|x| e(&x))?
                .label(format!("τθ, V/V₀ = {v:.3}"))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 6, y)], col.stroke_width(2)));
        }
        draw_legend(&mut chart, 12, Some(SeriesLabelPosition::UpperLeft))?;
    }
    Ok(())
}

/// The fit figure: the profile's points (grey) and the fitted caps (blue),
/// in mm on equal axes, both halves; the title gives the estimates.
pub fn fit_overlay(base: &Path, fit: &crate::fit::Fit, profile: &crate::sideview::Profile) -> Result<(), OutputError> {
    let caps = crate::fit::fitted_caps_mm(fit);
    let title = fit
        .estimates
        .iter()
        .map(|x| format!("{} = {:.4} ± {:.1e}", x.name, x.value, x.standard_error))
        .collect::<Vec<_>>()
        .join(", ");
    let title = format!("{title}; rms {:.2e} mm", fit.rms_mm);
    let surface = crate::fit::fitted_surface_mm(fit, profile);
    profile_overlay(base, &title, profile, &caps, &surface, "fitted reference state")
}

/// An extracted profile (grey points) under computed caps (`caps`, mm, in
/// the profile's frame, drawn mirrored and labelled `label`), equal axes;
/// with a computed oil surface (`surface`, the same frame, mirrored), the
/// profile's surface points too.
pub fn profile_overlay(
    base: &Path,
    title: &str,
    profile: &crate::sideview::Profile,
    caps: &[Vec<Point>; 2],
    surface: &[Point],
    label: &str,
) -> Result<(), OutputError> {
    let draw = |area: &DrawingArea<SVGBackend, Shift>| draw_overlay(area, title, profile, caps, surface, label);
    let draw_png = |area: &DrawingArea<BitMapBackend, Shift>| draw_overlay(area, title, profile, caps, surface, label);
    render_both(base, (900, 640), draw, draw_png)
}

fn draw_overlay<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    profile: &crate::sideview::Profile,
    caps: &[Vec<Point>; 2],
    surface: &[Point],
    label: &str,
) -> Result<(), String> {
    let e = |x: &dyn std::fmt::Display| x.to_string();
    area.fill(&WHITE).map_err(|x| e(&x))?;
    let shown: Vec<&crate::sideview::ProfilePoint> =
        profile.points.iter().chain(profile.meniscus.iter().filter(|_| !surface.is_empty())).collect();
    let rmax = shown.iter().map(|p| p.r.abs()).fold(0.0, f64::max) * 1.1 + 1e-9;
    let (zlo, zhi) = shown.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p.z), b.max(p.z)));
    let pad = 0.1 * (zhi - zlo) + 1e-9;
    // Equal axes: widen the shorter range.
    let (w, h) = (2.0 * rmax, zhi - zlo + 2.0 * pad);
    let aspect = 900.0 / 560.0;
    let (half_w, z0, z1) = if w / h < aspect {
        (0.5 * h * aspect, zlo - pad, zhi + pad)
    } else {
        let extra = 0.5 * (w / aspect - (zhi - zlo));
        (rmax, zlo - extra, zhi + extra)
    };
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 16))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(52)
        .build_cartesian_2d(-half_w..half_w, z0..z1)
        .map_err(|x| e(&x))?;
    chart
        .configure_mesh()
        .x_desc("r (mm)")
        .y_desc("z above the cut line (mm)")
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(|x| e(&x))?;
    let grey = RGBColor(120, 120, 120);
    chart
        .draw_series(shown.iter().map(|p| {
            let r = if p.side == "left" { -p.r.abs() } else { p.r.abs() };
            Circle::new((r, p.z), 2, grey.filled())
        }))
        .map_err(|x| e(&x))?
        .label("extracted profile")
        .legend(move |(x, y)| Circle::new((x + 8, y), 3, grey.filled()));
    let blue = RGBColor(31, 119, 180);
    for (k, cap) in caps.iter().map(Vec::as_slice).chain(Some(surface).filter(|s| !s.is_empty())).enumerate() {
        for sign in [-1.0, 1.0] {
            let s = chart
                .draw_series(LineSeries::new(cap.iter().map(|q| (sign * q.r, q.z)), blue.stroke_width(2)))
                .map_err(|x| e(&x))?;
            if k == 0 && sign > 0.0 {
                s.label(label).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], blue.stroke_width(2)));
            }
        }
    }
    // Where the side view hides part of the caps (a dimple under its rim's
    // lid), the outline the points were measured to, dashed.
    let drop = Shape { curves: [caps[0].clone(), caps[1].clone(), Vec::new()] };
    if crate::geometry::side_view_hides(drop.drop_volume(), drop.silhouette_volume()) {
        let orange = RGBColor(255, 127, 14);
        let outline = crate::geometry::silhouette_outline(&drop.curves[..2]);
        for sign in [-1.0, 1.0] {
            let points: Vec<(f64, f64)> = outline.iter().map(|q| (sign * q.r, q.z)).collect();
            let s =
                chart.draw_series(DashedLineSeries::new(points, 6, 4, orange.stroke_width(2))).map_err(|x| e(&x))?;
            if sign > 0.0 {
                s.label("side view (what is compared)")
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], orange.stroke_width(2)));
            }
        }
    }
    draw_legend(&mut chart, 13, Some(SeriesLabelPosition::UpperRight))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The non-ASCII characters of the string literals in `line` (a line
    /// of Rust; comments and char literals skipped), `in_string` whether a
    /// literal is open at its start (and then at its end).
    fn literal_chars(line: &str, in_string: &mut bool, out: &mut std::collections::BTreeSet<char>) {
        let mut chars = line.chars().peekable();
        while let Some(c) = chars.next() {
            match (*in_string, c) {
                (true, '\\') => {
                    chars.next();
                }
                (true, '"') => *in_string = false,
                (true, c) if !c.is_ascii() => {
                    out.insert(c);
                }
                (false, '"') => *in_string = true,
                (false, '/') if chars.peek() == Some(&'/') => return,
                // A char literal such as '"' or '\'' (not a lifetime).
                (false, '\'') => {
                    let rest: String = chars.clone().take(3).collect();
                    if rest.starts_with('\\') {
                        chars.nth(2);
                    } else if rest.chars().nth(1) == Some('\'') {
                        chars.nth(1);
                    }
                }
                _ => {}
            }
        }
    }

    #[test]
    fn the_embedded_font_has_every_character_the_program_writes() {
        // Figures draw the program's own strings (titles, axes, a failed
        // sweep panel's reason): a character the subset lacks is drawn as
        // nothing (ℓ, Ṽ and ᵀ were, in the reasons of [dimensional] sweeps).
        let face = ttf_parser::Face::parse(FONT, 0).expect("the embedded font parses");
        let mut chars = std::collections::BTreeSet::new();
        let mut dirs = vec![std::path::PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/src"))];
        while let Some(dir) = dirs.pop() {
            for entry in std::fs::read_dir(&dir).unwrap() {
                let path = entry.unwrap().path();
                if path.is_dir() {
                    dirs.push(path);
                } else if path.extension().is_some_and(|e| e == "rs") {
                    let mut in_string = false;
                    for line in std::fs::read_to_string(&path).unwrap().lines() {
                        literal_chars(line, &mut in_string, &mut chars);
                    }
                }
            }
        }
        assert!(chars.contains(&'ℓ') && chars.contains(&'γ') && chars.len() > 20, "{chars:?}");
        let missing: Vec<char> = chars.iter().copied().filter(|&c| face.glyph_index(c).is_none()).collect();
        assert!(missing.is_empty(), "characters without a glyph in the embedded font: {missing:?}");
        // The scanner itself: a literal's characters, not a comment's or a char literal's.
        let (mut probe, mut open) = (std::collections::BTreeSet::new(), false);
        literal_chars(r#"let q = '"'; f("ρ\"σ"); // ∂"#, &mut open, &mut probe);
        literal_chars(r#"g("τ \"#, &mut open, &mut probe);
        literal_chars(r#"  θ") // η"#, &mut open, &mut probe);
        assert_eq!(probe, ['ρ', 'σ', 'τ', 'θ'].into_iter().collect());
        assert!(!open);
    }

    #[test]
    fn a_window_keeps_the_parts_of_a_polyline_inside_it_cut_at_its_edges() {
        let view = View { r: (0.0, 1.0), z: (0.0, 1.0) };
        // In, out through the right edge, past the corner (1, 1) outside,
        // back in through the top, along the inside, out through the
        // bottom, and along below the window.
        let pts = [(0.5, 0.5), (1.5, 0.5), (0.5, 1.5), (0.5, 0.75), (0.25, 0.75), (0.25, -1.0), (2.0, -1.0)];
        let want = vec![vec![(0.5, 0.5), (1.0, 0.5)], vec![(0.5, 1.0), (0.5, 0.75), (0.25, 0.75), (0.25, 0.0)]];
        let runs = view.clip(&pts);
        let close = |a: &[(f64, f64)], b: &[(f64, f64)]| {
            a.len() == b.len() && a.iter().zip(b).all(|(p, q)| (p.0 - q.0).abs() < 1e-15 && (p.1 - q.1).abs() < 1e-15)
        };
        assert!(runs.len() == want.len() && runs.iter().zip(&want).all(|(r, w)| close(r, w)), "{runs:?}");
        // A polyline inside is one run, unchanged.
        assert_eq!(view.clip(&pts[3..5]), vec![pts[3..5].to_vec()]);
    }
}
