//! The layers a configuration is read from ([`sources`]), merged key by
//! key with the file each key came from ([`Layered`]).

use super::{Config, ConfigError, ConfigFile};
use crate::pipeline::geometry::Layout;
use std::collections::BTreeMap;
use std::ffi::OsString;
use std::path::{Path, PathBuf};

/// Where a configuration layer comes from, in increasing precedence.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Source {
    /// The file.
    pub path: PathBuf,
    /// How it was found: `/etc`, `$XDG_CONFIG_HOME`, `$MOCAS_CONFIG` or
    /// `--config`.
    pub found_by: &'static str,
    /// Whether it must exist (named explicitly) or is read only if present.
    pub required: bool,
}

/// The files a configuration is read from, lowest precedence first:
/// `/etc/mocas/config.toml`, `$XDG_CONFIG_HOME/mocas/config.toml` (or
/// `~/.config/...`), `$MOCAS_CONFIG`, then `--config`. `var` reads the
/// environment (a parameter so tests can give their own).
pub fn sources(explicit: Option<&Path>, var: &dyn Fn(&str) -> Option<OsString>) -> Vec<Source> {
    let mut out = vec![Source {
        path: PathBuf::from("/etc/mocas/config.toml"),
        found_by: "/etc",
        required: false,
    }];
    let xdg = var("XDG_CONFIG_HOME")
        .filter(|v| !v.is_empty())
        .map(PathBuf::from)
        .or_else(|| {
            var("HOME")
                .filter(|v| !v.is_empty())
                .map(|h| PathBuf::from(h).join(".config"))
        });
    if let Some(dir) = xdg {
        out.push(Source {
            path: dir.join("mocas").join("config.toml"),
            found_by: "$XDG_CONFIG_HOME",
            required: false,
        });
    }
    if let Some(p) = var("MOCAS_CONFIG").filter(|v| !v.is_empty()) {
        out.push(Source {
            path: PathBuf::from(p),
            found_by: "$MOCAS_CONFIG",
            required: true,
        });
    }
    if let Some(p) = explicit {
        out.push(Source {
            path: p.to_path_buf(),
            found_by: "--config",
            required: true,
        });
    }
    out
}

/// A configuration merged from its layers, with where each key came from.
#[derive(Clone, Debug)]
pub struct Layered {
    /// The validated result.
    pub config: Config,
    /// The files that were read, lowest precedence first.
    pub files: Vec<Source>,
    /// The effective configuration as TOML values (defaults included).
    pub effective: toml::Table,
    /// For each dotted key set by a file, the file (index into `files`).
    pub origin: BTreeMap<String, usize>,
}

impl Layered {
    /// Reads every layer that exists and merges them key by key: a key set
    /// in a later layer replaces the same key of an earlier one (tables
    /// merge, arrays and values replace). Each file must be valid on its
    /// own; the merged whole is validated again.
    pub fn load(sources: &[Source]) -> Result<Layered, ConfigError> {
        let mut files = Vec::new();
        let mut merged = toml::Table::new();
        let mut origin = BTreeMap::new();
        for source in sources {
            let text = match std::fs::read_to_string(&source.path) {
                Ok(t) => t,
                Err(e) if !source.required && e.kind() == std::io::ErrorKind::NotFound => continue,
                Err(e) => {
                    return Err(ConfigError {
                        file: source.path.clone(),
                        key: String::new(),
                        problem: format!("cannot read ({}): {e}", source.found_by),
                    })
                }
            };
            // On its own first, for messages with the file's line numbers.
            Config::from_toml_str(&text, &source.path)?;
            let table: toml::Table = text.parse().map_err(|e: toml::de::Error| ConfigError {
                file: source.path.clone(),
                key: String::new(),
                problem: e.message().to_string(),
            })?;
            merge(&mut merged, table, "", files.len(), &mut origin);
            files.push(source.clone());
        }
        let raw: ConfigFile = toml::Value::Table(merged.clone())
            .try_into()
            .map_err(|e: toml::de::Error| ConfigError {
                file: files
                    .last()
                    .map(|s| s.path.clone())
                    .unwrap_or_else(|| "<built-in>".into()),
                key: String::new(),
                problem: e.message().to_string(),
            })?;
        let file_of = |key: &str| {
            // "a.b[2].c" is set by whichever file set "a.b" or "a.b[2].c".
            let mut k = key.to_string();
            loop {
                if let Some(i) = origin.get(&k) {
                    return files[*i].path.clone();
                }
                match k.rfind(['.', '[']) {
                    Some(cut) => k.truncate(cut),
                    None => return PathBuf::from("<built-in>"),
                }
            }
        };
        let config = Config::validate(raw, &file_of)?;
        let mut effective = defaults_table();
        let mut ignored = BTreeMap::new();
        merge(&mut effective, merged, "", 0, &mut ignored);
        Ok(Layered {
            config,
            files,
            effective,
            origin,
        })
    }

    /// The effective configuration as TOML, each key followed by a comment
    /// naming its file (or `built-in`).
    pub fn annotated(&self) -> String {
        let mut out = String::from("# Effective mocas configuration; layers read, lowest precedence first:\n");
        if self.files.is_empty() {
            out.push_str("#   (none: built-in defaults)\n");
        }
        for s in &self.files {
            out.push_str(&format!("#   {} ({})\n", s.path.display(), s.found_by));
        }
        write_table(&mut out, &self.effective, "", &|key| match self.origin.get(key) {
            Some(i) => self.files[*i].path.display().to_string(),
            None => "built-in".to_string(),
        });
        out
    }
}

/// The defaults as a TOML table.
fn defaults_table() -> toml::Table {
    let defaults = ConfigFile {
        geometry: Some(Layout::default()),
        ..ConfigFile::default()
    };
    match toml::Table::try_from(defaults) {
        Ok(t) => t,
        Err(_) => toml::Table::new(),
    }
}

fn merge(into: &mut toml::Table, from: toml::Table, prefix: &str, layer: usize, origin: &mut BTreeMap<String, usize>) {
    for (key, value) in from {
        let path = if prefix.is_empty() {
            key.clone()
        } else {
            format!("{prefix}.{key}")
        };
        match (into.get_mut(&key), value) {
            (Some(toml::Value::Table(existing)), toml::Value::Table(table)) => {
                merge(existing, table, &path, layer, origin);
            }
            (_, toml::Value::Table(table)) => {
                let mut fresh = toml::Table::new();
                merge(&mut fresh, table, &path, layer, origin);
                into.insert(key, toml::Value::Table(fresh));
            }
            (_, value) => {
                // A replaced array's old per-element origins no longer hold.
                let stale: Vec<String> = origin
                    .range(path.clone()..)
                    .take_while(|(k, _)| k.starts_with(&path))
                    .map(|(k, _)| k.clone())
                    .filter(|k| k.len() > path.len() && k[path.len()..].starts_with(['.', '[']))
                    .collect();
                for k in stale {
                    origin.remove(&k);
                }
                origin.insert(path, layer);
                into.insert(key, value);
            }
        }
    }
}

fn write_table(out: &mut String, table: &toml::Table, prefix: &str, origin: &dyn Fn(&str) -> String) {
    let mut subtables = Vec::new();
    for (key, value) in table {
        let path = if prefix.is_empty() {
            key.clone()
        } else {
            format!("{prefix}.{key}")
        };
        match value {
            toml::Value::Table(t) => subtables.push((path, t)),
            v => out.push_str(&format!("{key} = {v}  # {}\n", origin(&path))),
        }
    }
    for (path, t) in subtables {
        out.push_str(&format!("\n[{path}]\n"));
        write_table(out, t, &path, origin);
    }
}
