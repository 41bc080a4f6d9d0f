//! Road geometry: a chain of straight and curved blocks around a reference line.
//!
//! The road is described by its **reference line**, the centre line of the whole carriageway.
//! Every point near the road has road coordinates `(s, t)`: `s` is the arc length along the
//! reference line from the start of the road, `t` the signed lateral offset, positive to the
//! **left** of the direction of travel. With `L` lanes of width `w` the road spans
//! `t ∈ [−W/2, W/2]`, `W = L·w`; lane 0 is the leftmost, lane `L−1` the rightmost, and lane
//! `i`'s centre is at `t = W/2 − (i + ½)·w`.
//!
//! A block is either a straight (start point, heading, length) or a circular arc (centre,
//! radius of the reference line, start angle, sweep, turning direction). Each block's geometry
//! is precomputed once, so projecting a point is a handful of flops (plus one `atan2` on a curve).

use std::f64::consts::PI;

/// A point or vector in the world frame (metres; x east, y north, angles counter-clockwise).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Vec2 {
    pub x: f64,
    pub y: f64,
}

impl Vec2 {
    pub const fn new(x: f64, y: f64) -> Vec2 {
        Vec2 { x, y }
    }
    /// The unit vector at angle `a` (radians, counter-clockwise from +x).
    pub fn from_angle(a: f64) -> Vec2 {
        Vec2::new(a.cos(), a.sin())
    }
    pub fn dot(self, o: Vec2) -> f64 {
        self.x * o.x + self.y * o.y
    }
    /// The z-component of the 3-D cross product (positive when `o` is counter-clockwise of `self`).
    pub fn cross(self, o: Vec2) -> f64 {
        self.x * o.y - self.y * o.x
    }
    pub fn norm(self) -> f64 {
        self.dot(self).sqrt()
    }
    /// Rotated by +90° (the left normal of a direction).
    pub fn perp(self) -> Vec2 {
        Vec2::new(-self.y, self.x)
    }
    pub fn scale(self, k: f64) -> Vec2 {
        Vec2::new(self.x * k, self.y * k)
    }
}

impl std::ops::Add for Vec2 {
    type Output = Vec2;
    fn add(self, o: Vec2) -> Vec2 {
        Vec2::new(self.x + o.x, self.y + o.y)
    }
}

impl std::ops::Sub for Vec2 {
    type Output = Vec2;
    fn sub(self, o: Vec2) -> Vec2 {
        Vec2::new(self.x - o.x, self.y - o.y)
    }
}

/// Wraps an angle into `(−π, π]`.
pub fn wrap_angle(a: f64) -> f64 {
    let mut a = a % (2.0 * PI);
    if a > PI {
        a -= 2.0 * PI;
    } else if a <= -PI {
        a += 2.0 * PI;
    }
    a
}

/// The shape of one block of road.
#[derive(Clone, Debug, PartialEq)]
pub enum BlockShape {
    Straight {
        /// Unit direction of travel.
        dir: Vec2,
    },
    Curve(Curve),
}

/// A circular arc of road: its reference line and where it starts and ends on its circle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Curve {
    pub centre: Vec2,
    /// Radius of the reference line.
    pub radius: f64,
    /// Angle (seen from the centre) of the block's start point.
    pub start_angle: f64,
    /// Swept angle, positive (radians).
    pub sweep: f64,
    /// +1 for a left (counter-clockwise) turn, −1 for a right turn.
    pub turn: f64,
}

impl Curve {
    /// The world point at arc length `u` along the reference line and offset `t` (to the left).
    fn point(&self, u: f64, t: f64) -> Vec2 {
        let phi = self.start_angle + self.turn * u / self.radius;
        self.centre + Vec2::from_angle(phi).scale(self.radius - self.turn * t)
    }

    /// Arc-local `(u, t)` of a world point; `u` may fall outside `[0, length]`.
    fn project(&self, p: Vec2) -> (f64, f64) {
        let v = p - self.centre;
        let r = v.norm();
        let phi = v.y.atan2(v.x);
        // Angle travelled from the start, split in the middle of the unused part of the
        // circle so that points before the start get a small negative value.
        let mut a = self.turn * (phi - self.start_angle);
        let gap = 2.0 * PI - self.sweep;
        a = (a + gap / 2.0).rem_euclid(2.0 * PI) - gap / 2.0;
        (a * self.radius, self.turn * (self.radius - r))
    }

    /// The road edge at offset `t` from the reference line.
    fn edge(&self, t: f64) -> EdgePiece {
        EdgePiece::Arc {
            centre: self.centre,
            radius: self.radius - self.turn * t,
            mid: Vec2::from_angle(self.start_angle + self.turn * self.sweep / 2.0),
            cos_half_sweep: (self.sweep / 2.0).cos(),
        }
    }
}

/// One block of road with its placement in the world.
#[derive(Clone, Debug, PartialEq)]
pub struct Block {
    pub shape: BlockShape,
    /// Start point of the reference line.
    pub start: Vec2,
    /// Heading at the start (radians).
    pub start_heading: f64,
    /// Length of the reference line in this block.
    pub length: f64,
    /// Road `s` where the block starts.
    pub s_start: f64,
    /// Axis-aligned bounding box of the block's surface: (min, max).
    pub bounds: (Vec2, Vec2),
}

impl Block {
    /// Builds a straight block.
    pub fn straight(
        start: Vec2,
        heading: f64,
        length: f64,
        s_start: f64,
        half_width: f64,
    ) -> Block {
        let mut b = Block {
            shape: BlockShape::Straight {
                dir: Vec2::from_angle(heading),
            },
            start,
            start_heading: heading,
            length,
            s_start,
            bounds: (start, start),
        };
        b.bounds = b.compute_bounds(half_width);
        b
    }

    /// Builds a curve turning left (`turn = +1`) or right (`turn = −1`) by `sweep` radians.
    pub fn curve(
        start: Vec2,
        heading: f64,
        radius: f64,
        sweep: f64,
        turn: f64,
        s_start: f64,
        half_width: f64,
    ) -> Block {
        // The centre lies on the inner side: to the left for a left turn.
        let left = Vec2::from_angle(heading).perp();
        let centre = start + left.scale(turn * radius);
        let start_angle = heading - turn * PI / 2.0;
        let mut b = Block {
            shape: BlockShape::Curve(Curve {
                centre,
                radius,
                start_angle,
                sweep,
                turn,
            }),
            start,
            start_heading: heading,
            length: radius * sweep,
            s_start,
            bounds: (start, start),
        };
        b.bounds = b.compute_bounds(half_width);
        b
    }

    fn compute_bounds(&self, half_width: f64) -> (Vec2, Vec2) {
        let (mut lo, mut hi) = (Vec2::new(f64::MAX, f64::MAX), Vec2::new(f64::MIN, f64::MIN));
        let n = 64;
        for i in 0..=n {
            let u = self.length * i as f64 / n as f64;
            for t in [-half_width, half_width] {
                let p = self.point(u, t);
                lo = Vec2::new(lo.x.min(p.x), lo.y.min(p.y));
                hi = Vec2::new(hi.x.max(p.x), hi.y.max(p.y));
            }
        }
        // Pad for the sagitta between samples.
        let pad = 0.5;
        (
            Vec2::new(lo.x - pad, lo.y - pad),
            Vec2::new(hi.x + pad, hi.y + pad),
        )
    }

    /// The world point at block-local arc length `u` (along the reference line) and offset `t`.
    pub fn point(&self, u: f64, t: f64) -> Vec2 {
        match self.shape {
            BlockShape::Straight { dir } => self.start + dir.scale(u) + dir.perp().scale(t),
            BlockShape::Curve(c) => c.point(u, t),
        }
    }

    /// Heading of the reference line at block-local arc length `u`.
    pub fn heading(&self, u: f64) -> f64 {
        match self.shape {
            BlockShape::Straight { .. } => self.start_heading,
            BlockShape::Curve(c) => self.start_heading + c.turn * u / c.radius,
        }
    }

    /// Block-local `(u, t)` of a world point; `u` may fall outside `[0, length]`.
    pub fn project(&self, p: Vec2) -> (f64, f64) {
        match self.shape {
            BlockShape::Straight { dir } => {
                let d = p - self.start;
                (d.dot(dir), d.dot(dir.perp()))
            }
            BlockShape::Curve(c) => c.project(p),
        }
    }
}

/// Where a point is relative to the road.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RoadPoint {
    /// Arc length along the reference line from the start of the road.
    pub s: f64,
    /// Lateral offset from the reference line, positive to the left.
    pub t: f64,
    /// Index of the block the point projects onto.
    pub block: usize,
}

/// A piece of the road's outer edge, for ray casting.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum EdgePiece {
    Segment {
        a: Vec2,
        b: Vec2,
    },
    Arc {
        centre: Vec2,
        radius: f64,
        /// Unit vector from the centre to the middle of the arc.
        mid: Vec2,
        /// `cos(sweep / 2)`: a point on the circle is on the arc when its direction from the
        /// centre has at least this dot product with `mid`.
        cos_half_sweep: f64,
    },
}

impl EdgePiece {
    /// Distance along the ray `o + λ·d` (`d` a unit vector) to the first hit within `max`, if any.
    #[inline]
    pub fn ray_hit(&self, o: Vec2, d: Vec2, max: f64) -> Option<f64> {
        match *self {
            EdgePiece::Segment { a, b } => {
                let e = b - a;
                let denom = d.cross(e);
                if denom.abs() < 1e-12 {
                    return None;
                }
                let ao = a - o;
                let lambda = ao.cross(e) / denom;
                let mu = ao.cross(d) / denom;
                if lambda >= 0.0 && lambda <= max && (-1e-9..=1.0 + 1e-9).contains(&mu) {
                    Some(lambda)
                } else {
                    None
                }
            }
            EdgePiece::Arc {
                centre,
                radius,
                mid,
                cos_half_sweep,
            } => {
                let oc = o - centre;
                let b = oc.dot(d);
                let c = oc.dot(oc) - radius * radius;
                let disc = b * b - c;
                if disc < 0.0 {
                    return None;
                }
                let sq = disc.sqrt();
                for lambda in [-b - sq, -b + sq] {
                    if lambda < 0.0 || lambda > max {
                        continue;
                    }
                    let q = oc + d.scale(lambda);
                    if q.dot(mid) >= cos_half_sweep * radius - 1e-9 {
                        return Some(lambda);
                    }
                }
                None
            }
        }
    }
}

/// The whole road: blocks, lanes and precomputed outer edges.
#[derive(Clone, Debug, PartialEq)]
pub struct Road {
    pub blocks: Vec<Block>,
    pub lanes: usize,
    pub lane_width: f64,
    /// Two edge pieces per block: left edge then right edge.
    pub edges: Vec<EdgePiece>,
    pub length: f64,
}

/// What a road block is, as read from a scenario.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum BlockSpec {
    Straight {
        length: f64,
    },
    /// `angle` in radians, `turn` +1 left / −1 right.
    Curve {
        radius: f64,
        angle: f64,
        turn: f64,
    },
}

impl Road {
    /// Lays the blocks end to end from `start` with heading `heading`.
    pub fn new(
        specs: &[BlockSpec],
        lanes: usize,
        lane_width: f64,
        start: Vec2,
        heading: f64,
    ) -> Road {
        let half = lanes as f64 * lane_width / 2.0;
        let mut blocks = Vec::with_capacity(specs.len());
        let (mut p, mut h, mut s) = (start, heading, 0.0);
        for spec in specs {
            let b = match *spec {
                BlockSpec::Straight { length } => Block::straight(p, h, length, s, half),
                BlockSpec::Curve {
                    radius,
                    angle,
                    turn,
                } => Block::curve(p, h, radius, angle, turn, s, half),
            };
            p = b.point(b.length, 0.0);
            h = b.heading(b.length);
            s += b.length;
            blocks.push(b);
        }
        let mut edges = Vec::with_capacity(2 * blocks.len());
        for b in &blocks {
            for t in [half, -half] {
                edges.push(match b.shape {
                    BlockShape::Straight { .. } => EdgePiece::Segment {
                        a: b.point(0.0, t),
                        b: b.point(b.length, t),
                    },
                    BlockShape::Curve(c) => c.edge(t),
                });
            }
        }
        Road {
            blocks,
            lanes,
            lane_width,
            edges,
            length: s,
        }
    }

    /// Half the width of the carriageway.
    pub fn half_width(&self) -> f64 {
        self.lanes as f64 * self.lane_width / 2.0
    }

    /// Lateral offset of lane `i`'s centre.
    pub fn lane_centre(&self, lane: usize) -> f64 {
        self.half_width() - (lane as f64 + 0.5) * self.lane_width
    }

    /// The lane containing lateral offset `t` (clamped to the road's lanes).
    pub fn lane_at(&self, t: f64) -> usize {
        let i = ((self.half_width() - t) / self.lane_width).floor();
        i.clamp(0.0, (self.lanes - 1) as f64) as usize
    }

    /// The world point at road coordinates `(s, t)` (clamped to the road's extent in `s` blocks,
    /// extending the first and last block beyond the ends).
    pub fn point(&self, s: f64, t: f64) -> Vec2 {
        let i = self.block_at(s);
        let b = &self.blocks[i];
        b.point(s - b.s_start, t)
    }

    /// Heading of the reference line at `s`.
    pub fn heading(&self, s: f64) -> f64 {
        let i = self.block_at(s);
        let b = &self.blocks[i];
        b.heading(s - b.s_start)
    }

    /// The block containing road position `s`.
    pub fn block_at(&self, s: f64) -> usize {
        self.blocks
            .iter()
            .rposition(|b| s >= b.s_start)
            .unwrap_or(0)
    }

    /// Road coordinates of `p`, searching from block `hint` (the block the point was in a moment
    /// ago): cheap and exact as long as the point moved less than a block.
    pub fn project_from(&self, p: Vec2, hint: usize) -> RoadPoint {
        let last = self.blocks.len() - 1;
        let mut i = hint.min(last);
        let mut step = 0i32; // the direction of the previous move, to stop at a numerical sliver
        loop {
            let b = &self.blocks[i];
            let (u, t) = b.project(p);
            if u < 0.0 && i > 0 && step <= 0 {
                i -= 1;
                step = -1;
            } else if u > b.length && i < last && step >= 0 {
                i += 1;
                step = 1;
            } else {
                return RoadPoint {
                    s: b.s_start + u,
                    t,
                    block: i,
                };
            }
        }
    }

    /// Road coordinates of `p` without a hint: the block onto which the point projects with
    /// the smallest lateral offset.
    pub fn project(&self, p: Vec2) -> RoadPoint {
        let mut best = RoadPoint {
            s: 0.0,
            t: f64::INFINITY,
            block: 0,
        };
        let last = self.blocks.len() - 1;
        for (i, b) in self.blocks.iter().enumerate() {
            let (u, t) = b.project(p);
            let inside = (u >= 0.0 || i == 0) && (u <= b.length || i == last);
            if inside && t.abs() < best.t.abs() {
                best = RoadPoint {
                    s: b.s_start + u,
                    t,
                    block: i,
                };
            }
        }
        if best.t.is_finite() {
            best
        } else {
            self.project_from(p, 0)
        }
    }

    /// Whether road coordinates `(s, t)` lie on the carriageway, at least `margin` (m) inside
    /// its edges.
    pub fn on_road(&self, rp: RoadPoint, margin: f64) -> bool {
        rp.s >= 0.0 && rp.t.abs() <= self.half_width() - margin
    }

    /// Indices into [`Road::edges`] of edge pieces whose block lies within `range` of `p`.
    pub fn edges_near(&self, p: Vec2, range: f64, out: &mut Vec<usize>) {
        out.clear();
        for (i, b) in self.blocks.iter().enumerate() {
            let (lo, hi) = b.bounds;
            let dx = (lo.x - p.x).max(p.x - hi.x).max(0.0);
            let dy = (lo.y - p.y).max(p.y - hi.y).max(0.0);
            if dx * dx + dy * dy <= range * range {
                out.push(2 * i);
                out.push(2 * i + 1);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn road() -> Road {
        Road::new(
            &[
                BlockSpec::Straight { length: 50.0 },
                BlockSpec::Curve {
                    radius: 40.0,
                    angle: PI / 2.0,
                    turn: -1.0,
                },
                BlockSpec::Straight { length: 30.0 },
            ],
            2,
            3.5,
            Vec2::new(0.0, 0.0),
            0.0,
        )
    }

    #[test]
    fn point_and_project_are_inverse() {
        let r = road();
        for &(s, t) in &[(10.0, 1.0), (60.0, -2.0), (100.0, 3.0), (130.0, -0.5)] {
            let p = r.point(s, t);
            let rp = r.project(p);
            assert!(
                (rp.s - s).abs() < 1e-9 && (rp.t - t).abs() < 1e-9,
                "{s} {t} → {rp:?}"
            );
            let rp2 = r.project_from(p, 0);
            assert!((rp2.s - s).abs() < 1e-9 && (rp2.t - t).abs() < 1e-9);
        }
    }

    #[test]
    fn right_turn_ends_heading_south() {
        let r = road();
        let end = r.point(r.length, 0.0);
        // 50 m east, then a quarter circle of radius 40 to the right, then 30 m south.
        assert!(
            (end.x - 90.0).abs() < 1e-9 && (end.y + 70.0).abs() < 1e-9,
            "{end:?}"
        );
        assert!((r.heading(r.length) + PI / 2.0).abs() < 1e-12);
        assert_eq!(r.lane_at(r.lane_centre(1)), 1);
        assert_eq!(r.lane_at(r.lane_centre(0)), 0);
    }
}
