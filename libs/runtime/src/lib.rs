//! iceoryx2 plumbing, executors, watchdogs for every handarm process.
