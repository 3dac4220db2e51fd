//! The MLC's own watch over a loaded grasp, from what the hand measures: the fingertip
//! contact points of the LLCs (palm frame), cycle by cycle.
//!
//! - **Slip vibration.** A held object keeps the grasp fingertips still in the palm frame
//!   (the hand's share of the motion is slow and smooth); a fingertip sliding along the
//!   object sticks and slips, and its measured position shakes. The watch takes the second
//!   difference of each grasp fingertip over three cycles (m/s^2) and calls the grasp lost
//!   when it exceeds the threshold in `count` of the last `window` cycles of one finger. The
//!   threshold is the larger of a floor and `noise_factor` times the RMS of the same figure
//!   over the last cycles before the grasp loaded (fingers closed, hand still), so sensor
//!   noise raises it instead of tripping it.
//! - **Fingertip distances** (4.4): a mutual distance off its grasp value by more than a
//!   bound for `distance_cycles` cycles in a row: a fingertip lost its contact.
//!
//! Pure: time and inputs are passed in.

use std::collections::VecDeque;

use nalgebra::Vector3;
use serde::Deserialize;

use crate::task::GRASP_FINGERS;

/// The `[grasp_watch]` table of the task file.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GraspWatchConfig {
    /// least vibration threshold, m/s^2
    pub vibration_floor_mps2: f64,
    /// threshold as a multiple of the measured RMS before loading
    pub noise_factor: f64,
    /// cycles looked back
    pub window: usize,
    /// cycles over the threshold within the window that mean a slip
    pub count: usize,
    /// fingertip mutual-distance error bound, m
    pub distance_tol_m: f64,
    /// cycles in a row over the distance bound that mean a lost contact
    pub distance_cycles: usize,
}

impl Default for GraspWatchConfig {
    fn default() -> Self {
        Self {
            vibration_floor_mps2: 0.5,
            noise_factor: 8.0,
            window: 10,
            count: 5,
            distance_tol_m: 0.003,
            distance_cycles: 3,
        }
    }
}

impl GraspWatchConfig {
    /// Every field within its range: the error names the field, the value and the range.
    pub fn validate(&self) -> Result<(), String> {
        let range = |field: &str, v: f64, lo: f64, hi: f64, unit: &str| {
            if (lo..=hi).contains(&v) {
                Ok(())
            } else {
                Err(format!(
                    "grasp_watch.{field} = {v} {unit}: must be within [{lo}, {hi}] {unit}"
                ))
            }
        };
        range(
            "vibration_floor_mps2",
            self.vibration_floor_mps2,
            0.01,
            100.0,
            "m/s^2",
        )?;
        range("noise_factor", self.noise_factor, 1.0, 1000.0, "")?;
        range("window", self.window as f64, 1.0, 1000.0, "cycles")?;
        range(
            "count",
            self.count as f64,
            1.0,
            self.window as f64,
            "cycles",
        )?;
        range("distance_tol_m", self.distance_tol_m, 1e-4, 0.05, "m")?;
        range(
            "distance_cycles",
            self.distance_cycles as f64,
            1.0,
            1000.0,
            "cycles",
        )?;
        Ok(())
    }
}

/// How many cycles before loading the noise RMS is taken over.
const NOISE_CYCLES: usize = 20;

/// The watch: fed every cycle, armed while the grasp is loaded.
#[derive(Debug, Clone)]
pub struct GraspWatch {
    cfg: GraspWatchConfig,
    /// the last two (t, tips) samples
    prev: VecDeque<(f64, [Vector3<f64>; GRASP_FINGERS])>,
    /// squared accelerations of the recent unloaded cycles with the grasp closed
    noise: VecDeque<f64>,
    threshold: Option<f64>,
    over: [VecDeque<bool>; GRASP_FINGERS],
    distances: Option<[f64; 3]>,
    distance_run: usize,
}

/// The fingertip pairs (i, j), i < j, of the grasp.
const PAIRS: [(usize, usize); 3] = [(0, 1), (0, 2), (1, 2)];

impl GraspWatch {
    /// A watch with `cfg`.
    pub fn new(cfg: GraspWatchConfig) -> Self {
        Self {
            cfg,
            prev: VecDeque::with_capacity(3),
            noise: VecDeque::with_capacity(NOISE_CYCLES + 1),
            threshold: None,
            over: std::array::from_fn(|_| VecDeque::with_capacity(cfg.window + 1)),
            distances: None,
            distance_run: 0,
        }
    }

    /// The vibration threshold in force, m/s^2 (`None` before the grasp loaded).
    pub fn threshold(&self) -> Option<f64> {
        self.threshold
    }

    fn acceleration(&self, t: f64, tips: &[Vector3<f64>; GRASP_FINGERS]) -> Option<[f64; 3]> {
        let (t1, x1) = self.prev.back()?;
        let (t0, x0) = self.prev.front().filter(|_| self.prev.len() == 2)?;
        let (dt1, dt2) = (t1 - t0, t - t1);
        if dt1 <= 0.0 || dt2 <= 0.0 {
            return None;
        }
        Some(std::array::from_fn(|i| {
            (((tips[i] - x1[i]) / dt2 - (x1[i] - x0[i]) / dt1) / (0.5 * (dt1 + dt2))).norm()
        }))
    }

    /// Takes in the grasp fingertips at `t` (s; palm frame, m). `loaded`: the grasp carries
    /// the object (coordinated phases); `closed`: the grasp fingers are commanded closed.
    /// Returns why the grasp is lost, once it is.
    pub fn observe(
        &mut self,
        t: f64,
        tips: &[Vector3<f64>; GRASP_FINGERS],
        closed: bool,
        loaded: bool,
    ) -> Option<String> {
        let acc = self.acceleration(t, tips);
        if self.prev.len() == 2 {
            self.prev.pop_front();
        }
        self.prev.push_back((t, *tips));
        if !loaded {
            self.threshold = None;
            self.distances = None;
            self.distance_run = 0;
            for o in &mut self.over {
                o.clear();
            }
            if !closed {
                self.noise.clear();
            } else if let Some(a) = acc {
                self.noise
                    .push_back(a.iter().map(|x| x * x).sum::<f64>() / 3.0);
                if self.noise.len() > NOISE_CYCLES {
                    self.noise.pop_front();
                }
            }
            return None;
        }
        let threshold = *self.threshold.get_or_insert_with(|| {
            let n = self.noise.len().max(1) as f64;
            let rms = (self.noise.iter().sum::<f64>() / n).sqrt();
            self.cfg
                .vibration_floor_mps2
                .max(self.cfg.noise_factor * rms)
        });
        let d: [f64; 3] = PAIRS.map(|(i, j)| (tips[j] - tips[i]).norm());
        let d0 = *self.distances.get_or_insert(d);
        let worst = (0..3).map(|k| (d[k] - d0[k]).abs()).fold(0.0, f64::max);
        if worst > self.cfg.distance_tol_m {
            self.distance_run += 1;
        } else {
            self.distance_run = 0;
        }
        if self.distance_run >= self.cfg.distance_cycles {
            return Some(format!(
                "a fingertip distance is {:.1} mm off its grasp value for {} cycles (bound {:.1} mm)",
                worst * 1e3,
                self.distance_run,
                self.cfg.distance_tol_m * 1e3
            ));
        }
        let acc = acc?;
        for (i, o) in self.over.iter_mut().enumerate() {
            o.push_back(acc[i] > threshold);
            if o.len() > self.cfg.window {
                o.pop_front();
            }
            let n = o.iter().filter(|x| **x).count();
            if n >= self.cfg.count {
                return Some(format!(
                    "finger {i} slips: its fingertip shakes over {threshold:.2} m/s^2 in {n} of the last {} cycles",
                    o.len()
                ));
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tips(z: f64) -> [Vector3<f64>; GRASP_FINGERS] {
        [
            Vector3::new(-0.03, 0.0, z),
            Vector3::new(0.03, -0.0125, z),
            Vector3::new(0.03, 0.0125, z),
        ]
    }

    #[test]
    fn a_still_or_smoothly_moving_grasp_is_not_lost() {
        let mut w = GraspWatch::new(GraspWatchConfig::default());
        for k in 0..30 {
            assert!(
                w.observe(k as f64 * 0.01, &tips(0.065), true, false)
                    .is_none()
            );
        }
        for k in 30..300 {
            let t = k as f64 * 0.01;
            // a slow in-hand drift: 1 mm/s with a 0.2 m/s^2 wobble
            let z = 0.065 + 0.001 * t + 0.2 * (t * 3.0).sin() / 9.0 * 1e-2;
            assert_eq!(w.observe(t, &tips(z), true, true), None, "at {t}");
        }
        assert_eq!(w.threshold(), Some(0.5));
    }

    #[test]
    fn a_shaking_fingertip_is_a_slip_within_the_count() {
        let mut w = GraspWatch::new(GraspWatchConfig::default());
        for k in 0..25 {
            w.observe(k as f64 * 0.01, &tips(0.065), true, false);
        }
        let mut lost = None;
        for k in 25..60 {
            let t = k as f64 * 0.01;
            let mut x = tips(0.065);
            // stick-slip: +-0.1 mm from cycle to cycle on the thumb
            x[0].z += if k % 2 == 0 { 1e-4 } else { -1e-4 };
            if let Some(why) = w.observe(t, &x, true, true) {
                lost = Some((k, why));
                break;
            }
        }
        let (k, why) = lost.expect("the slip is seen");
        assert!(k - 25 <= 7, "seen after {} cycles", k - 25);
        assert!(why.starts_with("finger 0 slips"), "{why}");
    }

    #[test]
    fn noise_before_loading_raises_the_threshold() {
        let mut w = GraspWatch::new(GraspWatchConfig::default());
        for k in 0..25 {
            let mut x = tips(0.065);
            x[1].y += if k % 2 == 0 { 2e-5 } else { -2e-5 };
            w.observe(k as f64 * 0.01, &x, true, false);
        }
        w.observe(0.25, &tips(0.065), true, true);
        let th = w.threshold().unwrap();
        assert!(th > 0.5, "{th}");
    }

    #[test]
    fn a_lost_contact_shows_in_the_fingertip_distances() {
        let mut w = GraspWatch::new(GraspWatchConfig::default());
        for k in 0..5 {
            assert!(
                w.observe(k as f64 * 0.01, &tips(0.065), true, true)
                    .is_none()
            );
        }
        let mut x = tips(0.065);
        // the index finger closes in by 4 mm: the object left it
        x[1].x -= 0.004;
        let mut seen = None;
        for k in 5..12 {
            // a step is one large acceleration, not a sustained shake
            if let Some(why) = w.observe(k as f64 * 0.01, &x, true, true) {
                seen = Some((k, why));
                break;
            }
        }
        let (k, why) = seen.expect("seen");
        assert_eq!(k, 7, "three cycles in a row");
        assert!(why.contains("fingertip distance"), "{why}");
    }

    #[test]
    fn the_config_is_range_checked() {
        let mut c = GraspWatchConfig::default();
        assert!(c.validate().is_ok());
        c.count = 11;
        assert!(c.validate().unwrap_err().contains("grasp_watch.count = 11"));
        c.count = 5;
        c.vibration_floor_mps2 = f64::NAN;
        assert!(
            c.validate()
                .unwrap_err()
                .contains("vibration_floor_mps2 = NaN")
        );
    }
}
