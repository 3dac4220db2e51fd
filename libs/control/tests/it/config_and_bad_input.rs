//! The TOML configs of the MLC and LLCs (documented defaults, unknown fields refused,
//! ranges checked), and the laws' answers to bad input: an error, never a NaN command.

use handarm_control::ControlError;
use handarm_control::llc::{
    ArmLlc, ArmLlcConfig, ArmLlcInput, FingerLlc, FingerLlcConfig, FingerLlcInput,
};
use handarm_control::mlc::{Mlc, MlcConfig, MlcGains, MlcInput};
use handarm_control::pinv::{Damping, RegularizedPinv, Weight};
use handarm_control::pose::{GraspGeometry, PoseMethod};
use nalgebra::{Isometry3, Matrix6, SMatrix, SVector, Vector3, Vector6};

#[test]
fn mlc_config_from_toml() {
    let c: MlcConfig = toml::from_str("").unwrap();
    assert_eq!(c, MlcConfig::default());
    let c: MlcConfig = toml::from_str(
        r#"
        rotation_eps = 1e-5
        pose_method = "three_point"
        [gains]
        gamma_h = 2.0
        [feedforward]
        enabled = false
        arm_share = 0.7
        "#,
    )
    .unwrap();
    assert_eq!(c.gains.gamma_h, 2.0);
    assert_eq!(c.gains.gamma_a, MlcGains::default().gamma_a);
    assert_eq!(c.pose_method, PoseMethod::ThreePoint);
    assert!(!c.feedforward.enabled);
    assert_eq!(c.feedforward.arm_share, Some(0.7));
    assert!(
        toml::from_str::<MlcConfig>("gamma_h = 1.0").is_err(),
        "unknown top-level field"
    );
    assert!(
        toml::from_str::<MlcConfig>("[gains]\ngama_h = 1.0").is_err(),
        "typo in gains"
    );
    let bad: MlcConfig = toml::from_str("[feedforward]\narm_share = 1.5").unwrap();
    assert!(matches!(
        bad.validate(),
        Err(ControlError::InvalidConfig {
            field: "feedforward.arm_share",
            ..
        })
    ));
    let bad: MlcConfig = toml::from_str("[gains]\ngamma_a = -1.0").unwrap();
    assert!(bad.validate().is_err());
}

#[test]
fn llc_configs_from_toml() {
    let a: ArmLlcConfig = toml::from_str("").unwrap();
    assert_eq!(a, ArmLlcConfig::default());
    let a: ArmLlcConfig = toml::from_str(
        r#"
        gamma = 8.0
        [damping]
        k_max = 4e-4
        s_max = 0.02
        [tool]
        translation = [0.0, 0.0, 0.1]
        rotation = [0.0, 0.0, 0.0, 1.0]
        "#,
    )
    .unwrap();
    assert_eq!(a.gamma, 8.0);
    assert_eq!(a.damping.k_max, 4e-4);
    assert_eq!(a.damping.k_min, Damping::default().k_min);
    assert_eq!(a.tool.translation, [0.0, 0.0, 0.1]);
    assert!(toml::from_str::<ArmLlcConfig>("[damping]\nkmax = 1.0").is_err());
    let f: FingerLlcConfig = toml::from_str("limit_gain = 0.1").unwrap();
    assert_eq!(f.limit_gain, 0.1);
    assert_eq!(f.gamma, FingerLlcConfig::default().gamma);
    assert!(toml::from_str::<FingerLlcConfig>("gain = 1.0").is_err());

    // ranges
    let bad = ArmLlcConfig {
        damping: Damping {
            k_max: 1e-6,
            k_min: 1e-3,
            s_max: 0.01,
        },
        ..ArmLlcConfig::default()
    };
    assert!(ArmLlc::new(bad, Vector6::repeat(1.0)).is_err());
    let mut bad = ArmLlcConfig::default();
    bad.tool.rotation = [0.0, 0.0, 0.5, 0.5];
    assert!(matches!(
        ArmLlc::new(bad, Vector6::repeat(1.0)),
        Err(ControlError::InvalidConfig {
            field: "tool.rotation",
            ..
        })
    ));
    assert!(
        ArmLlc::new(
            ArmLlcConfig::default(),
            Vector6::new(1.0, 1.0, 0.0, 1.0, 1.0, 1.0)
        )
        .is_err()
    );
    let lo = SVector::<f64, 4>::repeat(0.0);
    assert!(
        FingerLlc::new(FingerLlcConfig::default(), lo, lo).is_err(),
        "q_min = q_max"
    );
}

#[test]
fn bad_input_is_an_error_not_a_nan() {
    // MLC
    let sigma = [
        Vector3::new(0.03, 0.015, 0.0),
        Vector3::new(0.03, -0.015, 0.0),
        Vector3::new(0.0, 0.0, 0.03),
    ];
    let mut mlc = Mlc::new(GraspGeometry::new(sigma).unwrap(), MlcConfig::default()).unwrap();
    let good = MlcInput {
        palm: Isometry3::identity(),
        tips: sigma,
        goal: Isometry3::identity(),
        goal_twist: Vector6::zeros(),
        gains: MlcGains::default(),
        dt: 0.01,
    };
    assert!(mlc.step(&good).is_ok());
    let before = mlc.palm_goal();
    let mut bad = good;
    bad.tips[1].y = f64::NAN;
    assert!(matches!(
        mlc.step(&bad),
        Err(ControlError::NonFinite { .. })
    ));
    let mut bad = good;
    bad.goal_twist[4] = f64::INFINITY;
    assert!(mlc.step(&bad).is_err());
    let mut bad = good;
    bad.palm.rotation =
        nalgebra::Unit::new_unchecked(nalgebra::Quaternion::new(0.5, 0.0, 0.0, 0.0));
    assert!(matches!(
        mlc.step(&bad),
        Err(ControlError::NotUnitQuaternion {
            what: "palm pose",
            ..
        })
    ));
    let mut bad = good;
    bad.dt = 0.0;
    assert!(mlc.step(&bad).is_err());
    let mut bad = good;
    bad.tips = [Vector3::zeros(), Vector3::x() * 0.01, Vector3::x() * 0.02];
    assert!(matches!(
        mlc.step(&bad),
        Err(ControlError::DegenerateFingertips { .. })
    ));
    assert_eq!(
        mlc.palm_goal(),
        before,
        "a refused step leaves p' untouched"
    );

    // LLC arm
    let llc = ArmLlc::new(ArmLlcConfig::default(), Vector6::repeat(2.0)).unwrap();
    let mut j = Matrix6::identity();
    j[(2, 3)] = f64::NAN;
    let input = ArmLlcInput {
        flange: Isometry3::identity(),
        jacobian: j,
        goal: Isometry3::identity(),
        goal_twist: Vector6::zeros(),
    };
    assert!(matches!(
        llc.step(&input),
        Err(ControlError::NonFinite { what: "Jacobian" })
    ));

    // LLC finger
    let f = FingerLlc::new(
        FingerLlcConfig::default(),
        SVector::<f64, 4>::repeat(-1.0),
        SVector::<f64, 4>::repeat(1.0),
    )
    .unwrap();
    let fin = FingerLlcInput {
        q: SVector::<f64, 4>::new(0.0, f64::NAN, 0.0, 0.0),
        jacobian: SMatrix::<f64, 3, 4>::identity(),
        tip: Vector3::zeros(),
        tip_ref: Vector3::zeros(),
        tip_vel_ref: Vector3::zeros(),
    };
    assert!(f.step(&fin).is_err());

    // pinv and weights
    assert!(
        RegularizedPinv::new(
            &SMatrix::<f64, 3, 4>::repeat(f64::NAN),
            &Damping::default(),
            None
        )
        .is_err()
    );
    assert!(Weight::<4>::diagonal(&SVector::<f64, 4>::new(1.0, 0.0, 1.0, 1.0)).is_err());
    assert!(
        Weight::<2>::new(&SMatrix::<f64, 2, 2>::new(1.0, 2.0, 2.0, 1.0)).is_err(),
        "indefinite"
    );
}
