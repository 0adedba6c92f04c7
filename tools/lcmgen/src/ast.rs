//! The parsed form of `.lcm` files.

use std::path::PathBuf;

/// One of LCM's built-in types.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Primitive {
    Int8,
    Int16,
    Int32,
    Int64,
    Byte,
    Float,
    Double,
    String,
    Boolean,
}

impl Primitive {
    pub const ALL: [Primitive; 9] = [
        Primitive::Int8,
        Primitive::Int16,
        Primitive::Int32,
        Primitive::Int64,
        Primitive::Byte,
        Primitive::Float,
        Primitive::Double,
        Primitive::String,
        Primitive::Boolean,
    ];

    /// The name as written in `.lcm` files (and hashed into fingerprints).
    pub fn lcm_name(self) -> &'static str {
        match self {
            Primitive::Int8 => "int8_t",
            Primitive::Int16 => "int16_t",
            Primitive::Int32 => "int32_t",
            Primitive::Int64 => "int64_t",
            Primitive::Byte => "byte",
            Primitive::Float => "float",
            Primitive::Double => "double",
            Primitive::String => "string",
            Primitive::Boolean => "boolean",
        }
    }

    pub fn from_lcm_name(name: &str) -> Option<Primitive> {
        Primitive::ALL.into_iter().find(|p| p.lcm_name() == name)
    }

    /// Types that may size an array (lcm-gen's `array_dimension_types`).
    pub fn is_dimension_type(self) -> bool {
        matches!(
            self,
            Primitive::Int8 | Primitive::Int16 | Primitive::Int32 | Primitive::Int64
        )
    }

    /// Types allowed for `const` declarations.
    pub fn is_const_type(self) -> bool {
        self.is_dimension_type() || matches!(self, Primitive::Float | Primitive::Double)
    }

    /// Encoded size in bytes; for strings the minimum (length word + NUL).
    pub fn min_encoded_size(self) -> usize {
        match self {
            Primitive::Int8 | Primitive::Byte | Primitive::Boolean => 1,
            Primitive::Int16 => 2,
            Primitive::Int32 | Primitive::Float => 4,
            Primitive::Int64 | Primitive::Double => 8,
            Primitive::String => 5,
        }
    }
}

/// A fully qualified LCM type name: `package.short`.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct TypeName {
    /// Possibly empty, possibly dotted (`a.b`).
    pub package: String,
    pub short: String,
}

impl TypeName {
    pub fn full(&self) -> String {
        if self.package.is_empty() {
            self.short.clone()
        } else {
            format!("{}.{}", self.package, self.short)
        }
    }
}

impl std::fmt::Display for TypeName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.full())
    }
}

#[derive(Debug, Clone, PartialEq)]
pub enum MemberType {
    Primitive(Primitive),
    /// A struct (or enum) declared in some `.lcm` file; resolved after parsing.
    Named(TypeName),
}

/// One array dimension.
#[derive(Debug, Clone, PartialEq)]
pub enum Dim {
    /// Fixed size. `literal` is the text that enters the fingerprint: the number as written, or
    /// for a const-named dimension the constant's value as written (as lcm-gen 1.5 does).
    Const { size: usize, literal: String },
    /// Sized by an earlier integer member of the same struct.
    Var { member: String },
}

#[derive(Debug, Clone, PartialEq)]
pub struct Member {
    pub name: String,
    pub ty: MemberType,
    pub dims: Vec<Dim>,
    pub comment: Option<String>,
    /// Where the member name appears (1-based), for error messages.
    pub line: usize,
    pub col: usize,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ConstValue {
    Int(i64),
    Float(f64),
}

#[derive(Debug, Clone, PartialEq)]
pub struct Constant {
    pub ty: Primitive,
    pub name: String,
    /// The value as written in the file.
    pub literal: String,
    pub value: ConstValue,
    pub comment: Option<String>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct StructDef {
    pub name: TypeName,
    pub file: PathBuf,
    pub comment: Option<String>,
    pub members: Vec<Member>,
    pub constants: Vec<Constant>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct EnumValue {
    pub name: String,
    pub value: i32,
}

/// Legacy LCM enums (still accepted by lcm-gen 1.5): encoded as an `int32_t`.
#[derive(Debug, Clone, PartialEq)]
pub struct EnumDef {
    pub name: TypeName,
    pub file: PathBuf,
    pub comment: Option<String>,
    pub values: Vec<EnumValue>,
}

/// One parsed `.lcm` source file.
#[derive(Debug, Clone, PartialEq)]
pub struct SourceFile {
    pub path: PathBuf,
    pub text: String,
    pub structs: Vec<StructDef>,
    pub enums: Vec<EnumDef>,
}
