//! The per-cycle path does not allocate (house rule), counted by the test binary's global
//! allocator: the law part alone allocates nothing; the whole cycle through in-process ports
//! allocates only what its two `Publisher::publish` calls do inside the runtime.

use handarm_llc_finger::{Config, FingerCore};
use handarm_model::HandArm;
use handarm_runtime::llc::LlcConfig;
use handarm_testkit::llc::assert_cycles_do_not_allocate;

use crate::plant::{Finger, q0, reference};

/// The thumb.
const I: usize = 0;

#[test]
fn finger_cycles_do_not_allocate() {
    let model = HandArm::load_shipped().unwrap();
    let config = Config::default();
    let core = FingerCore::new(&model, I, &config).unwrap();
    assert_cycles_do_not_allocate::<Finger<I>, 4>(
        "fgralloc",
        core,
        config.freshness(),
        q0(),
        reference(&model, I),
        |last| assert!(last.law.is_some(), "the law ran in the last cycle"),
    );
}
