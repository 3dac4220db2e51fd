//! Real-time factor of `plant-sim` in lockstep (docs/BENCHMARKS.md): the full thesis scene,
//! controllers replaced by one participant that acks every 1 ms tick (with a small
//! closed-loop command), for 5 s simulated each round. Four settings of the handshake:
//! 1. the master sleeping on the acks, the participant on the ring (the whole system's
//!    setting: ten participants on two CPUs);
//! 2. the master spinning up to 50 us for the acks (`--lockstep-spin-us 50`);
//! 3. the participant spinning up to 200 us for the ring as well
//!    (`LockstepParticipant::set_spin`): one participant beside the plant on two CPUs, each
//!    with a CPU of its own;
//! 4. as 3, with plant-sim pinned to CPU 0 and the participant to CPU 1 (what `--rt --cpu`
//!    does on a real-time set-up), so that the scheduler never puts the two spinning
//!    processes on one CPU. This setting has the lockstep target: a real-time factor of
//!    at least 20x, the median of five rounds.
//!
//! Also printed, for comparison: plant-sim alone in lockstep (no participant: publishing
//! and clock without waits), and the bare `Plant` in this process (no I/O at all: the
//! ceiling).
//!
//! `CARGO_TARGET_DIR=... cargo bench -p handarm-plant --bench lockstep_rtf`

#![allow(missing_docs)]

#[path = "../tests/it/common/mod.rs"]
mod common;

use std::time::{Duration, Instant};

use common::{Domain, Participant, PlantSim, participate, thesis_scene};
use handarm_model::HandArm;
use handarm_plant::{Plant, PlantInputs, Scene};

const SIM_S: f64 = 5.0;

fn plant_log_rtf(log: &str) -> f64 {
    log.lines()
        .filter(|l| l.contains("lockstep run ended"))
        .find_map(|l| {
            let i = l.find("\"rtf\":")? + 6;
            let end = l[i..].find([',', '}'])?;
            l[i..i + end].parse().ok()
        })
        .unwrap_or(f64::NAN)
}

/// Pins `pid` (0: this thread) to CPU `cpu`.
fn pin_to(pid: libc::pid_t, cpu: usize) {
    // SAFETY: a zeroed cpu_set_t is a valid empty set; the calls only read it
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        libc::sched_setaffinity(pid, std::mem::size_of::<libc::cpu_set_t>(), &set);
    }
}

fn unpin() {
    // SAFETY: as in `pin_to`
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        for c in 0..libc::CPU_SETSIZE as usize {
            libc::CPU_SET(c, &mut set);
        }
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
    }
}

fn with_participant(round: usize, spin_us: u64, part_spin_us: u64, pin: bool) -> (f64, f64) {
    let domain = Domain::new(&format!("rtf{round}-{spin_us}-{part_spin_us}"));
    let dur = SIM_S.to_string();
    let spin = spin_us.to_string();
    let mut sim = PlantSim::lockstep(
        &domain.0,
        1,
        &[
            "--duration",
            &dur,
            "--log-format",
            "json",
            "--lockstep-spin-us",
            &spin,
        ],
    );
    if pin {
        let pid = sim.child.as_ref().expect("child").id() as libc::pid_t;
        pin_to(pid, 0);
        pin_to(0, 1);
    }
    let seen = participate(
        &domain.0,
        "rtf-ctl",
        Participant {
            spin: Duration::from_micros(part_spin_us),
            ..Participant::acking(None, Duration::from_secs(2))
        },
    );
    let (status, log) = sim.wait(Duration::from_secs(60));
    assert!(status.success(), "{log}");
    assert_eq!(seen.ticks.len() as f64, SIM_S * 1000.0);
    // the participant's wall time: from its first tick to its last ack
    (SIM_S / seen.wall.as_secs_f64(), plant_log_rtf(&log))
}

fn alone() -> f64 {
    let domain = Domain::new("rtf-alone");
    let dur = SIM_S.to_string();
    let mut sim = PlantSim::lockstep(&domain.0, 0, &["--duration", &dur, "--log-format", "json"]);
    let (status, log) = sim.wait(Duration::from_secs(60));
    assert!(status.success(), "{log}");
    plant_log_rtf(&log)
}

fn bare() -> f64 {
    let model = HandArm::load_shipped().unwrap();
    let scene = Scene::load(&thesis_scene()).unwrap();
    let mut plant = Plant::new(&model, &scene).unwrap();
    let inputs = PlantInputs::default();
    let t = Instant::now();
    for _ in 0..(SIM_S * 1000.0) as usize {
        plant.tick(&inputs).unwrap();
    }
    SIM_S / t.elapsed().as_secs_f64()
}

fn main() {
    // `cargo test --benches` runs bench binaries with no `--bench`: keep that quick.
    if !std::env::args().any(|a| a == "--bench") {
        println!("lockstep_rtf: run with `cargo bench` to measure");
        return;
    }
    let b = bare();
    println!("bare Plant::tick in-process, 1 ms ticks:            RTF {b:6.2}x");
    let a = alone();
    println!("plant-sim lockstep, no participant (plant-sim log):  RTF {a:6.2}x");
    for (setting, (spin_us, part_spin_us, pin)) in [
        (0, 0, false),
        (50, 0, false),
        (50, 200, false),
        (50, 200, true),
    ]
    .into_iter()
    .enumerate()
    {
        let rounds = if setting == 3 { 5 } else { 3 };
        let mut rtf = Vec::new();
        for round in 0..rounds {
            let (p, l) = with_participant(round, spin_us, part_spin_us, pin);
            unpin();
            let pinned = if pin { ", pinned" } else { "" };
            println!(
                "{}. plant-sim lockstep + 1 acking participant, spin master {spin_us:2} us / participant {part_spin_us:3} us{pinned}, round {round}: RTF {p:6.2}x (participant), {l:6.2}x (plant-sim log)",
                setting + 1
            );
            rtf.push(p);
        }
        rtf.sort_by(f64::total_cmp);
        println!("{}. median RTF {:6.2}x", setting + 1, rtf[rtf.len() / 2]);
    }
    println!("target >= 20x (setting 4)");
}
