//! Grammar text to rules: the `.lsys` format (see the [`super`] docs).
//!
//! The file is read line by line. A production line is split at its arrow
//! (`-->` or `->`, outside parentheses) into the left side
//! `lc < pred > rc : condition` and the right side `successor : probability`.
//! Module strings are read ABOP-style: one character is one module unless a
//! `module` declaration names a longer symbol (longest declared name first);
//! `(...)` after a symbol holds its parameters, formal names on the left side
//! and expressions on the right.
//!
//! Checks made here rather than during derivation: balanced brackets in every
//! successor and the axiom, parameter counts of every produced module
//! against the productions that match that symbol, parameter counts of the
//! turtle symbols, names in expressions.

use super::expr::{CompileError, Compiler, Expr, Pool};
use super::tessellate::SURFACE_NAMES;
use super::turtle::TurtleParams;
use super::{Error, ModuleString};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Symbol ids the turtle interprets, registered first in every grammar.
pub(crate) mod sym {
    pub const F: u16 = 0;
    pub const F_MOVE: u16 = 1;
    pub const G: u16 = 2;
    pub const PLUS: u16 = 3;
    pub const MINUS: u16 = 4;
    pub const AMP: u16 = 5;
    pub const CARET: u16 = 6;
    pub const BACKSLASH: u16 = 7;
    pub const SLASH: u16 = 8;
    pub const PIPE: u16 = 9;
    pub const LBRACKET: u16 = 10;
    pub const RBRACKET: u16 = 11;
    pub const BANG: u16 = 12;
    pub const QUOTE: u16 = 13;
    pub const LBRACE: u16 = 14;
    pub const RBRACE: u16 = 15;
    pub const DOT: u16 = 16;
    pub const TILDE: u16 = 17;
    pub const DOLLAR: u16 = 18;
    pub const CUT: u16 = 19;
    pub const COUNT: u16 = 20;
}

const BUILTIN: [&str; sym::COUNT as usize] = [
    "F", "f", "G", "+", "-", "&", "^", "\\", "/", "|", "[", "]", "!", "'", "{", "}", ".", "~", "$",
    "%",
];

/// Most parameters each turtle symbol takes.
pub(crate) fn builtin_max_params(s: u16) -> usize {
    match s {
        sym::TILDE => 2,
        sym::PIPE
        | sym::LBRACKET
        | sym::RBRACKET
        | sym::LBRACE
        | sym::RBRACE
        | sym::DOT
        | sym::DOLLAR
        | sym::CUT => 0,
        _ => 1,
    }
}

/// A module of a production's left side: its symbol, its number of formal
/// parameters and the variable slot of the first.
#[derive(Clone, Copy, Debug)]
pub(crate) struct PatMod {
    pub sym: u16,
    pub arity: u8,
    pub first_var: u16,
}

/// A successor, flattened: module `k` is `syms[k]` with `nparams[k]`
/// expressions taken in order from `exprs`.
#[derive(Clone, Debug, Default)]
pub(crate) struct Successor {
    pub syms: Vec<u16>,
    pub nparams: Vec<u8>,
    pub exprs: Vec<Expr>,
    /// Every parameter is a constant: the module can be copied as is.
    pub constant: Option<ModuleString>,
}

#[derive(Clone, Debug)]
pub(crate) struct Production {
    pub line: usize,
    pub text: String,
    pub lc: Vec<PatMod>,
    pub pred: PatMod,
    pub rc: Vec<PatMod>,
    pub cond: Option<Expr>,
    pub succ: Successor,
    pub prob: Option<Expr>,
    pub nvars: usize,
    key: String,
}

/// Consecutive productions sharing one left side; more than one means a
/// stochastic choice weighted by their probabilities.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Group {
    pub first: u32,
    pub count: u32,
}

/// The productions of one section, indexed by predecessor symbol.
#[derive(Clone, Debug, Default)]
pub(crate) struct RuleSet {
    pub prods: Vec<Production>,
    pub groups: Vec<Group>,
    /// Group ids per predecessor symbol, in file order.
    pub by_symbol: Vec<Vec<u32>>,
    pub has_context: bool,
    pub max_vars: usize,
}

impl RuleSet {
    pub fn is_empty(&self) -> bool {
        self.prods.is_empty()
    }

    fn finish(&mut self, nsyms: usize) {
        self.groups.clear();
        let mut i = 0;
        while i < self.prods.len() {
            let mut j = i + 1;
            if self.prods[i].prob.is_some() {
                while j < self.prods.len()
                    && self.prods[j].prob.is_some()
                    && self.prods[j].key == self.prods[i].key
                {
                    j += 1;
                }
            }
            self.groups.push(Group {
                first: i as u32,
                count: (j - i) as u32,
            });
            i = j;
        }
        self.by_symbol = vec![Vec::new(); nsyms];
        for (g, group) in self.groups.iter().enumerate() {
            let p = &self.prods[group.first as usize];
            self.by_symbol[p.pred.sym as usize].push(g as u32);
        }
        self.has_context = self
            .prods
            .iter()
            .any(|p| !p.lc.is_empty() || !p.rc.is_empty());
        self.max_vars = self.prods.iter().map(|p| p.nvars).max().unwrap_or(0);
    }
}

/// A parsed grammar.
#[derive(Clone, Debug)]
pub struct LSystem {
    pub(crate) file: PathBuf,
    pub(crate) names: Arc<Vec<String>>,
    pub(crate) axiom: ModuleString,
    /// Steps [`LSystem::derive`] takes when not told (`derivation length:`).
    pub derivation_length: u32,
    pub(crate) rules: RuleSet,
    pub(crate) interp: RuleSet,
    pub(crate) pool: Pool,
    /// Per symbol: skipped when matching contexts (`#ignore`, `#consider`).
    pub(crate) ignore: Vec<bool>,
    pub(crate) defines: Vec<(String, f32)>,
    /// Turtle defaults from `#define angle` and friends.
    pub turtle: TurtleParams,
    pub(crate) has_cut: bool,
    /// The derivation stops with [`Error::TooManyModules`] beyond this.
    pub module_limit: usize,
    /// Passes of the homomorphism (`maximum depth:`, default 1).
    pub(crate) interp_depth: u32,
}

impl LSystem {
    /// The file (or name) the grammar came from.
    pub fn file(&self) -> &Path {
        &self.file
    }

    /// The axiom as a module string.
    pub fn axiom(&self) -> &ModuleString {
        &self.axiom
    }

    /// The value of a `#define`.
    pub fn define(&self, name: &str) -> Option<f32> {
        self.defines
            .iter()
            .rev()
            .find(|(n, _)| n == name)
            .map(|d| d.1)
    }

    /// Number of productions (derivation, interpretation).
    pub fn production_counts(&self) -> (usize, usize) {
        (self.rules.prods.len(), self.interp.prods.len())
    }

    /// Parses grammar text; `file` names it in errors.
    pub fn parse_str(text: &str, file: impl AsRef<Path>) -> Result<LSystem, Error> {
        let mut p = Parser::new(file.as_ref().to_path_buf());
        p.run(text)?;
        p.finish()
    }

    /// Parses a module string in this grammar's notation (constant
    /// parameters only), e.g. to compare with a derived string.
    pub fn parse_modules(&self, text: &str) -> Result<ModuleString, Error> {
        let mut p = Parser::new(self.file.clone());
        p.symbols = (*self.names).clone();
        for (i, n) in p.symbols.iter().enumerate() {
            p.map.insert(n.clone(), i as u16);
            if n.chars().count() > 1 {
                p.multi.push(n.clone());
            }
        }
        p.multi.sort_by_key(|n| std::cmp::Reverse(n.len()));
        p.defines = self.defines.clone();
        let line = Line { no: 1, text };
        let s = p.constant_string(&line, 0, text.len())?;
        if p.symbols.len() != self.names.len() {
            return Err(Error::Invalid {
                file: self.file.clone(),
                message: format!("`{text}` uses symbols this grammar does not know"),
            });
        }
        let mut out = ModuleString::new(self.names.clone());
        out.syms = s.syms;
        out.starts = s.starts;
        out.params = s.params;
        Ok(out)
    }
}

#[derive(Clone, Copy)]
struct Line<'a> {
    no: usize,
    text: &'a str,
}

#[derive(Clone, Copy, PartialEq)]
enum Section {
    Header,
    Productions,
    Interpretation,
    Done,
}

/// A module as written: name, its byte range, and its arguments' text.
struct RawModule<'a> {
    name: &'a str,
    start: usize,
    end: usize,
    args: Vec<(&'a str, usize)>,
}

struct Parser {
    file: PathBuf,
    symbols: Vec<String>,
    map: HashMap<String, u16>,
    /// Declared multi-character names, longest first.
    multi: Vec<String>,
    defines: Vec<(String, f32)>,
    pool: Pool,
    section: Section,
    axiom: Option<(ModuleString, usize)>,
    derivation_length: u32,
    rules: RuleSet,
    interp: RuleSet,
    ignore: Vec<String>,
    consider: Vec<String>,
    /// Every produced module with its arity, for the arity check: (symbol,
    /// arity, production index or usize::MAX for the axiom, interpretation?).
    produced: Vec<(u16, u8, usize, bool)>,
    interp_depth: u32,
}

impl Parser {
    fn new(file: PathBuf) -> Self {
        let mut p = Parser {
            file,
            symbols: Vec::new(),
            map: HashMap::new(),
            multi: Vec::new(),
            defines: Vec::new(),
            pool: Pool::default(),
            section: Section::Header,
            axiom: None,
            derivation_length: 0,
            rules: RuleSet::default(),
            interp: RuleSet::default(),
            ignore: Vec::new(),
            consider: Vec::new(),
            produced: Vec::new(),
            interp_depth: 1,
        };
        for b in BUILTIN {
            p.intern(b);
        }
        p
    }

    fn intern(&mut self, name: &str) -> u16 {
        if let Some(&id) = self.map.get(name) {
            return id;
        }
        let id = self.symbols.len() as u16;
        self.symbols.push(name.to_string());
        self.map.insert(name.to_string(), id);
        id
    }

    fn syntax(&self, line: &Line, start: usize, len: usize, message: impl Into<String>) -> Error {
        let start = start.min(line.text.len());
        let end = (start + len.max(1)).min(line.text.len());
        // Snap to character boundaries for the excerpt.
        let mut s = start;
        while !line.text.is_char_boundary(s) {
            s -= 1;
        }
        let mut e = end.max(s);
        while !line.text.is_char_boundary(e) {
            e += 1;
        }
        let text = if s == e {
            "end of line".to_string()
        } else {
            line.text[s..e].to_string()
        };
        Error::Syntax {
            file: self.file.clone(),
            line: line.no,
            column: line.text[..s].chars().count() + 1,
            text,
            message: message.into(),
        }
    }

    fn compile_err(&self, line: &Line, base: usize, e: CompileError) -> Error {
        self.syntax(line, base + e.offset, e.len, e.message)
    }

    fn run(&mut self, text: &str) -> Result<(), Error> {
        let text = strip_block_comments(text);
        for (i, raw) in text.lines().enumerate() {
            let line = Line {
                no: i + 1,
                text: raw,
            };
            self.line(&line)?;
        }
        Ok(())
    }

    fn line(&mut self, line: &Line) -> Result<(), Error> {
        let t = line.text;
        let lead = t.len() - t.trim_start().len();
        let body = t.trim_start();
        if body.is_empty() {
            return Ok(());
        }
        // Directives start with '#'; anything else after '#' is a comment.
        if let Some(rest) = body.strip_prefix('#') {
            let word_len = rest
                .find(|c: char| !c.is_ascii_alphabetic())
                .unwrap_or(rest.len());
            let word = &rest[..word_len];
            let arg_start = lead + 1 + word_len;
            let arg_end = t[arg_start..].find('#').map_or(t.len(), |k| arg_start + k);
            let arg = &t[arg_start..arg_end];
            return match word {
                "define" => self.define(line, arg_start, arg),
                "ignore" | "consider" => {
                    let off = arg
                        .find(|c: char| c != ':' && !c.is_whitespace())
                        .unwrap_or(arg.len());
                    let mods = self.split_modules(line, arg_start + off, arg_end)?;
                    for m in mods {
                        if !m.args.is_empty() {
                            return Err(self.syntax(
                                line,
                                m.start,
                                m.end - m.start,
                                "parameters are not allowed here",
                            ));
                        }
                        let list = if word == "ignore" {
                            &mut self.ignore
                        } else {
                            &mut self.consider
                        };
                        list.push(m.name.to_string());
                    }
                    Ok(())
                }
                "include" => Err(self.syntax(line, lead, body.len(), "#include is not supported")),
                _ => Ok(()),
            };
        }
        let end = t.find('#').unwrap_or(t.len());
        let content = t[..end].trim_end();
        if content.trim().is_empty() {
            return Ok(());
        }
        let lower = content.trim().to_ascii_lowercase();
        if lower == "endlsystem" || lower == "endlsystem." {
            self.section = Section::Done;
            return Ok(());
        }
        if self.section == Section::Done {
            return Err(self.syntax(line, lead, content.len() - lead, "text after `endlsystem`"));
        }
        // Headers: `key: value`.
        if let Some(colon) = content.find(':') {
            let key: String = content[..colon]
                .split_whitespace()
                .collect::<Vec<_>>()
                .join(" ")
                .to_ascii_lowercase();
            let vstart = colon + 1;
            let value = &content[vstart..];
            match key.as_str() {
                "axiom" | "ω" | "omega" => {
                    let s = self.constant_string(line, vstart, content.len())?;
                    self.check_brackets_axiom(line, &s)?;
                    for i in 0..s.syms.len() {
                        let n = (s.starts[i + 1] - s.starts[i]) as u8;
                        self.produced.push((s.syms[i], n, usize::MAX, false));
                    }
                    self.axiom = Some((s, line.no));
                    return Ok(());
                }
                "derivation length" | "derivation_length" => {
                    let v = self.constant(line, vstart, value)?;
                    if !(0.0..=1e6).contains(&v) || v.fract() != 0.0 {
                        return Err(self.syntax(
                            line,
                            vstart,
                            value.len(),
                            "derivation length must be a whole number from 0 to 1000000",
                        ));
                    }
                    self.derivation_length = v as u32;
                    return Ok(());
                }
                "production" | "productions" => {
                    self.section = Section::Productions;
                    return Ok(());
                }
                "interpretation" | "homomorphism" => {
                    self.section = Section::Interpretation;
                    return Ok(());
                }
                "decomposition" => {
                    return Err(self.syntax(
                        line,
                        lead,
                        colon - lead,
                        "decomposition rules are not supported",
                    ));
                }
                "maximum depth" => {
                    let v = self.constant(line, vstart, value)?;
                    if !(1.0..=64.0).contains(&v) {
                        return Err(self.syntax(
                            line,
                            vstart,
                            value.len(),
                            "maximum depth must be 1 to 64",
                        ));
                    }
                    self.interp_depth = v as u32;
                    return Ok(());
                }
                "lsystem" | "seed" | "consider" => return Ok(()),
                "angle" | "step" | "width" | "elasticity" | "width decrement" => {
                    let v = self.constant(line, vstart, value)?;
                    self.defines.push((key.replace(' ', "_"), v));
                    return Ok(());
                }
                "tropism" => {
                    let mut off = vstart;
                    let mut parts = Vec::new();
                    for piece in value.split(',').flat_map(|s| s.split_whitespace()) {
                        let at = content[off..].find(piece).map_or(off, |k| off + k);
                        parts.push(self.constant(line, at, piece)?);
                        off = at + piece.len();
                    }
                    if parts.len() != 3 {
                        return Err(self.syntax(
                            line,
                            vstart,
                            value.len(),
                            "tropism takes three numbers: x y z",
                        ));
                    }
                    for (n, v) in ["tropism_x", "tropism_y", "tropism_z"].iter().zip(parts) {
                        self.defines.push((n.to_string(), v));
                    }
                    return Ok(());
                }
                _ => {}
            }
        }
        if let Some(rest) = content.trim_start().strip_prefix("module")
            && rest.starts_with(|c: char| c.is_whitespace())
        {
            for word in rest.split(|c: char| c == ',' || c.is_whitespace()) {
                let name = word.split('(').next().unwrap_or("");
                if !name.is_empty() {
                    self.intern(name);
                    if name.chars().count() > 1 && !self.multi.iter().any(|m| m == name) {
                        self.multi.push(name.to_string());
                    }
                }
            }
            self.multi.sort_by_key(|n| std::cmp::Reverse(n.len()));
            return Ok(());
        }
        match self.section {
            Section::Productions | Section::Interpretation => self.production(line, content),
            _ => Err(self.syntax(
                line,
                lead,
                content.len() - lead,
                "expected a header (`Axiom:`, `derivation length:`, `production:`) or `#define`",
            )),
        }
    }

    fn lookup_define(&self, name: &str) -> Option<f32> {
        find_define(&self.defines, name)
    }

    /// Compiles a constant expression and returns its value.
    fn constant(&self, line: &Line, base: usize, text: &str) -> Result<f32, Error> {
        let mut pool = Pool::default();
        let none = |_: &str| None;
        let consts = |n: &str| find_define(&self.defines, n);
        let e = Compiler::compile(&mut pool, text, &none, &consts)
            .map_err(|e| self.compile_err(line, base, e))?;
        pool.constant(e)
            .ok_or_else(|| self.syntax(line, base, text.len(), "the value must be a constant"))
    }

    fn define(&mut self, line: &Line, base: usize, arg: &str) -> Result<(), Error> {
        let trimmed = arg.trim_start();
        let off = base + (arg.len() - trimmed.len());
        let name_len = trimmed
            .find(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
            .unwrap_or(trimmed.len());
        if name_len == 0 {
            return Err(self.syntax(line, off, 1, "#define needs a name and a value"));
        }
        let name = &trimmed[..name_len];
        let value = &trimmed[name_len..];
        if value.trim().is_empty() {
            return Err(self.syntax(line, off, name_len, "#define needs a value"));
        }
        let v = self.constant(line, off + name_len, value)?;
        self.defines.push((name.to_string(), v));
        Ok(())
    }

    /// Splits `line.text[start..end]` into modules.
    fn split_modules<'a>(
        &self,
        line: &Line<'a>,
        start: usize,
        end: usize,
    ) -> Result<Vec<RawModule<'a>>, Error> {
        let t = line.text;
        let b = t.as_bytes();
        let mut out = Vec::new();
        let mut pos = start;
        while pos < end {
            let c = t[pos..].chars().next().unwrap();
            if c.is_whitespace() {
                pos += c.len_utf8();
                continue;
            }
            if c == '(' || c == ')' || c == ',' {
                return Err(self.syntax(line, pos, 1, format!("unexpected `{c}`")));
            }
            let name_len = self
                .multi
                .iter()
                .find(|m| t[pos..end].starts_with(m.as_str()))
                .map_or(c.len_utf8(), |m| m.len());
            let name = &t[pos..pos + name_len];
            let mstart = pos;
            pos += name_len;
            let mut q = pos;
            while q < end && b[q].is_ascii_whitespace() {
                q += 1;
            }
            let mut args = Vec::new();
            if q < end && b[q] == b'(' {
                let mut depth = 0usize;
                let mut arg_start = q + 1;
                let mut k = q;
                loop {
                    if k >= end {
                        return Err(self.syntax(
                            line,
                            q,
                            end - q,
                            format!("`(` after `{name}` is never closed"),
                        ));
                    }
                    match b[k] {
                        b'(' => depth += 1,
                        b')' => {
                            depth -= 1;
                            if depth == 0 {
                                args.push((&t[arg_start..k], arg_start));
                                break;
                            }
                        }
                        b',' if depth == 1 => {
                            args.push((&t[arg_start..k], arg_start));
                            arg_start = k + 1;
                        }
                        _ => {}
                    }
                    k += 1;
                }
                if args.len() == 1 && args[0].0.trim().is_empty() {
                    args.clear();
                }
                pos = k + 1;
            }
            out.push(RawModule {
                name,
                start: mstart,
                end: pos,
                args,
            });
        }
        Ok(out)
    }

    /// A module string with constant parameters (the axiom).
    fn constant_string(
        &mut self,
        line: &Line,
        start: usize,
        end: usize,
    ) -> Result<ModuleString, Error> {
        let mods = self.split_modules(line, start, end)?;
        let mut s = ModuleString::new(Arc::new(Vec::new()));
        let mut params = Vec::new();
        for m in &mods {
            let id = self.intern(m.name);
            params.clear();
            for (k, (a, off)) in m.args.iter().enumerate() {
                if k == 0
                    && id == sym::TILDE
                    && let Some(i) = surface_index(a)
                {
                    params.push(i as f32);
                    continue;
                }
                params.push(self.constant(line, *off, a)?);
            }
            self.check_builtin_arity(id, params.len(), || {
                self.syntax(
                    line,
                    m.start,
                    m.end - m.start,
                    "too many parameters for this turtle symbol",
                )
            })?;
            s.push(id, &params);
        }
        Ok(s)
    }

    fn check_builtin_arity(
        &self,
        id: u16,
        n: usize,
        err: impl FnOnce() -> Error,
    ) -> Result<(), Error> {
        if id < sym::COUNT && n > builtin_max_params(id) {
            return Err(err());
        }
        Ok(())
    }

    fn check_brackets_axiom(&self, line: &Line, s: &ModuleString) -> Result<(), Error> {
        if let Err(m) = bracket_balance(&s.syms) {
            return Err(self.syntax(line, 0, line.text.len(), format!("the axiom {m}")));
        }
        Ok(())
    }

    fn production(&mut self, line: &Line, content: &str) -> Result<(), Error> {
        let lead = content.len() - content.trim_start().len();
        let text = content.trim().to_string();
        let b = content.as_bytes();
        // The arrow, outside parentheses: `-->` preferred over `->`.
        // By character: a byte offset inside a multi-byte character is no
        // place to slice at.
        let find_arrow = |pat: &str| {
            let mut depth = 0i32;
            for (i, c) in content.char_indices() {
                match c {
                    '(' => depth += 1,
                    ')' => depth -= 1,
                    _ if depth == 0 && content[i..].starts_with(pat) => return Some(i),
                    _ => {}
                }
            }
            None
        };
        let (arrow, arrow_len) = match find_arrow("-->") {
            Some(i) => (i, 3),
            None => match find_arrow("->") {
                Some(i) => (i, 2),
                None => {
                    return Err(self.syntax(
                        line,
                        lead,
                        content.len() - lead,
                        "expected a production `pred --> successor`",
                    ));
                }
            },
        };
        let top_level = |from: usize, to: usize, c: u8| -> Option<usize> {
            let mut depth = 0i32;
            (from..to).find(|&i| {
                match b[i] {
                    b'(' => depth += 1,
                    b')' => depth -= 1,
                    _ => {}
                }
                depth == 0 && b[i] == c
            })
        };
        // Left side.
        let colon = top_level(0, arrow, b':');
        let pat_end = colon.unwrap_or(arrow);
        let lt = top_level(0, pat_end, b'<');
        let gt = top_level(lt.map_or(0, |i| i + 1), pat_end, b'>');
        let pred_start = lt.map_or(0, |i| i + 1);
        let pred_end = gt.unwrap_or(pat_end);
        let mut var_names: Vec<String> = Vec::new();
        let lc = match lt {
            Some(i) => self.pattern(line, 0, i, &mut var_names, false)?,
            None => Vec::new(),
        };
        let pred_mods = self.pattern(line, pred_start, pred_end, &mut var_names, false)?;
        if pred_mods.len() != 1 {
            let at = pred_start
                + (content[pred_start..pred_end].len()
                    - content[pred_start..pred_end].trim_start().len());
            return Err(self.syntax(
                line,
                at,
                content[pred_start..pred_end].trim().len(),
                "the predecessor must be exactly one module (contexts go before `<` and after `>`)",
            ));
        }
        let pred = pred_mods[0];
        let rc = match gt {
            Some(i) => self.pattern(line, i + 1, pat_end, &mut var_names, true)?,
            None => Vec::new(),
        };
        let lookup = |n: &str| var_names.iter().position(|v| v == n).map(|i| i as u16);
        let cond = match colon {
            Some(c) => {
                let ctext = &content[c + 1..arrow];
                if ctext.trim() == "*" {
                    None
                } else {
                    let consts = |n: &str| find_define(&self.defines, n);
                    Some(
                        Compiler::compile(&mut self.pool, ctext, &lookup, &consts)
                            .map_err(|e| self.compile_err(line, c + 1, e))?,
                    )
                }
            }
            None => None,
        };
        // Right side.
        let rstart = arrow + arrow_len;
        let pcolon = top_level(rstart, b.len(), b':');
        let succ_end = pcolon.unwrap_or(b.len());
        let prob = match pcolon {
            Some(c) => {
                let consts = |n: &str| find_define(&self.defines, n);
                Some(
                    Compiler::compile(&mut self.pool, &content[c + 1..], &lookup, &consts)
                        .map_err(|e| self.compile_err(line, c + 1, e))?,
                )
            }
            None => None,
        };
        let mods = self.split_modules(line, rstart, succ_end)?;
        let mut succ = Successor::default();
        let interp = self.section == Section::Interpretation;
        let prod_index = if interp {
            self.interp.prods.len()
        } else {
            self.rules.prods.len()
        };
        let succ_text = content[rstart..succ_end].trim();
        let is_empty = succ_text.is_empty() || succ_text == "*" || succ_text == "ε";
        if !is_empty {
            for m in &mods {
                let id = self.intern(m.name);
                if m.args.len() > 255 {
                    return Err(self.syntax(
                        line,
                        m.start,
                        m.end - m.start,
                        "more than 255 parameters",
                    ));
                }
                for (k, (a, off)) in m.args.iter().enumerate() {
                    if k == 0
                        && id == sym::TILDE
                        && lookup(a.trim()).is_none()
                        && let Some(i) = surface_index(a)
                    {
                        let e =
                            Compiler::compile(&mut self.pool, &i.to_string(), &|_| None, &|_| None)
                                .expect("a number compiles");
                        succ.exprs.push(e);
                        continue;
                    }
                    if k == 0
                        && id == sym::TILDE
                        && lookup(a.trim()).is_none()
                        && is_identifier(a.trim())
                        && self.lookup_define(a.trim()).is_none()
                    {
                        return Err(self.syntax(
                            line,
                            *off + (a.len() - a.trim_start().len()),
                            a.trim().len(),
                            format!("unknown surface (known: {})", SURFACE_NAMES.join(", ")),
                        ));
                    }
                    let consts = |n: &str| find_define(&self.defines, n);
                    let e = Compiler::compile(&mut self.pool, a, &lookup, &consts)
                        .map_err(|e| self.compile_err(line, *off, e))?;
                    succ.exprs.push(e);
                }
                let n = m.args.len();
                let err = || Error::Production {
                    file: self.file.clone(),
                    line: line.no,
                    production: text.clone(),
                    message: format!(
                        "`{}` takes at most {} parameter(s), given {}",
                        m.name,
                        if id < sym::COUNT {
                            builtin_max_params(id)
                        } else {
                            0
                        },
                        n
                    ),
                };
                self.check_builtin_arity(id, n, err)?;
                succ.syms.push(id);
                succ.nparams.push(n as u8);
                if !interp {
                    self.produced.push((id, n as u8, prod_index, false));
                }
            }
        }
        if let Err(m) = bracket_balance(&succ.syms) {
            return Err(Error::Production {
                file: self.file.clone(),
                line: line.no,
                production: text,
                message: format!("the successor {m}"),
            });
        }
        if succ.exprs.iter().all(|&e| self.pool.constant(e).is_some()) {
            let mut s = ModuleString::new(Arc::new(Vec::new()));
            let mut k = 0;
            for (i, &id) in succ.syms.iter().enumerate() {
                let n = succ.nparams[i] as usize;
                let vals: Vec<f32> = succ.exprs[k..k + n]
                    .iter()
                    .map(|&e| self.pool.constant(e).unwrap())
                    .collect();
                k += n;
                s.push(id, &vals);
            }
            succ.constant = Some(s);
        }
        let key: String = content[..arrow]
            .chars()
            .filter(|c| !c.is_whitespace())
            .collect();
        let prod = Production {
            line: line.no,
            text,
            lc,
            pred,
            rc,
            cond,
            succ,
            prob,
            nvars: var_names.len(),
            key,
        };
        if interp {
            self.interp.prods.push(prod);
        } else {
            self.rules.prods.push(prod);
        }
        Ok(())
    }

    /// Parses a left-side pattern, giving each formal parameter a slot.
    fn pattern(
        &mut self,
        line: &Line,
        start: usize,
        end: usize,
        vars: &mut Vec<String>,
        right: bool,
    ) -> Result<Vec<PatMod>, Error> {
        let mods = self.split_modules(line, start, end)?;
        let mut out = Vec::new();
        for m in &mods {
            let id = self.intern(m.name);
            if !right && (id == sym::LBRACKET || id == sym::RBRACKET) {
                return Err(self.syntax(
                    line,
                    m.start,
                    1,
                    "brackets are only allowed in the right context",
                ));
            }
            let first = vars.len();
            for (a, off) in &m.args {
                let name = a.trim();
                let at = off + (a.len() - a.trim_start().len());
                if !is_identifier(name) {
                    return Err(self.syntax(
                        line,
                        at,
                        name.len(),
                        "a formal parameter must be a name",
                    ));
                }
                if vars.iter().any(|v| v == name) {
                    return Err(self.syntax(
                        line,
                        at,
                        name.len(),
                        format!("parameter `{name}` is named twice"),
                    ));
                }
                vars.push(name.to_string());
            }
            if vars.len() > 64 {
                return Err(self.syntax(
                    line,
                    m.start,
                    m.end - m.start,
                    "more than 64 formal parameters in one production",
                ));
            }
            out.push(PatMod {
                sym: id,
                arity: m.args.len() as u8,
                first_var: first as u16,
            });
        }
        if right {
            // Brackets in a right context must nest properly, except a `]`
            // may close the branch the predecessor sits in.
            let mut depth = 0i32;
            for p in &out {
                if p.sym == sym::LBRACKET {
                    depth += 1;
                } else if p.sym == sym::RBRACKET {
                    depth -= 1;
                }
            }
            if depth > 0 {
                return Err(self.syntax(
                    line,
                    start,
                    end - start,
                    "unclosed `[` in the right context",
                ));
            }
        }
        Ok(out)
    }

    fn finish(mut self) -> Result<LSystem, Error> {
        let (axiom, _) = self.axiom.take().ok_or_else(|| Error::Invalid {
            file: self.file.clone(),
            message: "no `Axiom:` line".into(),
        })?;
        let n = self.symbols.len();
        if n > u16::MAX as usize {
            return Err(Error::Invalid {
                file: self.file.clone(),
                message: "too many symbols".into(),
            });
        }
        self.rules.finish(n);
        self.interp.finish(n);
        // Arity check: a produced module must have a parameter count some
        // production's pattern (predecessor or context) matches, if any does.
        let mut pattern_arities: Vec<u64> = vec![0; n];
        for p in self.rules.prods.iter().chain(&self.interp.prods) {
            for m in p.lc.iter().chain(std::iter::once(&p.pred)).chain(&p.rc) {
                if m.sym != sym::LBRACKET && m.sym != sym::RBRACKET {
                    pattern_arities[m.sym as usize] |= 1u64 << m.arity.min(63);
                }
            }
        }
        for &(id, arity, prod, _) in &self.produced {
            let mask = pattern_arities[id as usize];
            if mask != 0 && mask & (1u64 << arity.min(63)) == 0 {
                let expected: Vec<String> = (0..64)
                    .filter(|k| mask & (1u64 << k) != 0)
                    .map(|k| k.to_string())
                    .collect();
                let message = format!(
                    "module `{}` is given {} parameter(s), but the productions matching `{}` take {}",
                    self.symbols[id as usize],
                    arity,
                    self.symbols[id as usize],
                    expected.join(" or ")
                );
                return Err(if prod == usize::MAX {
                    Error::Invalid {
                        file: self.file.clone(),
                        message: format!("the axiom: {message}"),
                    }
                } else {
                    let p = &self.rules.prods[prod];
                    Error::Production {
                        file: self.file.clone(),
                        line: p.line,
                        production: p.text.clone(),
                        message,
                    }
                });
            }
        }
        // A name `#ignore` or `#consider` lists but no string holds has
        // no symbol, and nothing to ignore or keep.
        let mut ignore = vec![false; n];
        for name in &self.ignore {
            if let Some(&id) = self.map.get(name.as_str()) {
                ignore[id as usize] = true;
            }
        }
        if !self.consider.is_empty() {
            for (i, ig) in ignore.iter_mut().enumerate() {
                let keep = self
                    .consider
                    .iter()
                    .any(|c| self.map.get(c.as_str()).is_some_and(|&id| id as usize == i));
                *ig = !keep && i != sym::LBRACKET as usize && i != sym::RBRACKET as usize;
            }
        }
        // Brackets are structure, never ignored.
        ignore[sym::LBRACKET as usize] = false;
        ignore[sym::RBRACKET as usize] = false;
        let names = Arc::new(self.symbols);
        let mut axiom_s = ModuleString::new(names.clone());
        axiom_s.syms = axiom.syms;
        axiom_s.starts = axiom.starts;
        axiom_s.params = axiom.params;
        let fix = |rs: &mut RuleSet| {
            for p in &mut rs.prods {
                if let Some(c) = &mut p.succ.constant {
                    c.names = names.clone();
                }
            }
        };
        fix(&mut self.rules);
        fix(&mut self.interp);
        let has_cut = self
            .rules
            .prods
            .iter()
            .any(|p| p.succ.syms.contains(&sym::CUT))
            || axiom_s.syms.contains(&sym::CUT);
        let turtle = TurtleParams::from_defines(&self.defines);
        Ok(LSystem {
            file: self.file,
            names,
            axiom: axiom_s,
            derivation_length: self.derivation_length,
            rules: self.rules,
            interp: self.interp,
            pool: self.pool,
            ignore,
            defines: self.defines,
            turtle,
            has_cut,
            module_limit: super::DEFAULT_MODULE_LIMIT,
            interp_depth: self.interp_depth,
        })
    }
}

fn find_define(defines: &[(String, f32)], name: &str) -> Option<f32> {
    defines.iter().rev().find(|(n, _)| n == name).map(|d| d.1)
}

fn is_identifier(s: &str) -> bool {
    let mut c = s.chars();
    c.next()
        .is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
        && c.all(|c| c.is_ascii_alphanumeric() || c == '_')
}

fn surface_index(arg: &str) -> Option<usize> {
    let a = arg.trim();
    SURFACE_NAMES.iter().position(|n| *n == a)
}

/// Checks `[`/`]` nesting in a symbol sequence.
pub(crate) fn bracket_balance(syms: &[u16]) -> Result<(), &'static str> {
    let mut depth = 0i64;
    for &s in syms {
        if s == sym::LBRACKET {
            depth += 1;
        } else if s == sym::RBRACKET {
            depth -= 1;
            if depth < 0 {
                return Err("has an unbalanced `]`");
            }
        }
    }
    if depth != 0 {
        return Err("has an unclosed `[`");
    }
    Ok(())
}

/// Blanks `/* ... */` comments, keeping line breaks so lines and columns
/// stay true.
fn strip_block_comments(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut rest = text;
    while let Some(i) = rest.find("/*") {
        out.push_str(&rest[..i]);
        match rest[i + 2..].find("*/") {
            Some(j) => {
                for c in rest[i..i + 2 + j + 2].chars() {
                    out.push(if c == '\n' { '\n' } else { ' ' });
                }
                rest = &rest[i + 2 + j + 2..];
            }
            None => {
                for c in rest[i..].chars() {
                    out.push(if c == '\n' { '\n' } else { ' ' });
                }
                rest = "";
            }
        }
    }
    out.push_str(rest);
    out
}
