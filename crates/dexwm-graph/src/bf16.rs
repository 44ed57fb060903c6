//! Dense layers in bf16 for CPUs that have AVX512_BF16 (AMD Zen 4 and later,
//! Intel Cooper Lake and Sapphire Rapids and later): weights and activations
//! rounded to bf16, products summed in f32 by `vdpbf16ps`, which does twice the
//! multiply-adds of an f32 FMA per instruction. Elsewhere (AVX2 machines,
//! AVX-512 without BF16) [`supported`] is false and the model stays in f32.
//!
//! A weight block is packed once ([`PackedBlock`]); each call converts the
//! activations of six rows at a time into a buffer on the stack, so a call
//! allocates nothing.

use crate::nn::WeightBlock;

/// Rows of a panel: 6 rows × 4 vectors of 16 outputs are 24 accumulators of the 32 registers.
const PANEL_ROWS: usize = 6;
/// Output vectors (16 lanes each) per tile.
const TILE_VECTORS: usize = 4;
/// The widest input a packed block takes (pairs of inputs on the stack: 6 × 256 × 4 bytes).
pub const MAX_INPUTS: usize = 512;

/// Whether this CPU runs the bf16 kernels.
pub fn supported() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx512f")
            && std::arch::is_x86_feature_detected!("avx512bw")
            && std::arch::is_x86_feature_detected!("avx512bf16")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// `x` rounded to the nearest bf16, ties to even (what `vcvtne2ps2bf16` does for
/// normal numbers); NaN stays NaN.
pub fn to_bf16(x: f32) -> u16 {
    let bits = x.to_bits();
    if x.is_nan() {
        return ((bits >> 16) | 0x40) as u16;
    }
    let round = 0x7fff + ((bits >> 16) & 1);
    (bits.wrapping_add(round) >> 16) as u16
}

/// The f32 a bf16 stands for (exact).
pub fn from_bf16(b: u16) -> f32 {
    f32::from_bits((b as u32) << 16)
}

/// A weight block rounded to bf16 and laid out for the kernel: for each pair of
/// inputs `(2p, 2p + 1)`, a row of `padded` outputs, each a u32 holding the two
/// weights (input `2p` in the low half). Outputs are padded to whole vectors of 16
/// with zeros, and an odd input count with a zero input.
#[derive(Debug, Clone, PartialEq)]
pub struct PackedBlock {
    pairs: Vec<u32>,
    /// The block's first column in its layer.
    pub col0: usize,
    /// Input width of the block.
    pub inputs: usize,
    /// Output width.
    pub outputs: usize,
    padded: usize,
}

impl PackedBlock {
    /// Packs `block` (at most [`MAX_INPUTS`] inputs wide).
    pub fn pack(block: WeightBlock<'_>) -> Option<Self> {
        let (k, n) = (block.width(), block.outputs());
        if k == 0 || k > MAX_INPUTS || n == 0 {
            return None;
        }
        let padded = n.div_ceil(16) * 16;
        let pairs_in = k.div_ceil(2);
        let mut pairs = vec![0u32; pairs_in * padded];
        for p in 0..pairs_in {
            for o in 0..n {
                let lo = to_bf16(block.at(o, 2 * p)) as u32;
                let hi = if 2 * p + 1 < k { to_bf16(block.at(o, 2 * p + 1)) as u32 } else { 0 };
                pairs[p * padded + o] = lo | (hi << 16);
            }
        }
        Some(Self { pairs, col0: block.col0(), inputs: k, outputs: n, padded })
    }

    /// The packed weight of output `o`, input `i`, as the f32 the kernel multiplies by.
    pub fn weight(&self, o: usize, i: usize) -> f32 {
        let pair = self.pairs[(i / 2) * self.padded + o];
        from_bf16(if i.is_multiple_of(2) { pair as u16 } else { (pair >> 16) as u16 })
    }
}

/// `out = x · blockᵀ` (or `out += …` when `accumulate`) in bf16 with f32 sums, for
/// `rows` rows of `x` (`rows × inputs`) into `out` (`rows × outputs`). Returns false,
/// touching nothing, where the CPU lacks AVX512_BF16.
pub fn matmul_wt(out: &mut [f32], x: &[f32], rows: usize, block: &PackedBlock, accumulate: bool) -> bool {
    assert!(x.len() >= rows * block.inputs && out.len() >= rows * block.outputs, "buffers too short");
    #[cfg(target_arch = "x86_64")]
    if supported() {
        avx512::run(out, x, rows, block, accumulate);
        return true;
    }
    let _ = accumulate;
    false
}

/// What [`matmul_wt`] computes, one product at a time: the same bf16 roundings,
/// each product (exact in f32) added in input order. For tests of the kernel.
pub fn matmul_wt_reference(out: &mut [f32], x: &[f32], rows: usize, block: &PackedBlock, accumulate: bool) {
    let (k, n) = (block.inputs, block.outputs);
    for r in 0..rows {
        for o in 0..n {
            let mut acc = if accumulate { out[r * n + o] } else { 0.0 };
            for i in 0..k {
                acc += from_bf16(to_bf16(x[r * k + i])) * block.weight(o, i);
            }
            out[r * n + o] = acc;
        }
    }
}

// The intrinsics are unsafe to call: this module is the crate's one exception to
// `unsafe_code = "deny"` (pulp, which the other kernels use, has no bf16 dot product).
#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
mod avx512 {
    use super::{MAX_INPUTS, PANEL_ROWS, PackedBlock, TILE_VECTORS, supported};
    use std::arch::x86_64::*;

    const PAIRS: usize = MAX_INPUTS / 2;

    /// The kernel, where [`supported`] (the caller checked the buffers' lengths).
    pub(super) fn run(out: &mut [f32], x: &[f32], rows: usize, p: &PackedBlock, accumulate: bool) {
        assert!(supported());
        // SAFETY: the CPU has the features the kernel is compiled for.
        unsafe { matmul_wt(out, x, rows, p, accumulate) }
    }

    #[target_feature(enable = "avx512f,avx512bw,avx512bf16")]
    pub(super) unsafe fn matmul_wt(out: &mut [f32], x: &[f32], rows: usize, p: &PackedBlock, accumulate: bool) {
        let k = p.inputs;
        let mut panel = [0u32; PANEL_ROWS * PAIRS];
        let mut r0 = 0;
        while r0 < rows {
            let r = (rows - r0).min(PANEL_ROWS);
            for i in 0..r {
                convert_row(&x[(r0 + i) * k..(r0 + i + 1) * k], &mut panel[i * PAIRS..(i + 1) * PAIRS]);
            }
            let dst = &mut out[r0 * p.outputs..(r0 + r) * p.outputs];
            // SAFETY: same features; `panel` holds `r` converted rows.
            unsafe {
                match r {
                    6 => panel_rows::<6>(dst, &panel, p, accumulate),
                    5 => panel_rows::<5>(dst, &panel, p, accumulate),
                    4 => panel_rows::<4>(dst, &panel, p, accumulate),
                    3 => panel_rows::<3>(dst, &panel, p, accumulate),
                    2 => panel_rows::<2>(dst, &panel, p, accumulate),
                    _ => panel_rows::<1>(dst, &panel, p, accumulate),
                }
            }
            r0 += r;
        }
    }

    /// One row of f32 inputs into bf16 pairs (an odd last input paired with zero).
    #[target_feature(enable = "avx512f,avx512bw,avx512bf16")]
    fn convert_row(x: &[f32], pairs: &mut [u32]) {
        let k = x.len();
        let mut i = 0;
        while i < k {
            let left = k - i;
            let lo_mask: __mmask16 = if left >= 16 { !0 } else { ((1u32 << left) - 1) as u16 };
            let hi_left = left.saturating_sub(16);
            let hi_mask: __mmask16 = if hi_left >= 16 { !0 } else { ((1u32 << hi_left) - 1) as u16 };
            // SAFETY: the masks keep the loads inside `x`, the store inside `pairs`
            // (k ≤ MAX_INPUTS: at most PAIRS pairs).
            unsafe {
                let lo = _mm512_maskz_loadu_ps(lo_mask, x.as_ptr().add(i));
                let hi = _mm512_maskz_loadu_ps(hi_mask, x.as_ptr().add((i + 16).min(k)));
                let bf = _mm512_cvtne2ps_pbh(hi, lo);
                let n_pairs = left.min(32).div_ceil(2);
                let mask: __mmask16 = if n_pairs >= 16 { !0 } else { ((1u32 << n_pairs) - 1) as u16 };
                _mm512_mask_storeu_epi32(
                    pairs.as_mut_ptr().add(i / 2).cast(),
                    mask,
                    std::mem::transmute::<__m512bh, __m512i>(bf),
                );
            }
            i += 32;
        }
    }

    /// `R` rows of output from `R` converted rows, tile by tile of outputs.
    #[target_feature(enable = "avx512f,avx512bw,avx512bf16")]
    unsafe fn panel_rows<const R: usize>(dst: &mut [f32], panel: &[u32], p: &PackedBlock, accumulate: bool) {
        let vectors = p.padded / 16;
        let mut v0 = 0;
        while v0 < vectors {
            let v = (vectors - v0).min(TILE_VECTORS);
            // SAFETY: same features; the tile lies within the padded outputs.
            unsafe {
                match v {
                    4 => tile::<R, 4>(dst, panel, p, v0 * 16, accumulate),
                    3 => tile::<R, 3>(dst, panel, p, v0 * 16, accumulate),
                    2 => tile::<R, 2>(dst, panel, p, v0 * 16, accumulate),
                    _ => tile::<R, 1>(dst, panel, p, v0 * 16, accumulate),
                }
            }
            v0 += v;
        }
    }

    /// Outputs `[o0, o0 + 16 V)` of `R` rows: R × V accumulators over every input pair.
    #[target_feature(enable = "avx512f,avx512bw,avx512bf16")]
    unsafe fn tile<const R: usize, const V: usize>(
        dst: &mut [f32],
        panel: &[u32],
        p: &PackedBlock,
        o0: usize,
        accumulate: bool,
    ) {
        let n = p.outputs;
        let pairs_in = p.inputs.div_ceil(2);
        // Lanes of each vector that are real outputs (the last vector of the row may be partial).
        let masks: [__mmask16; V] = std::array::from_fn(|j| {
            let first = o0 + 16 * j;
            let real = n.saturating_sub(first).min(16);
            if real == 16 { !0 } else { ((1u32 << real) - 1) as u16 }
        });
        let mut acc = [[_mm512_setzero_ps(); V]; R];
        if accumulate {
            for (i, row) in acc.iter_mut().enumerate() {
                for (j, a) in row.iter_mut().enumerate() {
                    // SAFETY: the mask keeps the load within row i's outputs.
                    *a = unsafe { _mm512_maskz_loadu_ps(masks[j], dst.as_ptr().add(i * n + o0 + 16 * j)) };
                }
            }
        }
        let w = p.pairs.as_ptr();
        for q in 0..pairs_in {
            // SAFETY: q < pairs_in and o0 + 16 V ≤ padded: inside the packed weights.
            let b: [__m512bh; V] = std::array::from_fn(|j| unsafe {
                std::mem::transmute::<__m512i, __m512bh>(_mm512_loadu_si512(w.add(q * p.padded + o0 + 16 * j).cast()))
            });
            for (i, row) in acc.iter_mut().enumerate() {
                let a: __m512bh =
                    unsafe { std::mem::transmute::<__m512i, __m512bh>(_mm512_set1_epi32(panel[i * PAIRS + q] as i32)) };
                for (j, c) in row.iter_mut().enumerate() {
                    *c = _mm512_dpbf16_ps(*c, a, b[j]);
                }
            }
        }
        for (i, row) in acc.iter().enumerate() {
            for (j, a) in row.iter().enumerate() {
                // SAFETY: the mask keeps the store within row i's outputs.
                unsafe { _mm512_mask_storeu_ps(dst.as_mut_ptr().add(i * n + o0 + 16 * j), masks[j], *a) };
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::Linear;

    fn layer(inputs: usize, outputs: usize, seed: u32) -> Linear {
        let mut s = seed.wrapping_mul(2_654_435_761) | 1;
        let mut next = move || {
            s ^= s << 13;
            s ^= s >> 17;
            s ^= s << 5;
            (s >> 8) as f32 / (1u32 << 24) as f32 - 0.5
        };
        Linear::new((0..inputs * outputs).map(|_| next()).collect(), vec![0.0; outputs], inputs, outputs)
    }

    #[test]
    fn rounding_is_to_nearest_even() {
        assert_eq!(to_bf16(1.0), 0x3f80);
        // 1 + 2^-8 lies halfway between 1 and 1 + 2^-7: to the even one, 1.
        assert_eq!(from_bf16(to_bf16(1.0 + 1.0 / 256.0)), 1.0);
        assert_eq!(from_bf16(to_bf16(1.0 + 3.0 / 256.0)), 1.0 + 4.0 / 256.0);
        assert!(from_bf16(to_bf16(f32::NAN)).is_nan());
        assert_eq!(from_bf16(to_bf16(-2.5)), -2.5);
    }

    #[test]
    fn the_kernel_computes_the_reference_products_for_every_shape_and_tail() {
        if !supported() {
            eprintln!("this CPU has no AVX512_BF16: the bf16 kernel is not exercised here");
            return;
        }
        // Odd and even inputs, outputs with partial last vectors, every panel tail.
        for &(rows, k, n) in &[(1, 1, 1), (7, 3, 5), (13, 64, 64), (6, 150, 150), (11, 33, 47), (20, 512, 20)] {
            for (col0, width, inputs) in [(0, k, k), (2, k, k + 5)] {
                let l = layer(inputs, n, (rows * 31 + k) as u32);
                let block = PackedBlock::pack(WeightBlock::of(&l, col0, width)).expect("packs");
                let x: Vec<f32> = (0..rows * width).map(|i| ((i * 7919) % 113) as f32 / 50.0 - 1.1).collect();
                for accumulate in [false, true] {
                    let start: Vec<f32> = (0..rows * n).map(|i| (i % 5) as f32 * 0.25).collect();
                    let (mut got, mut want) = (start.clone(), start.clone());
                    assert!(matmul_wt(&mut got, &x, rows, &block, accumulate));
                    matmul_wt_reference(&mut want, &x, rows, &block, accumulate);
                    for (i, (g, w)) in got.iter().zip(&want).enumerate() {
                        // The hardware may round its pair sums differently: a few f32 ulps of the sum's size.
                        let scale = width as f32 * 2.0;
                        assert!((g - w).abs() <= 1e-6 * scale, "{rows}x{width}x{n} at {i}: {g} vs {w}");
                    }
                }
            }
        }
    }

    #[test]
    fn blocks_wider_than_the_kernel_takes_are_not_packed() {
        let l = layer(MAX_INPUTS + 1, 4, 1);
        assert!(PackedBlock::pack(WeightBlock::of(&l, 0, MAX_INPUTS + 1)).is_none());
        assert!(PackedBlock::pack(WeightBlock::of(&l, 1, MAX_INPUTS)).is_some());
    }
}
