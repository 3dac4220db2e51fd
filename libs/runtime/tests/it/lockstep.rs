//! Where a lockstep run's threads run: the master confines itself to one CPU and its
//! participants join it (a hand-off between processes on one CPU needs no wake-up of
//! another CPU), except a participant whose thread is already confined to another one.

use std::time::Duration;

use handarm_runtime::{LockstepMaster, LockstepParticipant, Runtime, StopFlag};

use crate::common::unique_domain;

const TIMEOUT: Duration = Duration::from_secs(5);
const TICKS: u64 = 20;

/// The CPUs the calling thread may run on.
fn affinity() -> Vec<usize> {
    // SAFETY: a zeroed cpu_set_t is a valid empty set; the kernel fills at most its size.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        assert_eq!(
            libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set),
            0
        );
        (0..libc::CPU_SETSIZE as usize)
            .filter(|&c| libc::CPU_ISSET(c, &set))
            .collect()
    }
}

fn pin(cpu: usize) {
    // SAFETY: as in `affinity`.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        assert_eq!(
            libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set),
            0
        );
    }
}

/// A participant thread serving `TICKS` ticks; `before` runs first (in the thread). Returns
/// the thread's CPUs at its first tick and the ticks it served.
fn participant(
    domain: &str,
    before: impl FnOnce() + Send + 'static,
) -> std::thread::JoinHandle<(Vec<usize>, Vec<u64>)> {
    let domain = domain.to_owned();
    std::thread::spawn(move || {
        before();
        let rt = Runtime::new(&domain, "llc-arm").unwrap();
        let mut part = LockstepParticipant::new(&rt, 1, TIMEOUT).unwrap();
        let stop = StopFlag::new();
        let mut cpus = Vec::new();
        let mut served = Vec::new();
        while let Some(clock) = part.next_tick(&stop).unwrap() {
            if served.is_empty() {
                cpus = affinity();
            }
            served.push(clock.tick);
            part.ack(&clock).unwrap();
            if served.len() as u64 == TICKS {
                break;
            }
        }
        part.bye().unwrap();
        (cpus, served)
    })
}

/// Runs a master (in this thread, confined to `master_cpu` first if given) for `TICKS`
/// ticks with `part` as its participant; returns the master thread's CPUs and what `part`
/// returned.
fn run(
    domain: &str,
    master_cpu: Option<usize>,
    part: std::thread::JoinHandle<(Vec<usize>, Vec<u64>)>,
) -> (Vec<usize>, Vec<usize>, Vec<u64>) {
    if let Some(cpu) = master_cpu {
        pin(cpu);
    }
    let rt = Runtime::new(domain, "plant-sim").unwrap();
    let mut master = LockstepMaster::new(&rt, 1_000_000, TIMEOUT).unwrap();
    let master_cpus = affinity();
    master
        .wait_for(&["llc-arm"], TIMEOUT, &StopFlag::new())
        .unwrap();
    for k in 0..TICKS {
        assert_eq!(master.step().unwrap().k, k);
    }
    let (cpus, served) = part.join().unwrap();
    (master_cpus, cpus, served)
}

#[test]
fn a_participant_runs_on_the_one_cpu_its_master_runs_on() {
    let d = unique_domain("lsjoin");
    let (master_cpus, cpus, served) = run(&d, None, participant(&d, || ()));
    assert_eq!(master_cpus.len(), 1, "the master is confined to one CPU");
    assert_eq!(cpus, master_cpus, "the participant joined the master's CPU");
    assert_eq!(served, (0..TICKS).collect::<Vec<_>>());
}

#[test]
fn a_participant_confined_to_another_cpu_keeps_it_and_serves_every_tick() {
    let all = affinity();
    assert!(!all.is_empty());
    let d = unique_domain("lskeep");
    // the master on the first CPU, the participant on the last (another one, with two)
    let (first, own) = (all[0], *all.last().unwrap());
    let (master_cpus, cpus, served) = run(&d, Some(first), participant(&d, move || pin(own)));
    assert_eq!(master_cpus, vec![first]);
    assert_eq!(cpus, vec![own], "the participant kept its CPU");
    assert_eq!(served, (0..TICKS).collect::<Vec<_>>());
}
