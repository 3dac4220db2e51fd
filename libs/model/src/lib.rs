//! Robot descriptions, kinematics, dynamics and tendon maps.
