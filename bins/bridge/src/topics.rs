//! The topics a bridge carries: `--export`/`--import`/`--exchange` values resolved against
//! the catalog ([`handarm_msgs::catalog::TOPICS`]), their Zenoh keys, and the bridges' control
//! keys.

use handarm_msgs::catalog::{Instances, MsgType, TOPICS};
use handarm_msgs::{FINGERS, ServiceNames};

use crate::BridgeError;

/// The first chunk of every key the bridge puts or subscribes to: `handarm/<domain>/<path>`.
pub const KEY_PREFIX: &str = "handarm";

/// A catalog topic of the run, resolved.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Crossing {
    /// path without the domain (`finger/2/tip_ref`)
    pub path: String,
    /// payload type
    pub msg: MsgType,
}

impl Crossing {
    /// The Zenoh key of the topic in `names`' domain: `handarm/<domain>/<path>`.
    pub fn key(&self, names: &ServiceNames) -> String {
        format!("{KEY_PREFIX}/{}", names.custom(&self.path))
    }
}

/// Whether `segment` fills the pattern segment `pattern` of a catalog path.
fn fills(pattern: &str, segment: &str, instances: Instances) -> bool {
    match (pattern, instances) {
        ("{i}", Instances::PerFinger) => segment
            .parse::<usize>()
            .is_ok_and(|i| i < FINGERS && segment == i.to_string()),
        ("{name}", Instances::PerProcess) => {
            !segment.is_empty()
                && segment
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
        }
        _ => pattern == segment,
    }
}

/// The catalog topic `value` names (`arm/joint_state`, `/finger/2/tip_ref`,
/// `status/llc-arm`; a leading `/`, as a recording writes it, may be given).
pub fn resolve(option: &'static str, value: &str) -> Result<Crossing, BridgeError> {
    let path = value.strip_prefix('/').unwrap_or(value);
    let segments: Vec<&str> = path.split('/').collect();
    for t in TOPICS {
        let pattern: Vec<&str> = t.path.split('/').collect();
        if pattern.len() == segments.len()
            && pattern
                .iter()
                .zip(&segments)
                .all(|(p, s)| fills(p, s, t.instances))
        {
            return Ok(Crossing {
                path: path.to_owned(),
                msg: t.msg,
            });
        }
    }
    Err(BridgeError::UnknownTopic {
        option,
        value: value.to_owned(),
        known: TOPICS
            .iter()
            .map(|t| match t.instances {
                Instances::PerFinger => format!("{} ({{i}} 0..{})", t.path, FINGERS - 1),
                _ => t.path.to_owned(),
            })
            .collect::<Vec<_>>()
            .join(", "),
    })
}

/// The topics of a bridge, resolved.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Topics {
    /// sent to the peer (`--export`)
    pub exports: Vec<Crossing>,
    /// received from the peer (`--import`)
    pub imports: Vec<Crossing>,
    /// both ways (`--exchange`)
    pub exchanges: Vec<Crossing>,
}

/// Resolves the three lists; a topic may be named once in all.
pub fn resolve_all(
    export: &[String],
    import: &[String],
    exchange: &[String],
) -> Result<Topics, BridgeError> {
    let mut seen: Vec<(String, &'static str)> = Vec::new();
    let mut one = |option: &'static str, list: &[String]| {
        let mut out = Vec::with_capacity(list.len());
        for v in list {
            let c = resolve(option, v)?;
            if let Some((_, first)) = seen.iter().find(|(p, _)| *p == c.path) {
                return Err(BridgeError::TwiceGiven {
                    option,
                    topic: c.path,
                    also: match *first {
                        f if f == option => "",
                        "export" => " with --export",
                        "import" => " with --import",
                        _ => " with --exchange",
                    },
                });
            }
            seen.push((c.path.clone(), option));
            out.push(c);
        }
        Ok(out)
    };
    Ok(Topics {
        exports: one("export", export)?,
        imports: one("import", import)?,
        exchanges: one("exchange", exchange)?,
    })
}

/// The chunk after `handarm/<domain>/` of the bridges' control keys; `@` makes it a
/// verbatim chunk in Zenoh, which no catalog path can be and no wildcard of a topic's
/// subscriber matches.
pub const CONTROL_CHUNK: &str = "@bridge";

/// The control key of the bridge `name` in `names`' domain:
/// `handarm/<domain>/@bridge/<name>` (its pings, pongs and bye, [`crate::wire::Control`]).
pub fn control_key(names: &ServiceNames, name: &str) -> String {
    format!("{KEY_PREFIX}/{}/{CONTROL_CHUNK}/{name}", names.domain())
}

/// The key every bridge's control frames match: `handarm/<domain>/@bridge/*`.
pub fn control_keys(names: &ServiceNames) -> String {
    control_key(names, "*")
}

/// The bridge name of a control key of `names`' domain.
pub fn control_sender<'a>(names: &ServiceNames, key: &'a str) -> Option<&'a str> {
    let prefix = format!("{KEY_PREFIX}/{}/{CONTROL_CHUNK}/", names.domain());
    key.strip_prefix(&prefix).filter(|n| !n.contains('/'))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn catalog_paths_resolve_to_their_types_and_keys() {
        let c = resolve("export", "arm/joint_state").unwrap();
        assert_eq!(c.msg, MsgType::ArmJointState);
        let names = ServiceNames::new("d1").unwrap();
        assert_eq!(c.key(&names), "handarm/d1/arm/joint_state");
        let f = resolve("import", "/finger/3/tip_ref").unwrap();
        assert_eq!(
            (f.path.as_str(), f.msg),
            ("finger/3/tip_ref", MsgType::FingertipRef)
        );
        let s = resolve("import", "status/llc-finger-2").unwrap();
        assert_eq!(s.msg, MsgType::ProcessStatus);
        assert_eq!(
            resolve("export", "system/estop").unwrap().msg,
            MsgType::EStop
        );
    }

    #[test]
    fn what_is_no_catalog_topic_is_refused_naming_the_catalog() {
        for bad in [
            "arm/nope",
            "finger/4/tip_ref",
            "finger/01/tip_ref",
            "finger/{i}/tip_ref",
            "",
            "status/",
        ] {
            let e = resolve("export", bad).unwrap_err().to_string();
            assert!(
                e.starts_with(&format!("--export {bad}: not a topic")),
                "{e}"
            );
            assert!(
                e.contains("arm/joint_state") && e.contains("finger/{i}/tip_ref ({i} 0..3)"),
                "{e}"
            );
        }
    }

    #[test]
    fn a_topic_is_named_once_in_export_import_and_exchange() {
        let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>();
        let e = resolve_all(&s(&["arm/joint_state"]), &s(&["/arm/joint_state"]), &[])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("--import arm/joint_state: already given with --export"),
            "{e}"
        );
        let e = resolve_all(&s(&["task/state", "task/state"]), &[], &[])
            .unwrap_err()
            .to_string();
        assert!(e.contains("--export task/state: already given;"), "{e}");
        let e = resolve_all(&[], &s(&["system/estop"]), &s(&["system/estop"]))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("--exchange system/estop: already given with --import"),
            "{e}"
        );
        let t = resolve_all(
            &s(&["task/state"]),
            &s(&["sim/truth"]),
            &s(&["system/estop"]),
        )
        .unwrap();
        assert_eq!(
            (t.exports.len(), t.imports.len(), t.exchanges[0].msg),
            (1, 1, MsgType::EStop)
        );
    }

    #[test]
    fn control_keys_name_their_bridge_and_no_topic() {
        let names = ServiceNames::new("d1").unwrap();
        let k = control_key(&names, "bridge-a");
        assert_eq!(k, "handarm/d1/@bridge/bridge-a");
        assert_eq!(control_sender(&names, &k), Some("bridge-a"));
        assert_eq!(control_keys(&names), "handarm/d1/@bridge/*");
        assert_eq!(control_sender(&names, "handarm/d1/arm/joint_state"), None);
        assert_eq!(control_sender(&names, "handarm/d2/@bridge/x"), None);
        assert!(resolve("export", "@bridge/x").is_err());
    }
}
