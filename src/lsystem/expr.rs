//! Arithmetic expressions of parametric productions, compiled to postfix
//! bytecode and run on a small fixed stack.
//!
//! ```text
//! A(x,y) : x > 1 && y <= max(2, sqrt(x)) --> A(x/2, y^2 + uniform(0,1))
//! ```
//!
//! Precedence, lowest first: `?:`, `||`, `&&`, `== !=`, `< <= > >=`,
//! `+ -`, `* / %`, unary `- + !`, `^` (right-associative, so `-2^2 = -4`).
//! Comparisons and logic yield 1 or 0; a value is true when non-zero.
//! Functions: `sin cos tan asin acos atan` (radians), `atan2 sqrt exp log
//! abs floor ceil min max pow sign`, `uniform(a,b)` and `normal(mean,sd)`
//! drawn from the module's seeded stream. Constants: `pi` and every
//! `#define`, folded at compile time.
//!
//! Why bytecode: a derivation evaluates tens of millions of expressions, so
//! evaluation must not allocate or chase tree pointers. All expressions of
//! a grammar share one op array; an [`Expr`] is a range in it.

use rand::Rng;
use rand_pcg::Pcg32;

/// Depth of the evaluation stack; deeper expressions are a syntax error.
pub(crate) const STACK: usize = 32;

/// One bytecode instruction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Op {
    Const(f32),
    Var(u16),
    Neg,
    Not,
    Add,
    Sub,
    Mul,
    Div,
    Rem,
    Pow,
    Lt,
    Le,
    Gt,
    Ge,
    Eq,
    Ne,
    And,
    Or,
    /// `c ? a : b` with the stack holding c, a, b.
    Select,
    F1(Fn1),
    F2(Fn2),
    Uniform,
    Normal,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Fn1 {
    Sin,
    Cos,
    Tan,
    Asin,
    Acos,
    Atan,
    Sqrt,
    Exp,
    Log,
    Abs,
    Floor,
    Ceil,
    Sign,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Fn2 {
    Atan2,
    Min,
    Max,
    Pow,
}

/// A compiled expression: `len` ops starting at `start` in the pool.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Expr {
    pub start: u32,
    pub len: u32,
}

/// What went wrong evaluating an expression.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum EvalError {
    DivisionByZero,
    NotFinite,
}

impl EvalError {
    pub fn describe(self) -> &'static str {
        match self {
            EvalError::DivisionByZero => "division by zero",
            EvalError::NotFinite => "a parameter became NaN or infinite",
        }
    }
}

/// The random stream of one module, keyed by (seed, step, module index) so
/// the result does not depend on how the string is split between threads.
/// The key is hashed and the generator built only if something asks for a
/// number (most modules never do).
pub(crate) struct ModuleRng {
    seed: u64,
    step: u32,
    index: u64,
    key: Option<u64>,
    rng: Option<Pcg32>,
}

/// SplitMix64 finaliser: a cheap, well-mixed hash of a 64-bit key.
#[inline]
pub(crate) fn mix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The key of module `index` at derivation `step` for `seed`.
#[inline]
pub(crate) fn module_key(seed: u64, step: u32, index: u64) -> u64 {
    mix64(mix64(seed ^ ((step as u64) << 40)) ^ index)
}

/// A uniform number in [0, 1) from a hash.
#[inline]
pub(crate) fn unit_from_hash(h: u64) -> f64 {
    (h >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

impl ModuleRng {
    /// The stream of module `index` at derivation `step`.
    #[inline]
    pub fn new(seed: u64, step: u32, index: u64) -> Self {
        ModuleRng {
            seed,
            step,
            index,
            key: None,
            rng: None,
        }
    }

    #[inline]
    fn key(&mut self) -> u64 {
        let (seed, step, index) = (self.seed, self.step, self.index);
        *self
            .key
            .get_or_insert_with(|| module_key(seed, step, index))
    }

    /// The number deciding among stochastic productions.
    #[inline]
    pub fn choice(&mut self) -> f64 {
        unit_from_hash(mix64(self.key() ^ 0x5851_f42d_4c95_7f2d))
    }

    #[inline]
    fn next_unit(&mut self) -> f32 {
        let key = self.key();
        let rng = self
            .rng
            .get_or_insert_with(|| Pcg32::new(key, 0x0a02_bdbf_7bb3_c0a7));
        (rng.next_u32() >> 8) as f32 * (1.0 / (1u32 << 24) as f32)
    }
}

/// The shared op array of a grammar.
#[derive(Clone, Debug, Default)]
pub(crate) struct Pool {
    pub ops: Vec<Op>,
}

impl Pool {
    /// The value of `e` if it is a single constant.
    pub fn constant(&self, e: Expr) -> Option<f32> {
        match &self.ops[e.start as usize..(e.start + e.len) as usize] {
            [Op::Const(c)] => Some(*c),
            _ => None,
        }
    }

    /// Evaluates `e` with the variables bound in `vars`.
    #[inline]
    pub fn eval(&self, e: Expr, vars: &[f32], rng: &mut ModuleRng) -> Result<f32, EvalError> {
        let ops = &self.ops[e.start as usize..(e.start + e.len) as usize];
        // Fast path: most successor parameters are one constant or variable.
        if let [op] = ops {
            let v = match *op {
                Op::Const(c) => c,
                Op::Var(i) => vars[i as usize],
                _ => return self.eval_stack(ops, vars, rng),
            };
            return Ok(v);
        }
        // Fast path: `l*r`, `x-1`, `w/2`... (two leaves and an arithmetic
        // op) skip the stack machine and its initialisation.
        if let [a, b, op] = ops {
            let leaf = |o: &Op| match *o {
                Op::Const(c) => Some(c),
                Op::Var(i) => Some(vars[i as usize]),
                _ => None,
            };
            if let (Some(x), Some(y)) = (leaf(a), leaf(b)) {
                let v = match op {
                    Op::Add => Some(x + y),
                    Op::Sub => Some(x - y),
                    Op::Mul => Some(x * y),
                    Op::Div if y != 0.0 => Some(x / y),
                    _ => None,
                };
                if let Some(v) = v {
                    return if v.is_finite() {
                        Ok(v)
                    } else {
                        Err(EvalError::NotFinite)
                    };
                }
            }
        }
        self.eval_stack(ops, vars, rng)
    }

    fn eval_stack(&self, ops: &[Op], vars: &[f32], rng: &mut ModuleRng) -> Result<f32, EvalError> {
        let mut stack = [0f32; STACK];
        let mut sp = 0usize;
        // A NaN operand is an error even where the result would hide it
        // (`sqrt(-1) > 0`, `min(NaN, 1)`); or-ing a flag costs no branch.
        let mut nan = false;
        macro_rules! bin {
            ($f:expr) => {{
                sp -= 1;
                let b = stack[sp];
                let a = stack[sp - 1];
                nan |= a.is_nan() | b.is_nan();
                stack[sp - 1] = $f(a, b);
            }};
        }
        let truth = |b: bool| if b { 1.0 } else { 0.0 };
        for op in ops {
            match *op {
                Op::Const(c) => {
                    stack[sp] = c;
                    sp += 1;
                }
                Op::Var(i) => {
                    stack[sp] = vars[i as usize];
                    sp += 1;
                }
                Op::Neg => stack[sp - 1] = -stack[sp - 1],
                Op::Not => {
                    nan |= stack[sp - 1].is_nan();
                    stack[sp - 1] = truth(stack[sp - 1] == 0.0)
                }
                Op::Add => bin!(|a, b| a + b),
                Op::Sub => bin!(|a, b| a - b),
                Op::Mul => bin!(|a, b| a * b),
                Op::Div | Op::Rem => {
                    if stack[sp - 1] == 0.0 {
                        return Err(EvalError::DivisionByZero);
                    }
                    if *op == Op::Div {
                        bin!(|a, b| a / b)
                    } else {
                        bin!(|a: f32, b: f32| a.rem_euclid(b))
                    }
                }
                Op::Pow => bin!(|a: f32, b| a.powf(b)),
                Op::Lt => bin!(|a, b| truth(a < b)),
                Op::Le => bin!(|a, b| truth(a <= b)),
                Op::Gt => bin!(|a, b| truth(a > b)),
                Op::Ge => bin!(|a, b| truth(a >= b)),
                Op::Eq => bin!(|a, b| truth(a == b)),
                Op::Ne => bin!(|a, b| truth(a != b)),
                Op::And => bin!(|a, b| truth(a != 0.0 && b != 0.0)),
                Op::Or => bin!(|a, b| truth(a != 0.0 || b != 0.0)),
                Op::Select => {
                    sp -= 2;
                    let (c, a, b) = (stack[sp - 1], stack[sp], stack[sp + 1]);
                    nan |= c.is_nan();
                    stack[sp - 1] = if c != 0.0 { a } else { b };
                }
                Op::F1(f) => {
                    let r = apply1(f, stack[sp - 1]);
                    nan |= r.is_nan();
                    stack[sp - 1] = r
                }
                Op::F2(f) => bin!(|a, b| apply2(f, a, b)),
                Op::Uniform => {
                    let u = rng.next_unit();
                    bin!(|a, b| a + (b - a) * u)
                }
                Op::Normal => {
                    // Box-Muller; 1 - u keeps the logarithm finite.
                    let u1 = 1.0 - rng.next_unit();
                    let u2 = rng.next_unit();
                    let z = (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos();
                    bin!(|m, s| m + s * z)
                }
            }
        }
        debug_assert_eq!(sp, 1);
        let v = stack[0];
        if v.is_finite() && !nan {
            Ok(v)
        } else {
            Err(EvalError::NotFinite)
        }
    }
}

fn apply1(f: Fn1, x: f32) -> f32 {
    match f {
        Fn1::Sin => x.sin(),
        Fn1::Cos => x.cos(),
        Fn1::Tan => x.tan(),
        Fn1::Asin => x.asin(),
        Fn1::Acos => x.acos(),
        Fn1::Atan => x.atan(),
        Fn1::Sqrt => x.sqrt(),
        Fn1::Exp => x.exp(),
        Fn1::Log => x.ln(),
        Fn1::Abs => x.abs(),
        Fn1::Floor => x.floor(),
        Fn1::Ceil => x.ceil(),
        Fn1::Sign => {
            if x > 0.0 {
                1.0
            } else if x < 0.0 {
                -1.0
            } else {
                0.0
            }
        }
    }
}

fn apply2(f: Fn2, a: f32, b: f32) -> f32 {
    match f {
        Fn2::Atan2 => a.atan2(b),
        Fn2::Min => a.min(b),
        Fn2::Max => a.max(b),
        Fn2::Pow => a.powf(b),
    }
}

/// A compile error: byte offset into the expression text and a message.
#[derive(Debug)]
pub(crate) struct CompileError {
    pub offset: usize,
    pub len: usize,
    pub message: String,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Tok<'a> {
    Num(f32),
    Ident(&'a str),
    Sym(&'static str),
    End,
}

/// Compiles expression text. `lookup` resolves a name to a variable slot;
/// `constant` resolves a `#define`.
pub(crate) struct Compiler<'a, 'p> {
    text: &'a str,
    pos: usize,
    tok: Tok<'a>,
    tok_start: usize,
    out: Vec<Op>,
    vars: &'p dyn Fn(&str) -> Option<u16>,
    consts: &'p dyn Fn(&str) -> Option<f32>,
    /// Open subexpressions (parentheses, arguments, ternary branches,
    /// prefix operators): the parser recurses once per level.
    nesting: usize,
}

/// Deepest nesting of subexpressions and prefix operators an expression
/// may have: the recursive-descent parser would otherwise overflow its
/// stack on a pathological grammar (10,000 parentheses).
const MAX_NESTING: usize = 256;

const SYMS: [&str; 22] = [
    "&&", "||", "==", "!=", "<=", ">=", "**", "+", "-", "*", "/", "%", "^", "<", ">", "!", "(",
    ")", ",", "?", ":", "=",
];

impl<'a, 'p> Compiler<'a, 'p> {
    /// Compiles `text` into `pool`, returning its range.
    pub fn compile(
        pool: &mut Pool,
        text: &'a str,
        vars: &'p dyn Fn(&str) -> Option<u16>,
        consts: &'p dyn Fn(&str) -> Option<f32>,
    ) -> Result<Expr, CompileError> {
        let mut c = Compiler {
            text,
            pos: 0,
            tok: Tok::End,
            tok_start: 0,
            out: Vec::new(),
            vars,
            consts,
            nesting: 0,
        };
        c.advance()?;
        if c.tok == Tok::End {
            return Err(c.error("an expression is missing"));
        }
        c.ternary()?;
        if c.tok != Tok::End {
            return Err(c.error("unexpected text after the expression"));
        }
        if max_depth(&c.out) > STACK {
            return Err(CompileError {
                offset: 0,
                len: text.len(),
                message: format!("expression nests deeper than {STACK} values"),
            });
        }
        let ops = fold(c.out);
        let start = pool.ops.len() as u32;
        pool.ops.extend_from_slice(&ops);
        Ok(Expr {
            start,
            len: ops.len() as u32,
        })
    }

    fn error(&self, message: &str) -> CompileError {
        let len = (self.pos - self.tok_start).max(1);
        CompileError {
            offset: self.tok_start,
            len,
            message: message.to_string(),
        }
    }

    fn advance(&mut self) -> Result<(), CompileError> {
        let bytes = self.text.as_bytes();
        while self.pos < bytes.len() && bytes[self.pos].is_ascii_whitespace() {
            self.pos += 1;
        }
        self.tok_start = self.pos;
        if self.pos >= bytes.len() {
            self.tok = Tok::End;
            return Ok(());
        }
        let c = bytes[self.pos];
        if c.is_ascii_digit()
            || (c == b'.' && bytes.get(self.pos + 1).is_some_and(|d| d.is_ascii_digit()))
        {
            let mut end = self.pos;
            while end < bytes.len() && (bytes[end].is_ascii_digit() || bytes[end] == b'.') {
                end += 1;
            }
            if end < bytes.len() && (bytes[end] == b'e' || bytes[end] == b'E') {
                let mut e = end + 1;
                if e < bytes.len() && (bytes[e] == b'+' || bytes[e] == b'-') {
                    e += 1;
                }
                if e < bytes.len() && bytes[e].is_ascii_digit() {
                    while e < bytes.len() && bytes[e].is_ascii_digit() {
                        e += 1;
                    }
                    end = e;
                }
            }
            let s = &self.text[self.pos..end];
            self.pos = end;
            let v: f64 = s.parse().map_err(|_| self.error("malformed number"))?;
            self.tok = Tok::Num(v as f32);
            return Ok(());
        }
        if c.is_ascii_alphabetic() || c == b'_' {
            let mut end = self.pos;
            while end < bytes.len() && (bytes[end].is_ascii_alphanumeric() || bytes[end] == b'_') {
                end += 1;
            }
            self.tok = Tok::Ident(&self.text[self.pos..end]);
            self.pos = end;
            return Ok(());
        }
        for s in SYMS {
            if self.text[self.pos..].starts_with(s) {
                self.pos += s.len();
                self.tok = Tok::Sym(s);
                return Ok(());
            }
        }
        let ch_len = self.text[self.pos..]
            .chars()
            .next()
            .map_or(1, char::len_utf8);
        self.pos += ch_len;
        Err(self.error("unexpected character in expression"))
    }

    fn expect(&mut self, s: &'static str) -> Result<(), CompileError> {
        if self.tok == Tok::Sym(s) {
            self.advance()
        } else {
            Err(self.error(&format!("expected `{s}`")))
        }
    }

    /// Enters one nesting level (left by `self.nesting -= 1`).
    fn nest(&mut self) -> Result<(), CompileError> {
        self.nesting += 1;
        if self.nesting > MAX_NESTING {
            return Err(self.error(&format!(
                "the expression nests deeper than {MAX_NESTING} levels"
            )));
        }
        Ok(())
    }

    fn ternary(&mut self) -> Result<(), CompileError> {
        self.nest()?;
        self.ternary_inner()?;
        self.nesting -= 1;
        Ok(())
    }

    fn ternary_inner(&mut self) -> Result<(), CompileError> {
        self.binary(0)?;
        if self.tok == Tok::Sym("?") {
            self.advance()?;
            self.ternary()?;
            self.expect(":")?;
            self.ternary()?;
            self.out.push(Op::Select);
        }
        Ok(())
    }

    fn binary(&mut self, level: usize) -> Result<(), CompileError> {
        const LEVELS: &[&[(&str, Op)]] = &[
            &[("||", Op::Or)],
            &[("&&", Op::And)],
            &[("==", Op::Eq), ("!=", Op::Ne), ("=", Op::Eq)],
            &[("<", Op::Lt), ("<=", Op::Le), (">", Op::Gt), (">=", Op::Ge)],
            &[("+", Op::Add), ("-", Op::Sub)],
            &[("*", Op::Mul), ("/", Op::Div), ("%", Op::Rem)],
        ];
        if level == LEVELS.len() {
            return self.unary();
        }
        self.binary(level + 1)?;
        while let Tok::Sym(s) = self.tok {
            let Some(&(_, op)) = LEVELS[level].iter().find(|(n, _)| *n == s) else {
                break;
            };
            self.advance()?;
            self.binary(level + 1)?;
            self.out.push(op);
        }
        Ok(())
    }

    fn unary(&mut self) -> Result<(), CompileError> {
        let op = match self.tok {
            Tok::Sym("-") => Some(Op::Neg),
            Tok::Sym("!") => Some(Op::Not),
            Tok::Sym("+") => None,
            _ => return self.power(),
        };
        // A prefix operator: one nesting level.
        self.nest()?;
        self.advance()?;
        self.unary()?;
        if let Some(op) = op {
            self.out.push(op);
        }
        self.nesting -= 1;
        Ok(())
    }

    fn power(&mut self) -> Result<(), CompileError> {
        self.primary()?;
        if self.tok == Tok::Sym("^") || self.tok == Tok::Sym("**") {
            self.advance()?;
            self.unary()?; // right-associative, binds tighter than unary minus on its left
            self.out.push(Op::Pow);
        }
        Ok(())
    }

    fn primary(&mut self) -> Result<(), CompileError> {
        match self.tok {
            Tok::Num(v) => {
                self.out.push(Op::Const(v));
                self.advance()
            }
            Tok::Sym("(") => {
                self.advance()?;
                self.ternary()?;
                self.expect(")")
            }
            Tok::Ident(name) => {
                let start = self.tok_start;
                self.advance()?;
                if self.tok == Tok::Sym("(") {
                    return self.call(name, start);
                }
                if let Some(slot) = (self.vars)(name) {
                    self.out.push(Op::Var(slot));
                } else if let Some(c) = (self.consts)(name) {
                    self.out.push(Op::Const(c));
                } else if name == "pi" || name == "PI" {
                    self.out.push(Op::Const(std::f32::consts::PI));
                } else {
                    return Err(CompileError {
                        offset: start,
                        len: name.len(),
                        message: format!("unknown name `{name}` (not a parameter or #define)"),
                    });
                }
                Ok(())
            }
            Tok::End => Err(self.error("the expression ends too early")),
            _ => Err(self.error("expected a number, a name or `(`")),
        }
    }

    fn call(&mut self, name: &str, start: usize) -> Result<(), CompileError> {
        let (op, arity) = match name {
            "sin" => (Op::F1(Fn1::Sin), 1),
            "cos" => (Op::F1(Fn1::Cos), 1),
            "tan" => (Op::F1(Fn1::Tan), 1),
            "asin" => (Op::F1(Fn1::Asin), 1),
            "acos" => (Op::F1(Fn1::Acos), 1),
            "atan" => (Op::F1(Fn1::Atan), 1),
            "sqrt" => (Op::F1(Fn1::Sqrt), 1),
            "exp" => (Op::F1(Fn1::Exp), 1),
            "log" | "ln" => (Op::F1(Fn1::Log), 1),
            "abs" | "fabs" => (Op::F1(Fn1::Abs), 1),
            "floor" => (Op::F1(Fn1::Floor), 1),
            "ceil" => (Op::F1(Fn1::Ceil), 1),
            "sign" => (Op::F1(Fn1::Sign), 1),
            "atan2" => (Op::F2(Fn2::Atan2), 2),
            "min" => (Op::F2(Fn2::Min), 2),
            "max" => (Op::F2(Fn2::Max), 2),
            "pow" => (Op::F2(Fn2::Pow), 2),
            "uniform" | "ran" => (Op::Uniform, 2),
            "normal" | "nran" => (Op::Normal, 2),
            _ => {
                return Err(CompileError {
                    offset: start,
                    len: name.len(),
                    message: format!("unknown function `{name}`"),
                });
            }
        };
        self.expect("(")?;
        let mut n = 0;
        if self.tok != Tok::Sym(")") {
            loop {
                self.ternary()?;
                n += 1;
                if self.tok == Tok::Sym(",") {
                    self.advance()?;
                } else {
                    break;
                }
            }
        }
        let end = self.pos;
        self.expect(")")?;
        if n != arity {
            return Err(CompileError {
                offset: start,
                len: end - start,
                message: format!("`{name}` takes {arity} argument(s), given {n}"),
            });
        }
        self.out.push(op);
        Ok(())
    }
}

/// Stack depth the op sequence reaches.
fn max_depth(ops: &[Op]) -> usize {
    let mut d: isize = 0;
    let mut m = 0;
    for op in ops {
        d += match op {
            Op::Const(_) | Op::Var(_) => 1,
            Op::Neg | Op::Not | Op::F1(_) => 0,
            Op::Select => -2,
            _ => -1,
        };
        m = m.max(d);
    }
    m as usize
}

/// Folds operations whose operands are all constants (not the random ones,
/// and not those whose constant result would be an error: these stay to
/// report it at evaluation with the production's name).
fn fold(ops: Vec<Op>) -> Vec<Op> {
    let mut out: Vec<Op> = Vec::with_capacity(ops.len());
    let pool = Pool::default();
    for op in ops {
        let n = match op {
            Op::Const(_) | Op::Var(_) | Op::Uniform | Op::Normal => 0,
            Op::Neg | Op::Not | Op::F1(_) => 1,
            Op::Select => 3,
            _ => 2,
        };
        let tail = out.len().saturating_sub(n);
        if n > 0 && out.len() >= n && out[tail..].iter().all(|o| matches!(o, Op::Const(_))) {
            let mut seq: Vec<Op> = out[tail..].to_vec();
            seq.push(op);
            let mut rng = ModuleRng::new(0, 0, 0);
            if let Ok(v) = pool.eval_stack(&seq, &[], &mut rng) {
                out.truncate(tail);
                out.push(Op::Const(v));
                continue;
            }
        }
        out.push(op);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn eval(text: &str, vars: &[f32]) -> Result<f32, EvalError> {
        let mut pool = Pool::default();
        let names = ["x", "y"];
        let lookup = |n: &str| names.iter().position(|m| *m == n).map(|i| i as u16);
        let consts = |n: &str| (n == "k").then_some(10.0);
        let e = Compiler::compile(&mut pool, text, &lookup, &consts).unwrap();
        pool.eval(e, vars, &mut ModuleRng::new(1, 0, 0))
    }

    #[test]
    fn precedence_and_functions() {
        assert_eq!(eval("1 + 2 * 3", &[]), Ok(7.0));
        assert_eq!(eval("-2^2", &[]), Ok(-4.0));
        assert_eq!(eval("2^3^2", &[]), Ok(512.0));
        assert_eq!(eval("x*k - y", &[2.0, 3.0]), Ok(17.0));
        assert_eq!(eval("x > 1 && y <= 3", &[2.0, 3.0]), Ok(1.0));
        assert_eq!(eval("!(x > 1) || 0", &[2.0, 3.0]), Ok(0.0));
        assert_eq!(
            eval("max(x, y) + min(1, 2) + abs(-3)", &[2.0, 3.0]),
            Ok(7.0)
        );
        assert_eq!(eval("x > 1 ? 5 : 6", &[2.0, 0.0]), Ok(5.0));
        assert_eq!(eval("floor(2.7) + ceil(2.1) + sqrt(16)", &[]), Ok(9.0));
        assert!((eval("atan2(1, 1)", &[]).unwrap() - std::f32::consts::FRAC_PI_4).abs() < 1e-6);
        assert_eq!(eval("1e2 + .5", &[]), Ok(100.5));
    }

    #[test]
    fn errors_at_evaluation() {
        assert_eq!(eval("x / y", &[1.0, 0.0]), Err(EvalError::DivisionByZero));
        assert_eq!(eval("sqrt(x - 5)", &[1.0, 0.0]), Err(EvalError::NotFinite));
        assert_eq!(eval("1 / 0", &[]), Err(EvalError::DivisionByZero));
    }

    #[test]
    fn deep_nesting_is_an_error_not_a_stack_overflow() {
        let compile = |text: &str| {
            let mut pool = Pool::default();
            let var = |n: &str| (n == "x").then_some(0u16);
            Compiler::compile(&mut pool, text, &var, &|_| None).map(|_| ())
        };
        let deep = format!("{}x{}", "(".repeat(10_000), ")".repeat(10_000));
        let e = compile(&deep).unwrap_err();
        assert!(e.message.contains("nests deeper than 256"), "{e:?}");
        let minus = format!("{}x", "-".repeat(200_000));
        assert!(
            compile(&minus)
                .unwrap_err()
                .message
                .contains("nests deeper")
        );
        // 255 parentheses are fine (the whole expression is the first level).
        let ok = format!("{}x{}", "(".repeat(255), ")".repeat(255));
        assert_eq!(eval(&ok, &[2.5]).unwrap(), 2.5);
        let over = format!("{}x{}", "(".repeat(256), ")".repeat(256));
        assert!(compile(&over).is_err());
    }

    #[test]
    fn compile_errors_point_at_text() {
        let mut pool = Pool::default();
        let none = |_: &str| None;
        let nonec = |_: &str| None;
        let e = Compiler::compile(&mut pool, "1 + foo", &none, &nonec).unwrap_err();
        assert_eq!((e.offset, e.len), (4, 3));
        let e = Compiler::compile(&mut pool, "1 + (2", &none, &nonec).unwrap_err();
        assert!(e.message.contains("`)`"), "{}", e.message);
        assert!(Compiler::compile(&mut pool, "sin(1, 2)", &none, &nonec).is_err());
    }

    #[test]
    fn constants_fold_but_random_does_not() {
        let mut pool = Pool::default();
        let none = |_: &str| None;
        let nonec = |_: &str| None;
        let e = Compiler::compile(&mut pool, "2 * (3 + 4)", &none, &nonec).unwrap();
        assert_eq!(pool.constant(e), Some(14.0));
        let e = Compiler::compile(&mut pool, "uniform(0, 1)", &none, &nonec).unwrap();
        assert_eq!(pool.constant(e), None);
        let mut a = ModuleRng::new(7, 1, 2);
        let mut b = ModuleRng::new(7, 1, 2);
        let va = pool.eval(e, &[], &mut a).unwrap();
        assert_eq!(va, pool.eval(e, &[], &mut b).unwrap());
        assert!((0.0..1.0).contains(&va));
    }
}
