//! The 3D turtle of ABOP chapters 1.5 and 2.
//!
//! The turtle has a position and an orthonormal frame: heading `H`, left
//! `L` and up `U = H x L`. It starts at the origin with `H = +y` (up, the
//! scene's up axis), `L = -x`, `U = +z`, width `#define width` (default
//! 0.1) and step `#define step` (default 1). Angles default to
//! `#define angle` (default 90 degrees); a parameter overrides.
//!
//! | symbol | action |
//! |---|---|
//! | `F(l)` `G(l)` | move `l` forward drawing a branch segment (in a polygon: `F` records a vertex, `G` does not) |
//! | `f(l)` | move without drawing (ends the branch; in a polygon records a vertex) |
//! | `+(a)` `-(a)` | turn left / right about `U` |
//! | `&(a)` `^(a)` | pitch down / up about `L` |
//! | `\(a)` `/(a)` | roll left / right about `H` |
//! | `\|` | turn around |
//! | `$` | roll so that `L` is horizontal |
//! | `[` `]` | push / pop the turtle state |
//! | `!(w)` | set the width (times `#define width_scale`, default 1); `!` alone multiplies it by `width_decrement` (0.7) |
//! | `'(i)` | set the material slot; `'` alone increments it |
//! | `{` `.` `}` | start a polygon, record a vertex, close it (a leaf) |
//! | `~(name, s)` | a predefined surface (`leaf`, `petal`) of size `s`; with `#define leaf_cards N` a leaf is a card into an N x N atlas |
//! | `%` | cut (see derivation) |
//!
//! Tropism (ABOP section 2.2): after each drawn segment the frame turns by
//! `e |H x T|` about `H x T`, with `T = (tropism_x, tropism_y, tropism_z)`
//! (default `(0, -1, 0)`, gravity) and `e = elasticity` (default 0).
//!
//! Material slots: branches 0 (bark), polygons and `~(leaf)` 1 (leaf),
//! `~(petal)` 2 (flower), unless `'` chose a slot.

use super::expr::EvalError;
use super::parse::sym;
use super::tessellate::{Builder, Detail, SLOT_BARK, SLOT_LEAF};
use super::{Error, LSystem, ModuleString};
use crate::geometry::Mesh;
use glam::{Quat, Vec3};

/// Turtle defaults of a grammar, from its `#define`s.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TurtleParams {
    /// Degrees.
    pub angle: f32,
    pub step: f32,
    pub width: f32,
    pub width_scale: f32,
    pub width_decrement: f32,
    pub tropism: Vec3,
    pub elasticity: f32,
    /// Leaves as cards: `~(leaf, s)` becomes one quad `s` long and wide
    /// whose UVs span one cell of a `leaf_cards x leaf_cards` atlas (a
    /// hash of the leaf's index picks the cell); 0 keeps the polygon
    /// leaf. `#define leaf_cards N`, or the species' `leaf_cards`.
    pub leaf_cards: u32,
}

impl Default for TurtleParams {
    fn default() -> Self {
        TurtleParams {
            angle: 90.0,
            step: 1.0,
            width: 0.1,
            width_scale: 1.0,
            width_decrement: 0.7,
            tropism: Vec3::new(0.0, -1.0, 0.0),
            elasticity: 0.0,
            leaf_cards: 0,
        }
    }
}

impl TurtleParams {
    pub(crate) fn from_defines(defines: &[(String, f32)]) -> Self {
        let mut t = TurtleParams::default();
        for (name, v) in defines {
            let v = *v;
            match name.as_str() {
                "angle" | "delta" => t.angle = v,
                "step" => t.step = v,
                "width" => t.width = v,
                "width_scale" => t.width_scale = v,
                "width_decrement" => t.width_decrement = v,
                "elasticity" => t.elasticity = v,
                "leaf_cards" => t.leaf_cards = v.clamp(0.0, 16.0) as u32,
                "tropism_x" => t.tropism.x = v,
                "tropism_y" => t.tropism.y = v,
                "tropism_z" => t.tropism.z = v,
                _ => {}
            }
        }
        t
    }
}

/// Counts from interpreting a string.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Stats {
    /// Modules of the derived string.
    pub modules: usize,
    pub triangles: usize,
    pub vertices: usize,
    /// Tubes (connected branches).
    pub branches: usize,
    /// Drawn `F` segments.
    pub segments: usize,
    /// Segments left out as thinner than `min_branch_width`.
    pub segments_pruned: usize,
    /// Leaves emitted (polygons and leaf surfaces).
    pub leaves: usize,
    /// Flowers emitted (petal surfaces, polygons in the flower slot).
    pub flowers: usize,
    /// Leaves and petals dropped by `leaf_keep`.
    pub leaves_pruned: usize,
}

/// The turtle's position and frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frame {
    pub position: Vec3,
    pub heading: Vec3,
    pub left: Vec3,
    pub up: Vec3,
    pub width: f32,
}

#[derive(Clone, Copy, Debug)]
struct State {
    pos: Vec3,
    h: Vec3,
    l: Vec3,
    u: Vec3,
    width: f32,
    material: Option<u16>,
    tube: u32,
}

const NO_TUBE: u32 = u32::MAX;

/// Most triangles a grammar's mesh may have (2^24; the plants here have
/// 10^4 to 10^5, and a BLAS over this many takes about 2 GB to build).
pub const TRIANGLE_LIMIT: usize = 1 << 24;

/// Interprets `string` (after the grammar's `interpretation:` rules) and
/// tessellates it at `detail`.
pub fn interpret(
    lsys: &LSystem,
    string: &ModuleString,
    detail: &Detail,
) -> Result<(Mesh, Stats), Error> {
    let (mesh, stats, _) = run(lsys, string, detail)?;
    Ok((mesh, stats))
}

/// The turtle's frame after interpreting `string`.
pub fn final_frame(lsys: &LSystem, string: &ModuleString) -> Result<Frame, Error> {
    let d = Detail {
        sides: 3,
        ..Detail::lowest()
    };
    Ok(run(lsys, string, &d)?.2)
}

fn run(
    lsys: &LSystem,
    string: &ModuleString,
    detail: &Detail,
) -> Result<(Mesh, Stats, Frame), Error> {
    detail.validate().map_err(|message| Error::Invalid {
        file: lsys.file.clone(),
        message,
    })?;
    let mapped = lsys.interpretation(string)?;
    let s = mapped.as_ref().unwrap_or(string);
    let mut turtle = Turtle::new(lsys.turtle, detail);
    turtle.b.stats.modules = string.len();
    let turtle_err = |i: usize, message: &str| {
        let mut text = String::new();
        let _ = s.write_module(&mut text, i);
        Error::Turtle {
            file: lsys.file.clone(),
            module: i,
            text,
            message: message.to_string(),
        }
    };
    for i in 0..s.len() {
        if turtle.b.mesh.triangles.len() > TRIANGLE_LIMIT {
            return Err(turtle_err(
                i,
                &format!(
                    "the mesh grew past {TRIANGLE_LIMIT} triangles (about 1 GB); lower the \
                     derivation length or the detail"
                ),
            ));
        }
        let id = s.syms[i];
        if id >= sym::COUNT {
            continue;
        }
        turtle
            .module(id, s.params(i))
            .map_err(|m| turtle_err(i, m))?;
    }
    let (mut mesh, frame, mut stats) = turtle.finish();
    if mesh.positions.iter().any(|p| !p.is_finite()) || !frame.position.is_finite() {
        return Err(Error::Invalid {
            file: lsys.file.clone(),
            message: EvalError::NotFinite
                .describe()
                .replace("a parameter", "the turtle position"),
        });
    }
    if mesh.material_slots.iter().all(|&m| m == 0) {
        mesh.material_slots.clear();
    }
    stats.triangles = mesh.triangles.len();
    stats.vertices = mesh.positions.len();
    Ok((mesh, stats, frame))
}

/// The turtle while it interprets a string: its state, the branch stack,
/// the open polygons and the mesh being built.
struct Turtle {
    b: Builder,
    tp: TurtleParams,
    st: State,
    stack: Vec<State>,
    /// Open polygons: the first vertex in `verts` and the material.
    polys: Vec<(usize, Option<u16>)>,
    verts: Vec<Vec3>,
    default_angle: f32,
    tropism: bool,
}

impl Turtle {
    fn new(tp: TurtleParams, detail: &Detail) -> Self {
        Turtle {
            b: Builder::new(detail),
            tp,
            st: State {
                pos: Vec3::ZERO,
                h: Vec3::Y,
                l: Vec3::NEG_X,
                u: Vec3::Z,
                width: tp.width,
                material: None,
                tube: NO_TUBE,
            },
            stack: Vec::new(),
            polys: Vec::new(),
            verts: Vec::new(),
            default_angle: tp.angle.to_radians(),
            tropism: tp.elasticity != 0.0 && tp.tropism != Vec3::ZERO,
        }
    }

    /// Interprets one built-in module with parameters `p`; an error is a
    /// message about it.
    fn module(&mut self, id: u16, p: &[f32]) -> Result<(), &'static str> {
        let st = &mut self.st;
        let angle = || p.first().map_or(self.default_angle, |a| a.to_radians());
        match id {
            sym::F | sym::G | sym::F_MOVE => self.forward(id, p),
            sym::PLUS => turn(&mut st.h, &mut st.l, angle()),
            sym::MINUS => turn(&mut st.h, &mut st.l, -angle()),
            sym::AMP => {
                turn(&mut st.h, &mut st.u, -angle());
            }
            sym::CARET => turn(&mut st.h, &mut st.u, angle()),
            sym::BACKSLASH => turn(&mut st.l, &mut st.u, angle()),
            sym::SLASH => turn(&mut st.l, &mut st.u, -angle()),
            sym::PIPE => {
                st.h = -st.h;
                st.l = -st.l;
            }
            sym::DOLLAR => {
                let l = Vec3::Y.cross(st.h);
                if l.length_squared() > 1e-10 {
                    st.l = l.normalize();
                    st.u = st.h.cross(st.l);
                }
            }
            sym::LBRACKET => {
                self.stack.push(*st);
                st.tube = NO_TUBE;
            }
            sym::RBRACKET => {
                let Some(top) = self.stack.pop() else {
                    return Err("`]` without a matching `[`");
                };
                self.b.end_tube(st.tube);
                *st = top;
            }
            sym::BANG => {
                st.width = match p.first() {
                    Some(&w) => w * self.tp.width_scale,
                    None => st.width * self.tp.width_decrement,
                };
            }
            sym::QUOTE => {
                st.material = Some(match p.first() {
                    Some(&m) => m.clamp(0.0, u16::MAX as f32) as u16,
                    None => st.material.unwrap_or(0).saturating_add(1),
                });
            }
            sym::LBRACE => self.polys.push((self.verts.len(), st.material)),
            sym::DOT if !self.polys.is_empty() => self.verts.push(st.pos),
            sym::RBRACE => {
                let Some((start, material)) = self.polys.pop() else {
                    return Err("`}` without a matching `{`");
                };
                if self.verts.len() - start >= 3
                    && let Some(scale) = self.b.next_leaf()
                {
                    self.b
                        .polygon(&self.verts[start..], scale, material.unwrap_or(SLOT_LEAF));
                }
                self.verts.truncate(start);
            }
            sym::TILDE => {
                let surface = p.first().map_or(0, |&v| v.max(0.0) as usize);
                let size = p.get(1).copied().unwrap_or(1.0);
                if let Some(scale) = self.b.next_leaf() {
                    let right = st.h.cross(st.u);
                    if surface == 0 && self.tp.leaf_cards > 0 {
                        let frame = [right, st.h, st.u];
                        let slot = st.material.unwrap_or(SLOT_LEAF);
                        self.b
                            .card(st.pos, frame, size * scale, self.tp.leaf_cards, slot);
                        return Ok(());
                    }
                    self.b.surface(
                        surface,
                        st.pos,
                        right,
                        st.h,
                        st.u,
                        size * scale,
                        st.material,
                    );
                }
            }
            _ => {}
        }
        Ok(())
    }

    /// `F`, `G` and `f`: a step forward; `F` draws a branch segment
    /// outside polygons (or pruned below the detail's width), then bends
    /// towards the tropism vector.
    fn forward(&mut self, id: u16, p: &[f32]) {
        let (tp, st, b) = (&self.tp, &mut self.st, &mut self.b);
        let len = p.first().copied().unwrap_or(tp.step);
        let in_poly = !self.polys.is_empty();
        let from = st.pos;
        st.pos += st.h * len;
        if in_poly {
            if id != sym::G {
                self.verts.push(st.pos);
            }
            return;
        }
        if id == sym::F_MOVE {
            b.end_tube(st.tube);
            st.tube = NO_TUBE;
            return;
        }
        if st.width < b.min_width() || len == 0.0 {
            b.end_tube(st.tube);
            st.tube = NO_TUBE;
            if len != 0.0 {
                b.stats.segments_pruned += 1;
            }
        } else {
            let dir = if len > 0.0 { st.h } else { -st.h };
            let material = st.material.unwrap_or(SLOT_BARK);
            st.tube = b.segment(st.tube, from, dir, len.abs(), st.width, st.l, material);
        }
        if self.tropism {
            let axis = st.h.cross(tp.tropism);
            let a = tp.elasticity * axis.length();
            if a.abs() > 1e-9 {
                let q = Quat::from_axis_angle(axis.normalize(), a);
                st.h = q * st.h;
                st.l = q * st.l;
            }
        }
        orthonormalize(st);
    }

    /// Closes every open tube: the mesh, the final frame and the counts.
    fn finish(mut self) -> (Mesh, Frame, Stats) {
        self.b.end_tube(self.st.tube);
        while let Some(top) = self.stack.pop() {
            self.b.end_tube(top.tube);
        }
        let st = self.st;
        let frame = Frame {
            position: st.pos,
            heading: st.h,
            left: st.l,
            up: st.u,
            width: st.width,
        };
        let mesh = std::mem::take(&mut self.b.mesh);
        (mesh, frame, self.b.stats)
    }
}

/// Rotates the pair (a, b) by `angle` in their plane: `a` turns towards `b`.
#[inline]
fn turn(a: &mut Vec3, b: &mut Vec3, angle: f32) {
    let (s, c) = angle.sin_cos();
    let (na, nb) = (*a * c + *b * s, *b * c - *a * s);
    *a = na;
    *b = nb;
}

/// Keeps the frame orthonormal against rounding drift.
#[inline]
fn orthonormalize(st: &mut State) {
    st.h = st.h.normalize();
    st.l = (st.l - st.h * st.l.dot(st.h)).normalize();
    st.u = st.h.cross(st.l);
}
