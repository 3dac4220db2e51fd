//! The system tests, linked as one test binary: each module starts the launcher with a
//! launch file and judges the whole process set (`layout` only checks that every test file
//! of the workspace is compiled). A new test file goes here as a module.

mod bad_input;
mod browser;
mod faults;
mod foxglove;
mod fused;
mod hw_finger;
mod hw_finger_no_joint_sensors;
mod hw_finger_stop;
mod layout;
mod live;
mod object_goal;
mod python;
mod recording;
mod replay;
mod robustness;
mod thesis_task;
mod truth;
mod two_host;
mod two_host_launch;
