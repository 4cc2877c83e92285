//! Output files of SPEC §8: `summary.json` (parameters and one record per
//! state), per state `nodes.csv` and `elements.csv`, and the figures
//! ([`figures`]). Every file is written atomically (a temporary file in the
//! same directory, then a rename), so an interrupted or failed run never
//! leaves a half-written file, and `summary.json` is rewritten after each
//! state, so what was computed before a failure is kept.

pub mod figures;

use crate::assembly::Model;
use crate::config::units::Scales;
use crate::config::{Dimensional, Problem};
use crate::energy::membrane::Regime;
use crate::geometry::{CURVE_NAMES, Shape};
use crate::state::{self, Crossing, ElementState, RegimeInterval};
use serde::Serialize;
use std::collections::BTreeMap;
use std::io;
use std::path::{Path, PathBuf};

/// Write `bytes` to `path` atomically: a temporary sibling, then a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> io::Result<()> {
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir)?;
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let tmp = dir.join(format!(".{name}.tmp.{}", std::process::id()));
    std::fs::write(&tmp, bytes)?;
    std::fs::rename(&tmp, path).inspect_err(|_| {
        let _ = std::fs::remove_file(&tmp);
    })
}

/// Base names of a run's overview figures in its output directory (each
/// as `.svg` and `.png`): all states' profiles, and their tensions.
pub const OVERVIEW_FIGURES: [&str; 2] = ["profiles", "tensions"];

/// Remove the states of an earlier `solve` from `out` (when its
/// `summary.json` is floatdrop's): a state the new run does not reach must
/// not look computed by it. Only floatdrop's own names go — `reference/`,
/// `last_converged/` and `v<Ṽ>/` holding a `nodes.csv`, and the overview
/// figures; anything else in `out` stays.
pub fn clear_previous_run(out: &Path) -> Result<(), OutputError> {
    let err = |path: &Path| {
        let path = path.display().to_string();
        move |source| OutputError { path, source }
    };
    let ours = std::fs::read_to_string(out.join("summary.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .is_some_and(|v| v["program"] == "floatdrop");
    if !ours {
        return Ok(());
    }
    for entry in std::fs::read_dir(out).map_err(err(out))? {
        let path = entry.map_err(err(out))?.path();
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let state = name == "reference"
            || name == "last_converged"
            || name.strip_prefix('v').is_some_and(|v| v.parse::<f64>().is_ok());
        let figure = name
            .rsplit_once('.')
            .is_some_and(|(base, ext)| OVERVIEW_FIGURES.contains(&base) && matches!(ext, "png" | "svg"));
        if state && path.join("nodes.csv").is_file() {
            std::fs::remove_dir_all(&path).map_err(err(&path))?;
        } else if figure && path.is_file() {
            std::fs::remove_file(&path).map_err(err(&path))?;
        }
    }
    Ok(())
}

/// An I/O error with the file it concerns.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {source}")]
pub struct OutputError {
    /// The file.
    pub path: String,
    /// What went wrong.
    pub source: io::Error,
}

/// Write atomically, naming the file in the error.
pub fn write_file(path: &Path, bytes: &[u8]) -> Result<(), OutputError> {
    write_atomic(path, bytes).map_err(|source| OutputError { path: path.display().to_string(), source })
}

/// Parameters block of `summary.json`: the non-dimensional set and, when
/// given, the dimensional input with its scales.
#[derive(Clone, Debug, Serialize)]
pub struct ParametersRecord {
    /// γ1, γ2, Bo, D, θw, R, h, E on (Γ1, Γ2), ν.
    #[serde(flatten)]
    pub physics: crate::config::Parameters,
    /// N1, N2, N3.
    pub elements: [usize; 3],
    /// Non-penetration on.
    pub contact: bool,
    /// Requested Ṽ.
    pub volume_ratios: Vec<f64>,
    /// `volume_ratios` are the side-view silhouettes' V_sil/V0.
    pub silhouette_volumes: bool,
    /// Dimensional input and its scales.
    pub dimensional: Option<DimensionalRecord>,
}

/// The dimensional input with the derived scales.
#[derive(Clone, Debug, Serialize)]
pub struct DimensionalRecord {
    /// As given (mN/m, kg/m³, µL, mm, rad).
    #[serde(flatten)]
    pub input: Dimensional,
    /// Length scale ℓ = V0^(1/3), mm.
    pub length_scale_mm: f64,
    /// Tension scale γ3, mN/m.
    pub tension_scale_mn_per_m: f64,
}

impl ParametersRecord {
    /// The record of a problem.
    pub fn new(problem: &Problem) -> Self {
        let p = &problem.parameters;
        Self {
            physics: p.clone(),
            elements: problem.elements,
            contact: problem.contact,
            volume_ratios: problem.volume_ratios.clone(),
            silhouette_volumes: problem.silhouette_volumes,
            dimensional: problem.dimensional.as_ref().map(|d| DimensionalRecord {
                input: d.clone(),
                length_scale_mm: d.scales().length_mm,
                tension_scale_mn_per_m: d.tension_oil_air,
            }),
        }
    }
}

/// Which state.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StateKind {
    /// Membrane-free reference state.
    Reference,
    /// Encapsulated state at Ṽ.
    Current,
}

/// Per-regime area fractions of a cap.
pub type AreaFraction = BTreeMap<&'static str, f64>;

/// One state of `summary.json` (SPEC §8).
#[derive(Clone, Debug, Serialize)]
pub struct StateRecord {
    /// Reference or current.
    pub kind: StateKind,
    /// Ṽ.
    pub volume_ratio: f64,
    /// Converged to the tolerance (always true for a recorded state).
    pub converged: bool,
    /// Newton iterations spent reaching this state (from the previous one).
    pub iterations: usize,
    /// Residual norm of the state.
    pub residual: f64,
    /// Energy, pressures, triple line, apices, wall height and volumes.
    #[serde(flatten)]
    pub scalars: state::Summary,
    /// No curve crosses itself or another.
    pub admissible: bool,
    /// Where curves cross (empty when admissible).
    pub crossings: Vec<Crossing>,
    /// Unstable modes of the state (0: a local minimum of the energy at
    /// its volumes; null where the factorisation cannot tell), see
    /// [`state::unstable_modes`].
    pub unstable_modes: Option<usize>,
    /// Contact report (null when the run has no non-penetration).
    pub contact: Option<crate::state::ContactReport>,
    /// Where the path's branch ended on its way from Ṽ = 1 to this state
    /// and it went on from a landing beyond: a fold (the film snaps
    /// through) or a stall, with the Ṽ of each and of its landing (empty
    /// for a path that follows one branch throughout): those of the path
    /// described by `path`, whose steps and stops decide where it passes a
    /// fold.
    pub snap_throughs: Vec<crate::solver::continuation::SnapThrough>,
    /// The mesh and model the path ran on between its stops, where its
    /// snap-throughs were seen (null for the reference state).
    pub path: Option<crate::evaporation::PathRecord>,
    /// The scalars in the units of a `[dimensional]` input (absent
    /// without one).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub in_units: Option<crate::config::units::InUnits>,
    /// Regime intervals per cap (in s0).
    pub regimes: BTreeMap<&'static str, Vec<RegimeInterval>>,
    /// Area fraction of each regime per cap.
    pub area_fraction: BTreeMap<&'static str, AreaFraction>,
    /// Files of this state, relative to the output directory.
    pub files: BTreeMap<&'static str, String>,
}

/// Everything post-processed about one converged state.
pub struct StateOutput {
    /// The summary record.
    pub record: StateRecord,
    /// Current curves.
    pub shape: Shape,
    /// Reference curves.
    pub reference: Shape,
    /// Element states of the caps (current states).
    pub elements: Option<[Vec<ElementState>; 2]>,
    /// The scales of a `[dimensional]` input, for the CSVs' columns in its units.
    pub scales: Option<Scales>,
}

impl StateOutput {
    /// Post-process the converged state `x` of `model`. `reference` is the
    /// reference shape; `iterations` the effort spent reaching this state.
    pub fn new(kind: StateKind, model: &Model, x: &[f64], reference: &Shape, iterations: usize) -> Self {
        let sm = state::summary(model, x);
        let shape = model.layout.shape(x);
        let mut f = vec![0.0; x.len()];
        let residual = model.evaluate(x, &mut f, None).map(|_| model.residual_norm(&f)).unwrap_or(f64::NAN);
        let crossings = state::crossings(&shape);
        let contact = state::contact_report(model, x);
        let (mut regimes, mut area_fraction) = (BTreeMap::new(), BTreeMap::new());
        let elements = match &model.caps {
            crate::assembly::Caps::Membrane { laws, reference: refc, .. } => {
                let mut els: [Vec<ElementState>; 2] =
                    std::array::from_fn(|c| state::cap_elements(model, x, c).expect("membrane cap"));
                if let Some((_, pressures)) = &contact {
                    for (c, cap) in els.iter_mut().enumerate() {
                        for (e, el) in cap.iter_mut().enumerate() {
                            el.contact_pressure = 0.5 * (pressures[c][e] + pressures[c][e + 1]);
                        }
                    }
                }
                for c in 0..2 {
                    let iv = state::regime_intervals(&laws[c], &els[c]);
                    let fr = state::area_fractions(&refc[c], &iv);
                    regimes.insert(CURVE_NAMES[c], iv);
                    area_fraction.insert(CURVE_NAMES[c], fractions(fr));
                }
                Some(els)
            }
            crate::assembly::Caps::Liquid => {
                // The membrane forms stress-free on the reference state: τ = γα, taut.
                for c in 0..2 {
                    let iv = vec![RegimeInterval { regime: Regime::Taut, s0_start: 0.0, s0_end: 1.0 }];
                    regimes.insert(CURVE_NAMES[c], iv);
                    area_fraction.insert(CURVE_NAMES[c], fractions([1.0, 0.0, 0.0, 0.0]));
                }
                None
            }
        };
        let record = StateRecord {
            kind,
            volume_ratio: if kind == StateKind::Reference { 1.0 } else { model.physics.drop_volume },
            converged: true,
            iterations,
            residual,
            scalars: sm,
            admissible: crossings.is_empty(),
            crossings,
            unstable_modes: state::unstable_modes(model, x),
            contact: contact.map(|c| c.0),
            snap_throughs: Vec::new(),
            path: None,
            in_units: None,
            regimes,
            area_fraction,
            files: BTreeMap::new(),
        };
        Self { record, shape, reference: reference.clone(), elements, scales: None }
    }

    /// The record with its scalars, and the CSVs with their lengths,
    /// tensions and contact pressures, also in the units of `dimensional`
    /// (a run from a `[dimensional]` table).
    pub fn with_units(mut self, dimensional: Option<&Dimensional>) -> Self {
        self.record.in_units = dimensional.map(|d| d.in_units(&self.record.scalars));
        self.scales = dimensional.map(Dimensional::scales);
        self
    }

    /// The record with the path's snap-throughs up to it (from the
    /// continuation's `stats`) and what the path ran on.
    pub fn with_path(
        mut self,
        stats: &crate::solver::continuation::Stats,
        path: crate::evaporation::PathRecord,
    ) -> Self {
        self.record.snap_throughs = stats.snaps.clone();
        self.record.path = Some(path);
        self
    }

    /// Name of this state's subdirectory.
    pub fn dir_name(&self) -> String {
        match self.record.kind {
            StateKind::Reference => "reference".into(),
            StateKind::Current => format!("v{:.4}", self.record.volume_ratio),
        }
    }

    /// Write nodes.csv, elements.csv (current states) and the figures under
    /// `out/<dir_name>/`, recording the paths in the record.
    pub fn write(&mut self, out: &Path, figures: bool, container_radius: f64) -> Result<(), OutputError> {
        let dir = self.dir_name();
        self.write_as(out, &dir, figures, container_radius)
    }

    /// [`StateOutput::write`] into `out/<dir>/`.
    pub fn write_as(&mut self, out: &Path, dir: &str, figures: bool, container_radius: f64) -> Result<(), OutputError> {
        let dir = dir.to_string();
        let rel = |name: &str| format!("{dir}/{name}");
        write_file(&out.join(rel("nodes.csv")), nodes_csv(&self.shape, &self.reference, self.scales).as_bytes())?;
        self.record.files.insert("nodes", rel("nodes.csv"));
        if let Some(els) = &self.elements {
            write_file(&out.join(rel("elements.csv")), elements_csv(els, self.scales).as_bytes())?;
            self.record.files.insert("elements", rel("elements.csv"));
        }
        if figures {
            let fig = figures::ProfileState::of(self);
            let title = match (self.record.kind, &self.record.contact) {
                (StateKind::Reference, _) => "reference state".to_string(),
                (StateKind::Current, Some(_)) => format!("V/V₀ = {:.3}, contact on", self.record.volume_ratio),
                (StateKind::Current, None) => {
                    format!("V/V₀ = {:.3}, contact off (paper model)", self.record.volume_ratio)
                }
            };
            let base = out.join(&dir).join("profile");
            figures::profile(&base, std::slice::from_ref(&fig), container_radius, &title, self.scales)?;
            self.record.files.insert("profile", rel("profile.svg"));
            if let Some(els) = &self.elements {
                let close = format!("{title}: triple line");
                figures::triple_line(&out.join(&dir).join("triple_line"), &fig, &close, self.scales)?;
                self.record.files.insert("triple_line", rel("triple_line.svg"));
                figures::tensions(&out.join(&dir).join("tensions"), &[(self.record.volume_ratio, els)], self.scales)?;
                self.record.files.insert("tensions", rel("tensions.svg"));
            }
        }
        Ok(())
    }
}

fn fractions(f: [f64; 4]) -> AreaFraction {
    Regime::ALL.iter().zip(f).map(|(r, v)| (r.name(), v)).collect()
}

/// nodes.csv: curve, s0, r, z, r0, z0 (s0 the normalised reference arc
/// length; for Γ3, whose nodes are not material, the reference meniscus node
/// of the same index); with the `scales` of a `[dimensional]` input also
/// r_mm, z_mm, r0_mm, z0_mm.
pub fn nodes_csv(shape: &Shape, reference: &Shape, scales: Option<Scales>) -> String {
    let mut out = String::from("curve,s0,r,z,r0,z0");
    out += if scales.is_some() { ",r_mm,z_mm,r0_mm,z0_mm\n" } else { "\n" };
    for c in 0..3 {
        let s0 = state::reference_arclength(&reference.curves[c]);
        for (i, (p, p0)) in shape.curves[c].iter().zip(&reference.curves[c]).enumerate() {
            out += &format!("{},{:.12},{:.12},{:.12},{:.12},{:.12}", CURVE_NAMES[c], s0[i], p.r, p.z, p0.r, p0.z);
            if let Some(u) = scales {
                let l = u.length_mm;
                out += &format!(",{:.12},{:.12},{:.12},{:.12}", p.r * l, p.z * l, p0.r * l, p0.z * l);
            }
            out += "\n";
        }
    }
    out
}

/// elements.csv: curve, s0_mid, lambda_s, lambda_theta, tau_s, tau_theta,
/// regime, contact_pressure (tensions in units of γ3, the pressure of γ3/ℓ);
/// with the `scales` of a `[dimensional]` input also tau_s_mn_per_m,
/// tau_theta_mn_per_m, contact_pressure_pa.
pub fn elements_csv(elements: &[Vec<ElementState>; 2], scales: Option<Scales>) -> String {
    let mut out = String::from("curve,s0_mid,lambda_s,lambda_theta,tau_s,tau_theta,regime,contact_pressure");
    out += if scales.is_some() { ",tau_s_mn_per_m,tau_theta_mn_per_m,contact_pressure_pa\n" } else { "\n" };
    for (c, els) in elements.iter().enumerate() {
        for e in els {
            out += &format!(
                "{},{:.12},{:.12},{:.12},{:.12e},{:.12e},{},{:.6e}",
                CURVE_NAMES[c],
                e.s0_mid,
                e.lambda_s,
                e.lambda_theta,
                e.tau_s,
                e.tau_theta,
                e.regime.name(),
                e.contact_pressure
            );
            if let Some(u) = scales {
                let g = u.tension_mn_per_m;
                out += &format!(
                    ",{:.12e},{:.12e},{:.6e}",
                    e.tau_s * g,
                    e.tau_theta * g,
                    e.contact_pressure * u.pressure_pa()
                );
            }
            out += "\n";
        }
    }
    out
}

/// The whole `summary.json`.
#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    /// Program and version.
    pub program: &'static str,
    /// Version.
    pub version: &'static str,
    /// Configuration file (or "built-in example").
    pub config: String,
    /// Parameters.
    pub parameters: ParametersRecord,
    /// Solver settings used.
    pub solver: crate::config::SolverSettings,
    /// "complete", "running" or "failed".
    pub status: &'static str,
    /// Why the run stopped early.
    pub error: Option<String>,
    /// The states, reference first.
    pub states: Vec<StateRecord>,
    /// Where a stopped evaporation path got to (not a requested state;
    /// files under `last_converged/`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub last_converged: Option<StateRecord>,
}

impl Summary {
    /// An empty summary for `problem`.
    pub fn new(problem: &Problem) -> Self {
        Self {
            program: "floatdrop",
            version: env!("CARGO_PKG_VERSION"),
            config: problem.source.clone(),
            parameters: ParametersRecord::new(problem),
            solver: problem.solver.clone(),
            status: "running",
            error: None,
            states: Vec::new(),
            last_converged: None,
        }
    }

    /// Write `out/summary.json` atomically.
    pub fn write(&self, out: &Path) -> Result<PathBuf, OutputError> {
        let path = out.join("summary.json");
        let json = serde_json::to_string_pretty(self).expect("summary serialises");
        write_file(&path, json.as_bytes())?;
        Ok(path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atomic_write_replaces_and_leaves_no_temporary() {
        let dir = std::env::temp_dir().join(format!("floatdrop-atomic-{}", std::process::id()));
        let path = dir.join("a.txt");
        write_atomic(&path, b"one").unwrap();
        write_atomic(&path, b"two").unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "two");
        let names: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names.len(), 1, "temporary files left: {names:?}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
