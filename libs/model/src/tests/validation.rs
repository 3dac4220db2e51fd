//! Validation errors, each produced by a broken copy of a shipped file (filled in below).
