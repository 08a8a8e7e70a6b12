//! Sliding windows of the temporal stages.
//!
//! Windows of `frames` frames start every `stride` frames; in every window but the first, the
//! first `frozen` frames keep the previous window's result (LEMO: 100 / 70 / 15). LEMO truncates
//! the windows near the end and leaves up to a window's worth of frames unfitted; here the last
//! window is shifted back to end on the last frame, and its frozen prefix grows by the shift, so
//! that it re-optimises exactly as many already-fitted frames as a regular window does.

use crate::config::WindowConfig;
use crate::error::{FitError, Result};

/// One window: frames `start..start + len`, of which the first `frozen` are held fixed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Window {
    pub start: usize,
    pub len: usize,
    pub frozen: usize,
}

impl Window {
    pub fn end(&self) -> usize {
        self.start + self.len
    }
}

/// The windows covering `num_frames` frames.
pub fn plan_windows(num_frames: usize, cfg: &WindowConfig) -> Result<Vec<Window>> {
    let min = crate::config::MIN_WINDOW_FRAMES;
    if num_frames < min {
        return Err(FitError::Config {
            field: "recording".into(),
            message: format!("{num_frames} frames: the temporal stages need at least {min}"),
        });
    }
    if num_frames <= cfg.frames {
        return Ok(vec![Window {
            start: 0,
            len: num_frames,
            frozen: 0,
        }]);
    }
    let mut out = vec![Window {
        start: 0,
        len: cfg.frames,
        frozen: 0,
    }];
    loop {
        let prev = *out.last().unwrap_or(&Window {
            start: 0,
            len: 0,
            frozen: 0,
        });
        let start = prev.start + cfg.stride;
        if start + cfg.frames < num_frames {
            out.push(Window {
                start,
                len: cfg.frames,
                frozen: cfg.frozen,
            });
            continue;
        }
        // the last window ends on the last frame; the frames re-optimised from the previous
        // window's overlap stay as many as in a regular window
        let last_start = num_frames - cfg.frames;
        let overlap = prev.end() - last_start;
        let free_overlap = cfg.frames - cfg.stride - cfg.frozen;
        out.push(Window {
            start: last_start,
            len: cfg.frames,
            frozen: overlap.saturating_sub(free_overlap),
        });
        break;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lemo() -> WindowConfig {
        WindowConfig {
            frames: 100,
            stride: 70,
            frozen: 15,
        }
    }

    #[test]
    fn every_frame_is_covered_once_freely() {
        for n in [10, 99, 100, 101, 170, 171, 240, 996, 1303] {
            let w = plan_windows(n, &lemo()).unwrap();
            assert_eq!(w[0].start, 0);
            assert_eq!(w.last().unwrap().end(), n, "n = {n}");
            // each frame is free in at least one window, and frozen frames were fitted before
            let mut fitted = vec![false; n];
            for win in &w {
                for (f, done) in fitted.iter().enumerate().skip(win.start).take(win.frozen) {
                    assert!(*done, "n = {n}: frame {f} frozen before being fitted");
                }
                fitted[win.start + win.frozen..win.end()].fill(true);
            }
            assert!(fitted.iter().all(|&x| x), "n = {n}");
        }
    }

    #[test]
    fn lemo_layout_and_shifted_tail() {
        let w = plan_windows(996, &lemo()).unwrap();
        assert_eq!(
            w[1],
            Window {
                start: 70,
                len: 100,
                frozen: 15
            }
        );
        assert_eq!(
            w[12],
            Window {
                start: 840,
                len: 100,
                frozen: 15
            }
        );
        // 910 + 100 > 996: the tail window is [896, 996) and freezes 15 + 14 frames
        assert_eq!(
            *w.last().unwrap(),
            Window {
                start: 896,
                len: 100,
                frozen: 29
            }
        );
        assert_eq!(w.len(), 14);
        assert!(plan_windows(9, &lemo()).is_err());
    }
}
