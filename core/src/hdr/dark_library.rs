//! An in-memory set of master darks that picks, for a light frame's (exposure, ISO,
//! temperature), the master taken at those settings or else the nearest one scaled by exposure
//! time, and says which it did (user need 9: darks explicit and matched to the exposure).

use super::dark::{DarkMatch, DarkMatchKind, MasterDark};
use super::error::{HdrError, check_parameter};

/// How close a master must be to count as taken at a frame's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DarkTolerance {
    /// Largest relative exposure difference of an exact match (0.01 = 1 %).
    pub exposure_rel: f64,
    /// Largest temperature difference of any match, °C; dark current doubles every ~6 °C.
    pub temperature_c: f64,
}

/// Master darks of one camera.
#[derive(Debug, Clone, PartialEq)]
pub struct DarkLibrary {
    tolerance: DarkTolerance,
    masters: Vec<MasterDark>,
}

impl DarkLibrary {
    pub fn new(tolerance: DarkTolerance) -> Result<Self, HdrError> {
        check_parameter(
            "dark exposure tolerance",
            tolerance.exposure_rel,
            "zero or more",
            |v| v >= 0.0,
        )?;
        check_parameter(
            "dark temperature tolerance (°C)",
            tolerance.temperature_c,
            "zero or more",
            |v| v >= 0.0,
        )?;
        Ok(Self {
            tolerance,
            masters: Vec::new(),
        })
    }

    pub fn insert(&mut self, master: MasterDark) {
        self.masters.push(master);
    }

    pub fn masters(&self) -> &[MasterDark] {
        &self.masters
    }

    /// Which master here serves a frame, by `DarkTolerance::select`.
    pub fn choose(
        &self,
        exposure_s: f64,
        iso: u32,
        temperature_c: Option<f64>,
    ) -> Result<DarkChoice, HdrError> {
        let keys = self.masters.iter().map(DarkKey::of);
        self.tolerance.select(keys, exposure_s, iso, temperature_c)
    }

    /// The master for a frame (see `choose`) as it applies to the frame.
    pub fn select(
        &self,
        exposure_s: f64,
        iso: u32,
        temperature_c: Option<f64>,
    ) -> Result<DarkMatch<'_>, HdrError> {
        let chosen = self.choose(exposure_s, iso, temperature_c)?;
        let master = &self.masters[chosen.index];
        Ok(match chosen.kind {
            DarkMatchKind::Exact => DarkMatch::exact(master),
            DarkMatchKind::Scaled => DarkMatch::scaled(master, exposure_s)?,
        })
    }
}

/// The settings a master dark was taken at, as far as choosing one goes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DarkKey {
    pub exposure_s: f64,
    pub iso: u32,
    pub temperature_c: Option<f64>,
}

impl DarkKey {
    pub fn of(master: &MasterDark) -> Self {
        Self {
            exposure_s: master.exposure_s,
            iso: master.iso,
            temperature_c: master.temperature_c,
        }
    }
}

/// Which of a list of masters serves a frame, and how.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DarkChoice {
    /// Position in the list given to `select`.
    pub index: usize,
    pub kind: DarkMatchKind,
    /// Factor on the master's signal: the frame's exposure over the master's (1 when exact).
    pub scale: f64,
}

impl DarkTolerance {
    /// The master for a frame among `masters`: of those at the same ISO within the temperature
    /// tolerance (temperatures unknown on either side pass), one taken at `exposure_s` (closest
    /// in temperature), else the shortest longer master scaled down, else the longest shorter
    /// one scaled up (scaling up magnifies the master's noise).
    pub fn select(
        &self,
        masters: impl Iterator<Item = DarkKey>,
        exposure_s: f64,
        iso: u32,
        temperature_c: Option<f64>,
    ) -> Result<DarkChoice, HdrError> {
        check_parameter("exposure (s)", exposure_s, "a positive number", |v| v > 0.0)?;
        let temperature_gap = |m: &DarkKey| match (m.temperature_c, temperature_c) {
            (Some(a), Some(b)) => (a - b).abs(),
            _ => 0.0,
        };
        let candidates: Vec<(usize, DarkKey)> = masters
            .enumerate()
            .filter(|(_, m)| m.iso == iso && temperature_gap(m) <= self.temperature_c)
            .collect();
        let exact = candidates
            .iter()
            .filter(|(_, m)| (m.exposure_s / exposure_s - 1.0).abs() <= self.exposure_rel)
            .min_by(|a, b| temperature_gap(&a.1).total_cmp(&temperature_gap(&b.1)));
        if let Some(&(index, _)) = exact {
            return Ok(DarkChoice {
                index,
                kind: DarkMatchKind::Exact,
                scale: 1.0,
            });
        }
        let longer = candidates
            .iter()
            .filter(|(_, m)| m.exposure_s > exposure_s)
            .min_by(|a, b| a.1.exposure_s.total_cmp(&b.1.exposure_s));
        let shorter = candidates
            .iter()
            .filter(|(_, m)| m.exposure_s < exposure_s)
            .max_by(|a, b| a.1.exposure_s.total_cmp(&b.1.exposure_s));
        let &(index, master) = longer
            .or(shorter)
            .ok_or(HdrError::NoDark { iso, temperature_c })?;
        Ok(DarkChoice {
            index,
            kind: DarkMatchKind::Scaled,
            scale: exposure_s / master.exposure_s,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn master(exposure_s: f64, iso: u32, temperature_c: Option<f64>, level: f32) -> MasterDark {
        MasterDark {
            width: 2,
            height: 1,
            exposure_s,
            iso,
            temperature_c,
            frame_count: 5,
            signal: vec![level; 6],
            variance: vec![0.1; 6],
            noise_sigma: [1.0; 3],
        }
    }

    fn library() -> DarkLibrary {
        let mut library = DarkLibrary::new(DarkTolerance {
            exposure_rel: 0.01,
            temperature_c: 2.0,
        })
        .unwrap();
        library.insert(master(1.0, 100, Some(25.0), 1.0));
        library.insert(master(1.0, 100, Some(26.5), 2.0));
        library.insert(master(4.0, 100, Some(25.0), 4.0));
        library.insert(master(16.0, 100, Some(25.0), 16.0));
        library.insert(master(4.0, 400, Some(25.0), 40.0));
        library
    }

    #[test]
    fn exact_match_prefers_the_closest_temperature() {
        let library = library();
        let m = library.select(1.005, 100, Some(26.0)).unwrap();
        assert_eq!((m.kind, m.scale), (DarkMatchKind::Exact, 1.0));
        assert_eq!(m.master.signal[0], 2.0);
        let m = library.select(4.0, 400, None).unwrap();
        assert_eq!(m.master.signal[0], 40.0);
    }

    #[test]
    fn other_exposures_scale_the_nearest_longer_master() {
        let library = library();
        let m = library.select(2.0, 100, Some(25.0)).unwrap();
        assert_eq!(m.kind, DarkMatchKind::Scaled);
        assert_eq!(m.master.exposure_s, 4.0);
        assert!((m.signal_dn(0) - 2.0).abs() < 1e-12);
        assert!((m.variance_dn2(0) - 0.025).abs() < 1e-8);
        // Longer than every master: the longest, scaled up.
        let m = library.select(30.0, 100, Some(25.0)).unwrap();
        assert_eq!(m.master.exposure_s, 16.0);
        assert!((m.scale - 30.0 / 16.0).abs() < 1e-12);
    }

    #[test]
    fn a_choice_indexes_the_list_it_was_given() {
        let keys = library()
            .masters()
            .iter()
            .map(DarkKey::of)
            .collect::<Vec<_>>();
        let tolerance = library().tolerance;
        let choice = tolerance
            .select(keys.iter().copied(), 3.0, 100, Some(25.0))
            .unwrap();
        assert_eq!(
            (choice.index, choice.kind, choice.scale),
            (2, DarkMatchKind::Scaled, 0.75)
        );
        let choice = tolerance.select(keys.into_iter(), 16.0, 100, None).unwrap();
        assert_eq!((choice.index, choice.kind), (3, DarkMatchKind::Exact));
    }

    #[test]
    fn no_master_at_the_iso_or_temperature_is_an_error() {
        let library = library();
        assert_eq!(
            library
                .select(1.0, 200, Some(25.0))
                .unwrap_err()
                .to_string(),
            "no master dark at iso 200 near 25 °C; take darks at this iso and temperature"
        );
        assert!(matches!(
            library.select(1.0, 100, Some(35.0)),
            Err(HdrError::NoDark { iso: 100, .. })
        ));
        assert!(library.select(-1.0, 100, None).is_err());
    }
}
