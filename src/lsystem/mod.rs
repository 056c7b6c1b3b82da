//! L-systems in the notation of *The Algorithmic Beauty of Plants* (ABOP),
//! laid out as cpfg and L-Py grammar files are, grown into triangle meshes.
//!
//! ```text
//! # ABOP fig. 2.6: a monopodial tree (Honda's model)
//! #define r1 0.9
//! #define r2 0.6
//! #define a0 45
//! #define a2 45
//! #define d 137.5
//! #define wr 0.707
//! derivation length: 10
//! Axiom: A(1,10)
//! production:
//! A(l,w) --> !(w)F(l)[&(a0)B(l*r2,w*wr)]/(d)A(l*r1,w*wr)
//! B(l,w) --> !(w)F(l)[-(a2)$C(l*r2,w*wr)]C(l*r1,w*wr)
//! C(l,w) --> !(w)F(l)[+(a2)$B(l*r2,w*wr)]B(l*r1,w*wr)
//! endlsystem
//! ```
//!
//! The pipeline: [`LSystem::parse_file`] (text to rules, [`parse`]),
//! [`LSystem::derive`] (string rewriting on a flat [`ModuleString`],
//! [`derive`]), [`turtle::interpret`] (the 3D turtle, tropism, polygons and
//! surfaces) which tessellates branches as generalized cylinders
//! ([`geometry`]) at a [`Detail`] level; the same derived string can be
//! meshed again at a coarser detail for levels of detail.
//!
//! # Grammar file
//! * `# comment` (and `/* ... */`); `#define name expr` (constants usable in
//!   every expression; `angle`, `step`, `width`, `width_decrement`,
//!   `elasticity`, `tropism_x`, `tropism_y`, `tropism_z` also set the
//!   turtle); `#ignore: + - /` (symbols skipped when matching contexts) or
//!   `#consider: A B` (only these count); `module Apex, Leaf` declares
//!   multi-character names.
//! * `derivation length: N`, `Axiom: ...`, `production:`, then one
//!   production a line, `interpretation:` (the homomorphism, applied once
//!   before the turtle and not part of the derivation), `endlsystem`.
//! * A production: `lc < pred > rc : condition --> successor : probability`,
//!   every part but `pred` and the successor optional; `->` works as `-->`;
//!   a condition `*` means none. Consecutive productions with the same
//!   left-hand side and a probability form one stochastic choice. The first
//!   matching production (or stochastic group) wins, in file order; a module
//!   no production matches is copied unchanged.
//! * `%` cuts the rest of its branch as soon as it is produced.
//!
//! Turtle symbols are listed in [`turtle`].

pub mod derive;
pub(crate) mod expr;
pub mod parse;
pub mod tessellate;
pub mod turtle;

use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::Arc;

pub use derive::{DEFAULT_MODULE_LIMIT, WORK_PER_MODULE_LIMIT};
pub use tessellate::Detail;
pub use turtle::TRIANGLE_LIMIT;
pub use turtle::{Stats, TurtleParams};

use crate::geometry::Mesh;

/// An error in a grammar, its derivation or its interpretation. Every
/// variant names the file; syntax errors the line, column and text, run-time
/// errors the production (its line and source text).
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("{}: {source}", file.display())]
    Io {
        file: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}:{line}:{column}: {message} (at `{text}`)", file.display())]
    Syntax {
        file: PathBuf,
        line: usize,
        column: usize,
        text: String,
        message: String,
    },
    #[error("{}:{line}: production `{production}`: {message}", file.display())]
    Production {
        file: PathBuf,
        line: usize,
        production: String,
        message: String,
    },
    #[error(
        "{}: derivation step {step}: the string grew to {count} modules, over the limit of {limit}",
        file.display()
    )]
    TooManyModules {
        file: PathBuf,
        step: u32,
        count: usize,
        limit: usize,
    },
    #[error(
        "{}: derivation step {step}: {rewritten} modules rewritten over the steps so far, over the \
         limit of {limit} ({WORK_PER_MODULE_LIMIT} x the module limit); lower the derivation length",
        file.display()
    )]
    TooMuchWork {
        file: PathBuf,
        step: u32,
        rewritten: u64,
        limit: u64,
    },
    #[error(
        "{}: derivation step {step}: context matching walked over {walked} modules, over the \
         limit of {WORK_PER_MODULE_LIMIT} x the module limit; contexts are too far apart \
         (`#ignore`d runs or long branches between a module and its context)",
        file.display()
    )]
    TooFarContexts {
        file: PathBuf,
        step: u32,
        walked: u64,
    },
    #[error(
        "{}:{line}: production `{production}`: {message} at derivation step {step}, module {module}",
        file.display()
    )]
    Arithmetic {
        file: PathBuf,
        line: usize,
        production: String,
        step: u32,
        module: usize,
        message: String,
    },
    #[error("{}: turtle: {message} (module {module} `{text}`)", file.display())]
    Turtle {
        file: PathBuf,
        module: usize,
        text: String,
        message: String,
    },
    #[error("{}: {message}", file.display())]
    Invalid { file: PathBuf, message: String },
}

/// A derived string: flat arrays of symbol ids and parameters, no
/// allocation per module. Module `i` is `syms[i]` with parameters
/// `params[starts[i]..starts[i + 1]]`.
///
/// Printed in the grammar's own notation, `A(1,0.5)B[+F(2)]`, with numbers
/// in their shortest exact form (`1`, not `1.0`).
#[derive(Clone, Debug)]
pub struct ModuleString {
    pub(crate) syms: Vec<u16>,
    pub(crate) starts: Vec<u32>,
    pub(crate) params: Vec<f32>,
    pub(crate) names: Arc<Vec<String>>,
    /// The seed the string was derived with (the homomorphism's stochastic
    /// rules and random functions draw from it too).
    pub seed: u64,
}

impl PartialEq for ModuleString {
    fn eq(&self, other: &Self) -> bool {
        self.syms == other.syms
            && self.starts == other.starts
            && self
                .params
                .iter()
                .map(|p| p.to_bits())
                .eq(other.params.iter().map(|p| p.to_bits()))
            && self.names == other.names
    }
}

impl ModuleString {
    pub(crate) fn new(names: Arc<Vec<String>>) -> Self {
        ModuleString {
            syms: Vec::new(),
            starts: vec![0],
            params: Vec::new(),
            names,
            seed: 0,
        }
    }

    /// Number of modules.
    pub fn len(&self) -> usize {
        self.syms.len()
    }

    pub fn is_empty(&self) -> bool {
        self.syms.is_empty()
    }

    /// Total number of parameters.
    pub fn param_count(&self) -> usize {
        self.params.len()
    }

    /// The name of module `i`'s symbol.
    pub fn name(&self, i: usize) -> &str {
        &self.names[self.syms[i] as usize]
    }

    /// The parameters of module `i`.
    pub fn params(&self, i: usize) -> &[f32] {
        &self.params[self.starts[i] as usize..self.starts[i + 1] as usize]
    }

    /// Iterates (name, parameters) pairs.
    pub fn iter(&self) -> impl Iterator<Item = (&str, &[f32])> + '_ {
        (0..self.len()).map(|i| (self.name(i), self.params(i)))
    }

    /// Bytes held by the buffers.
    pub fn memory_bytes(&self) -> usize {
        self.syms.capacity() * 2 + self.starts.capacity() * 4 + self.params.capacity() * 4
    }

    pub(crate) fn clear(&mut self) {
        self.syms.clear();
        self.starts.clear();
        self.starts.push(0);
        self.params.clear();
    }

    #[inline]
    pub(crate) fn push(&mut self, sym: u16, params: &[f32]) {
        self.syms.push(sym);
        self.params.extend_from_slice(params);
        self.starts.push(self.params.len() as u32);
    }

    /// Writes module `i` in grammar notation.
    /// Whether module `i` must be separated from the one before it to read
    /// back the same: two names, one of them longer than one character and
    /// the first without parameters (`plant flower`, not `plantflower`), as
    /// grammars write them.
    pub fn space_before(&self, i: usize) -> bool {
        if i == 0 {
            return false;
        }
        let word = |n: &str| {
            n.chars()
                .next()
                .is_some_and(|c| c.is_alphanumeric() || c == '_')
        };
        let (a, b) = (self.name(i - 1), self.name(i));
        // A parameter list already ends the name before: `Apex(5)FFA`.
        self.params(i - 1).is_empty()
            && word(a)
            && word(b)
            && (a.chars().count() > 1 || b.chars().count() > 1)
    }

    pub fn write_module(&self, f: &mut impl fmt::Write, i: usize) -> fmt::Result {
        f.write_str(self.name(i))?;
        let p = self.params(i);
        if !p.is_empty() {
            f.write_char('(')?;
            for (k, v) in p.iter().enumerate() {
                if k > 0 {
                    f.write_char(',')?;
                }
                // Rust prints the shortest text that reads back to the same
                // f32, and `1` rather than `1.0`.
                write!(f, "{v}")?;
            }
            f.write_char(')')?;
        }
        Ok(())
    }
}

impl fmt::Display for ModuleString {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for i in 0..self.len() {
            if self.space_before(i) {
                f.write_str(" ")?;
            }
            self.write_module(f, i)?;
        }
        Ok(())
    }
}

pub use parse::LSystem;

impl LSystem {
    /// Reads and parses a grammar file.
    pub fn parse_file(path: impl AsRef<Path>) -> Result<LSystem, Error> {
        let path = path.as_ref();
        let text = crate::input::read_to_string(path).map_err(|source| Error::Io {
            file: path.to_path_buf(),
            source,
        })?;
        LSystem::parse_str(&text, path)
    }

    /// Derives and meshes in one call.
    pub fn grow(
        &self,
        steps: Option<u32>,
        seed: u64,
        detail: &Detail,
    ) -> Result<(Mesh, Stats), Error> {
        let s = self.derive(steps, seed)?;
        turtle::interpret(self, &s, detail)
    }

    /// Meshes a string this grammar derived (again, e.g. at a coarser detail).
    pub fn mesh(&self, string: &ModuleString, detail: &Detail) -> Result<(Mesh, Stats), Error> {
        turtle::interpret(self, string, detail)
    }
}
