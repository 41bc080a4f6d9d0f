//! Standard-normal samples by the Box–Muller transform, so the crate needs nothing beyond `rand`.

/// One standard-normal sample in f64 (uses two uniforms; the second Box–Muller value is discarded
/// so that each call consumes a fixed amount of the generator, keeping runs reproducible).
pub fn standard_normal(rng: &mut impl rand::Rng) -> f64 {
    // u1 in (0, 1] so that ln(u1) is finite.
    let u1 = 1.0 - rng.random::<f64>();
    let u2 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}
