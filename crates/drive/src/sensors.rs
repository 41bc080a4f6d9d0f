//! Sensors and the 297-value observation, every value in `[0, 1]`: MetaDrive 0.4.3's
//! `LidarStateObservation` with the side detector on and no lane-line detector, value for
//! value (formulas, order and quirks; `parity` checks it against MetaDrive itself):
//!
//! | range        | what                                                                      |
//! |--------------|---------------------------------------------------------------------------|
//! | `0..40`      | side detector: 40 beams over 360° starting at the car's **left**, 50 m, distance to the road's outer edges / 50 |
//! | `40..47`     | ego state (below)                                                         |
//! | `47..57`     | navigation: the next two checkpoints, 5 values each (below)               |
//! | `57..297`    | lidar: 240 beams over 360° starting straight ahead, 70 m, distance to obstacles / 70 |
//!
//! Beams start at the car's centre and go counter-clockwise; a beam that hits nothing reads 1.
//! Hits are exact ray–shape intersections (circle, oriented rectangle, segment, arc). The
//! lidar asks the obstacle grid for primitives within range and casts only the beams inside
//! each primitive's angular extent; the side detector tests only the edges of blocks within
//! range.
//!
//! Ego state, in order (`Δψ` is the car's heading minus the reference road's direction at the
//! car, the road being the current [`Route`] road):
//!
//! 1. heading difference `½ − sin(Δψ)/2` — MetaDrive's cosine of the angle between the car's
//!    heading and the road's *rightward* normal, `/2 + ½` (so a car turned left reads below ½);
//! 2. speed `(v + 1)/(v_max + 1)` in km/h;
//! 3. steering `(a_steer/60 + 1)/2` — MetaDrive divides the steering *action* by its
//!    `MAX_STEERING = 60`, so this stays within `½ ± 1/120`;
//! 4. and 5. the last action, `(a + 1)/2` for steer then throttle;
//! 6. yaw rate `clip(|ψ_now − ψ_before the step| / 0.1, 0, 1)`, in rad/s clipped at 1 (0 when
//!    driving straight);
//! 7. lateral offset from the centre of the lane the car is in, `½ + offset/4.5 m`, positive to
//!    the right (4.5 m is MetaDrive's `MAX_LANE_WIDTH`).
//!
//! Navigation follows MetaDrive's navigation module. Checkpoints are the ends of the route's
//! roads ([`Route`]: the blocks, with the first straight split after MetaDrive's 10 m
//! entrance), on the middle of the carriageway. For checkpoint `k` (the end of the current
//! road, then of the next one; the last road's end repeats): the vector to it, shortened to
//! 50 m, in the car's frame, `(forward/50 + 1)/2` and `(left/50 + 1)/2`; then for the road
//! ending there, `r₀ / (60 m + lanes·width)` with `r₀` the radius of the *leftmost* lane (0 on a
//! straight; 60 m is MetaDrive's largest generated curve radius), `(dir + 1)/2` (dir = +1 for a
//! right turn, −1 for a left turn, 0 straight) and `(angle/135° + 1)/2` (angle 0 on a straight).

use std::f64::consts::PI;

use crate::geometry::{BlockShape, Road, Vec2};
use crate::obstacles::ObstacleGrid;
use crate::vehicle::{VehicleState, MAX_SPEED};

pub const OBS_DIM: usize = 297;
pub const SIDE: std::ops::Range<usize> = 0..40;
pub const EGO: std::ops::Range<usize> = 40..47;
pub const NAVIGATION: std::ops::Range<usize> = 47..57;
pub const LIDAR: std::ops::Range<usize> = 57..297;
pub const LIDAR_BEAMS: usize = 240;
pub const LIDAR_RANGE: f64 = 70.0;
pub const SIDE_BEAMS: usize = 40;
pub const SIDE_RANGE: f64 = 50.0;
/// Distance at which navigation vectors are clipped (m).
pub const NAVI_POINT_DIST: f64 = 50.0;
/// The side detector's first beam points this far counter-clockwise of the car's heading (rad).
pub const SIDE_START_ANGLE: f64 = PI / 2.0;
/// MetaDrive's `MAX_STEERING`, by which it divides the steering action in the observation.
pub const STEERING_DIVISOR: f64 = 60.0;
/// Heading change per step that reads 1 in the yaw-rate value (rad; MetaDrive's `0.1`).
pub const YAW_PER_STEP: f64 = 0.1;
/// MetaDrive's `MAX_LANE_WIDTH` (m), the scale of the lateral-offset value.
pub const MAX_LANE_WIDTH: f64 = 4.5;
/// MetaDrive's largest generated curve radius (m), the scale of the navigation radius value.
pub const MAX_CURVE_RADIUS: f64 = 60.0;
/// MetaDrive's largest generated curve angle (degrees), the scale of the navigation angle value.
pub const MAX_CURVE_ANGLE_DEG: f64 = 135.0;
/// Length of MetaDrive's entrance road (m): a route's first straight is two roads, split here.
pub const ENTRANCE_LENGTH: f64 = 10.0;

/// Precomputed unit directions of a ring of beams in the car's frame.
#[derive(Clone, Debug)]
pub struct BeamRing {
    cos: Vec<f64>,
    sin: Vec<f64>,
    step: f64,
}

impl BeamRing {
    /// `n` beams, beam 0 straight ahead.
    pub fn new(n: usize) -> BeamRing {
        BeamRing::starting_at(n, 0.0)
    }

    /// `n` beams, beam 0 at `start` radians counter-clockwise of straight ahead.
    pub fn starting_at(n: usize, start: f64) -> BeamRing {
        let step = 2.0 * PI / n as f64;
        let angle = |i: usize| start + i as f64 * step;
        BeamRing {
            cos: (0..n).map(|i| angle(i).cos()).collect(),
            sin: (0..n).map(|i| angle(i).sin()).collect(),
            step,
        }
    }

    pub fn len(&self) -> usize {
        self.cos.len()
    }

    pub fn is_empty(&self) -> bool {
        self.cos.is_empty()
    }

    /// World direction of beam `i` for a car whose forward unit vector is `f`.
    #[inline]
    pub fn world(&self, i: usize, f: Vec2) -> Vec2 {
        let (c, s) = (self.cos[i], self.sin[i]);
        Vec2::new(c * f.x - s * f.y, c * f.y + s * f.x)
    }
}

/// Writes `LIDAR_BEAMS` normalised distances to obstacles seen from `o` (heading unit `f`,
/// heading angle `heading`).
pub fn lidar(
    grid: &ObstacleGrid,
    ring: &BeamRing,
    o: Vec2,
    f: Vec2,
    heading: f64,
    out: &mut [f32],
) {
    let n = ring.len();
    let mut dist = [LIDAR_RANGE; LIDAR_BEAMS];
    grid.for_each_near(o, LIDAR_RANGE, |i| {
        let shape = &grid.shapes[i];
        let rel = shape.centre() - o;
        let d = rel.norm();
        let r = shape.bounding_radius();
        let (first, last) = if d <= r * 1.0001 {
            (0isize, n as isize - 1)
        } else {
            let half = (r / d).asin() + 1e-9;
            let centre = rel.y.atan2(rel.x) - heading;
            (
                ((centre - half) / ring.step).ceil() as isize,
                ((centre + half) / ring.step).floor() as isize,
            )
        };
        for k in first..=last {
            let b = k.rem_euclid(n as isize) as usize;
            let dir = ring.world(b, f);
            if let Some(h) = shape.ray_hit(o, dir, dist[b]) {
                dist[b] = h;
            }
        }
    });
    for (v, d) in out.iter_mut().zip(dist.iter()) {
        *v = (d / LIDAR_RANGE) as f32;
    }
}

/// Writes `SIDE_BEAMS` normalised distances to the road's outer edges; `near` is scratch space.
pub fn side_detector(
    road: &Road,
    ring: &BeamRing,
    o: Vec2,
    f: Vec2,
    near: &mut Vec<usize>,
    out: &mut [f32],
) {
    road.edges_near(o, SIDE_RANGE, near);
    for (i, v) in out.iter_mut().enumerate().take(ring.len()) {
        let dir = ring.world(i, f);
        let mut best = SIDE_RANGE;
        for &e in near.iter() {
            if let Some(h) = road.edges[e].ray_hit(o, dir, best) {
                best = h;
            }
        }
        *v = (best / SIDE_RANGE) as f32;
    }
}

/// Maps `x ∈ [−1, 1]` to `[0, 1]`, clipping.
#[inline]
fn unit(x: f64) -> f32 {
    ((x + 1.0) * 0.5).clamp(0.0, 1.0) as f32
}

/// What the ego-state values are computed from, besides the car.
#[derive(Clone, Copy, Debug)]
pub struct EgoInputs {
    /// Direction of the reference road at the car (rad).
    pub road_heading: f64,
    /// The car's heading before the last step (rad; its current heading after a reset).
    pub heading_before: f64,
    /// The last action, clipped to `[−1, 1]` (zeros after a reset).
    pub last_action: [f32; 2],
    /// Offset from the centre of the car's lane, positive to the right (m).
    pub lateral_right: f64,
}

/// Writes the 7 ego-state values (see the module doc).
pub fn ego_state(v: &VehicleState, inputs: &EgoInputs, out: &mut [f32]) {
    let dpsi = v.heading - inputs.road_heading;
    out[0] = (0.5 - 0.5 * dpsi.sin()).clamp(0.0, 1.0) as f32;
    out[1] = ((v.speed_kmh() + 1.0) / (MAX_SPEED * 3.6 + 1.0)).clamp(0.0, 1.0) as f32;
    out[2] = unit(inputs.last_action[0] as f64 / STEERING_DIVISOR);
    out[3] = unit(inputs.last_action[0] as f64);
    out[4] = unit(inputs.last_action[1] as f64);
    let turned = crate::geometry::wrap_angle(v.heading - inputs.heading_before).abs();
    out[5] = (turned.min(PI / 2.0) / YAW_PER_STEP).clamp(0.0, 1.0) as f32;
    out[6] = (0.5 + inputs.lateral_right / MAX_LANE_WIDTH).clamp(0.0, 1.0) as f32;
}

/// One road of a [`Route`]: where it ends and the navigation values of its shape.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RouteRoad {
    /// Road coordinate `s` of its end (m).
    pub s_end: f64,
    /// Its end on the middle of the carriageway: the checkpoint.
    pub checkpoint: Vec2,
    /// `r₀ / (60 m + lanes·width)`, `(dir + 1)/2` and `(angle/135° + 1)/2` (see the module doc).
    pub shape: [f32; 3],
}

/// The roads navigation counts, as MetaDrive's map of the scenario has them: one per block,
/// except that a first straight longer than [`ENTRANCE_LENGTH`] is two (MetaDrive's first
/// block is a 10 m entrance road and the rest).
#[derive(Clone, Debug, PartialEq)]
pub struct Route {
    pub roads: Vec<RouteRoad>,
}

impl Route {
    pub fn new(road: &Road) -> Route {
        let scale = MAX_CURVE_RADIUS + road.lanes as f64 * road.lane_width;
        let leftmost = road.lane_centre(0);
        let mut roads = Vec::with_capacity(road.blocks.len() + 1);
        for (i, b) in road.blocks.iter().enumerate() {
            let shape = match b.shape {
                BlockShape::Straight { .. } => [0.0, 0.5, 0.5],
                BlockShape::Curve(c) => [
                    ((c.radius - c.turn * leftmost) / scale).clamp(0.0, 1.0) as f32,
                    unit(-c.turn),
                    unit(c.sweep.to_degrees() / MAX_CURVE_ANGLE_DEG),
                ],
            };
            let is_straight = matches!(b.shape, BlockShape::Straight { .. });
            if i == 0 && is_straight && b.length > ENTRANCE_LENGTH {
                roads.push(RouteRoad {
                    s_end: b.s_start + ENTRANCE_LENGTH,
                    checkpoint: b.point(ENTRANCE_LENGTH, 0.0),
                    shape,
                });
            }
            roads.push(RouteRoad {
                s_end: b.s_start + b.length,
                checkpoint: b.point(b.length, 0.0),
                shape,
            });
        }
        Route { roads }
    }

    /// The road containing road coordinate `s` (the last road beyond the end).
    pub fn road_at(&self, s: f64) -> usize {
        self.roads
            .iter()
            .position(|r| s < r.s_end)
            .unwrap_or(self.roads.len() - 1)
    }
}

/// Writes the 10 navigation values for a car at `o` (forward unit `f`) on route road `road`.
pub fn navigation(route: &Route, road: usize, o: Vec2, f: Vec2, out: &mut [f32]) {
    let last = route.roads.len() - 1;
    let left = f.perp();
    for k in 0..2 {
        let r = &route.roads[(road + k).min(last)];
        let mut rel = r.checkpoint - o;
        let d = rel.norm();
        if d > NAVI_POINT_DIST {
            rel = rel.scale(NAVI_POINT_DIST / d);
        }
        let vals = &mut out[5 * k..5 * k + 5];
        vals[0] = unit(rel.dot(f) / NAVI_POINT_DIST);
        vals[1] = unit(rel.dot(left) / NAVI_POINT_DIST);
        vals[2..5].copy_from_slice(&r.shape);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn beam_zero_is_forward_and_beams_turn_counter_clockwise() {
        let ring = BeamRing::new(240);
        let f = Vec2::new(0.0, 1.0); // facing north
        let d0 = ring.world(0, f);
        assert!((d0.x).abs() < 1e-12 && (d0.y - 1.0).abs() < 1e-12);
        let d60 = ring.world(60, f); // 90° counter-clockwise of north is west
        assert!((d60.x + 1.0).abs() < 1e-12 && d60.y.abs() < 1e-12);
    }
}
