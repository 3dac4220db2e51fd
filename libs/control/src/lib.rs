//! The control laws of the thesis as pure functions.
