//! Rust code generation.
//!
//! Output layout under the output directory: `mod.rs` (one `pub mod` per package plus `TYPES`, a
//! registry of every type for tools that work on any message) and one `<package>.rs` per package
//! (dots in package names become `__`, the empty package becomes `nopackage`). Every array, fixed
//! or variable, is a `Vec`; its length is checked against the declared dimension when encoding.

use crate::ast::*;
use crate::schema_data;
use crate::Schema;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

/// One generated file: a path relative to the output directory and its contents.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GeneratedFile {
    pub path: String,
    pub contents: String,
}

const RUST_KEYWORDS: &[&str] = &[
    "as", "async", "await", "break", "const", "continue", "dyn", "else", "enum", "false", "fn",
    "for", "if", "impl", "in", "let", "loop", "match", "mod", "move", "mut", "pub", "ref",
    "return", "static", "struct", "trait", "true", "type", "unsafe", "use", "where", "while",
    "abstract", "become", "box", "do", "final", "gen", "macro", "override", "priv", "try",
    "typeof", "unsized", "virtual", "yield",
];
/// Keywords that cannot be raw identifiers.
const RESERVED: &[&str] = &["self", "Self", "super", "crate", "_"];

/// The Rust identifier for an LCM name, and whether serde needs a rename.
fn ident(name: &str) -> (String, bool) {
    if RESERVED.contains(&name) {
        (format!("{name}_"), true)
    } else if RUST_KEYWORDS.contains(&name) {
        (format!("r#{name}"), false)
    } else {
        (name.to_string(), false)
    }
}

/// The module name for a package.
pub fn package_module(package: &str) -> String {
    if package.is_empty() {
        "nopackage".to_string()
    } else {
        ident(&package.replace('.', "__")).0
    }
}

fn doc(out: &mut String, indent: &str, text: &str) {
    for line in text.lines() {
        if line.is_empty() {
            let _ = writeln!(out, "{indent}///");
        } else {
            let _ = writeln!(out, "{indent}/// {line}");
        }
    }
}

fn raw_string(text: &str) -> String {
    let mut hashes = 1;
    while text.contains(&format!("\"{}", "#".repeat(hashes))) {
        hashes += 1;
    }
    let h = "#".repeat(hashes);
    format!("r{h}\"{text}\"{h}")
}

fn prim_rust(p: Primitive) -> &'static str {
    match p {
        Primitive::Int8 => "i8",
        Primitive::Int16 => "i16",
        Primitive::Int32 => "i32",
        Primitive::Int64 => "i64",
        Primitive::Byte => "u8",
        Primitive::Float => "f32",
        Primitive::Double => "f64",
        Primitive::String => "String",
        Primitive::Boolean => "bool",
    }
}

struct Ctx<'a> {
    schema: &'a Schema,
    package: &'a str,
}

impl Ctx<'_> {
    fn type_path(&self, t: &TypeName) -> String {
        let short = ident(&t.short).0;
        if t.package == self.package {
            short
        } else {
            format!("super::{}::{short}", package_module(&t.package))
        }
    }

    fn scalar_type(&self, ty: &MemberType) -> String {
        match ty {
            MemberType::Primitive(p) => prim_rust(*p).to_string(),
            MemberType::Named(t) => self.type_path(t),
        }
    }

    fn full_type(&self, m: &Member) -> String {
        let mut t = self.scalar_type(&m.ty);
        for _ in &m.dims {
            t = format!("Vec<{t}>");
        }
        t
    }

    fn is_enum(&self, t: &TypeName) -> bool {
        self.schema.find_enum(&t.full()).is_some()
    }

    fn encode_scalar(&self, ty: &MemberType, e: &str, field: &str) -> String {
        match ty {
            MemberType::Primitive(Primitive::String) => {
                format!("w.string(Self::TYPE_NAME, \"{field}\", {e})?;")
            }
            MemberType::Primitive(Primitive::Byte) => format!("w.u8(*{e});"),
            MemberType::Primitive(p) => format!("w.{}(*{e});", prim_rust(*p)),
            MemberType::Named(_) => format!("({e}).encode_body(w)?;"),
        }
    }

    fn encode_member(
        &self,
        m: &Member,
        e: &str,
        dims: &[Dim],
        depth: usize,
        out: &mut String,
        indent: usize,
    ) {
        let pad = "    ".repeat(indent);
        let Some((d, rest)) = dims.split_first() else {
            let _ = writeln!(out, "{pad}{}", self.encode_scalar(&m.ty, e, &m.name));
            return;
        };
        let (declared, label) = match d {
            Dim::Const { size, literal } => (format!("{size}"), literal.clone()),
            Dim::Var { member } => (format!("self.{} as i64", ident(member).0), member.clone()),
        };
        let _ = writeln!(
            out,
            "{pad}codec::check_len(Self::TYPE_NAME, \"{}\", \"{label}\", {declared}, ({e}).len())?;",
            m.name
        );
        if rest.is_empty() {
            let fast = match &m.ty {
                MemberType::Primitive(Primitive::Byte) => Some("bytes".to_string()),
                MemberType::Primitive(Primitive::Boolean) => Some("bool_slice".to_string()),
                MemberType::Primitive(Primitive::String) => None,
                MemberType::Primitive(p) => Some(format!("{}_slice", prim_rust(*p))),
                MemberType::Named(_) => None,
            };
            if let Some(f) = fast {
                let _ = writeln!(out, "{pad}w.{f}({e});");
                return;
            }
        }
        let v = format!("v{depth}");
        let _ = writeln!(out, "{pad}for {v} in ({e}).iter() {{");
        self.encode_member(m, &v, rest, depth + 1, out, indent + 1);
        let _ = writeln!(out, "{pad}}}");
    }

    fn decode_scalar(&self, ty: &MemberType) -> String {
        match ty {
            MemberType::Primitive(Primitive::String) => "r.string()?".into(),
            MemberType::Primitive(Primitive::Byte) => "r.u8()?".into(),
            MemberType::Primitive(p) => format!("r.{}()?", prim_rust(*p)),
            MemberType::Named(t) => format!("<{} as Message>::decode_body(r)?", self.type_path(t)),
        }
    }

    fn decode_member(&self, m: &Member, dims: &[Dim]) -> String {
        let Some((d, rest)) = dims.split_first() else {
            return self.decode_scalar(&m.ty);
        };
        let count = match d {
            Dim::Const { size, .. } => format!("{size}usize"),
            Dim::Var { member } => {
                format!(
                    "codec::dim(Self::TYPE_NAME, \"{}\", m_{member} as i64)?",
                    m.name
                )
            }
        };
        if rest.is_empty() {
            let fast = match &m.ty {
                MemberType::Primitive(Primitive::Byte) => Some("bytes_vec".to_string()),
                MemberType::Primitive(Primitive::Boolean) => Some("bool_vec".to_string()),
                MemberType::Primitive(Primitive::String) => None,
                MemberType::Primitive(p) => Some(format!("{}_vec", prim_rust(*p))),
                MemberType::Named(_) => None,
            };
            if let Some(f) = fast {
                return format!("r.{f}({count})?");
            }
        }
        let min = match (&m.ty, rest.is_empty()) {
            (MemberType::Primitive(p), true) => p.min_encoded_size(),
            _ => 1,
        };
        format!(
            "{{ let n = {count}; let mut v = Vec::with_capacity(r.capacity_for(n, {min})); for _ in 0..n {{ v.push({}); }} v }}",
            self.decode_member(m, rest)
        )
    }

    fn default_member(dims: &[Dim]) -> String {
        match dims.split_first() {
            None => "Default::default()".into(),
            Some((Dim::Var { .. }, _)) => "Vec::new()".into(),
            Some((Dim::Const { size, .. }, rest)) => {
                format!("vec![{}; {size}]", Self::default_member(rest))
            }
        }
    }

    fn emit_struct(&self, s: &StructDef, source_const: &str, schema_const: &str, out: &mut String) {
        let name = ident(&s.name.short).0;
        if let Some(c) = &s.comment {
            doc(out, "", c);
            let _ = writeln!(out, "///");
        }
        let _ = writeln!(out, "/// LCM type `{}`.", s.name.full());
        let _ = writeln!(
            out,
            "#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]"
        );
        let _ = writeln!(out, "#[serde(default, deny_unknown_fields)]");
        let _ = writeln!(out, "pub struct {name} {{");
        for m in &s.members {
            if let Some(c) = &m.comment {
                doc(out, "    ", c);
            }
            let (id, rename) = ident(&m.name);
            if rename {
                let _ = writeln!(out, "    #[serde(rename = \"{}\")]", m.name);
            }
            let _ = writeln!(out, "    pub {id}: {},", self.full_type(m));
        }
        let _ = writeln!(out, "}}\n");

        if !s.constants.is_empty() {
            let _ = writeln!(out, "impl {name} {{");
            for c in &s.constants {
                if let Some(d) = &c.comment {
                    doc(out, "    ", d);
                }
                let value = match c.value {
                    ConstValue::Int(v) => format!("{v}"),
                    ConstValue::Float(v) if c.ty == Primitive::Float => format!("{:?}", v as f32),
                    ConstValue::Float(v) => format!("{v:?}"),
                };
                let _ = writeln!(
                    out,
                    "    pub const {}: {} = {value};",
                    ident(&c.name).0,
                    prim_rust(c.ty)
                );
            }
            let _ = writeln!(out, "}}\n");
        }

        let _ = writeln!(out, "impl Default for {name} {{");
        let _ = writeln!(out, "    fn default() -> Self {{");
        let _ = writeln!(out, "        Self {{");
        for m in &s.members {
            let _ = writeln!(
                out,
                "            {}: {},",
                ident(&m.name).0,
                Self::default_member(&m.dims)
            );
        }
        let _ = writeln!(out, "        }}\n    }}\n}}\n");

        let _ = writeln!(out, "impl Message for {name} {{");
        let _ = writeln!(
            out,
            "    const TYPE_NAME: &'static str = \"{}\";",
            s.name.full()
        );
        let _ = writeln!(
            out,
            "    const FINGERPRINT: u64 = {:#018x};",
            self.schema.fingerprint(&s.name)
        );
        let _ = writeln!(out, "    const SOURCE: &'static str = {source_const};");
        let _ = writeln!(out, "    const LCM_SCHEMA: &'static str = {schema_const};");
        let json = schema_data::json_schema(self.schema, s).to_string();
        let _ = writeln!(
            out,
            "    const JSON_SCHEMA: Option<&'static str> = Some({});",
            raw_string(&json)
        );
        let _ = writeln!(
            out,
            "    const UTIME_FIRST: bool = {};\n",
            schema_data::starts_with_utime(self.schema, s)
        );
        let _ = writeln!(
            out,
            "    fn encode_body(&self, w: &mut Writer) -> Result<(), EncodeError> {{"
        );
        if s.members.is_empty() {
            let _ = writeln!(out, "        let _ = w;");
        }
        for m in &s.members {
            let e = format!("&self.{}", ident(&m.name).0);
            self.encode_member(m, &e, &m.dims, 0, out, 2);
        }
        let _ = writeln!(out, "        Ok(())\n    }}\n");
        let _ = writeln!(
            out,
            "    fn decode_body(r: &mut Reader<'_>) -> Result<Self, DecodeError> {{"
        );
        if s.members.is_empty() {
            let _ = writeln!(out, "        let _ = r;");
        }
        for m in &s.members {
            let _ = writeln!(
                out,
                "        let m_{} = {};",
                m.name,
                self.decode_member(m, &m.dims)
            );
        }
        let _ = writeln!(out, "        Ok(Self {{");
        for m in &s.members {
            let _ = writeln!(out, "            {}: m_{},", ident(&m.name).0, m.name);
        }
        let _ = writeln!(out, "        }})\n    }}\n}}\n");
        let _ = self.is_enum(&s.name);
    }

    fn emit_enum(&self, e: &EnumDef, source_const: &str, out: &mut String) {
        let name = ident(&e.name.short).0;
        if let Some(c) = &e.comment {
            doc(out, "", c);
            let _ = writeln!(out, "///");
        }
        let _ = writeln!(
            out,
            "/// LCM enum `{}` (encoded as an int32).",
            e.name.full()
        );
        let _ = writeln!(out, "#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize)]");
        let _ = writeln!(out, "#[serde(transparent)]");
        let _ = writeln!(out, "pub struct {name}(pub i32);\n");
        let _ = writeln!(out, "impl {name} {{");
        for v in &e.values {
            let _ = writeln!(
                out,
                "    pub const {}: {name} = {name}({});",
                ident(&v.name).0,
                v.value
            );
        }
        let _ = writeln!(out, "}}\n");
        let _ = writeln!(out, "impl Message for {name} {{");
        let _ = writeln!(
            out,
            "    const TYPE_NAME: &'static str = \"{}\";",
            e.name.full()
        );
        let _ = writeln!(
            out,
            "    const FINGERPRINT: u64 = {:#018x};",
            self.schema.fingerprint(&e.name)
        );
        let _ = writeln!(out, "    const SOURCE: &'static str = {source_const};");
        // An enum's schema text is its file alone.
        let _ = writeln!(out, "    const LCM_SCHEMA: &'static str = {source_const};");
        let _ = writeln!(out, "    const JSON_SCHEMA: Option<&'static str> = None;");
        let _ = writeln!(out, "    const UTIME_FIRST: bool = false;\n");
        let _ = writeln!(
            out,
            "    fn encode_body(&self, w: &mut Writer) -> Result<(), EncodeError> {{"
        );
        let _ = writeln!(out, "        w.i32(self.0);\n        Ok(())\n    }}\n");
        let _ = writeln!(
            out,
            "    fn decode_body(r: &mut Reader<'_>) -> Result<Self, DecodeError> {{"
        );
        let _ = writeln!(out, "        Ok(Self(r.i32()?))\n    }}\n}}\n");
    }
}

fn display_path(p: &Path) -> String {
    p.to_string_lossy().replace('\\', "/")
}

/// Generate Rust for every type in the schema. `runtime` is the path of the runtime crate
/// (`apprentice_lcm` for crates that depend on it).
pub fn generate(schema: &Schema, runtime: &str) -> Vec<GeneratedFile> {
    let mut by_package: BTreeMap<String, Vec<&SourceFile>> = BTreeMap::new();
    for f in &schema.files {
        let mut pkgs: Vec<&str> = f
            .structs
            .iter()
            .map(|s| s.name.package.as_str())
            .chain(f.enums.iter().map(|e| e.name.package.as_str()))
            .collect();
        pkgs.sort();
        pkgs.dedup();
        for p in pkgs {
            by_package.entry(p.to_string()).or_default().push(f);
        }
    }

    let mut files = Vec::new();
    let mut registry = Vec::new();
    for (package, sources) in &by_package {
        let module = package_module(package);
        let ctx = Ctx { schema, package };
        let mut out = String::new();
        let _ = writeln!(out, "// Generated by `apprentice lcm gen` from:");
        for f in sources {
            let _ = writeln!(out, "//   {}", display_path(&f.path));
        }
        let _ = writeln!(
            out,
            "// Do not edit: change the .lcm files and regenerate (tools/regen-lcmtypes.sh).\n"
        );
        let _ = writeln!(
            out,
            "#![allow(non_camel_case_types, clippy::all, unused_imports)]\n"
        );
        let _ = writeln!(
            out,
            "use {runtime}::codec::{{self, DecodeError, EncodeError, Message, Reader, Writer}};\n"
        );
        for (i, f) in sources.iter().enumerate() {
            let _ = writeln!(out, "/// Source of `{}`.", display_path(&f.path));
            let _ = writeln!(
                out,
                "pub const LCM_SOURCE_{i}: &str = {};\n",
                raw_string(&f.text)
            );
            if f.structs.is_empty() {
                continue;
            }
            let text = schema_data::lcm_schema(schema, f);
            let _ = writeln!(
                out,
                "/// MCAP `lcm` schema data of the structs in `{}`: the file and the files of the types they use.",
                display_path(&f.path)
            );
            if text == f.text {
                let _ = writeln!(out, "pub const LCM_SCHEMA_{i}: &str = LCM_SOURCE_{i};\n");
            } else {
                let _ = writeln!(
                    out,
                    "pub const LCM_SCHEMA_{i}: &str = {};\n",
                    raw_string(&text)
                );
            }
        }
        for (i, f) in sources.iter().enumerate() {
            let c = format!("LCM_SOURCE_{i}");
            let sc = format!("LCM_SCHEMA_{i}");
            for s in f.structs.iter().filter(|s| &s.name.package == package) {
                ctx.emit_struct(s, &c, &sc, &mut out);
                registry.push(format!("{module}::{}", ident(&s.name.short).0));
            }
            for e in f.enums.iter().filter(|e| &e.name.package == package) {
                ctx.emit_enum(e, &c, &mut out);
                registry.push(format!("{module}::{}", ident(&e.name.short).0));
            }
        }
        files.push(GeneratedFile {
            path: format!("{module}.rs"),
            contents: out,
        });
    }

    let mut root = String::new();
    let _ = writeln!(root, "// Generated by `apprentice lcm gen`. Do not edit: change the .lcm files and regenerate.\n");
    for package in by_package.keys() {
        let _ = writeln!(root, "pub mod {};", package_module(package));
    }
    let _ = writeln!(
        root,
        "\n/// Every generated type, for tools that handle any message (spy, pub, loggers)."
    );
    let _ = writeln!(
        root,
        "pub static TYPES: &[{runtime}::registry::TypeInfo] = &["
    );
    for r in &registry {
        let _ = writeln!(root, "    {runtime}::registry::TypeInfo::of::<{r}>(),");
    }
    let _ = writeln!(root, "];");
    files.push(GeneratedFile {
        path: "mod.rs".into(),
        contents: root,
    });
    files
}
