//! The whole calibration of one view: flash image → bar, lamp image → lamp.

use nalgebra::{Isometry3, Point2, Point3};

use crate::camera::Intrinsics;
use crate::light::lamp::{MIN_LAMP_SPHERES, locate_lamp_from};
use crate::light::{
    BarFit, BarSpec, Highlight, LampFit, LightError, PixelRect, Shot, bar_highlights,
    highlight_per_disc, triangulate_bar,
};
use crate::linear_image::LinearImage;

/// What is known besides the images.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationOptions {
    /// Where the bar is in the flash image; None searches all of it.
    pub region: Option<PixelRect>,
    /// The ring flash in camera coordinates; the origin when it sits on the centre of projection.
    pub flash_position: Point3<f64>,
    /// World to camera, to report the lamp in world coordinates too.
    pub world_to_camera: Option<Isometry3<f64>>,
}

/// The bar and the lamp of one view, with the highlights they were found from.
#[derive(Debug, Clone, PartialEq)]
pub struct LightCalibration {
    pub bar: BarFit,
    pub flash_highlights: Vec<Highlight>,
    /// Per sphere, the lamp's highlight; None where the sphere showed none or two alike (the
    /// object shadows or hides it, or the highlight sits on its rim): `lamp_missing` says why.
    pub lamp_highlights: Vec<Option<Highlight>>,
    pub lamp_missing: Vec<LightError>,
    pub lamp: LampFit,
}

/// Find the bar in the flash image, then the lamp's highlights on its spheres, then the lamp
/// from the spheres that show one (at least `MIN_LAMP_SPHERES`).
pub fn calibrate(
    flash: &LinearImage,
    lamp: &LinearImage,
    intrinsics: &Intrinsics,
    bar: &BarSpec,
    options: &CalibrationOptions,
) -> Result<LightCalibration, LightError> {
    let found = find_bar(flash, intrinsics, bar, options)?;
    calibrate_lamp(found, lamp, intrinsics, options)
}

/// The bar as the flash image shows it: the flash's highlights and the bar they place.
#[derive(Debug, Clone)]
pub struct FoundBar {
    pub flash_highlights: Vec<Highlight>,
    pub bar: BarFit,
}

fn check_size(shot: Shot, image: &LinearImage, intrinsics: &Intrinsics) -> Result<(), LightError> {
    if (image.width, image.height) != (intrinsics.width, intrinsics.height) {
        return Err(LightError::ImageSize {
            shot,
            width: image.width,
            height: image.height,
            expected_width: intrinsics.width,
            expected_height: intrinsics.height,
        });
    }
    Ok(())
}

/// The bar's spheres from the ring-flash image alone.
pub fn find_bar(
    flash: &LinearImage,
    intrinsics: &Intrinsics,
    bar: &BarSpec,
    options: &CalibrationOptions,
) -> Result<FoundBar, LightError> {
    bar.validate()?;
    check_size(Shot::Flash, flash, intrinsics)?;
    let flash_highlights = bar_highlights(flash, Shot::Flash, options.region.as_ref())?;
    let pixels: Vec<Point2<f64>> = flash_highlights.iter().map(|h| h.pixel).collect();
    let fit = triangulate_bar(intrinsics, &pixels, bar, &options.flash_position)?;
    Ok(FoundBar {
        flash_highlights,
        bar: fit,
    })
}

/// The lamp from its highlights in `lamp` on the spheres of the bar `found`.
pub fn calibrate_lamp(
    found: FoundBar,
    lamp: &LinearImage,
    intrinsics: &Intrinsics,
    options: &CalibrationOptions,
) -> Result<LightCalibration, LightError> {
    check_size(Shot::Lamp, lamp, intrinsics)?;
    let FoundBar {
        flash_highlights,
        bar: fit,
    } = found;
    let mut per_sphere = highlight_per_disc(lamp, Shot::Lamp, &fit.outlines(intrinsics));
    // A highlight on a sphere's very rim may reflect off it in no direction: that sphere is
    // left out too while three remain.
    let lamp_fit = loop {
        let seen: Vec<(usize, Point2<f64>)> = per_sphere
            .iter()
            .enumerate()
            .filter_map(|(k, h)| h.as_ref().ok().map(|h| (k, h.pixel)))
            .collect();
        if seen.len() < MIN_LAMP_SPHERES {
            break None;
        }
        match locate_lamp_from(intrinsics, &fit, &seen, options.world_to_camera.as_ref()) {
            Err(e @ LightError::OffSphere { sphere, .. }) if seen.len() > MIN_LAMP_SPHERES => {
                per_sphere[sphere] = Err(e);
            }
            other => break Some(other?),
        }
    };
    let (lamp_highlights, lamp_missing): (Vec<Option<Highlight>>, Vec<LightError>) = {
        let mut missing = Vec::new();
        let found = per_sphere
            .into_iter()
            .map(|h| h.map_err(|e| missing.push(e)).ok())
            .collect();
        (found, missing)
    };
    let Some(lamp_fit) = lamp_fit else {
        let found = lamp_highlights.iter().flatten().count();
        return Err(lamp_missing
            .into_iter()
            .next()
            .unwrap_or(LightError::TooFewHighlights {
                shot: Shot::Lamp,
                found,
            }));
    };
    Ok(LightCalibration {
        bar: fit,
        flash_highlights,
        lamp_highlights,
        lamp_missing,
        lamp: lamp_fit,
    })
}

#[cfg(test)]
mod tests {
    use std::f64::consts::FRAC_PI_2;
    use std::sync::Arc;

    use nalgebra::{Isometry3, Vector3};
    use rand::SeedableRng;
    use rand_pcg::Pcg64;

    use super::*;
    use crate::light::simulated::BarScene;
    use crate::render::props::Prop;
    use crate::render::scene::SceneObject;

    /// A random view and the generator to draw its lamp from.
    fn view(seed: u64) -> (BarScene, Pcg64) {
        let mut rng = Pcg64::seed_from_u64(seed);
        (BarScene::random(&mut rng), rng)
    }

    fn calibrate_view(
        s: &BarScene,
        flash: &LinearImage,
        lit: &LinearImage,
        options: &CalibrationOptions,
    ) -> Result<LightCalibration, LightError> {
        calibrate(flash, lit, &s.camera.intrinsics, &s.bar, options)
    }

    fn check_lamp(fit: &LightCalibration, s: &BarScene, lamp: &Point3<f64>) {
        let world = fit.lamp.position_world.expect("the pose was given");
        let error = (world - lamp).norm() / (lamp - s.centre()).norm();
        assert!(
            error < 0.005,
            "lamp off by {:.3} %: {:?}",
            100.0 * error,
            fit.lamp
        );
        let in_camera = s.camera.world_to_camera * world;
        assert!((in_camera - fit.lamp.position_camera).norm() < 1e-9);
        assert!(fit.lamp.confidence > 0.9, "{:?}", fit.lamp);
    }

    /// The ring flash's highlights are the images of the centres; the bar and lamp come back.
    #[test]
    fn a_rendered_view_gives_the_centres_and_the_lamp() {
        let (s, mut rng) = view(5);
        let lamp = s.random_lamp(&mut rng);
        let (flash, lit) = (s.render(&s.flash(), 1), s.render(&s.lamp(lamp), 2));
        let fit = calibrate_view(&s, &flash, &lit, &s.options()).unwrap();
        let truth = s
            .centres()
            .into_iter()
            .map(|c| s.camera.world_to_camera * c);
        for ((h, c), got) in fit
            .flash_highlights
            .iter()
            .zip(truth)
            .zip(fit.bar.centres())
        {
            let image = s.camera.intrinsics.project(&c).unwrap();
            assert!((h.pixel - image).norm() < 0.01, "{} vs {image}", h.pixel);
            assert!((got - c).norm() < 1e-4, "{got} vs {c}");
        }
        check_lamp(&fit, &s, &lamp);
    }

    /// A glossy object, a gray card, a checkerboard and a second bar in view: the second bar makes
    /// the flash image ambiguous until the first bar's region is given, then all is as before.
    #[test]
    fn other_things_in_view_are_told_apart_or_refused() {
        let (mut s, mut rng) = view(6);
        let object = crate::objects::builtin("sphere5").unwrap();
        s.scene.object = Some(SceneObject::new(
            Arc::new(object.mesh),
            object.brdf,
            Isometry3::translation(-0.35, 0.0, -0.05),
        ));
        let facing = Isometry3::rotation(Vector3::y() * FRAC_PI_2)
            * Isometry3::rotation(Vector3::z() * FRAC_PI_2);
        s.scene.props.push(Prop::GrayCard {
            card_to_world: Isometry3::translation(0.0, 0.12, -0.04) * facing,
            width: 0.05,
            height: 0.05,
            albedo: 0.18,
        });
        s.scene.props.push(Prop::Checkerboard {
            board_to_world: Isometry3::translation(0.0, -0.2, -0.1) * facing,
            columns: 6,
            rows: 4,
            square: 0.015,
            dark: 0.05,
            light: 0.8,
        });
        let below = s.start - Vector3::z() * 0.09;
        s.scene.props.extend(Prop::mirror_sphere_bar(
            &below,
            &s.axis,
            s.bar.spacing,
            s.bar.radius,
        ));
        let lamp = s.random_lamp(&mut rng);
        let (flash, lit) = (s.render(&s.flash(), 1), s.render(&s.lamp(lamp), 2));
        assert_eq!(
            calibrate_view(&s, &flash, &lit, &s.options()).unwrap_err(),
            LightError::AmbiguousHighlights {
                shot: Shot::Flash,
                found: 12
            }
        );
        let pixels: Vec<Point2<f64>> = s
            .centres()
            .iter()
            .map(|c| s.camera.project(c).unwrap())
            .collect();
        let (x, y) = (pixels.iter().map(|p| p.x), pixels.iter().map(|p| p.y));
        let region = PixelRect {
            x0: x.clone().fold(f64::MAX, f64::min) as u32 - 40,
            y0: y.clone().fold(f64::MAX, f64::min) as u32 - 40,
            x1: x.fold(0.0, f64::max) as u32 + 40,
            y1: y.fold(0.0, f64::max) as u32 + 40,
        };
        let options = CalibrationOptions {
            region: Some(region),
            ..s.options()
        };
        check_lamp(
            &calibrate_view(&s, &flash, &lit, &options).unwrap(),
            &s,
            &lamp,
        );
    }

    /// A sphere without its highlight in the lamp image (hidden or shadowed by the object) is
    /// left out and the lamp found from the others, less surely; with fewer than three left,
    /// no bar in the flash image, images of the wrong size: each is its own error.
    #[test]
    fn missing_spheres_and_highlights_are_errors() {
        let (mut s, mut rng) = view(7);
        let lamp = s.random_lamp(&mut rng);
        let flash = s.render(&s.flash(), 1);
        let all = calibrate_view(&s, &flash, &s.render(&s.lamp(lamp), 2), &s.options()).unwrap();
        let props = s.scene.props.clone();
        s.scene.props.remove(3);
        let lit = s.render(&s.lamp(lamp), 2);
        let five = calibrate_view(&s, &flash, &lit, &s.options()).unwrap();
        check_lamp(&five, &s, &lamp);
        assert!(five.lamp_highlights[3].is_none() && five.lamp_highlights[2].is_some());
        assert_eq!(
            five.lamp_missing,
            vec![LightError::MissingHighlight {
                shot: Shot::Lamp,
                sphere: 3
            }]
        );
        let spread = |fit: &LightCalibration| fit.lamp.covariance_camera.trace();
        assert!(
            spread(&five) > spread(&all),
            "five spheres {:e} m², six {:e} m²",
            spread(&five),
            spread(&all)
        );
        s.scene.props = props[4..].to_vec();
        let lit = s.render(&s.lamp(lamp), 2);
        assert_eq!(
            calibrate_view(&s, &flash, &lit, &s.options()).unwrap_err(),
            LightError::MissingHighlight {
                shot: Shot::Lamp,
                sphere: 0
            }
        );
        s.scene.props.clear();
        let empty = s.render(&s.flash(), 3);
        assert_eq!(
            calibrate_view(&s, &empty, &lit, &s.options()).unwrap_err(),
            LightError::TooFewHighlights {
                shot: Shot::Flash,
                found: 0
            }
        );
        let small = LinearImage::new(640, 480);
        let err = calibrate_view(&s, &flash, &small, &s.options()).unwrap_err();
        assert!(
            matches!(
                err,
                LightError::ImageSize {
                    shot: Shot::Lamp,
                    width: 640,
                    ..
                }
            ),
            "{err}"
        );
        assert_eq!(
            err.to_string(),
            "lamp image is 640×480, the intrinsics are for 1000×660"
        );
    }
}
