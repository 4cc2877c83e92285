//! Parameter identification from an extracted side-view profile (SPEC §7).
//!
//! Data: the outline points (r_i, z_i) of a profile CSV (mm, z up from the
//! cut line, i.e. from the triple line of a floating drop), taken of the
//! reference state — the drop when the membrane forms, Ṽ = 1, where the
//! drop volume is ℓ³. The length unit is therefore read off the profile:
//! ℓ = V^(1/3) with V its volume of revolution (mean of the two halves).
//!
//! Model: the reference state at parameters θ (the `--free` keys of the
//! configuration, the others fixed), its exposed cap Γ1 and submerged cap
//! Γ2 shifted so that the triple line is at z = 0, and a vertical offset δ
//! (nuisance: the cut line's position in the image). Residuals, in mm:
//!
//! e_i(θ, δ) = ℓ · d_c(i)(|r_i|/ℓ, z_i/ℓ + δ),
//!
//! d_c the signed distance to the polyline of cap c (exposed points to Γ1,
//! submerged ones to Γ2); and for the oil-surface points beside the drop
//! (the profile's `meniscus` curve, when it has one)
//!
//! e_j(θ, δ) = ℓ · (z_j/ℓ + δ − ẑ3(|r_j|/ℓ)),
//!
//! ẑ3(r) = max over r' ∈ [r, R] of z3(r') − z_T, the height at which a level
//! line of sight at distance r from the axis sees the surface
//! ([`visible_meniscus_height`]). θw acts on the drop only through the
//! meniscus, so the drop's outline alone determines it poorly; the surface
//! points determine it (and Bo, through the capillary length). Levenberg–Marquardt on Σ e_i² with a
//! central-difference Jacobian (one reference solve per column and side;
//! δ moves no solve), stopped when the step and the relative change of the
//! cost fall below 1e-9. Standard errors from s²(JᵀJ)⁻¹, s² = Σe²/(n − p):
//! they assume independent residuals, and neighbouring outline points are
//! correlated (a pixel-scale error is shared by neighbours), so they are a
//! lower bound.
//!
//! A `[dimensional]` configuration (SPEC §2's units) is fitted in the same
//! non-dimensional variables: the profile's volume is its V0 (so ℓ, and
//! with the densities and γ3 also Bo, R and h, follow from the photo), and
//! the free keys are named in its units — tension_drop_air = γ1 γ3,
//! tension_drop_oil = γ2 γ3, density_drop = D ρ_ℓ, wall_angle = θw; Bo is
//! not free there, the photo's scale fixes it ([`Free::in_units`]).
//!
//! Reference: Moré, in *Numerical Analysis*, LNM 630 (1978) for the
//! scaled Levenberg–Marquardt method; del Río & Neumann, J. Colloid Interface
//! Sci. 196, 136 (1997) for profile fitting of drops (ADSA).

use crate::config::{Dimensional, Parameters, Problem};
use crate::geometry::{EXPOSED, MENISCUS, Point, SUBMERGED, Shape};
use crate::reference::{self, ReferenceOptions};
use crate::sideview::Profile;
use crate::sideview::render::visible_meniscus_height;

/// A parameter that can be fitted (a key of the configuration).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Free {
    /// γ1.
    Gamma1,
    /// γ2.
    Gamma2,
    /// Bo.
    Bond,
    /// D.
    DensityRatio,
    /// θw.
    WallAngle,
}

impl Free {
    /// All fittable keys.
    pub const ALL: [Free; 5] = [Free::Gamma1, Free::Gamma2, Free::Bond, Free::DensityRatio, Free::WallAngle];

    /// Its configuration key.
    pub fn name(self) -> &'static str {
        match self {
            Free::Gamma1 => "gamma1",
            Free::Gamma2 => "gamma2",
            Free::Bond => "bond",
            Free::DensityRatio => "density_ratio",
            Free::WallAngle => "wall_angle",
        }
    }

    /// Its key in a `[dimensional]` table (`None` for Bo, which a photo's
    /// scale fixes there).
    fn dimensional_key(self) -> Option<&'static str> {
        match self {
            Free::Gamma1 => Some("tension_drop_air"),
            Free::Gamma2 => Some("tension_drop_oil"),
            Free::DensityRatio => Some("density_drop"),
            Free::WallAngle => Some("wall_angle"),
            Free::Bond => None,
        }
    }

    /// Its key in the `[dimensional]` table `d` and the factor from its
    /// non-dimensional value to that key's units: γ3 in mN/m for the
    /// tensions, ρ_ℓ in kg/m³ for the drop's density, 1 for θw (`None` for
    /// Bo).
    pub fn in_units(self, d: &Dimensional) -> Option<(&'static str, f64)> {
        let factor = match self {
            Free::Gamma1 | Free::Gamma2 => d.tension_oil_air,
            Free::DensityRatio => d.density_oil,
            Free::Bond | Free::WallAngle => 1.0,
        };
        self.dimensional_key().map(|k| (k, factor))
    }

    /// Its key: the configuration's, or with `dimensional` the
    /// `[dimensional]` table's.
    fn key(self, dimensional: bool) -> Option<&'static str> {
        if dimensional { self.dimensional_key() } else { Some(self.name()) }
    }

    /// Parse a comma-separated list such as `gamma2,wall_angle` (with
    /// `dimensional`, of a `[dimensional]` table's keys such as
    /// `tension_drop_oil,wall_angle`).
    pub fn parse_list(list: &str, dimensional: bool) -> Result<Vec<Free>, String> {
        let mut out = Vec::new();
        for key in list.split(',').map(str::trim).filter(|k| !k.is_empty()) {
            let f = Free::ALL.into_iter().find(|f| f.key(dimensional) == Some(key)).ok_or_else(|| {
                let names: Vec<_> = Free::ALL.iter().filter_map(|f| f.key(dimensional)).collect();
                let table = if dimensional { " of the [dimensional] table" } else { "" };
                format!("--free {list}: `{key}` is not a fittable key{table} (one of {})", names.join(", "))
            })?;
            if out.contains(&f) {
                return Err(format!("--free {list}: `{key}` given twice"));
            }
            out.push(f);
        }
        if out.is_empty() {
            return Err("--free: name at least one key, e.g. gamma2,wall_angle".into());
        }
        Ok(out)
    }

    fn get(self, p: &Parameters) -> f64 {
        match self {
            Free::Gamma1 => p.gamma1,
            Free::Gamma2 => p.gamma2,
            Free::Bond => p.bond,
            Free::DensityRatio => p.density_ratio,
            Free::WallAngle => p.wall_angle,
        }
    }

    /// Largest change of one Levenberg–Marquardt step from `value`: a
    /// trust region in the parameter's own scale. The scaled damping alone
    /// (λ diag JᵀJ) does not bound a step along a weakly determined
    /// parameter such as θw, which acts on the drop only through the
    /// meniscus. It does not suffice either: fitted jointly from θw = 0,
    /// θw still walked along the γ2–θw valley to the rule's bound ±π/2
    /// (render → extract → fit of 64 random references: rms residuals
    /// above 1 px in 14 fits with the rules alone, 19 with this bound
    /// too) — hence the staged fit of [`fit`].
    fn max_step(self, value: f64) -> f64 {
        match self {
            Free::Gamma1 | Free::Gamma2 => 0.05 * value.abs().max(1.0),
            Free::Bond => 0.2 * value.abs().max(0.5),
            Free::DensityRatio => 0.1 * value.abs().max(0.1),
            Free::WallAngle => 0.1,
        }
    }

    fn set(self, p: &mut Parameters, v: f64) {
        match self {
            Free::Gamma1 => p.gamma1 = v,
            Free::Gamma2 => p.gamma2 = v,
            Free::Bond => p.bond = v,
            Free::DensityRatio => p.density_ratio = v,
            Free::WallAngle => p.wall_angle = v,
        }
    }
}

/// An estimate with its standard error.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Estimate {
    /// Key (`offset` for δ, in units of ℓ).
    pub name: String,
    /// Fitted value.
    pub value: f64,
    /// Standard error (a lower bound, see the module docs).
    pub standard_error: f64,
    /// Starting value.
    pub start: f64,
}

/// The result of a fit.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Fit {
    /// The free parameters, then the offset δ.
    pub estimates: Vec<Estimate>,
    /// The length unit ℓ = V^(1/3) read off the profile, mm.
    pub length_unit_mm: f64,
    /// Root-mean-square residual, mm.
    pub rms_mm: f64,
    /// Largest |residual|, mm.
    pub max_mm: f64,
    /// Outline points used.
    pub points: usize,
    /// Oil-surface points used (the profile's `meniscus` curve; 0 without).
    pub meniscus_points: usize,
    /// Levenberg–Marquardt iterations.
    pub iterations: usize,
    /// Reference solves.
    pub solves: usize,
    /// Correlation coefficients of the estimates (in their order), from
    /// (JᵀJ)⁻¹: near ±1 two parameters trade off along a valley of the
    /// residual and neither is determined alone.
    pub correlations: Vec<Vec<f64>>,
    /// Estimates the profile does not determine (see [`fit`]).
    pub warnings: Vec<String>,
    /// The fitted parameters (the configuration's, with the free ones replaced).
    #[serde(skip)]
    pub parameters: Parameters,
    /// Residual per point, mm, in profile order (for the figure): the
    /// outline's, then the oil surface's.
    #[serde(skip)]
    pub residuals: Vec<f64>,
    /// The fitted caps Γ1, Γ2 (units of ℓ, triple line at z = 0).
    #[serde(skip)]
    pub caps: [Vec<Point>; 2],
    /// The fitted meniscus Γ3 (units of ℓ, triple line at z = 0).
    #[serde(skip)]
    pub meniscus: Vec<Point>,
}

/// Why a fit failed.
#[derive(Debug, thiserror::Error)]
pub enum FitError {
    /// The profile cannot be used.
    #[error("profile: {0}")]
    Profile(String),
    /// No reference state at the starting parameters.
    #[error("no reference state at the starting parameters: {0}")]
    Start(String),
    /// The reference solve failed where the fit needed it.
    #[error("during the fit: {0}")]
    Solve(String),
}

/// Profile points in units of ℓ, and ℓ in mm.
fn scaled_points(profile: &Profile) -> Result<(Vec<(usize, Point)>, f64), FitError> {
    for side in ["left", "right"] {
        let n = profile.points.iter().filter(|p| p.side == side).count();
        if n < 10 {
            return Err(FitError::Profile(format!("{n} points on the {side} side: need at least 10")));
        }
    }
    let volume = profile.volume();
    if volume.is_nan() || volume <= 0.0 {
        return Err(FitError::Profile(format!("volume of revolution {volume} mm³: must be positive")));
    }
    let ell = volume.cbrt();
    let mut out = Vec::with_capacity(profile.points.len() + profile.meniscus.len());
    for p in &profile.points {
        let cap = if p.curve == "exposed" { EXPOSED } else { SUBMERGED };
        out.push((cap, Point::new(p.r.abs() / ell, p.z / ell)));
    }
    out.extend(profile.meniscus.iter().map(|p| (MENISCUS, Point::new(p.r.abs() / ell, p.z / ell))));
    if !out.iter().any(|(c, _)| *c == EXPOSED) || !out.iter().any(|(c, _)| *c == SUBMERGED) {
        return Err(FitError::Profile("needs points on both the exposed and the submerged cap".into()));
    }
    Ok((out, ell))
}

/// Signed distance from `p` to the polyline `curve` (positive to the left
/// of its direction, axis → triple line).
pub fn signed_distance(curve: &[Point], p: Point) -> f64 {
    let mut best = (f64::INFINITY, 0.0);
    for w in curve.windows(2) {
        let (a, b) = (w[0], w[1]);
        let (dr, dz) = (b.r - a.r, b.z - a.z);
        let len2 = dr * dr + dz * dz;
        let t = (((p.r - a.r) * dr + (p.z - a.z) * dz) / len2).clamp(0.0, 1.0);
        let (qr, qz) = (a.r + t * dr - p.r, a.z + t * dz - p.z);
        let d2 = qr * qr + qz * qz;
        if d2 < best.0 {
            let cross = dr * (p.z - a.z) - dz * (p.r - a.r);
            best = (d2, cross.signum());
        }
    }
    best.1 * best.0.sqrt()
}

/// Distance from an outline point `p` to the side view's `outline` of a
/// computed drop ([`crate::geometry::silhouette_outline`] of its caps),
/// positive outside the drop. The point's label (above or below the cut
/// line) does not enter: a flat top or bottom at the triple line's height
/// straddles the cut, and half of it measured against the other cap gave
/// a scan frame 7.8 px rms in `compare`; and a dimple hidden under the
/// silhouette's lid is not what the photo shows.
pub fn outline_distance(outline: &[Point], p: Point) -> f64 {
    // Inside or outside by the crossings of a ray towards +r (the outline
    // closed along the axis), not by the nearest segment's side, which is
    // ambiguous at a vertex both neighbours are nearest at (a waist of the
    // outline at the triple line, its lid's rim).
    let crossings = outline
        .windows(2)
        .filter(|w| {
            let (a, b) = (w[0], w[1]);
            (a.z > p.z) != (b.z > p.z) && p.r < a.r + (b.r - a.r) * (p.z - a.z) / (b.z - a.z)
        })
        .count();
    let d = signed_distance(outline, p).abs();
    if crossings % 2 == 1 { -d } else { d }
}

/// `base` with the `free` parameters set to `theta`.
fn with_free(base: &Parameters, free: &[Free], theta: &[f64]) -> Parameters {
    let mut p = base.clone();
    for (f, v) in free.iter().zip(theta) {
        f.set(&mut p, *v);
    }
    p
}

/// The caps and the meniscus of a reference state with the triple line at z = 0.
fn curves(shape: &Shape) -> [Vec<Point>; 3] {
    let zt = shape.triple().z;
    [EXPOSED, SUBMERGED, MENISCUS].map(|c| shape.curves[c].iter().map(|q| Point::new(q.r, q.z - zt)).collect())
}

/// Fit the `free` parameters of `problem` (its values are the start) to
/// `profile`. With θw free beside others, the others are fitted first at
/// the start's θw, then all from there: θw acts on the drop only through
/// the meniscus, and from a start off in γ2 the joint fit followed the
/// γ2–θw valley to θw's bound (render → extract → fit of 64 random
/// references, γ2 started 0.1 high, θw at 0: rms residuals up to 115 px
/// joint, at most 0.33 px staged). Estimates whose standard error exceeds
/// their parameter's step scale or that end at a rule's bound are named in
/// [`Fit::warnings`]: the profile does not determine them.
pub fn fit(problem: &Problem, profile: &Profile, free: &[Free]) -> Result<Fit, FitError> {
    let first: Vec<Free> = free.iter().copied().filter(|f| *f != Free::WallAngle).collect();
    let mut result = if first.is_empty() || first.len() == free.len() {
        fit_once(problem, profile, free)?
    } else {
        let staged = fit_once(problem, profile, &first)?;
        let from = Problem { parameters: staged.parameters.clone(), ..problem.clone() };
        let mut both = fit_once(&from, profile, free)?;
        for (e, f) in both.estimates.iter_mut().zip(free) {
            e.start = f.get(&problem.parameters);
        }
        both.iterations += staged.iterations;
        both.solves += staged.solves;
        both
    };
    for (k, f) in free.iter().enumerate() {
        let e = &result.estimates[k];
        let mut probe = result.parameters.clone();
        f.set(&mut probe, e.value + 1e-3 * f.max_step(e.value));
        let mut other = result.parameters.clone();
        f.set(&mut other, e.value - 1e-3 * f.max_step(e.value));
        if probe.check_lens().is_err() || other.check_lens().is_err() {
            result.warnings.push(format!(
                "{} = {:.6} is at the bound of its rule (SPEC §2): the profile does not determine it; fix it in the configuration and fit without it",
                f.name(),
                e.value
            ));
        } else if e.standard_error > f.max_step(e.value) {
            result.warnings.push(format!(
                "{} = {:.6} ± {:.1e}: its standard error exceeds {:.2}, the profile hardly determines it; fix it in the configuration and fit without it",
                f.name(),
                e.value,
                e.standard_error,
                f.max_step(e.value)
            ));
        }
    }
    Ok(result)
}

/// One Levenberg–Marquardt fit of [`fit`] from `problem`'s values.
fn fit_once(problem: &Problem, profile: &Profile, free: &[Free]) -> Result<Fit, FitError> {
    let (points, ell) = scaled_points(profile)?;
    let opts = ReferenceOptions::new(problem.elements);
    let mut solves = 0;
    // Outside the rules of SPEC §2 (|θw| < π/2, the Neumann triangle, …)
    // there is no state to compare with: such a trial is refused as a
    // failed solve is (the energy's sin θw would otherwise let θw wander
    // by multiples of 2π).
    let mut shape_at = |theta: &[f64]| -> Option<[Vec<Point>; 3]> {
        let params = with_free(&problem.parameters, free, theta);
        params.check_lens().ok()?;
        solves += 1;
        reference::solve(&params, &opts).ok().map(|s| curves(&s.shape()))
    };
    // Outline points: signed distances to the side view's outline;
    // surface points: the height above the surface a line of sight at
    // their r sees.
    let residuals = |c: &[Vec<Point>; 3], offset: f64| -> Vec<f64> {
        let outline = crate::geometry::silhouette_outline(&c[..2]);
        points
            .iter()
            .map(|&(curve, q)| {
                let q = Point::new(q.r, q.z + offset);
                ell * match curve {
                    MENISCUS => q.z - visible_meniscus_height(&c[2], q.r),
                    _ => outline_distance(&outline, q),
                }
            })
            .collect()
    };
    let cost = |e: &[f64]| e.iter().map(|v| v * v).sum::<f64>();
    let np = free.len() + 1;
    let start: Vec<f64> = free.iter().map(|f| f.get(&problem.parameters)).collect();
    let mut theta = start.clone();
    let mut offset = 0.0;
    let mut current = shape_at(&theta).ok_or_else(|| {
        let names: Vec<String> = free.iter().zip(&theta).map(|(f, v)| format!("{} = {v}", f.name())).collect();
        FitError::Start(format!("the reference solve failed at {}", names.join(", ")))
    })?;
    let mut e = residuals(&current, offset);
    let mut lambda = 1e-3;
    let mut iterations = 0;
    let mut jac = vec![vec![0.0; np]; e.len()];
    for _ in 0..100 {
        iterations += 1;
        // Jacobian: central differences in θ (a solve per side; one-sided
        // where one side has no state, next to a rule's bound or a fold),
        // exact differences in δ on the current caps.
        for j in 0..free.len() {
            let h = 1e-5 * theta[j].abs().max(1.0);
            let (mut tp, mut tm) = (theta.clone(), theta.clone());
            tp[j] += h;
            tm[j] -= h;
            let (ep, em, width) = match (shape_at(&tp), shape_at(&tm)) {
                (Some(cp), Some(cm)) => (residuals(&cp, offset), residuals(&cm, offset), 2.0 * h),
                (Some(cp), None) => (residuals(&cp, offset), e.clone(), h),
                (None, Some(cm)) => (e.clone(), residuals(&cm, offset), h),
                (None, None) => {
                    return Err(FitError::Solve(format!(
                        "no reference state on either side of {} = {}",
                        free[j].name(),
                        theta[j]
                    )));
                }
            };
            for i in 0..e.len() {
                jac[i][j] = (ep[i] - em[i]) / width;
            }
        }
        let h = 1e-6;
        let (ep, em) = (residuals(&current, offset + h), residuals(&current, offset - h));
        for i in 0..e.len() {
            jac[i][np - 1] = (ep[i] - em[i]) / (2.0 * h);
        }
        let (jtj, jte) = normal_equations(&jac, &e);
        let c0 = cost(&e);
        // Damped steps until one lowers the cost; converged when the
        // accepted step or its gain is negligible, or when the damped step
        // vanishes without a gain (at the minimum to round-off).
        let (mut progressed, mut converged) = (false, false);
        for _ in 0..20 {
            // Scaled damping (Moré): λ diag(JᵀJ).
            let mut a = jtj.clone();
            for k in 0..np {
                a[k][k] += lambda * jtj[k][k].max(1e-12);
            }
            let Some(step) = solve_small(&a, &jte.iter().map(|v| -v).collect::<Vec<_>>()) else {
                lambda *= 10.0;
                continue;
            };
            if step.iter().zip(free).zip(&theta).any(|((s, f), t)| s.abs() > f.max_step(*t)) {
                lambda *= 4.0;
                continue;
            }
            let tiny = step.iter().zip(theta.iter().chain([&offset])).all(|(s, t)| s.abs() <= 1e-9 * t.abs().max(1.0));
            let trial: Vec<f64> = theta.iter().zip(&step).map(|(t, s)| t + s).collect();
            let trial_offset = offset + step[np - 1];
            if let Some(c) = shape_at(&trial) {
                let et = residuals(&c, trial_offset);
                let ct = cost(&et);
                if ct <= c0 {
                    converged = tiny || c0 - ct <= 1e-9 * c0;
                    (theta, offset, current, e) = (trial, trial_offset, c, et);
                    lambda = (lambda / 3.0).max(1e-12);
                    progressed = true;
                    break;
                }
            }
            if tiny {
                converged = true;
                break;
            }
            lambda *= 4.0;
        }
        if converged || !progressed {
            break;
        }
    }
    let (jtj, _) = normal_equations(&jac, &e);
    let n = e.len();
    let s2 = cost(&e) / (n.saturating_sub(np)).max(1) as f64;
    let mut estimates = Vec::with_capacity(np);
    // (JᵀJ)⁻¹ column by column; NaN where it is singular.
    let inverse: Vec<Vec<f64>> = (0..np)
        .map(|k| {
            let mut unit = vec![0.0; np];
            unit[k] = 1.0;
            solve_small(&jtj, &unit).unwrap_or_else(|| vec![f64::NAN; np])
        })
        .collect();
    let correlations: Vec<Vec<f64>> =
        (0..np).map(|i| (0..np).map(|j| inverse[i][j] / (inverse[i][i] * inverse[j][j]).sqrt()).collect()).collect();
    for k in 0..np {
        let var = if inverse[k][k].is_nan() { f64::INFINITY } else { s2 * inverse[k][k] };
        let (name, value, start) = if k < free.len() {
            (free[k].name().to_string(), theta[k], start[k])
        } else {
            ("offset".to_string(), offset, 0.0)
        };
        estimates.push(Estimate { name, value, standard_error: var.max(0.0).sqrt(), start });
    }
    let parameters = with_free(&problem.parameters, free, &theta);
    Ok(Fit {
        estimates,
        length_unit_mm: ell,
        rms_mm: (cost(&e) / n as f64).sqrt(),
        max_mm: e.iter().fold(0.0, |m: f64, v| m.max(v.abs())),
        points: profile.points.len(),
        iterations,
        solves,
        correlations,
        warnings: Vec::new(),
        parameters,
        residuals: e,
        meniscus_points: profile.meniscus.len(),
        caps: [current[0].clone(), current[1].clone()],
        meniscus: current[2].clone(),
    })
}

/// Ṽ of the measured frames of a `measures.csv` (from `extract` on a
/// sequence): volume / ℓ³ for every `ok` row below the reference volume
/// (the reference frame itself, Ṽ ≥ 0.9999, is left out), rounded to 1e-4,
/// distinct, from 1 down: the states that predict those frames.
pub fn volume_ratios_from_measures(path: &std::path::Path, length_unit_mm: f64) -> Result<Vec<f64>, String> {
    let name = path.display();
    let text = std::fs::read_to_string(path).map_err(|e| format!("{name}: cannot read: {e}"))?;
    let mut lines = text.lines().enumerate();
    let header: Vec<&str> = lines.next().map(|(_, l)| l.split(',').collect()).unwrap_or_default();
    let col = |key: &str| header.iter().position(|h| *h == key);
    let (Some(status), Some(volume)) = (col("status"), col("volume")) else {
        return Err(format!("{name}: not a measures.csv (needs the columns status and volume)"));
    };
    let reference = length_unit_mm.powi(3);
    let mut ratios: Vec<f64> = Vec::new();
    for (k, line) in lines {
        let f: Vec<&str> = line.split(',').collect();
        if f.get(status) != Some(&"ok") {
            continue;
        }
        let v: f64 = f
            .get(volume)
            .and_then(|v| v.parse().ok())
            .ok_or_else(|| format!("{name}: line {}: volume is not a number", k + 1))?;
        let r = (v / reference * 1e4).round() / 1e4;
        if r > 0.0 && r < 0.9999 && !ratios.contains(&r) {
            ratios.push(r);
        }
    }
    ratios.sort_by(|a, b| b.total_cmp(a));
    Ok(ratios)
}

/// Write `DIR/fit.json`, `DIR/fitted.toml` (the configuration `config_text`
/// of `config_file` with the fitted keys replaced, and `volume_ratios` when
/// given, the frames' silhouette volumes, with `silhouette_volumes = true`:
/// `floatdrop solve` on it predicts the deflated shapes) and the
/// overlay figure `DIR/fit.svg/png`.
pub fn write_outputs(
    out: &std::path::Path,
    fit: &Fit,
    profile: &Profile,
    config_text: &str,
    config_file: &str,
    profile_file: &str,
    volume_ratios: Option<&[f64]>,
) -> Result<(), crate::output::OutputError> {
    use crate::output::write_file;
    let mut table: toml::Table = config_text.parse().expect("the configuration parsed before the fit");
    let dimensional: Option<Dimensional> = table.get("dimensional").and_then(|d| d.clone().try_into().ok());
    let in_units = dimensional.map(|d| estimates_in_units(fit, &d));
    match (&in_units, table.get_mut("dimensional").and_then(|d| d.as_table_mut())) {
        (Some(estimates), Some(dimensional)) => {
            for e in estimates {
                dimensional.insert(e.name.clone(), toml::Value::Float(e.value));
            }
        }
        _ => {
            for e in fit.estimates.iter().filter(|e| e.name != "offset") {
                table.insert(e.name.clone(), toml::Value::Float(e.value));
            }
        }
    }
    if let Some(ratios) = volume_ratios {
        table.insert(
            "volume_ratios".into(),
            toml::Value::Array(ratios.iter().map(|r| toml::Value::Float(*r)).collect()),
        );
        // A photo's volume is its silhouette's: a dimple hidden from the
        // side is in it.
        table.insert("silhouette_volumes".into(), toml::Value::Boolean(true));
    }
    let header = format!(
        "# fitted by floatdrop {} to {profile_file} from {config_file}: {}\n",
        env!("CARGO_PKG_VERSION"),
        fit.estimates
            .iter()
            .chain(in_units.iter().flatten())
            .map(|e| format!("{} = {:.6} ± {:.1e}", e.name, e.value, e.standard_error))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let body = toml::to_string(&table).expect("a TOML table serialises");
    write_file(&out.join("fitted.toml"), (header + &body).as_bytes())?;
    let json = serde_json::json!({
        "profile": profile_file,
        "config": config_file,
        "fit": fit,
        "in_units": in_units,
        "parameters": {
            "gamma1": fit.parameters.gamma1, "gamma2": fit.parameters.gamma2, "bond": fit.parameters.bond,
            "density_ratio": fit.parameters.density_ratio, "wall_angle": fit.parameters.wall_angle,
            "container_radius": fit.parameters.container_radius, "oil_depth": fit.parameters.oil_depth,
        },
    });
    let text = serde_json::to_string_pretty(&json).expect("the fit serialises");
    write_file(&out.join("fit.json"), text.as_bytes())?;
    crate::output::figures::fit_overlay(&out.join("fit"), fit, profile)
}

/// The estimates of a fit of a `[dimensional]` configuration `d` in its
/// units ([`Free::in_units`]; the offset left out).
pub fn estimates_in_units(fit: &Fit, d: &Dimensional) -> Vec<Estimate> {
    fit.estimates
        .iter()
        .filter_map(|e| {
            let (key, factor) = Free::ALL.into_iter().find(|f| f.name() == e.name)?.in_units(d)?;
            Some(Estimate {
                name: key.into(),
                value: e.value * factor,
                standard_error: e.standard_error * factor,
                start: e.start * factor,
            })
        })
        .collect()
}

/// The `[dimensional]` configuration `text` with the profile's volume of
/// revolution as its V0 (`volume`, µL = mm³): the photo fixes ℓ, so Bo, R
/// and h follow from it with the densities, γ3 and the container in mm.
/// Returns the text and the configuration's own volume.
pub fn with_profile_volume(text: &str, profile: &Profile) -> Result<(String, f64), String> {
    let mut table: toml::Table = text.parse().map_err(|e: toml::de::Error| e.message().to_string())?;
    let volume = profile.volume();
    if volume.is_nan() || volume <= 0.0 {
        return Err(format!("volume of revolution {volume} mm³: must be positive"));
    }
    let dimensional = table.get_mut("dimensional").and_then(|d| d.as_table_mut()).ok_or("no [dimensional] table")?;
    let given = dimensional.get("volume").and_then(|v| v.as_float().or(v.as_integer().map(|i| i as f64)));
    dimensional.insert("volume".into(), toml::Value::Float(volume));
    Ok((toml::to_string(&table).expect("a TOML table serialises"), given.unwrap_or(f64::NAN)))
}

/// The fitted caps in mm, in the profile's frame (the offset applied), for the figure.
pub fn fitted_caps_mm(fit: &Fit) -> [Vec<Point>; 2] {
    fit.caps.clone().map(|c| in_profile_frame(fit, &c))
}

/// The oil surface the fitted state shows a level camera, at the radii of
/// the profile's surface points (mm, the profile's frame; empty without).
pub fn fitted_surface_mm(fit: &Fit, profile: &Profile) -> Vec<Point> {
    in_profile_frame(fit, &visible_surface(&fit.meniscus, profile, fit.length_unit_mm))
}

/// The surface a level camera sees on `meniscus` (Γ3 in units of ℓ,
/// [`visible_meniscus_height`]) at the radii of `profile`'s surface points
/// (mm, ℓ = `ell_mm`), sorted outwards without repeats, in units of ℓ: the
/// curve drawn over those points.
pub fn visible_surface(meniscus: &[Point], profile: &Profile, ell_mm: f64) -> Vec<Point> {
    let mut r: Vec<f64> = profile.meniscus.iter().map(|p| p.r.abs() / ell_mm).collect();
    r.sort_by(f64::total_cmp);
    r.dedup();
    r.iter().map(|&r| Point::new(r, visible_meniscus_height(meniscus, r))).collect()
}

/// Points in units of ℓ (triple line at z = 0) in the profile's frame, mm.
fn in_profile_frame(fit: &Fit, curve: &[Point]) -> Vec<Point> {
    let offset = fit.estimates.last().map_or(0.0, |e| e.value);
    let ell = fit.length_unit_mm;
    curve.iter().map(|q| Point::new(ell * q.r, ell * (q.z - offset))).collect()
}

/// JᵀJ and Jᵀe.
fn normal_equations(jac: &[Vec<f64>], e: &[f64]) -> (Vec<Vec<f64>>, Vec<f64>) {
    let np = jac.first().map_or(0, Vec::len);
    let mut jtj = vec![vec![0.0; np]; np];
    let mut jte = vec![0.0; np];
    for (row, ei) in jac.iter().zip(e) {
        for a in 0..np {
            jte[a] += row[a] * ei;
            for b in 0..np {
                jtj[a][b] += row[a] * row[b];
            }
        }
    }
    (jtj, jte)
}

/// Solve the small dense system a x = b (faer's LU); `None` if singular.
fn solve_small(a: &[Vec<f64>], b: &[f64]) -> Option<Vec<f64>> {
    let n = b.len();
    let m = faer::Mat::<f64>::from_fn(n, n, |i, j| a[i][j]);
    let lu = m.partial_piv_lu();
    if (0..n).any(|k| lu.U()[(k, k)].abs() <= 1e-300) {
        return None;
    }
    let mut x = faer::Mat::<f64>::from_fn(n, 1, |i, _| b[i]);
    faer::linalg::solvers::SolveCore::solve_in_place_with_conj(&lu, faer::Conj::No, x.as_mut());
    let out: Vec<f64> = (0..n).map(|i| x[(i, 0)]).collect();
    out.iter().all(|v| v.is_finite()).then_some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn signed_distance_of_points_off_a_polyline() {
        let curve = [Point::new(0.0, 1.0), Point::new(1.0, 1.0), Point::new(1.0, 0.0)];
        assert!((signed_distance(&curve, Point::new(0.5, 1.2)) - 0.2).abs() < 1e-15);
        assert!((signed_distance(&curve, Point::new(0.5, 0.7)) + 0.3).abs() < 1e-15);
        assert!((signed_distance(&curve, Point::new(1.4, 0.5)) - 0.4).abs() < 1e-15);
        // Past the end: distance to the end point.
        assert!((signed_distance(&curve, Point::new(1.0, -0.5)).abs() - 0.5).abs() < 1e-15);
    }

    #[test]
    fn outline_distances_are_to_the_side_view_and_positive_outside() {
        // A unit cylinder with a conical dimple down to z = 0.5 on the
        // axis: the side view's lid at z = 1 hides it, so a point in the
        // hollow is inside, 0.1 below the lid, not 0.2 above Γ1.
        let caps = [
            vec![Point::new(0.0, 0.5), Point::new(1.0, 1.0)],
            vec![Point::new(0.0, 0.0), Point::new(1.0, 0.0), Point::new(1.0, 1.0)],
        ];
        let outline = crate::geometry::silhouette_outline(&caps);
        for (p, d) in [((0.5, 0.9), -0.1), ((0.5, 1.1), 0.1), ((1.2, 0.5), 0.2), ((0.9, 0.5), -0.1), ((1.3, 1.4), 0.5)]
        {
            let got = outline_distance(&outline, Point::new(p.0, p.1));
            assert!((got - d).abs() < 1e-15, "{p:?}: {got} against {d}");
        }
    }

    #[test]
    fn free_keys_parse_and_bad_ones_are_named() {
        assert_eq!(Free::parse_list("gamma2, wall_angle", false).unwrap(), vec![Free::Gamma2, Free::WallAngle]);
        let e = Free::parse_list("gamma2,young", false).unwrap_err();
        assert!(e.contains("`young`") && e.contains("gamma2"), "{e}");
        assert!(Free::parse_list("gamma2,gamma2", false).unwrap_err().contains("twice"));
        assert!(Free::parse_list("", false).is_err());
        // A [dimensional] table's keys: its tensions, drop density and θw.
        let keys = "tension_drop_oil,density_drop,tension_drop_air,wall_angle";
        let all = vec![Free::Gamma2, Free::DensityRatio, Free::Gamma1, Free::WallAngle];
        assert_eq!(Free::parse_list(keys, true).unwrap(), all);
        let e = Free::parse_list("gamma2", true).unwrap_err();
        assert!(e.contains("[dimensional]") && e.contains("tension_drop_oil") && !e.contains("bond"), "{e}");
    }
}
