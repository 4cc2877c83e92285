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
