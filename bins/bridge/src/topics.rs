//! The topics a bridge carries: `--export`/`--import` values resolved against the catalog
//! ([`handarm_msgs::catalog::TOPICS`]), and their Zenoh keys.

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

/// Resolves both lists; a topic may be named once in all.
pub fn resolve_all(
    export: &[String],
    import: &[String],
) -> Result<(Vec<Crossing>, Vec<Crossing>), BridgeError> {
    let mut seen: Vec<(String, &'static str)> = Vec::new();
    let mut one = |option: &'static str, list: &[String]| {
        let mut out = Vec::with_capacity(list.len());
        for v in list {
            let c = resolve(option, v)?;
            if let Some((_, first)) = seen.iter().find(|(p, _)| *p == c.path) {
                return Err(BridgeError::TwiceGiven {
                    option,
                    topic: c.path,
                    also: match (*first, option) {
                        ("export", "import") => " with --export",
                        ("import", "export") => " with --import",
                        _ => "",
                    },
                });
            }
            seen.push((c.path.clone(), option));
            out.push(c);
        }
        Ok(out)
    };
    let e = one("export", export)?;
    let i = one("import", import)?;
    Ok((e, i))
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
    fn a_topic_crosses_once_in_one_direction() {
        let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>();
        let e = resolve_all(&s(&["arm/joint_state"]), &s(&["/arm/joint_state"]))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("--import arm/joint_state: already given with --export"),
            "{e}"
        );
        let e = resolve_all(&s(&["task/state", "task/state"]), &[])
            .unwrap_err()
            .to_string();
        assert!(e.contains("--export task/state: already given;"), "{e}");
        let (ex, im) = resolve_all(&s(&["task/state"]), &s(&["sim/truth"])).unwrap();
        assert_eq!((ex.len(), im.len()), (1, 1));
    }
}
