//! Closed-form solutions used as initial guesses and as test oracles.
//!
//! **Floating lens** (Bo = 0, θw = 0, SPEC §4–§5): the oil surface is flat at
//! height H and the drop is two spherical caps meeting on it at radius a.
//! With unit tangents at the triple line pointing away from it,
//! t1 = (−cos α1, sin α1), t2 = (−cos α2, −sin α2), t3 = (1, 0), the Neumann
//! balance γ1 t1 + γ2 t2 + t3 = 0 gives by the law of cosines
//!
//! cos α1 = (1 + γ1² − γ2²)/(2γ1),   cos α2 = (1 + γ2² − γ1²)/(2γ2).
//!
//! A cap of base radius a and rim angle α has sphere radius ρ = a/sin α,
//! height ρ(1 − cos α) and volume a³ f(α), f(α) = π(1 − cos α)²(2 + cos α)/(3 sin³α);
//! V_d = a³ (f(α1) + f(α2)) fixes a. The Laplace law gives p = 2γ1/ρ1 = 2γ2/ρ2
//! and q = 0; the oil volume fixes H: π R² H − a³ f(α2) = V_ℓ.
//!
//! **Planar meniscus** on a vertical wall (far from everything else): rise
//! 2 sin(θw/2)/√Bo above the far level (capillary length 1/√Bo).
//!
//! Reference: SPEC §5; de Gennes, Brochard-Wyart & Quéré, *Capillarity and
//! Wetting Phenomena* (2004), §1.2 and §2.1.

use crate::geometry::{Point, Shape};
use std::f64::consts::PI;

/// The two-spherical-cap lens on a flat oil surface.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lens {
    /// Rim angle of Γ1 at the triple line, from the horizontal.
    pub alpha1: f64,
    /// Rim angle of Γ2.
    pub alpha2: f64,
    /// Triple-line radius a.
    pub radius: f64,
    /// Sphere radii (ρ1, ρ2).
    pub sphere_radius: [f64; 2],
    /// Oil level H = z_T.
    pub level: f64,
    /// Drop pressure p (q = 0).
    pub pressure: f64,
    /// Container radius R.
    pub container_radius: f64,
}

fn cap_volume_factor(alpha: f64) -> f64 {
    let (c, s) = (alpha.cos(), alpha.sin());
    PI * (1.0 - c).powi(2) * (2.0 + c) / (3.0 * s.powi(3))
}

impl Lens {
    /// The lens of volume `drop_volume` with tensions γ1, γ2 (γ3 = 1) in a
    /// container of radius `container_radius` holding oil volume `oil_volume`.
    /// Requires the Neumann triangle inequalities (checked by the config).
    pub fn new(gamma1: f64, gamma2: f64, drop_volume: f64, container_radius: f64, oil_volume: f64) -> Self {
        let alpha1 = ((1.0 + gamma1 * gamma1 - gamma2 * gamma2) / (2.0 * gamma1)).acos();
        let alpha2 = ((1.0 + gamma2 * gamma2 - gamma1 * gamma1) / (2.0 * gamma2)).acos();
        let radius = (drop_volume / (cap_volume_factor(alpha1) + cap_volume_factor(alpha2))).cbrt();
        let sphere_radius = [radius / alpha1.sin(), radius / alpha2.sin()];
        let submerged = radius.powi(3) * cap_volume_factor(alpha2);
        let level = (oil_volume + submerged) / (PI * container_radius * container_radius);
        Self {
            alpha1,
            alpha2,
            radius,
            sphere_radius,
            level,
            pressure: 2.0 * gamma1 / sphere_radius[0],
            container_radius,
        }
    }

    /// Height of the top apex.
    pub fn apex_top(&self) -> f64 {
        self.level + self.sphere_radius[0] * (1.0 - self.alpha1.cos())
    }

    /// Height of the bottom apex.
    pub fn apex_bottom(&self) -> f64 {
        self.level - self.sphere_radius[1] * (1.0 - self.alpha2.cos())
    }

    /// Largest radius of the drop (the equator of a cap past a hemisphere).
    pub fn max_radius(&self) -> f64 {
        let r = |k: usize, a: f64| if a > PI / 2.0 { self.sphere_radius[k] } else { self.radius };
        r(0, self.alpha1).max(r(1, self.alpha2))
    }

    /// Nodes equally spaced in arc length on each curve: Γ1 and Γ2 from the
    /// axis, Γ3 from the wall, all ending at the triple line.
    pub fn shape(&self, elements: [usize; 3]) -> Shape {
        let h = self.level;
        let cap = |k: usize, alpha: f64, sign: f64, n: usize| -> Vec<Point> {
            let rho = self.sphere_radius[k];
            let centre = h - sign * rho * alpha.cos();
            (0..=n)
                .map(|i| {
                    let phi = alpha * i as f64 / n as f64;
                    if i == n {
                        Point::new(self.radius, h)
                    } else {
                        Point::new(rho * phi.sin(), centre + sign * rho * phi.cos())
                    }
                })
                .collect()
        };
        let n3 = elements[2];
        let meniscus = (0..=n3)
            .map(|i| {
                let t = i as f64 / n3 as f64;
                Point::new(self.container_radius + t * (self.radius - self.container_radius), h)
            })
            .collect();
        Shape { curves: [cap(0, self.alpha1, 1.0, elements[0]), cap(1, self.alpha2, -1.0, elements[1]), meniscus] }
    }

    /// Energy E0 = γ1|Γ1| + γ2|Γ2| + |Γ3| at Bo = 0, θw = 0.
    pub fn energy(&self, gamma1: f64, gamma2: f64) -> f64 {
        let cap_area = |k: usize, alpha: f64| 2.0 * PI * self.sphere_radius[k].powi(2) * (1.0 - alpha.cos());
        gamma1 * cap_area(0, self.alpha1)
            + gamma2 * cap_area(1, self.alpha2)
            + PI * (self.container_radius.powi(2) - self.radius.powi(2))
    }
}

/// Rise of a planar meniscus at a vertical wall above the far level:
/// 2 sin(θw/2)/√Bo.
pub fn planar_meniscus_rise(wall_angle: f64, bond: f64) -> f64 {
    2.0 * (wall_angle / 2.0).sin() / bond.sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{EXPOSED, SUBMERGED};

    #[test]
    fn lens_satisfies_neumann_balance_and_volumes() {
        for gamma2 in [1.8, 2.5, 2.7] {
            let lens = Lens::new(2.5, gamma2, 1.0, 3.0, 9.0 * PI * 2.0);
            let (a1, a2) = (lens.alpha1, lens.alpha2);
            let fr = -2.5 * a1.cos() - gamma2 * a2.cos() + 1.0;
            let fz = 2.5 * a1.sin() - gamma2 * a2.sin();
            assert!(fr.abs() < 1e-14 && fz.abs() < 1e-14);
            // Laplace: both caps give the same pressure.
            assert!((2.0 * gamma2 / lens.sphere_radius[1] - lens.pressure).abs() < 1e-13);
            // Fine polylines through the nodes reproduce the volumes.
            let shape = lens.shape([4000, 4000, 10]);
            assert!((shape.drop_volume() - 1.0).abs() < 1e-5);
            assert!((shape.oil_volume() - 18.0 * PI).abs() < 1e-5);
            assert!((shape.curves[EXPOSED][0].z - lens.apex_top()).abs() < 1e-14);
            assert!((shape.curves[SUBMERGED][0].z - lens.apex_bottom()).abs() < 1e-14);
        }
    }
}
