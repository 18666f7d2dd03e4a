//! The isotropic multi-lobe Lafortune BRDF of the seed's eq. 6.4, per RGB channel, with
//! analytic derivatives for every parameter.

use std::f64::consts::PI;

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

impl Lobe {
    /// The lobe's value for `lxy_vxy = l_x v_x + l_y v_y` and `lz_vz = l_z v_z`; zero where the
    /// base `C_xy·lxy_vxy + C_z·lz_vz` is not positive.
    pub fn eval_parts(&self, lxy_vxy: f64, lz_vz: f64) -> f64 {
        let base = self.cxy * lxy_vxy + self.cz * lz_vz;
        if base > 0.0 { base.powf(self.n) } else { 0.0 }
    }

    /// A lobe shaped like the modified Phong lobe of exponent `n` whose value in the mirror
    /// direction is `peak`: `-C_xy = C_z = peak^(1/N)`.
    pub fn mirror_peak(n: f64, peak: f64) -> Self {
        let c = peak.powf(1.0 / n);
        Self { cxy: -c, cz: c, n }
    }
}

impl LafortuneChannel {
    /// `f(l, v)` for unit directions in the local frame (z = normal). This is the bare formula:
    /// it does not test whether the directions lie above the surface (`Lafortune::eval` does).
    pub fn eval(&self, l: &Vector3<f64>, v: &Vector3<f64>) -> f64 {
        self.eval_parts(l.x * v.x + l.y * v.y, l.z * v.z)
    }

    /// `f` from `lxy_vxy = l_x v_x + l_y v_y` and `lz_vz = l_z v_z`, all the model depends on.
    pub fn eval_parts(&self, lxy_vxy: f64, lz_vz: f64) -> f64 {
        self.rho_d
            + self
                .lobes
                .iter()
                .map(|lobe| lobe.eval_parts(lxy_vxy, lz_vz))
                .sum::<f64>()
    }

    /// Length of the parameter vector: `1 + 3·lobes` (`rho_d, C_xy1, C_z1, N1, ...`).
    pub fn param_count(&self) -> usize {
        1 + PARAMS_PER_LOBE * self.lobes.len()
    }

    pub fn params(&self) -> Vec<f64> {
        let mut params = Vec::with_capacity(self.param_count());
        params.push(self.rho_d);
        for lobe in &self.lobes {
            params.extend([lobe.cxy, lobe.cz, lobe.n]);
        }
        params
    }

    /// Inverse of `params`; the lobe count follows from the length (an incomplete last lobe
    /// is dropped, an empty slice gives a black channel).
    pub fn from_params(params: &[f64]) -> Self {
        let rho_d = params.first().copied().unwrap_or(0.0);
        let rest = params.get(1..).unwrap_or(&[]);
        let lobes = rest
            .chunks_exact(PARAMS_PER_LOBE)
            .map(|p| Lobe {
                cxy: p[0],
                cz: p[1],
                n: p[2],
            })
            .collect();
        Self { rho_d, lobes }
    }

    /// `f(l, v)` and its derivative by every parameter, written to `gradient` (len `param_count`).
    /// Where a lobe's base is not positive, the lobe and its derivatives are zero.
    pub fn eval_with_gradient(
        &self,
        l: &Vector3<f64>,
        v: &Vector3<f64>,
        gradient: &mut [f64],
    ) -> f64 {
        let lxy_vxy = l.x * v.x + l.y * v.y;
        let lz_vz = l.z * v.z;
        let mut value = self.rho_d;
        if let Some(d_rho) = gradient.first_mut() {
            *d_rho = 1.0;
        }
        let lobe_gradients = gradient
            .get_mut(1..)
            .unwrap_or(&mut [])
            .chunks_exact_mut(PARAMS_PER_LOBE);
        for (lobe, g) in self.lobes.iter().zip(lobe_gradients) {
            let base = lobe.cxy * lxy_vxy + lobe.cz * lz_vz;
            if base > 0.0 {
                let power = base.powf(lobe.n);
                // d/dC of b^N = N b^(N-1) dB/dC, written as N b^N / b to share the power.
                let d_base = lobe.n * power / base;
                value += power;
                g[0] = d_base * lxy_vxy;
                g[1] = d_base * lz_vz;
                g[2] = power * base.ln();
            } else {
                g.fill(0.0);
            }
        }
        value
    }
}

impl Lafortune {
    /// Same parameters in all three channels but the diffuse part.
    pub fn grey_lobes(rho_d: [f64; 3], lobes: Vec<Lobe>) -> Self {
        Self {
            channels: rho_d.map(|rho_d| LafortuneChannel {
                rho_d,
                lobes: lobes.clone(),
            }),
        }
    }

    /// A purely diffuse BRDF with diffuse value `rho_d` (albedo/π) per channel.
    pub fn lambertian(rho_d: [f64; 3]) -> Self {
        Self::grey_lobes(rho_d, Vec::new())
    }

    /// The modified Phong lobe of the seed's synthetic test: `-C_xy = C_z = ((N+2)/2π)^(1/N)`.
    pub fn phong_lobe(n: f64) -> Lobe {
        Lobe::mirror_peak(n, (n + 2.0) / (2.0 * PI))
    }

    /// The diffuse values of the three channels.
    pub fn rho_d(&self) -> [f64; 3] {
        [
            self.channels[0].rho_d,
            self.channels[1].rho_d,
            self.channels[2].rho_d,
        ]
    }

    /// RGB `f(l, v)` for unit directions in the local frame (z = normal); zero when either
    /// direction lies on or below the surface.
    pub fn eval(&self, l: &Vector3<f64>, v: &Vector3<f64>) -> [f64; 3] {
        if l.z <= 0.0 || v.z <= 0.0 {
            return [0.0; 3];
        }
        let (lxy_vxy, lz_vz) = (l.x * v.x + l.y * v.y, l.z * v.z);
        self.channels
            .each_ref()
            .map(|c| c.eval_parts(lxy_vxy, lz_vz))
    }

    /// RGB `f` for unit world directions towards light and viewer about unit `normal`; zero when
    /// either direction lies on or below the surface.
    pub fn eval_world(
        &self,
        to_light: &Vector3<f64>,
        to_viewer: &Vector3<f64>,
        normal: &Vector3<f64>,
    ) -> [f64; 3] {
        let lz = to_light.dot(normal);
        let vz = to_viewer.dot(normal);
        if lz <= 0.0 || vz <= 0.0 {
            return [0.0; 3];
        }
        let lz_vz = lz * vz;
        let lxy_vxy = to_light.dot(to_viewer) - lz_vz;
        self.channels
            .each_ref()
            .map(|c| c.eval_parts(lxy_vxy, lz_vz))
    }
}

#[cfg(test)]
mod tests {
    use rand::{RngExt, SeedableRng};
    use rand_pcg::Pcg64;

    use super::*;

    fn random_hemisphere(rng: &mut Pcg64) -> Vector3<f64> {
        loop {
            let v = Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(0.0..1.0),
            );
            let norm = v.norm();
            if norm > 0.1 && norm <= 1.0 {
                return v / norm;
            }
        }
    }

    fn two_lobe_channel() -> LafortuneChannel {
        LafortuneChannel {
            rho_d: 0.12,
            lobes: vec![
                Lobe {
                    cxy: -0.95,
                    cz: 0.9,
                    n: 12.0,
                },
                Lobe {
                    cxy: 0.4,
                    cz: 0.7,
                    n: 3.5,
                },
            ],
        }
    }

    #[test]
    fn params_round_trip() {
        let channel = two_lobe_channel();
        let params = channel.params();
        assert_eq!(params, vec![0.12, -0.95, 0.9, 12.0, 0.4, 0.7, 3.5]);
        assert_eq!(params.len(), channel.param_count());
        assert_eq!(LafortuneChannel::from_params(&params), channel);
        assert_eq!(
            LafortuneChannel::from_params(&[]),
            LafortuneChannel {
                rho_d: 0.0,
                lobes: vec![]
            }
        );
    }

    #[test]
    fn eval_matches_formula_and_clamps_negative_base() {
        let channel = two_lobe_channel();
        let l = Vector3::new(0.3, -0.2, 0.9).normalize();
        let v = Vector3::new(-0.25, 0.3, 0.8).normalize();
        let (a, b): (f64, f64) = (l.x * v.x + l.y * v.y, l.z * v.z);
        let expected = 0.12 + (-0.95 * a + 0.9 * b).powf(12.0) + (0.4 * a + 0.7 * b).powf(3.5);
        assert!((channel.eval(&l, &v) - expected).abs() < 1e-14);
        // Grazing, retro-reflected pair: the forward lobe's base is negative and contributes nothing.
        let l = Vector3::new(0.99, 0.0, 0.141).normalize();
        let retro = LafortuneChannel {
            rho_d: 0.0,
            lobes: vec![Lobe {
                cxy: -1.0,
                cz: 1.0,
                n: 2.5,
            }],
        };
        assert_eq!(retro.eval(&l, &l), 0.0);
    }

    #[test]
    fn gradient_matches_central_differences() {
        // Relative tolerance 1e-5 of the largest derivative, central differences with step 1e-6.
        let channel = two_lobe_channel();
        let params = channel.params();
        let mut rng = Pcg64::seed_from_u64(20031);
        let mut checked = 0;
        for _ in 0..500 {
            let l = random_hemisphere(&mut rng);
            let v = random_hemisphere(&mut rng);
            let mut gradient = vec![f64::NAN; channel.param_count()];
            let value = channel.eval_with_gradient(&l, &v, &mut gradient);
            assert!((value - channel.eval(&l, &v)).abs() < 1e-14);
            let scale = gradient.iter().fold(1e-3f64, |m, g| m.max(g.abs()));
            // Finite differences are meaningless across a lobe's kink at base = 0.
            let base_near_zero = channel.lobes.iter().any(|lobe| {
                let base = lobe.cxy * (l.x * v.x + l.y * v.y) + lobe.cz * l.z * v.z;
                base.abs() < 1e-4
            });
            if base_near_zero {
                continue;
            }
            for k in 0..params.len() {
                let h = 1e-6;
                let mut plus = params.clone();
                let mut minus = params.clone();
                plus[k] += h;
                minus[k] -= h;
                let numeric = (LafortuneChannel::from_params(&plus).eval(&l, &v)
                    - LafortuneChannel::from_params(&minus).eval(&l, &v))
                    / (2.0 * h);
                assert!(
                    (numeric - gradient[k]).abs() <= 1e-5 * scale,
                    "parameter {k}: analytic {} numeric {numeric} at l={l:?} v={v:?}",
                    gradient[k]
                );
                checked += 1;
            }
        }
        assert!(checked > 3000, "only {checked} derivatives checked");
    }

    #[test]
    fn phong_lobe_peaks_in_the_mirror_direction() {
        for n in [36.2, 60.2] {
            let lobe = Lafortune::phong_lobe(n);
            assert_eq!(lobe.cxy, -lobe.cz);
            assert!((lobe.cz - ((n + 2.0) / (2.0 * PI)).powf(1.0 / n)).abs() < 1e-15);
            let brdf = Lafortune::grey_lobes([0.0; 3], vec![lobe]);
            let l = Vector3::new(0.4, -0.3, 0.5).normalize();
            let mirror = Vector3::new(-l.x, -l.y, l.z);
            let peak = brdf.eval(&l, &mirror)[1];
            assert!((peak - (n + 2.0) / (2.0 * PI)).abs() < 1e-10, "peak {peak}");
            let mut rng = Pcg64::seed_from_u64(5);
            for _ in 0..2000 {
                let v = random_hemisphere(&mut rng);
                assert!(brdf.eval(&l, &v)[1] <= peak + 1e-12);
            }
        }
    }

    #[test]
    fn eval_world_equals_eval_in_a_local_frame() {
        let brdf = Lafortune {
            channels: [
                LafortuneChannel {
                    rho_d: 0.1,
                    lobes: vec![Lobe {
                        cxy: -1.0,
                        cz: 0.95,
                        n: 20.0,
                    }],
                },
                LafortuneChannel {
                    rho_d: 0.2,
                    lobes: vec![Lobe {
                        cxy: -0.9,
                        cz: 1.0,
                        n: 8.0,
                    }],
                },
                LafortuneChannel {
                    rho_d: 0.05,
                    lobes: vec![Lobe {
                        cxy: 0.5,
                        cz: 0.8,
                        n: 2.0,
                    }],
                },
            ],
        };
        let normal = Vector3::new(0.3, -0.5, 0.8).normalize();
        let tangent = normal.cross(&Vector3::x()).normalize();
        let bitangent = normal.cross(&tangent);
        let mut rng = Pcg64::seed_from_u64(11);
        for _ in 0..1000 {
            let l_local = random_hemisphere(&mut rng);
            let v_local = random_hemisphere(&mut rng);
            let l = l_local.x * tangent + l_local.y * bitangent + l_local.z * normal;
            let v = v_local.x * tangent + v_local.y * bitangent + v_local.z * normal;
            let world = brdf.eval_world(&l, &v, &normal);
            let local = brdf.eval(&l_local, &v_local);
            for c in 0..3 {
                assert!((world[c] - local[c]).abs() < 1e-10 * local[c].max(1.0));
            }
        }
        let below = Vector3::new(0.0, 0.0, -1.0);
        assert_eq!(brdf.eval_world(&below, &normal, &normal), [0.0; 3]);
        assert_eq!(brdf.eval_world(&normal, &below, &normal), [0.0; 3]);
        assert_eq!(
            brdf.eval(&Vector3::new(0.0, 0.6, -0.8), &Vector3::z()),
            [0.0; 3]
        );
    }

    #[test]
    fn mirror_peak_lobe_has_that_peak() {
        let lobe = Lobe::mirror_peak(80.0, 12.5);
        let brdf = Lafortune::grey_lobes([0.0; 3], vec![lobe]);
        let l = Vector3::new(0.2, 0.1, 0.9).normalize();
        assert!((brdf.eval(&l, &Vector3::new(-l.x, -l.y, l.z))[0] - 12.5).abs() < 1e-9);
    }
}
