//! TOML: reading a file into [`Params`] (with the line of every problem,
//! from the toml crate's spans) and writing [`Params::to_toml_string`],
//! which reads back to the same bits.

use std::path::{Path, PathBuf};

use super::Params;
use super::error::{Location, ParamError};
use super::meta::{META, Problem, Raw, TABLES, closest, meta, suggest_key};
use super::validate::first_violation;

/// 1-based line of a byte offset.
fn line_at(s: &str, offset: usize) -> usize {
    let end = offset.min(s.len());
    s.as_bytes()[..end].iter().filter(|&&b| b == b'\n').count() + 1
}

fn syntax_error(s: &str, origin: &str, e: &toml::de::Error) -> ParamError {
    ParamError::Syntax {
        at: Location::new(origin, e.span().map(|r| line_at(s, r.start))),
        message: e.message().trim().to_string(),
    }
}

/// Line numbers of tables and keys, from the toml crate's spans.
struct Lines<'a> {
    src: &'a str,
    de: toml::de::DeTable<'a>,
}

impl Lines<'_> {
    fn of(&self, table: &str, key: Option<&str>) -> Option<usize> {
        let (tk, tv) = self.de.iter().find(|(k, _)| k.get_ref() == table)?;
        let Some(key) = key else {
            return Some(line_at(self.src, tk.span().start));
        };
        let toml::de::DeValue::Table(t) = tv.get_ref() else {
            return None;
        };
        let (k, _) = t.iter().find(|(k, _)| k.get_ref() == key)?;
        Some(line_at(self.src, k.span().start))
    }

    /// The value of `table.key` as written in the file, if it is there.
    fn value_text(&self, table: &str, key: &str) -> Option<&str> {
        let (_, tv) = self.de.iter().find(|(k, _)| k.get_ref() == table)?;
        let toml::de::DeValue::Table(t) = tv.get_ref() else {
            return None;
        };
        let (_, v) = t.iter().find(|(k, _)| k.get_ref() == key)?;
        self.src.get(v.span()).map(str::trim)
    }
}

enum Item<'a> {
    Table(&'a str),
    TopValue(&'a str, &'a toml::Value),
    Key(&'a str, &'a str, &'a toml::Value),
}

pub(super) fn parse_toml(
    s: &str,
    origin: &str,
    base: Option<&Path>,
) -> Result<(Params, Vec<String>), ParamError> {
    let de = toml::de::DeTable::parse(s).map_err(|e| syntax_error(s, origin, &e))?;
    let lines = Lines {
        src: s,
        de: de.into_inner(),
    };
    let doc: toml::Table = s.parse().map_err(|e| syntax_error(s, origin, &e))?;

    // Every table and key with its line, in file order, so the first
    // problem reported is the first in the file.
    let mut items: Vec<(usize, Item)> = Vec::new();
    for (tname, tval) in &doc {
        let tline = lines.of(tname, None).unwrap_or(usize::MAX);
        match tval {
            toml::Value::Table(t) => {
                items.push((tline, Item::Table(tname)));
                for (k, v) in t {
                    let line = lines.of(tname, Some(k)).unwrap_or(tline);
                    items.push((line, Item::Key(tname, k, v)));
                }
            }
            v => items.push((tline, Item::TopValue(tname, v))),
        }
    }
    items.sort_by_key(|(line, _)| *line);

    let at = |line: usize| Location::new(origin, (line != usize::MAX).then_some(line));
    let mut p = Params::default();
    let (mut input_given, mut output_given) = (false, false);
    for (line, item) in items {
        match item {
            Item::Table(t) => {
                if !TABLES.contains(&t) {
                    return Err(ParamError::UnknownTable {
                        at: at(line),
                        table: t.to_string(),
                        suggestion: closest(t, TABLES).map(|s| format!("[{s}]")),
                    });
                }
            }
            Item::TopValue(name, v) => {
                if TABLES.contains(&name) {
                    return Err(ParamError::WrongType {
                        at: at(line),
                        key: name.to_string(),
                        expected: "a table",
                        found: v.to_string(),
                    });
                }
                return Err(ParamError::UnknownKey {
                    at: at(line),
                    key: name.to_string(),
                    suggestion: suggest_key(None, name),
                });
            }
            Item::Key(t, k, v) => {
                if !TABLES.contains(&t) {
                    continue; // reported with its table, which sorts first
                }
                let Some(m) = meta(t, k) else {
                    return Err(ParamError::UnknownKey {
                        at: at(line),
                        key: format!("{t}.{k}"),
                        suggestion: suggest_key(Some(t), k),
                    });
                };
                let written = || match lines.value_text(t, k) {
                    Some(w) => w.to_string(),
                    None => v.to_string(),
                };
                m.apply(&mut p, &Raw::from_toml(v)).map_err(|e| match e {
                    Problem::WrongType(expected) => ParamError::WrongType {
                        at: at(line),
                        key: m.toml_key(),
                        expected,
                        found: written(),
                    },
                    Problem::OutOfRange(range) => ParamError::OutOfRange {
                        at: at(line),
                        key: m.toml_key(),
                        value: written(),
                        range,
                    },
                })?;
                input_given |= m.name == "input" && t == "run";
                output_given |= m.name == "output" && t == "run";
            }
        }
    }
    if let Some(v) = first_violation(&p) {
        let m = v.meta();
        let line = lines.of(m.table, Some(m.name));
        return Err(v.into_error(Location::new(origin, line), m.toml_key()));
    }
    if let Some(base) = base {
        if input_given {
            p.run.input = p.run.input.map(|i| resolve(base, &i));
        }
        if output_given {
            p.run.output = resolve(base, &p.run.output);
        }
    }
    Ok((p, Vec::new()))
}

/// `path` relative to `base` unless it is absolute.
pub(super) fn resolve(base: &Path, path: &Path) -> PathBuf {
    if path.is_absolute() {
        path.to_path_buf()
    } else {
        base.join(path)
    }
}

impl Params {
    /// The parameters as TOML that [`Params::from_toml_str`] reads back to
    /// the same values (floats are written with the shortest text that
    /// reads back to the same bits). Unset optional values are written as
    /// comments. Paths that are not UTF-8 are written lossily.
    pub fn to_toml_string(&self) -> String {
        let mut out =
            String::from("# benzine parameters (`benzine params --explain` describes each)\n");
        for table in TABLES {
            out.push_str(&format!("\n[{table}]\n"));
            for m in META.iter().filter(|m| m.table == table) {
                match m.value_toml(self) {
                    Some(v) => out.push_str(&format!("{} = {v}  # {}\n", m.name, m.unit)),
                    None => {
                        out.push_str(&format!("# {}: not set ({})\n", m.name, m.none_meaning()))
                    }
                }
            }
        }
        out
    }
}

impl Params {
    /// Sets one parameter from the command line (`benzine run FILE --set
    /// gas.kernel=wendland_c4`, as SWIFT's `-P` does): `assignment` is
    /// `table.key=value`, the value written as in TOML (a bare word is taken
    /// as a string). The key and value are checked as a file's are, and
    /// then the rules between values; errors name `origin` (e.g. `--set`)
    /// and the key.
    pub fn set(&mut self, assignment: &str, origin: &str) -> Result<(), ParamError> {
        let at = || Location::new(origin, None);
        let Some((key, text)) = assignment.split_once('=') else {
            return Err(ParamError::Syntax {
                at: at(),
                message: format!("`{assignment}` is not of the form table.key=value"),
            });
        };
        let (key, text) = (key.trim(), text.trim());
        let Some((t, k)) = key.split_once('.') else {
            return Err(ParamError::UnknownKey {
                at: at(),
                key: key.to_string(),
                suggestion: suggest_key(None, key),
            });
        };
        if !TABLES.contains(&t) {
            return Err(ParamError::UnknownTable {
                at: at(),
                table: t.to_string(),
                suggestion: closest(t, TABLES).map(|s| format!("[{s}]")),
            });
        }
        let Some(m) = meta(t, k) else {
            return Err(ParamError::UnknownKey {
                at: at(),
                key: key.to_string(),
                suggestion: suggest_key(Some(t), k),
            });
        };
        // The value as TOML reads it; a bare word is a string.
        let value = match format!("v = {text}").parse::<toml::Table>() {
            Ok(mut doc) => doc
                .remove("v")
                .unwrap_or(toml::Value::String(text.to_string())),
            Err(_) => toml::Value::String(text.to_string()),
        };
        m.apply(self, &Raw::from_toml(&value))
            .map_err(|e| match e {
                Problem::WrongType(expected) => ParamError::WrongType {
                    at: at(),
                    key: m.toml_key(),
                    expected,
                    found: text.to_string(),
                },
                Problem::OutOfRange(range) => ParamError::OutOfRange {
                    at: at(),
                    key: m.toml_key(),
                    value: text.to_string(),
                    range,
                },
            })?;
        if let Some(v) = first_violation(self) {
            let m = v.meta();
            return Err(v.into_error(at(), m.toml_key()));
        }
        Ok(())
    }
}
