//! The LCM type language: parser, fingerprints and a Rust code generator.
//!
//! ```
//! use apprentice_lcmgen::Schema;
//! let src = "package demo; struct vector_3d_t { double x; double y; double z; }";
//! let schema = Schema::from_sources(&[("demo.lcm", src)]).unwrap();
//! let s = schema.find_struct("demo.vector_3d_t").unwrap();
//! assert_eq!(schema.fingerprint(&s.name), 0xae7e5fba5eeca11e);
//! ```

pub mod ast;
pub mod emit_rust;
pub mod hash;
pub mod parse;
pub mod sample;
pub mod schema_data;

use ast::*;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

pub use parse::ParseError;

#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("cannot read {}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error(transparent)]
    Parse(#[from] ParseError),
    #[error("{}: duplicate type {name} (first declared in {})", file.display(), first.display())]
    DuplicateType {
        name: String,
        file: PathBuf,
        first: PathBuf,
    },
}

/// A set of parsed, resolved `.lcm` files.
#[derive(Debug, Clone)]
pub struct Schema {
    pub files: Vec<SourceFile>,
}

impl Schema {
    /// Read and parse files, then check that every referenced type is declared.
    pub fn from_paths<P: AsRef<Path>>(paths: &[P]) -> Result<Schema, Error> {
        let mut files = Vec::new();
        for p in paths {
            let path = p.as_ref();
            let text = std::fs::read_to_string(path).map_err(|source| Error::Io {
                path: path.to_path_buf(),
                source,
            })?;
            files.push(parse::parse_str(path, &text)?);
        }
        Schema::resolve(files)
    }

    /// Parse in-memory sources given as (file name, text).
    pub fn from_sources(sources: &[(&str, &str)]) -> Result<Schema, Error> {
        let mut files = Vec::new();
        for (name, text) in sources {
            files.push(parse::parse_str(Path::new(name), text)?);
        }
        Schema::resolve(files)
    }

    fn resolve(files: Vec<SourceFile>) -> Result<Schema, Error> {
        let mut seen: BTreeMap<String, PathBuf> = BTreeMap::new();
        for f in &files {
            let names = f
                .structs
                .iter()
                .map(|s| &s.name)
                .chain(f.enums.iter().map(|e| &e.name));
            for n in names {
                if let Some(first) = seen.insert(n.full(), f.path.clone()) {
                    return Err(Error::DuplicateType {
                        name: n.full(),
                        file: f.path.clone(),
                        first,
                    });
                }
            }
        }
        let schema = Schema { files };
        for f in &schema.files {
            for s in &f.structs {
                for m in &s.members {
                    if let MemberType::Named(t) = &m.ty {
                        if schema.find_struct(&t.full()).is_none()
                            && schema.find_enum(&t.full()).is_none()
                        {
                            return Err(Error::Parse(ParseError {
                                file: f.path.clone(),
                                line: m.line,
                                col: m.col,
                                message: format!(
                                    "member '{}' of {} has unknown type {} (declare it in one of the files given)",
                                    m.name, s.name, t
                                ),
                            }));
                        }
                    }
                }
            }
        }
        Ok(schema)
    }

    pub fn structs(&self) -> impl Iterator<Item = &StructDef> {
        self.files.iter().flat_map(|f| f.structs.iter())
    }

    pub fn enums(&self) -> impl Iterator<Item = &EnumDef> {
        self.files.iter().flat_map(|f| f.enums.iter())
    }

    pub fn find_struct(&self, full: &str) -> Option<&StructDef> {
        self.structs().find(|s| s.name.full() == full)
    }

    pub fn find_enum(&self, full: &str) -> Option<&EnumDef> {
        self.enums().find(|e| e.name.full() == full)
    }

    /// The source file that declares a struct or enum.
    pub fn file_of(&self, name: &TypeName) -> Option<&SourceFile> {
        self.files.iter().find(|f| {
            f.structs.iter().any(|s| &s.name == name) || f.enums.iter().any(|e| &e.name == name)
        })
    }

    /// The fingerprint that goes on the wire (what generated code calls `_get_packed_fingerprint`
    /// / `LCM_FINGERPRINT`): recursive over member types, rotated. For enums, the enum hash.
    pub fn fingerprint(&self, name: &TypeName) -> u64 {
        self.hash_recursive(name, &mut Vec::new())
    }

    fn hash_recursive(&self, name: &TypeName, parents: &mut Vec<TypeName>) -> u64 {
        if let Some(e) = self.find_enum(&name.full()) {
            return hash::enum_hash(e);
        }
        let Some(s) = self.find_struct(&name.full()) else {
            return 0;
        };
        if parents.contains(name) {
            return 0;
        }
        parents.push(name.clone());
        let mut h = hash::struct_base_hash(s);
        for m in &s.members {
            if let MemberType::Named(t) = &m.ty {
                h = h.wrapping_add(self.hash_recursive(t, parents));
            }
        }
        parents.pop();
        hash::rotate(h)
    }

    /// One `(package.type, fingerprint)` per struct and enum, in declaration order.
    pub fn fingerprints(&self) -> Vec<(String, u64)> {
        let mut out = Vec::new();
        for f in &self.files {
            for s in &f.structs {
                out.push((s.name.full(), self.fingerprint(&s.name)));
            }
            for e in &f.enums {
                out.push((e.name.full(), self.fingerprint(&e.name)));
            }
        }
        out
    }
}

/// Generate Rust for `files` into `out`; with `check`, write nothing and return the paths that
/// would change. Shared by `apprentice lcm gen` and the `apprentice-lcmgen` binary.
pub fn generate_to_dir<P: AsRef<Path>>(
    files: &[P],
    out: &Path,
    runtime: &str,
    check: bool,
) -> Result<Vec<PathBuf>, Error> {
    let schema = Schema::from_paths(files)?;
    let mut changed = Vec::new();
    for f in emit_rust::generate(&schema, runtime) {
        let path = out.join(&f.path);
        if std::fs::read_to_string(&path).ok().as_deref() == Some(f.contents.as_str()) {
            continue;
        }
        if !check {
            std::fs::create_dir_all(out).map_err(|source| Error::Io {
                path: out.to_path_buf(),
                source,
            })?;
            std::fs::write(&path, &f.contents).map_err(|source| Error::Io {
                path: path.clone(),
                source,
            })?;
        }
        changed.push(path);
    }
    Ok(changed)
}

/// Every `.lcm` file under `dir` (recursively), sorted by path bytes (the order
/// tools/regen-lcmtypes.sh uses, `LC_ALL=C sort`).
pub fn find_lcm_files(dir: &Path) -> Result<Vec<PathBuf>, Error> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) -> Result<(), Error> {
        let io = |source| Error::Io {
            path: dir.to_path_buf(),
            source,
        };
        for e in std::fs::read_dir(dir).map_err(io)? {
            let p = e.map_err(io)?.path();
            if p.is_dir() {
                walk(&p, out)?;
            } else if p.extension().is_some_and(|x| x == "lcm") {
                out.push(p);
            }
        }
        Ok(())
    }
    let mut v = Vec::new();
    walk(dir, &mut v)?;
    v.sort_by(|a, b| {
        a.as_os_str()
            .as_encoded_bytes()
            .cmp(b.as_os_str().as_encoded_bytes())
    });
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Values printed by lcm-gen 1.5.3's Python output for the same source (enum hash, and an enum
    /// member inside a struct).
    #[test]
    fn enum_fingerprints_equal_lcm_gen() {
        let src = "package et;\nenum color_t { RED, GREEN = 5, BLUE }\nstruct s_t { color_t c; int32_t x; }\n";
        let s = Schema::from_sources(&[("e.lcm", src)]).unwrap();
        let fps: Vec<(String, u64)> = s.fingerprints();
        assert_eq!(
            fps,
            vec![
                ("et.s_t".to_string(), 0x3b83cccd6a1471aa),
                ("et.color_t".to_string(), 0x07636f6d82a7e5b6)
            ]
        );
    }

    #[test]
    fn unknown_member_types_and_duplicates_are_errors() {
        let e = Schema::from_sources(&[("a.lcm", "package p;\nstruct a_t {\n  b_t b;\n}\n")])
            .unwrap_err();
        assert_eq!(e.to_string(), "a.lcm:3:7: member 'b' of p.a_t has unknown type p.b_t (declare it in one of the files given)");
        let e = Schema::from_sources(&[
            ("a.lcm", "package p; struct a_t {}"),
            ("b.lcm", "package p; struct a_t {}"),
        ])
        .unwrap_err();
        assert!(matches!(e, Error::DuplicateType { .. }), "{e}");
    }
}
