//! Whether the camera still shows what the motors do.
//!
//! Why: the laws trust each frame after a move. A feed that goes on
//! delivering one image (an endoscope processor's freeze button, a capture
//! card that repeats its last frame when the video signal drops) shows the
//! marker standing still whatever the motors do, and every law then drives
//! on blind: on the default plant, with the view frozen five steps into a
//! run, each of the five laws moved q1 and q2 by 21 and 42 motor radians,
//! to their limits, in 233-295 steps (2026-12-24). A live sensor never
//! delivers the same image twice (its noise changes every pixel), so the
//! same fingerprint after consecutive moves is a frozen feed.

/// Counts the moves after which the camera showed the image it showed
/// after the move before.
#[derive(Debug, Clone)]
pub struct FrozenFeed {
    limit: u32,
    last: Option<u64>,
    repeats: u32,
}

impl FrozenFeed {
    /// Trips after `limit` such moves in a row (`safety.frozen_camera_moves`).
    pub fn new(limit: u32) -> Self {
        Self {
            limit,
            last: None,
            repeats: 0,
        }
    }

    /// Forgets what was seen, at the start of a run.
    pub fn reset(&mut self) {
        self.last = None;
        self.repeats = 0;
    }

    /// The fingerprint of the first frame grabbed after a move
    /// ([`crate::hw::Frame::fingerprint`]); the reason to stop when the
    /// feed is frozen. A frame without a fingerprint (nothing to show)
    /// breaks the count: the marker-lost watchdog covers it.
    pub fn after_move(&mut self, fingerprint: Option<u64>) -> Option<String> {
        let same = fingerprint.is_some() && fingerprint == self.last;
        self.repeats = if same { self.repeats + 1 } else { 0 };
        self.last = fingerprint;
        (self.repeats >= self.limit).then(|| {
            format!(
                "camera frozen: the same image after {} moves in a row",
                self.repeats
            )
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_same_image_after_limit_moves_in_a_row_is_a_frozen_feed() {
        let mut feed = FrozenFeed::new(3);
        assert_eq!(feed.after_move(Some(1)), None);
        assert_eq!(feed.after_move(Some(2)), None);
        assert_eq!(feed.after_move(Some(2)), None);
        assert_eq!(feed.after_move(Some(2)), None);
        assert_eq!(
            feed.after_move(Some(2)).as_deref(),
            Some("camera frozen: the same image after 3 moves in a row")
        );
    }

    #[test]
    fn a_changing_image_a_missing_one_or_a_new_run_breaks_the_count() {
        let mut feed = FrozenFeed::new(2);
        for f in [Some(5), Some(5), Some(6), Some(6), None, Some(6), Some(6)] {
            assert_eq!(feed.after_move(f), None, "{f:?}");
        }
        feed.reset();
        assert_eq!(feed.after_move(Some(6)), None, "a new run starts afresh");
        assert_eq!(feed.after_move(Some(6)), None);
        assert!(feed.after_move(Some(6)).is_some());
    }
}
