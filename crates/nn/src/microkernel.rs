//! The register tile every product of [`crate::dense`] spends its time in, and the one place
//! that enters code compiled for a wider instruction set than the binary's baseline: the
//! crate's unsafe code for the learner's kernels lives here and nowhere else.
//!
//! **The tile** computes `acc[r][c] += Σ_k A(r, k) · B(k, c)` for `R ≤ 6` rows and `NR`
//! columns held in registers, `B` read from column panels ([`PANEL`] columns each, see
//! [`crate::dense`]). `A` comes either as `R` rows ([`tile_rows`]: the forward product and the
//! input gradient) or as a column segment of `depth` rows ([`tile_columns`], through
//! [`CheckedRows`]: the weight gradient, which sums over the batch). Its inner loop does no
//! bounds checks: a first, safe version checked every `A` element (one compare-and-branch per
//! tile row per step, next to two multiply-adds per row), which made the front end, not the FMA
//! pipes, the limit, and kept LLVM from folding the broadcasts into their loads. Instead each
//! entry point checks every length once, before the loop, and the unchecked reads rely on
//! exactly those checks.
//!
//! **Instruction sets.** The tile and the products around it are written once, as ordinary
//! Rust generic over an [`Arith`] (how `a·b + c` is computed) and over two tile widths. [`run`]
//! instantiates that one source three times:
//!
//! | [`Isa`] | compiled with | `a·b + c` | tile widths (columns) |
//! |---|---|---|---|
//! | `Portable` | the baseline target (SSE2 on x86-64) | multiply, then add | 8, 4 |
//! | `Avx2` | `avx2,fma` | one fused multiply-add | 16, 8 |
//! | `Avx512` | `avx512f,avx2,fma` | one fused multiply-add | 32, 16 |
//!
//! Every helper a job calls is `#[inline(always)]`, so the whole job is compiled inside the
//! `#[target_feature]` function and LLVM vectorises the tile's fixed-size loops to the wider
//! registers. `Avx2` and `Avx512` differ only in the widths and the enabled features; since each
//! output element is one sequential chain of fused multiply-adds over the summed index whatever
//! the tile shape, the two give bit-identical results, so the AVX-512 build is the tested AVX2
//! source. The tests run every path the CPU supports and skip the others; the AVX-512 build was
//! first run, and passed them (the finite-difference gradient check and the bit-for-bit
//! agreement with AVX2 included), on an AMD Zen 5 machine on 2026-12-24. `Portable` rounds the product
//! before the add, so its results differ from the fused paths in the last bits; each path on its
//! own is deterministic.

/// Width of a panel: `B` operands are stored as column panels of this many columns (the
/// layout is [`crate::dense`]'s; the tile reads it).
pub(crate) const PANEL: usize = 16;

/// How one multiply-add of a product is computed.
pub(crate) trait Arith {
    /// `a·b + c`.
    fn mul_add(a: f32, b: f32, c: f32) -> f32;
}

/// `a·b + c` rounded once (a fused multiply-add instruction where the target has one).
pub(crate) struct Fused;

impl Arith for Fused {
    #[inline(always)]
    fn mul_add(a: f32, b: f32, c: f32) -> f32 {
        a.mul_add(b, c)
    }
}

/// `a·b + c` rounded twice, which every target computes at full speed.
pub(crate) struct Unfused;

impl Arith for Unfused {
    #[inline(always)]
    fn mul_add(a: f32, b: f32, c: f32) -> f32 {
        a * b + c
    }
}

/// A piece of work written once and compiled per instruction set by [`run`]: `WIDE` and
/// `NARROW` are the tile widths in columns (two vector registers and one).
pub(crate) trait Job {
    type Output;
    fn run<A: Arith, const WIDE: usize, const NARROW: usize>(self) -> Self::Output;
}

/// An instruction set the learner's kernels can run on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Isa {
    /// The baseline target, no fused multiply-add (every x86-64 CPU, every other architecture).
    Portable,
    /// 256-bit AVX2 with FMA.
    Avx2,
    /// 512-bit AVX-512F with FMA.
    Avx512,
}

impl Isa {
    /// Every instruction set, narrowest first.
    pub const ALL: [Isa; 3] = [Isa::Portable, Isa::Avx2, Isa::Avx512];

    /// Whether this CPU can run code built for `self`.
    pub fn is_supported(self) -> bool {
        match self {
            Isa::Portable => true,
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => {
                std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma")
            }
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => Isa::Avx2.is_supported() && std::is_x86_feature_detected!("avx512f"),
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }

    /// The widest instruction set this CPU supports.
    pub fn best() -> Isa {
        *Isa::ALL
            .iter()
            .rev()
            .find(|isa| isa.is_supported())
            .unwrap_or(&Isa::Portable)
    }

    /// Every instruction set this CPU supports, narrowest first.
    pub fn supported() -> Vec<Isa> {
        Isa::ALL
            .into_iter()
            .filter(|isa| isa.is_supported())
            .collect()
    }

    /// A short lower-case name (`portable`, `avx2`, `avx512`).
    pub fn name(self) -> &'static str {
        match self {
            Isa::Portable => "portable",
            Isa::Avx2 => "avx2",
            Isa::Avx512 => "avx512",
        }
    }

    /// `f32` lanes of one vector register of this instruction set.
    pub fn lanes(self) -> usize {
        match self {
            Isa::Portable => 4,
            Isa::Avx2 => 8,
            Isa::Avx512 => 16,
        }
    }
}

/// Runs `job` compiled for `isa`. Panics if the CPU does not support `isa` (callers choose it
/// with [`Isa::best`] or check [`Isa::is_supported`]).
pub(crate) fn run<J: Job>(isa: Isa, job: J) -> J::Output {
    assert!(
        isa.is_supported(),
        "the {} kernels need CPU features this machine lacks",
        isa.name()
    );
    match isa {
        Isa::Portable => job.run::<Unfused, 8, 4>(),
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the assert above checked that the CPU has AVX2 and FMA.
        Isa::Avx2 => unsafe { run_avx2(job) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the assert above checked that the CPU has AVX-512F, AVX2 and FMA.
        Isa::Avx512 => unsafe { run_avx512(job) },
        #[cfg(not(target_arch = "x86_64"))]
        _ => unreachable!("only the portable kernels exist off x86-64"),
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn run_avx2<J: Job>(job: J) -> J::Output {
    job.run::<Fused, 16, 8>()
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx2,fma")]
unsafe fn run_avx512<J: Job>(job: J) -> J::Output {
    job.run::<Fused, 32, 16>()
}

/// Independent multiply-add chains of [`fma_peak_loop`]: more than FMA latency × FMA pipes
/// (4 × 2 on Zen 3, Zen 5 and Skylake), so the pipes, not the latency, set the rate.
pub(crate) const PEAK_CHAINS: usize = 12;

/// `steps` rounds of [`PEAK_CHAINS`] independent vector multiply-adds `x = x·factor + 1e-7`,
/// each chain one vector register of `isa` ([`Isa::lanes`] values), nothing but registers
/// touched: the core's multiply-add peak in that instruction set, which `bench learner` reports
/// its rates against. Returns the sum of the chains, so the loop cannot be optimised away.
///
/// Written with explicit vector intrinsics rather than as a [`Job`]: compiled from the generic
/// source for AVX-512, LLVM turned the chains' lanes into gathers and scatters through memory
/// (3.5 GFLOP/s on a Zen 5 core whose learner ran at 184), so the generic form measured the
/// compiler, not the core. Panics if the CPU does not support `isa`.
pub(crate) fn fma_peak_loop(isa: Isa, factor: f32, steps: usize) -> f32 {
    assert!(
        isa.is_supported(),
        "the {} peak loop needs CPU features this machine lacks",
        isa.name()
    );
    match isa {
        Isa::Portable => peak_portable(factor, steps),
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the assert above checked that the CPU has AVX2 and FMA.
        Isa::Avx2 => unsafe { peak_avx2(factor, steps) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the assert above checked that the CPU has AVX-512F.
        Isa::Avx512 => unsafe { peak_avx512(factor, steps) },
        #[cfg(not(target_arch = "x86_64"))]
        _ => unreachable!("only the portable kernels exist off x86-64"),
    }
}

/// The baseline's peak loop: a multiply and an add per lane (no fused instruction there), four
/// lanes per chain as one SSE register.
fn peak_portable(factor: f32, steps: usize) -> f32 {
    let mut chains = [[1.0f32; 4]; PEAK_CHAINS];
    let factor = std::hint::black_box(factor);
    for _ in 0..steps {
        for chain in chains.iter_mut() {
            for lane in chain.iter_mut() {
                *lane = *lane * factor + 1e-7;
            }
        }
    }
    chains.iter().flatten().sum()
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn peak_avx2(factor: f32, steps: usize) -> f32 {
    use std::arch::x86_64::*;
    let factor = _mm256_set1_ps(std::hint::black_box(factor));
    let offset = _mm256_set1_ps(1e-7);
    let mut chains = [_mm256_set1_ps(1.0); PEAK_CHAINS];
    for _ in 0..steps {
        for chain in chains.iter_mut() {
            *chain = _mm256_fmadd_ps(*chain, factor, offset);
        }
    }
    let mut lanes = [0.0f32; 8];
    let mut sum = 0.0;
    for chain in chains {
        // SAFETY: `lanes` holds the 8 values an unaligned 256-bit store writes.
        unsafe { _mm256_storeu_ps(lanes.as_mut_ptr(), chain) };
        sum += lanes.iter().sum::<f32>();
    }
    sum
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn peak_avx512(factor: f32, steps: usize) -> f32 {
    use std::arch::x86_64::*;
    let factor = _mm512_set1_ps(std::hint::black_box(factor));
    let offset = _mm512_set1_ps(1e-7);
    let mut chains = [_mm512_set1_ps(1.0); PEAK_CHAINS];
    for _ in 0..steps {
        for chain in chains.iter_mut() {
            *chain = _mm512_fmadd_ps(*chain, factor, offset);
        }
    }
    let mut lanes = [0.0f32; 16];
    let mut sum = 0.0;
    for chain in chains {
        // SAFETY: `lanes` holds the 16 values an unaligned 512-bit store writes.
        unsafe { _mm512_storeu_ps(lanes.as_mut_ptr(), chain) };
        sum += lanes.iter().sum::<f32>();
    }
    sum
}

/// The row starts of a block of rows of one buffer, all checked to hold `width` values: what
/// [`tile_columns`] reads `A` from without bounds checks.
pub(crate) struct CheckedRows<'a> {
    data: &'a [f32],
    starts: &'a [usize],
    width: usize,
}

impl<'a> CheckedRows<'a> {
    /// Rows `data[start..start + width]` for each of `starts`. Panics if one does not fit.
    pub fn new(data: &'a [f32], starts: &'a [usize], width: usize) -> Self {
        assert!(
            starts.iter().all(|&s| s + width <= data.len()),
            "CheckedRows: a row lies outside the data"
        );
        CheckedRows {
            data,
            starts,
            width,
        }
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.starts.len()
    }

    /// Values per row.
    pub fn width(&self) -> usize {
        self.width
    }
}

/// Checks that `b` holds rows `0..depth` of a tile `NR` wide starting at `b[0]` (see
/// [`tile_rows`] for the layout).
#[inline(always)]
fn check_b<const NR: usize>(depth: usize, b: &[f32], panel_stride: usize) {
    if depth > 0 {
        let in_first = (depth - 1) * PANEL + NR.min(PANEL);
        let needed = if NR > PANEL {
            panel_stride + (depth - 1) * PANEL + (NR - PANEL)
        } else {
            in_first
        };
        assert!(
            NR <= 2 * PANEL && in_first <= b.len() && needed <= b.len(),
            "tile: B holds {} values, {needed} needed",
            b.len()
        );
    }
}

/// Row `k` of the tile's `B`, columns `0..NR`: `b[k·PANEL + c]`, and for `c ≥ PANEL`
/// `b[panel_stride + k·PANEL + c − PANEL]`.
///
/// # Safety
/// [`check_b`] must have passed for some `depth > k` with the same `b`, `panel_stride`, `NR`.
#[inline(always)]
unsafe fn b_row<const NR: usize>(b: &[f32], k: usize, panel_stride: usize) -> [f32; NR] {
    std::array::from_fn(|c| {
        let index = if c < PANEL {
            k * PANEL + c
        } else {
            panel_stride + k * PANEL + c - PANEL
        };
        // SAFETY: `check_b` checked the largest such index for `k = depth − 1`.
        unsafe { *b.get_unchecked(index) }
    })
}

/// `acc[r][c] += Σ_{k < depth} a[r][k] · B(k, c)`, where `B(k, c)` is read from column panels
/// as [`b_row`] says. Panics if a row of `a` is shorter than `depth` or `b` too short.
#[inline(always)]
pub(crate) fn tile_rows<A: Arith, const R: usize, const NR: usize>(
    depth: usize,
    a: [&[f32]; R],
    b: &[f32],
    panel_stride: usize,
    mut acc: [[f32; NR]; R],
) -> [[f32; NR]; R] {
    assert!(
        a.iter().all(|row| row.len() >= depth),
        "tile: A row too short"
    );
    check_b::<NR>(depth, b, panel_stride);
    for k in 0..depth {
        // SAFETY: k < depth ≤ every row's length (asserted above).
        let a_k: [f32; R] = std::array::from_fn(|r| unsafe { *a[r].get_unchecked(k) });
        // SAFETY: check_b passed for depth > k.
        let b_k = unsafe { b_row::<NR>(b, k, panel_stride) };
        multiply_add::<A, R, NR>(&mut acc, &a_k, &b_k);
    }
    acc
}

/// `acc[r][c] += Σ_k rows[k][first + r] · B(k, c)` over the rows of `rows`, `B` as in
/// [`tile_rows`]. Panics if `first + R` exceeds the rows' width or `b` is too short.
#[inline(always)]
pub(crate) fn tile_columns<A: Arith, const R: usize, const NR: usize>(
    rows: &CheckedRows<'_>,
    first: usize,
    b: &[f32],
    panel_stride: usize,
    mut acc: [[f32; NR]; R],
) -> [[f32; NR]; R] {
    assert!(first + R <= rows.width, "tile: columns outside the rows");
    check_b::<NR>(rows.len(), b, panel_stride);
    for (k, &start) in rows.starts.iter().enumerate() {
        // SAFETY: CheckedRows::new checked start + width ≤ data.len(), and first + R ≤ width.
        let segment = unsafe { rows.data.get_unchecked(start + first..start + first + R) };
        let a_k: [f32; R] = std::array::from_fn(|r| segment[r]);
        // SAFETY: check_b passed for depth = rows.len() > k.
        let b_k = unsafe { b_row::<NR>(b, k, panel_stride) };
        multiply_add::<A, R, NR>(&mut acc, &a_k, &b_k);
    }
    acc
}

/// One step of a tile: `acc[r][c] = a[r]·b[c] + acc[r][c]`.
#[inline(always)]
fn multiply_add<A: Arith, const R: usize, const NR: usize>(
    acc: &mut [[f32; NR]; R],
    a: &[f32; R],
    b: &[f32; NR],
) {
    for r in 0..R {
        for c in 0..NR {
            acc[r][c] = A::mul_add(a[r], b[c], acc[r][c]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_peak_loop_computes_its_recurrence_on_every_instruction_set() {
        // Every lane runs x ← x·f + o from 1: after n steps x = fⁿ + o·(1 − fⁿ)/(1 − f).
        let (factor, steps) = (0.9f32, 40);
        let f_n = 0.9f64.powi(steps as i32);
        let lane = f_n + 1e-7 * (1.0 - f_n) / (1.0 - 0.9);
        for isa in Isa::supported() {
            let per_lane =
                fma_peak_loop(isa, factor, steps) as f64 / (PEAK_CHAINS * isa.lanes()) as f64;
            assert!(
                (per_lane - lane).abs() < 1e-5 * lane,
                "{}: {per_lane} against {lane}",
                isa.name()
            );
        }
    }
}
