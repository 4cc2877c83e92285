//! The `solve` job: the reference state, then the evaporation path through
//! every requested Ṽ, with the output files of SPEC §8 written as each state
//! converges (so a run that stops keeps what it computed) and a short table
//! of the states.

use crate::assembly::Parameter;
use crate::config::Problem;
use crate::evaporation::{self, EvaporationOptions};
use crate::output::figures::{self, ProfileState};
use crate::output::{OutputError, StateKind, StateOutput, Summary};
use crate::reference::{self, ReferenceError, ReferenceOptions};
use crate::solver::continuation::{BranchEnd, ContinuationError, ContinuationSettings};
use std::path::Path;

/// Why a run stopped.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// No reference state.
    #[error(transparent)]
    Reference(#[from] ReferenceError),
    /// No reference state of a `[dimensional]` input: the reason, whose
    /// values are non-dimensional, with the scales that convert them.
    #[error(
        "{source} (non-dimensional: lengths in units of ℓ = V0^(1/3) = {length_mm:.4} mm, Bo = ℓ²ρ_ℓg/γ3 = {bond:.4}{meaning})"
    )]
    ReferenceScaled {
        /// Why.
        source: Box<ReferenceError>,
        /// ℓ in mm.
        length_mm: f64,
        /// The input's Bond number.
        bond: f64,
        /// What a critical Bo means in the input's terms (empty for other
        /// reasons).
        meaning: String,
    },
    /// The evaporation path stopped; the states before it are written.
    #[error("evaporation path stopped after {done} of {requested} states: {source}{}", snap_through(source))]
    Evaporation {
        /// States written.
        done: usize,
        /// States requested.
        requested: usize,
        /// Why.
        source: ContinuationError,
    },
    /// A file could not be written.
    #[error(transparent)]
    Output(#[from] OutputError),
    /// A feature the configuration asks for is not available.
    #[error("{0}")]
    Unsupported(String),
}

/// What a fold of the evaporation path that stopped it means for the
/// experiment: the film snaps through (a jump to another branch, which the
/// path follows unless told not to or no landing converges); empty for
/// other failures.
fn snap_through(e: &ContinuationError) -> &'static str {
    match e {
        ContinuationError::Fold { parameter: Parameter::DropVolume, .. } => {
            " — the film snaps through there: no equilibrium of this branch lies below that volume, and the path did not follow the jump to another (solver.snap_through off, or no landing beyond the fold converged to a minimum; the branch's last state is in last_converged/)"
        }
        _ => "",
    }
}

impl RunError {
    /// Why `problem` has no reference state: `e`, with the scales of its
    /// non-dimensional values for a `[dimensional]` input.
    pub fn no_reference(problem: &Problem, e: ReferenceError) -> Self {
        match &problem.dimensional {
            Some(d) => {
                // A critical Bo is one of this geometry (R, h in units of ℓ
                // fixed): of both densities (or g) scaled, not of the volume.
                let bond = problem.parameters.bond;
                let floats = match &e {
                    ReferenceError::NoFloatingEquilibrium { critical } => Some(("", critical)),
                    ReferenceError::FloorBeforeFold { bond: at, .. } => Some((" clear of the floor", at)),
                    _ => None,
                };
                let meaning = floats.map_or(String::new(), |(clear, at)| {
                    format!(
                        "; at this size and container the drop floats{clear} only with both densities (or g) at most {:.4} times theirs",
                        at / bond
                    )
                });
                RunError::ReferenceScaled { source: Box::new(e), length_mm: d.scales().length_mm, bond, meaning }
            }
            None => e.into(),
        }
    }
}

/// Continuation settings from the problem's `[solver]` table.
pub fn continuation_settings(problem: &Problem) -> ContinuationSettings {
    let s = &problem.solver;
    ContinuationSettings {
        newton: s.newton(),
        initial_step: s.initial_volume_step,
        max_step: s.max_volume_step,
        path_smoothing: s.path_smoothing.max(s.relaxation_smoothing),
        path_pinning: s.path_pinning.max(s.pinning),
        snap_through: s.snap_through,
        ..ContinuationSettings::default()
    }
}

/// Reference-solve options of a problem.
pub fn reference_options(problem: &Problem) -> ReferenceOptions {
    let mut opts = ReferenceOptions::new(problem.elements);
    opts.continuation.newton = problem.solver.newton();
    opts
}

/// Evaporation options of a problem.
pub fn evaporation_options(problem: &Problem) -> EvaporationOptions {
    EvaporationOptions {
        pinning: problem.solver.pinning,
        smoothing: problem.solver.relaxation_smoothing,
        continuation: continuation_settings(problem),
        contact: problem.contact.then(|| evaporation::ContactOptions {
            distance: problem.solver.contact_distance,
            stiffness: problem.solver.contact_stiffness,
            ..Default::default()
        }),
        two_level: problem.solver.two_level,
    }
}

/// Solve `problem`, writing into `out`; `progress` shows a progress bar on
/// a terminal. Returns the summary (also in `out/summary.json`).
pub fn solve(problem: &Problem, out: &Path, progress: bool) -> Result<Summary, RunError> {
    crate::output::clear_previous_run(out)?;
    let mut summary = Summary::new(problem);
    summary.write(out)?;
    let fail = |summary: &mut Summary, msg: String| -> Result<(), OutputError> {
        summary.status = "failed";
        summary.error = Some(msg);
        summary.write(out).map(|_| ())
    };
    let params = &problem.parameters;
    let reference = match reference::solve(params, &reference_options(problem)) {
        Ok(r) => r,
        Err(e) => {
            let e = RunError::no_reference(problem, e);
            fail(&mut summary, e.to_string())?;
            return Err(e);
        }
    };
    let ref_shape = reference.shape();
    let mut ref_out = StateOutput::new(
        StateKind::Reference,
        &reference.model,
        &reference.x,
        &ref_shape,
        reference.stats.newton_iterations,
    )
    .with_units(problem.dimensional.as_ref());
    ref_out.write(out, problem.output.figures, params.container_radius)?;
    summary.states.push(ref_out.record.clone());
    summary.write(out)?;

    let mut currents: Vec<StateOutput> = Vec::new();
    if !problem.volume_ratios.is_empty() {
        let bar = progress_bar(progress, problem.volume_ratios.len());
        let mut write_error = None;
        let mut last_iterations = 0;
        let mut last_converged = None;
        let result = evaporate(problem, &reference, |s| {
            let mut st = StateOutput::new(
                StateKind::Current,
                s.model,
                s.x,
                &ref_shape,
                s.stats.newton_iterations - last_iterations,
            )
            .with_units(problem.dimensional.as_ref())
            .with_path(s.stats, s.path);
            last_iterations = s.stats.newton_iterations;
            if s.index.is_none() {
                // Where a stopped path got to: written aside, for diagnosis.
                if let Err(e) = st.write_as(out, "last_converged", problem.output.figures, params.container_radius) {
                    write_error = Some(e);
                }
                last_converged = Some(st.record);
                return;
            }
            if write_error.is_none() {
                match st.write(out, problem.output.figures, params.container_radius) {
                    Ok(()) => {
                        summary.states.push(st.record.clone());
                        if let Err(e) = summary.write(out) {
                            write_error = Some(e);
                        }
                    }
                    Err(e) => write_error = Some(e),
                }
            }
            bar.set_message(format!("Ṽ = {:.3}", st.record.volume_ratio));
            bar.inc(1);
            currents.push(st);
        });
        bar.finish_and_clear();
        if let Some(e) = write_error {
            return Err(e.into());
        }
        if let Err(source) = result {
            let err = RunError::Evaporation { done: currents.len(), requested: problem.volume_ratios.len(), source };
            overview(out, problem, &ref_out, &currents)?;
            summary.last_converged = last_converged;
            fail(&mut summary, err.to_string())?;
            return Err(err);
        }
    }
    overview(out, problem, &ref_out, &currents)?;
    summary.status = "complete";
    summary.write(out)?;
    Ok(summary)
}

/// All states on one profile figure, and all tension profiles.
fn overview(
    out: &Path,
    problem: &Problem,
    reference: &StateOutput,
    currents: &[StateOutput],
) -> Result<(), OutputError> {
    if !problem.output.figures {
        return Ok(());
    }
    let mut panels = vec![ProfileState::of(reference)];
    panels.extend(currents.iter().map(ProfileState::of));
    if panels.len() > 1 {
        // The reference is drawn under every current state; skip its own panel.
        panels.remove(0);
    }
    let [profiles, tension_figure] = crate::output::OVERVIEW_FIGURES;
    let scales = problem.dimensional.as_ref().map(crate::config::Dimensional::scales);
    figures::profile(&out.join(profiles), &panels, problem.parameters.container_radius, "profiles", scales)?;
    let tensions: Vec<(f64, &[Vec<crate::state::ElementState>; 2])> =
        currents.iter().filter_map(|s| s.elements.as_ref().map(|e| (s.record.volume_ratio, e))).collect();
    if !tensions.is_empty() {
        figures::tensions(&out.join(tension_figure), &tensions, scales)?;
    }
    Ok(())
}

fn progress_bar(show: bool, n: usize) -> indicatif::ProgressBar {
    if !show {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(n as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} evaporation [{bar:30}] {pos}/{len} states {msg} ({elapsed})",
        )
        .expect("valid template")
        .progress_chars("=> "),
    );
    bar
}

/// A short text table of the states (Ṽ, p, q, triple line — in Pa and mm
/// for a `[dimensional]` input —, regimes per cap; with
/// `silhouette_volumes` also each side view's V_sil/V0, the volume asked
/// for).
pub fn table(summary: &Summary) -> String {
    let seen = summary.parameters.silhouette_volumes;
    // The Ṽ found for a side view's volume is not a round number.
    let digits = if seen { 4 } else { 3 };
    let regimes = |s: &crate::output::StateRecord, cap: &str| -> String {
        s.regimes[cap]
            .iter()
            .map(|iv| format!("{}[{:.2},{:.2}]", short(iv.regime.name()), iv.s0_start, iv.s0_end))
            .collect::<Vec<_>>()
            .join(" ")
    };
    let caps: Vec<[String; 2]> = summary.states.iter().map(|s| [regimes(s, "gamma1"), regimes(s, "gamma2")]).collect();
    // Each regime column as wide as its longest entry, so the columns after
    // it stay aligned when a cap has three or more intervals.
    let width = |k: usize| caps.iter().map(|c| c[k].chars().count()).fold(32, usize::max);
    let (w1, w2) = (width(0), width(1));
    // A [dimensional] run's pressures and triple line in its own units.
    let units = summary.parameters.dimensional.is_some();
    let [p, q, r, z] = if units { ["p [Pa]", "q [Pa]", "r_T [mm]", "z_T [mm]"] } else { ["p", "q", "r_T", "z_T"] };
    let mut out = format!(
        "{:<10} {:>6}{} {:>10} {:>10} {:>8} {:>8}  {:<w1$} {:<w2$} {:<10} {}\n",
        "state",
        "Ṽ",
        if seen { format!(" {:>8}", "V_sil/V0") } else { String::new() },
        p,
        q,
        r,
        z,
        "Γ1 regimes (s0)",
        "Γ2 regimes (s0)",
        "admissible",
        "stable"
    );
    for (s, [r1, r2]) in summary.states.iter().zip(&caps) {
        let sc = &s.scalars;
        let [p, q, r, z] = match (&s.in_units, units) {
            (Some(u), true) => [u.p_pa, u.q_pa, u.triple_line_r_mm, u.triple_line_z_mm],
            _ => [sc.p, sc.q, sc.triple_line.r, sc.triple_line.z],
        };
        out += &format!(
            "{:<10} {:>6.digits$}{} {:>10.5} {:>10.5} {:>8.4} {:>8.4}  {r1:<w1$} {r2:<w2$} {:<10} {}\n",
            match s.kind {
                StateKind::Reference => "reference",
                StateKind::Current => "current",
            },
            s.volume_ratio,
            if seen { format!(" {:>8.4}", sc.silhouette_volume) } else { String::new() },
            p,
            q,
            r,
            z,
            if s.admissible { "yes" } else { "NO (curves cross)" },
            match s.unstable_modes {
                Some(0) => "yes".to_string(),
                Some(k) => format!("NO (saddle, {k} unstable)"),
                None => "?".to_string(),
            }
        );
    }
    // States whose film meets the oil surface beyond the triple line.
    let (scale, unit) = match &summary.parameters.dimensional {
        Some(d) if units => (d.length_scale_mm, " mm"),
        _ => (1.0, ""),
    };
    for s in &summary.states {
        let (t, a) = (s.scalars.triple_line, s.scalars.apparent_triple_line);
        if a.r > t.r {
            out += &format!(
                "Ṽ = {:.digits$}: the film touches the oil surface out to r = {:.4}{unit}, beyond the triple line \
                 (r_T = {:.4}{unit}): a side view sees the drop meet the surface there (apparent_triple_line)\n",
                s.volume_ratio,
                a.r * scale,
                t.r * scale
            );
        }
    }
    // The snap-throughs of the path (each state lists those before it).
    if let Some(last) = summary.states.last() {
        for snap in &last.snap_throughs {
            out += &match snap.cause {
                BranchEnd::Fold => format!(
                    "the film snaps through at Ṽ = {:.6} (the branch folds back) and lands on another branch at Ṽ = {:.6}\n",
                    snap.at, snap.landed
                ),
                BranchEnd::Stall => format!(
                    "the path stalls at Ṽ = {:.6} (no state beyond by continuation: an unresolved fold or a stall) and goes on from a minimum at Ṽ = {:.6}\n",
                    snap.at, snap.landed
                ),
            };
        }
    }
    out
}

fn short(name: &str) -> &'static str {
    match name {
        "taut" => "taut",
        "crumpled" => "crumpled",
        "circumferential_wrinkling" => "circ",
        _ => "merid",
    }
}

/// Radius of cap `cap` at the end of a crumpled patch that starts on the
/// axis (the flat spot of a crumpled bottom or top), 0 if there is none.
fn flat_radius(state: &StateOutput, cap: usize) -> f64 {
    let name = crate::geometry::CURVE_NAMES[cap];
    let Some(iv) = state.record.regimes.get(name).and_then(|v| v.first()) else { return 0.0 };
    if iv.regime != crate::energy::membrane::Regime::Crumpled || iv.s0_start > 0.0 {
        return 0.0;
    }
    let s0 = crate::state::reference_arclength(&state.reference.curves[cap]);
    let pts = &state.shape.curves[cap];
    for k in 0..s0.len() - 1 {
        if iv.s0_end <= s0[k + 1] {
            let t = (iv.s0_end - s0[k]) / (s0[k + 1] - s0[k]);
            return pts[k].r + t * (pts[k + 1].r - pts[k].r);
        }
    }
    pts[pts.len() - 1].r
}

/// The evaporation path of `problem` from `reference` through its
/// `volume_ratios`: the drop's, or with `silhouette_volumes` the side-view
/// silhouettes' ([`evaporation::evaporate_to_silhouettes`]).
fn evaporate(
    problem: &Problem,
    reference: &reference::ReferenceState,
    on_state: impl FnMut(evaporation::CurrentState<'_>),
) -> Result<crate::solver::continuation::Stats, crate::solver::continuation::ContinuationError> {
    let (laws, opts) = (evaporation::laws(&problem.parameters), evaporation_options(problem));
    if problem.silhouette_volumes {
        evaporation::evaporate_to_silhouettes(reference, laws, &problem.volume_ratios, &opts, on_state)
    } else {
        evaporation::evaporate(reference, laws, &problem.volume_ratios, &opts, on_state)
    }
}

/// `floatdrop render`: solve `problem` and draw the state at Ṽ =
/// `volume_ratio` (default: the last requested; 1 or none requested: the
/// reference state).
pub fn render(
    problem: &Problem,
    volume_ratio: Option<f64>,
    opts: &crate::sideview::render::RenderOptions,
) -> Result<(image::GrayImage, crate::sideview::render::Truth), RunError> {
    let params = &problem.parameters;
    let reference = reference::solve(params, &reference_options(problem))?;
    let ref_shape = reference.shape();
    // Ṽ = 1 is the reference state (the membrane forms stress-free on it).
    let want = volume_ratio.or_else(|| problem.volume_ratios.last().copied()).filter(|v| *v != 1.0);
    let state = match want {
        None => StateOutput::new(StateKind::Reference, &reference.model, &reference.x, &ref_shape, 0),
        Some(v) => {
            let Some(index) = problem.volume_ratios.iter().position(|r| *r == v) else {
                return Err(RunError::Unsupported(format!(
                    "--volume-ratio {v}: not among the configuration's volume_ratios {:?}",
                    problem.volume_ratios
                )));
            };
            let mut found = None;
            let result = evaporate(problem, &reference, |s| {
                if s.index == Some(index) {
                    found = Some(StateOutput::new(StateKind::Current, s.model, s.x, &ref_shape, 0));
                }
            });
            match (found, result) {
                (Some(s), _) => s,
                (None, Err(source)) => {
                    return Err(RunError::Evaporation { done: 0, requested: problem.volume_ratios.len(), source });
                }
                (None, Ok(_)) => return Err(RunError::Unsupported(format!("state Ṽ = {v} not reached"))),
            }
        }
    };
    let flat = (2.0 * flat_radius(&state, 1), 2.0 * flat_radius(&state, 0));
    let flat = if state.record.kind == StateKind::Reference { (0.0, 0.0) } else { flat };
    Ok(crate::sideview::render::render(&state.shape, flat, opts))
}
