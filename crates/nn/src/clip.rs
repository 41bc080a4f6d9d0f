//! Global gradient-norm clipping over several buffers, as `torch.nn.utils.clip_grad_norm_`.

use crate::kernels::{self, sum_of_squares};

/// Computes the L2 norm of all `grads` together and, if it exceeds `max_norm`, scales every
/// buffer by `max_norm / (norm + 1e-6)` so the joint norm is at most `max_norm`.
/// Returns the norm before clipping. The sum of squares is accumulated in f64.
pub fn clip_grad_norm(grads: &mut [&mut [f32]], max_norm: f32) -> f32 {
    let squares: f64 = grads.iter().map(|buffer| sum_of_squares(buffer)).sum();
    let norm = squares.sqrt();
    let scale = max_norm as f64 / (norm + 1e-6);
    if scale < 1.0 {
        let scale = scale as f32;
        for buffer in grads.iter_mut() {
            kernels::scale(buffer, scale);
        }
    }
    norm as f32
}
