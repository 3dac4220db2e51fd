//! The per-cycle path does not allocate (house rule), counted by the test binary's global
//! allocator: the law part alone allocates nothing; the whole cycle through in-process ports
//! allocates only what its two `Publisher::publish` calls do inside the runtime.

use handarm_llc_arm::{ArmCore, Config};
use handarm_model::HandArm;
use handarm_runtime::llc::LlcConfig;
use handarm_testkit::llc::assert_cycles_do_not_allocate;

use crate::plant::{Arm, goal, q0};

#[test]
fn arm_cycles_do_not_allocate() {
    let model = HandArm::load_shipped().unwrap();
    let config = Config::default();
    let core = ArmCore::new(&model, &config).unwrap();
    assert_cycles_do_not_allocate::<Arm, 6>(
        "armalloc",
        core,
        config.freshness(),
        q0(),
        goal(&model),
        |last| assert!(last.law.is_some(), "the law ran in the last cycle"),
    );
}
