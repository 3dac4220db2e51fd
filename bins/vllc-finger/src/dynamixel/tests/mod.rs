//! Unit tests of the Dynamixel backend against five fake servos behind a fake port
//! ([`Servos`]): each file tests one part of the backend, as its module is split.

mod calibration;
mod ceiling;
mod effort;
mod power;
mod startup;

use std::collections::VecDeque;
use std::io;

use handarm_dynamixel::packet::{self, Instruction};
use handarm_dynamixel::{Decoder, Model};
use handarm_runtime::ClockMode;

use std::path::{Path, PathBuf};

use handarm_dynamixel::OnStop;
use handarm_dynamixel::table::OperatingMode;
use handarm_model::HandArm;

use super::calibration::TICKS_PER_TURN;
use super::*;
use crate::config::{Config, LoadedEstimateConfig};

/// An instruction the fake servos received.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Op {
    Ping(u8),
    Read(u8, u16),
    Write(u8, u16, Vec<u8>),
    SyncRead(u16),
    SyncWrite(u16, Vec<u8>),
}

/// Five X-series servos behind a fake port, with the control table of their model
/// (power-on values), the EEPROM rule (written only with torque off, else an Access
/// error) and the Bus Watchdog (with torque on, an instruction after more than the
/// armed period finds it expired: -1, goals stopped and read-only).
struct Servos {
    ids: Vec<u8>,
    tables: Vec<Vec<u8>>,
    line: VecDeque<u8>,
    dec: Decoder,
    log: Vec<Op>,
    last: Option<Instant>,
    /// every n-th port call is interrupted by a "signal" (0: none)
    interrupt_every: usize,
    calls: usize,
    /// Operating Mode writes are acknowledged but not applied
    mode_sticks: bool,
    /// writes to this (ID, address) are refused with Result Fail
    refuse: Option<(u8, u16)>,
    /// this servo does not answer SYNC READs (its replies are lost)
    silent: Option<u8>,
}

const TORQUE: usize = table::TORQUE_ENABLE.addr as usize;
const WATCHDOG: usize = table::BUS_WATCHDOG.addr as usize;
const GOAL: usize = table::GOAL_VELOCITY.addr as usize;

impl Servos {
    fn new(ids: [u8; MOTORS]) -> Self {
        let t = Model::Xm430W210.spec().power_on_table();
        Self {
            ids: ids.to_vec(),
            tables: vec![t; MOTORS],
            line: VecDeque::new(),
            dec: Decoder::new(),
            log: Vec::new(),
            last: None,
            interrupt_every: 0,
            calls: 0,
            mode_sticks: true,
            refuse: None,
            silent: None,
        }
    }

    /// Servos of `model`: its power-on table (Model Number, Velocity Limit, what
    /// register 126 holds).
    fn of_model(ids: [u8; MOTORS], model: Model) -> Self {
        let mut s = Self::new(ids);
        s.tables = vec![model.spec().power_on_table(); MOTORS];
        s
    }

    fn table(&mut self, id: u8) -> &mut Vec<u8> {
        let k = self.ids.iter().position(|&i| i == id).unwrap();
        &mut self.tables[k]
    }

    /// Sets register `r` of servo `id` (a present value the servo measures).
    fn set(&mut self, id: u8, r: table::Register, v: i64) {
        let (a, n) = (r.addr as usize, r.size as usize);
        self.table(id)[a..a + n].copy_from_slice(&v.to_le_bytes()[..n]);
    }

    fn reg(&mut self, id: u8, r: table::Register) -> i64 {
        let a = r.addr as usize;
        let b = &self.table(id)[a..a + r.size as usize];
        let mut v = [0u8; 8];
        v[..b.len()].copy_from_slice(b);
        match r.size {
            1 => v[0] as i64,
            2 => i16::from_le_bytes([v[0], v[1]]) as i64,
            _ => i32::from_le_bytes([v[0], v[1], v[2], v[3]]) as i64,
        }
    }

    fn interrupted(&mut self) -> bool {
        self.calls += 1;
        self.interrupt_every > 0 && self.calls.is_multiple_of(self.interrupt_every)
    }

    /// Applies a write to one servo; returns the status error byte.
    fn apply(&mut self, id: u8, addr: u16, data: &[u8]) -> u8 {
        let mode_sticks = self.mode_sticks;
        if self.refuse == Some((id, addr)) {
            return 0x01;
        }
        let t = self.table(id);
        let a = addr as usize;
        if a < TORQUE && t[TORQUE] == 1 {
            return 0x07;
        }
        if (100..120).contains(&a) && t[WATCHDOG] == table::BUS_WATCHDOG_ERROR {
            return 0x04;
        }
        if a == table::OPERATING_MODE.addr as usize && !mode_sticks {
            return 0;
        }
        t[a..a + data.len()].copy_from_slice(data);
        0
    }

    fn answer(&mut self, bytes: &[u8]) {
        self.dec.push(bytes);
        let Some(Ok(p)) = self.dec.poll() else {
            panic!("not an instruction: {bytes:02x?}")
        };
        let (id, inst, params) = (p.id, p.instruction, p.params.to_vec());
        let now = Instant::now();
        if let Some(last) = self.last {
            for t in &mut self.tables {
                let armed = t[WATCHDOG] != 0 && t[WATCHDOG] != table::BUS_WATCHDOG_ERROR;
                let period = Duration::from_millis(t[WATCHDOG] as u64 * 20);
                if t[TORQUE] == 1 && armed && now - last > period {
                    t[WATCHDOG] = table::BUS_WATCHDOG_ERROR;
                    t[GOAL..GOAL + 4].fill(0);
                }
            }
        }
        self.last = Some(now);
        let u16_at = |k: usize| u16::from_le_bytes([params[k], params[k + 1]]);
        let mut out = Vec::new();
        match Instruction::from_code(inst) {
            Some(Instruction::Ping) => {
                self.log.push(Op::Ping(id));
                let n = self.reg(id, table::MODEL_NUMBER) as u16;
                let [lo, hi] = n.to_le_bytes();
                packet::status(&mut out, id, 0, &[lo, hi, 46]);
            }
            Some(Instruction::Read) => {
                let (addr, len) = (u16_at(0), u16_at(2) as usize);
                self.log.push(Op::Read(id, addr));
                let d = self.table(id)[addr as usize..addr as usize + len].to_vec();
                packet::status(&mut out, id, 0, &d);
            }
            Some(Instruction::Write) => {
                let addr = u16_at(0);
                self.log.push(Op::Write(id, addr, params[2..].to_vec()));
                let e = self.apply(id, addr, &params[2..]);
                packet::status(&mut out, id, e, &[]);
            }
            Some(Instruction::SyncRead) => {
                let (addr, len) = (u16_at(0) as usize, u16_at(2) as usize);
                self.log.push(Op::SyncRead(addr as u16));
                for &i in &params[4..] {
                    if self.silent == Some(i) {
                        continue;
                    }
                    let d = self.table(i)[addr..addr + len].to_vec();
                    let mut s = Vec::new();
                    packet::status(&mut s, i, 0, &d);
                    out.extend(s);
                }
            }
            Some(Instruction::SyncWrite) => {
                let (addr, len) = (u16_at(0), u16_at(2) as usize);
                self.log.push(Op::SyncWrite(addr, params[4..].to_vec()));
                for chunk in params[4..].chunks(len + 1) {
                    // no reply: a refused goal is silently lost, as on a real bus
                    self.apply(chunk[0], addr, &chunk[1..]);
                }
            }
            other => panic!("unexpected instruction {other:?}"),
        }
        self.line.extend(out);
    }
}

impl Port for Servos {
    fn send(&mut self, bytes: &[u8]) -> io::Result<()> {
        if self.interrupted() {
            return Err(io::ErrorKind::Interrupted.into());
        }
        self.answer(bytes);
        Ok(())
    }

    fn recv(&mut self, buf: &mut [u8], timeout: Duration) -> io::Result<usize> {
        if self.interrupted() {
            return Err(io::ErrorKind::Interrupted.into());
        }
        if self.line.is_empty() {
            std::thread::sleep(timeout);
            return Ok(0);
        }
        let n = buf.len().min(self.line.len());
        for b in buf.iter_mut().take(n) {
            *b = self.line.pop_front().unwrap();
        }
        Ok(n)
    }

    fn discard_input(&mut self) -> io::Result<()> {
        if self.interrupted() {
            return Err(io::ErrorKind::Interrupted.into());
        }
        self.line.clear();
        Ok(())
    }
}

fn bus_file() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("config/bus/finger1.toml")
}

fn cfg() -> BusConfig {
    BusConfig::load(&bus_file()).unwrap()
}

fn finger(cfg: &BusConfig, servos: Servos) -> Result<DxlFinger<Servos>, VllcError> {
    DxlFinger::start_file(1, Bus::new(servos, cfg), cfg, Some(&bus_file()), None, None)
}

/// The shipped servo-bus config of vllc-finger (its path).
fn vllc_config() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("config/realtime-loaded-dxl.toml")
}

/// What finger 1's VLLC may command under the shipped servo-bus config, on the
/// shipped robot.
fn demand() -> TorqueDemand {
    let model = HandArm::load_shipped().unwrap();
    let config = Config::load(&vllc_config()).unwrap();
    TorqueDemand::new(&model, 1, &config, &vllc_config().display().to_string())
}

fn checked(
    cfg: &BusConfig,
    servos: Servos,
    demand: &TorqueDemand,
) -> Result<DxlFinger<Servos>, VllcError> {
    let bus = Bus::new(servos, cfg);
    DxlFinger::start_file(1, bus, cfg, Some(&bus_file()), None, Some(demand))
}

fn tick(k: u64) -> Tick {
    Tick {
        k,
        t_ns: handarm_runtime::monotonic_ns(),
        dt_ns: 1_000_000,
        mode: ClockMode::Realtime,
    }
}

/// Runs `n` cycles commanding `w` rad/s on every motor.
fn run(hw: &mut DxlFinger<Servos>, n: u64, w: f64) {
    let mut health = Health::new();
    let mut cmd = MotorCommand::zero();
    cmd.velocity_ref = MotorVector::repeat(w);
    for k in 0..n {
        let t = tick(k);
        hw.read(&t, &mut health).unwrap();
        hw.write(&t, &cmd, &mut health).unwrap();
    }
}

fn servos(hw: &mut DxlFinger<Servos>) -> &mut Servos {
    hw.bus.port_mut()
}

fn read_one(hw: &mut DxlFinger<Servos>, k: u64) -> SensorReading {
    let mut health = Health::new();
    hw.read(&tick(k), &mut health).unwrap().expect("a reading")
}
