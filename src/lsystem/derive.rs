//! Derivation: parallel rewriting of a flat module string.
//!
//! Each step reads the current [`ModuleString`] and writes the next into a
//! second buffer (the two are swapped, so steady-state steps allocate
//! nothing). For every module the productions of its symbol are tried in
//! file order: parameter count, left context, right context, condition,
//! then (for a stochastic group) a choice weighted by the probabilities.
//! A module nothing matches is copied.
//!
//! Context matching is ABOP's bracket-aware one (section 1.8): walking left,
//! a `]` skips the whole branch it closes and a `[` is stepped over (the
//! branch's parent is its left context); walking right, a `[` in the
//! string skips that branch unless the pattern asks for `[`, and a `]` in
//! the pattern skips to the end of the current branch. `#ignore`d symbols
//! are invisible to both walks. So in `ABC[DE][SG[HI[JK]L]MNO]` the
//! production `BC < S > G[H]M` applies to `S`.
//!
//! Randomness (stochastic choice, `uniform`, `normal`) is keyed by (seed,
//! step, module index), so the string is cut into chunks rewritten by rayon
//! in parallel and the result is bitwise the same on any number of threads.

use super::expr::{EvalError, ModuleRng};
use super::parse::{PatMod, Production, RuleSet, sym};
use super::{Error, LSystem, ModuleString};
use rayon::prelude::*;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};

/// Default module-count limit of a derivation.
pub const DEFAULT_MODULE_LIMIT: usize = 50_000_000;

/// The largest module-count limit a derivation may be given (`--limit`):
/// a string of that many modules and its rewrite take about 5 GB.
pub const MAX_MODULE_LIMIT: usize = 200_000_000;

/// A derivation may rewrite at most this many times the module limit in
/// modules, summed over its steps (10^9 by default, about 10 s): a string
/// that grows slowly over very many steps (`A --> [FA]` for 10^6 steps)
/// stays under the module limit but would take quadratic time.
pub const WORK_PER_MODULE_LIMIT: u64 = 20;

/// Strings shorter than this are rewritten on one thread.
const PARALLEL_MIN: usize = 1 << 17;
/// Source modules per parallel chunk.
const CHUNK: usize = 1 << 15;
const NO_MATCH: u32 = u32::MAX;

/// Reusable buffers of a derivation.
#[derive(Default)]
struct Scratch {
    brackets: Vec<u32>,
    stack: Vec<u32>,
    chunks: Vec<ModuleString>,
}

impl LSystem {
    /// Derives `steps` steps (default: the file's `derivation length`) from
    /// the axiom with `seed`.
    pub fn derive(&self, steps: Option<u32>, seed: u64) -> Result<ModuleString, Error> {
        self.derive_each(steps, seed, |_, _| {})
    }

    /// Like [`derive`](Self::derive), calling `each(step, string)` after the
    /// axiom (step 0) and after every step.
    pub fn derive_each(
        &self,
        steps: Option<u32>,
        seed: u64,
        mut each: impl FnMut(u32, &ModuleString),
    ) -> Result<ModuleString, Error> {
        let steps = steps.unwrap_or(self.derivation_length);
        let mut cur = self.axiom.clone();
        cur.seed = seed;
        if self.has_cut {
            apply_cut(&mut cur);
        }
        each(0, &cur);
        let mut next = ModuleString::new(self.names.clone());
        next.seed = seed;
        let mut scratch = Scratch::default();
        let work_limit = self.module_limit as u64 * WORK_PER_MODULE_LIMIT;
        let mut rewritten = 0u64;
        for step in 1..=steps {
            if self.rules.is_empty() {
                each(step, &cur);
                continue;
            }
            rewritten += cur.len() as u64;
            if rewritten > work_limit {
                return Err(Error::TooMuchWork {
                    file: self.file.clone(),
                    step,
                    rewritten,
                    limit: work_limit,
                });
            }
            let budget = work_limit - rewritten;
            rewritten += self.rewrite(
                &self.rules,
                &cur,
                &mut next,
                step,
                seed,
                &mut scratch,
                budget,
            )?;
            if self.has_cut {
                apply_cut(&mut next);
            }
            std::mem::swap(&mut cur, &mut next);
            each(step, &cur);
        }
        Ok(cur)
    }

    /// Applies the `interpretation:` productions (the homomorphism the
    /// turtle sees): once, or `maximum depth:` times so that modules they
    /// produce are interpreted too, stopping early when nothing changes.
    /// Returns `None` when the grammar has none.
    pub fn interpretation(&self, s: &ModuleString) -> Result<Option<ModuleString>, Error> {
        if self.interp.is_empty() {
            return Ok(None);
        }
        let mut out = ModuleString::new(self.names.clone());
        out.seed = s.seed;
        let mut scratch = Scratch::default();
        // The passes share one budget of context-walking work.
        let mut budget = self.module_limit as u64 * WORK_PER_MODULE_LIMIT;
        budget -= self.rewrite(
            &self.interp,
            s,
            &mut out,
            u32::MAX,
            s.seed,
            &mut scratch,
            budget,
        )?;
        let mut prev = ModuleString::new(self.names.clone());
        prev.seed = s.seed;
        for pass in 1..self.interp_depth {
            std::mem::swap(&mut prev, &mut out);
            budget -= self.rewrite(
                &self.interp,
                &prev,
                &mut out,
                u32::MAX - pass,
                s.seed,
                &mut scratch,
                budget,
            )?;
            if out == prev {
                break;
            }
        }
        Ok(Some(out))
    }

    /// One step: `src` rewritten into `dst`. Returns the modules the
    /// context matching walked over, failing when they pass `budget` (with
    /// `#ignore` or long branches a context can be far away, and walking to
    /// it for every module takes quadratic time).
    #[allow(clippy::too_many_arguments)]
    fn rewrite(
        &self,
        rules: &RuleSet,
        src: &ModuleString,
        dst: &mut ModuleString,
        step: u32,
        seed: u64,
        scratch: &mut Scratch,
        budget: u64,
    ) -> Result<u64, Error> {
        if rules.has_context {
            match_brackets(&src.syms, &mut scratch.brackets, &mut scratch.stack);
        }
        let rw = Rewriter {
            lsys: self,
            rules,
            src,
            brackets: &scratch.brackets,
            step,
            seed,
        };
        let n = src.len();
        let limit = self.module_limit;
        dst.clear();
        if n < PARALLEL_MIN {
            let mut vars = [0f32; 64];
            let mut walked = 0u64;
            let mut i = 0;
            while i < n {
                let end = (i + 4096).min(n);
                rw.range(i, end, dst, &mut vars, &mut walked)?;
                if dst.len() > limit {
                    return Err(self.too_many(step, dst.len()));
                }
                if walked > budget {
                    return Err(self.too_far(step, walked));
                }
                i = end;
            }
            return Ok(walked);
        }
        // Parallel: each chunk into its own buffer, then concatenated.
        let nchunks = n.div_ceil(CHUNK);
        if scratch.chunks.len() < nchunks {
            scratch
                .chunks
                .resize_with(nchunks, || ModuleString::new(self.names.clone()));
        }
        let produced = AtomicUsize::new(0);
        let walked = AtomicU64::new(0);
        let results: Vec<Result<(), Error>> = scratch.chunks[..nchunks]
            .par_iter_mut()
            .enumerate()
            .map(|(c, buf)| {
                buf.clear();
                if produced.load(Ordering::Relaxed) > limit {
                    return Err(self.too_many(step, produced.load(Ordering::Relaxed)));
                }
                let mut vars = [0f32; 64];
                let end = ((c + 1) * CHUNK).min(n);
                let mut i = c * CHUNK;
                while i < end {
                    let to = (i + 4096).min(end);
                    let mut w = 0u64;
                    rw.range(i, to, buf, &mut vars, &mut w)?;
                    if buf.len() > limit {
                        return Err(self.too_many(step, buf.len()));
                    }
                    let w = walked.fetch_add(w, Ordering::Relaxed) + w;
                    if w > budget {
                        return Err(self.too_far(step, w));
                    }
                    i = to;
                }
                let total = produced.fetch_add(buf.len(), Ordering::Relaxed) + buf.len();
                if total > limit {
                    return Err(self.too_many(step, total));
                }
                Ok(())
            })
            .collect();
        // Report the first error in string order, not in thread order.
        for r in results {
            r?;
        }
        let chunks = &scratch.chunks[..nchunks];
        let total: usize = chunks.iter().map(|c| c.len()).sum();
        let total_params: usize = chunks.iter().map(|c| c.params.len()).sum();
        if total_params > u32::MAX as usize {
            return Err(self.too_many(step, total));
        }
        // Concatenate in order. One sequential pass: memory bandwidth bound,
        // and unlike a parallel copy into a resized buffer it writes every
        // byte once (no zero fill first).
        dst.syms.reserve(total);
        dst.starts.reserve(total);
        dst.params.reserve(total_params);
        for c in chunks {
            let base = dst.params.len() as u32;
            dst.syms.extend_from_slice(&c.syms);
            dst.params.extend_from_slice(&c.params);
            dst.starts.extend(c.starts[1..].iter().map(|&o| o + base));
        }
        Ok(walked.into_inner())
    }

    fn too_far(&self, step: u32, walked: u64) -> Error {
        Error::TooFarContexts {
            file: self.file.clone(),
            step,
            walked,
        }
    }

    fn too_many(&self, step: u32, count: usize) -> Error {
        Error::TooManyModules {
            file: self.file.clone(),
            step,
            count,
            limit: self.module_limit,
        }
    }
}

/// For every `[` the index of its `]` and back; `NO_MATCH` if unbalanced.
fn match_brackets(syms: &[u16], out: &mut Vec<u32>, stack: &mut Vec<u32>) {
    out.clear();
    out.resize(syms.len(), NO_MATCH);
    stack.clear();
    for (i, &s) in syms.iter().enumerate() {
        if s == sym::LBRACKET {
            stack.push(i as u32);
        } else if s == sym::RBRACKET
            && let Some(o) = stack.pop()
        {
            out[i] = o;
            out[o as usize] = i as u32;
        }
    }
}

/// Removes every `%` and the rest of its branch (up to, not including, the
/// `]` that closes it), compacting in place.
fn apply_cut(s: &mut ModuleString) {
    if !s.syms.contains(&sym::CUT) {
        return;
    }
    let n = s.len();
    let (mut w, mut pw) = (0usize, 0usize);
    let mut i = 0;
    while i < n {
        if s.syms[i] == sym::CUT {
            let mut depth = 0usize;
            i += 1;
            while i < n {
                match s.syms[i] {
                    sym::LBRACKET => depth += 1,
                    sym::RBRACKET if depth == 0 => break,
                    sym::RBRACKET => depth -= 1,
                    _ => {}
                }
                i += 1;
            }
            continue;
        }
        let (a, b) = (s.starts[i] as usize, s.starts[i + 1] as usize);
        s.syms[w] = s.syms[i];
        s.starts[w] = pw as u32;
        s.params.copy_within(a..b, pw);
        pw += b - a;
        w += 1;
        i += 1;
    }
    s.syms.truncate(w);
    s.starts.truncate(w);
    s.starts.push(pw as u32);
    s.params.truncate(pw);
}

/// The read-only state of one rewriting step.
struct Rewriter<'a> {
    lsys: &'a LSystem,
    rules: &'a RuleSet,
    src: &'a ModuleString,
    brackets: &'a [u32],
    step: u32,
    seed: u64,
}

impl Rewriter<'_> {
    #[inline]
    fn copy(&self, i: usize, out: &mut ModuleString) {
        out.push(self.src.syms[i], self.src.params(i));
    }

    /// Rewrites modules `from..to`, copying runs of modules no production
    /// can match as whole slices (most of a grown plant: its old segments).
    fn range(
        &self,
        from: usize,
        to: usize,
        out: &mut ModuleString,
        vars: &mut [f32; 64],
        walked: &mut u64,
    ) -> Result<(), Error> {
        let syms = &self.src.syms;
        let by_symbol = &self.rules.by_symbol;
        let mut i = from;
        while i < to {
            if !by_symbol[syms[i] as usize].is_empty() {
                self.module(i, out, vars, walked)?;
                i += 1;
                continue;
            }
            let mut j = i + 1;
            while j < to && by_symbol[syms[j] as usize].is_empty() {
                j += 1;
            }
            let (p0, p1) = (self.src.starts[i], self.src.starts[j]);
            out.syms.extend_from_slice(&syms[i..j]);
            let base = out.params.len() as u32;
            out.params
                .extend_from_slice(&self.src.params[p0 as usize..p1 as usize]);
            out.starts
                .extend(self.src.starts[i + 1..=j].iter().map(|&o| o - p0 + base));
            i = j;
        }
        Ok(())
    }

    /// Rewrites module `i` into `out`.
    #[inline]
    fn module(
        &self,
        i: usize,
        out: &mut ModuleString,
        vars: &mut [f32; 64],
        walked: &mut u64,
    ) -> Result<(), Error> {
        let s = self.src.syms[i];
        let groups = &self.rules.by_symbol[s as usize];
        if groups.is_empty() {
            self.copy(i, out);
            return Ok(());
        }
        let params = self.src.params(i);
        // Every slot a production reads is bound before it is read, so the
        // buffer is reused across modules without clearing.
        for &g in groups {
            let group = self.rules.groups[g as usize];
            let p0 = &self.rules.prods[group.first as usize];
            if p0.pred.arity as usize != params.len() {
                continue;
            }
            let fv = p0.pred.first_var as usize;
            vars[fv..fv + params.len()].copy_from_slice(params);
            if !p0.lc.is_empty() && !self.left(i, &p0.lc, vars, walked) {
                continue;
            }
            if !p0.rc.is_empty() && !self.right(i, &p0.rc, vars, walked) {
                continue;
            }
            let mut rng = ModuleRng::new(self.seed, self.step, i as u64);
            if let Some(c) = p0.cond {
                let v = self
                    .lsys
                    .pool
                    .eval(c, vars, &mut rng)
                    .map_err(|e| self.arith(p0, i, e))?;
                if v == 0.0 {
                    continue;
                }
            }
            let chosen = if group.count == 1 {
                p0
            } else {
                self.choose(
                    group.first as usize,
                    group.count as usize,
                    i,
                    &vars[..],
                    &mut rng,
                )?
            };
            return self.emit(chosen, i, vars, &mut rng, out);
        }
        self.copy(i, out);
        Ok(())
    }

    fn choose(
        &self,
        first: usize,
        count: usize,
        i: usize,
        vars: &[f32],
        rng: &mut ModuleRng,
    ) -> Result<&Production, Error> {
        let prods = &self.rules.prods[first..first + count];
        let mut weights = [0f64; 64];
        let mut total = 0.0;
        for (k, p) in prods.iter().enumerate() {
            let w = self
                .lsys
                .pool
                .eval(p.prob.expect("grouped"), vars, rng)
                .map_err(|e| self.arith(p, i, e))?;
            if w < 0.0 {
                return Err(self.lsys_err(p, i, "a negative probability"));
            }
            if k < 64 {
                weights[k] = w as f64;
            }
            total += w as f64;
        }
        if total <= 0.0 {
            return Err(self.lsys_err(
                &prods[0],
                i,
                "the probabilities of this predecessor sum to zero",
            ));
        }
        // Probabilities are normalised by their sum.
        let mut r = rng.choice() * total;
        for (k, p) in prods.iter().enumerate().take(64) {
            r -= weights[k];
            if r < 0.0 {
                return Ok(p);
            }
        }
        Ok(&prods[count.min(64) - 1])
    }

    #[inline]
    fn emit(
        &self,
        p: &Production,
        i: usize,
        vars: &[f32],
        rng: &mut ModuleRng,
        out: &mut ModuleString,
    ) -> Result<(), Error> {
        let succ = &p.succ;
        if let Some(c) = &succ.constant {
            let base = out.params.len() as u32;
            out.syms.extend_from_slice(&c.syms);
            out.params.extend_from_slice(&c.params);
            out.starts.extend(c.starts[1..].iter().map(|&o| o + base));
            return Ok(());
        }
        let mut e = 0;
        for (k, &s) in succ.syms.iter().enumerate() {
            out.syms.push(s);
            for _ in 0..succ.nparams[k] {
                let v = self
                    .lsys
                    .pool
                    .eval(succ.exprs[e], vars, rng)
                    .map_err(|err| self.arith(p, i, err))?;
                out.params.push(v);
                e += 1;
            }
            out.starts.push(out.params.len() as u32);
        }
        Ok(())
    }

    fn arith(&self, p: &Production, module: usize, e: EvalError) -> Error {
        self.lsys_err(p, module, e.describe())
    }

    fn lsys_err(&self, p: &Production, module: usize, message: &str) -> Error {
        Error::Arithmetic {
            file: self.lsys.file.clone(),
            line: p.line,
            production: p.text.clone(),
            step: self.step,
            module,
            message: message.to_string(),
        }
    }

    #[inline]
    fn bind(&self, j: usize, p: &PatMod, vars: &mut [f32]) -> bool {
        let params = self.src.params(j);
        if self.src.syms[j] != p.sym || params.len() != p.arity as usize {
            return false;
        }
        let fv = p.first_var as usize;
        vars[fv..fv + params.len()].copy_from_slice(params);
        true
    }

    /// Left context, walking towards the root.
    fn left(&self, i: usize, lc: &[PatMod], vars: &mut [f32], walked: &mut u64) -> bool {
        let syms = &self.src.syms;
        let ignore = &self.lsys.ignore;
        let mut j = i;
        for p in lc.iter().rev() {
            loop {
                *walked += 1;
                if j == 0 {
                    return false;
                }
                j -= 1;
                let s = syms[j];
                if s == sym::RBRACKET {
                    let m = self.brackets[j];
                    if m == NO_MATCH {
                        return false;
                    }
                    j = m as usize;
                    continue;
                }
                if s == sym::LBRACKET || ignore[s as usize] {
                    continue;
                }
                break;
            }
            if !self.bind(j, p, vars) {
                return false;
            }
        }
        true
    }

    /// Right context, walking towards the tips.
    fn right(&self, i: usize, rc: &[PatMod], vars: &mut [f32], walked: &mut u64) -> bool {
        let syms = &self.src.syms;
        let n = syms.len();
        let ignore = &self.lsys.ignore;
        let mut j = i + 1;
        for p in rc {
            if p.sym == sym::RBRACKET {
                // Skip to the end of the current branch.
                loop {
                    *walked += 1;
                    if j >= n {
                        return false;
                    }
                    match syms[j] {
                        sym::LBRACKET => {
                            let m = self.brackets[j];
                            if m == NO_MATCH {
                                return false;
                            }
                            j = m as usize + 1;
                        }
                        sym::RBRACKET => {
                            j += 1;
                            break;
                        }
                        _ => j += 1,
                    }
                }
                continue;
            }
            loop {
                *walked += 1;
                if j >= n {
                    return false;
                }
                let s = syms[j];
                if p.sym == sym::LBRACKET {
                    if s == sym::LBRACKET {
                        break;
                    }
                    if s != sym::RBRACKET && ignore[s as usize] {
                        j += 1;
                        continue;
                    }
                    return false;
                }
                if s == sym::LBRACKET {
                    let m = self.brackets[j];
                    if m == NO_MATCH {
                        return false;
                    }
                    j = m as usize + 1;
                    continue;
                }
                if s == sym::RBRACKET {
                    return false;
                }
                if ignore[s as usize] {
                    j += 1;
                    continue;
                }
                break;
            }
            if !self.bind(j, p, vars) {
                return false;
            }
            j += 1;
        }
        true
    }
}
