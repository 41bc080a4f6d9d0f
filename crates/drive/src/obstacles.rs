//! Static obstacles as exact shapes, and a uniform grid that finds the ones near a point.
//!
//! Every obstacle is made of primitive shapes: a traffic cone is a circle, a broken-down
//! vehicle or a barrier an oriented rectangle. Sensors and collision tests work on primitives;
//! the [`ObstacleGrid`] buckets primitives by the grid cell of their centre, so a query near
//! the car visits only nearby cells and its cost does not grow with far-away obstacles.

use crate::geometry::Vec2;

/// A primitive footprint.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shape {
    Circle {
        centre: Vec2,
        radius: f64,
    },
    /// An oriented rectangle: `axis` is the unit direction of its length.
    Rect {
        centre: Vec2,
        axis: Vec2,
        half_length: f64,
        half_width: f64,
    },
}

impl Shape {
    pub fn centre(&self) -> Vec2 {
        match *self {
            Shape::Circle { centre, .. } | Shape::Rect { centre, .. } => centre,
        }
    }

    /// Radius of the smallest circle around the centre that contains the shape.
    pub fn bounding_radius(&self) -> f64 {
        match *self {
            Shape::Circle { radius, .. } => radius,
            Shape::Rect {
                half_length,
                half_width,
                ..
            } => half_length.hypot(half_width),
        }
    }

    /// The corners of a rectangle (empty for a circle).
    pub fn corners(&self) -> Option<[Vec2; 4]> {
        match *self {
            Shape::Circle { .. } => None,
            Shape::Rect {
                centre,
                axis,
                half_length,
                half_width,
            } => Some(rect_corners(centre, axis, half_length, half_width)),
        }
    }

    /// Distance along the ray `o + λ·d` (`d` unit) to the first hit in `[0, max]`; a ray
    /// starting inside the shape hits at 0.
    #[inline]
    pub fn ray_hit(&self, o: Vec2, d: Vec2, max: f64) -> Option<f64> {
        match *self {
            Shape::Circle { centre, radius } => {
                let oc = o - centre;
                let c = oc.dot(oc) - radius * radius;
                if c <= 0.0 {
                    return Some(0.0);
                }
                let b = oc.dot(d);
                let disc = b * b - c;
                if b > 0.0 || disc < 0.0 {
                    return None;
                }
                let lambda = -b - disc.sqrt();
                (lambda <= max).then_some(lambda)
            }
            Shape::Rect {
                centre,
                axis,
                half_length,
                half_width,
            } => {
                // Slab test in the rectangle's own frame.
                let rel = o - centre;
                let side = axis.perp();
                let (ox, oy) = (rel.dot(axis), rel.dot(side));
                let (dx, dy) = (d.dot(axis), d.dot(side));
                let (mut lo, mut hi) = (0.0f64, max);
                for (oo, dd, h) in [(ox, dx, half_length), (oy, dy, half_width)] {
                    if dd.abs() < 1e-12 {
                        if oo.abs() > h {
                            return None;
                        }
                    } else {
                        let inv = 1.0 / dd;
                        let (mut a, mut b) = ((-h - oo) * inv, (h - oo) * inv);
                        if a > b {
                            std::mem::swap(&mut a, &mut b);
                        }
                        lo = lo.max(a);
                        hi = hi.min(b);
                        if lo > hi {
                            return None;
                        }
                    }
                }
                Some(lo)
            }
        }
    }

    /// Whether this shape overlaps the rectangle `(centre, axis, half_length, half_width)`.
    pub fn overlaps_rect(&self, centre: Vec2, axis: Vec2, hl: f64, hw: f64) -> bool {
        match *self {
            Shape::Circle {
                centre: c,
                radius: r,
            } => {
                let rel = c - centre;
                let (x, y) = (rel.dot(axis), rel.dot(axis.perp()));
                let dx = (x.abs() - hl).max(0.0);
                let dy = (y.abs() - hw).max(0.0);
                dx * dx + dy * dy < r * r
            }
            Shape::Rect {
                centre: c2,
                axis: a2,
                half_length: hl2,
                half_width: hw2,
            } => {
                // Separating axis theorem on the four edge normals.
                let d = c2 - centre;
                for ax in [axis, axis.perp(), a2, a2.perp()] {
                    let ra = hl * axis.dot(ax).abs() + hw * axis.perp().dot(ax).abs();
                    let rb = hl2 * a2.dot(ax).abs() + hw2 * a2.perp().dot(ax).abs();
                    if d.dot(ax).abs() >= ra + rb {
                        return false;
                    }
                }
                true
            }
        }
    }
}

/// Corners of an oriented rectangle, counter-clockwise from front-left.
pub fn rect_corners(centre: Vec2, axis: Vec2, hl: f64, hw: f64) -> [Vec2; 4] {
    let (f, s) = (axis.scale(hl), axis.perp().scale(hw));
    [
        centre + f + s,
        centre - f + s,
        centre - f - s,
        centre + f - s,
    ]
}

/// Primitives bucketed by the cell of their centre (compressed rows: `cell_start[c]..
/// cell_start[c+1]` indexes `items`).
#[derive(Clone, Debug, PartialEq)]
pub struct ObstacleGrid {
    pub shapes: Vec<Shape>,
    /// Which obstacle (scenario index) each primitive belongs to.
    pub owner: Vec<usize>,
    origin: Vec2,
    cell: f64,
    nx: usize,
    ny: usize,
    cell_start: Vec<u32>,
    items: Vec<u32>,
    /// The largest bounding radius of any primitive: queries widen by it.
    max_radius: f64,
}

impl ObstacleGrid {
    /// Cell size in metres (grown for very large maps so the grid stays under
    /// [`ObstacleGrid::MAX_CELLS`] cells).
    pub const CELL: f64 = 20.0;
    pub const MAX_CELLS: f64 = 1_048_576.0;

    /// Buckets `shapes` over the area `[lo, hi]`.
    pub fn new(shapes: Vec<Shape>, owner: Vec<usize>, lo: Vec2, hi: Vec2) -> ObstacleGrid {
        let area = ((hi.x - lo.x) * (hi.y - lo.y)).max(0.0);
        let cell = Self::CELL.max((area / Self::MAX_CELLS).sqrt());
        let nx = (((hi.x - lo.x) / cell).ceil() as usize).max(1);
        let ny = (((hi.y - lo.y) / cell).ceil() as usize).max(1);
        let mut grid = ObstacleGrid {
            owner,
            origin: lo,
            cell,
            nx,
            ny,
            cell_start: vec![0; nx * ny + 1],
            items: Vec::with_capacity(shapes.len()),
            max_radius: shapes
                .iter()
                .map(Shape::bounding_radius)
                .fold(0.0, f64::max),
            shapes,
        };
        let cells: Vec<usize> = grid
            .shapes
            .iter()
            .map(|s| grid.cell_of(s.centre()))
            .collect();
        for &c in &cells {
            grid.cell_start[c + 1] += 1;
        }
        for c in 0..nx * ny {
            grid.cell_start[c + 1] += grid.cell_start[c];
        }
        let mut fill = grid.cell_start.clone();
        grid.items = vec![0; cells.len()];
        for (i, &c) in cells.iter().enumerate() {
            grid.items[fill[c] as usize] = i as u32;
            fill[c] += 1;
        }
        grid
    }

    fn cell_coords(&self, p: Vec2) -> (isize, isize) {
        (
            ((p.x - self.origin.x) / self.cell).floor() as isize,
            ((p.y - self.origin.y) / self.cell).floor() as isize,
        )
    }

    fn cell_of(&self, p: Vec2) -> usize {
        let (cx, cy) = self.cell_coords(p);
        let cx = cx.clamp(0, self.nx as isize - 1) as usize;
        let cy = cy.clamp(0, self.ny as isize - 1) as usize;
        cy * self.nx + cx
    }

    /// Calls `f(index)` for every primitive whose bounding circle comes within `range` of `p`.
    #[inline]
    pub fn for_each_near(&self, p: Vec2, range: f64, mut f: impl FnMut(usize)) {
        if self.shapes.is_empty() {
            return;
        }
        let reach = range + self.max_radius;
        let (x0, y0) = self.cell_coords(Vec2::new(p.x - reach, p.y - reach));
        let (x1, y1) = self.cell_coords(Vec2::new(p.x + reach, p.y + reach));
        // Shapes outside the grid were clamped into the border cells, so clamp the query too.
        let clamp_x = |v: isize| v.clamp(0, self.nx as isize - 1) as usize;
        let clamp_y = |v: isize| v.clamp(0, self.ny as isize - 1) as usize;
        for cy in clamp_y(y0)..=clamp_y(y1) {
            let row = cy * self.nx;
            let (a, b) = (
                self.cell_start[row + clamp_x(x0)] as usize,
                self.cell_start[row + clamp_x(x1) + 1] as usize,
            );
            for &item in &self.items[a..b] {
                let i = item as usize;
                let s = &self.shapes[i];
                let d = s.centre() - p;
                let r = range + s.bounding_radius();
                if d.dot(d) <= r * r {
                    f(i);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ray_hits_circle_and_rect_at_known_distances() {
        let c = Shape::Circle {
            centre: Vec2::new(10.0, 0.0),
            radius: 0.5,
        };
        let d = c
            .ray_hit(Vec2::new(0.0, 0.0), Vec2::new(1.0, 0.0), 70.0)
            .unwrap();
        assert!((d - 9.5).abs() < 1e-12);
        assert!(c
            .ray_hit(Vec2::new(0.0, 0.0), Vec2::new(-1.0, 0.0), 70.0)
            .is_none());
        let r = Shape::Rect {
            centre: Vec2::new(0.0, 20.0),
            axis: Vec2::new(1.0, 0.0),
            half_length: 2.0,
            half_width: 1.0,
        };
        let d = r
            .ray_hit(Vec2::new(0.0, 0.0), Vec2::new(0.0, 1.0), 70.0)
            .unwrap();
        assert!((d - 19.0).abs() < 1e-12);
        // A diagonal ray through the rectangle's corner region.
        let dir = Vec2::new(1.0, 1.0).scale(1.0 / 2f64.sqrt());
        let d = r.ray_hit(Vec2::new(-19.5, 0.0), dir, 70.0).unwrap();
        assert!((d - 19.0 * 2f64.sqrt()).abs() < 1e-9);
    }

    #[test]
    fn grid_finds_near_shapes_only() {
        let shapes: Vec<Shape> = (0..50)
            .map(|i| Shape::Circle {
                centre: Vec2::new(i as f64 * 10.0, 0.0),
                radius: 0.3,
            })
            .collect();
        let n = shapes.len();
        let g = ObstacleGrid::new(
            shapes,
            (0..n).collect(),
            Vec2::new(0.0, -10.0),
            Vec2::new(500.0, 10.0),
        );
        let mut found = vec![];
        g.for_each_near(Vec2::new(100.0, 0.0), 25.0, |i| found.push(i));
        found.sort();
        assert_eq!(found, vec![8, 9, 10, 11, 12]);
    }
}
