//! The `handarm-model` command line: validate descriptions and evaluate the model.
//!
//! ```text
//! handarm-model check [FILES...]            validate URDF/TOML pairs (default: robots/)
//! handarm-model fk --chain C --q a,b,..     end pose of a chain
//! handarm-model jacobian --chain C --q ..   geometric Jacobian (rows v, w), base frame
//! handarm-model gravity --chain C --q ..    gravity torques g(q) of the chain's joints
//! handarm-model mass --chain C --q ..       mass-matrix block of the chain's joints
//! ```
//! Chains: `arm` (base -> flange), `palm` (base -> palm frame p), a finger name (palm ->
//! fingertip contact point) or `all` (gravity/mass of the 22-DOF tree). Joints outside the chain
//! stay at 0. `--json` prints JSON. Exit codes: 0 ok, 1 invalid description, 2 usage.

use handarm_dims::{FINGER_JOINTS, tree_index};
use std::ffi::OsString;
use std::io::Write;
use std::path::{Path, PathBuf};

use clap::{Parser, Subcommand};
use nalgebra::{DMatrix, DVector, Isometry3, SVector, Vector3};
use serde_json::json;

use crate::{HandArm, ModelError, shipped_toml, shipped_urdf};

#[derive(Debug, Parser)]
#[command(
    name = "handarm-model",
    about = "Validate and evaluate the hand-arm robot description"
)]
struct Args {
    /// print JSON instead of text
    #[arg(long, global = true)]
    json: bool,
    /// robot URDF (default: the shipped robots/handarm.urdf)
    #[arg(long, global = true)]
    urdf: Option<PathBuf>,
    /// tendon/motor TOML (default: the shipped robots/handarm.toml)
    #[arg(long, global = true)]
    tendons: Option<PathBuf>,
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Debug, Subcommand)]
enum Cmd {
    /// Validate URDF/TOML pairs; a file's partner is the same stem with the other extension.
    Check {
        /// .urdf and/or .toml files (none: the shipped pair)
        files: Vec<PathBuf>,
    },
    /// Forward kinematics of a chain.
    Fk(Eval),
    /// Geometric Jacobian of a chain.
    Jacobian(Eval),
    /// Gravity torques at q.
    Gravity(Eval),
    /// Mass matrix at q.
    Mass(Eval),
}

#[derive(Debug, clap::Args)]
struct Eval {
    /// arm, palm, a finger name, or all (gravity, mass only)
    #[arg(long)]
    chain: String,
    /// joint angles, rad, comma separated (default: zeros)
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    q: Vec<f64>,
    /// gravity in the arm base frame, m/s^2
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        default_value = "0,0,-9.81"
    )]
    gravity: Vec<f64>,
}

fn usage(message: impl Into<String>) -> ModelError {
    ModelError::Usage {
        message: message.into(),
    }
}

/// Runs the CLI on `args` (program name first), printing to `out`.
pub fn run<I, T>(args: I, out: &mut dyn Write) -> Result<(), ModelError>
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    let args = match Args::try_parse_from(args) {
        Ok(a) => a,
        Err(e) => match e.kind() {
            clap::error::ErrorKind::DisplayHelp | clap::error::ErrorKind::DisplayVersion => {
                let _ = write!(out, "{e}");
                return Ok(());
            }
            _ => {
                let text = e.render().to_string();
                return Err(usage(
                    text.strip_prefix("error: ").unwrap_or(&text).trim_end(),
                ));
            }
        },
    };
    let urdf = args.urdf.clone().unwrap_or_else(shipped_urdf);
    let tendons = args.tendons.clone().unwrap_or_else(shipped_toml);
    let text = match &args.cmd {
        Cmd::Check { files } => check(files, &urdf, &tendons, args.json)?,
        Cmd::Fk(e) | Cmd::Jacobian(e) | Cmd::Gravity(e) | Cmd::Mass(e) => {
            let model = HandArm::load(&urdf, &tendons)?;
            eval(&model, &args.cmd, e, args.json)?
        }
    };
    writeln!(out, "{text}").map_err(|source| ModelError::Io {
        file: PathBuf::from("<stdout>"),
        source,
    })
}

fn pairs(
    files: &[PathBuf],
    urdf: &Path,
    tendons: &Path,
) -> Result<Vec<(PathBuf, PathBuf)>, ModelError> {
    if files.is_empty() {
        return Ok(vec![(urdf.to_owned(), tendons.to_owned())]);
    }
    let mut out: Vec<(PathBuf, PathBuf)> = Vec::new();
    for f in files {
        let pair = match f.extension().and_then(|e| e.to_str()) {
            Some("urdf") => (f.clone(), f.with_extension("toml")),
            Some("toml") => (f.with_extension("urdf"), f.clone()),
            _ => {
                return Err(usage(format!(
                    "{}: expected a .urdf or .toml file",
                    f.display()
                )));
            }
        };
        if !out.contains(&pair) {
            out.push(pair);
        }
    }
    Ok(out)
}

fn check(
    files: &[PathBuf],
    urdf: &Path,
    tendons: &Path,
    as_json: bool,
) -> Result<String, ModelError> {
    let mut reports = Vec::new();
    let mut text = String::new();
    for (u, t) in pairs(files, urdf, tendons)? {
        let m = HandArm::load(&u, &t)?;
        let chain_json = |name: &str, from: &str, limits: &[crate::JointLimit]| {
            json!({
                "chain": name, "from": from, "joints": limits.len(),
                "limits": limits.iter().map(|l| json!({
                    "lower": l.lower, "upper": l.upper, "velocity": l.velocity, "effort": l.effort
                })).collect::<Vec<_>>(),
            })
        };
        let mut chains = vec![chain_json("arm", "base", m.arm.limits())];
        for (i, f) in m.fingers.iter().enumerate() {
            chains.push(chain_json(&m.finger_names[i], "palm", f.limits()));
        }
        let tendon_json: Vec<_> = m
            .tendons
            .iter()
            .enumerate()
            .map(|(i, t)| {
                json!({
                    "finger": m.finger_names[i],
                    "pretension_direction": t.pretension_direction.as_slice(),
                    "margin": t.pretension_margin,
                    "motor_pretension_direction": t.motor_pretension_direction.as_slice(),
                })
            })
            .collect();
        reports.push(json!({
            "urdf": u.display().to_string(), "tendons": t.display().to_string(), "ok": true,
            "dof": m.dynamics.dof(), "fingertip_radius": m.fingertip_radius,
            "chains": chains, "pretension": tendon_json,
        }));
        text += &format!(
            "{} + {}: ok, {} DOF\n",
            u.display(),
            t.display(),
            m.dynamics.dof()
        );
        let mut chain_lines = |name: &str, limits: &[crate::JointLimit]| {
            text += &format!("  chain {name}: {} joints\n", limits.len());
            for (k, l) in limits.iter().enumerate() {
                text += &format!(
                    "    joint {}: [{:+.4}, {:+.4}] rad, {:.2} rad/s, {:.2} N m\n",
                    k + 1,
                    l.lower,
                    l.upper,
                    l.velocity,
                    l.effort
                );
            }
        };
        chain_lines("arm (base -> flange)", m.arm.limits());
        for (i, f) in m.fingers.iter().enumerate() {
            chain_lines(&format!("{} (palm -> tip)", m.finger_names[i]), f.limits());
        }
        text += &format!("  fingertip radius: {} m\n", m.fingertip_radius);
        for (i, t) in m.tendons.iter().enumerate() {
            let d = &t.pretension_direction;
            text += &format!(
                "  {}: pretension direction T1-T4 ({:.4}, {:.4}, {:.4}, {:.4}), margin {:.4}\n",
                m.finger_names[i], d[0], d[1], d[2], d[3], t.pretension_margin
            );
        }
    }
    Ok(if as_json {
        serde_json::to_string_pretty(&reports).unwrap_or_default()
    } else {
        text.trim_end().to_owned()
    })
}

/// Which joints of the 22-DOF tree a chain name covers, and its kind.
enum Named {
    Arm { palm: bool },
    Finger(usize),
    All,
}

fn named(model: &HandArm, chain: &str) -> Result<Named, ModelError> {
    match chain {
        "arm" => Ok(Named::Arm { palm: false }),
        "palm" => Ok(Named::Arm { palm: true }),
        "all" => Ok(Named::All),
        name => model.finger_index(name).map(Named::Finger).ok_or_else(|| {
            usage(format!(
                "unknown chain `{name}` (arm, palm, all, {})",
                model.finger_names.join(", ")
            ))
        }),
    }
}

fn q_of(e: &Eval, n: usize) -> Result<Vec<f64>, ModelError> {
    if e.q.is_empty() {
        return Ok(vec![0.0; n]);
    }
    if e.q.len() != n {
        return Err(usage(format!(
            "chain `{}` needs {n} joint angles, got {}",
            e.chain,
            e.q.len()
        )));
    }
    Ok(e.q.clone())
}

fn pose_json(t: &Isometry3<f64>) -> serde_json::Value {
    let q = t.rotation.coords;
    let r = t.rotation.to_rotation_matrix();
    json!({
        "position": t.translation.vector.as_slice(),
        "quaternion_xyzw": [q.x, q.y, q.z, q.w],
        "rotation_rows": (0..3).map(|i| [r[(i, 0)], r[(i, 1)], r[(i, 2)]]).collect::<Vec<_>>(),
    })
}

fn matrix_json(m: &DMatrix<f64>) -> serde_json::Value {
    json!(
        (0..m.nrows())
            .map(|i| m.row(i).iter().copied().collect::<Vec<_>>())
            .collect::<Vec<_>>()
    )
}

fn matrix_text(m: &DMatrix<f64>) -> String {
    (0..m.nrows())
        .map(|i| {
            m.row(i)
                .iter()
                .map(|x| format!("{x:+.6}"))
                .collect::<Vec<_>>()
                .join(" ")
        })
        .collect::<Vec<_>>()
        .join("\n")
}

fn eval(model: &HandArm, cmd: &Cmd, e: &Eval, as_json: bool) -> Result<String, ModelError> {
    let which = named(model, &e.chain)?;
    let (offset, n) = match which {
        Named::Arm { .. } => (0, 6),
        Named::Finger(i) => (tree_index(i, 0), FINGER_JOINTS),
        Named::All => (0, model.dynamics.dof()),
    };
    let q = q_of(e, n)?;
    match cmd {
        Cmd::Fk(_) | Cmd::Jacobian(_) => {
            let (t, j) = match which {
                Named::Arm { palm } => {
                    let c = if palm {
                        model.palm_chain()
                    } else {
                        model.arm.clone()
                    };
                    let qv = SVector::<f64, 6>::from_column_slice(&q);
                    let (t, j) = c.fk_jacobian(&qv);
                    (t, DMatrix::from_column_slice(6, 6, j.as_slice()))
                }
                Named::Finger(i) => {
                    let qv = SVector::<f64, 4>::from_column_slice(&q);
                    let (t, j) = model.fingers[i].fk_jacobian(&qv);
                    (t, DMatrix::from_column_slice(6, 4, j.as_slice()))
                }
                Named::All => return Err(usage("fk/jacobian need a serial chain, not `all`")),
            };
            Ok(match (cmd, as_json) {
                (Cmd::Fk(_), true) => {
                    json!({"chain": e.chain, "q": q, "pose": pose_json(&t)}).to_string()
                }
                (Cmd::Fk(_), false) => {
                    let p = t.translation.vector;
                    let r = t.rotation.to_rotation_matrix();
                    format!(
                        "position {:+.6} {:+.6} {:+.6} m\nrotation\n{}",
                        p.x,
                        p.y,
                        p.z,
                        matrix_text(&DMatrix::from_column_slice(3, 3, r.matrix().as_slice()))
                    )
                }
                (_, true) => {
                    json!({"chain": e.chain, "q": q, "jacobian": matrix_json(&j)}).to_string()
                }
                (_, false) => matrix_text(&j),
            })
        }
        Cmd::Gravity(_) | Cmd::Mass(_) => {
            if e.gravity.len() != 3 {
                return Err(usage("--gravity needs 3 values"));
            }
            let g = Vector3::new(e.gravity[0], e.gravity[1], e.gravity[2]);
            let tree = &model.dynamics;
            let mut ws = tree.workspace();
            let mut full = DVector::zeros(tree.dof());
            full.rows_mut(offset, n).copy_from_slice(&q);
            if matches!(cmd, Cmd::Gravity(_)) {
                let mut tau = DVector::zeros(tree.dof());
                tree.gravity_torques(&full, &g, &mut ws, &mut tau);
                let part: Vec<f64> = tau.rows(offset, n).iter().copied().collect();
                Ok(if as_json {
                    json!({"chain": e.chain, "q": q, "gravity": e.gravity, "tau": part}).to_string()
                } else {
                    part.iter()
                        .map(|x| format!("{x:+.6}"))
                        .collect::<Vec<_>>()
                        .join(" ")
                })
            } else {
                let mut m = DMatrix::zeros(tree.dof(), tree.dof());
                tree.mass_matrix(&full, &mut ws, &mut m);
                let block = m.view((offset, offset), (n, n)).into_owned();
                Ok(if as_json {
                    json!({"chain": e.chain, "q": q, "mass": matrix_json(&block)}).to_string()
                } else {
                    matrix_text(&block)
                })
            }
        }
        Cmd::Check { .. } => Err(usage("check takes no chain")),
    }
}
