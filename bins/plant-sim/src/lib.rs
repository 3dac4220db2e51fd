//! The simulated hand-arm-object world (plant-sim), as a pure, deterministic library.
//!
//! Modules: [`dynamics`] (robot tree, (2.14), integrator), [`finger`] (motors and tendons,
//! (4.60)-(4.65)), [`servo`] (the PUMA velocity servo), [`object`] (the box, (2.9), table and
//! support), [`contact`] (fingertip contacts, (2.108)-(2.119)), [`scene`] (scene files),
//! [`noise`] (seeded sensor noise).

// Index loops over joints, tendons and motors read like the equations they implement.
#![allow(clippy::needless_range_loop)]

pub mod contact;
pub mod dynamics;
mod error;
pub mod fast_tree;
pub mod finger;
pub mod noise;
pub mod object;
pub mod plant;
pub mod scene;
pub mod servo;

pub use error::PlantError;
pub use plant::{
    ContactTruth, DOF, FingerSensors, Kinematics, Plant, PlantInputs, RobotParts, Truth,
};
pub use scene::Scene;
