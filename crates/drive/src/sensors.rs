//! Sensors and the 296-value observation, every value in `[0, 1]`, laid out as MetaDrive's
//! `LidarStateObservation` with the side detector on:
//!
//! | range        | what                                                                      |
//! |--------------|---------------------------------------------------------------------------|
//! | `0..40`      | side detector: 40 beams over 360°, 50 m, distance to the road's outer edges / 50 |
//! | `40..46`     | ego state: heading difference to the road `(Δψ/π + 1)/2`, speed `(v + 1)/(v_max + 1)` in km/h, steering `(δ/δ_max + 1)/2`, last action `(a+1)/2` ×2, yaw rate `(ψ̇/2 rad/s + 1)/2` |
//! | `46..56`     | navigation: the next two checkpoints, 5 values each (below)               |
//! | `56..296`    | lidar: 240 beams over 360°, 70 m, distance to obstacles / 70              |
//!
//! Beams start at the car's centre; beam 0 points forward and beams go counter-clockwise;
//! a beam that hits nothing reads 1. Hits are exact ray–shape intersections (circle,
//! oriented rectangle, segment, arc). The lidar asks the obstacle grid for primitives within
//! range and casts only the beams inside each primitive's angular extent; the side detector
//! tests only the edges of blocks within range.
//!
//! Navigation follows MetaDrive's navigation module: checkpoints are the ends of road blocks,
//! on the middle of the carriageway. For checkpoint `k` (the end of the current block, then of
//! the next one; the last block's end repeats): the vector to it, shortened to 50 m, in the
//! car's frame, `(forward/50 + 1)/2` and `(right/50 + 1)/2`; then for the block ending there,
//! `radius / (80 m + lanes·width)` (0 on a straight), `(dir + 1)/2` (dir = +1 clockwise, i.e. a
//! right turn, −1 a left turn, 0 straight) and `(angle/135° + 1)/2` (angle 0 on a straight).

use std::f64::consts::PI;

use crate::geometry::{BlockShape, Road, Vec2};
use crate::obstacles::ObstacleGrid;
use crate::vehicle::{VehicleState, MAX_SPEED, MAX_STEER};

pub const OBS_DIM: usize = 296;
pub const SIDE: std::ops::Range<usize> = 0..40;
pub const EGO: std::ops::Range<usize> = 40..46;
pub const NAVIGATION: std::ops::Range<usize> = 46..56;
pub const LIDAR: std::ops::Range<usize> = 56..296;
pub const LIDAR_BEAMS: usize = 240;
pub const LIDAR_RANGE: f64 = 70.0;
pub const SIDE_BEAMS: usize = 40;
pub const SIDE_RANGE: f64 = 50.0;
/// Distance at which navigation vectors are clipped (m).
pub const NAVI_POINT_DIST: f64 = 50.0;
/// Yaw rate that maps to the ends of the yaw-rate feature (rad/s).
pub const YAW_RATE_SCALE: f64 = 2.0;

/// Precomputed unit directions of a ring of beams in the car's frame.
#[derive(Clone, Debug)]
pub struct BeamRing {
    cos: Vec<f64>,
    sin: Vec<f64>,
    step: f64,
}

impl BeamRing {
    pub fn new(n: usize) -> BeamRing {
        let step = 2.0 * PI / n as f64;
        BeamRing {
            cos: (0..n).map(|i| (i as f64 * step).cos()).collect(),
            sin: (0..n).map(|i| (i as f64 * step).sin()).collect(),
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

/// Writes the 6 ego-state values.
pub fn ego_state(v: &VehicleState, road_heading: f64, last_action: [f32; 2], out: &mut [f32]) {
    out[0] = unit(crate::geometry::wrap_angle(v.heading - road_heading) / PI);
    out[1] = ((v.speed_kmh() + 1.0) / (MAX_SPEED * 3.6 + 1.0)).clamp(0.0, 1.0) as f32;
    out[2] = unit(v.steering / MAX_STEER);
    out[3] = unit(last_action[0] as f64);
    out[4] = unit(last_action[1] as f64);
    out[5] = unit(v.yaw_rate / YAW_RATE_SCALE);
}

/// Writes the 10 navigation values for a car at `o` (forward unit `f`) in block `block`.
pub fn navigation(road: &Road, block: usize, o: Vec2, f: Vec2, out: &mut [f32]) {
    let last = road.blocks.len() - 1;
    let max_radius = 80.0 + road.lanes as f64 * road.lane_width;
    let right = Vec2::new(f.y, -f.x);
    for k in 0..2 {
        let b = &road.blocks[(block + k).min(last)];
        let checkpoint = b.point(b.length, 0.0);
        let mut rel = checkpoint - o;
        let d = rel.norm();
        if d > NAVI_POINT_DIST {
            rel = rel.scale(NAVI_POINT_DIST / d);
        }
        let vals = &mut out[5 * k..5 * k + 5];
        vals[0] = unit(rel.dot(f) / NAVI_POINT_DIST);
        vals[1] = unit(rel.dot(right) / NAVI_POINT_DIST);
        let (radius, clockwise, angle) = match b.shape {
            BlockShape::Straight { .. } => (0.0, 0.0, 0.0),
            BlockShape::Curve {
                radius,
                turn,
                sweep,
                ..
            } => (radius, -turn, sweep),
        };
        vals[2] = (radius / max_radius).clamp(0.0, 1.0) as f32;
        vals[3] = unit(clockwise);
        vals[4] = unit(angle.to_degrees() / 135.0);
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
