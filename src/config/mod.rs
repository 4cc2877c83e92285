//! Configuration: raw TOML tables (serde) validated into a [`Problem`]
//! before any numerics, with every feasibility rule of SPEC §2 enforced.
//! Errors are one line naming the file, the key, its value and the rule.
//!
//! A configuration is one flat table with the non-dimensional names of SPEC
//! §2, or a `[dimensional]` table in their place (see [`units`]); optional
//! `[solver]` and `[output]` tables. Unknown keys are errors.

pub mod units;

use crate::solver::newton::NewtonSettings;
use serde::{Deserialize, Serialize};
use std::path::Path;
pub use units::Dimensional;

/// A number echoed in a message: its shortest round-trip form, in
/// exponent notation when very large or small (`1e300`, not 301 digits).
#[derive(Clone, Copy, Debug)]
pub struct Num(pub f64);

impl std::fmt::Display for Num {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let a = self.0.abs();
        if a == 0.0 || !a.is_finite() || (1e-4..1e7).contains(&a) {
            write!(f, "{}", self.0)
        } else {
            write!(f, "{:e}", self.0)
        }
    }
}

/// Most elements per curve: the memory grows by ≈ 10 kB per element
/// (measured at N = 1600 and 6400 per curve).
pub const MAX_ELEMENTS: usize = 100_000;

/// A value given once for both caps or once per cap (Γ1, Γ2).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged, expecting = "a number, or a pair [Γ1, Γ2] of numbers")]
pub enum PerCap {
    /// Same on Γ1 and Γ2.
    One(f64),
    /// (Γ1, Γ2).
    Two([f64; 2]),
}

impl PerCap {
    /// The pair (Γ1, Γ2).
    pub fn pair(&self) -> [f64; 2] {
        match self {
            PerCap::One(v) => [*v, *v],
            PerCap::Two(v) => *v,
        }
    }

    /// Apply `f` to every value.
    pub fn map(&self, f: impl Fn(f64) -> f64) -> PerCap {
        match self {
            PerCap::One(v) => PerCap::One(f(*v)),
            PerCap::Two([a, b]) => PerCap::Two([f(*a), f(*b)]),
        }
    }
}

/// Element counts: one for all curves or (N1, N2, N3).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged, expecting = "a whole number of elements, or three [Γ1, Γ2, Γ3]")]
pub enum Elements {
    /// Same on all three curves.
    One(usize),
    /// (Γ1, Γ2, Γ3).
    Three([usize; 3]),
}

/// The physical keys of the flat table (non-dimensional), all optional at parse time.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RawPhysics {
    /// γ1/γ3.
    pub gamma1: Option<f64>,
    /// γ2/γ3.
    pub gamma2: Option<f64>,
    /// Bond number.
    pub bond: Option<f64>,
    /// ρ_d/ρ_ℓ.
    pub density_ratio: Option<f64>,
    /// Wall angle θw (rad).
    pub wall_angle: Option<f64>,
    /// R/ℓ.
    pub container_radius: Option<f64>,
    /// Oil depth h/ℓ.
    pub oil_depth: Option<f64>,
    /// E/γ3.
    pub young: Option<PerCap>,
    /// ν.
    pub poisson: Option<f64>,
}

/// `[solver]` table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SolverSettings {
    /// Convergence tolerance of Newton on the scaled KKT residual.
    pub tolerance: f64,
    /// Newton iteration limit per solve.
    pub max_iterations: usize,
    /// Tensile pinning η of the membrane caps.
    pub pinning: f64,
    /// Interior-point smoothing ε of the relaxed membrane energy at the
    /// reported states, in (0, 1e-2) (the exact W* is its limit; see
    /// `energy::membrane`).
    pub relaxation_smoothing: f64,
    /// Smoothing ε along the evaporation path between reported states.
    pub path_smoothing: f64,
    /// Pinning η along the evaporation path between reported states (at
    /// least `pinning`; lowered to it at each reported state).
    pub path_pinning: f64,
    /// Contact barrier distance d̂ in units of the caps' mean segment length.
    pub contact_distance: f64,
    /// Contact barrier pressure scale κ₀.
    pub contact_stiffness: f64,
    /// First step in Ṽ of the evaporation path.
    pub initial_volume_step: f64,
    /// Largest step in Ṽ.
    pub max_volume_step: f64,
    /// Follow the path on a coarser mesh and converge and sharpen each
    /// reported state on the full mesh (see `evaporation`): without contact
    /// on 25 elements per curve (when every curve has at least 100), with
    /// contact on 200 (when every curve has at least 400) or, when every
    /// curve has 200 to 399, on 25 without contact up to the stop, where
    /// the full mesh switches contact on.
    pub two_level: bool,
    /// Follow the evaporation path through a fold of its branch, where the
    /// film snaps through to another, and past a point where it stalls for
    /// good, from a minimum beyond (`false`: the path stops there).
    pub snap_through: bool,
}

impl Default for SolverSettings {
    fn default() -> Self {
        // The library's defaults, so that a config and a library caller
        // without settings solve the same problem.
        let n = NewtonSettings::default();
        let e = crate::evaporation::EvaporationOptions::default();
        let c = crate::evaporation::ContactOptions::default();
        Self {
            tolerance: n.tolerance,
            max_iterations: n.max_iterations,
            pinning: e.pinning,
            relaxation_smoothing: e.smoothing,
            path_smoothing: e.continuation.path_smoothing,
            path_pinning: e.continuation.path_pinning,
            contact_distance: c.distance,
            contact_stiffness: c.stiffness,
            initial_volume_step: e.continuation.initial_step,
            max_volume_step: e.continuation.max_step,
            two_level: e.two_level,
            snap_through: e.continuation.snap_through,
        }
    }
}

impl SolverSettings {
    /// The Newton settings these select.
    pub fn newton(&self) -> NewtonSettings {
        NewtonSettings { tolerance: self.tolerance, max_iterations: self.max_iterations, ..NewtonSettings::default() }
    }
}

/// `[output]` table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OutputSettings {
    /// Write SVG and PNG figures.
    pub figures: bool,
}

impl Default for OutputSettings {
    fn default() -> Self {
        Self { figures: true }
    }
}

/// The whole TOML file as parsed.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawConfig {
    /// γ1/γ3.
    pub gamma1: Option<f64>,
    /// γ2/γ3.
    pub gamma2: Option<f64>,
    /// Bond number.
    pub bond: Option<f64>,
    /// ρ_d/ρ_ℓ.
    pub density_ratio: Option<f64>,
    /// Wall angle θw (rad).
    pub wall_angle: Option<f64>,
    /// R/ℓ.
    pub container_radius: Option<f64>,
    /// Oil depth h/ℓ.
    pub oil_depth: Option<f64>,
    /// E/γ3.
    pub young: Option<PerCap>,
    /// ν.
    pub poisson: Option<f64>,
    /// Dimensional alternative.
    pub dimensional: Option<Dimensional>,
    /// Volume ratios Ṽ of the states to report.
    pub volume_ratios: Option<Vec<f64>>,
    /// Element counts.
    pub elements: Option<Elements>,
    /// Non-penetration (default true).
    pub contact: Option<bool>,
    /// Allow Ṽ > 1 (inflation past the reference state).
    pub allow_inflation: Option<bool>,
    /// `volume_ratios` are those of the states' side-view silhouettes
    /// (V_sil/V0, as `extract` measures a photo), not of the drop.
    pub silhouette_volumes: Option<bool>,
    /// Solver settings.
    pub solver: Option<SolverSettings>,
    /// Output settings.
    pub output: Option<OutputSettings>,
}

/// Validated non-dimensional parameters (SPEC §2).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Parameters {
    /// γ1 = drop–air tension / γ3.
    pub gamma1: f64,
    /// γ2 = drop–oil tension / γ3.
    pub gamma2: f64,
    /// Bond number ℓ² ρ_ℓ g/γ3.
    pub bond: f64,
    /// D = ρ_d/ρ_ℓ.
    pub density_ratio: f64,
    /// θw, rad (> 0: the oil rises towards the wall).
    pub wall_angle: f64,
    /// R/ℓ.
    pub container_radius: f64,
    /// Oil depth h/ℓ (oil volume π R² h).
    pub oil_depth: f64,
    /// E/γ3 on (Γ1, Γ2); absent when no deflated state is asked for.
    pub young: Option<[f64; 2]>,
    /// ν.
    pub poisson: Option<f64>,
}

impl Parameters {
    /// Oil volume V_ℓ = π R² h.
    pub fn oil_volume(&self) -> f64 {
        std::f64::consts::PI * self.container_radius.powi(2) * self.oil_depth
    }
}

/// A validated problem: everything a solve needs.
#[derive(Clone, Debug, PartialEq)]
pub struct Problem {
    /// Non-dimensional parameters.
    pub parameters: Parameters,
    /// The dimensional input, when given.
    pub dimensional: Option<Dimensional>,
    /// Ṽ of the states to report (sorted away from 1, deduplicated).
    pub volume_ratios: Vec<f64>,
    /// `volume_ratios` are the silhouettes' volume ratios V_sil/V0
    /// ([`crate::geometry::Shape::silhouette_volume`]): each reported state
    /// is the one whose side view has that volume of revolution
    /// ([`crate::evaporation::evaporate_to_silhouettes`]).
    pub silhouette_volumes: bool,
    /// N1, N2, N3.
    pub elements: [usize; 3],
    /// Non-penetration on.
    pub contact: bool,
    /// Solver settings.
    pub solver: SolverSettings,
    /// Output settings.
    pub output: OutputSettings,
    /// Where the configuration came from (for messages).
    pub source: String,
}

/// A configuration error: one line naming the file, the key and the rule.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{file}: {message}")]
pub struct ConfigError {
    /// File name (or "built-in example").
    pub file: String,
    /// What is wrong.
    pub message: String,
}

/// The built-in worked example of SPEC §6.
pub const WORKED_EXAMPLE: &str = include_str!("../../examples/worked_example.toml");

impl Problem {
    /// Read and validate a TOML file.
    pub fn from_file(path: &Path) -> Result<Self, ConfigError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .map_err(|e| ConfigError { file: file.clone(), message: format!("cannot read: {e}") })?;
        Self::from_toml(&text, &file)
    }

    /// The built-in worked example.
    pub fn worked_example() -> Self {
        Self::from_toml(WORKED_EXAMPLE, "built-in example").expect("the built-in example is valid")
    }

    /// Parse and validate TOML text; `file` names it in errors.
    pub fn from_toml(text: &str, file: &str) -> Result<Self, ConfigError> {
        let err = |message: String| ConfigError { file: file.to_string(), message };
        let raw: RawConfig = toml::from_str(text).map_err(|e| err(parse_error(text, &e)))?;
        Self::from_raw(raw, file)
    }

    /// Validate a parsed configuration.
    pub fn from_raw(raw: RawConfig, file: &str) -> Result<Self, ConfigError> {
        let err = |message: String| ConfigError { file: file.to_string(), message };
        let flat = RawPhysics {
            gamma1: raw.gamma1,
            gamma2: raw.gamma2,
            bond: raw.bond,
            density_ratio: raw.density_ratio,
            wall_angle: raw.wall_angle,
            container_radius: raw.container_radius,
            oil_depth: raw.oil_depth,
            young: raw.young.clone(),
            poisson: raw.poisson,
        };
        let given = flat != RawPhysics::default();
        let (physics, dimensional) = match (&raw.dimensional, given) {
            (Some(_), true) => {
                return Err(err("both non-dimensional keys and a [dimensional] table are given; use one".into()));
            }
            (Some(d), false) => {
                check_dimensional(d).map_err(err)?;
                (d.to_raw(), Some(d.clone()))
            }
            (None, _) => (flat, None),
        };
        let prefix = if dimensional.is_some() { "[dimensional] " } else { "" };
        let need = |v: Option<f64>, key: &str, meaning: &str| -> Result<f64, ConfigError> {
            let v = v.ok_or_else(|| err(format!("missing key `{prefix}{key}` ({meaning})")))?;
            if !v.is_finite() {
                return Err(err(format!("{key} = {}: must be a finite number", Num(v))));
            }
            Ok(v)
        };
        let gamma1 = need(physics.gamma1, "gamma1", "drop–air tension / γ3")?;
        let gamma2 = need(physics.gamma2, "gamma2", "drop–oil tension / γ3")?;
        let bond = need(physics.bond, "bond", "Bond number ℓ²ρ_ℓg/γ3")?;
        let density_ratio = need(physics.density_ratio, "density_ratio", "ρ_d/ρ_ℓ")?;
        let wall_angle = need(physics.wall_angle, "wall_angle", "meniscus slope at the wall, rad")?;
        let container_radius = need(physics.container_radius, "container_radius", "R/ℓ")?;
        let oil_depth = need(physics.oil_depth, "oil_depth", "oil depth without the drop, /ℓ")?;
        let volume_ratios = raw.volume_ratios.clone().unwrap_or_default();
        let young = match &physics.young {
            Some(y) => {
                let y = y.pair();
                for v in y {
                    if !v.is_finite() {
                        return Err(err(format!("young = {}: must be a finite number", Num(v))));
                    }
                }
                Some(y)
            }
            None => None,
        };
        let poisson = match physics.poisson {
            Some(v) if !v.is_finite() => return Err(err(format!("poisson = {}: must be a finite number", Num(v)))),
            other => other,
        };
        let parameters =
            Parameters { gamma1, gamma2, bond, density_ratio, wall_angle, container_radius, oil_depth, young, poisson };
        check_parameters(&parameters, dimensional.as_ref()).map_err(err)?;

        let allow_inflation = raw.allow_inflation.unwrap_or(false);
        let mut ratios = Vec::new();
        for &v in &volume_ratios {
            if !v.is_finite() || v <= 0.0 {
                return Err(err(format!("volume_ratios contains {}: every Ṽ must be a positive number", Num(v))));
            }
            if v > 1.0 && !allow_inflation {
                return Err(err(format!(
                    "volume_ratios contains {}: Ṽ > 1 inflates the membrane past its reference state; set allow_inflation = true to ask for it",
                    Num(v)
                )));
            }
            ratios.push(v);
        }
        ratios.sort_by(|a, b| (a - 1.0).abs().total_cmp(&(b - 1.0).abs()).then(b.total_cmp(a)));
        ratios.dedup();
        if !ratios.is_empty() && (parameters.young.is_none() || parameters.poisson.is_none()) {
            return Err(err(format!(
                "missing key `{prefix}{}`: the membrane's law is needed for the deflated states in volume_ratios",
                if parameters.young.is_none() { "young" } else { "poisson" }
            )));
        }
        let elements = match raw.elements {
            None => [200; 3],
            Some(Elements::One(n)) => [n; 3],
            Some(Elements::Three(n)) => n,
        };
        for (k, n) in elements.iter().enumerate() {
            if *n < 8 {
                return Err(err(format!("elements[{k}] = {n}: each curve needs at least 8 elements")));
            }
            if *n > MAX_ELEMENTS {
                return Err(err(format!(
                    "elements[{k}] = {n}: at most {MAX_ELEMENTS} per curve (the memory grows by ≈ 10 kB per element)"
                )));
            }
        }
        let solver = raw.solver.clone().unwrap_or_default();
        solver.newton().validate().map_err(err)?;
        for (key, v) in [("pinning", solver.pinning), ("path_pinning", solver.path_pinning)] {
            if !(v > 0.0 && v < 1e-2) {
                return Err(err(format!("solver.{key} = {}: must lie in (0, 1e-2)", Num(v))));
            }
        }
        if solver.tolerance > 1e-4 {
            return Err(err(format!(
                "solver.tolerance = {}: must be at most 1e-4 (a looser residual is not an equilibrium to plotting accuracy)",
                Num(solver.tolerance)
            )));
        }
        if !(solver.relaxation_smoothing > 0.0 && solver.relaxation_smoothing < 1e-2) {
            return Err(err(format!(
                "solver.relaxation_smoothing = {}: must lie in (0, 1e-2) (ε is lowered in log ε; the exact W* is its limit)",
                Num(solver.relaxation_smoothing)
            )));
        }
        // The path's regularisation is lowered to the model's at each stop.
        for (key, v, model, model_key) in [
            ("path_smoothing", solver.path_smoothing, solver.relaxation_smoothing, "relaxation_smoothing"),
            ("path_pinning", solver.path_pinning, solver.pinning, "pinning"),
        ] {
            if !(v >= model && v <= 1e-2) {
                return Err(err(format!(
                    "solver.{key} = {}: must lie in [solver.{model_key} = {}, 1e-2]",
                    Num(v),
                    Num(model)
                )));
            }
        }
        if !(solver.contact_distance > 0.0 && solver.contact_distance <= 1.0) {
            return Err(err(format!(
                "solver.contact_distance = {}: must lie in (0, 1] (d̂ in mean cap segments)",
                Num(solver.contact_distance)
            )));
        }
        if !(solver.contact_stiffness > 0.0 && solver.contact_stiffness.is_finite()) {
            return Err(err(format!(
                "solver.contact_stiffness = {}: must be a positive number",
                Num(solver.contact_stiffness)
            )));
        }
        for (key, v) in
            [("initial_volume_step", solver.initial_volume_step), ("max_volume_step", solver.max_volume_step)]
        {
            if !(v > 0.0 && v <= 0.5) {
                return Err(err(format!("solver.{key} = {}: must lie in (0, 0.5]", Num(v))));
            }
        }
        Ok(Problem {
            parameters,
            dimensional,
            volume_ratios: ratios,
            silhouette_volumes: raw.silhouette_volumes.unwrap_or(false),
            elements,
            contact: raw.contact.unwrap_or(true),
            solver,
            output: raw.output.clone().unwrap_or_default(),
            source: file.to_string(),
        })
    }
}

/// A serde/TOML message on one line, its Rust type names said in words.
pub(crate) fn plain(msg: &str) -> String {
    msg.split_whitespace()
        .collect::<Vec<_>>()
        .join(" ")
        .replace("expected f64", "expected a number")
        .replace("expected usize", "expected a whole number ≥ 0")
}

/// A TOML parse error on one line naming the line, the table and the
/// source text (so the key and the value) it points at, then the rule:
/// `line 14, young = "abc": expected a number, or a pair [Γ1, Γ2] of numbers`.
pub(crate) fn parse_error(text: &str, e: &toml::de::Error) -> String {
    let rule = plain(e.message());
    // A missing key's span is its whole table: no line to name.
    let Some(span) = e.span().filter(|_| !rule.starts_with("missing field")) else { return rule };
    let at = span.start.min(text.len());
    let line_no = text[..at].matches('\n').count() + 1;
    let line = text[..at].rfind('\n').map_or(0, |k| k + 1);
    let source = text[line..].lines().next().unwrap_or("").trim();
    let source: String = if source.chars().count() > 60 {
        source.chars().take(57).chain("...".chars()).collect()
    } else {
        source.to_string()
    };
    // The table the line is in: the last header above it.
    let header = |l: &&str| {
        l.starts_with('[') && l.ends_with(']') && l.chars().all(|c| c.is_alphanumeric() || "_-.[]".contains(c))
    };
    let table = if header(&source.as_str()) { None } else { text[..line].lines().rev().map(str::trim).find(header) };
    match table {
        Some(t) => format!("line {line_no}, {t} {source}: {rule}"),
        None => format!("line {line_no}, {source}: {rule}"),
    }
}

fn check_dimensional(d: &Dimensional) -> Result<(), String> {
    let fields = [
        ("tension_drop_air", d.tension_drop_air),
        ("tension_drop_oil", d.tension_drop_oil),
        ("tension_oil_air", d.tension_oil_air),
        ("density_drop", d.density_drop),
        ("density_oil", d.density_oil),
        ("volume", d.volume),
        ("container_radius", d.container_radius),
    ];
    for (key, v) in fields {
        if !(v.is_finite() && v > 0.0) {
            return Err(format!("[dimensional] {key} = {}: must be a positive number", Num(v)));
        }
    }
    if !(d.oil_depth.is_finite() && d.oil_depth >= 0.0) {
        return Err(format!("[dimensional] oil_depth = {}: must be a non-negative number", Num(d.oil_depth)));
    }
    if !d.wall_angle.is_finite() {
        return Err(format!("[dimensional] wall_angle = {}: must be a finite number", Num(d.wall_angle)));
    }
    // The modulus in the table's own units (the scaled rules follow; ν and
    // θw, the same in both tables, are checked there).
    for (k, e) in d.young.as_ref().map(PerCap::pair).into_iter().flatten().enumerate() {
        if !(e.is_finite() && e > 0.0) {
            return Err(format!("[dimensional] young = {} mN/m on Γ{}: must be a positive number", Num(e), k + 1));
        }
    }
    Ok(())
}

impl Parameters {
    /// The feasibility rules of SPEC §2 for the membrane-free lens
    /// (tensions, Neumann triangle, Bo, D, container, wall angle), as in a
    /// configuration; the fit keeps its trial parameters to them.
    pub fn check_lens(&self) -> Result<(), String> {
        check_lens(self, None)
    }
}

/// The feasibility rules of SPEC §2.
fn check_parameters(p: &Parameters, dim: Option<&Dimensional>) -> Result<(), String> {
    check_lens(p, dim)?;
    let (g1, g2) = (p.gamma1, p.gamma2);
    if let Some(nu) = p.poisson
        && !(0.0..1.0).contains(&nu)
    {
        return Err(format!("{}poisson = {}: must satisfy 0 ≤ ν < 1", table(dim), Num(nu)));
    }
    if let Some(e) = p.young {
        for (k, (ek, gk)) in e.iter().zip([g1, g2]).enumerate() {
            if *ek <= 0.0 {
                return Err(format!("young = {} on Γ{}: must be > 0", Num(*ek), k + 1));
            }
            let nu = p.poisson.unwrap_or(0.0);
            if ek / (1.0 + nu) <= gk {
                // Named in the units the values were given in.
                let (e_in, g_in, unit, tension) = match dim {
                    Some(d) => {
                        let e = d.young.as_ref().map_or(*ek, |y| y.pair()[k]);
                        let (g, name) =
                            [(d.tension_drop_air, "tension_drop_air"), (d.tension_drop_oil, "tension_drop_oil")][k];
                        (e, g, " mN/m", name)
                    }
                    None => (*ek, gk, "", ["gamma1", "gamma2"][k]),
                };
                return Err(format!(
                    "{}young = {}{unit}, poisson = {} on Γ{}: membrane convexity violated, E/(1+ν) = {:.4}{unit} ≤ {tension} = {}{unit} (the relaxed energy would have no crumpled state)",
                    table(dim),
                    Num(e_in),
                    Num(nu),
                    k + 1,
                    e_in / (1.0 + nu),
                    Num(g_in)
                ));
            }
        }
    }
    Ok(())
}

/// How a key that both tables share is named: `[dimensional] ` when the
/// values came from that table.
fn table(dim: Option<&Dimensional>) -> &'static str {
    if dim.is_some() { "[dimensional] " } else { "" }
}

/// The lens rules of [`check_parameters`].
fn check_lens(p: &Parameters, dim: Option<&Dimensional>) -> Result<(), String> {
    let (g1, g2) = (p.gamma1, p.gamma2);
    if g1 <= 0.0 || g2 <= 0.0 {
        return Err(format!("gamma1 = {}, gamma2 = {}: tensions must be positive", Num(g1), Num(g2)));
    }
    // Neumann triangle: each of γ1, γ2, γ3 = 1 below the sum of the other two.
    let violated = if g1 >= g2 + 1.0 {
        Some(("γ1", "γ2 + γ3", "the oil would spread over the drop's air face"))
    } else if g2 >= g1 + 1.0 {
        Some(("γ2", "γ1 + γ3", "air would intrude between drop and oil"))
    } else if 1.0 >= g1 + g2 {
        Some(("γ3", "γ1 + γ2", "the drop would spread as a film over the oil"))
    } else {
        None
    };
    if let Some((big, sum, why)) = violated {
        let values = match dim {
            Some(d) => format!(
                "[dimensional] tension_drop_air = {}, tension_drop_oil = {}, tension_oil_air = {} mN/m",
                Num(d.tension_drop_air),
                Num(d.tension_drop_oil),
                Num(d.tension_oil_air)
            ),
            None => format!("gamma1 = {}, gamma2 = {} (γ3 = 1)", Num(g1), Num(g2)),
        };
        return Err(format!("{values}: Neumann triangle violated ({big} ≥ {sum}); no floating lens exists: {why}"));
    }
    if p.bond < 0.0 {
        return Err(format!("bond = {}: must be ≥ 0", Num(p.bond)));
    }
    if p.density_ratio <= 0.0 {
        return Err(format!("density_ratio = {}: must be > 0", Num(p.density_ratio)));
    }
    if p.container_radius <= 0.0 {
        return Err(format!("container_radius = {}: must be > 0", Num(p.container_radius)));
    }
    if p.oil_depth < 0.0 {
        return Err(format!("oil_depth = {}: must be ≥ 0", Num(p.oil_depth)));
    }
    if p.wall_angle.abs() >= std::f64::consts::FRAC_PI_2 {
        return Err(format!(
            "{}wall_angle = {}: the meniscus slope must lie in (−π/2, π/2)",
            table(dim),
            Num(p.wall_angle)
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn worked_example_is_valid() {
        let p = Problem::worked_example();
        assert_eq!(p.volume_ratios, vec![0.84, 0.82, 0.75]);
    }

    #[test]
    fn volume_ratios_sorted_away_from_one() {
        let text = WORKED_EXAMPLE.replace("volume_ratios = [0.84, 0.82, 0.75]", "volume_ratios = [0.5, 0.9, 0.9, 0.7]");
        let p = Problem::from_toml(&text, "t.toml").unwrap();
        assert_eq!(p.volume_ratios, vec![0.9, 0.7, 0.5]);
    }
}
