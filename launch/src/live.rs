//! The live view of a run: `--live HOST:PORT` (or `[run] live = "HOST:PORT"`) adds a `live`
//! process (binary `live`, package handarm-live) that serves every topic over Foxglove's
//! WebSocket protocol while the run goes on (docs/DESIGN.md, "Live view"); `--live-rate HZ`
//! (or `[run] live_rate_hz`) is its send rate, default [`DEFAULT_RATE_HZ`].
//!
//! The launcher checks the address before anything starts: HOST:PORT with a port of 1 to
//! 65535 ([`check_listen`]), then bound once here ([`check_free`]): an address in use or
//! not of this machine ends the launch with the bad-input exit code, naming the value; the
//! preflight also runs `live --check` like every handarm binary.
//!
//! The process takes no common arguments: it always runs on the wall clock (`--clock
//! realtime`), also beside a lockstep run, where it is no participant (the clock master
//! never waits for it; `--run-clock` tells it how the run's stamps read). It is inserted
//! before the launch file's processes (the recorder, when there is one, still starts
//! first), so it listens before any controller starts (the launcher waits for its ready
//! file) and stops after them, and it is in the pids file and has its log like every child.

use std::net::{TcpListener, ToSocketAddrs};
use std::path::Path;

use crate::config::{LaunchFile, ProcessSpec};
use crate::recording::RECORDER;

/// Name (and binary) of the live process.
pub const LIVE: &str = "live";
/// Its ready file in the run folder (`handarm_live::READY_FILE`).
pub const READY_FILE: &str = "live.ready";
/// Default send rate, Hz.
pub const DEFAULT_RATE_HZ: f64 = 30.0;
/// Allowed send rates, Hz (`handarm_live::RATE_HZ`).
pub const RATE_HZ: (f64, f64) = (1.0, 1000.0);

/// What the user asked for, and where it came from (for the error messages).
#[derive(Debug, Clone, PartialEq)]
pub struct LiveRequest {
    /// HOST:PORT
    pub listen: String,
    /// send rate, Hz
    pub rate_hz: f64,
}

/// Whether `p` is the live process (its binary is `live`).
pub fn is_live(p: &ProcessSpec) -> bool {
    Path::new(&p.bin).file_name().is_some_and(|n| n == LIVE)
}

/// Checks the shape of a listen address: HOST:PORT (an IPv6 host in brackets), a
/// non-empty host, a port of 1 to 65535. The error says what is allowed.
pub fn check_listen(value: &str) -> Result<(), String> {
    let (host, port) = value.rsplit_once(':').ok_or_else(|| {
        "is not HOST:PORT (e.g. 127.0.0.1:8765; an IPv6 host in brackets, [::1]:8765)".to_owned()
    })?;
    let host = host
        .strip_prefix('[')
        .and_then(|h| h.strip_suffix(']'))
        .unwrap_or(host);
    if host.is_empty() || host.contains(['{', '}', ' ']) {
        return Err("has no valid host before the port (e.g. 127.0.0.1:8765)".into());
    }
    match port.parse::<u16>() {
        Ok(p) if p > 0 => Ok(()),
        _ => Err(format!(
            "has port {port:?}: the port must be a number from 1 to 65535"
        )),
    }
}

/// Binds the address once and lets it go: in use, unresolvable or not of this machine is
/// an error in words.
pub fn check_free(value: &str) -> Result<(), String> {
    let addrs: Vec<_> = value
        .to_socket_addrs()
        .map_err(|e| format!("does not resolve: {e}"))?
        .collect();
    let addr = addrs.first().ok_or("resolves to no address")?;
    TcpListener::bind(addr)
        .map(drop)
        .map_err(|e| format!("cannot be listened on: {e}"))
}

/// The live view the command line and the launch file ask for: the command line's
/// `--live` / `--live-rate` over `[run] live` / `[run] live_rate_hz`. `Err`: the flag or
/// field and what is wrong with its value.
pub fn request(
    launch: &LaunchFile,
    live: Option<&str>,
    rate: Option<f64>,
) -> Result<Option<LiveRequest>, String> {
    let (listen, from) = match (live, &launch.run.live) {
        (Some(v), _) => (v.to_owned(), "--live"),
        (None, Some(v)) => (v.clone(), "run.live"),
        (None, None) => {
            if let Some(r) = rate {
                return Err(format!("--live-rate {r} without --live (or [run] live)"));
            }
            return Ok(None);
        }
    };
    check_listen(&listen).map_err(|e| format!("{from} = {listen:?} {e}"))?;
    let (rate_hz, rate_from) = match (rate, launch.run.live_rate_hz) {
        (Some(r), _) => (r, "--live-rate"),
        (None, Some(r)) => (r, "run.live_rate_hz"),
        (None, None) => (DEFAULT_RATE_HZ, "the default"),
    };
    if !(rate_hz.is_finite() && rate_hz >= RATE_HZ.0 && rate_hz <= RATE_HZ.1) {
        return Err(format!(
            "{rate_from} = {rate_hz} is outside the allowed range [{}, {}] Hz",
            RATE_HZ.0, RATE_HZ.1
        ));
    }
    for key in ["robot_urdf", "robot_tendons"] {
        if !launch.run.files.contains_key(key) {
            return Err(format!(
                "{from} = {listen:?}: [run.files] names no {key} (the live view needs the robot)"
            ));
        }
    }
    if launch.processes.iter().any(|p| p.name == LIVE) {
        return Err(format!(
            "{from}: the launch file has its own process named {LIVE:?}"
        ));
    }
    check_free(&listen).map_err(|e| format!("{from} = {listen:?} {e}"))?;
    Ok(Some(LiveRequest { listen, rate_hz }))
}

/// Adds the live process before the launch file's processes (see the module docs);
/// `recorded`: the recorder will be added too (its `/status/recorder` is served).
pub fn add_live(launch: &mut LaunchFile, req: &LiveRequest, recorded: bool) {
    let mut names: Vec<String> = Vec::new();
    if recorded {
        names.push(RECORDER.into());
    }
    names.push(LIVE.into());
    names.extend(launch.processes.iter().map(|p| p.name.clone()));
    let mut args: Vec<String> = vec![
        "--domain".into(),
        "{domain}".into(),
        "--clock".into(),
        "realtime".into(),
        "--rate".into(),
        req.rate_hz.to_string(),
        "--run-clock".into(),
        launch.run.clock.as_arg().into(),
        "--listen".into(),
        req.listen.clone(),
        "--processes".into(),
        names.join(","),
        "--robot-urdf".into(),
        "{robot_urdf}".into(),
        "--robot-tendons".into(),
        "{robot_tendons}".into(),
        "--run-dir".into(),
        "{run_dir}".into(),
    ];
    if launch.run.files.contains_key("scene") {
        args.extend(["--scene".into(), "{scene}".into()]);
    }
    launch.processes.insert(
        0,
        ProcessSpec {
            name: LIVE.into(),
            bin: LIVE.into(),
            rate_hz: req.rate_hz,
            args,
            ends_run: false,
            common_args: false,
            ready_file: Some(format!("{{run_dir}}/{READY_FILE}")),
            host: None,
        },
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::recording;
    use std::path::PathBuf;

    fn shipped(name: &str) -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join(name)
    }

    #[test]
    fn listen_values_must_be_host_colon_port() {
        for good in [
            "127.0.0.1:8765",
            "0.0.0.0:1",
            "[::1]:65535",
            "localhost:9000",
        ] {
            assert_eq!(check_listen(good), Ok(()), "{good}");
        }
        for bad in [
            "8765",
            "127.0.0.1",
            ":8765",
            "h:0",
            "h:65536",
            "h:x",
            "[]:80",
        ] {
            assert!(check_listen(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn the_live_process_is_no_lockstep_participant_and_serves_every_process() {
        let path = shipped("sim-lockstep.toml");
        let mut l = LaunchFile::load(&path).unwrap();
        let free = TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .to_string();
        let req = request(&l, Some(&free), Some(20.0))
            .unwrap_or_else(|e| panic!("{e}"))
            .expect("asked for");
        assert_eq!(req.listen, free);
        add_live(&mut l, &req, true);
        recording::add_recorder(&mut l, &path);
        assert_eq!(l.processes[0].name, recording::RECORDER);
        let live = &l.processes[1];
        assert!(is_live(live) && !live.common_args);
        assert_eq!(live.ready_file.as_deref(), Some("{run_dir}/live.ready"));
        let arg = |f: &str| crate::config::flag_value(&live.args, f).map(|(_, v)| v.to_owned());
        assert_eq!(arg("--clock").as_deref(), Some("realtime"));
        assert_eq!(arg("--run-clock").as_deref(), Some("lockstep"));
        assert_eq!(arg("--rate").as_deref(), Some("20"));
        let procs = arg("--processes").unwrap();
        assert!(procs.starts_with("recorder,live,plant-sim,") && procs.ends_with("mlc-master"));
        // the clock master does not wait for it; the recorder records its status
        let master = l.processes.iter().find(|p| p.name == "plant-sim").unwrap();
        let expect = crate::config::flag_value(&master.args, "--expect")
            .unwrap()
            .1;
        assert!(!expect.split(',').any(|n| n == LIVE), "{expect}");
        let rec = &l.processes[0];
        let rec_procs = crate::config::flag_value(&rec.args, "--processes")
            .unwrap()
            .1;
        assert!(rec_procs.split(',').any(|n| n == LIVE), "{rec_procs}");
        l.check_rates(&path).unwrap();
    }

    #[test]
    fn bad_live_values_are_refused_naming_flag_field_and_value() {
        let path = shipped("sim-lockstep.toml");
        let mut l = LaunchFile::load(&path).unwrap();
        let err = request(&l, Some("localhost"), None).unwrap_err();
        assert!(
            err.contains("--live = \"localhost\"") && err.contains("HOST:PORT"),
            "{err}"
        );
        let err = request(&l, Some("127.0.0.1:0"), None).unwrap_err();
        assert!(err.contains("1 to 65535"), "{err}");
        let err = request(&l, Some("127.0.0.1:8765"), Some(0.1)).unwrap_err();
        assert!(err.contains("--live-rate = 0.1"), "{err}");
        let err = request(&l, None, Some(10.0)).unwrap_err();
        assert!(err.contains("without --live"), "{err}");
        l.run.live = Some("nohost:".into());
        let err = request(&l, None, None).unwrap_err();
        assert!(err.contains("run.live = \"nohost:\""), "{err}");
        let held = TcpListener::bind("127.0.0.1:0").unwrap();
        let taken = held.local_addr().unwrap().to_string();
        let err = request(&l, Some(&taken), None).unwrap_err();
        assert!(
            err.contains(&taken) && err.contains("cannot be listened on"),
            "{err}"
        );
        drop(held);
        l.run.live = None;
        assert_eq!(request(&l, None, None), Ok(None));
    }
}
