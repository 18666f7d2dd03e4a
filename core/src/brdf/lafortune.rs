//! The isotropic multi-lobe Lafortune BRDF of the seed's eq. 6.4, per RGB channel, with
//! analytic derivatives for every parameter.

use nalgebra::Vector3;

/// One specular lobe `max(0, C_xy (l_x v_x + l_y v_y) + C_z l_z v_z)^N`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lobe {
    pub cxy: f64,
    pub cz: f64,
    pub n: f64,
}

/// One colour channel: `f = rho_d + Σ lobes` (eq. 6.4; `rho_d` is the diffuse BRDF value, albedo/π).
#[derive(Debug, Clone, PartialEq)]
pub struct LafortuneChannel {
    pub rho_d: f64,
    pub lobes: Vec<Lobe>,
}

/// An RGB Lafortune BRDF: three channels with the same number of lobes.
#[derive(Debug, Clone, PartialEq)]
pub struct Lafortune {
    pub channels: [LafortuneChannel; 3],
}

/// Parameters per lobe in the parameter vector: `C_xy, C_z, N`.
pub const PARAMS_PER_LOBE: usize = 3;

impl LafortuneChannel {
    /// `f(l, v)` for unit directions in the local frame (z = normal).
    pub fn eval(&self, l: &Vector3<f64>, v: &Vector3<f64>) -> f64 {
        let _ = (l, v);
        todo!()
    }

    /// Length of the parameter vector: `1 + 3·lobes` (`rho_d, C_xy1, C_z1, N1, ...`).
    pub fn param_count(&self) -> usize {
        1 + PARAMS_PER_LOBE * self.lobes.len()
    }

    pub fn params(&self) -> Vec<f64> {
        todo!()
    }

    /// Inverse of `params`; the lobe count follows from the length.
    pub fn from_params(params: &[f64]) -> Self {
        let _ = params;
        todo!()
    }

    /// `f(l, v)` and its derivative by every parameter, written to `gradient` (len `param_count`).
    pub fn eval_with_gradient(&self, l: &Vector3<f64>, v: &Vector3<f64>, gradient: &mut [f64]) -> f64 {
        let _ = (l, v, gradient);
        todo!()
    }
}

impl Lafortune {
    /// Same parameters in all three channels but the diffuse part.
    pub fn grey_lobes(rho_d: [f64; 3], lobes: Vec<Lobe>) -> Self {
        let _ = (rho_d, lobes);
        todo!()
    }

    /// The modified Phong lobe of the seed's synthetic test: `-C_xy = C_z = ((N+2)/2π)^(1/N)`.
    pub fn phong_lobe(n: f64) -> Lobe {
        let _ = n;
        todo!()
    }

    /// RGB `f(l, v)` for unit directions in the local frame (z = normal).
    pub fn eval(&self, l: &Vector3<f64>, v: &Vector3<f64>) -> [f64; 3] {
        let _ = (l, v);
        todo!()
    }

    /// RGB `f` for unit world directions towards light and viewer about unit `normal`.
    pub fn eval_world(&self, to_light: &Vector3<f64>, to_viewer: &Vector3<f64>, normal: &Vector3<f64>) -> [f64; 3] {
        let _ = (to_light, to_viewer, normal);
        todo!()
    }
}
