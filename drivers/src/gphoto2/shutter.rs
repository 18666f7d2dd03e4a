//! Shutter speeds as cameras name them in libgphoto2's `shutterspeed` choices ("1/4000",
//! "0.3", "30", "2.5", "Bulb", Sony's `30"`, Canon's `1"3`), and how a wanted exposure maps onto
//! them: the nearest timed choice in stops, or bulb beyond the longest one. Pure functions.

/// One shutter-speed choice, parsed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shutter {
    /// A timed exposure, seconds.
    Timed(f64),
    /// Open as long as the bulb release is held.
    Bulb,
}

/// Parse a camera's shutter-speed string; None for choices that are no exposure time
/// ("Auto", "Time", "x 200").
pub fn parse_shutter(text: &str) -> Option<Shutter> {
    let t = text.trim();
    if t.eq_ignore_ascii_case("bulb") {
        return Some(Shutter::Bulb);
    }
    let t = t
        .strip_suffix("s")
        .or_else(|| t.strip_suffix("sec"))
        .unwrap_or(t)
        .trim_end();
    // Sony writes seconds as `30"`; Canon's displays write 1.3 s as `1"3`.
    let t = match t.split_once('"') {
        Some((whole, "")) => whole.to_owned(),
        Some((whole, tenths)) => format!("{whole}.{tenths}"),
        None => t.to_owned(),
    };
    let seconds = match t.split_once('/') {
        Some((num, den)) => {
            let num: f64 = num.trim().parse().ok()?;
            let den: f64 = den.trim().parse().ok()?;
            (den != 0.0).then(|| num / den)?
        }
        None => t.parse().ok()?,
    };
    (seconds.is_finite() && seconds > 0.0).then_some(Shutter::Timed(seconds))
}

/// A camera's shutter-speed choices, parsed once.
#[derive(Debug, Clone, PartialEq)]
pub struct ShutterChoices {
    /// Timed choices as (camera's string, seconds), shortest first.
    pub timed: Vec<(String, f64)>,
    /// The camera's string for bulb, where it offers one.
    pub bulb: Option<String>,
}

/// How to take an exposure of a given length.
#[derive(Debug, Clone, PartialEq)]
pub enum ExposurePlan {
    /// Set this choice; the camera times `seconds`.
    Timed { choice: String, seconds: f64 },
    /// Set the bulb choice and hold the release for `seconds`.
    Bulb { choice: String, seconds: f64 },
}

impl ExposurePlan {
    pub fn seconds(&self) -> f64 {
        match self {
            Self::Timed { seconds, .. } | Self::Bulb { seconds, .. } => *seconds,
        }
    }

    pub fn choice(&self) -> &str {
        match self {
            Self::Timed { choice, .. } | Self::Bulb { choice, .. } => choice,
        }
    }
}

/// Half a third of a stop: a wanted time this far beyond the longest timed choice goes to bulb.
const BULB_MARGIN_STOPS: f64 = 1.0 / 6.0;

impl ShutterChoices {
    /// Parse choices as the widget lists them; unparsable ones are left out.
    pub fn parse<'a>(choices: impl IntoIterator<Item = &'a str>) -> Self {
        let mut timed = Vec::new();
        let mut bulb = None;
        for choice in choices {
            match parse_shutter(choice) {
                Some(Shutter::Timed(s)) => timed.push((choice.to_owned(), s)),
                Some(Shutter::Bulb) => bulb = bulb.or(Some(choice.to_owned())),
                None => {}
            }
        }
        timed.sort_by(|a, b| a.1.total_cmp(&b.1));
        timed.dedup_by(|a, b| a.1 == b.1);
        Self { timed, bulb }
    }

    pub fn shortest_s(&self) -> Option<f64> {
        self.timed.first().map(|c| c.1)
    }

    pub fn longest_timed_s(&self) -> Option<f64> {
        self.timed.last().map(|c| c.1)
    }

    /// The timed choice nearest to `seconds` in stops (log₂), ties to the shorter.
    pub fn nearest(&self, seconds: f64) -> Option<(&str, f64)> {
        let stops = |s: f64| (s.log2() - seconds.log2()).abs();
        self.timed
            .iter()
            .min_by(|a, b| stops(a.1).total_cmp(&stops(b.1)))
            .map(|(c, s)| (c.as_str(), *s))
    }

    /// The nearest timed choice, or bulb for `seconds` where the time lies more than half a
    /// third-stop beyond the longest timed choice and `allow_bulb` (the camera can hold it).
    pub fn plan(&self, seconds: f64, allow_bulb: bool) -> Option<ExposurePlan> {
        if let (true, Some(bulb), Some(longest)) = (allow_bulb, &self.bulb, self.longest_timed_s())
            && seconds.log2() - longest.log2() > BULB_MARGIN_STOPS
        {
            return Some(ExposurePlan::Bulb {
                choice: bulb.clone(),
                seconds,
            });
        }
        if self.timed.is_empty() && allow_bulb {
            return self.bulb.as_ref().map(|choice| ExposurePlan::Bulb {
                choice: choice.clone(),
                seconds,
            });
        }
        self.nearest(seconds)
            .map(|(choice, s)| ExposurePlan::Timed {
                choice: choice.to_owned(),
                seconds: s,
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_forms_cameras_use() {
        let timed = |s| Some(Shutter::Timed(s));
        assert_eq!(parse_shutter("1/4000"), timed(1.0 / 4000.0));
        assert_eq!(parse_shutter("1/3"), timed(1.0 / 3.0));
        assert_eq!(parse_shutter("0.3"), timed(0.3));
        assert_eq!(parse_shutter("30"), timed(30.0));
        assert_eq!(parse_shutter("2.5"), timed(2.5));
        assert_eq!(parse_shutter(" 1/250s "), timed(1.0 / 250.0));
        assert_eq!(parse_shutter("30\""), timed(30.0));
        assert_eq!(parse_shutter("1\"3"), timed(1.3));
        assert_eq!(parse_shutter("10/10"), timed(1.0));
        assert_eq!(parse_shutter("bulb"), Some(Shutter::Bulb));
        assert_eq!(parse_shutter("Bulb"), Some(Shutter::Bulb));
        for other in ["Auto", "Time", "x 200", "", "1/0", "-1", "0", "nan", "inf"] {
            assert_eq!(parse_shutter(other), None, "{other:?}");
        }
    }

    fn nikon() -> ShutterChoices {
        ShutterChoices::parse([
            "1/4000", "1/3200", "1/2500", "1/60", "1/50", "1/40", "1/3", "0.3", "2.5", "15", "20",
            "25", "30", "Bulb", "Time",
        ])
    }

    #[test]
    fn choices_sort_shortest_first_and_keep_bulb() {
        let c = nikon();
        assert_eq!(c.shortest_s(), Some(1.0 / 4000.0));
        assert_eq!(c.longest_timed_s(), Some(30.0));
        assert_eq!(c.bulb.as_deref(), Some("Bulb"));
        assert_eq!(c.timed.len(), 13);
    }

    #[test]
    fn nearest_is_measured_in_stops() {
        let c = nikon();
        // 1/55 s: 1/50 is 0.14 stops away, 1/60 0.13: the nearer in stops wins.
        assert_eq!(c.nearest(1.0 / 55.0).unwrap().0, "1/60");
        assert_eq!(c.nearest(1.0 / 45.0).unwrap().0, "1/50");
        assert_eq!(c.nearest(0.31).unwrap().0, "0.3");
        assert_eq!(c.nearest(0.32).unwrap().0, "1/3");
        assert_eq!(c.nearest(1e-6).unwrap().0, "1/4000");
        assert_eq!(
            c.nearest(1.0).unwrap().0,
            "2.5",
            "1 s: 2.5 s is 1.32 stops, 1/3 s 1.58"
        );
        assert_eq!(c.nearest(0.5).unwrap().0, "1/3");
    }

    #[test]
    fn long_exposures_go_to_bulb_only_beyond_the_longest_speed() {
        let c = nikon();
        assert_eq!(
            c.plan(31.0, true),
            Some(ExposurePlan::Timed {
                choice: "30".into(),
                seconds: 30.0
            }),
            "within half a third-stop of 30 s"
        );
        assert_eq!(
            c.plan(60.0, true),
            Some(ExposurePlan::Bulb {
                choice: "Bulb".into(),
                seconds: 60.0
            })
        );
        assert_eq!(c.plan(60.0, false).unwrap().choice(), "30");
        let no_bulb = ShutterChoices::parse(["1/100", "1"]);
        assert_eq!(no_bulb.plan(60.0, true).unwrap().seconds(), 1.0);
        assert_eq!(ShutterChoices::parse(["Auto"]).plan(1.0, true), None);
    }
}
