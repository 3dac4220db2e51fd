//! Regularized pseudoinverse (4.43)-(4.52): equals Moore-Penrose (and the weighted (4.42))
//! away from singularities, stays bounded near them, and keeps |q_dot| bounded as the
//! PUMA 260 wrist passes q5 = 0.

use crate::common::config;
use handarm_control::pinv::{Damping, RegularizedPinv, Weight};
use nalgebra::{DMatrix, SMatrix, SVector, Vector6};
use proptest::prelude::*;

/// A random orthogonal R x R matrix (Q of a QR decomposition).
fn orthogonal<const R: usize>() -> impl Strategy<Value = SMatrix<f64, R, R>> {
    prop::collection::vec(-1.0..1.0f64, R * R)
        .prop_filter("singular draw", |v| {
            DMatrix::from_column_slice(R, R, v).determinant().abs() > 1e-3
        })
        .prop_map(|v| {
            let q = DMatrix::from_column_slice(R, R, &v).qr().q();
            SMatrix::<f64, R, R>::from_column_slice(q.as_slice())
        })
}

/// J = U diag(s) V^T (M x N, M <= N) with the singular values given.
fn compose<const M: usize, const N: usize>(
    u: &SMatrix<f64, M, M>,
    s: &[f64],
    v: &SMatrix<f64, N, N>,
) -> SMatrix<f64, M, N> {
    let mut sm = SMatrix::<f64, M, N>::zeros();
    for (i, si) in s.iter().enumerate() {
        sm[(i, i)] = *si;
    }
    u * sm * v.transpose()
}

proptest! {
    #![proptest_config(config(256, 0x5eed_0004))]

    /// 6x6, every s_i >= s_M: the regularized inverse is the inverse (to k_min / s^2).
    #[test]
    fn square_equals_inverse(u in orthogonal::<6>(), v in orthogonal::<6>(),
                             s in prop::collection::vec(0.05..3.0f64, 6)) {
        let d = Damping::default();
        prop_assume!(s.iter().all(|x| *x >= d.s_max));
        let j = compose(&u, &s, &v);
        let p = RegularizedPinv::new(&j, &d, None).unwrap();
        let exact = j.try_inverse().unwrap();
        prop_assert!((p.pinv - exact).norm() <= 1e-6 * exact.norm(), "{}", (p.pinv - exact).norm());
        prop_assert_eq!(p.damped, 0);
    }

    /// 3x4 (a finger), s_i >= s_M: equals J^T (J J^T)^-1 (4.40), the Moore-Penrose inverse.
    #[test]
    fn wide_equals_moore_penrose(u in orthogonal::<3>(), v in orthogonal::<4>(),
                                 s in prop::collection::vec(0.01..0.2f64, 3)) {
        let d = Damping { k_max: 1e-4, k_min: 1e-14, s_max: 0.01 };
        let j = compose(&u, &s, &v);
        let p = RegularizedPinv::new(&j, &d, None).unwrap();
        let mp = j.transpose() * (j * j.transpose()).try_inverse().unwrap();
        prop_assert!((p.pinv - mp).norm() <= 1e-6 * mp.norm());
        // null-space projector: J P = 0, P^2 = P
        prop_assert!((j * p.null_projector).amax() < 1e-14);
        prop_assert!((p.null_projector * p.null_projector - p.null_projector).amax() < 1e-12);
    }

    /// Weighted (4.44), (4.52) without damping equals W^-1 J^T (J W^-1 J^T)^-1 (4.42);
    /// J q_dot = X_dot, and the weighted null-space projector keeps J P = 0.
    #[test]
    fn weighted_equals_4_42(u in orthogonal::<3>(), v in orthogonal::<4>(),
                            s in prop::collection::vec(0.05..1.0f64, 3),
                            a in prop::collection::vec(-1.0..1.0f64, 16),
                            x in prop::collection::vec(-1.0..1.0f64, 3)) {
        let j = compose(&u, &s, &v);
        let a = SMatrix::<f64, 4, 4>::from_column_slice(&a);
        let w = a * a.transpose() + SMatrix::<f64, 4, 4>::identity() * 0.5;
        let wt = Weight::new(&w).unwrap();
        let p = RegularizedPinv::new(&j, &Damping::NONE, Some(&wt)).unwrap();
        let wi = w.try_inverse().unwrap();
        let expected = wi * j.transpose() * (j * wi * j.transpose()).try_inverse().unwrap();
        prop_assert!((p.pinv - expected).norm() <= 1e-8 * expected.norm());
        let x = SVector::<f64, 3>::from_column_slice(&x);
        prop_assert!((j * p.apply(&x) - x).norm() < 1e-10);
        prop_assert!((j * p.null_projector).amax() < 1e-10);
        // (4.37): no other solution has a smaller W-norm; perturb along the null space
        let q = p.apply(&x);
        let q2 = q + p.null_projector * SVector::<f64, 4>::new(0.3, -0.2, 0.1, 0.4);
        prop_assert!(q.dot(&(w * q)) <= q2.dot(&(w * q2)) + 1e-12);
    }

    /// Near and at singularities: |J* X| <= gain_bound |X| whatever the s_i (some zero).
    #[test]
    fn bounded_near_singularities(u in orthogonal::<6>(), v in orthogonal::<6>(),
                                  s in prop::collection::vec(0.0..0.1f64, 6), zero in 0usize..6,
                                  x in prop::collection::vec(-1.0..1.0f64, 6)) {
        let d = Damping::default();
        let mut s = s;
        s[zero] = 0.0;
        let j = compose(&u, &s, &v);
        let p = RegularizedPinv::new(&j, &d, None).unwrap();
        let x = Vector6::from_column_slice(&x);
        prop_assert!(p.apply(&x).norm() <= d.gain_bound() * x.norm() + 1e-12);
        prop_assert!(p.damped >= 1);
        prop_assert!(p.min_singular_value < 1e-12);
    }
}

/// The PUMA 260 wrist passes q5 = 0 (joints 4 and 6 aligned). The damped inverse keeps
/// |q_dot| under the bound and continuous; the undamped one blows up.
#[test]
fn puma_wrist_singularity_q5() {
    let arm = handarm_model::puma260();
    let d = Damping::default();
    let x_dot = Vector6::new(0.05, -0.02, 0.03, 0.2, -0.3, 0.1);
    let bound = d.gain_bound() * x_dot.norm();
    let q_at = |q5: f64| SVector::<f64, 6>::new(0.3, 0.8, -1.2, 0.5, q5, 0.2);

    let j0 = arm.jacobian(&q_at(0.0));
    let p0 = RegularizedPinv::new(&j0, &d, None).unwrap();
    assert!(
        p0.min_singular_value < 1e-9,
        "q5 = 0 must be singular: {}",
        p0.min_singular_value
    );

    let mut prev: Option<SVector<f64, 6>> = None;
    let mut max_norm: f64 = 0.0;
    let mut max_undamped: f64 = 0.0;
    for k in -3000..=3000 {
        let q5 = k as f64 * 1e-4;
        let j = arm.jacobian(&q_at(q5));
        let qd = RegularizedPinv::new(&j, &d, None).unwrap().apply(&x_dot);
        assert!(
            qd.norm() <= bound,
            "q5 = {q5}: |q_dot| = {} > {bound}",
            qd.norm()
        );
        max_norm = max_norm.max(qd.norm());
        if let Some(p) = prev {
            // 1e-4 rad apart in q5: no jump through the singularity
            assert!((qd - p).norm() < 0.05 * bound, "jump at q5 = {q5}");
        }
        prev = Some(qd);
        if k != 0 {
            let und = RegularizedPinv::new(&j, &Damping::NONE, None)
                .unwrap()
                .apply(&x_dot);
            max_undamped = max_undamped.max(und.norm());
        }
    }
    eprintln!("|q_dot| damped max {max_norm:.3}, bound {bound:.3}, undamped max {max_undamped:.1}");
    assert!(
        max_undamped > 50.0 * max_norm,
        "undamped {max_undamped} vs damped {max_norm}"
    );
}
