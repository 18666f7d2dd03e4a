//! Downhill simplex (Nelder–Mead) with the seed's annealing-style step (section 5.5): where the
//! classic method would shrink every vertex towards the best one, the worst vertex is instead
//! placed at random near the best, within a radius set by the other vertices and a slowly
//! falling temperature.

use nalgebra::DVector;
use rand::{Rng, RngExt};

/// When to stop one simplex run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimplexOptions {
    /// Most objective evaluations.
    pub max_evaluations: usize,
    /// Stop when (worst − best) ≤ this × |best| + `absolute_tolerance`.
    pub relative_tolerance: f64,
    pub absolute_tolerance: f64,
    /// Factor the re-placement radius falls by each time the annealing step is taken.
    pub cooling: f64,
}

/// The best vertex of a run.
#[derive(Debug, Clone, PartialEq)]
pub struct SimplexResult {
    pub x: DVector<f64>,
    pub value: f64,
    pub evaluations: usize,
}

impl Default for SimplexOptions {
    fn default() -> Self {
        Self {
            max_evaluations: 200,
            relative_tolerance: 1e-4,
            absolute_tolerance: 1e-9,
            cooling: 0.9,
        }
    }
}

/// Minimise `f` from `start` with an initial simplex of `steps` along each coordinate.
pub fn minimise(
    f: &mut dyn FnMut(&DVector<f64>) -> f64,
    start: &DVector<f64>,
    steps: &DVector<f64>,
    options: &SimplexOptions,
    rng: &mut dyn Rng,
) -> SimplexResult {
    let n = start.len();
    let mut evaluations = 0usize;
    let mut eval = |x: &DVector<f64>, evaluations: &mut usize| {
        *evaluations += 1;
        let v = f(x);
        if v.is_finite() { v } else { f64::INFINITY }
    };
    let mut vertices: Vec<DVector<f64>> = Vec::with_capacity(n + 1);
    vertices.push(start.clone());
    for i in 0..n {
        let mut v = start.clone();
        v[i] += steps[i];
        vertices.push(v);
    }
    let mut values: Vec<f64> = vertices.iter().map(|v| eval(v, &mut evaluations)).collect();
    let mut temperature = 1.0;
    while evaluations < options.max_evaluations {
        let mut order: Vec<usize> = (0..=n).collect();
        order.sort_unstable_by(|&a, &b| values[a].total_cmp(&values[b]));
        let (best, worst, second) = (order[0], order[n], order[n - 1]);
        let spread = values[worst] - values[best];
        if spread <= options.relative_tolerance * values[best].abs() + options.absolute_tolerance {
            break;
        }
        let centroid = vertices
            .iter()
            .enumerate()
            .filter(|&(i, _)| i != worst)
            .fold(DVector::zeros(n), |acc, (_, v)| acc + v)
            / n as f64;
        let along = |factor: f64| &centroid + (&vertices[worst] - &centroid) * factor;
        let reflected = along(-1.0);
        let reflected_value = eval(&reflected, &mut evaluations);
        if reflected_value < values[best] {
            let expanded = along(-2.0);
            let expanded_value = eval(&expanded, &mut evaluations);
            if expanded_value < reflected_value {
                (vertices[worst], values[worst]) = (expanded, expanded_value);
            } else {
                (vertices[worst], values[worst]) = (reflected, reflected_value);
            }
            continue;
        }
        if reflected_value < values[second] {
            (vertices[worst], values[worst]) = (reflected, reflected_value);
            continue;
        }
        let contracted = if reflected_value < values[worst] {
            along(-0.5)
        } else {
            along(0.5)
        };
        let contracted_value = eval(&contracted, &mut evaluations);
        if contracted_value < values[worst].min(reflected_value) {
            (vertices[worst], values[worst]) = (contracted, contracted_value);
            continue;
        }
        // Annealing step instead of shrinking: re-place the worst vertex near the best one.
        let radius: DVector<f64> = (0..n)
            .map(|j| {
                vertices
                    .iter()
                    .enumerate()
                    .filter(|&(i, _)| i != worst && i != best)
                    .map(|(_, v)| (v[j] - vertices[best][j]).abs())
                    .fold(0.0, f64::max)
            })
            .collect::<Vec<f64>>()
            .into();
        let placed = DVector::from_fn(n, |j, _| {
            vertices[best][j] + temperature * radius[j] * rng.random_range(-1.0..=1.0)
        });
        temperature *= options.cooling;
        values[worst] = eval(&placed, &mut evaluations);
        vertices[worst] = placed;
    }
    let best = (0..=n)
        .min_by(|&a, &b| values[a].total_cmp(&values[b]))
        .unwrap_or(0);
    SimplexResult {
        x: vertices[best].clone(),
        value: values[best],
        evaluations,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_pcg::Pcg64;

    #[test]
    fn finds_the_minimum_of_a_tilted_valley() {
        let mut f = |x: &DVector<f64>| {
            (x[0] - 1.0).powi(2) + 10.0 * (x[1] - 2.0 * x[0]).powi(2) + (x[2] + 0.5).powi(2)
        };
        let options = SimplexOptions {
            max_evaluations: 2000,
            relative_tolerance: 0.0,
            absolute_tolerance: 1e-14,
            ..SimplexOptions::default()
        };
        let mut rng = Pcg64::seed_from_u64(3);
        let result = minimise(
            &mut f,
            &DVector::from_vec(vec![-1.0, 1.0, 1.0]),
            &DVector::from_element(3, 0.5),
            &options,
            &mut rng,
        );
        assert!((result.x[0] - 1.0).abs() < 1e-5, "{}", result.x);
        assert!((result.x[1] - 2.0).abs() < 1e-5, "{}", result.x);
        assert!((result.x[2] + 0.5).abs() < 1e-5, "{}", result.x);
        assert!(result.evaluations <= 2000);
    }

    #[test]
    fn stops_at_the_evaluation_budget() {
        let mut calls = 0;
        let mut f = |x: &DVector<f64>| {
            calls += 1;
            x.norm_squared()
        };
        let options = SimplexOptions {
            max_evaluations: 30,
            relative_tolerance: 0.0,
            absolute_tolerance: 0.0,
            ..SimplexOptions::default()
        };
        let mut rng = Pcg64::seed_from_u64(1);
        let result = minimise(
            &mut f,
            &DVector::from_element(4, 3.0),
            &DVector::from_element(4, 1.0),
            &options,
            &mut rng,
        );
        assert!(result.evaluations <= 32);
        assert_eq!(result.evaluations, calls);
        assert!(result.value < 36.0);
    }
}
