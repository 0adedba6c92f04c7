//! Tokenizer and recursive-descent parser for the LCM type language, accepting what lcm-gen 1.5
//! accepts (packages, structs, legacy enums, constants, fixed / variable / const-named and
//! multi-dimensional arrays, several members or constants per declaration, comments).

use crate::ast::*;
use std::path::{Path, PathBuf};

/// A syntax or semantic error at a position in a `.lcm` file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}:{line}:{col}: {message}", file.display())]
pub struct ParseError {
    pub file: PathBuf,
    /// 1-based line.
    pub line: usize,
    /// 1-based column.
    pub col: usize,
    pub message: String,
}

#[derive(Debug, Clone, PartialEq)]
enum TokKind {
    Word,
    Punct,
    Comment,
}

#[derive(Debug, Clone)]
struct Token {
    kind: TokKind,
    text: String,
    line: usize,
    col: usize,
}

const PUNCT: &[char] = &['{', '}', '[', ']', ';', ',', '=', '(', ')', ':'];

fn tokenize(file: &Path, text: &str) -> Result<Vec<Token>, ParseError> {
    let mut toks = Vec::new();
    let chars: Vec<char> = text.chars().collect();
    let (mut i, mut line, mut col) = (0usize, 1usize, 1usize);
    let advance = |i: &mut usize, line: &mut usize, col: &mut usize, c: char| {
        *i += 1;
        if c == '\n' {
            *line += 1;
            *col = 1;
        } else {
            *col += 1;
        }
    };
    while i < chars.len() {
        let c = chars[i];
        if c.is_whitespace() {
            advance(&mut i, &mut line, &mut col, c);
            continue;
        }
        let (tline, tcol) = (line, col);
        if c == '/' && chars.get(i + 1) == Some(&'/') {
            let mut s = String::new();
            while i < chars.len() && chars[i] != '\n' {
                let ch = chars[i];
                s.push(ch);
                advance(&mut i, &mut line, &mut col, ch);
            }
            toks.push(Token {
                kind: TokKind::Comment,
                text: s,
                line: tline,
                col: tcol,
            });
            continue;
        }
        if c == '/' && chars.get(i + 1) == Some(&'*') {
            let mut s = String::new();
            loop {
                if i >= chars.len() {
                    return Err(ParseError {
                        file: file.to_path_buf(),
                        line: tline,
                        col: tcol,
                        message: "unterminated /* comment".into(),
                    });
                }
                if chars[i] == '*' && chars.get(i + 1) == Some(&'/') {
                    s.push_str("*/");
                    advance(&mut i, &mut line, &mut col, '*');
                    advance(&mut i, &mut line, &mut col, '/');
                    break;
                }
                let ch = chars[i];
                s.push(ch);
                advance(&mut i, &mut line, &mut col, ch);
            }
            toks.push(Token {
                kind: TokKind::Comment,
                text: s,
                line: tline,
                col: tcol,
            });
            continue;
        }
        if PUNCT.contains(&c) {
            toks.push(Token {
                kind: TokKind::Punct,
                text: c.to_string(),
                line,
                col,
            });
            advance(&mut i, &mut line, &mut col, c);
            continue;
        }
        let mut s = String::new();
        while i < chars.len()
            && !chars[i].is_whitespace()
            && !PUNCT.contains(&chars[i])
            && (chars[i] != '/' || !matches!(chars.get(i + 1), Some('/') | Some('*')))
        {
            let ch = chars[i];
            s.push(ch);
            advance(&mut i, &mut line, &mut col, ch);
        }
        toks.push(Token {
            kind: TokKind::Word,
            text: s,
            line: tline,
            col: tcol,
        });
    }
    Ok(toks)
}

/// Clean a comment token into doc text (strip `//`, `/* */`, leading `*`).
fn comment_text(raw: &str) -> String {
    if let Some(rest) = raw.strip_prefix("//") {
        let rest = rest.trim_start_matches('/');
        return rest
            .strip_prefix(' ')
            .unwrap_or(rest)
            .trim_end()
            .to_string();
    }
    let inner = raw
        .trim_start_matches("/*")
        .trim_start_matches('*')
        .trim_end_matches("*/");
    inner
        .lines()
        .map(|l| {
            let t = l.trim();
            let t = t.strip_prefix('*').unwrap_or(t);
            t.strip_prefix(' ').unwrap_or(t).trim_end().to_string()
        })
        .collect::<Vec<_>>()
        .join("\n")
        .trim()
        .to_string()
}

struct Parser<'a> {
    file: &'a Path,
    toks: Vec<Token>,
    pos: usize,
    package: String,
    /// Comments collected since the last declaration.
    pending_doc: Vec<String>,
    eof_line: usize,
}

fn is_legal_name(s: &str) -> bool {
    s.chars()
        .next()
        .is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
        && s.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
}

fn is_legal_type_name(s: &str) -> bool {
    !s.is_empty() && s.split('.').all(is_legal_name)
}

/// `strtoll(s, &end, 0)`: decimal, `0x` hex or leading-zero octal, optional sign.
fn parse_c_int(s: &str) -> Option<i64> {
    let (neg, body) = match s.strip_prefix('-') {
        Some(b) => (true, b),
        None => (false, s.strip_prefix('+').unwrap_or(s)),
    };
    let v: i128 = if let Some(h) = body.strip_prefix("0x").or_else(|| body.strip_prefix("0X")) {
        i128::from_str_radix(h, 16).ok()?
    } else if body.len() > 1 && body.starts_with('0') {
        i128::from_str_radix(&body[1..], 8).ok()?
    } else {
        body.parse::<i128>().ok()?
    };
    let v = if neg { -v } else { v };
    i64::try_from(v).ok()
}

impl<'a> Parser<'a> {
    fn err_at(&self, line: usize, col: usize, message: impl Into<String>) -> ParseError {
        ParseError {
            file: self.file.to_path_buf(),
            line,
            col,
            message: message.into(),
        }
    }

    fn err_tok(&self, tok: &Token, message: impl Into<String>) -> ParseError {
        self.err_at(tok.line, tok.col, message)
    }

    fn err_eof(&self, expected: &str) -> ParseError {
        self.err_at(
            self.eof_line,
            1,
            format!("end of file, expected {expected}"),
        )
    }

    /// Skip comments, remembering them as documentation for the next declaration.
    fn skip_comments(&mut self) {
        while let Some(t) = self.toks.get(self.pos) {
            if t.kind != TokKind::Comment {
                break;
            }
            self.pending_doc.push(comment_text(&t.text));
            self.pos += 1;
        }
    }

    fn take_doc(&mut self) -> Option<String> {
        let docs: Vec<String> = self
            .pending_doc
            .drain(..)
            .filter(|d| !d.is_empty())
            .collect();
        if docs.is_empty() {
            None
        } else {
            Some(docs.join("\n"))
        }
    }

    fn peek(&mut self) -> Option<&Token> {
        self.skip_comments();
        self.toks.get(self.pos)
    }

    fn next(&mut self, expected: &str) -> Result<Token, ParseError> {
        self.skip_comments();
        match self.toks.get(self.pos) {
            Some(t) => {
                self.pos += 1;
                Ok(t.clone())
            }
            None => Err(self.err_eof(expected)),
        }
    }

    fn try_consume(&mut self, punct: &str) -> bool {
        match self.peek() {
            Some(t) if t.kind == TokKind::Punct && t.text == punct => {
                self.pos += 1;
                true
            }
            _ => false,
        }
    }

    fn require(&mut self, punct: &str) -> Result<Token, ParseError> {
        let t = self.next(&format!("'{punct}'"))?;
        if t.kind == TokKind::Punct && t.text == punct {
            Ok(t)
        } else {
            Err(self.err_tok(&t, format!("expected '{punct}', found '{}'", t.text)))
        }
    }

    fn word(&mut self, expected: &str) -> Result<Token, ParseError> {
        let t = self.next(expected)?;
        if t.kind == TokKind::Word {
            Ok(t)
        } else {
            Err(self.err_tok(&t, format!("expected {expected}, found '{}'", t.text)))
        }
    }

    fn type_name(&self, written: &str) -> TypeName {
        match written.rsplit_once('.') {
            Some((pkg, short)) => TypeName {
                package: pkg.to_string(),
                short: short.to_string(),
            },
            None => TypeName {
                package: self.package.clone(),
                short: written.to_string(),
            },
        }
    }

    fn parse_file(&mut self, text: &str) -> Result<SourceFile, ParseError> {
        let mut out = SourceFile {
            path: self.file.to_path_buf(),
            text: text.to_string(),
            structs: Vec::new(),
            enums: Vec::new(),
        };
        loop {
            self.skip_comments();
            let Some(t) = self.toks.get(self.pos).cloned() else {
                break;
            };
            self.pos += 1;
            match (t.kind.clone(), t.text.as_str()) {
                (TokKind::Word, "package") => {
                    self.pending_doc.clear();
                    let name = self.word("package name")?;
                    if !is_legal_type_name(&name.text) {
                        return Err(
                            self.err_tok(&name, format!("invalid package name '{}'", name.text))
                        );
                    }
                    self.package = name.text;
                    self.require(";")?;
                }
                (TokKind::Word, "struct") => {
                    let s = self.parse_struct()?;
                    if out.structs.iter().any(|o| o.name == s.name) {
                        return Err(self.err_tok(&t, format!("duplicate type {}", s.name)));
                    }
                    out.structs.push(s);
                }
                (TokKind::Word, "enum") => {
                    let e = self.parse_enum()?;
                    out.enums.push(e);
                }
                _ => {
                    return Err(self.err_tok(
                        &t,
                        format!("expected 'package', 'struct' or 'enum', found '{}'", t.text),
                    ))
                }
            }
        }
        Ok(out)
    }

    fn parse_struct(&mut self) -> Result<StructDef, ParseError> {
        let comment = self.take_doc();
        let name_tok = self.word("struct name")?;
        if !is_legal_type_name(&name_tok.text) {
            return Err(self.err_tok(
                &name_tok,
                format!("invalid struct name '{}'", name_tok.text),
            ));
        }
        let mut def = StructDef {
            name: self.type_name(&name_tok.text),
            file: self.file.to_path_buf(),
            comment,
            members: Vec::new(),
            constants: Vec::new(),
        };
        self.require("{")?;
        // Comments between the struct name and '{' are not member docs.
        self.pending_doc.clear();
        loop {
            self.skip_comments();
            if self.try_consume("}") {
                self.pending_doc.clear();
                break;
            }
            self.parse_member(&mut def)?;
        }
        Ok(def)
    }

    fn check_unique(&self, def: &StructDef, tok: &Token) -> Result<(), ParseError> {
        if def.members.iter().any(|m| m.name == tok.text)
            || def.constants.iter().any(|c| c.name == tok.text)
        {
            return Err(self.err_tok(tok, format!("duplicate member name '{}'", tok.text)));
        }
        Ok(())
    }

    fn parse_member(&mut self, def: &mut StructDef) -> Result<(), ParseError> {
        let type_tok = self.word("type identifier")?;
        match type_tok.text.as_str() {
            "struct" => {
                return Err(self.err_tok(&type_tok, "nested struct declarations are not supported"))
            }
            "enum" => {
                return Err(self.err_tok(&type_tok, "nested enum declarations are not supported"))
            }
            "const" => return self.parse_const(def),
            _ => {}
        }
        if !is_legal_type_name(&type_tok.text) {
            return Err(self.err_tok(&type_tok, format!("invalid type name '{}'", type_tok.text)));
        }
        if type_tok.text == "int" {
            return Err(self.err_tok(
                &type_tok,
                "unknown type 'int': use int8_t, int16_t, int32_t or int64_t",
            ));
        }
        let ty = match Primitive::from_lcm_name(&type_tok.text) {
            Some(p) => MemberType::Primitive(p),
            None => MemberType::Named(self.type_name(&type_tok.text)),
        };
        let comment = self.take_doc();
        loop {
            let name = self.word("member name")?;
            if !is_legal_name(&name.text) {
                return Err(self.err_tok(
                    &name,
                    format!(
                        "invalid member name '{}': must start with [a-zA-Z_]",
                        name.text
                    ),
                ));
            }
            self.check_unique(def, &name)?;
            let mut dims = Vec::new();
            while self.try_consume("[") {
                let size = self.next("array size")?;
                if size.kind != TokKind::Word {
                    return Err(
                        self.err_tok(&size, "array sizes must be a constant or a member name")
                    );
                }
                if size.text.starts_with(|c: char| c.is_ascii_digit()) {
                    let v = parse_c_int(&size.text).ok_or_else(|| {
                        self.err_tok(&size, format!("invalid array size '{}'", size.text))
                    })?;
                    if v <= 0 || v > i32::MAX as i64 {
                        return Err(self.err_tok(&size, "constant array size must be > 0"));
                    }
                    dims.push(Dim::Const {
                        size: v as usize,
                        literal: size.text.clone(),
                    });
                } else if !is_legal_name(&size.text) {
                    return Err(self.err_tok(
                        &size,
                        format!("invalid array size variable name '{}'", size.text),
                    ));
                } else if let Some(c) = def.constants.iter().find(|c| c.name == size.text) {
                    let ConstValue::Int(v) = c.value else {
                        return Err(self.err_tok(
                            &size,
                            format!("array dimension '{}' must be an integer type", size.text),
                        ));
                    };
                    if v <= 0 || v > i32::MAX as i64 {
                        return Err(self.err_tok(
                            &size,
                            format!("constant array size '{}' = {v} must be > 0", size.text),
                        ));
                    }
                    dims.push(Dim::Const {
                        size: v as usize,
                        literal: c.literal.clone(),
                    });
                } else {
                    let Some(m) = def.members.iter().find(|m| m.name == size.text) else {
                        return Err(self.err_tok(&size, format!("unknown variable array index '{}': index variables must be declared before the array", size.text)));
                    };
                    if !m.dims.is_empty() {
                        return Err(self.err_tok(
                            &size,
                            format!("array dimension '{}' must not be an array", size.text),
                        ));
                    }
                    if !matches!(m.ty, MemberType::Primitive(p) if p.is_dimension_type()) {
                        return Err(self.err_tok(
                            &size,
                            format!("array dimension '{}' must be an integer type", size.text),
                        ));
                    }
                    dims.push(Dim::Var {
                        member: size.text.clone(),
                    });
                }
                self.require("]")?;
            }
            def.members.push(Member {
                name: name.text.clone(),
                ty: ty.clone(),
                dims,
                comment: comment.clone(),
                line: name.line,
                col: name.col,
            });
            if !self.try_consume(",") {
                break;
            }
        }
        self.require(";")?;
        Ok(())
    }

    fn parse_const(&mut self, def: &mut StructDef) -> Result<(), ParseError> {
        let type_tok = self.word("constant type")?;
        let ty = Primitive::from_lcm_name(&type_tok.text)
            .filter(|p| p.is_const_type())
            .ok_or_else(|| {
                self.err_tok(
                    &type_tok,
                    format!("invalid type for const: '{}'", type_tok.text),
                )
            })?;
        let comment = self.take_doc();
        loop {
            let name = self.word("constant name")?;
            if !is_legal_name(&name.text) {
                return Err(self.err_tok(&name, format!("invalid constant name '{}'", name.text)));
            }
            self.check_unique(def, &name)?;
            self.require("=")?;
            let val = self.word("constant value")?;
            let value = match ty {
                Primitive::Float | Primitive::Double => {
                    let v: f64 = val.text.parse().map_err(|_| {
                        self.err_tok(
                            &val,
                            format!("expected floating point value, found '{}'", val.text),
                        )
                    })?;
                    if ty == Primitive::Float && v.is_finite() && v.abs() > f32::MAX as f64 {
                        return Err(
                            self.err_tok(&val, "floating point value out of range for float")
                        );
                    }
                    ConstValue::Float(v)
                }
                _ => {
                    let v = parse_c_int(&val.text).ok_or_else(|| {
                        self.err_tok(
                            &val,
                            format!("expected integer value, found '{}'", val.text),
                        )
                    })?;
                    let (lo, hi) = match ty {
                        Primitive::Int8 => (i8::MIN as i64, i8::MAX as i64),
                        Primitive::Int16 => (i16::MIN as i64, i16::MAX as i64),
                        Primitive::Int32 => (i32::MIN as i64, i32::MAX as i64),
                        _ => (i64::MIN, i64::MAX),
                    };
                    if v < lo || v > hi {
                        return Err(self.err_tok(
                            &val,
                            format!("integer value {v} out of range for {}", ty.lcm_name()),
                        ));
                    }
                    ConstValue::Int(v)
                }
            };
            def.constants.push(Constant {
                ty,
                name: name.text,
                literal: val.text,
                value,
                comment: comment.clone(),
            });
            if !self.try_consume(",") {
                break;
            }
        }
        self.require(";")?;
        Ok(())
    }

    fn parse_enum(&mut self) -> Result<EnumDef, ParseError> {
        let comment = self.take_doc();
        let name_tok = self.word("enum name")?;
        if !is_legal_type_name(&name_tok.text) {
            return Err(self.err_tok(&name_tok, format!("invalid enum name '{}'", name_tok.text)));
        }
        let mut def = EnumDef {
            name: self.type_name(&name_tok.text),
            file: self.file.to_path_buf(),
            comment,
            values: Vec::new(),
        };
        self.require("{")?;
        while !self.try_consume("}") {
            let name = self.word("enum value name")?;
            if !is_legal_name(&name.text) {
                return Err(self.err_tok(&name, format!("invalid enum value name '{}'", name.text)));
            }
            let value = if self.try_consume("=") {
                let v = self.word("enum value")?;
                parse_c_int(&v.text)
                    .and_then(|x| i32::try_from(x).ok())
                    .ok_or_else(|| self.err_tok(&v, format!("invalid enum value '{}'", v.text)))?
            } else {
                def.values
                    .iter()
                    .map(|v| v.value)
                    .max()
                    .unwrap_or(0)
                    .saturating_add(1)
            };
            if let Some(o) = def
                .values
                .iter()
                .find(|o| o.value == value || o.name == name.text)
            {
                return Err(self.err_tok(
                    &name,
                    format!(
                        "enum values {} and {} clash (value {value})",
                        o.name, name.text
                    ),
                ));
            }
            def.values.push(EnumValue {
                name: name.text,
                value,
            });
            self.try_consume(",");
            self.try_consume(";");
        }
        self.pending_doc.clear();
        Ok(def)
    }
}

/// Parse one `.lcm` source text. `file` is used for error messages and recorded in the result.
pub fn parse_str(file: &Path, text: &str) -> Result<SourceFile, ParseError> {
    let toks = tokenize(file, text)?;
    let eof_line = text.lines().count().max(1);
    let mut p = Parser {
        file,
        toks,
        pos: 0,
        package: String::new(),
        pending_doc: Vec::new(),
        eof_line,
    };
    p.parse_file(text)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<SourceFile, ParseError> {
        parse_str(Path::new("t.lcm"), text)
    }

    #[test]
    fn parses_package_struct_consts_and_arrays() {
        let f = parse(
            "package p;\n/// doc\nstruct s_t {\n  const int32_t N = 0x3, M = 2;\n  const double E2 = 2.5;\n  int32_t n;\n  double a[N][n], b[2];\n  q.r_t other;\n  // trailing\n}\n",
        )
        .unwrap();
        let s = &f.structs[0];
        assert_eq!(s.name.full(), "p.s_t");
        assert_eq!(s.comment.as_deref(), Some("doc"));
        assert_eq!(s.constants.len(), 3);
        assert_eq!(s.constants[0].value, ConstValue::Int(3));
        assert_eq!(s.constants[2].value, ConstValue::Float(2.5));
        assert_eq!(
            s.members[1].dims,
            vec![
                Dim::Const {
                    size: 3,
                    literal: "0x3".into()
                },
                Dim::Var { member: "n".into() }
            ]
        );
        assert_eq!(s.members[2].name, "b");
        assert_eq!(
            s.members[3].ty,
            MemberType::Named(TypeName {
                package: "q".into(),
                short: "r_t".into()
            })
        );
    }

    #[test]
    fn errors_name_line_and_column() {
        let e = parse("package p;\nstruct s {\n  int32_t x\n}\n").unwrap_err();
        assert_eq!((e.line, e.col), (4, 1));
        assert!(e.message.contains("expected ';'"), "{}", e.message);
        assert_eq!(e.to_string(), "t.lcm:4:1: expected ';', found '}'");

        let e = parse("struct s { double a[k]; }").unwrap_err();
        assert_eq!((e.line, e.col), (1, 21));
        assert!(e.message.contains("unknown variable array index 'k'"));

        let e = parse("struct s { float n; double a[n]; }").unwrap_err();
        assert!(e.message.contains("must be an integer type"));

        let e = parse("struct s { int8_t x; int8_t x; }").unwrap_err();
        assert!(e.message.contains("duplicate member name 'x'"));

        let e = parse("struct s { const int8_t X = 300; }").unwrap_err();
        assert!(e.message.contains("out of range for int8_t"));

        let e = parse("struct s { const string X = 3; }").unwrap_err();
        assert!(e.message.contains("invalid type for const"));

        let e = parse("struct s { int32_t a[0]; }").unwrap_err();
        assert!(e.message.contains("must be > 0"));

        let e = parse("struct s { int32_t a; /* open").unwrap_err();
        assert!(e.message.contains("unterminated"));

        let e = parse("struct s { int32_t a;").unwrap_err();
        assert!(e.message.contains("end of file"));

        let e = parse("strukt s {}").unwrap_err();
        assert_eq!((e.line, e.col), (1, 1));
    }

    #[test]
    fn parses_enums_and_c_integers() {
        let f = parse("package p; enum e_t { A, B = 7, C; }").unwrap();
        let vals: Vec<_> = f.enums[0]
            .values
            .iter()
            .map(|v| (v.name.as_str(), v.value))
            .collect();
        assert_eq!(vals, vec![("A", 1), ("B", 7), ("C", 8)]);
        assert_eq!(parse_c_int("010"), Some(8));
        assert_eq!(parse_c_int("-0x10"), Some(-16));
        assert_eq!(parse_c_int("9223372036854775807"), Some(i64::MAX));
        assert_eq!(parse_c_int("1.5"), None);
    }
}
