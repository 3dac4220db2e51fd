//! Wire message types and service names of handarm (no logic).
