//! The object's motion in the coordinated phases: the thesis' ramp error on the
//! constant-velocity parts (Section 5.1, Figs. 5.2-5.5) and how hand and arm divide the
//! motion between them (Fig. 5.10, (4.32)).
//!
//! Ramp error: while the object reference moves at a constant twist (v, w), the thesis' law
//! (no feed-forward of q_a_dot) settles at e = -(v, w) / (gamma_A + gamma_H), since
//! q_b = -(gamma_A + gamma_H) e (4.32) must match the reference's velocity; feed-forward
//! removes it. Per coordinated phase: the constant-velocity part as the reference shows it
//! (the longest run of reference speeds within 0.1 % of the phase's largest), the analytic
//! |v| / gamma and |w| / gamma, and the MLC's |d| and |rho| (`/task/state`) averaged over
//! the last half of that part.
//!
//! Shares: with 0T_b = 0T_p pT_b, the object's motion from the start of a phase splits
//! exactly into the part the palm carries (pT_b held at its start) and the in-hand part:
//! - rotation: R_b R_b0^T = (R_p dR_pb R_p^T) (R_p R_p0^T), dR_pb = R_pb R_pb0^T;
//! - translation: x_b - x_b0 = (x_p + R_p r_pb0 - x_b0) + R_p (r_pb - r_pb0),
//!
//! each projected on the commanded axis or direction (the reference's displacement over
//! the phase). The palm is `/arm/palm_state`; the object the simulator's true pose
//! (`/sim/truth`), else the MLC's estimate. The hand's expected part is the motion weighted
//! by gamma_H / (gamma_A + gamma_H) at each sample, the share the gains give it (4.32).

use nalgebra::{UnitQuaternion, Vector3};

use crate::analysis::{self, Phase};
use crate::data::{PoseSample, Run, Series};

/// A reference speed belongs to the constant part within this fraction of the largest.
const CONSTANT_FRACTION: f64 = 0.999;
/// Shortest constant-velocity part reported, s.
const MIN_CONSTANT_S: f64 = 0.1;
/// Slowest reference that counts as moving: m/s and rad/s.
const MIN_SPEED_MPS: f64 = 1e-5;
const MIN_SPEED_RADPS: f64 = 1e-4;
/// Smallest commanded displacement whose split is reported: m and rad.
const MIN_TRANSLATION_M: f64 = 1e-4;
const MIN_ROTATION_RAD: f64 = 1e-3;

/// A coordinated phase's constant-velocity part and its tracking error.
#[derive(Debug, Clone, PartialEq)]
pub struct RampSegment {
    /// Phase name.
    pub phase: String,
    /// Constant-velocity part, s.
    pub cv_start_s: f64,
    /// End of it, s.
    pub cv_end_s: f64,
    /// Reference speed |v| there (the median over the part), m/s.
    pub speed_mps: f64,
    /// Reference angular speed |w| there, rad/s.
    pub speed_radps: f64,
    /// gamma_A + gamma_H, mean over the steady window (the last half of the part), 1/s.
    pub gamma: f64,
    /// Mean MLC |d| over the steady window, m.
    pub steady_pos_m: f64,
    /// Mean MLC |rho| over the steady window, rad.
    pub steady_rot_rad: f64,
    /// Feed-forward of q_a_dot, from the summary's segment of the same phase.
    pub feed_forward: Option<bool>,
}

impl RampSegment {
    /// The thesis' ramp error |v| / gamma, m.
    pub fn ramp_pos_m(&self) -> f64 {
        ratio(self.speed_mps, self.gamma)
    }
    /// The thesis' ramp error |w| / gamma, rad.
    pub fn ramp_rot_rad(&self) -> f64 {
        ratio(self.speed_radps, self.gamma)
    }
    /// The start of the steady window (the last half of the constant part), s.
    pub fn steady_start_s(&self) -> f64 {
        0.5 * (self.cv_start_s + self.cv_end_s)
    }
}

fn ratio(a: f64, b: f64) -> f64 {
    if b > 0.0 { a / b } else { f64::NAN }
}

pub(crate) fn unit_q(p: &PoseSample) -> UnitQuaternion<f64> {
    let [x, y, z, w] = p.orientation;
    UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z))
}

/// Sample indices of `s` with times in [start, end).
fn in_phase<T>(s: &Series<T>, p: &Phase) -> std::ops::Range<usize> {
    let a = s.t.partition_point(|&t| t < p.start_s);
    let b = s.t.partition_point(|&t| t < p.end_s);
    a..b.max(a)
}

/// The reference's speeds between two `/task/state` samples.
struct Interval {
    /// Start, s.
    t0: f64,
    /// End, s.
    t1: f64,
    /// |v|, m/s.
    v: f64,
    /// |w|, rad/s.
    w: f64,
}

/// gamma_A + gamma_H of a `/task/state` sample (its `gains` are (gamma_H, gamma_A)).
fn gamma_sum(g: [f64; 2]) -> f64 {
    g[0] + g[1]
}

/// gamma_H / (gamma_A + gamma_H) of a `/task/state` sample, 0 without gains.
pub fn hand_gain_share(g: [f64; 2]) -> f64 {
    let s = gamma_sum(g);
    if s > 0.0 { g[0] / s } else { 0.0 }
}

/// The constant-velocity part and the steady error of every coordinated phase that has one.
pub fn ramp_segments(run: &Run, phases: &[Phase]) -> Vec<RampSegment> {
    let task = &run.task;
    let summary = analysis::summary_json(run);
    let mut out = Vec::new();
    for p in phases.iter().filter(|p| analysis::is_coordinated(p.kind)) {
        let r = in_phase(task, p);
        if r.len() < 3 {
            continue;
        }
        // Reference speeds over each sample interval.
        let mut iv: Vec<Interval> = Vec::new();
        for k in r.start..r.end - 1 {
            let dt = task.t[k + 1] - task.t[k];
            if dt <= 0.0 {
                continue;
            }
            let (a, b) = (&task.v[k].object_ref, &task.v[k + 1].object_ref);
            let dx = Vector3::from(b.position) - Vector3::from(a.position);
            let dr = unit_q(b) * unit_q(a).inverse();
            iv.push(Interval {
                t0: task.t[k],
                t1: task.t[k + 1],
                v: dx.norm() / dt,
                w: dr.angle() / dt,
            });
        }
        let v_max = iv.iter().map(|x| x.v).fold(0.0, f64::max);
        let w_max = iv.iter().map(|x| x.w).fold(0.0, f64::max);
        // The path's speed, from its translation if it has one (both scale with ds/dt).
        let fraction = |x: &Interval| {
            if v_max >= MIN_SPEED_MPS {
                x.v / v_max
            } else {
                x.w / w_max
            }
        };
        if v_max < MIN_SPEED_MPS && w_max < MIN_SPEED_RADPS {
            continue;
        }
        // The longest run of intervals at the top speed.
        let (mut best, mut cur) = ((0usize, 0usize), None::<usize>);
        for (n, x) in iv.iter().enumerate() {
            if fraction(x) >= CONSTANT_FRACTION {
                let a = *cur.get_or_insert(n);
                if n + 1 - a > best.1 - best.0 {
                    best = (a, n + 1);
                }
            } else {
                cur = None;
            }
        }
        if best.1 <= best.0 {
            continue;
        }
        let part = &iv[best.0..best.1];
        let (cv_start_s, cv_end_s) = (part[0].t0, part[part.len() - 1].t1);
        if cv_end_s - cv_start_s < MIN_CONSTANT_S {
            continue;
        }
        let median = |f: fn(&Interval) -> f64| {
            let mut v: Vec<f64> = part.iter().map(f).collect();
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        let (speed_mps, speed_radps) = (median(|x| x.v), median(|x| x.w));
        let steady_from = 0.5 * (cv_start_s + cv_end_s);
        let (mut pos, mut rot, mut gam, mut m) = (0.0, 0.0, 0.0, 0usize);
        for k in r.clone() {
            let t = task.t[k];
            if t >= steady_from && t <= cv_end_s {
                let e = &task.v[k].error;
                pos += Vector3::new(e[0], e[1], e[2]).norm();
                rot += Vector3::new(e[3], e[4], e[5]).norm();
                gam += gamma_sum(task.v[k].gains);
                m += 1;
            }
        }
        if m == 0 {
            continue;
        }
        let m = m as f64;
        let feed_forward = summary.as_ref().and_then(|s| {
            s["task"]["segments"]
                .as_array()?
                .iter()
                .find(|g| g["phase"].as_str() == Some(p.name.as_str()))?["feed_forward"]
                .as_bool()
        });
        out.push(RampSegment {
            phase: p.name.clone(),
            cv_start_s,
            cv_end_s,
            speed_mps,
            speed_radps,
            gamma: gam / m,
            steady_pos_m: pos / m,
            steady_rot_rad: rot / m,
            feed_forward,
        });
    }
    out
}

/// One kind of motion (rotation about the commanded axis, or translation along the
/// commanded direction) of a phase, split into the palm's and the hand's parts.
#[derive(Debug, Clone, PartialEq)]
pub struct Split {
    /// The reference's displacement over the phase: rad or m.
    pub commanded: f64,
    /// The object's displacement from the phase start, at its end: rad or m.
    pub total: f64,
    /// The part the palm carried (pT_b held).
    pub palm: f64,
    /// The in-hand part (pT_b's change).
    pub hand: f64,
    /// The hand's part if it took gamma_H / (gamma_A + gamma_H) of each step of the motion.
    pub expected_hand: f64,
    /// Per palm sample: (t, total, palm, hand, expected hand).
    pub series: Vec<(f64, f64, f64, f64, f64)>,
}

impl Split {
    /// The hand's share of the object's motion, hand / total.
    pub fn hand_share(&self) -> f64 {
        ratio(self.hand, self.total)
    }
    /// The share the gains give the hand over this motion, expected hand / total.
    pub fn gain_share(&self) -> f64 {
        ratio(self.expected_hand, self.total)
    }
}

/// How one coordinated phase's motion was divided.
#[derive(Debug, Clone, PartialEq)]
pub struct ShareSegment {
    /// Phase name.
    pub phase: String,
    /// Rotation about the commanded axis, rad (None: the reference does not rotate).
    pub rotation: Option<Split>,
    /// Translation along the commanded direction, m (None: the reference does not move).
    pub translation: Option<Split>,
}

/// Where the object poses of [`shares`] come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ObjectSource {
    /// `/sim/truth`.
    Truth,
    /// `/task/state`'s estimate from the fingertips.
    Estimate,
}

impl ObjectSource {
    /// In words, for captions.
    pub fn describe(self) -> &'static str {
        match self {
            Self::Truth => "the true object pose (/sim/truth)",
            Self::Estimate => "the MLC's object estimate (/task/state)",
        }
    }
}

/// The object pose at or before `t` (zero-order hold).
fn object_at(run: &Run, src: ObjectSource, t: f64) -> Option<PoseSample> {
    match src {
        ObjectSource::Truth => run.truth.index_at(t).map(|k| run.truth.v[k].object_pose),
        ObjectSource::Estimate => run.task.index_at(t).map(|k| run.task.v[k].object_est),
    }
}

/// The object pose source [`shares`] uses: the truth when the recording has it.
pub fn object_source(run: &Run) -> ObjectSource {
    if run.truth.is_empty() {
        ObjectSource::Estimate
    } else {
        ObjectSource::Truth
    }
}

/// The palm's and the hand's parts of the object's motion in every coordinated phase
/// (empty without `/arm/palm_state`).
pub fn shares(run: &Run, phases: &[Phase]) -> Vec<ShareSegment> {
    let src = object_source(run);
    let mut out = Vec::new();
    for p in phases.iter().filter(|p| analysis::is_coordinated(p.kind)) {
        let tr = in_phase(&run.task, p);
        let pr = in_phase(&run.palm, p);
        if tr.len() < 2 || pr.len() < 2 {
            continue;
        }
        let (ref0, ref1) = (
            &run.task.v[tr.start].object_ref,
            &run.task.v[tr.end - 1].object_ref,
        );
        let axis = (unit_q(ref1) * unit_q(ref0).inverse()).scaled_axis();
        let dir = Vector3::from(ref1.position) - Vector3::from(ref0.position);
        let samples: Vec<(f64, PoseSample, PoseSample, f64)> = pr
            .filter_map(|k| {
                let t = run.palm.t[k];
                let o = object_at(run, src, t)?;
                let share = run
                    .task
                    .index_at(t)
                    .map_or(0.0, |j| hand_gain_share(run.task.v[j].gains));
                Some((t, run.palm.v[k].pose, o, share))
            })
            .collect();
        if samples.len() < 2 {
            continue;
        }
        let (_, p0, o0, _) = samples[0];
        let (rp0, rb0) = (unit_q(&p0), unit_q(&o0));
        let (xp0, xb0) = (Vector3::from(p0.position), Vector3::from(o0.position));
        let rpb0 = rp0.inverse() * rb0;
        let r_pb0 = rp0.inverse() * (xb0 - xp0);

        let split = |commanded: f64, f: &dyn Fn(&PoseSample, &PoseSample) -> (f64, f64, f64)| {
            let mut series = Vec::with_capacity(samples.len());
            let (mut expected, mut prev) = (0.0, 0.0);
            for (t, palm, obj, share) in &samples {
                let (total, by_palm, by_hand) = f(palm, obj);
                expected += share * (total - prev);
                prev = total;
                series.push((*t, total, by_palm, by_hand, expected));
            }
            let &(_, total, palm, hand, expected_hand) = series.last()?;
            Some(Split {
                commanded,
                total,
                palm,
                hand,
                expected_hand,
                series,
            })
        };

        let rotation = (axis.norm() >= MIN_ROTATION_RAD)
            .then(|| {
                let u = axis.normalize();
                split(axis.norm(), &|palm, obj| {
                    let (rp, rb) = (unit_q(palm), unit_q(obj));
                    let total = (rb * rb0.inverse()).scaled_axis().dot(&u);
                    let by_palm = (rp * rp0.inverse()).scaled_axis().dot(&u);
                    let d_in_palm = rp.inverse() * rb * rpb0.inverse();
                    let by_hand = (rp * d_in_palm * rp.inverse()).scaled_axis().dot(&u);
                    (total, by_palm, by_hand)
                })
            })
            .flatten();
        let translation = (dir.norm() >= MIN_TRANSLATION_M)
            .then(|| {
                let c = dir.normalize();
                split(dir.norm(), &|palm, obj| {
                    let rp = unit_q(palm);
                    let (xp, xb) = (Vector3::from(palm.position), Vector3::from(obj.position));
                    let total = (xb - xb0).dot(&c);
                    let by_palm = (xp + rp * r_pb0 - xb0).dot(&c);
                    let r_pb = rp.inverse() * (xb - xp);
                    let by_hand = (rp * (r_pb - r_pb0)).dot(&c);
                    (total, by_palm, by_hand)
                })
            })
            .flatten();
        if rotation.is_some() || translation.is_some() {
            out.push(ShareSegment {
                phase: p.name.clone(),
                rotation,
                translation,
            });
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_gain_share_is_gamma_h_over_the_sum() {
        assert_eq!(hand_gain_share([1.0, 3.0]), 0.25);
        assert_eq!(hand_gain_share([0.0, 0.0]), 0.0);
    }
}
