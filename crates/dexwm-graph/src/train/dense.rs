//! Dense layers of the training passes over row-major buffers: the forward
//! product with its bias and ReLU applied to each tile of rows while it is in
//! cache, and the backward product that gives the input's and the weight's
//! gradients from one read of the output's. faer multiplies; rows are split
//! into tasks of fixed size, so every sum runs in the same order whatever the
//! number of threads.

use super::Real;
use super::buffers::Buf;
use crate::nn::vectorised;
use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};
use rayon::prelude::*;

/// Rows of one product: large enough to amortise faer's packing of the
/// weights, small enough that a tile of rows stays in a core's L2 cache.
pub(crate) const ROW_TILE: usize = 256;
/// Rows whose weight gradients one task sums (in tiles of [`ROW_TILE`]).
pub(crate) const GRAD_ROWS: usize = 4096;

/// One linear layer, `y = x Wᵀ + b`, `W` stored `outputs × inputs` row-major.
#[derive(Debug, Clone)]
pub(crate) struct Layer<T> {
    pub(crate) weight: Vec<T>,
    pub(crate) bias: Vec<T>,
    pub(crate) inputs: usize,
    pub(crate) outputs: usize,
}

/// A block of columns `[col0, col0 + width)` of a layer's weight: the part
/// that acts on one slice of a concatenated input.
#[derive(Clone, Copy)]
pub(crate) struct Block<'a, T> {
    weight: &'a [T],
    inputs: usize,
    outputs: usize,
    col0: usize,
    width: usize,
}

impl<'a, T: Real> Block<'a, T> {
    pub(crate) fn whole(layer: &'a Layer<T>) -> Self {
        Self::cols(layer, 0, layer.inputs)
    }

    pub(crate) fn cols(layer: &'a Layer<T>, col0: usize, width: usize) -> Self {
        Self { weight: &layer.weight, inputs: layer.inputs, outputs: layer.outputs, col0, width }
    }

    pub(crate) fn outputs(&self) -> usize {
        self.outputs
    }

    pub(crate) fn width(&self) -> usize {
        self.width
    }

    pub(crate) fn matrix(&self) -> MatRef<'a, T> {
        MatRef::from_row_major_slice(self.weight, self.outputs, self.inputs).subcols(self.col0, self.width)
    }
}

fn accum(accumulate: bool) -> Accum {
    if accumulate { Accum::Add } else { Accum::Replace }
}

/// `y (+)= x · blockᵀ`, then `+ bias` and ReLU where given, tile by tile.
pub(crate) fn dense<T: Real>(
    y: &mut [T],
    x: &[T],
    block: Block<'_, T>,
    accumulate: bool,
    bias: Option<&[T]>,
    relu: bool,
) {
    let (n, k) = (block.outputs, block.width);
    let w = block.matrix();
    y.par_chunks_mut(ROW_TILE * n).zip(x.par_chunks(ROW_TILE * k)).for_each(|(y, x)| {
        let rows = x.len() / k;
        let dst = MatMut::from_row_major_slice_mut(y, rows, n);
        matmul(dst, accum(accumulate), MatRef::from_row_major_slice(x, rows, k), w.transpose(), T::ONE, Par::Seq);
        if bias.is_some() || relu {
            vectorised(
                #[inline(always)]
                || {
                    for row in y.chunks_exact_mut(n) {
                        if let Some(bias) = bias {
                            for (v, &b) in row.iter_mut().zip(bias) {
                                *v += b;
                            }
                        }
                        if relu {
                            for v in row.iter_mut() {
                                *v = if *v > T::ZERO { *v } else { T::ZERO };
                            }
                        }
                    }
                },
            );
        }
    });
}

/// Where the backward product writes the input's gradient: `gx (+)= gy ·
/// block`, zeroed where `mask` (the input as the forward pass saw it, after a
/// ReLU) is not positive.
pub(crate) struct InputGrad<'a, T> {
    pub(crate) gx: &'a mut [T],
    pub(crate) mask: Option<&'a [T]>,
    pub(crate) accumulate: bool,
}

/// The backward pass of `y = x · blockᵀ + b` from `gy`: adds `gyᵀ · x` into
/// the block's columns of `gw` (the layer's whole weight gradient), `Σ gy`
/// into `gb` where given, and writes the input's gradient where asked.
pub(crate) fn dense_backward<T: Real>(
    gy: &[T],
    x: &[T],
    block: Block<'_, T>,
    gw: &mut [T],
    gb: Option<&mut [T]>,
    input: Option<InputGrad<'_, T>>,
) {
    let (n, k) = (block.outputs, block.width);
    let rows = gy.len() / n;
    if rows == 0 {
        return;
    }
    let w = block.matrix();
    // Fixed groups of rows, each with its own partial gradients.
    struct Group<'a, T> {
        gy: &'a [T],
        x: &'a [T],
        gx: Option<&'a mut [T]>,
        mask: Option<&'a [T]>,
    }
    let (mut gx_rest, mask, accumulate) = match input {
        Some(i) => (Some(i.gx), i.mask, i.accumulate),
        None => (None, None, false),
    };
    let mut groups = Vec::with_capacity(rows.div_ceil(GRAD_ROWS));
    for first in (0..rows).step_by(GRAD_ROWS) {
        let r = GRAD_ROWS.min(rows - first);
        let gx = gx_rest.take().map(|g| {
            let (head, tail) = g.split_at_mut(r * k);
            gx_rest = Some(tail);
            head
        });
        groups.push(Group {
            gy: &gy[first * n..(first + r) * n],
            x: &x[first * k..(first + r) * k],
            gx,
            mask: mask.map(|m| &m[first * k..(first + r) * k]),
        });
    }
    let want_bias = gb.is_some();
    let partials: Vec<(Buf<T>, Vec<T>)> = groups
        .into_par_iter()
        .map(|g| {
            let mut pw = Buf::zeroed(n * k);
            let mut pb = vec![T::ZERO; if want_bias { n } else { 0 }];
            let tiles = g.gy.chunks(ROW_TILE * n).zip(g.x.chunks(ROW_TILE * k)).enumerate();
            let mut gx = g.gx;
            for (t, (gy, x)) in tiles {
                let r = gy.len() / n;
                let lhs = MatRef::from_row_major_slice(gy, r, n);
                let dst = MatMut::from_row_major_slice_mut(&mut pw, n, k);
                matmul(dst, Accum::Add, lhs.transpose(), MatRef::from_row_major_slice(x, r, k), T::ONE, Par::Seq);
                if want_bias {
                    vectorised(
                        #[inline(always)]
                        || {
                            for row in gy.chunks_exact(n) {
                                for (p, &v) in pb.iter_mut().zip(row) {
                                    *p += v;
                                }
                            }
                        },
                    );
                }
                if let Some(gx) = gx.as_deref_mut() {
                    let out = &mut gx[t * ROW_TILE * k..t * ROW_TILE * k + r * k];
                    let dst = MatMut::from_row_major_slice_mut(out, r, k);
                    matmul(dst, accum(accumulate), lhs, w, T::ONE, Par::Seq);
                    if let Some(mask) = g.mask {
                        let mask = &mask[t * ROW_TILE * k..t * ROW_TILE * k + r * k];
                        relu_grad(out, mask);
                    }
                }
            }
            (pw, pb)
        })
        .collect();
    for (pw, _) in &partials {
        add_block(gw, block, pw);
    }
    if let Some(gb) = gb {
        for (_, pb) in &partials {
            add(gb, pb);
        }
    }
}

/// `gw[:, block's columns] += partial` (`outputs × width`), `gw` the whole layer's weight gradient.
pub(crate) fn add_block<T: Real>(gw: &mut [T], block: Block<'_, T>, partial: &[T]) {
    let (col0, k) = (block.col0, block.width);
    for (row, p) in gw.chunks_exact_mut(block.inputs).zip(partial.chunks_exact(k)) {
        add(&mut row[col0..col0 + k], p);
    }
}

/// `into += values`, elementwise.
pub(crate) fn add<T: Real>(into: &mut [T], values: &[T]) {
    for (v, &p) in into.iter_mut().zip(values) {
        *v += p;
    }
}

/// `g = 0` where the ReLU's output `act` is not positive (its gradient), in place.
#[inline(always)]
pub(crate) fn relu_grad<T: Real>(g: &mut [T], act: &[T]) {
    vectorised(
        #[inline(always)]
        || {
            for (g, &a) in g.iter_mut().zip(act) {
                *g = if a > T::ZERO { *g } else { T::ZERO };
            }
        },
    );
}
