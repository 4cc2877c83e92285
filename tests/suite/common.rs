//! Shared helpers of the test suite.

use floatdrop::config::Parameters;

/// Non-dimensional parameters around the paper's values (R = 3, h = 2).
pub fn params(gamma2: f64, bond: f64, wall_angle: f64, density_ratio: f64) -> Parameters {
    Parameters {
        gamma1: 2.5,
        gamma2,
        bond,
        density_ratio,
        wall_angle,
        container_radius: 3.0,
        oil_depth: 2.0,
        young: Some([18.0, 18.0]),
        poisson: Some(0.5),
    }
}

/// Observed convergence orders log2(e_k/e_{k+1}) of errors under halving h.
pub fn orders(errors: &[f64]) -> Vec<f64> {
    errors.windows(2).map(|w| (w[0] / w[1]).log2()).collect()
}

/// "[1.234e-3, …]" for printing error sequences.
pub fn sci(v: &[f64]) -> String {
    let items: Vec<String> = v.iter().map(|x| format!("{x:.3e}")).collect();
    format!("[{}]", items.join(", "))
}

/// A fresh, empty directory named after the test, removed when the test
/// passes and kept (its path printed) when it panics, for inspection.
pub struct TempDir(std::path::PathBuf);

impl std::ops::Deref for TempDir {
    type Target = std::path::Path;
    fn deref(&self) -> &std::path::Path {
        &self.0
    }
}

impl AsRef<std::path::Path> for TempDir {
    fn as_ref(&self) -> &std::path::Path {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        if std::thread::panicking() {
            eprintln!("kept for inspection: {}", self.0.display());
        } else {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

/// A [`TempDir`] under the system's temporary directory, unique to this
/// process and `name`.
pub fn tempdir(name: &str) -> TempDir {
    let dir = std::env::temp_dir().join(format!("floatdrop-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    TempDir(dir)
}

/// Run the `floatdrop` binary: exit code, stdout, stderr.
pub fn floatdrop(args: &[&str]) -> (i32, String, String) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_floatdrop")).args(args).output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}

/// The JSON file at `path` (a test's output: it must exist and parse).
pub fn read_json(path: &std::path::Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}
