//! Timing modes and shared settings helpers of the nodes.

use serde::{Deserialize, Serialize};

/// How the simulator advances time.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Timing {
    /// Each control step waits for the command answering the latest state
    /// (deterministic, as fast as the nodes answer).
    #[default]
    Lockstep,
    /// Wall-clock paced at one step per period; a missing command times out to zero torque.
    Realtime,
}

impl std::str::FromStr for Timing {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "lockstep" => Ok(Timing::Lockstep),
            "realtime" | "real_time" => Ok(Timing::Realtime),
            _ => Err(format!("timing `{s}`: expected lockstep or realtime")),
        }
    }
}

pub(crate) fn finite_pos(node: &str, name: &str, v: f64) -> Result<(), crate::RosError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(crate::RosError::Settings { node: node.into(), reason: format!("{name} = {v} must be finite and > 0") })
    }
}

pub(crate) fn finite_nonneg(node: &str, name: &str, v: f64) -> Result<(), crate::RosError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(crate::RosError::Settings { node: node.into(), reason: format!("{name} = {v} must be finite and >= 0") })
    }
}

/// A node's parameter table: the `--params` TOML file (if any) with `key=value`
/// overrides applied (`value` in TOML syntax, dotted keys for nested tables;
/// a bare word that is not valid TOML is taken as a string).
pub fn load_table(path: Option<&std::path::Path>, overrides: &[String]) -> Result<toml::Table, crate::RosError> {
    let mut table = match path {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .map_err(|e| crate::RosError::File { path: p.display().to_string(), reason: e.to_string() })?;
            text.parse::<toml::Table>()
                .map_err(|e| crate::RosError::File { path: p.display().to_string(), reason: e.to_string() })?
        }
        None => toml::Table::new(),
    };
    for o in overrides {
        let (k, v) = o.split_once('=').ok_or_else(|| crate::RosError::Settings {
            node: "-".into(),
            reason: format!("override `{o}` is not key=value"),
        })?;
        let value = format!("v = {v}")
            .parse::<toml::Table>()
            .ok()
            .and_then(|mut t| t.remove("v"))
            .unwrap_or_else(|| toml::Value::String(v.to_string()));
        let mut cur = &mut table;
        let parts: Vec<&str> = k.trim().split('.').collect();
        for p in &parts[..parts.len() - 1] {
            let entry = cur.entry(p.to_string()).or_insert_with(|| toml::Value::Table(toml::Table::new()));
            cur = entry.as_table_mut().ok_or_else(|| crate::RosError::Settings {
                node: "-".into(),
                reason: format!("override `{o}`: `{p}` is not a table"),
            })?;
        }
        cur.insert(parts[parts.len() - 1].to_string(), value);
    }
    Ok(table)
}

/// Deserialize a settings struct from a table (unknown keys are errors when the struct denies them).
pub fn from_table<T: serde::de::DeserializeOwned>(node: &str, table: toml::Table) -> Result<T, crate::RosError> {
    toml::Value::Table(table)
        .try_into()
        .map_err(|e: toml::de::Error| crate::RosError::Settings { node: node.into(), reason: e.to_string() })
}

/// Move the keys of `T`'s fields (as named by its default serialization) from `table` into a new table.
pub fn split_keys<T: serde::Serialize + Default>(table: &mut toml::Table) -> toml::Table {
    let keys: Vec<String> = match serde_json::to_value(T::default()) {
        Ok(serde_json::Value::Object(m)) => m.keys().cloned().collect(),
        _ => Vec::new(),
    };
    let mut out = toml::Table::new();
    for k in keys {
        if let Some(v) = table.remove(&k) {
            out.insert(k, v);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overrides_and_splitting() {
        let t = load_table(
            None,
            &["timing=\"realtime\"".into(), "duration=3".into(), "params.g=9.8".into(), "name=lqr".into()],
        )
        .unwrap();
        assert_eq!(t["timing"].as_str(), Some("realtime"));
        assert_eq!(t["duration"].as_integer(), Some(3));
        assert_eq!(t["params"]["g"].as_float(), Some(9.8));
        assert_eq!(t["name"].as_str(), Some("lqr"));
        assert!(load_table(None, &["novalue".into()]).is_err());
        let mut t = load_table(None, &["period=0.05".into(), "r=2.0".into()]).unwrap();
        #[derive(serde::Serialize, Default)]
        struct Node {
            period: f64,
        }
        let c = split_keys::<Node>(&mut t);
        assert!(c.contains_key("period") && !t.contains_key("period") && t.contains_key("r"));
    }
}
