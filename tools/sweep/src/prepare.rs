//! Each run's files: edited copies of the files it changes and a copy of the base launch
//! file whose `[run.files]` are absolute paths (the originals, or the run's copies).
//!
//! Every run is edited in memory first ([`Base::edit`]), so that a target that does not
//! fit its file is reported before any run starts; [`Base::write`] then writes the folder.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::SweepError;
use crate::config::Sweep;
use crate::edit::{self, Wrote};
use crate::expand::RunPlan;

/// The base launch file and the files its runs may edit.
#[derive(Debug, Clone)]
pub struct Base {
    /// the launch file
    pub launch_path: PathBuf,
    launch: toml::Table,
    /// the `[run] clock` every run's launch file gets (`None`: the base file's)
    clock: Option<&'static str>,
    /// `[run.files]`, absolute
    pub files: BTreeMap<String, PathBuf>,
    docs: BTreeMap<String, toml::Table>,
}

/// A run's edited files, by `[run.files]` name, and the targets that were new keys.
#[derive(Debug, Clone)]
pub struct Edited {
    /// the edited documents
    pub docs: BTreeMap<String, toml::Table>,
    /// targets written as keys new to their table
    pub added: Vec<String>,
}

/// `p` without `..` where it exists, else absolute as it is.
fn absolute(p: &Path) -> PathBuf {
    p.canonicalize()
        .or_else(|_| std::path::absolute(p))
        .unwrap_or_else(|_| p.to_owned())
}

impl Base {
    /// Reads the sweep's launch file and resolves its `[run.files]`.
    pub fn load(sweep: &Sweep) -> Result<Base, SweepError> {
        let path = absolute(&sweep.launch);
        let text = std::fs::read_to_string(&path).map_err(|source| SweepError::Read {
            what: "launch file (the sweep file's `launch`)",
            path: path.clone(),
            source,
        })?;
        let launch: toml::Table = toml::from_str(&text).map_err(|e| SweepError::Parse {
            what: "launch file",
            path: path.clone(),
            message: e.to_string(),
        })?;
        let bad = |what: String| SweepError::Launch {
            path: path.clone(),
            what,
        };
        let run = launch
            .get("run")
            .and_then(|r| r.as_table())
            .ok_or_else(|| bad("has no [run] table".into()))?;
        if let Some(clock) = sweep.clock.launch_clock() {
            let base_clock = run.get("clock").and_then(|c| c.as_str()).unwrap_or("");
            if !matches!(base_clock, "lockstep" | "fused") {
                return Err(bad(format!(
                    "run.clock = {base_clock:?}: the sweep runs it with clock {clock:?}, which \
                     needs a simulated-time launch file (clock \"lockstep\" or \"fused\"); \
                     give the sweep clock = \"launch\" to run it as it is"
                )));
            }
        }
        let dir = path.parent().unwrap_or(Path::new("."));
        let mut files = BTreeMap::new();
        if let Some(f) = run.get("files") {
            let f = f
                .as_table()
                .ok_or_else(|| bad("run.files is not a table".into()))?;
            for (name, p) in f {
                let p = p
                    .as_str()
                    .ok_or_else(|| bad(format!("run.files.{name} = {p} is not a path")))?;
                let abs = absolute(&dir.join(p));
                if !abs.exists() {
                    return Err(bad(format!(
                        "run.files.{name} = {} does not exist",
                        abs.display()
                    )));
                }
                files.insert(name.clone(), abs);
            }
        }
        Ok(Base {
            launch_path: path,
            launch,
            clock: sweep.clock.launch_clock(),
            files,
            docs: BTreeMap::new(),
        })
    }

    fn doc(
        &mut self,
        sweep: &Sweep,
        from: &str,
        target: &str,
        name: &str,
    ) -> Result<&toml::Table, SweepError> {
        if !self.docs.contains_key(name) {
            let err = |file: PathBuf, what: String| SweepError::Target {
                path: sweep.path.clone(),
                setting: from.to_owned(),
                target: target.to_owned(),
                file,
                what,
            };
            let Some(file) = self.files.get(name) else {
                let names: Vec<&str> = self.files.keys().map(|k| k.as_str()).collect();
                return Err(err(
                    self.launch_path.clone(),
                    format!(
                        "the launch file's [run.files] has no {name:?} (it has: {})",
                        names.join(", ")
                    ),
                ));
            };
            let text = std::fs::read_to_string(file)
                .map_err(|e| err(file.clone(), format!("cannot read it: {e}")))?;
            let doc: toml::Table = toml::from_str(&text).map_err(|e| {
                err(
                    file.clone(),
                    format!("it is not a TOML file the sweep can edit: {e}"),
                )
            })?;
            self.docs.insert(name.to_owned(), doc);
        }
        Ok(&self.docs[name])
    }

    /// Applies a run's settings to copies of the files they name.
    pub fn edit(&mut self, sweep: &Sweep, run: &RunPlan) -> Result<Edited, SweepError> {
        let mut docs: BTreeMap<String, toml::Table> = BTreeMap::new();
        let mut added = Vec::new();
        for s in &run.sets {
            let (name, rest) = s.target.split_once('.').unwrap_or((s.target.as_str(), ""));
            if !docs.contains_key(name) {
                let d = self.doc(sweep, &s.from, &s.target, name)?.clone();
                docs.insert(name.to_owned(), d);
            }
            let path: Vec<&str> = rest.split('.').collect();
            let doc = docs.get_mut(name).expect("inserted above");
            match edit::set(doc, &path, &s.value) {
                Ok(Wrote::Replaced) => {}
                Ok(Wrote::Added) => added.push(s.target.clone()),
                Err(what) => {
                    return Err(SweepError::Target {
                        path: sweep.path.clone(),
                        setting: s.from.clone(),
                        target: s.target.clone(),
                        file: self.files[name].clone(),
                        what,
                    });
                }
            }
        }
        for (target, from) in &run.unset {
            let (name, rest) = target.split_once('.').unwrap_or((target.as_str(), ""));
            if !docs.contains_key(name) {
                let d = self.doc(sweep, from, target, name)?.clone();
                docs.insert(name.to_owned(), d);
            }
            let path: Vec<&str> = rest.split('.').collect();
            let doc = docs.get_mut(name).expect("inserted above");
            edit::unset(doc, &path).map_err(|what| SweepError::Target {
                path: sweep.path.clone(),
                setting: from.clone(),
                target: target.clone(),
                file: self.files[name].clone(),
                what,
            })?;
        }
        Ok(Edited { docs, added })
    }

    /// Writes a run's folder `dir`: the edited files and the launch file; returns the
    /// launch file's path.
    pub fn write(&self, edited: &Edited, dir: &Path) -> Result<PathBuf, SweepError> {
        std::fs::create_dir_all(dir)
            .map_err(SweepError::io(format!("creating {}", dir.display())))?;
        let mut files = toml::Table::new();
        for (name, orig) in &self.files {
            let path = match edited.docs.get(name) {
                Some(doc) => {
                    let ext = orig.extension().and_then(|e| e.to_str()).unwrap_or("toml");
                    let stem = if name == "launch" {
                        "file-launch"
                    } else {
                        name.as_str()
                    };
                    let p = dir.join(format!("{stem}.{ext}"));
                    write_toml(&p, doc)?;
                    p
                }
                None => orig.clone(),
            };
            files.insert(
                name.clone(),
                toml::Value::String(path.display().to_string()),
            );
        }
        let mut launch = self.launch.clone();
        if let Some(toml::Value::Table(run)) = launch.get_mut("run") {
            run.insert("files".into(), toml::Value::Table(files));
            if let Some(clock) = self.clock {
                run.insert("clock".into(), toml::Value::String(clock.into()));
            }
        }
        let p = dir.join("launch.toml");
        write_toml(&p, &launch)?;
        Ok(p)
    }
}

fn write_toml(path: &Path, doc: &toml::Table) -> Result<(), SweepError> {
    let text = toml::to_string(doc).map_err(|e| SweepError::Io {
        what: format!("writing {}", path.display()),
        source: std::io::Error::other(e),
    })?;
    std::fs::write(path, text).map_err(SweepError::io(format!("writing {}", path.display())))
}
