//! A chain of dense layers over many rows (the edge encoder and the edge
//! propagator's edge-code block, over every edge), run tile by tile: each
//! tile of rows goes through every layer while it is in cache, forward and
//! backward, so the per-edge activations and their gradients are read from
//! memory once per pass instead of once per layer.

use super::Real;
use super::buffers::Buf;
use super::dense::{Block, GRAD_ROWS, add, add_block, relu_grad};
use crate::nn::vectorised;
use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};
use rayon::prelude::*;

/// Rows of a tile: with width 150, a tile's input, output and gradient rows
/// (about 230 kB) stay in a core's L2 cache.
const CHAIN_TILE: usize = 128;

/// One layer of a chain: `y = act(x · blockᵀ + bias)`.
#[derive(Clone, Copy)]
pub(crate) struct Link<'a, T> {
    pub(crate) block: Block<'a, T>,
    pub(crate) bias: &'a [T],
    pub(crate) relu: bool,
}

/// Splits each of `buffers` (`widths[i]` values a row) into tiles of `tile` rows.
fn tiles<'a, T>(buffers: Vec<&'a mut [T]>, widths: &[usize], rows: usize, tile: usize) -> Vec<Vec<&'a mut [T]>> {
    let mut rest = buffers;
    let mut out = Vec::with_capacity(rows.div_ceil(tile));
    for first in (0..rows).step_by(tile) {
        let r = tile.min(rows - first);
        let mut this = Vec::with_capacity(rest.len());
        rest = rest
            .into_iter()
            .zip(widths)
            .map(|(b, &w)| {
                let (head, tail) = b.split_at_mut(r * w);
                this.push(head);
                tail
            })
            .collect();
        out.push(this);
    }
    out
}

/// `outs[i] = act_i(in_i · W_iᵀ + b_i)` with `in_0 = x` and `in_i = outs[i - 1]`, over `rows` rows.
pub(crate) fn chain_forward<T: Real>(links: &[Link<'_, T>], x: &[T], rows: usize, outs: &mut [Buf<T>]) {
    let k0 = links[0].block.width();
    let widths: Vec<usize> = links.iter().map(|l| l.block.outputs()).collect();
    let buffers: Vec<&mut [T]> = outs.iter_mut().map(|b| &mut b[..]).collect();
    tiles(buffers, &widths, rows, CHAIN_TILE).into_par_iter().enumerate().for_each(|(t, mut ys)| {
        let first = t * CHAIN_TILE;
        let r = ys[0].len() / widths[0];
        for i in 0..links.len() {
            let (done, todo) = ys.split_at_mut(i);
            let input: &[T] = if i == 0 { &x[first * k0..(first + r) * k0] } else { done[i - 1] };
            let link = links[i];
            let (n, k) = (link.block.outputs(), link.block.width());
            let y = &mut *todo[0];
            let dst = MatMut::from_row_major_slice_mut(y, r, n);
            let lhs = MatRef::from_row_major_slice(input, r, k);
            matmul(dst, Accum::Replace, lhs, link.block.matrix().transpose(), T::ONE, Par::Seq);
            vectorised(
                #[inline(always)]
                || {
                    for row in y.chunks_exact_mut(n) {
                        for (v, &b) in row.iter_mut().zip(link.bias) {
                            let x = *v + b;
                            *v = if !link.relu || x > T::ZERO { x } else { T::ZERO };
                        }
                    }
                },
            );
        }
    });
}

/// Where the chain's backward pass adds one link's gradients: its block of
/// the weight gradient (`outputs × inputs` of the whole layer) and its bias's.
pub(crate) struct LinkGrads<'a, T> {
    pub(crate) weight: &'a mut [T],
    pub(crate) bias: &'a mut [T],
}

/// The backward pass of [`chain_forward`] from the gradient of the last
/// output (after its activation), which `g_out(first row, rows)` writes a
/// tile at a time: adds every link's gradients into `grads` and writes the
/// gradient of `x` into `gx`. `outs` are the outputs of every link but the
/// last, which must have no ReLU.
pub(crate) fn chain_backward<T: Real>(
    links: &[Link<'_, T>],
    x: &[T],
    outs: &[Buf<T>],
    g_out: &(impl Fn(usize, &mut [T]) + Sync),
    grads: &mut [LinkGrads<'_, T>],
    gx: &mut [T],
) {
    let k0 = links[0].block.width();
    let rows = x.len() / k0;
    if rows == 0 {
        return;
    }
    let widest = links.iter().map(|l| l.block.outputs().max(l.block.width())).max().unwrap_or(0);
    let last = links.len() - 1;
    let n_last = links[last].block.outputs();
    debug_assert!(!links[last].relu && outs.len() >= last);
    let groups = tiles(vec![gx], &[k0], rows, GRAD_ROWS);
    let partials: Vec<Vec<(Buf<T>, Vec<T>)>> = groups
        .into_par_iter()
        .enumerate()
        .map(|(group, mut gx)| {
            let gx = &mut *gx[0];
            let mut partial: Vec<(Buf<T>, Vec<T>)> = links
                .iter()
                .map(|l| (Buf::zeroed(l.block.outputs() * l.block.width()), vec![T::ZERO; l.block.outputs()]))
                .collect();
            let (mut g, mut g_in) = (vec![T::ZERO; CHAIN_TILE * widest], vec![T::ZERO; CHAIN_TILE * widest]);
            let group_rows = gx.len() / k0;
            for first in (0..group_rows).step_by(CHAIN_TILE) {
                let r = CHAIN_TILE.min(group_rows - first);
                let row0 = group * GRAD_ROWS + first;
                fn rows_of<T>(v: &[T], w: usize, row0: usize, r: usize) -> &[T] {
                    &v[row0 * w..(row0 + r) * w]
                }
                g_out(row0, &mut g[..r * n_last]);
                for i in (0..links.len()).rev() {
                    let link = links[i];
                    let (n, k) = (link.block.outputs(), link.block.width());
                    let gy = &mut g[..r * n];
                    if link.relu {
                        relu_grad(gy, rows_of(&outs[i], n, row0, r));
                    }
                    let input = if i == 0 { rows_of(x, k, row0, r) } else { rows_of(&outs[i - 1], k, row0, r) };
                    let (pw, pb) = &mut partial[i];
                    let lhs = MatRef::from_row_major_slice(&*gy, r, n);
                    let dst = MatMut::from_row_major_slice_mut(pw, n, k);
                    matmul(
                        dst,
                        Accum::Add,
                        lhs.transpose(),
                        MatRef::from_row_major_slice(input, r, k),
                        T::ONE,
                        Par::Seq,
                    );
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
                    let out: &mut [T] = if i == 0 { &mut gx[first * k..(first + r) * k] } else { &mut g_in[..r * k] };
                    let dst = MatMut::from_row_major_slice_mut(out, r, k);
                    matmul(dst, Accum::Replace, lhs, link.block.matrix(), T::ONE, Par::Seq);
                    if i > 0 {
                        std::mem::swap(&mut g, &mut g_in);
                    }
                }
            }
            partial
        })
        .collect();
    for group in &partials {
        for (((pw, pb), into), link) in group.iter().zip(grads.iter_mut()).zip(links) {
            add_block(into.weight, link.block, pw);
            add(into.bias, pb);
        }
    }
}
