//! `M + dt D = L^T L` of the hand-arm tree and its solve, the finger rows in lanes
//! ([`HandFactor`]): Featherstone's branch-induced sparse factorization of
//! `dynamics::TreeFactor`, in the same packed row order. The CRBA writes `M` straight into
//! this storage (`HandTree::assemble_factor_dispatch`), so the plant's step factors without
//! a packed copy in between.

use super::{ARM, HandTree, LEVELS, ROW, idx};
use crate::PlantError;
use crate::dynamics::TreeFactor;
use crate::lanes::{F64x4, LANES, lane_dispatch};

/// `M = L^T L` of the hand-arm tree (Featherstone's branch-induced sparse factorization,
/// as `dynamics::TreeFactor`, in the same packed row order), the finger rows in lanes.
/// Eliminating a finger row updates its finger's rows above it and the arm rows; the four
/// fingers' arm updates are summed over the lanes, then the arm block is factored in
/// scalars.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct HandFactor {
    /// finger rows by level: `[L_kk, L_k,level j-1, ..., L_k,level 0, L_k,arm 5, ..., L_k,arm 0]`
    pub(super) fingers: [[F64x4; ROW]; LEVELS],
    /// arm rows: `[L_ii, L_i,i-1, ..., L_i,0]`
    pub(super) arm: [[f64; ARM]; ARM],
}

impl HandTree {
    lane_dispatch! {
        /// Factorizes the packed `m` of a [`TreeFactor`] (left as it is) into `self.factor`.
        pub(super) fn factor_dispatch / factor_wide / factor_lanes(
            &mut self,
            m: &TreeFactor,
        ) -> Result<(), PlantError> {
            let hf = &mut self.factor;
            for j in 0..LEVELS {
                for f in 0..LANES {
                    for (t, v) in m.row(idx(f, j)).iter().enumerate() {
                        hf.fingers[j][t].0[f] = *v;
                    }
                }
            }
            for i in 0..ARM {
                hf.arm[i][..=i].copy_from_slice(m.row(i));
            }
            self.factor_in_place_lanes()
        }
    }

    lane_dispatch! {
        /// Solves `M x = b` in place with the last factorization.
        pub(super) fn solve_dispatch / solve_wide / solve_lanes(&self, b: &mut [f64]) {
            let hf = &self.factor;
            // L^T y = b, from the leaves up
            let mut bf = [F64x4::default(); LEVELS];
            for (j, x) in bf.iter_mut().enumerate() {
                *x = F64x4::from_fn(|f| b[idx(f, j)]);
            }
            let mut ba = [0.0; ARM];
            ba.copy_from_slice(&b[..ARM]);
            let mut acc = [F64x4::default(); ARM];
            forward::<3>(hf, &mut bf, &mut acc);
            forward::<2>(hf, &mut bf, &mut acc);
            forward::<1>(hf, &mut bf, &mut acc);
            forward::<0>(hf, &mut bf, &mut acc);
            for a in 0..ARM {
                ba[a] -= acc[a].sum();
            }
            for i in (0..ARM).rev() {
                let r = &hf.arm[i];
                ba[i] /= r[0];
                for t in 1..=i {
                    ba[i - t] -= r[t] * ba[i];
                }
            }
            // L x = y, from the root down
            for i in 0..ARM {
                let r = &hf.arm[i];
                let mut x = ba[i];
                for t in 1..=i {
                    x -= r[t] * ba[i - t];
                }
                ba[i] = x / r[0];
            }
            back::<0>(hf, &mut bf, &ba);
            back::<1>(hf, &mut bf, &ba);
            back::<2>(hf, &mut bf, &ba);
            back::<3>(hf, &mut bf, &ba);
            b[..ARM].copy_from_slice(&ba);
            for (j, x) in bf.iter().enumerate() {
                for f in 0..LANES {
                    b[idx(f, j)] = x.0[f];
                }
            }
        }
    }

    lane_dispatch! {
        /// `M(q) + diag(extra)` at the cached poses by CRBA and factorized, without a packed
        /// copy in between.
        pub(super) fn assemble_factor_dispatch / assemble_factor_wide / assemble_factor_lanes(
            &mut self,
            extra: &[f64],
        ) -> Result<(), PlantError> {
            self.crba_lanes();
            let hf = &mut self.factor;
            for i in 0..ARM {
                hf.arm[i][0] += extra[i];
            }
            for j in 0..LEVELS {
                hf.fingers[j][0] = hf.fingers[j][0] + F64x4::from_fn(|f| extra[idx(f, j)]);
            }
            self.factor_in_place_lanes()
        }
    }

    /// Factorizes `self.factor` in place.
    #[inline(always)]
    fn factor_in_place_lanes(&mut self) -> Result<(), PlantError> {
        let hf = &mut self.factor;
        // finger rows, tip level first; their updates of the arm rows summed in `delta`
        // (one function per level: constant trip counts, unrolled, no bounds checks)
        let mut delta = [[F64x4::default(); ARM]; ARM];
        eliminate::<3>(hf, &mut delta)?;
        eliminate::<2>(hf, &mut delta)?;
        eliminate::<1>(hf, &mut delta)?;
        eliminate::<0>(hf, &mut delta)?;
        for i in 0..ARM {
            for u in 0..=i {
                hf.arm[i][u] -= delta[i][u].sum();
            }
        }
        for k in (0..ARM).rev() {
            let piv = hf.arm[k][0];
            if piv.is_nan() || piv <= 0.0 {
                return Err(PlantError::NotPositiveDefinite {
                    joint: k,
                    pivot: piv,
                });
            }
            let d = piv.sqrt();
            let mut r = hf.arm[k];
            r[0] = d;
            for x in &mut r[1..=k] {
                *x /= d;
            }
            hf.arm[k] = r;
            for t in 1..=k {
                let row = &mut hf.arm[k - t];
                for u in 0..=k - t {
                    row[u] -= r[t] * r[t + u];
                }
            }
        }
        Ok(())
    }
}

/// Eliminates finger level `J` (all four fingers): `L_kk = sqrt(M_kk)`, the row divided by
/// it, then its outer product subtracted from the rows of its ancestors (the finger's
/// levels below in place, the arm's into `delta`).
#[inline(always)]
fn eliminate<const J: usize>(
    hf: &mut HandFactor,
    delta: &mut [[F64x4; ARM]; ARM],
) -> Result<(), PlantError> {
    let len = J + 1 + ARM;
    let (below, rest) = hf.fingers.split_at_mut(J);
    let r = &mut rest[0];
    let piv = r[0];
    for f in 0..LANES {
        if piv.0[f].is_nan() || piv.0[f] <= 0.0 {
            return Err(PlantError::NotPositiveDefinite {
                joint: idx(f, J),
                pivot: piv.0[f],
            });
        }
    }
    let d = F64x4::from_fn(|f| piv.0[f].sqrt());
    let inv = F64x4::splat(1.0) / d;
    r[0] = d;
    for t in 1..len {
        r[t] = r[t] * inv;
    }
    let r = &*r;
    for t in 1..=J {
        let row = &mut below[J - t];
        for u in 0..len - t {
            row[u] = row[u] - r[t] * r[t + u];
        }
    }
    for t in J + 1..len {
        let row = &mut delta[ARM - 1 - (t - J - 1)];
        for u in 0..len - t {
            row[u] = row[u] + r[t] * r[t + u];
        }
    }
    Ok(())
}

/// `L^T y = b` at finger level `J`: `y_k = b_k / L_kk`, then `b_j -= L_kj y_k` for its
/// ancestors (the arm's summed into `acc`).
#[inline(always)]
fn forward<const J: usize>(hf: &HandFactor, bf: &mut [F64x4; LEVELS], acc: &mut [F64x4; ARM]) {
    let r = &hf.fingers[J];
    let bj = bf[J] / r[0];
    bf[J] = bj;
    for t in 1..=J {
        bf[J - t] = bf[J - t] - r[t] * bj;
    }
    for u in 0..ARM {
        acc[ARM - 1 - u] = acc[ARM - 1 - u] + r[J + 1 + u] * bj;
    }
}

/// `L x = y` at finger level `J`, its ancestors (the arm's `ba`) already solved.
#[inline(always)]
fn back<const J: usize>(hf: &HandFactor, bf: &mut [F64x4; LEVELS], ba: &[f64; ARM]) {
    let r = &hf.fingers[J];
    let mut x = bf[J];
    for t in 1..=J {
        x = x - r[t] * bf[J - t];
    }
    for u in 0..ARM {
        x = x - r[J + 1 + u] * F64x4::splat(ba[ARM - 1 - u]);
    }
    bf[J] = x / r[0];
}
