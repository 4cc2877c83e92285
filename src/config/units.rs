//! Dimensional input (SPEC §2): tensions in mN/m, densities in kg/m³, the
//! reference drop volume V0 in µL, lengths in mm, g = 9.81 m/s². Scales:
//! ℓ = V0^(1/3), tension γ3 (oil–air), so
//!
//! γα = γα,dim/γ3,  E = E_dim/γ3,  Bo = ℓ² ρ_ℓ g/γ3,  D = ρ_d/ρ_ℓ,  R = R_dim/ℓ,  h = h_dim/ℓ,
//!
//! and back: lengths × ℓ, volumes × ℓ³, pressures × γ3/ℓ, tensions × γ3,
//! energies × γ3 ℓ² ([`InUnits`]).

use serde::{Deserialize, Serialize};

/// Standard gravity used for Bo, m/s².
pub const GRAVITY: f64 = 9.81;

/// A `[dimensional]` parameter table, in the units of SPEC §2.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Dimensional {
    /// Drop–air tension γ1, mN/m.
    pub tension_drop_air: f64,
    /// Drop–oil tension γ2, mN/m.
    pub tension_drop_oil: f64,
    /// Oil–air tension γ3, mN/m.
    pub tension_oil_air: f64,
    /// 2D Young modulus of the membrane, mN/m (one value, or one per cap).
    #[serde(default)]
    pub young: Option<super::PerCap>,
    /// Poisson ratio.
    #[serde(default)]
    pub poisson: Option<f64>,
    /// Drop density ρ_d, kg/m³.
    pub density_drop: f64,
    /// Oil density ρ_ℓ, kg/m³.
    pub density_oil: f64,
    /// Reference (membrane-forming) drop volume V0, µL.
    pub volume: f64,
    /// Container radius, mm.
    pub container_radius: f64,
    /// Oil depth without the drop, mm.
    pub oil_depth: f64,
    /// Wall angle θw, rad.
    pub wall_angle: f64,
}

impl Dimensional {
    /// Length scale ℓ = V0^(1/3) in metres.
    pub fn length_scale(&self) -> f64 {
        (self.volume * 1e-9).cbrt()
    }

    /// Bond number ℓ² ρ_ℓ g/γ3.
    pub fn bond(&self) -> f64 {
        let l = self.length_scale();
        l * l * self.density_oil * GRAVITY / (self.tension_oil_air * 1e-3)
    }

    /// The non-dimensional raw fields (γ1, γ2, Bo, D, θw, R, h, E, ν).
    pub fn to_raw(&self) -> super::RawPhysics {
        let l_mm = self.length_scale() * 1e3;
        let g3 = self.tension_oil_air;
        super::RawPhysics {
            gamma1: Some(self.tension_drop_air / g3),
            gamma2: Some(self.tension_drop_oil / g3),
            bond: Some(self.bond()),
            density_ratio: Some(self.density_drop / self.density_oil),
            wall_angle: Some(self.wall_angle),
            container_radius: Some(self.container_radius / l_mm),
            oil_depth: Some(self.oil_depth / l_mm),
            young: self.young.as_ref().map(|y| y.map(|e| e / g3)),
            poisson: self.poisson,
        }
    }
}

/// The scales back to the units of a `[dimensional]` input: lengths × ℓ,
/// tensions × γ3, pressures × γ3/ℓ (mN/m over mm is Pa).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Scales {
    /// ℓ = V0^(1/3), mm.
    pub length_mm: f64,
    /// γ3, mN/m.
    pub tension_mn_per_m: f64,
}

impl Scales {
    /// The pressure scale γ3/ℓ, Pa.
    pub fn pressure_pa(&self) -> f64 {
        self.tension_mn_per_m / self.length_mm
    }
}

/// A state's scalars in the units of the `[dimensional]` input: pressures
/// in Pa (γ3/ℓ with γ3 in mN/m and ℓ in mm), lengths in mm, volumes in µL
/// (mm³), the energy in nJ (γ3 ℓ²).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct InUnits {
    /// Drop pressure p relative to air at z = 0, Pa.
    pub p_pa: f64,
    /// Oil pressure q relative to air at z = 0, Pa.
    pub q_pa: f64,
    /// Triple-line radius, mm.
    pub triple_line_r_mm: f64,
    /// Triple-line height above the floor, mm.
    pub triple_line_z_mm: f64,
    /// Radius where the drop appears to meet the oil surface
    /// (`Summary::apparent_triple_line`), mm.
    pub apparent_triple_line_r_mm: f64,
    /// Top apex height, mm.
    pub apex_top_mm: f64,
    /// Bottom apex height, mm.
    pub apex_bottom_mm: f64,
    /// Meniscus height on the wall, mm.
    pub wall_height_mm: f64,
    /// Drop volume, µL.
    pub drop_volume_ul: f64,
    /// Oil volume, µL.
    pub oil_volume_ul: f64,
    /// Side-view silhouette volume, µL.
    pub silhouette_volume_ul: f64,
    /// Energy, nJ.
    pub energy_nj: f64,
}

impl Dimensional {
    /// This input's scales ℓ and γ3.
    pub fn scales(&self) -> Scales {
        Scales { length_mm: self.length_scale() * 1e3, tension_mn_per_m: self.tension_oil_air }
    }

    /// The scalars `s` (non-dimensional) in this input's units.
    pub fn in_units(&self, s: &crate::state::Summary) -> InUnits {
        let scales = self.scales();
        let (l_mm, g3) = (scales.length_mm, scales.tension_mn_per_m);
        let v = l_mm.powi(3);
        InUnits {
            p_pa: s.p * scales.pressure_pa(),
            q_pa: s.q * scales.pressure_pa(),
            triple_line_r_mm: s.triple_line.r * l_mm,
            triple_line_z_mm: s.triple_line.z * l_mm,
            apparent_triple_line_r_mm: s.apparent_triple_line.r * l_mm,
            apex_top_mm: s.apex_top * l_mm,
            apex_bottom_mm: s.apex_bottom * l_mm,
            wall_height_mm: s.wall_height * l_mm,
            drop_volume_ul: s.drop_volume * v,
            oil_volume_ul: s.oil_volume * v,
            silhouette_volume_ul: s.silhouette_volume * v,
            // mN/m × mm² = 1e-9 J.
            energy_nj: s.energy * g3 * l_mm * l_mm,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn worked_example_scales() {
        // SPEC §6: ρ_d = 1000, ρ_ℓ = 1900 kg/m³, V0 = 5 µL, γ3 = 22 mN/m → Bo ≈ 2.48, D ≈ 0.526.
        let d = Dimensional {
            tension_drop_air: 55.0,
            tension_drop_oil: 39.6,
            tension_oil_air: 22.0,
            young: Some(super::super::PerCap::One(400.0)),
            poisson: Some(0.5),
            density_drop: 1000.0,
            density_oil: 1900.0,
            volume: 5.0,
            container_radius: 5.13,
            oil_depth: 3.42,
            wall_angle: -0.12566,
        };
        let raw = d.to_raw();
        assert!((raw.bond.unwrap() - 2.48).abs() < 0.005);
        assert!((raw.density_ratio.unwrap() - 0.5263).abs() < 1e-4);
        assert!((raw.gamma1.unwrap() - 2.5).abs() < 1e-12);
        assert!((raw.container_radius.unwrap() - 3.0).abs() < 0.01);
    }
}
