//! Synthetic side views of a computed state (`floatdrop render`), the test
//! bench of the extraction pipeline.
//!
//! The camera looks horizontally at the axisymmetric scene, orthographic.
//! The drop's silhouette at height z is |x| ≤ w(z), w the largest radius at
//! which the meridian polygon Γ1 ∪ Γ2 meets the height z (an annular section
//! still hides the whole chord). The oil surface is drawn where a line of
//! sight at lateral offset x sees it: at the highest meniscus point it
//! passes, max over r ∈ [max(|x|, r_T), R] of z3(r)
//! ([`visible_meniscus_height`]), an edge between the air and oil grey levels;
//! the drop is dark in front of both. Pixel values are exact area coverages
//! along x and 8-fold supersampled along z, then optionally blurred
//! (Gaussian, σ in px) and corrupted by seeded Gaussian noise (σ in grey
//! levels); a `.jpg` output adds JPEG artefacts.

use crate::geometry::{EXPOSED, MENISCUS, Point, SUBMERGED, Shape};
use image::{GrayImage, ImageBuffer, Luma};

/// Grey levels (0–255) of the three media.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Levels {
    /// Air (backlight).
    pub air: f32,
    /// Oil (transparent, slightly darker).
    pub oil: f32,
    /// Drop silhouette.
    pub drop: f32,
}

impl Default for Levels {
    fn default() -> Self {
        Self { air: 235.0, oil: 200.0, drop: 40.0 }
    }
}

/// How to render.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct RenderOptions {
    /// Pixels per unit length ℓ.
    pub scale: f64,
    /// Image width, px.
    pub width: u32,
    /// Image height, px.
    pub height: u32,
    /// Gaussian blur σ, px (0: none).
    pub blur: f64,
    /// Gaussian noise σ, grey levels (0: none).
    pub noise: f64,
    /// Noise seed.
    pub seed: u64,
    /// Grey levels.
    pub levels: Levels,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self { scale: 300.0, width: 1280, height: 1024, blur: 0.0, noise: 0.0, seed: 1, levels: Levels::default() }
    }
}

/// What the image shows, in units of ℓ and in pixels (for tests).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Truth {
    /// Pixels per unit length.
    pub scale: f64,
    /// Column of the symmetry axis, px (continuous coordinate: pixel i spans [i, i + 1)).
    pub axis_x: f64,
    /// Row of the triple line, px.
    pub triple_y: f64,
    /// Drop volume.
    pub volume: f64,
    /// Volume of revolution of the silhouette, what `extract` measures
    /// ([`crate::geometry::Shape::silhouette_volume`]; above `volume` where
    /// a dimple or a fold is hidden from the side).
    pub silhouette_volume: f64,
    /// Apex-to-apex height.
    pub height: f64,
    /// Largest silhouette width.
    pub width: f64,
    /// Triple-line radius.
    pub triple_radius: f64,
    /// Radius where the drop appears to meet the oil surface
    /// ([`Shape::apparent_triple_line`] within a pixel): what `extract`
    /// can measure, `triple_radius` unless a fold of Γ2 or a flap of Γ1 on
    /// the meniscus hides the triple line.
    pub apparent_triple_radius: f64,
    /// Row of that point, px.
    pub apparent_triple_y: f64,
    /// Diameter of the flat (crumpled) spot at the bottom, 0 if none.
    pub flat_bottom: f64,
    /// Diameter of the flat spot at the top, 0 if none.
    pub flat_top: f64,
}

/// Half-width of the silhouette at height z (None above or below the drop).
pub fn silhouette_half_width(polygon: &[Point], z: f64) -> Option<f64> {
    let mut w: Option<f64> = None;
    for k in 0..polygon.len() {
        let (a, b) = (polygon[k], polygon[(k + 1) % polygon.len()]);
        if (a.z <= z && b.z > z) || (b.z <= z && a.z > z) {
            let t = (z - a.z) / (b.z - a.z);
            let r = a.r + t * (b.r - a.r);
            w = Some(w.map_or(r, |v: f64| v.max(r)));
        }
    }
    w
}

/// The meridian polygon of the drop: Γ1 from the axis to the triple line,
/// then Γ2 back to the axis.
pub fn drop_polygon(shape: &Shape) -> Vec<Point> {
    let mut p = shape.curves[EXPOSED].clone();
    p.extend(shape.curves[SUBMERGED].iter().rev().skip(1));
    p
}

/// Height at which a horizontal line of sight at distance r from the axis
/// (r ≥ r_T) sees the oil surface: the highest point of the meniscus
/// polyline `meniscus` (Γ3, from the wall to the triple line) at radii
/// from r out to the wall — the line passes them all, in front of the axis
/// and behind it. Where z3 falls from the triple line to the wall this is
/// z3(r); where it rises towards the wall, the wall's height hides the
/// dip nearer the drop. Clamped to the triple line's radius below it.
pub fn visible_meniscus_height(meniscus: &[Point], r: f64) -> f64 {
    // Running maximum from the wall inwards, then the segment holding r.
    let mut highest = f64::NEG_INFINITY;
    for w in meniscus.windows(2) {
        let (a, b) = (w[0], w[1]);
        highest = highest.max(a.z);
        let (lo, hi) = (a.r.min(b.r), a.r.max(b.r));
        if r >= lo && r <= hi && hi > lo {
            return highest.max(a.z + (r - a.r) / (b.r - a.r) * (b.z - a.z));
        }
    }
    if r >= meniscus[0].r { meniscus[0].z } else { meniscus.iter().map(|p| p.z).fold(f64::NEG_INFINITY, f64::max) }
}

/// Render `shape` (the truth's flat-spot diameters given by the caller, from
/// the state's crumpled patches).
pub fn render(shape: &Shape, flat: (f64, f64), opts: &RenderOptions) -> (GrayImage, Truth) {
    let (w, h) = (opts.width as usize, opts.height as usize);
    let s = opts.scale;
    let poly = drop_polygon(shape);
    let ztop = shape.curves[EXPOSED][0].z;
    let zbot = shape.curves[SUBMERGED][0].z;
    let triple = *shape.curves[EXPOSED].last().expect("Γ1 has nodes");
    // Off-grid placement, so that edges do not sit on pixel boundaries.
    let axis_x = 0.5 * w as f64 + 0.3;
    let y_mid = 0.5 * h as f64 + 0.2;
    let z_mid = 0.5 * (ztop + zbot);
    let y_of = |z: f64| y_mid - (z - z_mid) * s;
    let z_of = |y: f64| z_mid - (y - y_mid) / s;
    let mut drop = vec![0.0f64; w * h];
    let mut oil = vec![0.0f64; w * h];
    const SUB: usize = 8;
    let mut max_half: f64 = 0.0;
    for j in 0..h {
        for k in 0..SUB {
            let z = z_of(j as f64 + (k as f64 + 0.5) / SUB as f64);
            let Some(half) = silhouette_half_width(&poly, z) else { continue };
            max_half = max_half.max(half);
            let (x0, x1) = (axis_x - half * s, axis_x + half * s);
            let (i0, i1) = (x0.floor().max(0.0) as usize, (x1.ceil() as usize).min(w));
            for i in i0..i1 {
                let overlap = (x1.min(i as f64 + 1.0) - x0.max(i as f64)).max(0.0);
                drop[j * w + i] += overlap / SUB as f64;
            }
        }
    }
    for i in 0..w {
        for k in 0..SUB {
            let x = i as f64 + (k as f64 + 0.5) / SUB as f64;
            let r = ((x - axis_x).abs() / s).max(triple.r);
            let y = y_of(visible_meniscus_height(&shape.curves[MENISCUS], r));
            // Oil below the surface (larger y).
            for j in (y.floor().max(0.0) as usize)..h {
                let f = ((j as f64 + 1.0) - y.max(j as f64)).clamp(0.0, 1.0);
                oil[j * w + i] += f / SUB as f64;
            }
        }
    }
    let lv = opts.levels;
    let mut img: ImageBuffer<Luma<f32>, Vec<f32>> = ImageBuffer::new(opts.width, opts.height);
    for j in 0..h {
        for i in 0..w {
            let (fd, fo) = (drop[j * w + i].min(1.0), oil[j * w + i].min(1.0));
            let back = lv.oil as f64 * fo + lv.air as f64 * (1.0 - fo);
            let v = lv.drop as f64 * fd + back * (1.0 - fd);
            img.put_pixel(i as u32, j as u32, Luma([v as f32]));
        }
    }
    if opts.blur > 0.0 {
        img = imageproc::filter::gaussian_blur_f32(&img, opts.blur as f32);
    }
    let mut gray: GrayImage = ImageBuffer::from_fn(opts.width, opts.height, |i, j| {
        Luma([img.get_pixel(i, j).0[0].round().clamp(0.0, 255.0) as u8])
    });
    if opts.noise > 0.0 {
        imageproc::noise::gaussian_noise_mut(&mut gray, 0.0, opts.noise, opts.seed);
    }
    let apparent = shape.apparent_triple_line(1.0 / s);
    let truth = Truth {
        scale: s,
        axis_x,
        triple_y: y_of(triple.z),
        volume: shape.drop_volume(),
        silhouette_volume: shape.silhouette_volume(),
        height: ztop - zbot,
        width: 2.0 * max_half,
        triple_radius: triple.r,
        apparent_triple_radius: apparent.r,
        apparent_triple_y: y_of(apparent.z),
        flat_bottom: flat.0,
        flat_top: flat.1,
    };
    (gray, truth)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_oil_surface_is_seen_at_the_highest_meniscus_point_of_each_line_of_sight() {
        // Falling from the triple line (r = 1) to the wall (r = 3): z3 itself.
        let falling = [Point::new(3.0, 1.8), Point::new(2.0, 1.9), Point::new(1.0, 2.0)];
        for (r, z) in [(1.0, 2.0), (1.5, 1.95), (2.5, 1.85), (3.0, 1.8), (4.0, 1.8)] {
            assert!((visible_meniscus_height(&falling, r) - z).abs() < 1e-14, "r = {r}");
        }
        // A dip between the drop and a higher wall: the wall's height hides
        // it from every line of sight that passes the wall higher up.
        let dip = [Point::new(3.0, 2.1), Point::new(2.0, 1.9), Point::new(1.0, 2.0)];
        for (r, z) in [(1.0, 2.1), (1.5, 2.1), (2.5, 2.1), (3.0, 2.1)] {
            assert!((visible_meniscus_height(&dip, r) - z).abs() < 1e-14, "r = {r}");
        }
        // Rising above the wall towards the drop, with a bump beyond it.
        let bump = [Point::new(3.0, 1.8), Point::new(2.0, 2.2), Point::new(1.5, 1.9), Point::new(1.0, 2.0)];
        for (r, z) in [(2.5, 2.0), (2.0, 2.2), (1.2, 2.2)] {
            assert!((visible_meniscus_height(&bump, r) - z).abs() < 1e-14, "r = {r}");
        }
    }

    #[test]
    fn coverage_integrates_to_the_silhouette_area() {
        // A sphere of radius 1 centred at z = 2 as Γ1 (upper half) and Γ2
        // (lower half); the dark area must be π s² to the supersampling error.
        let n = 400;
        let half = |sign: f64| -> Vec<Point> {
            (0..=n)
                .map(|i| {
                    let t = std::f64::consts::FRAC_PI_2 * i as f64 / n as f64;
                    Point::new(t.sin(), 2.0 + sign * t.cos())
                })
                .collect()
        };
        let meniscus = vec![Point::new(3.0, 2.0), Point::new(1.0, 2.0)];
        let shape = Shape { curves: [half(1.0), half(-1.0), meniscus] };
        // Oil as bright as air: the dark area is the silhouette's.
        let levels = Levels { air: 235.0, oil: 235.0, drop: 40.0 };
        let opts = RenderOptions { scale: 100.0, width: 300, height: 300, levels, ..Default::default() };
        let (img, truth) = render(&shape, (0.0, 0.0), &opts);
        let dark: f64 = img.pixels().map(|p| (235.0 - p.0[0] as f64) / 195.0).sum();
        // Rounding to grey levels is unbiased on average.
        let expected = std::f64::consts::PI * 100.0 * 100.0;
        assert!((dark - expected).abs() / expected < 2e-3, "dark area {dark} vs {expected}");
        assert!((truth.volume - 4.0 / 3.0 * std::f64::consts::PI).abs() < 1e-4);
        assert!((truth.width - 2.0).abs() < 1e-6);
    }
}
