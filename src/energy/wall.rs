//! Wetting of the container wall: −2πR sin θw · z_w, with z_w = z3(0) the
//! contact height of the meniscus on the wall. This is (γ_wall-oil −
//! γ_wall-air) times the wetted wall area up to a constant, written with
//! Young's law; its natural boundary condition is a meniscus slope θw at
//! the wall (θw > 0: the oil rises towards the wall).
//!
//! Reference: SPEC §2 (wall angle convention), §3.

use std::f64::consts::PI;

/// Energy and its derivative in z_w.
pub fn energy(radius: f64, wall_angle: f64, z_w: f64) -> [f64; 2] {
    let c = -2.0 * PI * radius * wall_angle.sin();
    [c * z_w, c]
}

/// Derivative of the wall energy's z_w-gradient with respect to θw.
pub fn d_gradient_d_angle(radius: f64, wall_angle: f64) -> f64 {
    -2.0 * PI * radius * wall_angle.cos()
}
