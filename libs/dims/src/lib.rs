//! The dimensions of the PUMA 260 + DIST-Hand and the index maps between them, in one place:
//! every crate (wire types, model, laws, plant, recorder, report) takes them from here, so
//! "four fingers" is written once. No dependencies, so the pure libraries can use it too.
//!
//! The whole-robot joint order (the dynamics tree, `sim/truth`, the recorder's `/tf`) is the
//! arm's joints `0..ARM_JOINTS`, then finger `f`'s joints at [`finger_joints`]`(f)`.
//!
//! # Examples
//!
//! ```
//! use handarm_dims::{ARM_JOINTS, TREE_DOF, finger_joints, tree_index};
//!
//! assert_eq!(TREE_DOF, 22);
//! assert_eq!(tree_index(2, 0), 14); // the middle finger's joint 1
//! assert_eq!(finger_joints(0), ARM_JOINTS..ARM_JOINTS + 4);
//! ```

use std::ops::Range;

/// Number of joints of the PUMA 260 arm.
pub const ARM_JOINTS: usize = 6;
/// Number of fingers of the DIST-Hand (0 thumb, 1 index, 2 middle, 3 ring).
pub const FINGERS: usize = 4;
/// Number of joints of one finger.
pub const FINGER_JOINTS: usize = 4;
/// Number of motors of one finger (motors 1-4 on tendons T1-T4, motor 5 on T5/T6).
pub const FINGER_MOTORS: usize = 5;
/// Number of tendons of one finger (T1-T4 in the n+1 arrangement, T5/T6 antagonists).
pub const FINGER_TENDONS: usize = 6;
/// Number of joints of the whole robot (the dynamics tree).
pub const TREE_DOF: usize = ARM_JOINTS + FINGERS * FINGER_JOINTS;

/// Index in the whole-robot joint order of finger `finger`'s joint `joint` (both from 0).
pub const fn tree_index(finger: usize, joint: usize) -> usize {
    ARM_JOINTS + FINGER_JOINTS * finger + joint
}

/// The whole-robot joint indices of finger `finger`.
pub const fn finger_joints(finger: usize) -> Range<usize> {
    tree_index(finger, 0)..tree_index(finger, FINGER_JOINTS)
}

/// The whole-robot joint indices of the arm.
pub const ARM: Range<usize> = 0..ARM_JOINTS;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fingers_follow_the_arm_without_gaps() {
        let mut next = ARM_JOINTS;
        for f in 0..FINGERS {
            assert_eq!(finger_joints(f).start, next);
            next = finger_joints(f).end;
        }
        assert_eq!(next, TREE_DOF);
        assert_eq!(ARM.end, ARM_JOINTS);
    }
}
