//! The definition of a sweep: `SWEEP.toml`, the presets of SPEC §6, the
//! grid and the claim on an output directory.
//!
//! ```toml
//! target = 0.4                 # Ṽ every point evaporates to
//! base = "base.toml"           # optional: a configuration file (relative to this file)
//! columns = "bond"             # optional: figure layout (default: first axis)
//! rows = "gamma2"              # optional (default: second axis)
//!
//! [config]                     # configuration keys, over the base file's
//! gamma1 = 2.5
//! density_ratio = 0.6
//!
//! [axes]                       # any configuration key ("solver.x" for [solver])
//! bond = [0.5, 1.0, 2.0]                       # a list of values
//! gamma2 = { from = 2.7, to = 1.8, count = 3 } # or a range, ends included
//! ```
//!
//! Grid points are numbered in axis order with the last axis varying fastest.

use super::SweepError;
use crate::config::{ConfigError, Problem, RawConfig};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;
use std::path::Path;

/// One axis: a configuration key and its values.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Axis {
    /// Configuration key (`solver.tolerance` for a key of a table).
    pub key: String,
    /// Its values.
    pub values: Vec<toml::Value>,
}

/// A grid point: its index and the value of every axis.
#[derive(Clone, Debug, PartialEq)]
pub struct Point {
    /// Index in the grid.
    pub index: usize,
    /// (key, value) per axis.
    pub values: Vec<(String, toml::Value)>,
}

/// A validated sweep.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Sweep {
    /// Base configuration (without `volume_ratios`).
    pub config: toml::Table,
    /// Axes in order.
    pub axes: Vec<Axis>,
    /// Target Ṽ.
    pub target: f64,
    /// Axis drawn along the figure's columns.
    pub columns: String,
    /// Axis drawn along the rows (None for one axis).
    pub rows: Option<String>,
    /// Where the definition came from (for messages).
    #[serde(skip)]
    pub source: String,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSweep {
    target: f64,
    base: Option<String>,
    columns: Option<String>,
    rows: Option<String>,
    config: Option<toml::Table>,
    axes: toml::Table,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Range {
    from: f64,
    to: f64,
    count: usize,
}

impl Sweep {
    /// Read and validate a sweep file.
    pub fn from_file(path: &Path) -> Result<Self, SweepError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .map_err(|e| SweepError::Read { path: file.clone(), message: format!("cannot read: {e}") })?;
        Self::from_toml(&text, &file, path.parent().unwrap_or(Path::new(".")))
    }

    /// Parse and validate sweep TOML; `file` names it in errors, `dir`
    /// resolves `base`.
    pub fn from_toml(text: &str, file: &str, dir: &Path) -> Result<Self, SweepError> {
        let err = |m: String| SweepError::Definition(format!("{file}: {m}"));
        let raw: RawSweep = toml::from_str(text).map_err(|e| err(crate::config::parse_error(text, &e)))?;
        let mut config = match &raw.base {
            Some(b) => {
                let path = dir.join(b);
                let t = std::fs::read_to_string(&path)
                    .map_err(|e| err(format!("base = \"{b}\": cannot read {}: {e}", path.display())))?;
                t.parse::<toml::Table>()
                    .map_err(|e| err(format!("base = \"{b}\": {}", crate::config::plain(&e.to_string()))))?
            }
            None => toml::Table::new(),
        };
        for (k, v) in raw.config.unwrap_or_default() {
            match (config.get_mut(&k), v) {
                (Some(toml::Value::Table(old)), toml::Value::Table(new)) => old.extend(new),
                (_, v) => {
                    config.insert(k, v);
                }
            }
        }
        let mut axes = Vec::new();
        for (key, v) in raw.axes {
            let values = match v {
                toml::Value::Array(a) => a,
                toml::Value::Table(t) => {
                    let r: Range = toml::Value::Table(t).try_into().map_err(|e| {
                        err(format!(
                            "axes.{key}: a range is {{ from, to, count }}: {}",
                            crate::config::plain(&e.to_string())
                        ))
                    })?;
                    if r.count < 2 || !r.from.is_finite() || !r.to.is_finite() {
                        return Err(err(format!("axes.{key}: a range needs finite ends and count ≥ 2")));
                    }
                    (0..r.count)
                        .map(|i| toml::Value::Float(r.from + (r.to - r.from) * i as f64 / (r.count - 1) as f64))
                        .collect()
                }
                other => {
                    return Err(err(format!(
                        "axes.{key} = {other}: must be a list of values or {{ from, to, count }}"
                    )));
                }
            };
            if values.is_empty() {
                return Err(err(format!("axes.{key}: no values")));
            }
            axes.push(Axis { key, values });
        }
        let columns = raw.columns.or_else(|| axes.first().map(|a| a.key.clone()));
        let rows = raw.rows.or_else(|| axes.get(1).map(|a| a.key.clone()));
        let sweep = Sweep {
            config,
            axes,
            target: raw.target,
            columns: columns.ok_or_else(|| err("axes: at least one axis is needed".into()))?,
            rows,
            source: file.to_string(),
        };
        sweep.validate().map_err(err)?;
        Ok(sweep)
    }

    fn validate(&self) -> Result<(), String> {
        if self.config.contains_key("volume_ratios") {
            return Err("config.volume_ratios: a sweep sets it from `target`; remove it".into());
        }
        if self.config.get("silhouette_volumes").and_then(|v| v.as_bool()) == Some(true) {
            return Err("config.silhouette_volumes: a sweep's `target` is the drop's Ṽ; remove it".into());
        }
        for name in std::iter::once(&self.columns).chain(&self.rows) {
            if !self.axes.iter().any(|a| &a.key == name) {
                return Err(format!("`{name}` (figure layout) is not an axis"));
            }
        }
        // Every axis key must be a configuration key: parse the base with each
        // axis at its first value (the values themselves are checked per point).
        for axis in &self.axes {
            if axis.key == "volume_ratios" {
                return Err("axes.volume_ratios: use `target`".into());
            }
            let mut t = self.config.clone();
            set_key(&mut t, &axis.key, axis.values[0].clone());
            toml::Value::Table(t)
                .try_into::<RawConfig>()
                .map_err(|e| format!("axes.{}: {}", axis.key, crate::config::plain(&e.to_string())))?;
        }
        if !(self.target > 0.0 && self.target.is_finite()) {
            return Err(format!("target = {}: must be a positive volume ratio", crate::config::Num(self.target)));
        }
        if self.rows.as_ref() == Some(&self.columns) {
            return Err(format!("columns = rows = `{}`: the figure needs two different axes", self.columns));
        }
        // A point outside a rule is a point of the diagram (`invalid`), but a
        // rule no point satisfies is a mistake in the file: say it now.
        let points = self.points();
        let first = points.first().map(|p| self.problem(p));
        if let Some(Err(e)) = first
            && points.iter().skip(1).all(|p| self.problem(p).is_err())
        {
            return Err(format!("every point is invalid, point 0: {}", e.message));
        }
        Ok(())
    }

    /// The preset of SPEC §6: `paper-a` (D = 0.6), `paper-b` (D = 2) or
    /// `paper-c` (wall meniscus), at N = 200 per curve.
    pub fn preset(name: &str) -> Option<Self> {
        let text = match name {
            "paper-a" => PAPER_A,
            "paper-b" => PAPER_B,
            "paper-c" => PAPER_C,
            _ => return None,
        };
        Some(Self::from_toml(text, &format!("preset {name}"), Path::new(".")).expect("presets are valid"))
    }

    /// All grid points, last axis fastest.
    pub fn points(&self) -> Vec<Point> {
        let total: usize = self.axes.iter().map(|a| a.values.len()).product();
        (0..total)
            .map(|index| {
                let mut rest = index;
                let mut values = vec![(String::new(), toml::Value::Boolean(false)); self.axes.len()];
                for (k, axis) in self.axes.iter().enumerate().rev() {
                    let n = axis.values.len();
                    values[k] = (axis.key.clone(), axis.values[rest % n].clone());
                    rest /= n;
                }
                Point { index, values }
            })
            .collect()
    }

    /// The points are `[dimensional]` inputs (the base has the table, or
    /// an axis sets one of its keys).
    pub fn is_dimensional(&self) -> bool {
        self.config.contains_key("dimensional") || self.axes.iter().any(|a| a.key.starts_with("dimensional."))
    }

    /// The validated configuration of a point.
    pub fn problem(&self, point: &Point) -> Result<Problem, ConfigError> {
        let mut t = self.config.clone();
        for (k, v) in &point.values {
            set_key(&mut t, k, v.clone());
        }
        t.insert("volume_ratios".into(), toml::Value::Array(vec![toml::Value::Float(self.target)]));
        let label: Vec<String> = point.values.iter().map(|(k, v)| format!("{k} = {v}")).collect();
        let file = format!("{} point {} ({})", self.source, point.index, label.join(", "));
        let raw: RawConfig = toml::Value::Table(t)
            .try_into()
            .map_err(|e| ConfigError { file: file.clone(), message: crate::config::plain(&e.to_string()) })?;
        Problem::from_raw(raw, &file)
    }

    fn definition(&self) -> serde_json::Value {
        serde_json::to_value(self).expect("sweep serialises")
    }

    /// Claim `out` for this sweep: write `sweep.json`, or check that the one
    /// there is this sweep.
    pub fn claim(&self, out: &Path) -> Result<(), SweepError> {
        let path = out.join("sweep.json");
        let ours = serde_json::json!({
            "program": "floatdrop",
            "version": env!("CARGO_PKG_VERSION"),
            "source": self.source,
            "definition": self.definition(),
        });
        if let Ok(text) = std::fs::read_to_string(&path) {
            let theirs: serde_json::Value = serde_json::from_str(&text)
                .map_err(|e| SweepError::Read { path: path.display().to_string(), message: e.to_string() })?;
            let (a, b) = (&theirs["definition"], &ours["definition"]);
            if a != b {
                let mut differs: Vec<String> = Vec::new();
                for key in ["config", "axes", "target", "columns", "rows"] {
                    if a[key] != b[key] {
                        differs.push(key.into());
                    }
                }
                return Err(SweepError::Definition(format!(
                    "{}: this directory holds a different sweep ({} differ{}); use another --out or remove it",
                    path.display(),
                    differs.join(", "),
                    if differs.len() == 1 { "s" } else { "" }
                )));
            }
            return Ok(());
        }
        let json = serde_json::to_string_pretty(&ours).expect("serialises");
        crate::output::write_file(&path, json.as_bytes())?;
        Ok(())
    }

    /// The sweep claimed in `out` (its `sweep.json`).
    pub fn from_claim(out: &Path) -> Result<Self, SweepError> {
        let path = out.join("sweep.json");
        let read = |message: String| SweepError::Read { path: path.display().to_string(), message };
        let text =
            std::fs::read_to_string(&path).map_err(|e| read(format!("cannot read ({e}): not a sweep directory?")))?;
        let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| read(e.to_string()))?;
        let mut sweep: Sweep = serde_json::from_value(v["definition"].clone()).map_err(|e| read(e.to_string()))?;
        sweep.source = v["source"].as_str().unwrap_or("sweep.json").to_string();
        Ok(sweep)
    }

    /// Values of axis `key`.
    pub fn values(&self, key: &str) -> &[toml::Value] {
        self.axes.iter().find(|a| a.key == key).map_or(&[], |a| &a.values)
    }
}

/// Set `key` (dotted for a table: `solver.tolerance`) in `t`.
fn set_key(t: &mut toml::Table, key: &str, v: toml::Value) {
    match key.split_once('.') {
        Some((table, rest)) => {
            let sub = t.entry(table).or_insert_with(|| toml::Value::Table(toml::Table::new()));
            if let toml::Value::Table(s) = sub {
                set_key(s, rest, v);
            }
        }
        None => {
            t.insert(key.to_string(), v);
        }
    }
}

/// Preset A of SPEC §6 (also `examples/sweeps/paper_a.toml`).
pub const PAPER_A: &str = include_str!("../../examples/sweeps/paper_a.toml");
/// Preset B of SPEC §6.
pub const PAPER_B: &str = include_str!("../../examples/sweeps/paper_b.toml");
/// Preset C of SPEC §6.
pub const PAPER_C: &str = include_str!("../../examples/sweeps/paper_c.toml");

/// θw values of preset C, for tests: −π/25, 0, π/12, π/6.
pub fn paper_c_wall_angles() -> [f64; 4] {
    [-PI / 25.0, 0.0, PI / 12.0, PI / 6.0]
}
