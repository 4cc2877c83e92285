//! Side-view images (issue #6): render → extract round trips on computed
//! states, photo-like corruptions, the profile CSV, bad input.

use floatdrop::config::Problem;
use floatdrop::sideview::extract::{ExtractOptions, Geometry, extract};
use floatdrop::sideview::render::{RenderOptions, Truth};
use floatdrop::sideview::{Profile, extract_batch};
use image::GrayImage;

fn tempdir(name: &str) -> crate::common::TempDir {
    crate::common::tempdir(&format!("sideview-{name}"))
}

/// The worked example (N = 200) rendered at Ṽ = `v`.
fn rendered(v: f64, opts: &RenderOptions) -> (GrayImage, Truth) {
    floatdrop::run::render(&Problem::worked_example(), Some(v), opts).unwrap()
}

fn options(scale: f64) -> ExtractOptions {
    ExtractOptions { scale: 1.0 / scale, geometry: Geometry::Floating, threshold: None, cut_line: None }
}

/// Errors (volume relative; lengths in px) of an extraction against the truth.
fn errors(img: &GrayImage, truth: &Truth) -> [f64; 5] {
    let m = extract(img, &options(truth.scale)).unwrap().measures;
    let s = truth.scale;
    [
        (m.volume - truth.volume) / truth.volume,
        (m.height - truth.height) * s,
        (m.triple_radius - truth.triple_radius) * s,
        (m.flat_bottom - truth.flat_bottom) * s,
        (m.flat_top - truth.flat_top) * s,
    ]
}

#[test]
fn round_trip_recovers_volume_height_triple_line_and_flat_spot() {
    // A taut lens (Ṽ = 0.84) and the crumpled flat bottom of Ṽ = 0.75, clean
    // and with blur (σ = 1.5 px) and noise (σ = 4 grey levels).
    let clean = RenderOptions::default();
    let degraded = RenderOptions { blur: 1.5, noise: 4.0, seed: 3, ..RenderOptions::default() };
    for v in [0.84, 0.75] {
        for (label, opts) in [("clean", &clean), ("blur+noise", &degraded)] {
            let (img, truth) = rendered(v, opts);
            let [dv, dh, dr, dfb, dft] = errors(&img, &truth);
            println!(
                "Ṽ = {v} {label}: volume {:+.3} %, height {dh:+.2} px, r_T {dr:+.2} px, flat bottom {dfb:+.2} px (true {:.1} px), top {dft:+.2} px",
                100.0 * dv,
                truth.flat_bottom * truth.scale
            );
            assert!(dv.abs() < 5e-3, "volume error {dv}");
            assert!(dh.abs() < 1.0 && dr.abs() < 1.0, "height {dh} px, triple radius {dr} px");
            assert!(dfb.abs() < 2.0 && dft.abs() < 2.0, "flat spots {dfb}, {dft} px");
        }
    }
    // The crumpled bottom is a real flat spot, the taut lens has none.
    assert!(rendered(0.75, &clean).1.flat_bottom > 0.5);
    assert_eq!(rendered(0.84, &clean).1.flat_bottom, 0.0);
}

#[test]
fn photo_like_corruptions_are_tolerated() {
    // Vignetting (30 % darker corners), a specular highlight inside the drop
    // and JPEG compression on top of blur and noise.
    let opts = RenderOptions { blur: 1.0, noise: 3.0, ..RenderOptions::default() };
    let (img, truth) = rendered(0.75, &opts);
    let (w, h) = img.dimensions();
    let mut photo = GrayImage::from_fn(w, h, |x, y| {
        let (u, v) = (x as f64 / w as f64 - 0.5, y as f64 / h as f64 - 0.5);
        let vignette = 1.0 - 0.6 * (u * u + v * v);
        image::Luma([(img.get_pixel(x, y).0[0] as f64 * vignette) as u8])
    });
    let (cx, cy) = (truth.axis_x as i32 - 60, truth.triple_y as i32 - 30);
    imageproc::drawing::draw_filled_circle_mut(&mut photo, (cx, cy), 12, image::Luma([250u8]));
    let mut jpeg = Vec::new();
    image::DynamicImage::ImageLuma8(photo)
        .write_to(&mut std::io::Cursor::new(&mut jpeg), image::ImageFormat::Jpeg)
        .unwrap();
    let decoded = image::load_from_memory(&jpeg).unwrap().to_luma8();
    let [dv, dh, dr, dfb, _] = errors(&decoded, &truth);
    println!("photo-like: volume {:+.3} %, height {dh:+.2} px, r_T {dr:+.2} px, flat {dfb:+.2} px", 100.0 * dv);
    assert!(dv.abs() < 5e-3 && dh.abs() < 1.0 && dr.abs() < 1.5 && dfb.abs() < 2.0);
}

#[test]
fn batch_writes_profiles_that_load_back_and_marks_failed_images() {
    let dir = tempdir("batch");
    let (img, truth) = rendered(0.75, &RenderOptions::default());
    let good = dir.join("drop_t0012.png");
    img.save(&good).unwrap();
    // No drop: a blank frame. Touching the border: the drop cut by a crop.
    let blank = dir.join("blank_t0013.png");
    GrayImage::from_pixel(200, 150, image::Luma([230u8])).save(&blank).unwrap();
    let cropped = dir.join("cropped_t0014.png");
    image::imageops::crop_imm(&img, 0, 0, truth.axis_x as u32, img.height()).to_image().save(&cropped).unwrap();
    let missing = dir.join("missing_t0015.png");
    let out = dir.join("out");
    let results = extract_batch(&[good.clone(), blank, cropped, missing], &options(truth.scale), &out, false).unwrap();
    let status: Vec<bool> = results.iter().map(|r| r.result.is_ok()).collect();
    assert_eq!(status, [true, false, false, false]);
    let reasons: Vec<String> = results.iter().filter_map(|r| r.result.as_ref().err().cloned()).collect();
    assert!(reasons[0].contains("no drop"), "{}", reasons[0]);
    assert!(reasons[1].contains("border"), "{}", reasons[1]);
    assert!(reasons[2].contains("cannot read"), "{}", reasons[2]);
    let csv = std::fs::read_to_string(out.join("measures.csv")).unwrap();
    assert_eq!(csv.lines().count(), 5);
    assert!(csv.lines().nth(1).unwrap().contains(",12,ok,"), "time from the file name: {csv}");
    assert_eq!(csv.lines().filter(|l| l.contains(",failed,")).count(), 3);
    // The profile loads back (the input of fitting), in mm about the axis.
    let profile = Profile::load(&out.join("drop_t0012.png.profile.csv")).unwrap();
    assert!(profile.points.len() > 500);
    let r_max = profile.points.iter().map(|p| p.r).fold(0.0, f64::max);
    assert!((r_max - truth.width / 2.0).abs() < 2.0 / truth.scale, "{r_max}");
    assert!(
        profile.points.iter().any(|p| p.curve == "submerged") && profile.points.iter().any(|p| p.curve == "exposed")
    );
    assert!(out.join("drop_t0012.png.overlay.png").is_file());
    // A malformed profile is rejected naming the file and line.
    let bad = dir.join("bad.csv");
    std::fs::write(&bad, "curve,side,r,z\nexposed,left,0.1,abc\n").unwrap();
    let e = Profile::load(&bad).unwrap_err();
    assert!(e.contains("bad.csv") && e.contains("line 2"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn sessile_and_pendant_geometries_cut_at_the_substrate_and_the_needle() {
    // A sessile drop: the upper cap of the Ṽ = 0.84 lens resting on a dark
    // substrate below the triple line; a pendant drop: the lower cap
    // hanging from a dark needle reaching the top border.
    let (img, truth) = rendered(0.84, &RenderOptions::default());
    let (w, h) = img.dimensions();
    let ty = truth.triple_y.round() as u32;
    let sessile = GrayImage::from_fn(w, h, |x, y| if y >= ty { image::Luma([30u8]) } else { *img.get_pixel(x, y) });
    let mut o = options(truth.scale);
    o.geometry = Geometry::Sessile;
    let ex = extract(&sessile, &o).unwrap();
    assert!((ex.cut_y - ty as f64).abs() <= 1.0, "substrate at {} vs {ty}", ex.cut_y);
    assert!((ex.measures.triple_radius - truth.triple_radius).abs() * truth.scale < 2.0);
    let ax = truth.axis_x;
    let pendant = GrayImage::from_fn(w, h, |x, y| {
        let needle = y < ty && (x as f64 + 0.5 - ax).abs() < 20.0;
        if y < ty && !needle {
            image::Luma([235u8])
        } else if needle {
            image::Luma([30u8])
        } else {
            *img.get_pixel(x, y)
        }
    });
    o.geometry = Geometry::Pendant;
    let ex = extract(&pendant, &o).unwrap();
    assert!((ex.cut_y - ty as f64).abs() <= 2.0, "needle tip at {} vs {ty}", ex.cut_y);
}

#[test]
fn a_photo_from_a_tilted_camera_is_levelled_and_measured_as_a_level_one() {
    // The crumpled Ṽ = 0.75 (flat bottom) with blur and noise, photographed
    // with the camera rolled by θ: the oil surface's slope gives θ, and the
    // levelled photo the measures of a level one. Uncorrected, 1° put a
    // 0.2-ℓ flat spot on the top and 3° lost the oil surface.
    let opts = RenderOptions { blur: 1.5, noise: 4.0, seed: 5, ..RenderOptions::default() };
    let (img, truth) = rendered(0.75, &opts);
    for degrees in [0.5f64, 2.0, -4.0] {
        let theta = degrees.to_radians();
        let centre = (truth.axis_x as f32 + 37.0, truth.triple_y as f32 - 21.0);
        let photo = floatdrop::sideview::extract::levelled(&img, -theta, centre);
        let ex = extract(&photo, &options(truth.scale)).unwrap();
        let [dv, dh, dr, dfb, dft] = errors(&photo, &truth);
        println!(
            "θ = {degrees}°: found {:.4}°, volume {:+.3} %, height {dh:+.2} px, r_T {dr:+.2} px, flat {dfb:+.2} / {dft:+.2} px",
            ex.tilt.to_degrees(),
            100.0 * dv
        );
        assert!((ex.tilt - theta).abs() < 0.02f64.to_radians(), "tilt {} against {degrees}°", ex.tilt.to_degrees());
        assert!(dv.abs() < 5e-3, "volume error {dv}");
        assert!(dh.abs() < 1.0 && dr.abs() < 1.0, "height {dh} px, triple radius {dr} px");
        assert!(dfb.abs() < 2.0 && dft.abs() < 2.0, "flat spots {dfb}, {dft} px");
    }
    // A level photo is taken as it is.
    assert_eq!(extract(&img, &options(truth.scale)).unwrap().tilt, 0.0);
}

#[test]
fn a_hair_taken_for_one_corner_is_outvoted_by_the_other_sides_corner() {
    // A hair on the right outline 60 px below the triple line (a fibre, a
    // scratch on the cell) is a sharper bulge than the rim corner,
    // so the right side's search takes it; the two sides disagree and the
    // oil surface cannot be traced from the window. The right side is then
    // searched near the left corner's row, on the oil surface's level.
    // Before, "no oil surface found".
    let (img, truth) = rendered(0.84, &RenderOptions { blur: 1.0, noise: 2.0, ..RenderOptions::default() });
    let mut photo = img.clone();
    let y = (truth.triple_y + 60.0) as u32;
    let edge = (0..photo.width()).rev().find(|&x| photo.get_pixel(x, y).0[0] < 120).unwrap();
    let hair = imageproc::rect::Rect::at(edge as i32 - 2, y as i32 - 1).of_size(14, 3);
    imageproc::drawing::draw_filled_rect_mut(&mut photo, hair, image::Luma([40u8]));
    let ex = extract(&photo, &options(truth.scale)).unwrap();
    let dr = (ex.measures.triple_radius - truth.triple_radius) * truth.scale;
    let dy = ex.cut_y - truth.triple_y;
    println!("with the hair: r_T {dr:+.2} px, cut line {dy:+.2} px");
    assert!(dr.abs() < 1.5 && dy.abs() < 1.5, "r_T {dr} px, cut line {dy} px");
}

#[test]
fn a_sheared_silhouette_has_an_ambiguous_axis() {
    // Shear the rendered drop by 0.1 px per row: the rows' midpoints drift
    // over ~20 px, which is not a body of revolution seen from the side.
    let (img, truth) = rendered(0.84, &RenderOptions::default());
    let (w, h) = img.dimensions();
    let sheared = GrayImage::from_fn(w, h, |x, y| {
        let shift = (0.1 * (y as f64 - truth.triple_y)).round() as i64;
        let xs = (x as i64 - shift).clamp(0, w as i64 - 1) as u32;
        *img.get_pixel(xs, y)
    });
    let e = extract(&sheared, &options(truth.scale)).unwrap_err();
    assert!(e.to_string().contains("ambiguous symmetry axis"), "{e}");
}

#[test]
fn the_triple_line_of_a_drop_sunk_deep_is_found_in_the_top_tenth_of_its_height() {
    // γ1 = 1.96 > γ2 = 1.10: the drop hangs in the oil, its triple line
    // 7 % of its height below its top (a random scan's case). The corner
    // search used to look at the middle 80 % of the height only and took a
    // bulge of noise 270 px lower for the corners (triple radius 16 px
    // off); clean, blurred to σ = 4 px and noisy, the triple line must come
    // within 1.5 px.
    let text = "gamma1 = 1.9558\ngamma2 = 1.1026\nbond = 0.336\ndensity_ratio = 0.842\nwall_angle = 0.1248\n\
                container_radius = 2.0\noil_depth = 3.0\nvolume_ratios = []\nelements = 100\n";
    let problem = Problem::from_toml(text, "test").unwrap();
    for (blur, noise) in [(0.0, 0.0), (1.0, 3.0), (4.0, 3.0)] {
        let opts = RenderOptions { blur, noise, seed: 1, ..RenderOptions::default() };
        let (img, t) = floatdrop::run::render(&problem, None, &opts).unwrap();
        let ex = extract(&img, &options(t.scale)).unwrap();
        let (dr, dy) = ((ex.measures.triple_radius - t.triple_radius) * t.scale, ex.cut_y - t.triple_y);
        println!("blur {blur}, noise {noise}: triple radius {dr:+.2} px, row {dy:+.2} px");
        assert!(dr.abs() < 1.5 && dy.abs() < 1.5, "blur {blur}: triple line off by {dr:.2} px in r, {dy:.2} px in z");
    }
}

#[test]
fn an_oil_surface_seen_at_the_wall_above_the_drop_is_not_taken_for_a_tilt() {
    // θw = 0.36: the oil rises to the wall, and a level camera sees the
    // surface at the wall's height along every line of sight — above the
    // drop's top here (a random scan's reference), outside the drop's
    // window. The tilt search looked only at the window's rows, took noise
    // for the surface and "levelled" the photo by −0.17°; searched from the
    // frame's top down to the drop's bottom, the level photo is left as it
    // is and its triple line found to a fraction of a pixel, and the surface
    // traced beside the drop is level on both sides.
    let text = "gamma1 = 2.8768\ngamma2 = 2.2487\nbond = 0.646\ndensity_ratio = 0.253\nwall_angle = 0.3608\n\
                container_radius = 5.0\noil_depth = 2.0\nvolume_ratios = []\nelements = 100\n";
    let problem = Problem::from_toml(text, "test").unwrap();
    let opts = RenderOptions { blur: 1.0, noise: 3.0, seed: 1, ..RenderOptions::default() };
    let (img, t) = floatdrop::run::render(&problem, None, &opts).unwrap();
    let ex = extract(&img, &options(t.scale)).unwrap();
    let dr = (ex.measures.triple_radius - t.triple_radius) * t.scale;
    let side =
        |left: bool| -> Vec<f64> { ex.meniscus.iter().filter(|e| (e.x < ex.axis_x) == left).map(|e| e.y).collect() };
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let (l, r) = (side(true), side(false));
    let above = ex.outline.iter().map(|e| e.y).fold(f64::INFINITY, f64::min) - mean(&l);
    println!(
        "tilt {:.4}°, triple radius {dr:+.2} px; surface rows left {:.2}, right {:.2} ({} / {} columns), {above:.1} px above the drop's top",
        ex.tilt.to_degrees(),
        mean(&l),
        mean(&r),
        l.len(),
        r.len()
    );
    assert!(above > 5.0, "the surface is not above the drop's top: the test no longer covers the case");
    assert_eq!(ex.tilt, 0.0);
    assert!(dr.abs() < 0.5, "triple radius {dr:.2} px off");
    assert!((mean(&l) - mean(&r)).abs() < 0.3, "the surface's two sides at rows {} and {}", mean(&l), mean(&r));
}

#[test]
fn the_oil_surface_trace_is_not_drawn_to_a_darker_band_below_the_drop() {
    // A darker band across the frame below the drop (a support, the cell's
    // floor) makes a brighter-over-darker edge stronger than the oil
    // surface's; the trace's first column is searched above the drop's
    // bottom only, so it still follows the surface, on both sides.
    let opts = RenderOptions { blur: 1.0, noise: 3.0, seed: 3, ..RenderOptions::default() };
    let (img, truth) = rendered(1.0, &opts);
    let clean = extract(&img, &options(truth.scale)).unwrap();
    let bottom = clean.outline.iter().map(|e| e.y).fold(0.0, f64::max) as u32;
    let mut photo = img.clone();
    for y in bottom + 20..photo.height() {
        for x in 0..photo.width() {
            photo.put_pixel(x, y, image::Luma([150u8]));
        }
    }
    let ex = extract(&photo, &options(truth.scale)).unwrap();
    let rows = |e: &floatdrop::sideview::extract::Extraction| e.meniscus.iter().map(|p| p.y).collect::<Vec<_>>();
    let (a, b) = (rows(&clean), rows(&ex));
    let off = a.iter().zip(&b).map(|(p, q)| (p - q).abs()).fold(0.0, f64::max);
    println!("{} / {} surface points, at most {off:.3} px from the clean photo's", a.len(), b.len());
    assert!(b.len() > 600 && b.len() == a.len(), "{} surface points, {} in the clean photo", b.len(), a.len());
    assert!(off < 0.5, "the trace left the surface by {off} px");
}

#[test]
fn a_profile_carries_the_silhouettes_volume_not_its_outlines_frusta() {
    // A deflated drop whose caps meet at a sharp corner (a random scan's
    // reference, Ṽ = 0.7): the outline leaves out the rows beside the cut
    // line, and frusta through its points cut the corner's wedge off —
    // 0.4 %, twice `compare`'s volume match, which then found no state for
    // the frame. The profile's volume is the extraction's.
    let text = "gamma1 = 1.5509\ngamma2 = 1.3338\nbond = 0.251\ndensity_ratio = 0.337\nwall_angle = -0.2352\n\
                container_radius = 5.0\noil_depth = 3.0\nyoung = 18.0\npoisson = 0.5\nvolume_ratios = [0.7]\nelements = 100\n";
    let problem = Problem::from_toml(text, "test").unwrap();
    let opts = RenderOptions { blur: 1.0, noise: 3.0, seed: 1, ..RenderOptions::default() };
    let (img, truth) = floatdrop::run::render(&problem, Some(0.7), &opts).unwrap();
    let dir = tempdir("volume");
    let path = dir.join("frame.png");
    img.save(&path).unwrap();
    let out = dir.join("out");
    extract_batch(std::slice::from_ref(&path), &options(truth.scale), &out, false).unwrap();
    let profile = Profile::load(&out.join("frame.png.profile.csv")).unwrap();
    let frusta = Profile { volume_mm3: None, ..profile.clone() }.volume();
    let (recorded, err) = (profile.volume(), |v: f64| v / truth.volume - 1.0);
    println!("volume: recorded {:+.2e}, frusta {:+.2e} (relative to the truth)", err(recorded), err(frusta));
    assert!(err(recorded).abs() < 2e-4, "recorded {recorded}, truth {}", truth.volume);
    assert!(err(frusta) < -2e-3, "the frusta's wedge deficit is gone: {frusta}");
    // A header value that is not a positive number is refused by name.
    let bad = dir.join("bad.csv");
    std::fs::write(&bad, "# floatdrop extract: volume_mm3=-1\ncurve,side,r,z\nexposed,left,0.1,0.2\n").unwrap();
    let e = Profile::load(&bad).unwrap_err();
    assert!(e.contains("bad.csv") && e.contains("volume_mm3"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A random scan's reference (γ1, γ2, Bo, D, θw, R, H; E = 18, ν = 0.5,
/// N = 100) rendered at Ṽ = `v` (blur 1 px, noise 3), extracted: the cut
/// line's row and the triple radius against the truth's, px.
fn triple_line_error(case: [f64; 7], v: f64) -> Result<(f64, f64), String> {
    let [g1, g2, bo, d, tw, rc, h] = case;
    let text = format!(
        "gamma1 = {g1}\ngamma2 = {g2}\nbond = {bo}\ndensity_ratio = {d}\nwall_angle = {tw}\ncontainer_radius = {rc}\n\
         oil_depth = {h}\nyoung = 18.0\npoisson = 0.5\nvolume_ratios = [{v}]\nelements = 100\n"
    );
    let problem = Problem::from_toml(&text, "test").unwrap();
    let opts = RenderOptions { blur: 1.0, noise: 3.0, seed: 1, ..RenderOptions::default() };
    let (img, t) = floatdrop::run::render(&problem, Some(v), &opts).unwrap();
    let ex = extract(&img, &options(t.scale)).map_err(|e| e.to_string())?;
    // A cut at a flat top's rim (the triple line at the silhouette's top)
    // is warned — a dimple would be hidden —, no other.
    let below_top = t.triple_y - ex.outline.iter().map(|e| e.y).fold(f64::INFINITY, f64::min);
    assert_eq!(ex.warnings.is_empty(), below_top > 3.0, "{below_top:.1} px below the top: {:?}", ex.warnings);
    Ok((ex.cut_y - t.triple_y, (ex.measures.triple_radius - t.triple_radius) * t.scale))
}

/// A random scan's reference whose Ṽ = 0.5 hangs 174 px below the oil
/// surface seen at the wall, with a crumpled flat top.
const CRUMPLED_TOP: [f64; 7] = [2.2507, 2.6671, 0.339, 1.719, 0.3278, 5.0, 1.5];

/// Cases (label, reference, Ṽ, bound on the triple radius's error in px):
/// each frame's cut line within 2 px of the triple line's row.
fn assert_triple_lines(cases: &[(&str, [f64; 7], f64, f64)]) {
    for &(label, case, v, radius_bound) in cases {
        let (dy, dr) = triple_line_error(case, v).unwrap();
        println!("{label} (Ṽ = {v}): triple line's row {dy:+.2} px, radius {dr:+.2} px");
        assert!(dy.abs() < 2.0, "{label}: the cut line is {dy:.1} px off the triple line");
        assert!(dr.abs() < radius_bound, "{label}: triple radius {dr:.2} px off");
    }
}

#[test]
fn corners_that_cannot_be_the_triple_line_give_way_to_the_oil_surface() {
    // The triple line lies on the oil surface, which a level camera sees
    // beside the drop at or above it (the highest point of the meniscus
    // outwards). Two deflated frames of a random scan whose corner pairs
    // were taken for the triple line: a drop mostly in air (Ṽ = 0.85) whose
    // flat top's rim lies 240 px above the surface beside it, and a drop
    // hanging below the surface seen at the wall's height (Ṽ = 0.7) with a
    // flat exposed cap at its top, whose crumpled bottom's corners were
    // taken 256 px too low. Their triple lines: near the bottom (found one-
    // sidedly, 10 px above it: the caps there meet at a nearly straight
    // angle, so only the row is well defined — the corner seen is Γ1's bend,
    // 8 px outside the triple radius) and at the top's rim. And the case
    // that keeps its corners: a drop hanging below that surface (here 174 px
    // below it) with a crumpled flat top, whose triple line is the wider
    // pair of corners lower down, thin lips the meniscus pulls out.
    let cases = [
        ("flat top in air", [1.2934, 2.178, 1.111, 0.515, -0.0556, 5.0, 2.0], 0.85, f64::INFINITY),
        ("hanging, crumpled bottom", [3.4484, 3.172, 3.382, 1.392, 0.3266, 3.0, 1.5], 0.7, 1.5),
        ("hanging, crumpled top", CRUMPLED_TOP, 0.5, 6.0),
    ];
    assert_triple_lines(&cases);
}

#[test]
fn a_triple_line_next_to_the_top_or_the_bottom_is_placed_by_the_oil_surface() {
    // Deflated frames (Ṽ = 0.7) of a random scan whose triple line lies
    // within the 12 rows of the silhouette's top or bottom where the
    // corner search (bulges 4 and 8 rows away) cannot look; all were
    // refused ("no oil surface found"). 12 px below the top with the
    // surface seen there; 1.2 px above a flat bottom; at the rim of a flat
    // top of a drop hanging below the surface seen at the wall's height
    // (26 px above it); 6.5 px above the bottom of a drop mostly in air
    // (the caps meeting at a nearly straight angle: the row only); and at
    // Ṽ = 0.5 just below the top of a slab hanging below the surface seen
    // at the wall, whose exposed cap is a shallow dome (its rim a shallow
    // corner: the radius to 6 px; the top row is not wide enough for a
    // flat top's rim). And the first case at Ṽ = 0.5, its flat top flush
    // with the surface seen beside it: the top's rim, where the bulge
    // search had taken the neck 194 px lower (the radius to 10 px: the
    // flank flares out to the rim in a lip thinner than the blur).
    let cases = [
        ("flat top flush with the surface", [1.8772, 1.462, 0.193, 2.089, -0.3247, 5.0, 1.5], 0.5, 12.0),
        ("below the top", [1.8772, 1.462, 0.193, 2.089, -0.3247, 5.0, 1.5], 0.7, 2.0),
        ("above a flat bottom", [1.9531, 2.5662, 0.236, 1.967, -0.2965, 2.0, 2.0], 0.7, 5.0),
        ("rim of a hanging drop", [1.4462, 1.3827, 2.241, 1.769, -0.3176, 5.0, 3.0], 0.7, 1.5),
        ("above a bottom in air", [1.2934, 2.178, 1.111, 0.515, -0.0556, 5.0, 2.0], 0.7, f64::INFINITY),
        ("shallow dome's rim", [2.8768, 2.2487, 0.646, 0.253, 0.3608, 5.0, 2.0], 0.5, 7.0),
    ];
    assert_triple_lines(&cases);
}

#[test]
fn the_triple_line_is_placed_at_the_tip_of_a_lip_thinner_than_the_blur() {
    // A random scan's film at Ṽ = 0.3 (thirty-eighth session): a flat,
    // deflated drop whose caps meet in a thin wedge at the triple line.
    // Its last 9 px are thinner than the threshold sees through the blur,
    // and the triple radius came out 9.4 px short, the width 16.9 px. The
    // lip's thickness per column beyond the silhouette falls linearly to
    // its tip, which places the triple line.
    let text = "gamma1 = 2.013\ngamma2 = 2.3454\nbond = 2.45\ndensity_ratio = 0.5084\nwall_angle = -0.7982\n\
                container_radius = 5.9749\noil_depth = 2.1904\nyoung = 19.9924\npoisson = 0.2324\n\
                volume_ratios = [0.3]\nelements = 100\n";
    let (_, [dr, dw, _], _) = film(text, 0.3, 150.0);
    assert!(dr.abs() < 1.5 && dw.abs() < 3.0, "triple radius {dr:.2} px, width {dw:.2} px off");
}

#[test]
fn a_lip_longer_than_the_first_span_is_followed_to_its_tip() {
    // A random scan's film at Ṽ = 0.4 rendered at 300 px/ℓ (render's
    // default; thirty-ninth session): the caps' wedge reaches ≈ 20 px
    // beyond the silhouette, past the first 14 columns of the lip's fit,
    // whose background column lay inside the lip; the triple radius came
    // out 10.4 px short, the width 18.7 px. A span chosen by a long fit
    // (background 144 px out, its drift fitted) places it.
    let text = "gamma1 = 2.4923\ngamma2 = 2.4105\nbond = 1.9149\ndensity_ratio = 0.7498\nwall_angle = -0.5664\n\
                container_radius = 3.6888\noil_depth = 2.2658\nyoung = 37.1453\npoisson = 0.4722\n\
                volume_ratios = [0.4]\nelements = 100\n";
    let (_, [dr, dw, _], _) = film(text, 0.4, 300.0);
    assert!(dr.abs() < 2.5 && dw.abs() < 3.0, "triple radius {dr:.2} px, width {dw:.2} px off");
}

#[test]
fn the_surface_beside_a_hanging_drop_is_read_past_its_lips() {
    // A random scan's heavy drop (D = 1.2) at Ṽ = 0.4, 300 px/ℓ
    // (thirty-ninth session): it hangs below the surface the camera sees
    // at the wall's height, its flat top ending in lips ≈ 30 px long. The
    // columns 12 px beside the silhouette crossed one lip and not the
    // other, the sides' surface rows disagreed, and the triple line was
    // taken at the lower outline's sharpest bulge, 143 px from the truth.
    // Columns further out agree: the flat top's rim, warned.
    let text = "gamma1 = 2.6823\ngamma2 = 2.8174\nbond = 1.3819\ndensity_ratio = 1.196\nwall_angle = 0.2044\n\
                container_radius = 3.9101\noil_depth = 2.8814\nyoung = 53.5363\npoisson = 0.4692\n\
                volume_ratios = [0.4]\nelements = 100\n";
    let [dr, dy] = cut_at_flat_top_rim(text, 0.4);
    assert!(dy.abs() < 2.0, "cut line {dy:.2} px off");
    assert!(dr.abs() < 15.0, "triple radius {dr:.2} px off");
}

/// [`film`] at 300 px/ℓ of a drop cut at its flat top's rim (the warning
/// must say so): its triple radius and cut line less the truth's, px.
fn cut_at_flat_top_rim(text: &str, v: f64) -> [f64; 2] {
    let (ex, [dr, _, dy], _) = film(text, v, 300.0);
    assert_eq!(ex.warnings, [floatdrop::sideview::extract::HIDDEN_TOP]);
    [dr, dy]
}

#[test]
fn a_crumpled_bottom_rim_is_not_taken_for_the_triple_line() {
    // The benchmark drop of issues #3 and #4 at Ṽ = 0.8, 150 px/ℓ
    // (thirty-ninth session): the rim of its crumpled bottom patch is a
    // sharper corner of the silhouette than the triple line's, and the
    // cut line was taken there, 117 px below the triple line (r_T 36 px
    // short). That pair lies far below the oil surface seen beside the
    // drop, next to which a sharp pair 1.4 times as wide is the triple
    // line (taken where it is at least 5 % wider).
    let text = "gamma1 = 2.5\ngamma2 = 1.8\nbond = 1.0\ndensity_ratio = 0.6\nwall_angle = -0.12566370614359174\n\
                container_radius = 3.0\noil_depth = 2.0\nyoung = 18.0\npoisson = 0.5\n\
                volume_ratios = [0.8]\nelements = 100\n";
    let (_, [dr, _, dy], _) = film(text, 0.8, 150.0);
    assert!(dy.abs() < 1.5 && dr.abs() < 2.0, "cut line {dy:.2} px, triple radius {dr:.2} px off");
    // At Ṽ = 0.6 (N = 200, 300 px/ℓ) the patch is wide: the pair next to
    // the surface only 1.09 times as wide as its rim (cut 139 px low).
    let (_, [dr, _, dy], _) = film(&text.replace("[0.8]\nelements = 100", "[0.6]\nelements = 200"), 0.6, 300.0);
    assert!(dy.abs() < 1.5 && dr.abs() < 3.0, "Ṽ = 0.6: cut line {dy:.2} px, triple radius {dr:.2} px off");
}

/// The configuration `text` solved to its state at Ṽ = `v`, rendered at
/// `scale` px/ℓ (blur 1 px, noise 3) and extracted: the extraction, its
/// triple radius, width and cut line less the truth's, px, and the truth.
fn film(text: &str, v: f64, scale: f64) -> (floatdrop::sideview::extract::Extraction, [f64; 3], Truth) {
    let problem = Problem::from_toml(text, "test").unwrap();
    let opts = RenderOptions { scale, blur: 1.0, noise: 3.0, seed: 1, ..RenderOptions::default() };
    let (img, t) = floatdrop::run::render(&problem, Some(v), &opts).unwrap();
    let ex = extract(&img, &options(t.scale)).unwrap();
    let m = &ex.measures;
    let errors = [(m.triple_radius - t.triple_radius) * t.scale, (m.width - t.width) * t.scale, ex.cut_y - t.triple_y];
    println!("triple radius {:+.2} px, width {:+.2} px, cut line {:+.2} px", errors[0], errors[1], errors[2]);
    (ex, errors, t)
}

#[test]
fn a_flat_top_hanging_below_the_surface_is_not_cut_at_its_flanks_bulge() {
    // A random scan's heavy drop (D = 1.01, Bo = 2.17) at Ṽ = 0.6, its
    // taut exposed cap flat, 12 px below the surface seen at the wall's
    // height (fortieth session): a pair of corners wider than the top, on
    // Γ2's flank 89 % of the height down, was taken for a triple line under
    // a crumpled flat top (cut 329 px low, r_T +11.5 px). Under a crumpled
    // top the scans' triple lines lay at most 0.6 of the height down; the
    // top's rim is the triple line here (warned as such).
    let text = "gamma1 = 2.6907\ngamma2 = 1.8083\nbond = 2.1729\ndensity_ratio = 1.0138\nwall_angle = 0.0536\n\
                container_radius = 3.6618\noil_depth = 3.4634\nyoung = 48.8796\npoisson = 0.4033\n\
                volume_ratios = [0.6]\nelements = 100\n";
    let [dr, dy] = cut_at_flat_top_rim(text, 0.6);
    assert!(dy.abs() < 1.5 && dr.abs() < 2.0, "cut line {dy:.2} px, triple radius {dr:.2} px off");
}

#[test]
fn a_sunk_drops_shallow_triple_line_is_found_next_to_the_surface() {
    // A random scan's drop sunk deep (D = 0.97, Bo = 1.83) at Ṽ = 0.8,
    // 300 px/ℓ (fortieth session): its triple line, a kink shallower than
    // the corner threshold in the top tenth of its height, on the oil
    // surface, lost to the shallow-corner fallback's largest bulge in the
    // middle 80 %, 40 px down its flank (r_T +60 px). That pair is no
    // corner and lies deep below the surface seen beside the drop: the
    // peak next to the surface is taken.
    let text = "gamma1 = 2.7977\ngamma2 = 1.8349\nbond = 1.8285\ndensity_ratio = 0.9667\nwall_angle = -0.1531\n\
                container_radius = 4.6432\noil_depth = 2.0942\nyoung = 8.2781\npoisson = 0.3412\n\
                volume_ratios = [0.8]\nelements = 100\n";
    let (_, [dr, _, dy], _) = film(text, 0.8, 300.0);
    assert!(dy.abs() < 1.5 && dr.abs() < 3.0, "cut line {dy:.2} px, triple radius {dr:.2} px off");
}

#[test]
fn a_fold_pressed_under_the_meniscus_is_where_the_film_appears_to_meet_it() {
    // A random scan's film at Ṽ = 0.4 (fortieth session): Γ2's fold is
    // pressed under the nearly flat meniscus from the triple line
    // (r = 0.503) out to r ≈ 0.61, so the side view shows the drop
    // meeting the surface there, 32 px beyond the triple line at 300 px/ℓ.
    // The truth's apparent triple line (Γ1 or Γ2 within a pixel of Γ3)
    // must be that corner: extract measures it to the pixel, not r_T.
    let text = "gamma1 = 2.3952\ngamma2 = 1.6048\nbond = 0.2819\ndensity_ratio = 0.5108\nwall_angle = -0.2017\n\
                container_radius = 5.8118\noil_depth = 2.3710\nyoung = 51.7549\npoisson = 0.4707\n\
                volume_ratios = [0.4]\nelements = 100\n";
    for scale in [300.0, 150.0] {
        let (ex, [dr, _, _], t) = film(text, 0.4, scale);
        let hidden = (t.apparent_triple_radius - t.triple_radius) * scale;
        let off = (ex.measures.triple_radius - t.apparent_triple_radius) * scale;
        println!("{scale} px/ℓ: the fold reaches {hidden:.1} px beyond r_T; measured {off:+.2} px from it");
        assert!(hidden > 0.08 * scale && dr > 0.08 * scale, "the fold no longer hides the triple line: {hidden:.1} px");
        // Measured: +1.16 px at 300 px/ℓ, +0.49 px at 150.
        assert!(off.abs() < 2.0, "{scale} px/ℓ: extract's triple radius {off:+.2} px from the apparent one");
    }
}

#[test]
fn the_oil_surface_is_traced_from_beyond_a_lip_the_meniscus_pulls_out() {
    // A random scan's reference at Ṽ = 0.5: Γ2 pressed against Γ1 at the
    // triple line makes a lip about a pixel thin that the meniscus pulls
    // out 22 px beyond the outline's extent. The trace, started 12 px
    // beside the outline at the strongest edge of that column, started on
    // the lip and followed it for 50 columns (64 px rms off the surface in
    // `compare`); started at the strongest step (6 rows either side) it
    // lies on the surface a level camera sees, across the frame.
    let text = "gamma1 = 1.9112\ngamma2 = 2.2008\nbond = 0.072\ndensity_ratio = 0.962\nwall_angle = 0.0991\n\
                container_radius = 5.0\noil_depth = 1.5\nyoung = 18.0\npoisson = 0.5\nvolume_ratios = [0.5]\n\
                elements = 100\n";
    let (sides, rms_px) = traced_surface("lip", text);
    assert!(sides.iter().all(|&n| n > 300), "{sides:?} surface points");
    assert!(rms_px < 0.5, "the surface {rms_px:.1} px rms off");
}

#[test]
fn the_oil_surface_is_traced_where_it_falls_below_the_drops_bottom() {
    // A random scan's reference at Ṽ = 0.5: a drop mostly in air with a
    // flat bottom at the triple line, in a container of radius 2ℓ whose
    // wall the oil meets at θw = −0.30. The surface falls from the drop
    // towards the wall, below the drop's bottom row, where the trace was
    // cut off: 36 and 45 points, 1.8 px rms off in `compare`.
    let text = "gamma1 = 1.9531\ngamma2 = 2.5662\nbond = 0.236\ndensity_ratio = 1.967\nwall_angle = -0.2965\n\
                container_radius = 2.0\noil_depth = 2.0\nyoung = 18.0\npoisson = 0.5\nvolume_ratios = [0.5]\n\
                elements = 100\n";
    let (sides, rms_px) = traced_surface("falling", text);
    assert!(sides.iter().all(|&n| n > 300), "{sides:?} surface points");
    assert!(rms_px < 0.5, "the surface {rms_px:.1} px rms off");
}

/// The configuration `text` (its last state at Ṽ = 0.5) solved, rendered
/// (blur 1 px, noise 3), extracted and compared: the oil-surface points
/// per side and their rms height above the predicted visible surface, px.
fn traced_surface(name: &str, text: &str) -> ([usize; 2], f64) {
    let dir = tempdir(name);
    let config = dir.join("case.toml");
    std::fs::write(&config, text).unwrap();
    let problem = Problem::from_file(&config).unwrap();
    let predicted = dir.join("predicted");
    floatdrop::run::solve(&problem, &predicted, false).unwrap();
    let opts = RenderOptions { blur: 1.0, noise: 3.0, seed: 1, ..RenderOptions::default() };
    let (img, truth) = floatdrop::run::render(&problem, Some(0.5), &opts).unwrap();
    let frame = dir.join("frame.png");
    img.save(&frame).unwrap();
    let out = dir.join("out");
    extract_batch(std::slice::from_ref(&frame), &options(truth.scale), &out, false).unwrap();
    let profile = Profile::load(&out.join("frame.png.profile.csv")).unwrap();
    let states = floatdrop::compare::predicted_states(&predicted).unwrap();
    let ell = 1.0; // mm: 300 px per ℓ at 1/300 mm per px
    let (c, _) = floatdrop::compare::compare_profile(&profile, &frame, None, ell, &states).unwrap();
    let px = truth.scale / ell;
    let sides = ["left", "right"].map(|s| profile.meniscus.iter().filter(|p| p.side == s).count());
    println!(
        "{name}: {sides:?} surface points, {:.3} px rms from the visible surface (outline {:.3} px)",
        c.meniscus_rms_mm * px,
        c.rms_mm * px
    );
    std::fs::remove_dir_all(&dir).unwrap();
    (sides, c.meniscus_rms_mm * px)
}
