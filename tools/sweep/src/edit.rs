//! Writing one value at a dotted path of a TOML document.
//!
//! The path's keys walk tables; a number walks into an array (`object.size.0`). Every step
//! but the last must exist. The last may be a new key of an existing table (a field the
//! base file leaves at its default); an existing value must keep its kind (a number stays a
//! number, an array an array), and an integer written where the file has a float becomes a
//! float (and an integral float where it has an integer an integer), so that the edited
//! file reads as the original would.

/// What a write did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wrote {
    /// an existing value was replaced
    Replaced,
    /// the key was new in its table
    Added,
}

fn kind(v: &toml::Value) -> &'static str {
    match v {
        toml::Value::String(_) => "a string",
        toml::Value::Integer(_) | toml::Value::Float(_) => "a number",
        toml::Value::Boolean(_) => "a boolean",
        toml::Value::Datetime(_) => "a date",
        toml::Value::Array(_) => "an array",
        toml::Value::Table(_) => "a table",
    }
}

/// `new` in the number types of `old` where they differ only in integer against float.
pub fn coerce(old: &toml::Value, new: &toml::Value) -> toml::Value {
    use toml::Value::{Array, Float, Integer};
    match (old, new) {
        (Float(_), Integer(i)) => Float(*i as f64),
        (Integer(_), Float(f)) if f.fract() == 0.0 && f.abs() < 9.0e15 => Integer(*f as i64),
        (Array(o), Array(n)) if !o.is_empty() => Array(
            n.iter()
                .enumerate()
                .map(|(i, x)| coerce(&o[i.min(o.len() - 1)], x))
                .collect(),
        ),
        _ => new.clone(),
    }
}

fn keys_of(t: &toml::Table) -> String {
    let keys: Vec<&str> = t.keys().map(|k| k.as_str()).collect();
    if keys.is_empty() {
        "it is empty".to_owned()
    } else {
        format!("its keys are: {}", keys.join(", "))
    }
}

fn place(done: &[&str]) -> String {
    if done.is_empty() {
        "the top level".to_owned()
    } else {
        format!("[{}]", done.join("."))
    }
}

/// Writes `value` at `path` (keys and array indices) in `doc`. The error says what does
/// not fit, naming the part of the path that exists.
pub fn set(doc: &mut toml::Table, path: &[&str], value: &toml::Value) -> Result<Wrote, String> {
    let mut root = toml::Value::Table(std::mem::take(doc));
    let wrote = set_value(&mut root, path, value);
    if let toml::Value::Table(t) = root {
        *doc = t;
    }
    wrote
}

fn set_value(root: &mut toml::Value, path: &[&str], value: &toml::Value) -> Result<Wrote, String> {
    let Some((last, walk)) = path.split_last() else {
        return Err("the target names no key".to_owned());
    };
    let mut cur = root;
    for (i, seg) in walk.iter().enumerate() {
        let done = &path[..i];
        cur = match cur {
            toml::Value::Table(t) => {
                let keys = keys_of(t);
                t.get_mut(*seg)
                    .ok_or_else(|| format!("{} has no key {seg:?} ({keys})", place(done)))?
            }
            toml::Value::Array(a) => {
                let k = index(seg, a.len(), done)?;
                &mut a[k]
            }
            other => return Err(scalar(done, other, seg)),
        };
    }
    let slot = match cur {
        toml::Value::Table(t) => match t.get_mut(*last) {
            Some(v) => v,
            None => {
                t.insert((*last).to_owned(), value.clone());
                return Ok(Wrote::Added);
            }
        },
        toml::Value::Array(a) => {
            let k = index(last, a.len(), walk)?;
            &mut a[k]
        }
        other => return Err(scalar(walk, other, last)),
    };
    if kind(slot) != kind(value) {
        return Err(format!(
            "{} is {} in the file, the sweep gives {} ({value})",
            place(path),
            kind(slot),
            kind(value)
        ));
    }
    *slot = coerce(slot, value);
    Ok(Wrote::Replaced)
}

/// Removes the key at `path` from its table; it must exist.
pub fn unset(doc: &mut toml::Table, path: &[&str]) -> Result<(), String> {
    let Some((last, walk)) = path.split_last() else {
        return Err("the target names no key".to_owned());
    };
    let mut cur = doc;
    for (i, seg) in walk.iter().enumerate() {
        let keys = keys_of(cur);
        cur = match cur.get_mut(*seg) {
            Some(toml::Value::Table(t)) => t,
            Some(other) => {
                return Err(format!(
                    "{} is {}, not a table: only a table's key can be removed",
                    place(&path[..=i]),
                    kind(other)
                ));
            }
            None => return Err(format!("{} has no key {seg:?} ({keys})", place(&path[..i]))),
        };
    }
    let keys = keys_of(cur);
    match cur.remove(*last) {
        Some(_) => Ok(()),
        None => Err(format!(
            "{} has no key {last:?} to remove ({keys})",
            place(walk)
        )),
    }
}

fn scalar(done: &[&str], v: &toml::Value, next: &str) -> String {
    format!(
        "{} is {}, not a table or an array: it has no {next:?}",
        place(done),
        kind(v)
    )
}

fn index(seg: &str, len: usize, done: &[&str]) -> Result<usize, String> {
    match seg.parse::<usize>() {
        Ok(k) if k < len => Ok(k),
        Ok(k) => Err(format!(
            "{} is an array of {len}: index {k} is out of range (0 to {})",
            place(done),
            len.saturating_sub(1)
        )),
        Err(_) => Err(format!(
            "{} is an array: {seg:?} is not an index (0 to {})",
            place(done),
            len.saturating_sub(1)
        )),
    }
}
