//! Side-view images (SPEC §7): synthetic rendering of computed states
//! ([`render`]), and profile extraction with measures ([`extract`]) for one
//! image or a whole sequence, with overlays and a time series.
//!
//! Output of `floatdrop extract IMAGE... --scale MM_PER_PX --out DIR`:
//! - `DIR/<name>.profile.csv`: the outline in mm about the symmetry axis,
//!   z up from the cut line (the triple line of a floating drop): columns
//!   `curve,side,r,z` with curve `exposed` (above the cut) or `submerged`
//!   (below), side `left`/`right`, then for a floating drop the oil
//!   surface beside it as curve `meniscus` (the surface a line of sight
//!   at distance r from the axis sees, [`extract::meniscus_line`]);
//!   comment lines start with `#` and record
//!   the file, scale, axis, cut line, tilt and the silhouette's volume
//!   (`volume_mm3`, [`Profile::volume`]). [`Profile::load`] reads it back
//!   (the input of fitting).
//! - `DIR/<name>.overlay.png`: the photo with the outline (green), the oil
//!   surface traced beside it (cyan), axis (blue), cut line and triple
//!   points (yellow), flat spots (red).
//! - `DIR/measures.csv`: one row per image (file, time, status, error,
//!   volume, left/right volumes, asymmetry, height, width, triple radius,
//!   flat-spot diameters, axis and cut rows in px, the camera tilt
//!   corrected in degrees — coordinates are the levelled photo's, and the
//!   overlay is drawn on it — and what the photo cannot show, `warnings`);
//!   a failed image has
//!   status `failed` and its reason, and the batch goes on.
//! - `DIR/timeseries.svg/png`: volume and flat-spot diameters against time
//!   (time = the last number in the file name, else the position in the list).

pub mod extract;
pub mod render;

use crate::output::{OutputError, write_file};
use extract::{ExtractOptions, Extraction};
use image::{Rgb, RgbImage};
use std::path::{Path, PathBuf};

/// An extracted profile read back from its CSV.
#[derive(Clone, Debug, PartialEq)]
pub struct Profile {
    /// The drop's outline: (curve, side, r, z) in mm, z up from the cut line.
    pub points: Vec<ProfilePoint>,
    /// The oil surface beside the drop (curve `meniscus`), same frame;
    /// empty where the photo had none or the CSV predates it.
    pub meniscus: Vec<ProfilePoint>,
    /// The silhouette's volume of revolution, mm³, where the extraction
    /// recorded it (header `volume_mm3=`, the measures' volume); `None` for
    /// a CSV without it.
    pub volume_mm3: Option<f64>,
}

/// One point of a [`Profile`].
#[derive(Clone, Debug, PartialEq)]
pub struct ProfilePoint {
    /// `exposed` or `submerged`.
    pub curve: String,
    /// `left` or `right`.
    pub side: String,
    /// Distance to the axis, mm.
    pub r: f64,
    /// Height above the cut line, mm.
    pub z: f64,
}

impl Profile {
    /// The profile of an extraction (mm).
    pub fn of(ex: &Extraction, scale: f64) -> Self {
        // mm about the axis, z up from the cut line; the outline's curve by
        // the side of the cut it lies on.
        let point = |e: &extract::Edge, curve: Option<&str>| {
            let z = (ex.cut_y - e.y) * scale;
            ProfilePoint {
                curve: curve.unwrap_or(if z >= 0.0 { "exposed" } else { "submerged" }).into(),
                side: if e.x < ex.axis_x { "left" } else { "right" }.into(),
                r: (e.x - ex.axis_x).abs() * scale,
                z,
            }
        };
        Self {
            points: ex.outline.iter().map(|e| point(e, None)).collect(),
            meniscus: ex.meniscus.iter().map(|e| point(e, Some("meniscus"))).collect(),
            volume_mm3: Some(ex.measures.volume),
        }
    }

    /// CSV text (see the module docs).
    pub fn to_csv(&self, header: &str) -> String {
        let mut out = format!("# {header}\ncurve,side,r,z\n");
        for p in self.points.iter().chain(&self.meniscus) {
            out += &format!("{},{},{:.6},{:.6}\n", p.curve, p.side, p.r, p.z);
        }
        out
    }

    /// Volume of revolution, mm³: the extraction's ([`Profile::volume_mm3`],
    /// Pappus over the silhouette's pixel coverage) where the CSV records
    /// it, else frusta through each side's points (exact for the polyline
    /// through them, in z order), the two sides' mean. The outline leaves
    /// out the rows beside the cut line, so the frusta cut a sharp triple
    /// line's wedge off: 0.4 % of a deflated drop's volume (Ṽ = 0.7, caps
    /// meeting at ≈ 90°), 2e-4 of a reference's.
    pub fn volume(&self) -> f64 {
        if let Some(v) = self.volume_mm3 {
            return v;
        }
        let side = |s: &str| {
            let mut pts: Vec<(f64, f64)> =
                self.points.iter().filter(|p| p.side == s).map(|p| (p.z, p.r.abs())).collect();
            pts.sort_by(|a, b| a.0.total_cmp(&b.0));
            pts.windows(2)
                .map(|w| {
                    let (a, b) = (w[0].1, w[1].1);
                    std::f64::consts::PI / 3.0 * (a * a + a * b + b * b) * (w[1].0 - w[0].0)
                })
                .sum::<f64>()
        };
        0.5 * (side("left") + side("right"))
    }

    /// Read a profile CSV; the error names the file and the line.
    pub fn load(path: &Path) -> Result<Self, String> {
        let name = path.display();
        let text = std::fs::read_to_string(path).map_err(|e| format!("{name}: cannot read: {e}"))?;
        Self::parse(&text, &name.to_string())
    }

    /// [`Profile::load`] of the text of a profile CSV; `name` names it in errors.
    pub fn parse(text: &str, name: &str) -> Result<Self, String> {
        let mut lines = text.lines().enumerate().filter(|(_, l)| !l.starts_with('#') && !l.trim().is_empty());
        match lines.next() {
            Some((_, "curve,side,r,z")) => {}
            Some((k, l)) => {
                return Err(format!("{name}: line {}: expected the header `curve,side,r,z`, found `{l}`", k + 1));
            }
            None => return Err(format!("{name}: empty: expected the header `curve,side,r,z` and points")),
        }
        let (mut points, mut meniscus) = (Vec::new(), Vec::new());
        for (k, line) in lines {
            let f: Vec<&str> = line.split(',').collect();
            let bad = || {
                format!(
                    "{name}: line {}: expected curve,side,r,z (curve exposed, submerged or meniscus; side left or right; numbers r, z): `{line}`",
                    k + 1
                )
            };
            if f.len() != 4
                || !matches!(f[0], "exposed" | "submerged" | "meniscus")
                || !matches!(f[1], "left" | "right")
            {
                return Err(bad());
            }
            let (r, z): (f64, f64) = (f[2].parse().map_err(|_| bad())?, f[3].parse().map_err(|_| bad())?);
            if !(r.is_finite() && z.is_finite()) {
                return Err(format!("{name}: line {}: r, z must be finite numbers: `{line}`", k + 1));
            }
            let point = ProfilePoint { curve: f[0].into(), side: f[1].into(), r, z };
            if f[0] == "meniscus" { meniscus.push(point) } else { points.push(point) }
        }
        if points.is_empty() {
            return Err(format!("{name}: no outline points after the header"));
        }
        let volume_mm3 = header_value(text, "volume_mm3")
            .map(|v| {
                v.parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite() && *v > 0.0)
                    .ok_or_else(|| format!("{name}: header: volume_mm3 must be a positive number, found `{v}`"))
            })
            .transpose()?;
        Ok(Self { points, meniscus, volume_mm3 })
    }
}

/// The value of `key=` in a profile CSV's header (its `#` comment lines),
/// if recorded.
pub fn header_value<'a>(text: &'a str, key: &str) -> Option<&'a str> {
    text.lines()
        .filter(|l| l.starts_with('#'))
        .flat_map(|l| l.split_whitespace())
        .find_map(|w| w.strip_prefix(key)?.strip_prefix('='))
}

/// The last number in a file name (its time stamp), if any.
pub fn time_from_name(path: &Path) -> Option<f64> {
    let stem = path.file_stem()?.to_string_lossy().into_owned();
    let mut best = None;
    let mut cur = String::new();
    for ch in stem.chars().chain(std::iter::once(' ')) {
        if ch.is_ascii_digit() || (ch == '.' && !cur.is_empty() && !cur.contains('.')) {
            cur.push(ch);
        } else if !cur.is_empty() {
            best = cur.trim_end_matches('.').parse().ok().or(best);
            cur.clear();
        }
    }
    best
}

/// The outcome of one image of a batch.
pub struct ImageResult {
    /// The file.
    pub path: PathBuf,
    /// Its time.
    pub time: f64,
    /// The extraction or the reason it failed.
    pub result: Result<Extraction, String>,
}

/// Draw the overlay of an extraction on the image.
pub fn overlay(img: &image::DynamicImage, ex: &Extraction) -> RgbImage {
    use imageproc::drawing::{draw_filled_circle_mut, draw_line_segment_mut};
    let mut out = img.to_rgb8();
    if ex.tilt != 0.0 {
        // The outline is the levelled photo's: draw it there.
        out = extract::levelled(&out, ex.tilt, (ex.tilt_centre.0 as f32, ex.tilt_centre.1 as f32));
    }
    let (w, h) = out.dimensions();
    let (green, cyan) = (Rgb([0, 200, 0]), Rgb([0, 190, 220]));
    for (points, colour) in [(&ex.outline, green), (&ex.meniscus, cyan)] {
        for e in points {
            let (x, y) = (e.x.floor() as i64, e.y.floor() as i64);
            if x >= 0 && y >= 0 && (x as u32) < w && (y as u32) < h {
                out.put_pixel(x as u32, y as u32, colour);
            }
        }
    }
    let blue = Rgb([40, 80, 255]);
    let mut y = 0.0f32;
    while y < h as f32 {
        // Dashed axis.
        draw_line_segment_mut(&mut out, (ex.axis_x as f32, y), (ex.axis_x as f32, (y + 6.0).min(h as f32)), blue);
        y += 12.0;
    }
    let yellow = Rgb([240, 200, 0]);
    let [l, r] = ex.cut_points;
    draw_line_segment_mut(&mut out, (l.x as f32 - 40.0, l.y as f32), (r.x as f32 + 40.0, r.y as f32), yellow);
    for p in [l, r] {
        draw_filled_circle_mut(&mut out, (p.x as i32, p.y as i32), 4, yellow);
    }
    let red = Rgb([230, 20, 20]);
    for (y, x0, x1) in ex.flat_segments.iter().flatten() {
        for d in -1..=1 {
            let yy = *y as f32 + d as f32;
            draw_line_segment_mut(&mut out, (*x0 as f32, yy), (*x1 as f32, yy), red);
        }
    }
    out
}

/// Extract every image in `paths` (in parallel, a progress bar when
/// `progress`), writing the per-image files and `measures.csv` into `out`.
pub fn extract_batch(
    paths: &[PathBuf],
    opts: &ExtractOptions,
    out: &Path,
    progress: bool,
) -> Result<Vec<ImageResult>, OutputError> {
    use rayon::prelude::*;
    let bar = if progress { indicatif::ProgressBar::new(paths.len() as u64) } else { indicatif::ProgressBar::hidden() };
    let results: Vec<Result<ImageResult, OutputError>> = paths
        .par_iter()
        .enumerate()
        .map(|(k, path)| {
            let time = time_from_name(path).unwrap_or(k as f64);
            let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            let result = image::open(path).map_err(|e| format!("cannot read the image: {e}")).and_then(|img| {
                let ex = extract::extract(&img.to_luma8(), opts).map_err(|e| e.to_string())?;
                let header = format!(
                    "floatdrop extract: file={name} scale_mm_per_px={} axis_px={:.3} cut_px={:.3} tilt_deg={:.4} volume_mm3={:.9e}",
                    opts.scale,
                    ex.axis_x,
                    ex.cut_y,
                    ex.tilt.to_degrees(),
                    ex.measures.volume
                );
                let csv = Profile::of(&ex, opts.scale).to_csv(&header);
                write_file(&out.join(format!("{name}.profile.csv")), csv.as_bytes()).map_err(|e| e.to_string())?;
                let ov = overlay(&img, &ex);
                let mut png = Vec::new();
                ov.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png).map_err(|e| e.to_string())?;
                write_file(&out.join(format!("{name}.overlay.png")), &png).map_err(|e| e.to_string())?;
                Ok(ex)
            });
            bar.inc(1);
            Ok(ImageResult { path: path.clone(), time, result })
        })
        .collect();
    bar.finish_and_clear();
    let results: Vec<ImageResult> = results.into_iter().collect::<Result<_, _>>()?;
    write_file(&out.join("measures.csv"), measures_csv(&results).as_bytes())?;
    Ok(results)
}

/// `measures.csv` of a batch.
pub fn measures_csv(results: &[ImageResult]) -> String {
    let mut out = String::from(
        "file,time,status,error,volume,volume_left,volume_right,asymmetry,height,width,triple_radius,flat_bottom,flat_top,axis_px,cut_px,tilt_deg,warnings\n",
    );
    for r in results {
        let name = r.path.display().to_string();
        match &r.result {
            Ok(ex) => {
                let m = &ex.measures;
                out += &format!(
                    "{name},{},ok,,{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.3},{:.3},{:.4},{}\n",
                    r.time,
                    m.volume,
                    m.volume_left,
                    m.volume_right,
                    m.asymmetry,
                    m.height,
                    m.width,
                    m.triple_radius,
                    m.flat_bottom,
                    m.flat_top,
                    ex.axis_x,
                    ex.cut_y,
                    ex.tilt.to_degrees(),
                    if ex.warnings.is_empty() {
                        String::new()
                    } else {
                        format!("\"{}\"", ex.warnings.join("; ").replace('"', "'"))
                    }
                );
            }
            Err(e) => out += &format!("{name},{},failed,\"{}\",,,,,,,,,,,,,\n", r.time, e.replace('"', "'")),
        }
    }
    out
}

/// Volume and flat-spot diameters against time, `base.svg`/`base.png`.
pub fn timeseries(base: &Path, results: &[ImageResult]) -> Result<(), OutputError> {
    let mut ok: Vec<(f64, extract::Measures)> =
        results.iter().filter_map(|r| r.result.as_ref().ok().map(|e| (r.time, e.measures))).collect();
    ok.sort_by(|a, b| a.0.total_cmp(&b.0));
    if ok.is_empty() {
        return Ok(());
    }
    crate::output::figures::render_both(base, (1100, 520), |a| draw_timeseries(a, &ok), |a| draw_timeseries(a, &ok))
}

fn draw_timeseries<DB: plotters::prelude::DrawingBackend>(
    area: &plotters::prelude::DrawingArea<DB, plotters::coord::Shift>,
    data: &[(f64, extract::Measures)],
) -> Result<(), String> {
    use plotters::prelude::*;
    let e = |x: &dyn std::fmt::Display| x.to_string();
    area.fill(&WHITE).map_err(|x| e(&x))?;
    let panels = area.split_evenly((1, 2));
    let (t0, t1) = (data[0].0, data[data.len() - 1].0.max(data[0].0 + 1e-9));
    let pad = 0.03 * (t1 - t0);
    /// (name, colour, points) of one line.
    type Line<'a> = (&'a str, RGBColor, Vec<(f64, f64)>);
    let series: [(&str, Vec<Line>); 2] = [
        (
            "volume (mm³ = µL)",
            vec![("volume", RGBColor(31, 119, 180), data.iter().map(|(t, m)| (*t, m.volume)).collect())],
        ),
        (
            "flat-spot diameter (mm)",
            vec![
                ("bottom", RGBColor(90, 180, 250), data.iter().map(|(t, m)| (*t, m.flat_bottom)).collect()),
                ("top", RGBColor(215, 25, 28), data.iter().map(|(t, m)| (*t, m.flat_top)).collect()),
            ],
        ),
    ];
    for (panel, (title, lines)) in panels.iter().zip(series.iter()) {
        let ymax = lines.iter().flat_map(|l| l.2.iter().map(|p| p.1)).fold(0.0, f64::max) * 1.1 + 1e-9;
        let mut chart = ChartBuilder::on(panel)
            .caption(*title, ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(56)
            .build_cartesian_2d(t0 - pad..t1 + pad, 0.0..ymax)
            .map_err(|x| e(&x))?;
        chart.configure_mesh().x_desc("time").label_style(("sans-serif", 13)).draw().map_err(|x| e(&x))?;
        for (name, colour, pts) in lines {
            let c = *colour;
            chart
                .draw_series(LineSeries::new(pts.clone(), c.stroke_width(2)))
                .map_err(|x| e(&x))?
                .label(*name)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2)));
            chart.draw_series(pts.iter().map(|p| Circle::new(*p, 3, c.filled()))).map_err(|x| e(&x))?;
        }
        crate::output::figures::draw_legend(&mut chart, 13, None)?;
    }
    Ok(())
}
