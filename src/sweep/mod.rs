//! `floatdrop sweep`: morphological phase diagrams (SPEC §6, §8). A sweep is
//! a base configuration, a set of axes (any configuration key, a list of
//! values or a range) and a target Ṽ; every grid point runs the evaporation
//! path from Ṽ = 1 to the target.
//!
//! Layout of the output directory:
//!
//! - `sweep.json` — the sweep's definition (base configuration, axes, target,
//!   figure layout). A rerun with a different definition in the same
//!   directory is refused, so results of two sweeps are never mixed.
//! - `points/NNNNN.json` — one record per grid point, written atomically when
//!   the point finishes: its axis values, status (`complete`, `stopped`,
//!   `no_floating_state`, `invalid`), the reason of a failure, its
//!   parameters and final state (as in `summary.json`'s `parameters` and
//!   `states[]`), its table row and the profiles for the figures. A rerun skips every point with a record, so a
//!   killed run loses only the points in flight.
//! - `table.csv`, `diagram.svg/png` (panel grid in the paper's layout) and,
//!   for two axes, `regime_map.svg/png` — assembled from the point records
//!   at the end of an unsharded run, or by `--merge`.
//!
//! Sharding: `--shard K/N` runs the points whose index i has i mod N = K − 1,
//! so N processes (a Slurm job array, GNU parallel) share the grid with no
//! coordination other than the shared directory.

pub mod diagram;
pub mod spec;

use crate::evaporation;
use crate::output::figures::ProfileState;
use crate::output::{OutputError, StateKind, StateOutput, write_file};
use crate::reference;
use crate::run::{evaporation_options, reference_options};
use serde::{Deserialize, Serialize};
use spec::{Point, Sweep};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Why a sweep cannot run or be assembled.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// The sweep file or the directory's definition is invalid.
    #[error("{0}")]
    Definition(String),
    /// A file could not be written.
    #[error(transparent)]
    Output(#[from] OutputError),
    /// A file could not be read.
    #[error("{path}: {message}")]
    Read {
        /// The file.
        path: String,
        /// What went wrong.
        message: String,
    },
}

/// How a grid point ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// The path reached the target Ṽ.
    Complete,
    /// The evaporation path stopped before the target (the last converged state is kept).
    Stopped,
    /// No reference state: the drop sinks, touches the floor or the wall, the oil dewets.
    NoFloatingState,
    /// The point's configuration violates a rule of SPEC §2.
    Invalid,
}

impl Status {
    /// Name as in the files.
    pub fn name(self) -> &'static str {
        match self {
            Status::Complete => "complete",
            Status::Stopped => "stopped",
            Status::NoFloatingState => "no_floating_state",
            Status::Invalid => "invalid",
        }
    }
}

/// What the figures need of a point's final (or last converged) state.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Profile {
    /// Container radius R.
    pub container_radius: f64,
    /// Ṽ of the drawn state.
    pub volume_ratio: f64,
    /// Current curves.
    pub current: crate::geometry::Shape,
    /// Reference curves.
    pub reference: crate::geometry::Shape,
    /// Regime of every cap element.
    pub regimes: Option<[Vec<crate::energy::membrane::Regime>; 2]>,
    /// Crossing points.
    pub crossings: Vec<crate::geometry::Point>,
    /// Element midpoints in contact.
    pub contacts: Vec<crate::geometry::Point>,
    /// No curve crosses.
    pub admissible: bool,
    /// The run had non-penetration on.
    pub contact: bool,
}

impl Profile {
    fn of(s: &StateOutput, container_radius: f64) -> Self {
        let p = ProfileState::of(s);
        Self {
            container_radius,
            volume_ratio: s.record.volume_ratio,
            current: p.shape,
            reference: s.reference.clone(),
            regimes: p.regimes,
            crossings: p.crossings,
            contacts: p.contacts,
            admissible: s.record.admissible,
            contact: s.record.contact.is_some(),
        }
    }

    /// The panel to draw.
    pub fn panel(&self) -> ProfileState {
        ProfileState {
            shape: self.current.clone(),
            reference: Some(self.reference.clone()),
            regimes: self.regimes.clone(),
            crossings: self.crossings.clone(),
            contacts: self.contacts.clone(),
            apparent: None,
        }
    }
}

/// The record of one grid point (`points/NNNNN.json`).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PointRecord {
    /// Grid index.
    pub index: usize,
    /// Axis values, in axis order.
    pub values: Vec<(String, toml::Value)>,
    /// How it ended.
    pub status: Status,
    /// Why it did not complete.
    pub reason: Option<String>,
    /// Wall time of the point, s.
    pub seconds: f64,
    /// The point's parameters, as `summary.json`'s `parameters` (with a
    /// `[dimensional]` input's scales); absent for an invalid point.
    #[serde(default)]
    pub parameters: Option<serde_json::Value>,
    /// The table row (column → value), see [`table_columns`].
    pub row: serde_json::Map<String, serde_json::Value>,
    /// The final state (or, when stopped, the last converged one) as in
    /// `summary.json`'s `states[]`.
    pub state: Option<serde_json::Value>,
    /// Profiles for the figures.
    pub profile: Option<Profile>,
}

/// Options of a sweep run.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// Worker threads (None: all cores).
    pub jobs: Option<usize>,
    /// (K, N): run the K-th (1-based) of N disjoint subsets.
    pub shard: Option<(usize, usize)>,
    /// Show a progress bar.
    pub progress: bool,
}

/// What a run did.
#[derive(Clone, Debug, Default)]
pub struct RunSummary {
    /// Points of this shard.
    pub points: usize,
    /// Already finished, skipped.
    pub skipped: usize,
    /// Computed now.
    pub computed: usize,
    /// Of those, not complete.
    pub failed: usize,
    /// Wall time of the computed points, s.
    pub seconds: f64,
}

fn point_path(out: &Path, index: usize) -> PathBuf {
    out.join("points").join(format!("{index:05}.json"))
}

/// Read a point record, if present and for this grid point.
fn read_point(out: &Path, point: &Point) -> Option<PointRecord> {
    let text = std::fs::read_to_string(point_path(out, point.index)).ok()?;
    let rec: PointRecord = serde_json::from_str(&text).ok()?;
    (rec.index == point.index && rec.values == point.values).then_some(rec)
}

/// Run the sweep's points (of the shard, skipping finished ones) into `out`.
pub fn run(sweep: &Sweep, out: &Path, opts: &RunOptions) -> Result<RunSummary, SweepError> {
    sweep.claim(out)?;
    let points: Vec<Point> =
        sweep.points().into_iter().filter(|p| opts.shard.is_none_or(|(k, n)| p.index % n == k - 1)).collect();
    let pending: Vec<&Point> = points.iter().filter(|p| read_point(out, p).is_none()).collect();
    let mut summary =
        RunSummary { points: points.len(), skipped: points.len() - pending.len(), ..RunSummary::default() };
    let bar = if opts.progress {
        let bar = indicatif::ProgressBar::new(pending.len() as u64);
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{spinner} sweep [{bar:30}] {pos}/{len} points {msg} ({elapsed}, eta {eta})",
            )
            .expect("valid template")
            .progress_chars("=> "),
        );
        bar
    } else {
        indicatif::ProgressBar::hidden()
    };
    let failed = std::sync::atomic::AtomicUsize::new(0);
    let start = Instant::now();
    // Greedy list scheduling: every worker takes the next pending point
    // (point costs differ by orders of magnitude; static splitting idles).
    let next = std::sync::atomic::AtomicUsize::new(0);
    let first_error: std::sync::Mutex<Option<SweepError>> = std::sync::Mutex::new(None);
    let work = || {
        rayon::scope(|s| {
            for _ in 0..rayon::current_num_threads() {
                s.spawn(|_| {
                    loop {
                        let k = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        if k >= pending.len() || first_error.lock().map(|e| e.is_some()).unwrap_or(true) {
                            break;
                        }
                        let p = pending[k];
                        let rec = isolated(p, || run_point(sweep, p));
                        if rec.status != Status::Complete {
                            let f = failed.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
                            bar.set_message(format!("({f} not complete)"));
                        }
                        let json = serde_json::to_string_pretty(&rec).expect("point record serialises");
                        if let Err(e) = write_file(&point_path(out, p.index), json.as_bytes())
                            && let Ok(mut slot) = first_error.lock()
                        {
                            slot.get_or_insert(e.into());
                        }
                        bar.inc(1);
                    }
                });
            }
        })
    };
    match opts.jobs {
        Some(n) => rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .map_err(|e| SweepError::Definition(format!("--jobs {n}: {e}")))?
            .install(work),
        None => work(),
    }
    let result = match first_error.into_inner() {
        Ok(Some(e)) => Err(e),
        _ => Ok(()),
    };
    bar.finish_and_clear();
    result?;
    summary.computed = pending.len();
    summary.failed = failed.into_inner();
    summary.seconds = start.elapsed().as_secs_f64();
    Ok(summary)
}

/// The record of `run` (one point), with a panic turned into a `stopped`
/// record naming it: a bug hit by one point must not end a sweep, which
/// could then never be resumed past that point.
fn isolated(point: &Point, run: impl FnOnce() -> PointRecord) -> PointRecord {
    let start = Instant::now();
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(run)).unwrap_or_else(|payload| {
        let what = payload
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| payload.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "unknown panic".into());
        let mut rec = new_record(point);
        rec.status = Status::Stopped;
        rec.reason = Some(format!("internal error (a bug; please report it with this point): {what}"));
        rec.row.insert("converged".into(), false.into());
        finished(rec, start)
    })
}

/// The record of a point before it runs: its axis values and index.
fn new_record(point: &Point) -> PointRecord {
    let mut row = serde_json::Map::new();
    for (k, v) in &point.values {
        row.insert(k.clone(), toml_to_json(v));
    }
    row.insert("index".into(), point.index.into());
    PointRecord {
        index: point.index,
        values: point.values.clone(),
        status: Status::Invalid,
        reason: None,
        seconds: 0.0,
        parameters: None,
        row,
        state: None,
        profile: None,
    }
}

/// `rec` with its wall time since `start` and its status and reason in the row.
fn finished(mut rec: PointRecord, start: Instant) -> PointRecord {
    rec.seconds = start.elapsed().as_secs_f64();
    rec.row.insert("status".into(), rec.status.name().into());
    rec.row.insert("reason".into(), rec.reason.clone().into());
    rec
}

/// Evaporate one grid point to the target; failures become records.
pub fn run_point(sweep: &Sweep, point: &Point) -> PointRecord {
    let start = Instant::now();
    let mut rec = new_record(point);
    let finish = |rec: PointRecord| finished(rec, start);
    let problem = match sweep.problem(point) {
        Ok(p) => p,
        Err(e) => {
            rec.reason = Some(e.to_string());
            return finish(rec);
        }
    };
    rec.row.insert("contact".into(), problem.contact.into());
    rec.parameters = serde_json::to_value(crate::output::ParametersRecord::new(&problem)).ok();
    let params = &problem.parameters;
    if let Some(d) = &problem.dimensional {
        rec.row.insert("length_scale_mm".into(), (d.scales().length_mm).into());
        rec.row.insert("bond_number".into(), params.bond.into());
    }
    let reference = match reference::solve(params, &reference_options(&problem)) {
        Ok(r) => r,
        Err(e) => {
            rec.status = Status::NoFloatingState;
            rec.reason = Some(crate::run::RunError::no_reference(&problem, e).to_string());
            return finish(rec);
        }
    };
    let ref_shape = reference.shape();
    let mut last: Option<StateOutput> = None;
    let result = evaporation::evaporate(
        &reference,
        evaporation::laws(params),
        &problem.volume_ratios,
        &evaporation_options(&problem),
        |s| {
            last = Some(
                StateOutput::new(StateKind::Current, s.model, s.x, &ref_shape, s.stats.newton_iterations)
                    .with_units(problem.dimensional.as_ref())
                    .with_path(s.stats, s.path),
            );
        },
    );
    rec.status = match &result {
        Ok(_) => Status::Complete,
        Err(e) => {
            rec.reason = Some(format!("evaporation path stopped: {e}"));
            Status::Stopped
        }
    };
    rec.row.insert("converged".into(), (rec.status == Status::Complete).into());
    if let Some(s) = &last {
        fill_row(&mut rec.row, s);
        rec.state = Some(serde_json::to_value(&s.record).expect("state serialises"));
        rec.profile = Some(Profile::of(s, params.container_radius));
    }
    finish(rec)
}

fn toml_to_json(v: &toml::Value) -> serde_json::Value {
    serde_json::to_value(v).unwrap_or(serde_json::Value::Null)
}

/// Relaxed regimes whose patches the table lists.
const RELAXED: [crate::energy::membrane::Regime; 3] = [
    crate::energy::membrane::Regime::Crumpled,
    crate::energy::membrane::Regime::CircumferentialWrinkling,
    crate::energy::membrane::Regime::MeridionalWrinkling,
];

fn fill_row(row: &mut serde_json::Map<String, serde_json::Value>, s: &StateOutput) {
    let r = &s.record;
    row.insert("volume_ratio".into(), r.volume_ratio.into());
    row.insert("admissible".into(), r.admissible.into());
    row.insert("unstable_modes".into(), r.unstable_modes.into());
    let active = r.contact.as_ref().is_some_and(|c| c.active_pairs > 0);
    row.insert("contact_active".into(), active.into());
    row.insert("p".into(), r.scalars.p.into());
    row.insert("q".into(), r.scalars.q.into());
    row.insert("triple_r".into(), r.scalars.triple_line.r.into());
    row.insert("triple_z".into(), r.scalars.triple_line.z.into());
    row.insert("apparent_triple_r".into(), r.scalars.apparent_triple_line.r.into());
    let folds: Vec<String> = r.snap_throughs.iter().map(|s| format!("{}:{:.6}", s.cause.name(), s.at)).collect();
    row.insert("snap_throughs".into(), folds.join(";").into());
    // What the path that passed them ran on (a two-level path's coarse mesh).
    if let Some(path) = &r.path {
        let [a, b, c] = path.elements;
        let contact = if path.contact { "contact" } else { "no contact" };
        row.insert("path".into(), format!("{a}/{b}/{c} {contact}").into());
    }
    if let Some(u) = &r.in_units {
        row.insert("p_pa".into(), u.p_pa.into());
        row.insert("q_pa".into(), u.q_pa.into());
        row.insert("triple_r_mm".into(), u.triple_line_r_mm.into());
        row.insert("triple_z_mm".into(), u.triple_line_z_mm.into());
        row.insert("apparent_triple_r_mm".into(), u.apparent_triple_line_r_mm.into());
    }
    for cap in ["gamma1", "gamma2"] {
        for regime in crate::energy::membrane::Regime::ALL {
            let f = r.area_fraction.get(cap).and_then(|m| m.get(regime.name())).copied().unwrap_or(0.0);
            row.insert(format!("{cap}_{}_fraction", regime.name()), f.into());
        }
        for regime in RELAXED {
            let extent: Vec<String> = r.regimes.get(cap).map_or(Vec::new(), |iv| {
                iv.iter().filter(|i| i.regime == regime).map(|i| format!("{:.4}:{:.4}", i.s0_start, i.s0_end)).collect()
            });
            row.insert(format!("{cap}_{}_s0", regime.name()), extent.join(";").into());
        }
    }
}

/// Columns of `table.csv` after the axes; a sweep of `[dimensional]`
/// inputs (`dimensional`) adds each point's scales ℓ (mm) and Bo, and its
/// pressures (Pa) and triple line (mm) in those units — the non-dimensional
/// values of points with different volumes are in different units.
pub fn table_columns(dimensional: bool) -> Vec<String> {
    let mut cols: Vec<&str> =
        vec!["status", "converged", "admissible", "unstable_modes", "contact", "contact_active", "volume_ratio"];
    if dimensional {
        cols.extend(["length_scale_mm", "bond_number"]);
    }
    cols.extend(["p", "q", "triple_r", "triple_z", "apparent_triple_r"]);
    if dimensional {
        cols.extend(["p_pa", "q_pa", "triple_r_mm", "triple_z_mm", "apparent_triple_r_mm"]);
    }
    cols.extend(["snap_throughs", "path"]);
    let mut cols: Vec<String> = cols.iter().map(|s| s.to_string()).collect();
    for cap in ["gamma1", "gamma2"] {
        for regime in crate::energy::membrane::Regime::ALL {
            cols.push(format!("{cap}_{}_fraction", regime.name()));
        }
        for regime in RELAXED {
            cols.push(format!("{cap}_{}_s0", regime.name()));
        }
    }
    cols.push("reason".into());
    cols
}

fn csv_cell(v: Option<&serde_json::Value>) -> String {
    match v {
        None | Some(serde_json::Value::Null) => String::new(),
        Some(serde_json::Value::String(s)) => {
            if s.contains([',', '"', '\n']) {
                format!("\"{}\"", s.replace('"', "\"\"").replace('\n', " "))
            } else {
                s.clone()
            }
        }
        Some(serde_json::Value::Number(n)) => match n.as_f64() {
            Some(x) if n.is_f64() => format!("{x:.10}"),
            _ => n.to_string(),
        },
        Some(other) => other.to_string(),
    }
}

/// `table.csv` of the records (sorted by index).
pub fn table(sweep: &Sweep, records: &[PointRecord]) -> String {
    let axes: Vec<String> = sweep.axes.iter().map(|a| a.key.clone()).collect();
    let mut cols = vec!["index".to_string()];
    cols.extend(axes);
    cols.extend(table_columns(sweep.is_dimensional()));
    let mut out = cols.join(",") + "\n";
    for rec in records {
        let cells: Vec<String> = cols.iter().map(|c| csv_cell(rec.row.get(c))).collect();
        out += &(cells.join(",") + "\n");
    }
    out
}

/// What an assembly found.
#[derive(Clone, Debug, Default)]
pub struct Assembly {
    /// Records found.
    pub present: usize,
    /// Grid points without a record.
    pub missing: usize,
    /// Files written, relative to the directory.
    pub files: Vec<String>,
}

/// Assemble `table.csv` and the figures from the point records in `out`.
pub fn assemble(sweep: &Sweep, out: &Path, figures: bool) -> Result<Assembly, SweepError> {
    let points = sweep.points();
    let records: Vec<PointRecord> = points.iter().filter_map(|p| read_point(out, p)).collect();
    let mut asm = Assembly { present: records.len(), missing: points.len() - records.len(), files: Vec::new() };
    write_file(&out.join("table.csv"), table(sweep, &records).as_bytes())?;
    asm.files.push("table.csv".into());
    if figures {
        asm.files.extend(diagram::draw(sweep, &records, out)?);
    }
    Ok(asm)
}

/// The sweep defined in an existing output directory (for `--merge`).
pub fn load_from(out: &Path) -> Result<Sweep, SweepError> {
    Sweep::from_claim(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_panicking_point_becomes_a_stopped_record_and_the_others_run() {
        let point = Point { index: 7, values: vec![("bond".into(), toml::Value::Float(1.5))] };
        let rec = isolated(&point, || panic!("stale candidates at node 3"));
        assert_eq!(rec.status, Status::Stopped);
        assert_eq!(rec.index, 7);
        let reason = rec.reason.as_deref().unwrap();
        assert!(reason.contains("internal error") && reason.contains("stale candidates at node 3"), "{reason}");
        assert_eq!(rec.row["status"], "stopped");
        assert_eq!(rec.row["bond"], 1.5);
        // A point that does not panic passes through unchanged.
        let ok = isolated(&point, || PointRecord { status: Status::Complete, ..rec.clone() });
        assert_eq!(ok.status, Status::Complete);
    }
}
