//! The `fmuResourceLocation` URI and the start values the exporter stores beside it.
//!
//! Accepted forms: `file:///abs/path`, `file:/abs/path`, `file://localhost/abs/path`
//! (RFC 8089), with percent-escapes (`%20`) decoded; a plain absolute path is taken as
//! it is. A NULL or empty location means "no resources": the compiled start values are
//! used.

use crate::description::{ModelMeta, Start, VarType};
use percent_encoding::percent_decode_str;
use std::collections::BTreeMap;
use std::path::PathBuf;

/// Name of the start-value file in `resources/`.
pub const START_VALUES_FILE: &str = "start_values.toml";

/// Turns a resource location into a directory path.
pub fn resource_dir(uri: &str) -> Result<PathBuf, String> {
    let rest = if let Some(r) = uri.strip_prefix("file://") {
        // file:///abs or file://localhost/abs; any other host is not a local file.
        if r.starts_with('/') {
            r.to_string()
        } else if let Some(r) = r.strip_prefix("localhost").filter(|r| r.starts_with('/')) {
            r.to_string()
        } else {
            return Err(format!(
                "resource location {uri:?} names a remote host; expected file:///absolute/path"
            ));
        }
    } else if let Some(r) = uri.strip_prefix("file:") {
        r.to_string()
    } else if uri.starts_with('/') {
        uri.to_string()
    } else {
        return Err(format!("resource location {uri:?} is not a file URI; expected file:///absolute/path"));
    };
    let decoded = percent_decode_str(&rest)
        .decode_utf8()
        .map_err(|_| format!("resource location {uri:?} is not valid UTF-8 after percent-decoding"))?;
    let path = PathBuf::from(drive_path(&decoded, cfg!(windows)));
    if !path.is_absolute() {
        return Err(format!(
            "resource location {uri:?} is not an absolute path; expected file:///absolute/path (a relative path would depend on the working directory)"
        ));
    }
    Ok(path)
}

/// On Windows `file:///C:/dir` (and `file:/C:/dir`) names `C:/dir`: the '/' before the
/// drive letter is dropped.
fn drive_path(decoded: &str, windows: bool) -> String {
    match decoded.as_bytes() {
        [b'/', d, b':', ..] if windows && d.is_ascii_alphabetic() => decoded[1..].to_string(),
        _ => decoded.to_string(),
    }
}

/// Start values of one model as the exporter writes them: `model = "<id>"` and a
/// `[start]` table of `name = value`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct StartValues {
    pub values: BTreeMap<String, Start>,
}

impl StartValues {
    /// Renders the file for `model`. Values must have been checked.
    pub fn render(model: &ModelMeta, values: &BTreeMap<String, Start>) -> String {
        let mut s = format!(
            "# Start values of {} written by the exporter; read at instantiation.\nmodel = \"{}\"\n\n[start]\n",
            model.model_identifier, model.model_identifier
        );
        for (k, v) in values {
            // Quoted: names like `plant.mass` are one key, not a dotted path.
            s.push_str(&format!("{k:?} = {v}\n"));
        }
        s
    }

    /// Parses the file and checks it belongs to `model` and names only its parameters
    /// with values of the right type and range.
    pub fn parse(model: &ModelMeta, text: &str) -> Result<Self, String> {
        let table: toml::Table =
            toml::from_str(text).map_err(|e| format!("{START_VALUES_FILE} is not valid TOML: {e}"))?;
        match table.get("model").and_then(|v| v.as_str()) {
            Some(m) if m == model.model_identifier => {}
            Some(m) => {
                return Err(format!(
                    "{START_VALUES_FILE} belongs to model {m}, but the GUID given is the one of {}",
                    model.model_identifier
                ))
            }
            None => return Err(format!("{START_VALUES_FILE} has no model = \"...\" entry")),
        }
        let mut values = BTreeMap::new();
        if let Some(start) = table.get("start") {
            let start =
                start.as_table().ok_or_else(|| format!("{START_VALUES_FILE}: [start] must be a table"))?;
            for (k, v) in start {
                values.insert(k.clone(), check_value(model, k, v)?);
            }
        }
        Ok(StartValues { values })
    }
}

/// Checks one `name = value` against the model's variables: it must be a parameter,
/// have the variable's type and lie in its range.
pub fn check_value(model: &ModelMeta, name: &str, value: &toml::Value) -> Result<Start, String> {
    let Some(var) = model.by_name(name) else {
        let names: Vec<&str> = model.variables.iter().filter(|v| v.is_parameter()).map(|v| v.name).collect();
        return Err(format!(
            "{} has no parameter {name}; expected one of: {}",
            model.model_identifier,
            names.join(", ")
        ));
    };
    if !var.is_parameter() {
        return Err(format!(
            "{}.{name} is a {} variable, not a parameter; only parameters take start values",
            model.model_identifier,
            var.causality.name()
        ));
    }
    let start = match (var.ty, value) {
        (VarType::Real, toml::Value::Float(x)) => Start::Real(*x),
        (VarType::Real, toml::Value::Integer(i)) => Start::Real(*i as f64),
        (VarType::Integer, toml::Value::Integer(i)) => Start::Integer(
            i32::try_from(*i).map_err(|_| format!("{name} = {i} does not fit a 32-bit Integer"))?,
        ),
        (VarType::Enumeration, toml::Value::Integer(i)) => Start::Integer(
            i32::try_from(*i).map_err(|_| format!("{name} = {i} does not fit a 32-bit Integer"))?,
        ),
        (VarType::Enumeration, toml::Value::String(s)) => {
            let en = model.enumerations.iter().find(|e| Some(e.name) == var.declared_type);
            let item = en.and_then(|e| e.items.iter().find(|(n, _, _)| n == s));
            match item {
                Some((_, v, _)) => Start::Integer(*v as i32),
                None => {
                    let names: Vec<&str> =
                        en.map(|e| e.items.iter().map(|(n, _, _)| *n).collect()).unwrap_or_default();
                    return Err(format!(
                        "{name} = {s:?} is not an item; expected one of {}",
                        names.join(", ")
                    ));
                }
            }
        }
        (VarType::Boolean, toml::Value::Boolean(b)) => Start::Boolean(*b),
        (ty, v) => {
            return Err(format!(
                "{name} must be a{} {} value, found {} {v}",
                if ty == VarType::Integer { "n" } else { "" },
                match ty {
                    VarType::Real => "Real (number)",
                    VarType::Integer => "Integer",
                    VarType::Enumeration => "Enumeration (item name or integer)",
                    VarType::Boolean => "Boolean (true or false)",
                },
                v.type_str()
            ))
        }
    };
    match start {
        Start::Real(x) if !x.is_finite() => {
            return Err(format!("{name} = {x} is not finite; expected a finite number"));
        }
        Start::Real(x) => var.check_range(x)?,
        Start::Integer(i) => var.check_range(f64::from(i))?,
        Start::Boolean(_) => {}
    }
    Ok(start)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resource_uris() {
        assert_eq!(resource_dir("file:///tmp/a%20b/resources").unwrap(), PathBuf::from("/tmp/a b/resources"));
        assert_eq!(resource_dir("file:/tmp/x").unwrap(), PathBuf::from("/tmp/x"));
        assert_eq!(resource_dir("file://localhost/tmp/x").unwrap(), PathBuf::from("/tmp/x"));
        assert_eq!(resource_dir("/tmp/x").unwrap(), PathBuf::from("/tmp/x"));
        assert!(resource_dir("file://server/share").is_err());
        assert!(resource_dir("file://localhostevil/tmp").is_err());
        assert!(resource_dir("file:relative/dir").is_err());
        assert!(resource_dir("file:").is_err());
        assert_eq!(drive_path("/C:/Users/a b/resources", true), "C:/Users/a b/resources");
        assert_eq!(drive_path("/C:/x", false), "/C:/x");
        assert_eq!(drive_path("/tmp/x", true), "/tmp/x");
        assert!(resource_dir("http://x/y").is_err());
    }
}
