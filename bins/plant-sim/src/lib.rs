//! The simulated hand-arm-object world (plant-sim), as a pure, deterministic library.
//!
//! [`Plant::new`] builds the world from a robot description (`handarm_model::HandArm`) and a
//! [`Scene`]; [`Plant::step`] advances one fixed step (10 kHz by default), [`Plant::tick`]
//! and [`Plant::advance_to`] several, then sample the sensors; the readers
//! ([`Plant::arm_state`], [`Plant::finger_sensors`], [`Plant::truth`],
//! [`Plant::tendon_tensions`]) give what the process publishes. No I/O, no clock: the same
//! scene and inputs give the same trajectory, bit for bit.
//!
//! Modules: [`plant`] (the assembly and the step), [`dynamics`] (robot tree (2.14), sparse
//! factorization, integrator), [`hand_tree`] (mass matrix, bias and factorization of the
//! hand-arm tree, the four fingers in SIMD lanes: what the plant runs), [`fast_tree`] (the
//! same for any revolute tree, the reference it is tested against),
//! [`finger`] (motors and tendons, (4.60)-(4.65)), `lanes` (the four fingers' lane algebra
//! and the choice of its AVX2 or portable copy), [`servo`] (the PUMA velocity servo and its
//! joint speed limits), [`object`] (the rigid object (2.9) with its shape, box, cylinder or
//! sphere, one module each; the table and the solid support block it touches),
//! [`contact`] (fingertip contacts on any shape, (2.108)-(2.119)), [`scene`] (scene files), [`noise`] (seeded sensor noise), [`process`]
//! (the `plant-sim` process: command line, topics, both clock modes, watchdogs,
//! `plant-sim.json`, one module each).

// Index loops over joints, tendons and motors read like the equations they implement.
#![allow(clippy::needless_range_loop)]

pub mod contact;
pub mod dynamics;
mod error;
pub mod fast_tree;
pub mod finger;
pub mod hand_tree;
mod lanes;
pub mod noise;
pub mod object;
pub mod plant;
pub mod process;
pub mod scene;
pub mod servo;

pub use error::PlantError;
pub use plant::{
    ContactTruth, DOF, FingerSensors, Kinematics, Plant, PlantInputs, RobotParts, Truth,
};
pub use scene::Scene;
