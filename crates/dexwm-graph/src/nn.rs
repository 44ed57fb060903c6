//! Hand-written dense layers over contiguous row-major f32 buffers, with
//! faer's matmul writing into caller-owned outputs, and the per-edge gathers
//! and scatters of message passing, vectorised for the CPU at run time.

use crate::bf16::{self, PackedBlock};
use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};

/// `y = x Wᵀ + b` with `W` stored as PyTorch does (`outputs × inputs`, row-major).
#[derive(Debug, Clone, PartialEq)]
pub struct Linear {
    /// Weights, `outputs × inputs`.
    pub weight: Vec<f32>,
    /// Bias, `outputs`.
    pub bias: Vec<f32>,
    /// Input width.
    pub inputs: usize,
    /// Output width.
    pub outputs: usize,
    /// Blocks of the weights rounded to bf16 ([`Linear::pack_bf16`]): where a
    /// product uses one, it runs in bf16.
    packed: Vec<PackedBlock>,
}

/// A block of columns `[col0, col0 + width)` of a linear layer's weight matrix:
/// the part of the layer that acts on one slice of a concatenated input.
#[derive(Debug, Clone, Copy)]
pub struct WeightBlock<'a> {
    weight: &'a [f32],
    inputs: usize,
    outputs: usize,
    col0: usize,
    width: usize,
    packed: Option<&'a PackedBlock>,
}

impl<'a> WeightBlock<'a> {
    /// Columns `[col0, col0 + width)` of `layer` (in bf16 where the layer has that block packed).
    pub fn of(layer: &'a Linear, col0: usize, width: usize) -> Self {
        let packed = layer.packed.iter().find(|p| p.col0 == col0 && p.inputs == width);
        Self { weight: &layer.weight, inputs: layer.inputs, outputs: layer.outputs, col0, width, packed }
    }

    /// The first column of the block in its layer.
    pub fn col0(&self) -> usize {
        self.col0
    }

    /// Inputs of the block (its columns).
    pub fn width(&self) -> usize {
        self.width
    }

    /// Outputs of the block (its rows).
    pub fn outputs(&self) -> usize {
        self.outputs
    }

    /// The weight of output `o` for the block's input `i`.
    pub fn at(&self, o: usize, i: usize) -> f32 {
        self.weight[o * self.inputs + self.col0 + i]
    }
}

/// `out = x · blockᵀ` (or `out += …` when `accumulate`), for `rows` rows of `x`
/// (`rows × block.width`) into `out` (`rows × block.outputs`).
#[inline]
pub fn matmul_wt(out: &mut [f32], x: &[f32], rows: usize, block: WeightBlock<'_>, accumulate: bool) {
    if rows == 0 {
        return;
    }
    if let Some(packed) = block.packed
        && bf16::matmul_wt(out, &x[..rows * block.width], rows, packed, accumulate)
    {
        return;
    }
    let lhs = MatRef::from_row_major_slice(&x[..rows * block.width], rows, block.width);
    let w = MatRef::from_row_major_slice(block.weight, block.outputs, block.inputs)
        .subcols(block.col0, block.width)
        .transpose();
    let dst = MatMut::from_row_major_slice_mut(&mut out[..rows * block.outputs], rows, block.outputs);
    let accum = if accumulate { Accum::Add } else { Accum::Replace };
    matmul(dst, accum, lhs, w, 1.0f32, Par::Seq);
}

impl Linear {
    /// A layer from its weights (`outputs × inputs`, row-major) and bias.
    pub fn new(weight: Vec<f32>, bias: Vec<f32>, inputs: usize, outputs: usize) -> Self {
        Self { weight, bias, inputs, outputs, packed: Vec::new() }
    }

    /// Runs the products of column blocks `blocks` (`(col0, width)` each) in bf16
    /// from now on; false, changing nothing, where the CPU lacks AVX512_BF16 or a
    /// block is wider than [`bf16::MAX_INPUTS`]. Pack again after changing the weights.
    pub fn pack_bf16(&mut self, blocks: &[(usize, usize)]) -> bool {
        if !bf16::supported() {
            return false;
        }
        let packed: Option<Vec<_>> =
            blocks.iter().map(|&(col0, width)| PackedBlock::pack(WeightBlock::of(self, col0, width))).collect();
        match packed {
            Some(p) => {
                self.packed = p;
                true
            }
            None => false,
        }
    }

    /// Runs every product in f32 again.
    pub fn unpack(&mut self) {
        self.packed.clear();
    }

    /// Whether some of the layer's products run in bf16.
    pub fn is_bf16(&self) -> bool {
        !self.packed.is_empty()
    }

    /// `out = x Wᵀ + b` for `rows` rows, then ReLU if `relu`.
    pub fn forward(&self, x: &[f32], rows: usize, out: &mut [f32], relu: bool) {
        matmul_wt(out, x, rows, WeightBlock::of(self, 0, self.inputs), false);
        add_bias(&mut out[..rows * self.outputs], &self.bias, relu);
    }
}

/// Adds `bias` to every row of `out` (row width = bias length), then ReLU if `relu`.
#[inline]
pub fn add_bias(out: &mut [f32], bias: &[f32], relu: bool) {
    vectorised(
        #[inline(always)]
        || {
            for row in out.chunks_exact_mut(bias.len()) {
                for (v, b) in row.iter_mut().zip(bias) {
                    let x = *v + b;
                    *v = if relu && x < 0.0 { 0.0 } else { x };
                }
            }
        },
    );
}

/// A stack of linear layers with ReLU between them (and after the last if `final_relu`).
#[derive(Debug, Clone, PartialEq)]
pub struct Mlp {
    /// The layers, input first.
    pub layers: Vec<Linear>,
    /// Whether the last layer is followed by ReLU.
    pub final_relu: bool,
}

impl Mlp {
    /// Output width.
    pub fn outputs(&self) -> usize {
        self.layers.last().map_or(0, |l| l.outputs)
    }

    /// Widest layer output, for sizing buffers.
    pub fn widest(&self) -> usize {
        self.layers.iter().map(|l| l.outputs).max().unwrap_or(0)
    }

    /// Runs layers `from..` on `x` (`rows` rows of `layers[from].inputs`), using
    /// `a` and `b` as ping-pong buffers; returns the buffer holding the output.
    pub fn forward_from<'a>(
        &self,
        from: usize,
        x: &[f32],
        rows: usize,
        a: &'a mut Vec<f32>,
        b: &'a mut Vec<f32>,
    ) -> &'a [f32] {
        let need = rows * self.widest();
        if a.len() < need {
            a.resize(need, 0.0);
        }
        if b.len() < need {
            b.resize(need, 0.0);
        }
        let last = self.layers.len() - 1;
        let mut src_is_x = true;
        let mut in_a = false;
        for (i, layer) in self.layers.iter().enumerate().skip(from) {
            let relu = i < last || self.final_relu;
            if src_is_x {
                layer.forward(x, rows, a, relu);
                src_is_x = false;
                in_a = true;
            } else if in_a {
                layer.forward(a, rows, b, relu);
                in_a = false;
            } else {
                layer.forward(b, rows, a, relu);
                in_a = true;
            }
        }
        let width = self.outputs();
        if src_is_x {
            // Nothing ran: copy the input through.
            a[..rows * width].copy_from_slice(&x[..rows * width]);
            return &a[..rows * width];
        }
        if in_a { &a[..rows * width] } else { &b[..rows * width] }
    }
}

/// Runs `op` compiled for the thread's instruction-set level ([`crate::simd`]:
/// the widest the CPU has, detected at run time), so that its plain loops are
/// vectorised that wide; `op` and what it calls must be `#[inline(always)]` to be compiled so.
#[inline(always)]
pub(crate) fn vectorised<R>(op: impl FnOnce() -> R) -> R {
    struct Op<F>(F);
    impl<R, F: FnOnce() -> R> pulp::WithSimd for Op<F> {
        type Output = R;
        #[inline(always)]
        fn with_simd<S: pulp::Simd>(self, _simd: S) -> R {
            (self.0)()
        }
    }
    crate::simd::dispatch(Op(op))
}

/// `rows[k] = rows[k] + a[source[k]] + b[target[k]]` for every edge `k`, then
/// ReLU if `relu`: the first edge-encoder layer from its per-node products.
/// Rows are `width` wide; `rows` holds one per edge.
#[inline(always)]
pub fn add_endpoint_rows(rows: &mut [f32], a: &[f32], b: &[f32], edges: (&[u32], &[u32]), width: usize, relu: bool) {
    let (source, target) = edges;
    vectorised(
        #[inline(always)]
        || {
            for ((row, &s), &t) in rows.chunks_exact_mut(width).zip(source).zip(target) {
                let (s, t) = (s as usize * width, t as usize * width);
                let (a, b) = (&a[s..s + width], &b[t..t + width]);
                for ((v, a), b) in row.iter_mut().zip(a).zip(b) {
                    let x = *v + a + b;
                    *v = if relu && x < 0.0 { 0.0 } else { x };
                }
            }
        },
    );
}

/// Message passing: `sums[target[k]] += relu(messages[k] + receiver[target[k]] +
/// sender[source[k]])` for every edge `k`; rows are `width` wide. Correct in
/// any edge order, and fastest with edges grouped by target
/// ([`crate::graph::group_by_target`]): each run of one target's edges sums
/// into registers, a few vectors of columns at a time, and its row of `sums`
/// and of `receiver` is read once per run instead of once per edge.
#[inline(always)]
pub fn scatter_relu_messages(
    sums: &mut [f32],
    messages: &[f32],
    receiver: &[f32],
    sender: &[f32],
    edges: (&[u32], &[u32]),
    width: usize,
) {
    crate::simd::dispatch(ScatterRuns { sums, messages, receiver, sender, edges, width });
}

/// [`scatter_relu_messages`] at one instruction-set level.
struct ScatterRuns<'a> {
    sums: &'a mut [f32],
    messages: &'a [f32],
    receiver: &'a [f32],
    sender: &'a [f32],
    edges: (&'a [u32], &'a [u32]),
    width: usize,
}

impl pulp::WithSimd for ScatterRuns<'_> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        // Four vectors of accumulators per pass over a run: they and the receiver's
        // columns stay in registers at every level (AVX2 has 16, AVX-512 32).
        match S::F32_LANES {
            16 => self.runs::<64>(),
            8 => self.runs::<32>(),
            _ => self.runs::<8>(),
        }
    }
}

impl ScatterRuns<'_> {
    #[inline(always)]
    fn runs<const C: usize>(self) {
        let Self { sums, messages, receiver, sender, edges: (source, target), width } = self;
        let e = target.len().min(source.len()).min(messages.len() / width.max(1));
        let mut k = 0;
        while k < e {
            let t = target[k];
            let end = k + target[k..e].iter().take_while(|&&x| x == t).count();
            let row = t as usize * width;
            let (r, dst) = (&receiver[row..row + width], &mut sums[row..row + width]);
            let mut c0 = 0;
            while c0 + C <= width {
                let rc: &[f32; C] = r[c0..c0 + C].try_into().expect("C columns");
                let mut acc = [0.0f32; C];
                for j in k..end {
                    let m: &[f32; C] = messages[j * width + c0..][..C].try_into().expect("C columns");
                    let s = source[j] as usize * width + c0;
                    let sd: &[f32; C] = sender[s..s + C].try_into().expect("C columns");
                    for i in 0..C {
                        let x = m[i] + rc[i] + sd[i];
                        acc[i] += if x > 0.0 { x } else { 0.0 };
                    }
                }
                for (d, a) in dst[c0..c0 + C].iter_mut().zip(&acc) {
                    *d += a;
                }
                c0 += C;
            }
            // The columns past the last whole pass, summed the same way.
            if c0 < width {
                let w = width - c0;
                let mut acc = [0.0f32; C];
                for j in k..end {
                    let s = source[j] as usize * width + c0;
                    let m = &messages[j * width + c0..][..w];
                    for (((a, m), r), sd) in acc.iter_mut().zip(m).zip(&r[c0..]).zip(&sender[s..s + w]) {
                        let x = m + r + sd;
                        *a += if x > 0.0 { x } else { 0.0 };
                    }
                }
                for (d, a) in dst[c0..].iter_mut().zip(&acc) {
                    *d += a;
                }
            }
            k = end;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::simd::{Level, with_level};

    /// The message scatter at every level the host supports, against the sum
    /// written out edge by edge, for edges in any order and grouped by target,
    /// at widths with and without a partial pass.
    #[test]
    fn the_message_scatter_sums_what_each_edge_sends_at_every_level() {
        let mut seed = 11u64;
        let mut next = move || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 40) as f32 / (1u64 << 23) as f32 - 1.0
        };
        let (nodes, edges) = (23usize, 300usize);
        for width in [1usize, 37, 64, 150] {
            let messages: Vec<f32> = (0..edges * width).map(|_| next()).collect();
            let receiver: Vec<f32> = (0..nodes * width).map(|_| next()).collect();
            let sender: Vec<f32> = (0..nodes * width).map(|_| next()).collect();
            let source: Vec<u32> = (0..edges).map(|_| ((next() + 1.0) * 11.4) as u32).collect();
            let mut target: Vec<u32> = (0..edges).map(|_| ((next() + 1.0) * 11.4) as u32).collect();
            for grouped in [false, true] {
                if grouped {
                    target.sort_unstable();
                }
                let mut expected = vec![0.0f64; nodes * width];
                for k in 0..edges {
                    let (s, t) = (source[k] as usize, target[k] as usize);
                    for c in 0..width {
                        let x = messages[k * width + c] + receiver[t * width + c] + sender[s * width + c];
                        expected[t * width + c] += x.max(0.0) as f64;
                    }
                }
                for level in Level::supported() {
                    let mut sums = vec![0.5f32; nodes * width];
                    with_level(level, || {
                        scatter_relu_messages(&mut sums, &messages, &receiver, &sender, (&source, &target), width)
                    });
                    for (i, (&got, &want)) in sums.iter().zip(&expected).enumerate() {
                        let err = (got as f64 - 0.5 - want).abs();
                        assert!(err < 1e-4, "width {width}, grouped {grouped}, {level:?}, entry {i}: {got} vs {want}");
                    }
                }
            }
        }
    }
}
