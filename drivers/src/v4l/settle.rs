//! When a new exposure is in effect. UVC frames carry no exposure, and cameras keep delivering
//! frames exposed with the old value for a few frames after a change; so the driver watches
//! frame brightness: a frame counts once its level has moved from the old level toward the new
//! exposure and the next frame agrees with it (a frame half-exposed across the change does
//! not). Where brightness cannot tell (no reference frame, a small change, a saturated or black
//! scene, a gain change) a configured number of frames is discarded instead. Always bounded.

/// How frames after a change are judged.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SettlePolicy {
    /// Frames always discarded after a change.
    pub min_frames: u32,
    /// Frames discarded when brightness cannot tell.
    pub fallback_frames: u32,
    /// Give up after this many frames.
    pub max_frames: u32,
    /// Relative level difference two frames of one exposure stay within.
    pub tolerance: f64,
}

/// What to do with the frame just judged.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    Discard,
    /// This frame is at the new exposure.
    AcceptThis,
    /// The frame before this one is at the new exposure (this one confirmed it).
    AcceptPrevious,
    /// `max_frames` went by without the change showing.
    GiveUp,
}

/// Strongest response curve assumed between exposure and level (8-bit frames are gamma
/// encoded; level ratio ≥ exposure ratio^(1/GAMMA_MAX)).
const GAMMA_MAX: f64 = 2.5;

/// Judges the frames after one exposure change.
#[derive(Debug, Clone)]
pub struct Settler {
    policy: SettlePolicy,
    /// ln of the level before the change, when brightness can tell.
    reference: Option<f64>,
    /// ln of the exposure ratio new / old.
    log_ratio: f64,
    seen: u32,
    candidate: Option<f64>,
}

fn ln_level(level: f64) -> f64 {
    level.max(1e-4).ln()
}

impl Settler {
    /// After a change from the exposure of a frame at `reference_level` by `ratio` (new / old);
    /// `reference_level` is `None` where brightness cannot tell.
    pub fn new(policy: SettlePolicy, reference_level: Option<f64>, ratio: f64) -> Self {
        let log_ratio = ratio.ln();
        let tol = policy.tolerance.ln_1p();
        let detectable = reference_level.is_some_and(|r| {
            let saturated = r > 0.97 && log_ratio > 0.0;
            let black = r < 0.02 && log_ratio < 0.0;
            log_ratio.abs() / GAMMA_MAX >= 2.0 * tol && !saturated && !black
        });
        Self {
            policy,
            reference: reference_level.filter(|_| detectable).map(ln_level),
            log_ratio,
            seen: 0,
            candidate: None,
        }
    }

    /// Whether brightness decides (rather than the frame count).
    pub fn detects(&self) -> bool {
        self.reference.is_some()
    }

    /// Judge the next frame, of mean level `level`.
    pub fn judge(&mut self, level: f64) -> Verdict {
        self.seen += 1;
        let Some(reference) = self.reference else {
            return if self.seen > self.policy.fallback_frames.max(self.policy.min_frames) {
                Verdict::AcceptThis
            } else {
                Verdict::Discard
            };
        };
        let tol = self.policy.tolerance.ln_1p();
        let here = ln_level(level);
        if let Some(candidate) = self.candidate.take()
            && (here - candidate).abs() <= tol
        {
            return Verdict::AcceptPrevious;
        }
        let moved = (here - reference) * self.log_ratio.signum();
        if self.seen > self.policy.min_frames && moved >= self.log_ratio.abs() / GAMMA_MAX / 2.0 {
            self.candidate = Some(here);
        }
        if self.seen >= self.policy.max_frames {
            Verdict::GiveUp
        } else {
            Verdict::Discard
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const POLICY: SettlePolicy = SettlePolicy {
        min_frames: 0,
        fallback_frames: 3,
        max_frames: 10,
        tolerance: 0.1,
    };

    fn run(settler: &mut Settler, levels: &[f64]) -> Option<(usize, Verdict)> {
        levels
            .iter()
            .enumerate()
            .map(|(i, &l)| (i, settler.judge(l)))
            .find(|(_, v)| *v != Verdict::Discard)
    }

    #[test]
    fn stale_frames_then_the_new_level_is_confirmed_by_the_next() {
        let mut s = Settler::new(POLICY, Some(0.4), 0.3);
        assert!(s.detects());
        // Three stale frames, one half-exposed frame, then the new level.
        let levels = [0.4, 0.41, 0.39, 0.25, 0.12, 0.121, 0.12];
        assert_eq!(run(&mut s, &levels), Some((5, Verdict::AcceptPrevious)));
    }

    #[test]
    fn a_gamma_encoded_camera_still_counts() {
        // Level ratio 0.3^(1/2.2) = 0.58 for exposure ratio 0.3.
        let mut s = Settler::new(POLICY, Some(0.5), 0.3);
        assert_eq!(
            run(&mut s, &[0.5, 0.29, 0.29]),
            Some((2, Verdict::AcceptPrevious))
        );
    }

    #[test]
    fn undetectable_changes_fall_back_to_the_frame_count() {
        for (reference, ratio) in [
            (None, 0.3),
            (Some(0.4), 1.1),
            (Some(0.99), 2.0),
            (Some(0.01), 0.5),
        ] {
            let mut s = Settler::new(POLICY, reference, ratio);
            assert!(!s.detects(), "{reference:?} {ratio}");
            assert_eq!(run(&mut s, &[0.4; 6]), Some((3, Verdict::AcceptThis)));
        }
    }

    #[test]
    fn no_change_in_sight_gives_up_at_the_bound() {
        let mut s = Settler::new(POLICY, Some(0.4), 4.0);
        assert_eq!(run(&mut s, &[0.4; 20]), Some((9, Verdict::GiveUp)));
    }
}
