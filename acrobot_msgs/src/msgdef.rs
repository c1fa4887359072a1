//! Complete message definitions in rosbag2's `ros2msg` form.
//!
//! A bag (MCAP `ros2msg` schema, rosbag2 `LocalMessageDefinitionSource`) stores, for a type `T`,
//! the text of `T`'s `.msg` file exactly as installed, followed by the text of every message type it
//! depends on, recursively, each once:
//!
//! ```text
//! full(T)   = text(T) ++ Σ_{D ∈ deps(T), D not seen} ( "\n" ++ "="×80 ++ "\n" ++ "MSG: " ++ D ++ "\n" ++ full(D) )
//! ```
//!
//! where `deps(T)` is the *sorted* set of non-primitive field types of `T`, written as they appear in
//! the field (`std_msgs/Header`; a bare `Foo` means `pkg(T)/Foo`), and "seen" is one set shared by
//! the whole expansion (depth first). This mirrors rosbag2's algorithm (a `std::set` of dependencies
//! found by the regex `(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+` outside comment lines), so our
//! schemas are the ones `ros2 bag record` would write for the same `.msg` files.
//!
//! This file is also compiled into the build script (`build.rs`), which expands every embedded
//! type at build time; it therefore depends on `std` only.

use std::collections::BTreeSet;
use std::fmt;

/// The delimiter line of 80 `=` (without the newline).
pub const DELIMITER: &str = "================================================================================";

/// rosbag2's recursion limit for dependency expansion.
pub const MAX_DEPTH: usize = 50;

/// The `.msg` primitive types (never dependencies).
pub const PRIMITIVE_TYPES: [&str; 14] = [
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64",
    "uint64", "string",
];

/// Why a complete definition could not be built.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DefinitionError {
    /// The type name is not `pkg/Type` or `pkg/msg/Type`.
    BadTypeName(String),
    /// No `.msg` text is known for this type.
    NotFound(String),
    /// The dependency chain is deeper than [`MAX_DEPTH`] (a cycle).
    TooDeep(String),
}

impl fmt::Display for DefinitionError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::BadTypeName(t) => write!(f, "message type name {t:?} is not pkg/Type or pkg/msg/Type"),
            Self::NotFound(t) => write!(f, "no .msg definition known for {t}"),
            Self::TooDeep(t) => write!(f, "dependency expansion of {t} exceeded depth {MAX_DEPTH} (cycle?)"),
        }
    }
}

impl std::error::Error for DefinitionError {}

/// Split `pkg/Type` or `pkg/msg/Type` into `(pkg, Type)`.
pub fn split_type_name(name: &str) -> Result<(&str, &str), DefinitionError> {
    let valid = |s: &str| {
        let mut c = s.chars();
        matches!(c.next(), Some(ch) if ch.is_ascii_alphabetic()) && c.all(|ch| ch.is_ascii_alphanumeric() || ch == '_')
    };
    let parts: Vec<&str> = name.split('/').collect();
    match parts.as_slice() {
        [p, t] if valid(p) && valid(t) => Ok((p, t)),
        [p, "msg", t] if valid(p) && valid(t) => Ok((p, t)),
        _ => Err(DefinitionError::BadTypeName(name.to_string())),
    }
}

fn is_type_char(c: char) -> bool {
    c.is_ascii_alphanumeric() || c == '_' || c == '/'
}

/// The sorted set of non-primitive field types in a `.msg` text, as rosbag2 finds them.
/// `package` qualifies bare type names (`Foo` → `package/Foo`).
pub fn parse_dependencies(text: &str, package: &str) -> BTreeSet<String> {
    let mut deps = BTreeSet::new();
    let lines: Vec<&str> = text.split('\n').collect();
    for (i, line) in lines.iter().enumerate() {
        let rest = line.trim_start();
        let end = rest.find(|c: char| !is_type_char(c)).unwrap_or(rest.len());
        let (ty, mut after) = rest.split_at(end);
        if ty.is_empty() {
            continue;
        }
        if let Some(stripped) = after.strip_prefix('[') {
            match stripped.find(']') {
                Some(close) => after = &stripped[close + 1..],
                None => continue,
            }
        }
        // `\s+` after the type: whitespace on the line, or the line break itself.
        let followed_by_space = after.starts_with(char::is_whitespace) || (after.is_empty() && i + 1 < lines.len());
        if !followed_by_space || PRIMITIVE_TYPES.contains(&ty) {
            continue;
        }
        if ty.contains('/') {
            deps.insert(ty.to_string());
        } else {
            deps.insert(format!("{package}/{ty}"));
        }
    }
    deps
}

/// The complete definition of `root` (`pkg/Type` or `pkg/msg/Type`), `lookup(pkg, Type)` giving a
/// type's `.msg` text.
pub fn full_text<'a, F>(root: &str, lookup: F) -> Result<String, DefinitionError>
where
    F: Fn(&str, &str) -> Option<&'a str>,
{
    let mut seen = BTreeSet::new();
    expand(root, &lookup, &mut seen, MAX_DEPTH)
}

fn expand<'a, F>(name: &str, lookup: &F, seen: &mut BTreeSet<String>, depth: usize) -> Result<String, DefinitionError>
where
    F: Fn(&str, &str) -> Option<&'a str>,
{
    if depth == 0 {
        return Err(DefinitionError::TooDeep(name.to_string()));
    }
    let (pkg, ty) = split_type_name(name)?;
    let text = lookup(pkg, ty).ok_or_else(|| DefinitionError::NotFound(name.to_string()))?;
    let mut out = text.to_string();
    for dep in parse_dependencies(text, pkg) {
        if seen.insert(dep.clone()) {
            out.push('\n');
            out.push_str(DELIMITER);
            out.push_str("\nMSG: ");
            out.push_str(&dep);
            out.push('\n');
            out.push_str(&expand(&dep, lookup, seen, depth - 1)?);
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dependencies_skip_comments_constants_and_primitives() {
        let text = "# std_msgs/Header in a comment\nuint8 A=1\nstd_msgs/Header header\n  Foo[] foos\nfloat64[3] v\nbuiltin_interfaces/Time[<=2] t # x\n";
        let deps: Vec<String> = parse_dependencies(text, "p").into_iter().collect();
        assert_eq!(deps, ["builtin_interfaces/Time", "p/Foo", "std_msgs/Header"]);
    }

    #[test]
    fn rosbag2_nested_example() {
        // rosbag2's own test: ComplexMsg with one BasicMsg field.
        let lookup = |p: &str, t: &str| match (p, t) {
            ("rosbag2_test_msgdefs", "ComplexMsg") => Some("rosbag2_test_msgdefs/BasicMsg b\n"),
            ("rosbag2_test_msgdefs", "BasicMsg") => Some("float32 c\n"),
            _ => None,
        };
        let full = full_text("rosbag2_test_msgdefs/msg/ComplexMsg", lookup).unwrap();
        let expected =
            format!("rosbag2_test_msgdefs/BasicMsg b\n\n{DELIMITER}\nMSG: rosbag2_test_msgdefs/BasicMsg\nfloat32 c\n");
        assert_eq!(full, expected);
    }

    #[test]
    fn errors_are_typed() {
        let none = |_: &str, _: &str| None::<&str>;
        assert_eq!(full_text("a/B", none), Err(DefinitionError::NotFound("a/B".into())));
        assert!(matches!(full_text("no_slash", none), Err(DefinitionError::BadTypeName(_))));
        assert!(matches!(full_text("a/srv/B", none), Err(DefinitionError::BadTypeName(_))));
        let cyclic = |_: &str, _: &str| Some("a/B b\n");
        // A self-reference is expanded once (the seen set), as rosbag2 does.
        assert_eq!(full_text("a/B", cyclic), Ok(format!("a/B b\n\n{DELIMITER}\nMSG: a/B\na/B b\n")));
    }
}
