//! `handarm-sweep SWEEP.toml [--jobs N] [--out DIR] [--bin-dir DIR] [--dry-run]`: runs a
//! matrix of variations of any scene or task value through `handarm-launch`, several runs
//! at once, and maps where the task succeeds.
//!
//! Each run gets a folder `<out>/runs/<NNN-label>/` holding edited copies of the files it
//! changes (`scene.toml`, `task.toml`, ...), a copy of the base launch file whose
//! `[run.files]` are absolute paths (the originals, or the run's copies), the launcher's
//! output `launch.log` and everything the launcher leaves there (`summary.json`, the
//! process logs). A run is `handarm-launch <run>/launch.toml --no-record --quiet --run-dir
//! <run> --domain sw<pid>-<index> --bin-dir <bin dir>`.
//!
//! # The sweep file
//!
//! TOML, unknown fields refused, paths relative to the sweep file:
//!
//! ```toml
//! launch = "../launch/sim-lockstep.toml"   # the base launch file
//! expect = "ok_or_refused"                 # optional; the default for every run
//! set = { "scene.sim.seed" = 5 }           # optional; written in every run
//!
//! [[matrix]]                               # one cartesian product of axes
//! name = "friction-mass"
//!
//! [[matrix.axis]]                          # an axis of values
//! name = "mu"
//! values = [0.3, 0.6, 1.0]
//! set = ["scene.object.mu", "task.grasp.mu"]     # each value written to every target
//!
//! [[matrix.axis]]
//! name = "mass"
//! values = [0.05, 0.1, 0.2]
//! set = ["scene.object.mass", "task.object.mass"]
//!
//! [[matrix.expect]]                        # rules: the last one that matches wins
//! where = { mu = { min = 0.4 }, mass = { max = 0.2 } }
//! expect = "ok"
//!
//! [[matrix]]
//! name = "shapes"
//! set = { "scene.object.mu" = 0.6, "task.grasp.mu" = 0.6 }   # every run of this matrix
//! expect = "ok"
//!
//! [[matrix.axis]]                          # an axis of cases: several keys each
//! name = "object"
//!
//! [[matrix.axis.cases]]
//! label = "cube 4 cm"
//! set = { "scene.object.size" = [0.04, 0.04, 0.04], "task.object.size" = [0.04, 0.04, 0.04] }
//!
//! [[matrix.axis.cases]]
//! label = "cylinder r3 h8"
//! unset = ["scene.object.size", "task.object.size"]   # keys the case removes
//! [matrix.axis.cases.set]
//! "scene.object.shape" = "cylinder"
//! "scene.object.radius" = 0.03
//! "scene.object.height" = 0.08
//! "scene.object.position.2" = -0.04
//! ```
//!
//! - A **target** is `<file name>.<toml path>`: a name of the launch file's `[run.files]`
//!   (`scene`, `task`), then keys joined by `.`; a number walks into an array
//!   (`scene.object.size.0`). A value may be a number, a string, a boolean or an array.
//!   Every step of the path must exist in the file and an existing value keeps its kind;
//!   only the last key may be new to its (existing) table, for fields the base file leaves
//!   at their default (the launcher's `--check` preflight rejects fields its reader does not
//!   know). Errors name the sweep file, the axis, the target and the file.
//! - **Axes** have `name` and either `values` with `set` (a list of targets), or `cases`,
//!   each with a `label`, a `set` table of target = value and an optional `unset` list of
//!   targets the case removes (which must exist: a box's `size` for a cylinder); cases may
//!   also be written inline, `cases = [{ label = "...", set = { ... } }, ...]`. A
//!   matrix's runs are the cartesian product of its axes, the first axis varying slowest;
//!   the runs of all matrices are numbered from 1. Top-level `[[axis]]` tables (without `[[matrix]]`) make
//!   one matrix called `main`. No two axes (or an axis and a `set`), nor one value or case,
//!   may write the same key (or one inside another); different cases of one axis may; a
//!   matrix's `set` overrides the sweep's for the same target.
//! - **Expectations**: "ok", "refused", "ok_or_refused" (either) or "failed". `expect` (top
//!   level or in a matrix) is a word, or `[[expect]]` / `[[matrix.expect]]` rules with an
//!   optional `where` (all its conditions must hold: `{ min = x }`, `{ max = x }`, both,
//!   inclusive, on numeric axes; `{ is = value }` or a bare value, a value or case label).
//!   The sweep's rules come first, then the matrix's; the last matching rule wins; with
//!   none, a run expects "ok_or_refused".
//!
//! # Verdicts and outputs
//!
//! See [`classify`] for ok, refused, failed and error. `<out>` (default
//! `runs/sweep-<sweep stem>-<unix time>/`) gets `sweep.csv` (one row per run: axis values,
//! verdict, expectation, exit code, how the run ended, simulated time, final errors, the
//! loaded grasp's worst friction margin, largest slide, slip events and least tension, and
//! the refusal, failure or error text), `sweep.json` (the same with the sweep file),
//! `report.md` (counts, the runs not as expected first, a table per matrix) and per matrix
//! of one or two axes a success map `map-<matrix>.png` and `.svg` ([`map`]).
//!
//! Exit codes ([`exit`]): 0 every verdict as expected; 1 some not (listed); 2 bad input
//! (sweep file, launch file, targets, command line), before any run starts; 3 the outputs
//! could not be written; 130 stopped by Ctrl-C (the finished runs are written).

pub mod axes;
pub mod classify;
pub mod config;
pub mod driver;
pub mod edit;
mod error;
pub mod expand;
pub mod expect;
pub mod map;
pub mod outputs;
pub mod prepare;
pub mod progress;
pub mod report;
pub mod rules;
pub mod run;

use std::path::PathBuf;

use clap::Parser;

use config::RunClock;

pub use driver::lib_main;
pub use error::SweepError;

/// The sweep's exit codes.
pub mod exit {
    /// every finished run got its expected verdict
    pub const OK: u8 = 0;
    /// some run did not
    pub const MISMATCH: u8 = 1;
    /// bad input: sweep file, launch file, targets, command line; nothing ran
    pub const BAD_INPUT: u8 = 2;
    /// the outputs could not be written
    pub const OUTPUT: u8 = 3;
    /// stopped by SIGINT/SIGTERM
    pub const SIGNAL: u8 = 130;
}

const AFTER_HELP: &str = "\
Sweep file (TOML, paths relative to it):
  launch = \"../launch/sim-lockstep.toml\"     base launch file
  clock = \"fused\"                           fused (default: every node in one process), lockstep, launch
  expect = \"ok_or_refused\"                   default expectation (optional)
  set = { \"scene.sim.seed\" = 5 }             written in every run (optional)
  [[matrix]]  name, set, expect, [[matrix.axis]], [[matrix.expect]]
  [[matrix.axis]]  name = \"mu\", values = [0.3, 0.6], set = [\"scene.object.mu\", \"task.grasp.mu\"]
              or   name = \"object\", cases = [{ label = \"cube 4 cm\", set = { \"scene.object.size\" = [0.04, 0.04, 0.04] } },
                     { label = \"ball\", unset = [\"scene.object.size\"], set = { \"scene.object.shape\" = \"sphere\" } }]
  [[matrix.expect]]  where = { mu = { min = 0.4 }, mass = { max = 0.2 } }, expect = \"ok\"
  (top-level [[axis]] and [[expect]] make a single matrix)

Targets: <[run.files] name>.<toml path>, array indices as numbers (scene.object.size.0).
Expectations: ok, refused, ok_or_refused, failed; the last matching rule wins.
Verdicts: ok (exit 0, result ok), refused (exit 2, \"cannot hold\" or \"cannot reach\"), failed (exit 1), error.

Outputs in --out: runs/<NNN-label>/, sweep.csv, sweep.json, report.md, map-<matrix>.png/.svg.
Exit codes: 0 all as expected, 1 some not, 2 bad input (nothing ran), 3 outputs not written,
130 interrupted (finished runs written).";

/// Command line of `handarm-sweep`.
#[derive(Debug, Parser)]
#[command(
    name = "handarm-sweep",
    about = "Run a matrix of scene and task variations of the handarm system and map where the task succeeds",
    after_help = AFTER_HELP
)]
pub struct Cli {
    /// the sweep file (TOML)
    pub sweep_file: PathBuf,
    /// runs at once (default: the number of cores)
    #[arg(long, short = 'j', value_name = "N")]
    pub jobs: Option<usize>,
    /// output folder (default: `runs/sweep-<sweep file stem>-<unix time>`)
    #[arg(
        long,
        value_name = "DIR",
        help = "output folder (default: runs/sweep-<sweep file stem>-<unix time>)"
    )]
    pub out: Option<PathBuf>,
    /// folder of handarm-launch and the process binaries (default: this binary's folder)
    #[arg(long, value_name = "DIR")]
    pub bin_dir: Option<PathBuf>,
    /// prepare every run's folder and list the runs; start none
    #[arg(long)]
    pub dry_run: bool,
    /// how the runs execute, over the sweep file's `clock`: fused (every node in one
    /// process, the default), lockstep (one process per node), launch (as the base launch
    /// file says)
    #[arg(long, value_name = "MODE", value_parser = clap::builder::PossibleValuesParser::new(RunClock::NAMES))]
    pub clock: Option<String>,
}
