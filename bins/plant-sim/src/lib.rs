//! The simulated hand-arm-object world (plant-sim).
