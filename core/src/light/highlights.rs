//! Finding the mirror spheres' highlights in a linear image: small blobs far brighter than the
//! rest, with sub-pixel centres (brightness-weighted centroids), six along the bar or one
//! inside each sphere's outline.

use nalgebra::{Point2, Vector2};

use crate::light::{BAR_SPHERES, LightError, Shot};
use crate::linear_image::LinearImage;

/// Fraction of the brightest pixel a highlight pixel must reach.
const PEAK_FRACTION: f64 = 0.05;
/// Robust standard deviations of the background a highlight pixel must stand above it.
const NOISE_SIGMAS: f64 = 20.0;
/// Pixels around a blob's bounding box that its centroid also weighs (its dim rim).
const CENTROID_MARGIN_PX: u32 = 2;
/// Largest blob, as a fraction of the image's pixels; bigger bright areas are lit surfaces.
const MAX_AREA_FRACTION: f64 = 1e-3;
/// A weaker blob beside the chosen ones makes the choice ambiguous above this energy ratio.
const AMBIGUITY_RATIO: f64 = 0.25;
/// Largest distance of a bar highlight from the line through all six, in mean gaps.
const COLLINEAR_TOLERANCE: f64 = 0.3;

/// A highlight: its sub-pixel centre (pixel centres at integer coordinates), its brightness
/// summed above the local background, and its pixels above the detection threshold.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Highlight {
    pub pixel: Point2<f64>,
    pub energy: f64,
    pub area: usize,
}

/// The pixels x0..x1, y0..y1 (ends excluded) of an image: where the bar is expected.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PixelRect {
    pub x0: u32,
    pub y0: u32,
    pub x1: u32,
    pub y1: u32,
}

/// A sphere's outline in the image: centre and radius in pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Disc {
    pub centre: Point2<f64>,
    pub radius: f64,
}

/// The six highlights of the bar, ordered along it: by increasing x in the image (increasing y
/// for a vertical bar). `region`, where given, is the only part of the image searched.
pub fn bar_highlights(
    image: &LinearImage,
    shot: Shot,
    region: Option<&PixelRect>,
) -> Result<Vec<Highlight>, LightError> {
    let inside =
        |x: u32, y: u32| region.is_none_or(|r| x >= r.x0 && x < r.x1 && y >= r.y0 && y < r.y1);
    let mut found = blobs(image, &inside);
    found.sort_by(|a, b| b.energy.total_cmp(&a.energy));
    if found.len() < BAR_SPHERES {
        return Err(LightError::TooFewHighlights {
            shot,
            found: found.len(),
        });
    }
    if found
        .get(BAR_SPHERES)
        .is_some_and(|extra| extra.energy > AMBIGUITY_RATIO * found[BAR_SPHERES - 1].energy)
    {
        return Err(LightError::AmbiguousHighlights {
            shot,
            found: found.len(),
        });
    }
    found.truncate(BAR_SPHERES);
    order_along_line(found, shot)
}

/// One highlight inside each disc, in the discs' order: the strongest blob whose centre lies in
/// it; the detection threshold is taken over the discs only, so the rest of the image is ignored.
pub fn highlights_in_discs(
    image: &LinearImage,
    shot: Shot,
    discs: &[Disc],
) -> Result<Vec<Highlight>, LightError> {
    highlight_per_disc(image, shot, discs).into_iter().collect()
}

/// Each disc's highlight as `highlights_in_discs` finds it, or why that disc has none (no blob,
/// or a second of similar strength); one disc's failure leaves the others' results.
pub fn highlight_per_disc(
    image: &LinearImage,
    shot: Shot,
    discs: &[Disc],
) -> Vec<Result<Highlight, LightError>> {
    let within = |disc: &Disc, p: Vector2<f64>| (p - disc.centre.coords).norm() <= disc.radius;
    let inside = |x: u32, y: u32| {
        let p = Vector2::new(f64::from(x), f64::from(y));
        discs.iter().any(|d| within(d, p))
    };
    let found = blobs(image, &inside);
    discs
        .iter()
        .enumerate()
        .map(|(sphere, disc)| {
            let mut mine: Vec<&Highlight> = found
                .iter()
                .filter(|h| within(disc, h.pixel.coords))
                .collect();
            mine.sort_by(|a, b| b.energy.total_cmp(&a.energy));
            match mine.as_slice() {
                [] => Err(LightError::MissingHighlight { shot, sphere }),
                [first, second, ..] if second.energy > AMBIGUITY_RATIO * first.energy => {
                    Err(LightError::AmbiguousHighlight {
                        shot,
                        sphere,
                        found: mine.len(),
                    })
                }
                [first, ..] => Ok(**first),
            }
        })
        .collect()
}

/// Brightness of a pixel: the mean of its channels; non-finite values count as dark.
fn brightness(p: [f32; 3]) -> f64 {
    let mean = (f64::from(p[0]) + f64::from(p[1]) + f64::from(p[2])) / 3.0;
    if mean.is_finite() { mean } else { 0.0 }
}

/// Median and scaled median absolute deviation (a robust standard deviation).
fn median_and_sigma(mut values: Vec<f64>) -> (f64, f64) {
    if values.is_empty() {
        return (0.0, 0.0);
    }
    let mid = values.len() / 2;
    let median = *values.select_nth_unstable_by(mid, f64::total_cmp).1;
    let mut deviations: Vec<f64> = values.iter().map(|v| (v - median).abs()).collect();
    let mad = *deviations.select_nth_unstable_by(mid, f64::total_cmp).1;
    (median, 1.4826 * mad)
}

/// Compact bright blobs among the pixels `inside` says to search, with their centroids.
fn blobs(image: &LinearImage, inside: &dyn Fn(u32, u32) -> bool) -> Vec<Highlight> {
    let (width, height) = (image.width, image.height);
    let index = |x: u32, y: u32| y as usize * width as usize + x as usize;
    let value: Vec<f64> = image.pixels.iter().map(|p| brightness(*p)).collect();
    let searched: Vec<bool> = (0..height)
        .flat_map(|y| (0..width).map(move |x| (x, y)))
        .map(|(x, y)| inside(x, y))
        .collect();
    let candidates: Vec<f64> = value
        .iter()
        .zip(&searched)
        .filter_map(|(v, s)| s.then_some(*v))
        .collect();
    let peak = candidates.iter().copied().fold(0.0, f64::max);
    let (median, sigma) = median_and_sigma(candidates);
    let threshold = (PEAK_FRACTION * peak).max(median + NOISE_SIGMAS * sigma);
    if peak <= 0.0 || threshold >= peak {
        return Vec::new();
    }
    let bright = |i: usize| searched[i] && value[i] > threshold;
    let max_area = (MAX_AREA_FRACTION * f64::from(width) * f64::from(height)).max(64.0) as usize;
    // Label 8-connected components of bright pixels: 0 is none, k + 1 the k-th component.
    let mut label = vec![0u32; value.len()];
    let mut components: Vec<(u32, [u32; 4], usize)> = Vec::new();
    for y in 0..height {
        for x in 0..width {
            if label[index(x, y)] != 0 || !bright(index(x, y)) {
                continue;
            }
            let id = components.len() as u32 + 1;
            let mut bounds = [x, y, x, y];
            let mut area = 0;
            let mut stack = vec![(x, y)];
            label[index(x, y)] = id;
            while let Some((px, py)) = stack.pop() {
                area += 1;
                bounds = [
                    bounds[0].min(px),
                    bounds[1].min(py),
                    bounds[2].max(px),
                    bounds[3].max(py),
                ];
                for ny in py.saturating_sub(1)..=(py + 1).min(height - 1) {
                    for nx in px.saturating_sub(1)..=(px + 1).min(width - 1) {
                        let i = index(nx, ny);
                        if label[i] == 0 && bright(i) {
                            label[i] = id;
                            stack.push((nx, ny));
                        }
                    }
                }
            }
            components.push((id, bounds, area));
        }
    }
    components
        .into_iter()
        .filter(|(_, _, area)| *area <= max_area)
        .filter_map(|(id, [x0, y0, x1, y1], area)| {
            let (x0, y0) = (
                x0.saturating_sub(CENTROID_MARGIN_PX),
                y0.saturating_sub(CENTROID_MARGIN_PX),
            );
            let x1 = (x1 + CENTROID_MARGIN_PX).min(width - 1);
            let y1 = (y1 + CENTROID_MARGIN_PX).min(height - 1);
            let window = || {
                (y0..=y1)
                    .flat_map(move |y| (x0..=x1).map(move |x| (x, y)))
                    .filter(|&(x, y)| matches!(label[index(x, y)], 0) || label[index(x, y)] == id)
            };
            let border = window()
                .filter(|&(x, y)| x == x0 || x == x1 || y == y0 || y == y1)
                .map(|(x, y)| value[index(x, y)])
                .collect();
            let (background, _) = median_and_sigma(border);
            let (mut energy, mut sum) = (0.0, Vector2::zeros());
            for (x, y) in window() {
                let w = value[index(x, y)] - background;
                energy += w;
                sum += Vector2::new(f64::from(x), f64::from(y)) * w;
            }
            (energy > 0.0).then(|| Highlight {
                pixel: Point2::from(sum / energy),
                energy,
                area,
            })
        })
        .collect()
}

/// Sort six highlights along the line through them, refusing them when they are not on one.
fn order_along_line(mut found: Vec<Highlight>, shot: Shot) -> Result<Vec<Highlight>, LightError> {
    let n = found.len() as f64;
    let mean = found.iter().map(|h| h.pixel.coords).sum::<Vector2<f64>>() / n;
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for h in &found {
        let d = h.pixel.coords - mean;
        (sxx, sxy, syy) = (sxx + d.x * d.x, sxy + d.x * d.y, syy + d.y * d.y);
    }
    let angle = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    let mut along = Vector2::new(angle.cos(), angle.sin());
    if along.x < 0.0 || (along.x == 0.0 && along.y < 0.0) {
        along = -along;
    }
    let across = Vector2::new(-along.y, along.x);
    let position = |h: &Highlight| (h.pixel.coords - mean).dot(&along);
    found.sort_by(|a, b| position(a).total_cmp(&position(b)));
    let gap = (position(&found[found.len() - 1]) - position(&found[0])) / (n - 1.0);
    let deviation = found
        .iter()
        .map(|h| (h.pixel.coords - mean).dot(&across).abs())
        .fold(0.0, f64::max);
    if deviation > COLLINEAR_TOLERANCE * gap {
        return Err(LightError::NotCollinear {
            shot,
            deviation_px: deviation,
            gap_px: gap,
        });
    }
    Ok(found)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A dark 200×120 image with Gaussian spots (σ = 1.2 px, peak `peak`) at `spots`.
    fn image_with(spots: &[(f64, f64)], peak: f32) -> LinearImage {
        let mut image = LinearImage::new(200, 120);
        for y in 0..image.height {
            for x in 0..image.width {
                let v: f64 = spots
                    .iter()
                    .map(|(u, v)| {
                        let d2 = (f64::from(x) - u).powi(2) + (f64::from(y) - v).powi(2);
                        (-0.5 * d2 / 1.44).exp()
                    })
                    .sum();
                image.set(x, y, [(v as f32) * peak; 3]);
            }
        }
        image
    }

    fn bar_spots(x0: f64, y0: f64) -> Vec<(f64, f64)> {
        (0..6)
            .map(|i| {
                (
                    x0 + 25.3 * f64::from(i) + 0.17 * f64::from(i * i),
                    y0 + 4.1 * f64::from(i),
                )
            })
            .collect()
    }

    fn check_close(found: &[Highlight], spots: &[(f64, f64)], tolerance: f64) {
        assert_eq!(found.len(), spots.len());
        for (h, (u, v)) in found.iter().zip(spots) {
            let error = (h.pixel - Point2::new(*u, *v)).norm();
            assert!(error < tolerance, "{:?} vs ({u}, {v}): {error} px", h.pixel);
        }
    }

    #[test]
    fn spots_are_found_to_a_fraction_of_a_pixel_in_bar_order_beside_a_lit_surface() {
        let mut spots = bar_spots(20.37, 30.81);
        let mut image = image_with(&spots, 50.0);
        // A lit surface as bright as a tenth of the spots, too large to be a highlight.
        for y in 80..115 {
            for x in 10..190 {
                image.set(x, y, [5.0, 4.0, 6.0]);
            }
        }
        let found = bar_highlights(&image, Shot::Flash, None).unwrap();
        check_close(&found, &spots, 0.005);
        // The order is along the bar whichever way the spots are listed.
        spots.reverse();
        let found = bar_highlights(&image_with(&spots, 50.0), Shot::Flash, None).unwrap();
        spots.reverse();
        check_close(&found, &spots, 0.005);
        let energy = 50.0 * 2.0 * std::f64::consts::PI * 1.44;
        assert!(
            found.iter().all(|h| (h.energy / energy - 1.0).abs() < 0.01),
            "{found:?}"
        );
    }

    #[test]
    fn a_region_keeps_other_spots_out() {
        let bar = bar_spots(20.2, 20.6);
        let mut all = bar.clone();
        all.extend(bar_spots(30.5, 70.1));
        let image = image_with(&all, 1.0);
        let err = bar_highlights(&image, Shot::Flash, None).unwrap_err();
        assert_eq!(
            err,
            LightError::AmbiguousHighlights {
                shot: Shot::Flash,
                found: 12
            }
        );
        let region = PixelRect {
            x0: 10,
            y0: 10,
            x1: 190,
            y1: 52,
        };
        check_close(
            &bar_highlights(&image, Shot::Flash, Some(&region)).unwrap(),
            &bar,
            0.005,
        );
    }

    #[test]
    fn too_few_or_scattered_spots_are_refused() {
        let black = LinearImage::new(200, 120);
        assert_eq!(
            bar_highlights(&black, Shot::Lamp, None).unwrap_err(),
            LightError::TooFewHighlights {
                shot: Shot::Lamp,
                found: 0
            }
        );
        let mut spots = bar_spots(20.0, 20.0);
        spots.pop();
        let err = bar_highlights(&image_with(&spots, 1.0), Shot::Flash, None).unwrap_err();
        assert_eq!(
            err,
            LightError::TooFewHighlights {
                shot: Shot::Flash,
                found: 5
            }
        );
        assert!(err.to_string().contains("found 5 highlights"), "{err}");
        spots.push((100.0, 100.0));
        let err = bar_highlights(&image_with(&spots, 1.0), Shot::Flash, None).unwrap_err();
        assert!(
            matches!(err, LightError::NotCollinear { deviation_px, .. } if deviation_px > 30.0),
            "{err}"
        );
        // A weak seventh spot (a hot pixel, a far reflection) does not make the six ambiguous.
        let mut image = image_with(&bar_spots(20.0, 20.0), 1.0);
        image.set(150, 100, [0.5; 3]);
        assert_eq!(bar_highlights(&image, Shot::Flash, None).unwrap().len(), 6);
    }

    #[test]
    fn each_disc_gets_its_own_spot() {
        let spots = bar_spots(20.4, 30.3);
        let image = image_with(&spots, 2.0);
        let discs: Vec<Disc> = spots
            .iter()
            .map(|(u, v)| Disc {
                centre: Point2::new(u + 3.0, v - 2.0),
                radius: 8.0,
            })
            .collect();
        check_close(
            &highlights_in_discs(&image, Shot::Lamp, &discs).unwrap(),
            &spots,
            0.005,
        );
        let mut gone = spots.clone();
        gone.remove(3);
        let err = highlights_in_discs(&image_with(&gone, 2.0), Shot::Lamp, &discs).unwrap_err();
        assert_eq!(
            err,
            LightError::MissingHighlight {
                shot: Shot::Lamp,
                sphere: 3
            }
        );
        let mut doubled = spots.clone();
        doubled.push((spots[1].0 + 7.0, spots[1].1 - 5.0));
        let err = highlights_in_discs(&image_with(&doubled, 2.0), Shot::Lamp, &discs).unwrap_err();
        assert_eq!(
            err,
            LightError::AmbiguousHighlight {
                shot: Shot::Lamp,
                sphere: 1,
                found: 2
            }
        );
    }
}
