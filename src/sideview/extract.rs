//! Profile extraction from one side-view image (SPEC §7).
//!
//! 0. **Level** (floating drops): the oil surface's slope at columns
//!    mirrored about the drop, (y_R − y_L)/(2d), is the camera's tilt
//!    whatever the meniscus shape; above 0.05° the photo is rotated level
//!    ([`levelled`]) and the steps below run on it.
//! 1. **Background.** Otsu's threshold splits bright from dark; a quadratic
//!    surface B(x, y) is fitted (least squares, every 4th pixel, two passes
//!    dropping pixels below 0.8 B) to the bright pixels, and the image is
//!    divided by it: uneven backlight and vignetting become a flat ≈ 1 (air)
//!    or ≈ 0.85 (oil) background.
//! 2. **Binarise** the normalised image N at Otsu's level (or `threshold`,
//!    a fraction of the background); **clean** by a 1-px opening and
//!    closing; keep the **largest 8-connected component**; **fill holes**
//!    (a specular highlight inside the drop). Sessile drops are cut at the
//!    substrate line, pendant drops below the needle tip, before labelling.
//! 3. **Coverage.** Each pixel near the edge gets the fraction c of it the
//!    drop covers, c = (b − N)/(b − d) (clamped to [−½, 3/2] only, so that
//!    noise averages out), with b the row's background (median of N outside
//!    the drop in that row) and d the drop's level (median of N inside, 3 px
//!    from the edge); interior pixels count 1. Edges along rows (left,
//!    right) and columns (top, bottom) are placed by the coverage sums
//!    across them — exact for a straight edge under any symmetric blur.
//! 4. **Axis**: the median of the rows' edge midpoints; a spread (median
//!    absolute deviation) above 2 px is an ambiguous axis.
//! 5. **Measures.** Volume of each half by Pappus, V = 2π ∬ ρ c dA (ρ the
//!    distance to the axis; exact per pixel for the linear ρ), their mean and
//!    relative difference (asymmetry); height from the column edges; width
//!    from the row edges; **triple line** (floating) at the rim corner on
//!    each side: the row whose edge bulges most beyond the rows 4 above and
//!    below (the caps meet at a corner there), refined as the intersection
//!    of lines fitted to the row edges 2–6 rows above and below (blur rounds
//!    only the corner itself); if no corner is found, where the oil surface
//!    (the strongest horizontal edge beside the drop, followed column by
//!    column towards it and extrapolated quadratically) meets the outline.
//!    The triple line lies on the oil surface, which a level camera sees
//!    beside the drop at or above it (the meniscus' highest point
//!    outwards): corners far above the surface seen beside the drop are a
//!    flat top's rim, not the triple line; a drop hanging below that surface
//!    (or flush with it) with a flat top has its triple line at the top's
//!    rim unless a wider pair of corners lies lower, within three quarters
//!    of the height (the triple line under a crumpled top; warned: a
//!    dimpled exposed cap would not show); and where no
//!    corner pair is found (one within 12 rows of the top or bottom, where
//!    the bulges are not defined) the corners are searched from the
//!    surface's row down (one-sided next to an apex), else the cut is at the
//!    surface's row.
//!    **Flat spots**: the bottom (top) outline over its lowest (highest)
//!    max(4 px, 5 % of the height) is fitted by y = y0 ∓ k max(0, ρ − a)^p,
//!    p = 1 (a flat disc meeting the membrane at a corner, as a crumpled
//!    patch does: no bending stiffness) or p = 2 (joined smoothly), a and p
//!    by least squares (a on a 0.1 px grid); the diameter 2a is reported, 0
//!    when a < 3 px (the flatness tolerance: a spherical cap fits with a ≈ 0).
//! 6. **Oil surface** (floating): traced across the frame beside the drop
//!    ([`meniscus_line`]), the data that determine θw in a fit.

use image::GrayImage;
use imageproc::distance_transform::Norm;
use imageproc::region_labelling::{Connectivity, connected_components};

/// Which line cuts the silhouette (SPEC §7).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Geometry {
    /// A drop floating at the oil surface: both caps visible, split at the surface.
    Floating,
    /// A drop on a substrate: the part above the substrate line.
    Sessile,
    /// A drop hanging from a needle: the part below the needle tip.
    Pendant,
}

/// Extraction settings.
#[derive(Clone, Debug, PartialEq)]
pub struct ExtractOptions {
    /// Millimetres per pixel.
    pub scale: f64,
    /// Geometry of the cut line.
    pub geometry: Geometry,
    /// Threshold as a fraction of the background (None: Otsu).
    pub threshold: Option<f64>,
    /// Row of the cut line (None: detected).
    pub cut_line: Option<f64>,
}

/// Why an image could not be measured.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ExtractError {
    /// No dark object of a useful size.
    #[error("no drop found (largest dark region {area} px)")]
    NoDrop {
        /// Its area.
        area: usize,
    },
    /// The silhouette reaches the image border.
    #[error("the drop touches the image border ({side}); reframe or crop")]
    TouchesBorder {
        /// Which border.
        side: &'static str,
    },
    /// The rows' midpoints disagree.
    #[error("ambiguous symmetry axis: the rows' midpoints scatter by {spread:.1} px (tolerance 2 px)")]
    AmbiguousAxis {
        /// Median absolute deviation of the midpoints, px.
        spread: f64,
    },
    /// The cut line (oil surface, substrate, needle) could not be found.
    #[error("no {what} found; give its row with --cut-line")]
    NoCutLine {
        /// What was looked for.
        what: &'static str,
    },
}

/// One outline point in image coordinates (px, continuous: pixel i spans [i, i+1)).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Edge {
    /// Column.
    pub x: f64,
    /// Row.
    pub y: f64,
}

/// What an image gave: the outline, the axis and cut line, the measures.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Extraction {
    /// Image size.
    pub size: (u32, u32),
    /// Threshold used, as a fraction of the background.
    pub threshold: f64,
    /// Camera tilt corrected, rad (the oil surface's slope in the photo, y
    /// down; 0: taken as level). Coordinates are in the levelled image.
    pub tilt: f64,
    /// The point the photo was rotated about to level it, px.
    pub tilt_centre: (f64, f64),
    /// Axis column, px.
    pub axis_x: f64,
    /// Cut line row at the outline, px (triple line for a floating drop).
    pub cut_y: f64,
    /// Left and right cut points (triple points), px.
    pub cut_points: [Edge; 2],
    /// Outline points (row and column edges), ordered around the drop.
    pub outline: Vec<Edge>,
    /// Measures in mm / mm³.
    pub measures: Measures,
    /// Flat spots: (row, left x, right x) of the bottom and top flat segments, px.
    pub flat_segments: [Option<(f64, f64, f64)>; 2],
    /// The oil surface beside a floating drop, one point per column from
    /// beside the drop outwards ([`meniscus_line`]); empty for other
    /// geometries.
    pub meniscus: Vec<Edge>,
    /// What the photo cannot show (one line each): a flat top's rim taken
    /// for the triple line may hide a dimpled exposed cap.
    pub warnings: Vec<String>,
}

/// Depth below the top, as a fraction of the drop's height, beyond which a
/// pair of corners wider than a hanging drop's flat top is not its triple
/// line (under a crumpled top the triple line lay at most 0.6 of the height
/// down in the scans; deeper, the meniscus would dip most of the drop's
/// height below the surface seen at the wall): a bulge of Γ2's flank or a
/// bottom patch's rim, and the top's rim is the triple line.
const LOWEST_TRIPLE_LINE: f64 = 0.75;

/// Warning of a drop cut at its flat top's rim ([`Extraction::warnings`]).
pub const HIDDEN_TOP: &str = "the triple line is the flat top's rim: a dimpled exposed cap would be hidden \
                              from a side view (the volume then the silhouette's, above the drop's: solve for it \
                              with silhouette_volumes = true, as fit --volumes writes)";

/// Measures of one image (lengths in mm, volumes in mm³ = µL).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Measures {
    /// Mean of the two halves' volumes of revolution.
    pub volume: f64,
    /// Left half's volume of revolution.
    pub volume_left: f64,
    /// Right half's.
    pub volume_right: f64,
    /// (V_right − V_left) / volume.
    pub asymmetry: f64,
    /// Apex-to-apex height.
    pub height: f64,
    /// Largest width.
    pub width: f64,
    /// Triple-line (cut) radius.
    pub triple_radius: f64,
    /// Flat-spot diameter at the bottom (0: none).
    pub flat_bottom: f64,
    /// Flat-spot diameter at the top (0: none).
    pub flat_top: f64,
}

/// The quadratic backlight B(x, y) fitted to the bright pixels.
struct Background {
    coef: [f64; 6],
    centre: (f64, f64),
    inv: (f64, f64),
}

impl Background {
    fn fit(img: &GrayImage) -> Self {
        let (w, h) = img.dimensions();
        let t0 = imageproc::contrast::otsu_level(img) as f64;
        let mut bg = Self {
            coef: [t0.max(1.0), 0.0, 0.0, 0.0, 0.0, 0.0],
            centre: (0.5 * w as f64, 0.5 * h as f64),
            inv: (2.0 / w as f64, 2.0 / h as f64),
        };
        for pass in 0..2 {
            let mut ata = nalgebra::SMatrix::<f64, 6, 6>::zeros();
            let mut atb = nalgebra::SVector::<f64, 6>::zeros();
            for y in (0..h).step_by(4) {
                for x in (0..w).step_by(4) {
                    let v = img.get_pixel(x, y).0[0] as f64;
                    let phi = bg.basis(x, y);
                    let bright = if pass == 0 { v > t0 } else { v > 0.8 * bg.dot(&phi) };
                    if bright {
                        let p = nalgebra::SVector::<f64, 6>::from(phi);
                        ata += p * p.transpose();
                        atb += p * v;
                    }
                }
            }
            if let Some(sol) = ata.lu().solve(&atb) {
                bg.coef.copy_from_slice(sol.as_slice());
            }
        }
        bg
    }

    fn basis(&self, x: u32, y: u32) -> [f64; 6] {
        let (u, v) = ((x as f64 + 0.5 - self.centre.0) * self.inv.0, (y as f64 + 0.5 - self.centre.1) * self.inv.1);
        [1.0, u, v, u * u, u * v, v * v]
    }

    fn dot(&self, phi: &[f64; 6]) -> f64 {
        phi.iter().zip(&self.coef).map(|(a, b)| a * b).sum()
    }

    /// N = I / B over the window [x0, x0 + w) × [y0, y0 + h), every `step`-th pixel.
    fn normalised(&self, img: &GrayImage, (x0, y0, w, h): (u32, u32, u32, u32), step: u32) -> Vec<f32> {
        let mut out = Vec::with_capacity((w / step * h / step) as usize);
        for y in (y0..y0 + h).step_by(step as usize) {
            for x in (x0..x0 + w).step_by(step as usize) {
                let b = self.dot(&self.basis(x, y));
                out.push((img.get_pixel(x, y).0[0] as f64 / b.max(1.0)) as f32);
            }
        }
        out
    }
}

/// Otsu's level of values in [0, 1.5] (256 bins).
fn otsu(values: &[f32]) -> f64 {
    let mut hist = [0u64; 256];
    let bin = |v: f32| ((v / 1.5 * 255.0).clamp(0.0, 255.0)) as usize;
    for &v in values {
        hist[bin(v)] += 1;
    }
    let total: u64 = hist.iter().sum();
    let sum: f64 = hist.iter().enumerate().map(|(i, &c)| i as f64 * c as f64).sum();
    let (mut w0, mut sum0, mut best, mut level) = (0.0, 0.0, -1.0, 0usize);
    for (i, &c) in hist.iter().enumerate() {
        w0 += c as f64;
        sum0 += i as f64 * c as f64;
        let w1 = total as f64 - w0;
        if w0 == 0.0 || w1 == 0.0 {
            continue;
        }
        let (m0, m1) = (sum0 / w0, (sum - sum0) / w1);
        let between = w0 * w1 * (m0 - m1) * (m0 - m1);
        if between > best {
            (best, level) = (between, i);
        }
    }
    (level as f64 + 1.0) / 255.0 * 1.5
}

fn median(v: &mut [f32]) -> Option<f32> {
    if v.is_empty() {
        return None;
    }
    let mid = v.len() / 2;
    v.select_nth_unstable_by(mid, |a, b| a.total_cmp(b));
    Some(v[mid])
}

/// The drop mask: 255 inside.
fn drop_mask(
    n: &[f32],
    w: u32,
    h: u32,
    t: f64,
    opts: &ExtractOptions,
) -> Result<(GrayImage, Option<f64>), ExtractError> {
    let mut mask =
        GrayImage::from_fn(w, h, |x, y| image::Luma([if (n[(y * w + x) as usize] as f64) < t { 255 } else { 0 }]));
    imageproc::morphology::open_mut(&mut mask, Norm::LInf, 1);
    imageproc::morphology::close_mut(&mut mask, Norm::LInf, 1);
    let cut = match (opts.geometry, opts.cut_line) {
        (Geometry::Floating, _) => None,
        (_, Some(c)) => Some(c),
        (Geometry::Sessile, None) => {
            Some(substrate_line(&mask).ok_or(ExtractError::NoCutLine { what: "substrate line" })?)
        }
        (Geometry::Pendant, None) => Some(needle_tip(&mask).ok_or(ExtractError::NoCutLine { what: "needle tip" })?),
    };
    if let Some(c) = cut {
        let keep_above = opts.geometry == Geometry::Sessile;
        for y in 0..h {
            let above = (y as f64 + 0.5) < c;
            if above != keep_above {
                for x in 0..w {
                    mask.put_pixel(x, y, image::Luma([0]));
                }
            }
        }
    }
    let labels = connected_components(&mask, Connectivity::Eight, image::Luma([0u8]));
    let (best, size) = largest_label(&labels).ok_or(ExtractError::NoDrop { area: 0 })?;
    if size < 200 {
        return Err(ExtractError::NoDrop { area: size });
    }
    let mut out =
        GrayImage::from_fn(w, h, |x, y| image::Luma([if labels.get_pixel(x, y).0[0] == best { 255 } else { 0 }]));
    // Fill holes: background components that do not reach the border.
    let inverse = GrayImage::from_fn(w, h, |x, y| image::Luma([255 - out.get_pixel(x, y).0[0]]));
    let bg = connected_components(&inverse, Connectivity::Four, image::Luma([0u8]));
    let mut outer = std::collections::HashSet::new();
    for x in 0..w {
        outer.insert(bg.get_pixel(x, 0).0[0]);
        outer.insert(bg.get_pixel(x, h - 1).0[0]);
    }
    for y in 0..h {
        outer.insert(bg.get_pixel(0, y).0[0]);
        outer.insert(bg.get_pixel(w - 1, y).0[0]);
    }
    for y in 0..h {
        for x in 0..w {
            let l = bg.get_pixel(x, y).0[0];
            if l > 0 && !outer.contains(&l) {
                out.put_pixel(x, y, image::Luma([255]));
            }
        }
    }
    // Touching the border (the needle of a pendant drop and the substrate
    // side of a sessile one are cut away above).
    let on = |x: u32, y: u32| out.get_pixel(x, y).0[0] > 0;
    if (0..w).any(|x| on(x, 0)) {
        return Err(ExtractError::TouchesBorder { side: "top" });
    }
    if (0..w).any(|x| on(x, h - 1)) {
        return Err(ExtractError::TouchesBorder { side: "bottom" });
    }
    if (0..h).any(|y| on(0, y)) {
        return Err(ExtractError::TouchesBorder { side: "left" });
    }
    if (0..h).any(|y| on(w - 1, y)) {
        return Err(ExtractError::TouchesBorder { side: "right" });
    }
    Ok((out, cut))
}

/// The most frequent non-zero label and its pixel count.
fn largest_label(labels: &image::ImageBuffer<image::Luma<u32>, Vec<u32>>) -> Option<(u32, usize)> {
    let mut area: Vec<usize> = Vec::new();
    for p in labels.pixels() {
        let l = p.0[0] as usize;
        if l > 0 {
            if l >= area.len() {
                area.resize(l + 1, 0);
            }
            area[l] += 1;
        }
    }
    area.iter().enumerate().skip(1).max_by_key(|(_, a)| **a).filter(|(_, a)| **a > 0).map(|(l, a)| (l as u32, *a))
}

/// Topmost row of a dark band across ≥ 80 % of the width (a substrate).
fn substrate_line(mask: &GrayImage) -> Option<f64> {
    let (w, h) = mask.dimensions();
    let full = |y: u32| (0..w).filter(|&x| mask.get_pixel(x, y).0[0] > 0).count() as f64 >= 0.8 * w as f64;
    let mut y = h;
    while y > 0 && full(y - 1) {
        y -= 1;
    }
    (y < h).then_some(y as f64)
}

/// First row below the top border where the silhouette widens past 1.15×
/// the needle's width.
fn needle_tip(mask: &GrayImage) -> Option<f64> {
    let (w, h) = mask.dimensions();
    let width = |y: u32| (0..w).filter(|&x| mask.get_pixel(x, y).0[0] > 0).count();
    let needle = width(0);
    if needle == 0 {
        return None;
    }
    (1..h).find(|&y| width(y) as f64 > 1.15 * needle as f64).map(|y| y as f64)
}

/// Coverage field c of the drop (1 inside, clamped to [−0.5, 1.5] in the
/// edge band so that noise averages out rather than biasing), the
/// interior flags (c = 1 by construction, 3 px from the edge) and the
/// drop's grey level (the interior's median).
fn coverage(n: &[f32], mask: &GrayImage) -> (Vec<f32>, Vec<bool>, f32) {
    let (w, h) = mask.dimensions();
    let inner = imageproc::morphology::erode(mask, Norm::LInf, 3);
    let outer = imageproc::morphology::dilate(mask, Norm::LInf, 3);
    let far = imageproc::morphology::dilate(mask, Norm::LInf, 5);
    let mut inside: Vec<f32> =
        inner.enumerate_pixels().filter(|p| p.2.0[0] > 0).map(|(x, y, _)| n[(y * w + x) as usize]).collect();
    let d = median(&mut inside).unwrap_or(0.2);
    // Horizontal extent of the drop, for the rows' background samples.
    let (mut x0, mut x1) = (w, 0);
    for (x, _, p) in mask.enumerate_pixels() {
        if p.0[0] > 0 {
            x0 = x0.min(x);
            x1 = x1.max(x);
        }
    }
    let (lo, hi) = (x0.saturating_sub(40), (x1 + 40).min(w - 1));
    let mut c = vec![0.0f32; (w * h) as usize];
    for y in 0..h {
        let mut samples: Vec<f32> =
            (lo..=hi).filter(|&x| far.get_pixel(x, y).0[0] == 0).map(|x| n[(y * w + x) as usize]).collect();
        let b = median(&mut samples).unwrap_or(1.0);
        for x in 0..w {
            let k = (y * w + x) as usize;
            c[k] = if inner.get_pixel(x, y).0[0] > 0 {
                1.0
            } else if outer.get_pixel(x, y).0[0] > 0 {
                ((b - n[k]) / (b - d).max(1e-3)).clamp(-0.5, 1.5)
            } else {
                0.0
            };
        }
    }
    let interior = inner.pixels().map(|p| p.0[0] > 0).collect();
    (c, interior, d)
}

/// Sub-pixel edges of a scan line of coverages: the drop occupies
/// [first, last) with first = (first fully covered sample) − Σ c before it,
/// and likewise at the end — exact for a straight edge crossing the line,
/// whatever the blur (which conserves coverage).
fn scan_edges(line: &[f32], full: &[bool]) -> Option<(f64, f64)> {
    let first = full.iter().position(|&f| f)?;
    let last = full.iter().rposition(|&f| f)?;
    let before: f64 = line[..first].iter().map(|&v| v as f64).sum();
    let after: f64 = line[last + 1..].iter().map(|&v| v as f64).sum();
    Some((first as f64 - before, last as f64 + 1.0 + after))
}

/// Row edges: per row with drop interior, (left x, right x).
fn row_edges(c: &[f32], inner: &[bool], w: u32, h: u32) -> Vec<Option<(f64, f64)>> {
    (0..h as usize)
        .map(|y| {
            let (a, b) = (y * w as usize, (y + 1) * w as usize);
            scan_edges(&c[a..b], &inner[a..b])
        })
        .collect()
}

/// Column edges: per column with drop interior, (top y, bottom y).
fn column_edges(c: &[f32], inner: &[bool], w: u32, h: u32) -> Vec<Option<(f64, f64)>> {
    (0..w as usize)
        .map(|x| {
            let col: Vec<f32> = (0..h as usize).map(|y| c[y * w as usize + x]).collect();
            let full: Vec<bool> = (0..h as usize).map(|y| inner[y * w as usize + x]).collect();
            scan_edges(&col, &full)
        })
        .collect()
}

/// Oil-surface row at each side of the drop, followed to the outline:
/// returns the two cut points (left, right).
fn oil_surface(n: &[f32], far: &GrayImage, y_est: usize, rows: &[Option<(f64, f64)>]) -> Option<[Edge; 2]> {
    let (w, h) = far.dimensions();
    let grad = |x: u32, y: u32| vertical_edge(n, w, h, x, y, 4);
    let mut out = [Edge { x: 0.0, y: 0.0 }; 2];
    for (side, dir) in [(0usize, -1i64), (1, 1)] {
        // Start 60 px beside the drop at the estimated row; walk towards it.
        let edge_at = |y: f64| -> Option<f64> {
            let (l, r) = rows.get(y as usize).copied().flatten()?;
            Some(if dir < 0 { l } else { r })
        };
        let x_drop = edge_at(y_est as f64)?;
        let mut pts: Vec<(f64, f64)> = Vec::new();
        let mut yc = y_est as i64;
        let start = x_drop as i64 + dir * 60;
        let mut x = start;
        loop {
            if x < 1 || x >= w as i64 - 1 {
                break;
            }
            if far.get_pixel(x as u32, yc.clamp(0, h as i64 - 1) as u32).0[0] > 0 {
                break;
            }
            // Strongest edge within ±3 px of the previous column's, with a parabolic peak.
            let (mut best, mut by) = (0.0f32, yc);
            for y in (yc - 3).max(3)..=(yc + 3).min(h as i64 - 4) {
                let g = grad(x as u32, y as u32).abs();
                if g > best {
                    (best, by) = (g, y);
                }
            }
            let off = peak_offset(grad(x as u32, by as u32 - 1).abs(), best, grad(x as u32, by as u32 + 1).abs());
            pts.push((x as f64 + 0.5, by as f64 + 0.5 + off as f64));
            yc = by;
            x -= dir;
        }
        if pts.len() < 20 {
            return None;
        }
        // Quadratic extrapolation of the last 20 columns to the outline.
        let tail: Vec<(f64, f64)> = pts[pts.len().saturating_sub(20)..].to_vec();
        let x_ref = tail[tail.len() - 1].0;
        let local: Vec<(f64, f64)> = tail.iter().map(|p| (p.0 - x_ref, p.1)).collect();
        let [q0, q1, q2] = quadratic_fit(&local)?;
        let at = |x: f64| q0 + q1 * (x - x_ref) + q2 * (x - x_ref).powi(2);
        let mut y = at(x_ref);
        for _ in 0..4 {
            let xe = edge_at(y).unwrap_or(x_ref);
            y = at(xe);
        }
        out[side] = Edge { x: edge_at(y)?, y };
    }
    Some(out)
}

/// Sub-pixel offset of a peak g0 between its neighbours gm, gp: the
/// vertex of the parabola through the three, within ±½.
fn peak_offset(gm: f32, g0: f32, gp: f32) -> f32 {
    let den = gm - 2.0 * g0 + gp;
    if den.abs() > 1e-9 { (0.5 * (gm - gp) / den).clamp(-0.5, 0.5) } else { 0.0 }
}

/// Vertical edge strength at (x, y) of the normalised image `n` (w × h):
/// the two rows below minus the two above, averaged over the 2k + 1
/// columns x − k … x + k (noise; the meniscus moves by less than a pixel
/// per column); 0 at the border.
fn vertical_edge(n: &[f32], w: u32, h: u32, x: u32, y: u32, k: u32) -> f32 {
    vertical_edge_of(|xx, yy| n[(yy * w + xx) as usize], w, h, x, y, k)
}

/// [`vertical_edge`] of the w × h image whose pixel (x, y) is `at(x, y)`.
fn vertical_edge_of(at: impl Fn(u32, u32) -> f32, w: u32, h: u32, x: u32, y: u32, k: u32) -> f32 {
    if y < 2 || y + 2 >= h || x < k || x + k >= w {
        return 0.0;
    }
    (x - k..=x + k).map(|xx| at(xx, y + 2) + at(xx, y + 1) - at(xx, y - 1) - at(xx, y - 2)).sum::<f32>()
        / (2 * (2 * k + 1)) as f32
}

/// Least strength of the oil surface's edge beside the drop
/// ([`surface_beside`]; normalised grey levels: air over oil at 235 / 200
/// gives ≈ 0.13, noise of σ = 3 grey levels reaches ≈ 0.02).
const SURFACE_EDGE: f32 = 0.04;

/// Row of the oil surface beside the drop, window coordinates (negative
/// above the window): on each side the strongest air-over-oil edge (bright
/// above darker) that `column` finds in the frame's column
/// [`MENISCUS_CLEARANCE`] beyond the widest row edge, from the frame's top
/// down to the drop's bottom (below it a support or the cell's floor may
/// be darker), at least [`SURFACE_EDGE`]; the two sides' mean where they
/// agree within `tol`, else `None`. A level camera sees the surface at the
/// wall's height where the oil rises to the wall: above the drop's window,
/// even above the whole drop.
fn surface_beside(column: &SurfaceColumn, rows: &[Option<(f64, f64)>], axis: f64, tol: f64) -> Option<f64> {
    let half = rows.iter().flatten().map(|&(l, r)| (axis - l).max(r - axis)).fold(0.0, f64::max);
    SURFACE_CLEARANCES.iter().find_map(|&k| {
        let [l, r] = [-1.0, 1.0].map(|dir: f64| column(axis + dir * (half + k * MENISCUS_CLEARANCE)));
        let (l, r) = (l?, r?);
        ((l - r).abs() <= tol).then_some(0.5 * (l + r))
    })
}

/// Distances of [`surface_beside`]'s columns beyond the widest row edge,
/// in [`MENISCUS_CLEARANCE`]s, tried in turn until the two sides agree: a
/// thin lip at the triple line (20–40 px long at 300 px/ℓ) that the
/// nearest columns cross is a stronger edge than the surface, where one
/// side's column meets it and the other's does not.
const SURFACE_CLEARANCES: [f64; 3] = [1.0, 4.0, 8.0];

/// The strongest air-over-oil edge of a frame column at a window abscissa
/// ([`surface_beside`]).
type SurfaceColumn<'a> = dyn Fn(f64) -> Option<f64> + 'a;

/// [`SurfaceColumn`] of the level photo `img` (normalised by `bg`) for the
/// drop's `window`, searched from the frame's top to the window's bottom
/// less its 40 px margin (the drop's bottom).
fn surface_column<'a>(
    img: &'a GrayImage,
    bg: &'a Background,
    window: (u32, u32, u32, u32),
) -> impl Fn(f64) -> Option<f64> + 'a {
    move |x: f64| {
        let (iw, ih) = img.dimensions();
        let x = (window.0 as f64 + x).round();
        if x < 4.0 || x + 4.0 >= iw as f64 {
            return None;
        }
        // The edge kernel reaches two rows below the last searched.
        let bottom = (window.1 + window.3).saturating_sub(40).min(ih);
        let rows = (bottom + 4).min(ih);
        let strip = bg.normalised(img, (x as u32 - 2, 0, 5, rows), 1);
        let at = |xx: u32, yy: u32| strip[(yy * 5 + xx) as usize];
        let (mut best, mut by) = (0.0f32, None);
        for y in 3..bottom.min(rows.saturating_sub(3)) {
            let g = -vertical_edge_of(at, 5, rows, 2, y, 2);
            if g > best {
                (best, by) = (g, Some(y as f64 + 0.5 - window.1 as f64));
            }
        }
        by.filter(|_| best >= SURFACE_EDGE)
    }
}

/// The triple line from the oil surface seen beside the drop (`beside`,
/// its row, [`surface_beside`]) where the corner search found no pair: the
/// triple line lies at or below that row, by at most `hidden` px (the dip
/// of a meniscus that rises to the wall, which a level camera does not
/// see). In order: corners searched in those rows (from the drop's top
/// where the surface is seen above it) on both sides, one-sided next to
/// an apex, agreeing within `tol`; else, with the surface's row
/// inside the silhouette (`y_span` = its top and bottom), the row edges
/// there, where the surface meets the outline; else, with the surface
/// seen above the whole drop, the rim of a flat top ([`top_rim`]): the
/// drop hangs below the wall's meniscus with its triple line at that rim.
/// `None` otherwise.
fn cut_from_surface(
    rows: &[Option<(f64, f64)>],
    beside: Option<f64>,
    (y_top, y_bot): (f64, f64),
    tol: f64,
    hidden: f64,
) -> Option<[Edge; 2]> {
    let y_s = beside.filter(|&y| y <= y_bot + tol)?;
    if let Some(pair) = surface_corners(rows, y_s, (y_top, y_bot), (tol, hidden), 0.0) {
        return Some(pair);
    }
    if y_s >= y_top { row_edges_at(rows, y_s.min(y_bot)) } else { top_rim(rows, y_top) }
}

/// The corner pair at the oil surface's row `y_s` seen beside the drop:
/// corners of sharpness above `least` ([`rim_corner`], one-sided next to
/// an apex) in the rows from `tol` above it to `hidden` below (from the
/// drop's top where the surface is seen above it: a shallow dome's rim
/// lies in the top's `hidden` rows), the two sides within `tol`.
fn surface_corners(
    rows: &[Option<(f64, f64)>],
    y_s: f64,
    (y_top, y_bot): (f64, f64),
    (tol, hidden): (f64, f64),
    least: f64,
) -> Option<[Edge; 2]> {
    let from = y_s.max(y_top);
    let span = ((from - tol + from + hidden) / 2.0, (hidden + tol) / 2.0);
    let corner = |dir: f64| rim_corner(rows, y_top, y_bot, dir, Some(span), true, least);
    let (l, r) = (corner(-1.0)?, corner(1.0)?);
    ((l.y - r.y).abs() <= tol).then_some([l, r])
}

/// The row edges at y: lines through the six rows with edges nearest it
/// (the rows next to an apex have none), as at a needle's tip.
fn row_edges_at(rows: &[Option<(f64, f64)>], y: f64) -> Option<[Edge; 2]> {
    let mut near: Vec<(f64, (f64, f64))> =
        rows.iter().enumerate().filter_map(|(k, e)| e.map(|e| (k as f64 + 0.5, e))).collect();
    near.sort_by(|a, b| (a.0 - y).abs().total_cmp(&(b.0 - y).abs()));
    near.truncate(6);
    let at = |pick: fn(&(f64, f64)) -> f64| -> Option<f64> {
        let pts: Vec<(f64, f64)> = near.iter().map(|(k, e)| (*k, pick(e))).collect();
        line_fit(&pts).map(|(a, b)| a + b * y)
    };
    Some([Edge { x: at(|e| e.0)?, y }, Edge { x: at(|e| e.1)?, y }])
}

/// The rim of a flat top at the silhouette's top row `y_top`: its row
/// edges there ([`row_edges_at`]) where the top is at least half as wide
/// as the widest row (a rounded cap's top is a point).
fn top_rim(rows: &[Option<(f64, f64)>], y_top: f64) -> Option<[Edge; 2]> {
    let widest = rows.iter().flatten().map(|&(l, r)| r - l).fold(0.0, f64::max);
    let top = row_edges_at(rows, y_top)?;
    (top[1].x - top[0].x >= 0.5 * widest).then_some(top)
}

/// The row of the strongest mean vertical edge beside the drop (outside
/// `far`, the drop's mask grown by 6 px): the oil surface's level near the
/// drop; `None` without a clear edge.
fn surface_row(n: &[f32], far: &GrayImage) -> Option<usize> {
    let (w, h) = far.dimensions();
    let mut profile = vec![0.0f64; h as usize];
    for (y, p) in profile.iter_mut().enumerate().skip(1).take(h as usize - 2) {
        let (mut s, mut k) = (0.0, 0);
        for x in (0..w).step_by(2) {
            if far.get_pixel(x, y as u32).0[0] == 0 {
                s += vertical_edge(n, w, h, x, y as u32, 4).abs() as f64;
                k += 1;
            }
        }
        *p = if k > 0 { s / k as f64 } else { 0.0 };
    }
    let (y_est, peak) = profile.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1))?;
    (*peak >= 0.02).then_some(y_est)
}

/// Least-squares quadratic v ↦ a + b v + c v² through (v, w) points.
fn quadratic_fit(pts: &[(f64, f64)]) -> Option<[f64; 3]> {
    if pts.len() < 4 {
        return None;
    }
    least_squares3(pts, |v| [1.0, v, v * v])
}

/// Least-squares coefficients c of w = c · φ(v) over points (v, w), φ
/// three basis functions (normal equations, LU).
fn least_squares3(pts: &[(f64, f64)], phi: impl Fn(f64) -> [f64; 3]) -> Option<[f64; 3]> {
    let mut ata = nalgebra::Matrix3::<f64>::zeros();
    let mut atb = nalgebra::Vector3::<f64>::zeros();
    for &(v, w) in pts {
        let phi = nalgebra::Vector3::from(phi(v));
        ata += phi * phi.transpose();
        atb += phi * w;
    }
    let sol = ata.lu().solve(&atb)?;
    Some([sol[0], sol[1], sol[2]])
}

/// Least-squares line w = a + b v.
fn line_fit(pts: &[(f64, f64)]) -> Option<(f64, f64)> {
    let n = pts.len() as f64;
    if n < 2.0 {
        return None;
    }
    let (mv, mw) = (pts.iter().map(|p| p.0).sum::<f64>() / n, pts.iter().map(|p| p.1).sum::<f64>() / n);
    let svv: f64 = pts.iter().map(|p| (p.0 - mv).powi(2)).sum();
    let svw: f64 = pts.iter().map(|p| (p.0 - mv) * (p.1 - mw)).sum();
    (svv > 0.0).then(|| (mw - svv.recip() * svw * mv, svw / svv))
}

/// How much wider than a corner pair far below the oil surface seen
/// beside the drop a sharp pair next to that surface must be to be taken
/// for the triple line instead ([`extract`]). Far below it lie a crumpled
/// bottom patch's rim, narrower than the triple line above it (scan
/// frames: the pair next to the surface 1.3–1.5 times as wide, the
/// benchmark drop's wide patch at Ṽ = 0.6 and 300 px/ℓ 1.09), and the
/// triple line of a drop below a meniscus that rises to the wall, next to
/// whose visible surface the silhouette has only the bulges where its
/// background changes, narrower than the triple line (ratios below 1:
/// taking every such pair put 23 of 243 frames 60–176 px off; four of
/// 455 frames have ratios 1–1.05).
const NEAR_SURFACE_WIDER: f64 = 1.05;

/// Least sharpness (px) of a rim corner's bulge peak ([`rim_corner`]).
const CORNER_SHARPNESS: f64 = 0.3;

/// The rim corner on the side `dir` (−1 left, +1 right) of a floating
/// lens: the row where the row edge's bulge beyond its neighbours 4 rows
/// away peaks most sharply above the bulges 8 rows up and down (the caps
/// meet at a corner there; elsewhere the outline is smooth, and towards an
/// apex the bulge grows steadily instead of peaking), at least
/// [`CORNER_SHARPNESS`] px, then the intersection of lines fitted to the
/// row edges 2–6 rows above and below it, where blur has not rounded the
/// corner. The whole height is searched: the triple line of a drop sunk
/// deep lies in its top tenth (a search of the middle 80 % took a noise
/// bulge 270 px below it for the corner).
/// With `near = Some((y, tol))` only rows within `tol` of `y` are searched
/// (the other side's corner, when the two sides' searches disagree), any
/// peak counts and there is no shallow-corner fallback.
/// With `one_sided` a row within 12 of the silhouette's top or bottom
/// compares its bulge with the one bulge that exists (a corner next to an
/// apex: a cap a few pixels tall).
fn rim_corner(
    rows: &[Option<(f64, f64)>],
    y_top: f64,
    y_bot: f64,
    dir: f64,
    near: Option<(f64, f64)>,
    one_sided: bool,
    least: f64,
) -> Option<Edge> {
    let edge = |y: usize| rows.get(y).copied().flatten().map(|(l, r)| if dir < 0.0 { -l } else { r });
    let bulge = |y: usize| -> Option<f64> {
        let (a, m, b) = (edge(y.checked_sub(4)?)?, edge(y)?, edge(y + 4)?);
        Some(m - 0.5 * (a + b))
    };
    let (mut lo, mut hi) = (y_top.ceil() as usize + 1, (y_bot.floor() as usize).saturating_sub(1));
    if let Some((y, tol)) = near {
        lo = lo.max((y - tol).max(0.0).floor() as usize);
        hi = hi.min((y + tol).ceil() as usize + 1);
    }
    let mut best: Option<(f64, usize)> = None;
    for y in lo.max(12)..hi {
        let (up, Some(m), down) = (bulge(y - 8), bulge(y), bulge(y + 8)) else { continue };
        let sharp = match (up, down) {
            (Some(up), Some(down)) => m - up.max(down),
            (Some(one), None) | (None, Some(one)) if one_sided => m - one,
            _ => continue,
        };
        if best.is_none_or(|(v, _)| sharp > v) {
            best = Some((sharp, y));
        }
    }
    let (sharp, mut yc) = best?;
    if near.is_some() && sharp <= least {
        return None;
    }
    if sharp < CORNER_SHARPNESS && near.is_none() {
        // A shallow corner (caps meeting at a small angle, γ1 ≈ γ2 ≫ 1):
        // the largest bulge among the middle 80 % of the height.
        let span = y_bot - y_top;
        let (lo, hi) = ((y_top + 0.1 * span).ceil() as usize, (y_bot - 0.1 * span).floor() as usize);
        yc = (lo.max(4)..hi).filter_map(|y| bulge(y).map(|b| (b, y))).max_by(|a, b| a.0.total_cmp(&b.0))?.1;
    }
    let side = |range: std::ops::RangeInclusive<i64>| -> Option<(f64, f64)> {
        let pts: Vec<(f64, f64)> = range
            .filter_map(|k| {
                let y = yc as i64 + k;
                (y >= 0).then(|| edge(y as usize).map(|x| (y as f64 + 0.5, x))).flatten()
            })
            .collect();
        line_fit(&pts)
    };
    let refined = (|| {
        let (a1, b1) = side(-6..=-2)?;
        let (a2, b2) = side(2..=6)?;
        ((b1 - b2).abs() >= 1e-6).then_some((a1, b1, a2, b2))
    })();
    let Some((a1, b1, a2, b2)) = refined else {
        // Next to an apex the rows beyond the corner may be too few for a
        // line: the row edge itself.
        return one_sided.then(|| edge(yc).map(|x| Edge { x: dir * x, y: yc as f64 + 0.5 })).flatten();
    };
    let y = (a2 - a1) / (b1 - b2);
    let x = a1 + b1 * y;
    ((y - (yc as f64 + 0.5)).abs() < 4.0).then_some(Edge { x: dir * x, y })
}

/// Flat-spot half-width a (px) of points (ρ, height above the extreme):
/// least squares of h = h0 + k max(0, ρ − a)^p over a (0.1 px grid) and
/// p ∈ {1, 2} — a crumpled patch meets the rest of the membrane at a
/// corner (p = 1: no bending stiffness), a smooth cap has p = 2 and a ≈ 0.
fn flat_half_width(points: &[(f64, f64)]) -> f64 {
    let rho_max = points.iter().map(|p| p.0).fold(0.0, f64::max);
    let mut best = (f64::INFINITY, 0.0);
    for p in [1, 2] {
        let knots = std::iter::successors(Some(0.0), |a| Some(a + 0.1)).take_while(|&a| a < rho_max);
        let q = |a: f64, rho: f64| (rho - a).max(0.0).powi(p);
        if let Some((res, a, _)) = hinge_fit(points, knots, q, |k| k > 0.0)
            && res < best.0
        {
            best = (res, a);
        }
    }
    best.1
}

/// Least squares of y = y0 + k q(knot, x) over points (x, y) for each
/// knot in turn, q a hinge in x about the knot ([`flat_half_width`]'s
/// flat spot, [`lip_tip`]'s wedge): the first knot of least residual among
/// the determined fits whose slope k `accept` takes, as (residual, knot, k).
fn hinge_fit(
    points: &[(f64, f64)],
    knots: impl Iterator<Item = f64>,
    q: impl Fn(f64, f64) -> f64,
    accept: impl Fn(f64) -> bool,
) -> Option<(f64, f64, f64)> {
    let mut best: Option<(f64, f64, f64)> = None;
    for knot in knots {
        let (mut s1, mut sq, mut sqq, mut sy, mut sqy) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for &(x, y) in points {
            let qx = q(knot, x);
            s1 += 1.0;
            sq += qx;
            sqq += qx * qx;
            sy += y;
            sqy += qx * y;
        }
        let det = s1 * sqq - sq * sq;
        if det.abs() > 1e-12 {
            let k = (s1 * sqy - sq * sy) / det;
            let y0 = (sy - k * sq) / s1;
            let res: f64 = points.iter().map(|&(x, y)| (y - y0 - k * q(knot, x)).powi(2)).sum();
            if res < best.map_or(f64::INFINITY, |b| b.0) && accept(k) {
                best = Some((res, knot, k));
            }
        }
    }
    best
}

/// Least squares of y = y0 + d x + k max(0, knot − x) over points (x, y)
/// for each knot in turn: [`hinge_fit`]'s wedge on a background that
/// drifts linearly (a lip's long span, across which the oil surface's
/// shading changes), as (knot, k) of the first knot of least residual.
fn drifting_hinge_fit(points: &[(f64, f64)], knots: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let mut best: Option<(f64, f64, f64)> = None;
    for knot in knots {
        let Some(c) = least_squares3(points, |x| [1.0, x, (knot - x).max(0.0)]) else { continue };
        let res: f64 = points.iter().map(|&(x, y)| (y - c[0] - c[1] * x - c[2] * (knot - x).max(0.0)).powi(2)).sum();
        if res < best.map_or(f64::INFINITY, |b| b.0) {
            best = Some((res, knot, c[2]));
        }
    }
    best.map(|(_, knot, k)| (knot, k))
}

/// Least camera tilt corrected, rad (0.05°: 0.9 px across 1000 px).
const MIN_TILT: f64 = 8.7e-4;

/// The oil surface's slope angle in a photo of a floating drop, rad (y
/// down; positive: the surface falls to the right): at columns mirrored
/// about the drop's centre, d to its left and right, the strongest vertical
/// edge above the drop window's bottom lies at y_L(d) and y_R(d); the meniscus
/// is symmetric about the axis, so (y_R − y_L)/(2d) is the tilt at every
/// d, whatever the meniscus shape. The median over d (walls, noise and
/// the container's own edges are outliers); `None` with fewer than 20
/// columns on each side or no clear edge.
fn surface_tilt(n: &[f32], w: u32, h: u32, window: (u32, u32, u32, u32)) -> Option<f64> {
    let (x0, y0, ww, wh) = window;
    let axis = x0 as f64 + 0.5 * ww as f64;
    let grad = |x: u32, y: u32| vertical_edge(n, w, h, x, y, 1);
    // From the frame's top down to the drop's bottom: where the surface
    // rises to the wall a line of sight sees it at the wall's height, above
    // the drop's window (its dip next to the drop hidden).
    let strongest = |x: u32| -> Option<f64> {
        let (lo, hi) = (3, (y0 + wh).min(h.saturating_sub(4)));
        let (mut best, mut by) = (0.0f32, lo);
        for y in lo..hi {
            let g = grad(x, y).abs();
            if g > best {
                (best, by) = (g, y);
            }
        }
        (best > 0.02 && by > lo && by + 1 < hi)
            .then(|| by as f64 + 0.5 + peak_offset(grad(x, by - 1).abs(), best, grad(x, by + 1).abs()) as f64)
    };
    let mut slopes: Vec<f32> = Vec::new();
    let mut d = 0.5 * ww as f64 + 2.0;
    while axis - d >= 2.0 && axis + d + 2.0 < w as f64 {
        let (xl, xr) = ((axis - d) as u32, (axis + d) as u32);
        if let (Some(yl), Some(yr)) = (strongest(xl), strongest(xr)) {
            slopes.push(((yr - yl) / (xr as f64 - xl as f64)) as f32);
        }
        d += 2.0;
    }
    if slopes.len() < 20 {
        return None;
    }
    median(&mut slopes).map(|m| (m as f64).atan())
}

/// Extract the outline and measures of one image. A floating drop's photo
/// with the oil surface tilted by more than 0.05° (`surface_tilt`,
/// a camera not level) is first rotated level about the drop (bilinear,
/// edges replicated); the outline, axis and measures are then those of the
/// levelled image, and `tilt` says by how much.
pub fn extract(img: &GrayImage, opts: &ExtractOptions) -> Result<Extraction, ExtractError> {
    let (iw, ih) = img.dimensions();
    let full = (0, 0, iw, ih);
    let bg = Background::fit(img);
    // A floating drop is processed in a window around it (found at half
    // resolution): the morphology and labelling then cost a fraction of the
    // frame. Sessile and pendant cuts need whole rows.
    if opts.geometry != Geometry::Floating || opts.cut_line.is_some() {
        let t = opts.threshold.unwrap_or_else(|| otsu(&bg.normalised(img, full, 2)));
        return extract_in(img, &bg, t, full, opts);
    }
    // One half-resolution normalisation gives Otsu's level, the window and
    // the tilt (a slope does not depend on the resolution).
    let half = bg.normalised(img, full, 2);
    let t = opts.threshold.unwrap_or_else(|| otsu(&half));
    let tilt_in = |half: &[f32], (x, y, w, h): (u32, u32, u32, u32)| {
        surface_tilt(half, iw.div_ceil(2), ih.div_ceil(2), (x / 2, y / 2, w.div_ceil(2), h.div_ceil(2))).unwrap_or(0.0)
    };
    let window = drop_window(&half, iw, ih, t)?;
    let tilt = tilt_in(&half, window);
    if tilt.abs() <= MIN_TILT {
        return extract_in(img, &bg, t, window, opts);
    }
    let centre = (window.0 as f32 + 0.5 * window.2 as f32, window.1 as f32 + 0.5 * window.3 as f32);
    // Once more on the levelled photo: the first estimate's axis is the
    // window's centre, and the meniscus slope there biases it (≈ 1.5 %).
    let level = levelled(img, tilt, centre);
    let half = Background::fit(&level).normalised(&level, full, 2);
    let tilt = tilt + tilt_in(&half, drop_window(&half, iw, ih, t)?);
    let level = levelled(img, tilt, centre);
    let bg = Background::fit(&level);
    let half = bg.normalised(&level, full, 2);
    let mut ex = extract_in(&level, &bg, t, drop_window(&half, iw, ih, t)?, opts)?;
    ex.tilt = tilt;
    ex.tilt_centre = (centre.0 as f64, centre.1 as f64);
    Ok(ex)
}

/// `img` rotated by −`tilt` about `centre` (bilinear, edges replicated):
/// the photo of a camera tilted by `tilt`, levelled.
pub fn levelled<P>(
    img: &image::ImageBuffer<P, Vec<u8>>,
    tilt: f64,
    centre: (f32, f32),
) -> image::ImageBuffer<P, Vec<u8>>
where
    P: image::Pixel<Subpixel = u8> + Send + Sync,
{
    use imageproc::geometric_transformations::{Border, Interpolation, rotate};
    rotate(img, centre, -tilt as f32, Interpolation::Bilinear, Border::Replicate)
}

/// [`extract`] of a level photo in `window`, frame coordinates out.
fn extract_in(
    img: &GrayImage,
    bg: &Background,
    t: f64,
    window: (u32, u32, u32, u32),
    opts: &ExtractOptions,
) -> Result<Extraction, ExtractError> {
    let (iw, ih) = img.dimensions();
    let n = bg.normalised(img, window, 1);
    let column = surface_column(img, bg, window);
    // Window rows across the whole frame, for a lip longer than the margin.
    let band = |rows: std::ops::Range<i64>| {
        let (gy0, gy1) = ((window.1 as i64 + rows.start).max(0), (window.1 as i64 + rows.end).min(ih as i64));
        let h = (gy1 - gy0).max(0);
        let data = if h > 0 { bg.normalised(img, (0, gy0 as u32, iw, h as u32), 1) } else { Vec::new() };
        Band { data, x0: -(window.0 as i64), y0: gy0 - window.1 as i64, w: iw as i64, h }
    };
    let mut ex = extract_window(&n, window.2, window.3, t, opts, &column, &band)?;
    let (dx, dy) = (window.0 as f64, window.1 as f64);
    ex.size = (iw, ih);
    ex.axis_x += dx;
    ex.cut_y += dy;
    for p in ex.cut_points.iter_mut().chain(ex.outline.iter_mut()) {
        p.x += dx;
        p.y += dy;
    }
    for (y, x0, x1) in ex.flat_segments.iter_mut().flatten() {
        *y += dy;
        *x0 += dx;
        *x1 += dx;
    }
    if opts.geometry == Geometry::Floating {
        ex.meniscus = meniscus_line(img, &ex);
    }
    Ok(ex)
}

/// Columns beside the silhouette where the oil-surface trace starts, px:
/// past the blur of the drop's edge.
pub const MENISCUS_CLEARANCE: f64 = 12.0;

/// The oil surface of a floating drop's photo, traced across the frame:
/// from [`MENISCUS_CLEARANCE`] beside the silhouette's widest point
/// outwards on each side, per column the sub-pixel row of the strongest
/// air-over-oil edge (bright above, darker below; the mean of 5 columns)
/// within 3 px of the previous column's (the first anywhere above the
/// drop's bottom: where the surface rises to the wall, the line of sight
/// sees it at the wall's height, above the triple line); a side ends at the frame or where the edge fades below a
/// quarter of its median over the first 20 columns (a wall, the
/// container's rim). What the camera sees is the highest surface point
/// along each line of sight, which [`crate::sideview::render::visible_meniscus_height`]
/// models.
pub fn meniscus_line(img: &GrayImage, ex: &Extraction) -> Vec<Edge> {
    let (w, h) = img.dimensions();
    // Air above oil (bright over darker) is a negative vertical edge; 5 columns.
    let strength =
        |x: u32, y: i64| -> f32 { -vertical_edge_of(|xx, yy| img.get_pixel(xx, yy).0[0] as f32, w, h, x, y as u32, 2) };
    // The silhouette's extent: the outline leaves out rows where the edge
    // moves fast, such as the lip a meniscus pulls out at the triple line,
    // whose corners are the cut points (which lie within a pixel of the
    // outline's extent at an ordinary corner).
    let extent = |pts: &[Edge]| pts.iter().map(|e| (e.x - ex.axis_x).abs()).fold(0.0, f64::max);
    let (outline, corners) = (extent(&ex.outline), extent(&ex.cut_points));
    let half = if corners > outline + 2.0 { corners } else { outline };
    // A floating drop's bottom lies below the surface beside it: the first
    // column's row is sought above it. The trace then follows the surface
    // wherever it goes, below that row too where it falls to the wall
    // beside a drop mostly in air.
    let bottom = (ex.outline.iter().map(|e| e.y).fold(0.0, f64::max) as i64).min(h as i64 - 4);
    let mut out = Vec::new();
    // The first column's row: the strongest step between the 6 rows above
    // and the 6 below — a lasting change of level, as from air to oil; a
    // thin dark line (a pressed fold's lip that the meniscus pulls out
    // beyond the silhouette, where a trace started on it followed it) is an
    // edge but hardly a step. The trace then follows the edge from there.
    let step = |x: u32, y: i64| -> f32 {
        let band = |from: i64| -> f32 {
            let mut sum = 0.0;
            for yy in from..from + 6 {
                for xx in x - 2..=x + 2 {
                    sum += img.get_pixel(xx, yy as u32).0[0] as f32;
                }
            }
            sum / 30.0
        };
        band(y - 6) - band(y + 1)
    };
    for dir in [-1.0f64, 1.0] {
        let start = ex.axis_x + dir * (half + MENISCUS_CLEARANCE);
        let x0 = start.round() as i64;
        if x0 < 2 || x0 + 2 >= w as i64 {
            continue;
        }
        // Rows down to the drop's bottom, as the trace searches (the bands
        // reach 6 rows further).
        let Some(y0) =
            (8..=bottom.min(h as i64 - 8)).max_by(|&a, &b| step(x0 as u32, a).total_cmp(&step(x0 as u32, b)))
        else {
            continue;
        };
        let (mut y, mut reach) = (y0, 3);
        // A quarter of the median edge over the first 20 columns.
        let (mut strengths, mut fade): (Vec<f32>, Option<f32>) = (Vec::new(), None);
        let mut x = start.round() as i64;
        while x >= 2 && x + 2 < w as i64 {
            let xu = x as u32;
            let (mut best, mut by) = (f32::NEG_INFINITY, y);
            for yy in (y - reach).max(3)..=(y + reach).min(h as i64 - 4) {
                let g = strength(xu, yy);
                if g > best {
                    (best, by) = (g, yy);
                }
            }
            if best <= 0.0 || fade.is_some_and(|f| best < f) {
                break;
            }
            strengths.push(best);
            if strengths.len() == 20 {
                fade = median(&mut strengths).map(|m| 0.25 * m);
            }
            let off = peak_offset(strength(xu, by - 1), best, strength(xu, by + 1));
            out.push(Edge { x: x as f64 + 0.5, y: by as f64 + 0.5 + off as f64 });
            (y, reach) = (by, 3);
            x += dir as i64;
        }
    }
    out
}

/// The window (x0, y0, w, h) of the largest dark region of `half` (the
/// iw × ih frame normalised at half resolution), grown by 40 px; a region
/// touching the frame is an error.
fn drop_window(half: &[f32], iw: u32, ih: u32, t: f64) -> Result<(u32, u32, u32, u32), ExtractError> {
    let (hw, hh) = (iw.div_ceil(2), ih.div_ceil(2));
    let mask = GrayImage::from_fn(hw, hh, |x, y| {
        image::Luma([if (half[(y * hw + x) as usize] as f64) < t { 255 } else { 0 }])
    });
    let labels = connected_components(&mask, Connectivity::Eight, image::Luma([0u8]));
    let (best, size) = largest_label(&labels).ok_or(ExtractError::NoDrop { area: 0 })?;
    if size < 50 {
        return Err(ExtractError::NoDrop { area: 4 * size });
    }
    let (mut x0, mut y0, mut x1, mut y1) = (u32::MAX, u32::MAX, 0, 0);
    for (x, y, p) in labels.enumerate_pixels() {
        if p.0[0] == best {
            (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x), y1.max(y));
        }
    }
    for (hit, side) in [(y0 == 0, "top"), (y1 + 1 >= hh, "bottom"), (x0 == 0, "left"), (x1 + 1 >= hw, "right")] {
        if hit {
            return Err(ExtractError::TouchesBorder { side });
        }
    }
    let (gx0, gy0) = ((2 * x0).saturating_sub(40), (2 * y0).saturating_sub(40));
    let (gx1, gy1) = ((2 * x1 + 42).min(iw), (2 * y1 + 42).min(ih));
    Ok((gx0, gy0, gx1 - gx0, gy1 - gy0))
}

/// Lip thickness (px) summed over the rows within this many of the cut
/// line ([`lip_tip`]).
const LIP_BAND: i64 = 10;

/// Columns beyond the cut point of the background column of [`lip_tip`],
/// per column of its span (the slope's second column at 1.75 times as
/// far): 18 for the first span of [`LIP_SPAN`].
const LIP_BACKGROUND: f64 = 18.0 / 14.0;

/// Columns of a lip's thickness profile fitted by [`lip_tip`] where the
/// long fit finds no lip or one within 10 px; doubled up to
/// [`LIP_SPANS`] spans.
const LIP_SPAN: i64 = 14;

/// Spans of [`lip_tip`]: 14, 28, 56, 112 columns (lips of a deflated drop
/// at 300 px/ℓ reach 20–40 px beyond the silhouette).
const LIP_SPANS: u32 = 4;

/// Largest taper (px of thickness per column) of a lip: the thin wedges
/// where the caps of a flat drop meet taper by 0.25–0.4 px a column,
/// the corners of the silhouette elsewhere by ≈ 1 px and more.
const LIP_TAPER: f64 = 0.6;

/// Least taper (px a column) of the long first fit of [`lip_tip`]: lips
/// taper by 0.08–0.27 px a column there, the meniscus's shading that
/// the background's drift leaves by 0.01–0.02 (a tip 65 px out).
const LIP_MIN_TAPER: f64 = 0.04;

/// Least distance (px) beyond a cut point at which [`lip_tip`]'s tip
/// replaces it: at frames without a thin lip (reference states and
/// shallow deflations) the fit's tip lies 0.8–1.7 px beyond, at the
/// deflated frames' lips 3–10 px.
const LIP_BEYOND: f64 = 2.5;

/// Rows read beyond [`LIP_BAND`]'s on each side by [`lip_tip`]'s
/// background column, shifted along the surface's slope (0.4 over the
/// longest span's 144 columns).
const LIP_SHIFT: i64 = 64;

/// Normalised rows of the whole frame's width next to the cut line, in
/// window coordinates: what [`lip_tip`] reads, as far beside the drop as
/// a lip reaches (the drop window's margin is 40 px).
pub(crate) struct Band {
    data: Vec<f32>,
    /// Window coordinates of the band's first column and row.
    x0: i64,
    y0: i64,
    w: i64,
    h: i64,
}

impl Band {
    /// The normalised value at window pixel (x, y), `None` outside.
    fn at(&self, x: i64, y: i64) -> Option<f64> {
        let (u, v) = (x - self.x0, y - self.y0);
        ((0..self.w).contains(&u) && (0..self.h).contains(&v)).then(|| self.data[(v * self.w + u) as usize] as f64)
    }
}

/// The [`Band`] of window rows `rows` (clipped to the frame) of a frame
/// normalised by `bg`, for the drop `window`.
type BandOf<'a> = dyn Fn(std::ops::Range<i64>) -> Band + 'a;

/// The window rows [`lip_tip`] reads next to a cut point at row `y`: the
/// band within [`LIP_BAND`] (one more for the downward fall) and the
/// background's shifted rows [`LIP_SHIFT`] beyond, as (first, last + 1).
fn lip_rows(y: f64) -> (i64, i64) {
    let yc = y.floor() as i64;
    (yc - LIP_BAND - LIP_SHIFT, yc + LIP_BAND + 2 + LIP_SHIFT)
}

/// Where a lip's wedge closes beyond the cut point `cut` on side `dir`
/// (±1), or `None` where no lip thinner than the blur continues it. The
/// caps of a deflated, flat drop meet in a thin wedge whose last pixels
/// fall below the threshold; its thickness per column — the darkness
/// summed over the rows within [`LIP_BAND`] of the cut line against a
/// background column beyond the span (shifted along the oil surface's
/// slope there; [`LIP_BACKGROUND`]), in units of the drop's darkness —
/// falls linearly to zero at the tip, blurred. From the first column
/// within 3 px of the cut at most 3 px thick (and at least 1 px: a
/// corner's next column is all but empty), a span of columns is fitted
/// by least squares with T = a max(0, u_tip − u) + c (u outward, c the
/// background's offset) over u_tip on a 0.1 px grid; a taper a above
/// [`LIP_TAPER`] is a corner, a hinge shorter than 3 columns or lower than
/// 0.8 px the background's drift next to the meniscus. The span: a first
/// fit over the longest (background 144 px out, beyond any lip, with a
/// linear drift of the background, [`drifting_hinge_fit`]) places a rough
/// tip, and the shortest span whose background lies beyond it is fitted
/// ([`LIP_SPAN`] where the first finds no lip; docs/method.md §5, "A lip
/// thinner than the blur", "A lip longer than the fit's span").
fn lip_tip(band: &Band, cut: Edge, dir: f64, drop_level: f32) -> Option<f64> {
    let yc = cut.y.floor() as i64;
    let (y0, y1) = (yc - LIP_BAND, yc + LIP_BAND);
    // The background column is read shifted along the surface's slope:
    // rows beyond the band's, as far as the slope reaches (`band` holds
    // them within the frame, and may hold more for the other side).
    if band.y0 > y0 || band.y0 + band.h < y1 + 2 {
        return None;
    }
    let (first, end) = lip_rows(cut.y);
    let (first, last) = (first.max(band.y0), (end - 1).min(band.y0 + band.h - 1));
    let at = |x: i64, y: i64| band.at(x, y);
    // The surface's row in a column: the centroid of its downward fall.
    let surface_row = |x: i64| -> Option<f64> {
        let (mut s, mut sw) = (0.0, 0.0);
        for y in y0..y1 {
            let g = at(x, y)? - at(x, y + 1)?;
            if g > 0.0 {
                s += g * (y as f64 + 1.0);
                sw += g;
            }
        }
        (sw > 0.05).then(|| s / sw)
    };
    let step = dir as i64;
    let x0 = cut.x.floor() as i64;
    // The hinge fitted over `span` columns: (the tip from the first column,
    // that column), where its rules hold.
    let fit = |span: i64, drifting: bool| -> Option<(f64, i64)> {
        let reach = LIP_BACKGROUND * span as f64;
        let xt = (cut.x + dir * reach).round() as i64;
        let xt2 = (cut.x + dir * 1.75 * reach).round() as i64;
        let slope = (surface_row(xt2)? - surface_row(xt)?) / (xt2 - xt) as f64;
        let background = |y: f64| -> Option<f64> {
            let yf = y.floor() as i64;
            let t = y - yf as f64;
            let a = |yy: i64| at(xt, yy.clamp(first, last));
            Some((1.0 - t) * a(yf)? + t * a(yf + 1)?)
        };
        let thickness = |x: i64| -> Option<f64> {
            let shift = slope * (x - xt) as f64;
            (y0..=y1)
                .map(|y| {
                    let b = background(y as f64 - shift)?;
                    Some((b - at(x, y)?) / (b - drop_level as f64).max(1e-3))
                })
                .sum()
        };
        let x1 = (-3..=3).map(|k| x0 + k * step).find(|&x| thickness(x).is_some_and(|t| t <= 3.0))?;
        let profile = (0..span).map(|k| Some((k as f64, thickness(x1 + k * step)?))).collect::<Option<Vec<_>>>()?;
        // A lip continues the silhouette at least a pixel thick; where the
        // silhouette ends at a corner, its next column is all but empty.
        if profile[0].1 < 1.0 {
            return None;
        }
        let knots = (0..=10 * span).map(|i| 0.1 * i as f64);
        let (tip, a) = if drifting {
            drifting_hinge_fit(&profile, knots)?
        } else {
            let (_, tip, a) = hinge_fit(&profile, knots, |tip, u| (tip - u).max(0.0), |_| true)?;
            (tip, a)
        };
        let taper = if drifting { LIP_MIN_TAPER..=LIP_TAPER } else { 0.0..=LIP_TAPER };
        (tip >= 3.0 && a * tip >= 0.8 && taper.contains(&a)).then_some((tip, x1))
    };
    // The longest span's background lies beyond any lip; the tip it places
    // (biased by the surface's curvature over so many columns) picks the
    // shortest span whose background column is still beyond the tip.
    let longest = LIP_SPAN << (LIP_SPANS - 1);
    let span = match fit(longest, true) {
        Some((tip, _)) => (0..LIP_SPANS).map(|k| LIP_SPAN << k).find(|&s| tip + 4.0 <= s as f64).unwrap_or(longest),
        None => LIP_SPAN,
    };
    let (tip, x1) = fit(span, false)?;
    Some(x1 as f64 + 0.5 + dir * tip)
}

/// [`extract`] on a normalised window `n` (w × h).
fn extract_window(
    n: &[f32],
    w: u32,
    h: u32,
    t: f64,
    opts: &ExtractOptions,
    surface: &SurfaceColumn,
    band_of: &BandOf,
) -> Result<Extraction, ExtractError> {
    let (mask, cut) = drop_mask(n, w, h, t, opts)?;
    let (c, inner, drop_level) = coverage(n, &mask);
    let rows = row_edges(&c, &inner, w, h);
    let cols = column_edges(&c, &inner, w, h);
    // Axis: median of the midpoints of rows away from the apices.
    let spans: Vec<(usize, f64, f64)> =
        rows.iter().enumerate().filter_map(|(y, r)| r.map(|(l, rr)| (y, l, rr))).collect();
    if spans.is_empty() {
        return Err(ExtractError::NoDrop { area: 0 });
    }
    let widest = spans.iter().map(|s| s.2 - s.1).fold(0.0, f64::max);
    let mut mids: Vec<f32> =
        spans.iter().filter(|s| s.2 - s.1 > 0.3 * widest).map(|s| (0.5 * (s.1 + s.2)) as f32).collect();
    let axis = median(&mut mids).unwrap_or(0.0) as f64;
    let mut dev: Vec<f32> = mids.iter().map(|m| (*m as f64 - axis).abs() as f32).collect();
    let spread = median(&mut dev).unwrap_or(0.0) as f64;
    if spread > 2.0 {
        return Err(ExtractError::AmbiguousAxis { spread });
    }
    // Volumes of revolution of the two halves (px³).
    let (mut vl, mut vr) = (0.0f64, 0.0f64);
    for y in 0..h {
        for x in 0..w {
            let cv = c[(y * w + x) as usize] as f64;
            if cv == 0.0 {
                continue;
            }
            let (x0, x1) = (x as f64, x as f64 + 1.0);
            if x1 <= axis {
                vl += cv * (axis - 0.5 * (x0 + x1));
            } else if x0 >= axis {
                vr += cv * (0.5 * (x0 + x1) - axis);
            } else {
                vl += cv * 0.5 * (axis - x0).powi(2);
                vr += cv * 0.5 * (x1 - axis).powi(2);
            }
        }
    }
    let tau = 2.0 * std::f64::consts::PI;
    let (vl, vr) = (tau * vl, tau * vr);
    // Apices and width.
    let tops: Vec<f64> = cols.iter().flatten().map(|c| c.0).collect();
    let bots: Vec<f64> = cols.iter().flatten().map(|c| c.1).collect();
    let y_top = tops.iter().copied().fold(f64::INFINITY, f64::min);
    let y_bot = bots.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let height = y_bot - y_top;
    // Cut line.
    let mut warnings = Vec::new();
    let cut_points = match (opts.geometry, opts.cut_line) {
        (_, Some(cy)) => {
            let (l, r) = rows
                .get(cy as usize)
                .copied()
                .flatten()
                .ok_or(ExtractError::NoCutLine { what: "drop edge at the given cut line" })?;
            [Edge { x: l, y: cy }, Edge { x: r, y: cy }]
        }
        (Geometry::Floating, None) => {
            // The two corners of one triple line lie on one row (to the
            // tilt a photo may have); apart, a bulge of noise or blur was
            // taken for one of them (or one side found none): then the oil
            // surface is traced to the outline, and where that fails each
            // side is searched again near the other's corner and the
            // pairing on the surface's row beside the drop kept (within
            // the same tolerance).
            let tol = 3.0 + 0.02 * (y_bot - y_top);
            let corner = |dir: f64, near| rim_corner(&rows, y_top, y_bot, dir, near, false, 0.0);
            let (l, r) = (corner(-1.0, None), corner(1.0, None));
            // The surface a level camera sees beside the drop is the
            // highest point of the meniscus outwards, so at or above the
            // triple line, which lies on it: corners far above it on both
            // sides are not the triple line (the rim of a crumpled flat
            // top, say), and where no pair of corners is found the surface
            // places the search (`cut_from_surface`).
            let beside = surface_beside(surface, &rows, axis, tol);
            let hidden = (0.1 * height).max(tol);
            let in_air = |c: &Edge| beside.is_some_and(|y| y - c.y > hidden);
            // Corners far below it (a crumpled bottom patch's rim, sharper
            // than the triple line's corners) give way to a sharp pair next
            // to it that is wider by `NEAR_SURFACE_WIDER`.
            let deep = |c: &Edge| beside.is_some_and(|y| c.y - y > hidden);
            let near_surface = |least| surface_corners(&rows, beside?, (y_top, y_bot), (tol, hidden), least);
            let from_surface = || cut_from_surface(&rows, beside, (y_top, y_bot), tol, hidden);
            // A drop that hangs below the surface a level camera sees
            // (the oil rising to the wall hides its dip), or whose flat top
            // is flush with it (within `tol`), with a flat top:
            // the top's rim is the triple line where no wider pair of
            // corners lies lower down (the meniscus pulls the triple line
            // out; a narrower pair is a crumpled bottom patch's rim, a wider
            // one the triple line under a crumpled flat top).
            let width = |p: &[Edge; 2]| p[1].x - p[0].x;
            let agreeing = match (l, r) {
                (Some(l), Some(r)) if (l.y - r.y).abs() <= tol => Some([l, r]),
                _ => None,
            };
            let hanging_rim = beside.filter(|&y| y < y_top + tol).and_then(|_| top_rim(&rows, y_top)).filter(|rim| {
                agreeing.is_none_or(|c| width(rim) > width(&c) || c[0].y - y_top > LOWEST_TRIPLE_LINE * height)
            });
            if hanging_rim.is_some() {
                warnings.push(HIDDEN_TOP.to_string());
            }
            match (hanging_rim, agreeing) {
                (Some(rim), _) => rim,
                (None, Some([l, r])) if deep(&l) && deep(&r) => {
                    // A deep pair that is no corner (the shallow-corner
                    // fallback's largest bulge, searched in the middle 80 %
                    // of the height) gives way to any peak next to the
                    // surface: a sunk drop's shallow triple-line kink lies
                    // in its top tenth.
                    let shallow = |c: &Edge, dir: f64| {
                        rim_corner(&rows, y_top, y_bot, dir, Some((c.y, 4.0)), false, CORNER_SHARPNESS).is_none()
                    };
                    near_surface(CORNER_SHARPNESS)
                        .filter(|p| p[1].x - p[0].x > NEAR_SURFACE_WIDER * (r.x - l.x))
                        .or_else(|| (shallow(&l, -1.0) && shallow(&r, 1.0)).then(|| near_surface(0.0)).flatten())
                        .unwrap_or([l, r])
                }
                (None, Some([l, r])) if !(in_air(&l) && in_air(&r)) => [l, r],
                (None, Some(_)) => {
                    from_surface().ok_or(ExtractError::NoCutLine { what: "triple line below the corners in air" })?
                }
                (None, None) => {
                    let no_cut = ExtractError::NoCutLine { what: "oil surface" };
                    // The mask grown by 6 px: what lies beside the drop.
                    let far = imageproc::morphology::dilate(&mask, Norm::LInf, 6);
                    let traced = surface_row(n, &far).and_then(|y_surface| {
                        oil_surface(n, &far, y_surface, &rows).or_else(|| {
                            let y = y_surface as f64 + 0.5;
                            let left_led = l.and_then(|l| corner(1.0, Some((l.y, tol))).map(|r2| [l, r2]));
                            let right_led = r.and_then(|r| corner(-1.0, Some((r.y, tol))).map(|l2| [l2, r]));
                            let off = |p: &[Edge; 2]| (0.5 * (p[0].y + p[1].y) - y).abs();
                            [left_led, right_led]
                                .into_iter()
                                .flatten()
                                .filter(|p| off(p) <= tol)
                                .min_by(|a, b| off(a).total_cmp(&off(b)))
                        })
                    });
                    traced.or_else(from_surface).ok_or(no_cut)?
                }
            }
        }
        (Geometry::Sessile | Geometry::Pendant, None) => {
            // The contact line (needle tip): the row edges of the 6 rows
            // nearest the cut, extrapolated linearly to it.
            let y_cut = cut.expect("sessile and pendant masks are cut");
            let near: Vec<&(usize, f64, f64)> = if opts.geometry == Geometry::Sessile {
                spans.iter().rev().take(6).collect()
            } else {
                spans.iter().take(6).collect()
            };
            let at = |pick: fn(&(usize, f64, f64)) -> f64| -> f64 {
                let pts: Vec<(f64, f64)> = near.iter().map(|s| (s.0 as f64 + 0.5, pick(s))).collect();
                line_fit(&pts).map_or(pts[0].1, |(a, b)| a + b * y_cut)
            };
            [Edge { x: at(|s| s.1), y: y_cut }, Edge { x: at(|s| s.2), y: y_cut }]
        }
    };
    // Outline points: row edges where the outline is steep (it moves at
    // most 1 px from row to row), column edges where it is shallow; each
    // scan is accurate across the edge, not along it.
    let steep = |v: &[Option<(f64, f64)>], k: usize, side: usize| -> bool {
        let get = |j: usize| v.get(j).copied().flatten().map(|e| if side == 0 { e.0 } else { e.1 });
        let (Some(here), prev, next) = (get(k), k.checked_sub(1).and_then(get), get(k + 1)) else { return false };
        prev.is_some_and(|p| (p - here).abs() <= 1.0) && next.is_some_and(|n| (n - here).abs() <= 1.0)
    };
    let mut pts: Vec<(f64, f64)> = Vec::new();
    for (y, r) in rows.iter().enumerate() {
        if let Some((l, rr)) = r {
            if steep(&rows, y, 0) {
                pts.push((*l, y as f64 + 0.5));
            }
            if steep(&rows, y, 1) {
                pts.push((*rr, y as f64 + 0.5));
            }
        }
    }
    for (x, e) in cols.iter().enumerate() {
        if let Some((t, b)) = e {
            if steep(&cols, x, 0) {
                pts.push((x as f64 + 0.5, *t));
            }
            if steep(&cols, x, 1) {
                pts.push((x as f64 + 0.5, *b));
            }
        }
    }
    let cut_y = 0.5 * (cut_points[0].y + cut_points[1].y);
    // Flat spots.
    let band = (0.05 * height).max(4.0);
    let mut flat = [0.0f64; 2];
    let mut flat_segments = [None, None];
    for (k, (extreme, sign)) in [(y_bot, -1.0f64), (y_top, 1.0)].into_iter().enumerate() {
        let pts: Vec<(f64, f64)> = cols
            .iter()
            .enumerate()
            .filter_map(|(x, e)| {
                let y = if k == 0 { e.as_ref()?.1 } else { e.as_ref()?.0 };
                let above = sign * (y - extreme);
                (above <= band).then_some(((x as f64 + 0.5 - axis).abs(), above))
            })
            .collect();
        let a = flat_half_width(&pts);
        if a >= 3.0 {
            flat[k] = 2.0 * a;
            flat_segments[k] = Some((extreme, axis - a, axis + a));
        }
    }
    // Outline, ordered by angle about the centre.
    let (xc, yc) = (axis, 0.5 * (y_top + y_bot));
    let mut outline: Vec<Edge> = pts.iter().map(|&(x, y)| Edge { x, y }).collect();
    outline.sort_by(|a, b| (a.y - yc).atan2(a.x - xc).total_cmp(&(b.y - yc).atan2(b.x - xc)));
    let s = opts.scale;
    // A lip thinner than the blur beyond the cut points of a floating drop
    // (not at a flat top's rim): the triple line at its tip.
    let (mut widest, mut triple) = (widest, [cut_points[0].x, cut_points[1].x]);
    if opts.geometry == Geometry::Floating && opts.cut_line.is_none() && warnings.is_empty() {
        // One band of rows for both sides.
        let ([a, b], [c, d]) = (cut_points.map(|p| lip_rows(p.y).0), cut_points.map(|p| lip_rows(p.y).1));
        let band = band_of(a.min(b)..c.max(d));
        for (k, dir) in [(0, -1.0), (1, 1.0)] {
            let beyond = |t: f64| dir * (t - cut_points[k].x) >= LIP_BEYOND;
            if let Some(t) = lip_tip(&band, cut_points[k], dir, drop_level).filter(|&t| beyond(t)) {
                triple[k] = t;
            }
        }
        widest = widest.max(triple[1] - triple[0]);
    }
    let measures = Measures {
        volume: 0.5 * (vl + vr) * s.powi(3),
        volume_left: vl * s.powi(3),
        volume_right: vr * s.powi(3),
        asymmetry: (vr - vl) / (0.5 * (vl + vr)),
        height: height * s,
        width: widest * s,
        triple_radius: 0.5 * (triple[1] - triple[0]) * s,
        flat_bottom: flat[0] * s,
        flat_top: flat[1] * s,
    };
    Ok(Extraction {
        size: (w, h),
        threshold: t,
        tilt: 0.0,
        tilt_centre: (0.0, 0.0),
        axis_x: axis,
        cut_y,
        cut_points,
        outline,
        measures,
        flat_segments,
        meniscus: Vec::new(),
        warnings,
    })
}
