//! REP-2011 type descriptions and their RIHS01 hashes.
//!
//! Since Iron, every ROS 2 endpoint carries a *type hash* (rmw puts `typehash=RIHS01_<hex>;` into the
//! DDS USER_DATA QoS, rosbag2 stores it per topic): a SHA-256 over a canonical form of the type's
//! `type_description_interfaces/msg/TypeDescription`, i.e.
//!
//! ```text
//! TypeDescription = { type_description:             IndividualTypeDescription(T),
//!                     referenced_type_descriptions: [IndividualTypeDescription(D) for D in refs*(T), sorted by name] }
//! IndividualTypeDescription = { type_name: "pkg/msg/Type", fields: [Field] }     (constants are not fields)
//! Field     = { name, type: FieldType }                                          (default_value removed)
//! FieldType = { type_id, capacity, string_capacity, nested_type_name }
//! RIHS01(T) = "RIHS01_" ++ hex(sha256(json(TypeDescription)))
//! ```
//!
//! where `refs*(T)` is the transitive closure of the nested types of `T` (without `T`), and `json`
//! is Python's `json.dumps(d, ensure_ascii=True, separators=(", ", ": "), sort_keys=False)`:
//! keys in the order above, `", "` between items and `": "` after keys, no other whitespace. This
//! is `calculate_type_hash` of `rosidl_generator_type_description` (and rcl's
//! `rcl_calculate_type_hash`, which reproduces that JSON with libyaml).
//!
//! `type_id` follows `type_description_interfaces/msg/FieldType`: the element's base id
//! ([`field_type`]) plus 48 for a fixed array `T[N]` (capacity N), 96 for a bounded sequence
//! `T[<=N]` (capacity N), 144 for an unbounded sequence `T[]`. `string<=N` is a bounded string with
//! `string_capacity` N. Field types come from the `.msg` text the way `rosidl_adapter` maps them to
//! IDL (`char` → `uint8`, `byte` → `octet`, `float32` → `float`, ...). A message without fields gets
//! rosidl's placeholder member `uint8 structure_needs_at_least_one_member`.
//!
//! The hashes of the embedded types ([`type_hash`]) are computed from the same `.msg` texts that
//! [`crate::msgdef`] expands; `tests/tests/msgs_type_hash.rs` checks them against rosbags'
//! `Typestore.hash_rihs01`, against rosidl's own generator and against the hashes Jazzy ships in
//! `share/<pkg>/msg/<Type>.json`.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use sha2::{Digest, Sha256};

use crate::msgdef::{split_type_name, DefinitionError, MAX_DEPTH};

/// `type_description_interfaces/msg/FieldType` constants (base ids and the container offsets).
pub mod field_type {
    pub const NOT_SET: u8 = 0;
    pub const NESTED_TYPE: u8 = 1;
    pub const INT8: u8 = 2;
    pub const UINT8: u8 = 3;
    pub const INT16: u8 = 4;
    pub const UINT16: u8 = 5;
    pub const INT32: u8 = 6;
    pub const UINT32: u8 = 7;
    pub const INT64: u8 = 8;
    pub const UINT64: u8 = 9;
    pub const FLOAT: u8 = 10;
    pub const DOUBLE: u8 = 11;
    pub const LONG_DOUBLE: u8 = 12;
    pub const CHAR: u8 = 13;
    pub const WCHAR: u8 = 14;
    pub const BOOLEAN: u8 = 15;
    pub const BYTE: u8 = 16;
    pub const STRING: u8 = 17;
    pub const WSTRING: u8 = 18;
    pub const FIXED_STRING: u8 = 19;
    pub const FIXED_WSTRING: u8 = 20;
    pub const BOUNDED_STRING: u8 = 21;
    pub const BOUNDED_WSTRING: u8 = 22;
    /// Added to the element id for `T[N]`.
    pub const ARRAY_OFFSET: u8 = 48;
    /// Added to the element id for `T[<=N]`.
    pub const BOUNDED_SEQUENCE_OFFSET: u8 = 96;
    /// Added to the element id for `T[]`.
    pub const UNBOUNDED_SEQUENCE_OFFSET: u8 = 144;
}

/// The RIHS01 prefix (version 1 of the ROS Interface Hashing Standard).
pub const RIHS01_PREFIX: &str = "RIHS01_";

/// Why a type description or hash could not be made.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TypeHashError {
    /// The name is not `pkg/Type` / `pkg/msg/Type`, or no `.msg` text is known for it.
    #[error(transparent)]
    Definition(#[from] DefinitionError),
    /// A `.msg` line rosidl would reject.
    #[error("{type_name} line {line}: {reason}")]
    Parse { type_name: String, line: usize, reason: String },
    /// More than [`MAX_DEPTH`] distinct referenced types (runaway lookup).
    #[error("type description of {0} references more than {MAX_DEPTH} types")]
    TooManyTypes(String),
}

/// `type_description_interfaces/msg/FieldType` (without its default value).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FieldType {
    pub type_id: u8,
    pub capacity: u64,
    pub string_capacity: u64,
    /// `pkg/msg/Type` for nested types (also for arrays / sequences of them), else empty.
    pub nested_type_name: String,
}

/// `type_description_interfaces/msg/Field` (the `default_value` is not part of the hash).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Field {
    pub name: String,
    pub field_type: FieldType,
}

/// `type_description_interfaces/msg/IndividualTypeDescription`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct IndividualTypeDescription {
    /// `pkg/msg/Type`.
    pub type_name: String,
    pub fields: Vec<Field>,
}

/// `type_description_interfaces/msg/TypeDescription`: the type and every type it references.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TypeDescription {
    pub type_description: IndividualTypeDescription,
    /// Transitive closure of nested types, sorted by `type_name`, each once.
    pub referenced_type_descriptions: Vec<IndividualTypeDescription>,
}

fn primitive_id(base: &str) -> Option<u8> {
    use field_type::*;
    // rosidl_adapter's MSG_TYPE_TO_IDL, then rosidl_generator_type_description's id of the IDL type.
    Some(match base {
        "bool" => BOOLEAN,
        "byte" => BYTE,
        "char" => UINT8,
        "float32" => FLOAT,
        "float64" => DOUBLE,
        "int8" => INT8,
        "uint8" => UINT8,
        "int16" => INT16,
        "uint16" => UINT16,
        "int32" => INT32,
        "uint32" => UINT32,
        "int64" => INT64,
        "uint64" => UINT64,
        "string" => STRING,
        "wstring" => WSTRING,
        _ => return None,
    })
}

fn is_ident(s: &str) -> bool {
    let mut c = s.chars();
    matches!(c.next(), Some(ch) if ch.is_ascii_alphabetic()) && c.all(|ch| ch.is_ascii_alphanumeric() || ch == '_')
}

/// The [`FieldType`] of a `.msg` field type string such as `float64[]`, `string<=8[3]` or
/// `std_msgs/Header`; `package` qualifies a bare nested type name (`Foo` → `package/msg/Foo`).
pub fn parse_field_type(ty: &str, package: &str) -> Result<FieldType, String> {
    use field_type::*;
    let (base, offset, capacity) = match ty.find('[') {
        None => (ty, 0, 0),
        Some(open) => {
            let inner = ty[open + 1..].strip_suffix(']').ok_or_else(|| format!("`{ty}`: unterminated `[`"))?;
            let bound = |s: &str| s.parse::<u64>().map_err(|_| format!("`{ty}`: bad array bound `{s}`"));
            let (offset, capacity) = if inner.is_empty() {
                (UNBOUNDED_SEQUENCE_OFFSET, 0)
            } else if let Some(n) = inner.strip_prefix("<=") {
                (BOUNDED_SEQUENCE_OFFSET, bound(n)?)
            } else {
                (ARRAY_OFFSET, bound(inner)?)
            };
            (&ty[..open], offset, capacity)
        }
    };
    let (id, string_capacity, nested) = if let Some((s, n)) = base.split_once("<=") {
        let id = match s {
            "string" => BOUNDED_STRING,
            "wstring" => BOUNDED_WSTRING,
            _ => return Err(format!("`{ty}`: only strings take an upper bound")),
        };
        let n = n.parse::<u64>().map_err(|_| format!("`{ty}`: bad string bound `{n}`"))?;
        (id, n, String::new())
    } else if let Some(id) = primitive_id(base) {
        (id, 0, String::new())
    } else {
        let (pkg, name) = match base.split_once('/') {
            Some((p, n)) => (p, n),
            None => (package, base),
        };
        if !is_ident(pkg) || !is_ident(name) {
            return Err(format!("`{ty}` is neither a primitive type nor pkg/Type"));
        }
        (NESTED_TYPE, 0, format!("{pkg}/msg/{name}"))
    };
    Ok(FieldType { type_id: id + offset, capacity, string_capacity, nested_type_name: nested })
}

/// The fields of one `.msg` text (constants skipped, comments and default values dropped), as
/// `rosidl_adapter.parser.parse_message_string` reads them.
pub fn parse_fields(type_name: &str, text: &str, package: &str) -> Result<Vec<Field>, TypeHashError> {
    let mut fields = Vec::new();
    for (k, raw) in text.split('\n').enumerate() {
        let err = |reason: String| TypeHashError::Parse { type_name: type_name.to_string(), line: k + 1, reason };
        let line = raw.replace('\t', " ");
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let (ty, rest) = line.split_once(' ').ok_or_else(|| err(format!("`{line}` has a type but no name")))?;
        let rest = rest.trim_start();
        if rest.contains('=') {
            continue; // a constant: not a field of the type description
        }
        let name = rest.split(' ').next().unwrap_or(rest);
        if !is_ident(name) {
            return Err(err(format!("bad field name `{name}`")));
        }
        let field_type = parse_field_type(ty, package).map_err(err)?;
        fields.push(Field { name: name.to_string(), field_type });
    }
    if fields.is_empty() {
        let placeholder =
            FieldType { type_id: field_type::UINT8, capacity: 0, string_capacity: 0, nested_type_name: String::new() };
        fields.push(Field { name: "structure_needs_at_least_one_member".into(), field_type: placeholder });
    }
    Ok(fields)
}

/// The type description of `root` (`pkg/Type` or `pkg/msg/Type`), `lookup(pkg, Type)` giving each
/// type's `.msg` text.
pub fn type_description_with<'a, F>(root: &str, lookup: F) -> Result<TypeDescription, TypeHashError>
where
    F: Fn(&str, &str) -> Option<&'a str>,
{
    let describe = |name: &str| -> Result<IndividualTypeDescription, TypeHashError> {
        let (pkg, ty) = split_type_name(name)?;
        let full = format!("{pkg}/msg/{ty}");
        let text = lookup(pkg, ty).ok_or_else(|| DefinitionError::NotFound(full.clone()))?;
        Ok(IndividualTypeDescription { fields: parse_fields(&full, text, pkg)?, type_name: full })
    };
    let main = describe(root)?;
    let mut refs: BTreeMap<String, IndividualTypeDescription> = BTreeMap::new();
    let mut queue: Vec<String> = main.fields.iter().map(|f| f.field_type.nested_type_name.clone()).collect();
    while let Some(name) = queue.pop() {
        if name.is_empty() || name == main.type_name || refs.contains_key(&name) {
            continue;
        }
        if refs.len() >= MAX_DEPTH {
            return Err(TypeHashError::TooManyTypes(main.type_name));
        }
        let d = describe(&name)?;
        queue.extend(d.fields.iter().map(|f| f.field_type.nested_type_name.clone()));
        refs.insert(name, d);
    }
    Ok(TypeDescription { type_description: main, referenced_type_descriptions: refs.into_values().collect() })
}

/// A JSON string literal as Python's `json.dumps(..., ensure_ascii=True)` writes it.
fn json_str(out: &mut String, s: &str) {
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\r' => out.push_str("\\r"),
            '\t' => out.push_str("\\t"),
            '\u{8}' => out.push_str("\\b"),
            '\u{c}' => out.push_str("\\f"),
            c if (c as u32) < 0x20 || (c as u32) > 0x7e => {
                let mut buf = [0u16; 2];
                for unit in c.encode_utf16(&mut buf) {
                    let _ = write!(out, "\\u{unit:04x}");
                }
            }
            c => out.push(c),
        }
    }
    out.push('"');
}

fn json_individual(out: &mut String, d: &IndividualTypeDescription) {
    out.push_str("{\"type_name\": ");
    json_str(out, &d.type_name);
    out.push_str(", \"fields\": [");
    for (i, f) in d.fields.iter().enumerate() {
        if i > 0 {
            out.push_str(", ");
        }
        out.push_str("{\"name\": ");
        json_str(out, &f.name);
        let t = &f.field_type;
        let _ = write!(
            out,
            ", \"type\": {{\"type_id\": {}, \"capacity\": {}, \"string_capacity\": {}, \"nested_type_name\": ",
            t.type_id, t.capacity, t.string_capacity
        );
        json_str(out, &t.nested_type_name);
        out.push_str("}}");
    }
    out.push_str("]}");
}

impl TypeDescription {
    /// The canonical JSON that is hashed (see the module docs).
    pub fn hashable_json(&self) -> String {
        let mut out = String::from("{\"type_description\": ");
        json_individual(&mut out, &self.type_description);
        out.push_str(", \"referenced_type_descriptions\": [");
        for (i, d) in self.referenced_type_descriptions.iter().enumerate() {
            if i > 0 {
                out.push_str(", ");
            }
            json_individual(&mut out, d);
        }
        out.push_str("]}");
        out
    }

    /// `RIHS01_` + the lower-case hex SHA-256 of [`Self::hashable_json`].
    pub fn rihs01(&self) -> String {
        let digest = Sha256::digest(self.hashable_json().as_bytes());
        let mut s = String::with_capacity(RIHS01_PREFIX.len() + 64);
        s.push_str(RIHS01_PREFIX);
        for b in digest {
            let _ = write!(s, "{b:02x}");
        }
        s
    }
}

/// The `.msg` text of an embedded type (`pkg`, `Type`).
fn embedded_text(pkg: &str, ty: &str) -> Option<&'static str> {
    crate::all_msg_texts().into_iter().find(|(p, t, _)| *p == pkg && *t == ty).map(|(_, _, text)| text)
}

/// The type description of an embedded type (ROS name `pkg/msg/Type` or `pkg/Type`, or DDS name).
pub fn type_description(type_name: &str) -> Result<TypeDescription, TypeHashError> {
    let ros = crate::type_info(type_name).map(|i| i.ros_type).unwrap_or(type_name);
    type_description_with(ros, embedded_text)
}

/// The RIHS01 hash (`RIHS01_<64 hex>`) of an embedded type, by ROS or DDS name.
pub fn type_hash(type_name: &str) -> Result<String, TypeHashError> {
    type_description(type_name).map(|d| d.rihs01())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn field_types_follow_rosidl_constants() {
        let t = |s: &str| parse_field_type(s, "p").unwrap();
        assert_eq!(t("float64").type_id, field_type::DOUBLE);
        assert_eq!(t("char").type_id, field_type::UINT8, "msg char is IDL uint8");
        assert_eq!(t("byte").type_id, field_type::BYTE);
        let a = t("float64[3]");
        assert_eq!((a.type_id, a.capacity), (11 + 48, 3));
        let b = t("bool[<=4]");
        assert_eq!((b.type_id, b.capacity), (15 + 96, 4));
        assert_eq!(t("string[]").type_id, 17 + 144);
        let s = t("string<=8[2]");
        assert_eq!((s.type_id, s.capacity, s.string_capacity), (21 + 48, 2, 8));
        let n = t("Foo[]");
        assert_eq!((n.type_id, n.nested_type_name.as_str()), (1 + 144, "p/msg/Foo"));
        assert_eq!(t("std_msgs/Header").nested_type_name, "std_msgs/msg/Header");
        assert!(parse_field_type("float64[x]", "p").is_err());
        assert!(parse_field_type("int32<=3", "p").is_err());
        assert!(parse_field_type("a/b/c", "p").is_err());
    }

    #[test]
    fn fields_skip_constants_comments_and_defaults() {
        let f = parse_fields("p/msg/T", "# c\nuint8 A=1\nint32 x 5 # default\n\tstring s\n", "p").unwrap();
        let names: Vec<&str> = f.iter().map(|f| f.name.as_str()).collect();
        assert_eq!(names, ["x", "s"]);
        let e = parse_fields("p/msg/T", "int32\n", "p").unwrap_err();
        assert!(matches!(e, TypeHashError::Parse { line: 1, .. }), "{e}");
        let empty = parse_fields("p/msg/E", "# only constants\nint8 K=1\n", "p").unwrap();
        assert_eq!(empty[0].name, "structure_needs_at_least_one_member");
    }

    #[test]
    fn header_json_is_rosidl_canonical_form() {
        let d = type_description("std_msgs/msg/Header").unwrap();
        let expected = concat!(
            r#"{"type_description": {"type_name": "std_msgs/msg/Header", "fields": ["#,
            r#"{"name": "stamp", "type": {"type_id": 1, "capacity": 0, "string_capacity": 0, "#,
            r#""nested_type_name": "builtin_interfaces/msg/Time"}}, "#,
            r#"{"name": "frame_id", "type": {"type_id": 17, "capacity": 0, "string_capacity": 0, "#,
            r#""nested_type_name": ""}}]}, "referenced_type_descriptions": ["#,
            r#"{"type_name": "builtin_interfaces/msg/Time", "fields": ["#,
            r#"{"name": "sec", "type": {"type_id": 6, "capacity": 0, "string_capacity": 0, "nested_type_name": ""}}, "#,
            r#"{"name": "nanosec", "type": {"type_id": 7, "capacity": 0, "string_capacity": 0, "#,
            r#""nested_type_name": ""}}]}]}"#
        );
        assert_eq!(d.hashable_json(), expected);
        assert!(d.rihs01().starts_with(RIHS01_PREFIX) && d.rihs01().len() == 71);
    }

    #[test]
    fn every_embedded_type_hashes_and_lookups_fail_typed() {
        for info in crate::all_types() {
            let h = type_hash(info.ros_type).unwrap();
            assert_eq!(type_hash(info.dds_type).unwrap(), h);
        }
        let js = type_description("sensor_msgs/JointState").unwrap();
        let refs: Vec<&str> = js.referenced_type_descriptions.iter().map(|d| d.type_name.as_str()).collect();
        assert_eq!(refs, ["builtin_interfaces/msg/Time", "std_msgs/msg/Header"]);
        assert!(matches!(type_hash("nope/msg/X"), Err(TypeHashError::Definition(DefinitionError::NotFound(_)))));
        assert!(matches!(type_hash("bad name"), Err(TypeHashError::Definition(DefinitionError::BadTypeName(_)))));
    }

    #[test]
    fn json_strings_escape_like_python() {
        let mut s = String::new();
        json_str(&mut s, "a\"b\\c\u{1}é😀");
        assert_eq!(s, r#""a\"b\\c\u0001\u00e9\ud83d\ude00""#);
    }
}
