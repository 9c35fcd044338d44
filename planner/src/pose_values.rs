//! A chromosome's per-pose values m_q (Eq. 14) in [`PoseOrder`](crate::fitness::PoseOrder)
//! positions, with the weighted sum of each chunk of them.
//!
//! ```text
//! utility   U = Σ_c S_c,   S_c = Σ_{i ∈ chunk c} w_i m_i      (Eq. 16-17 by position, see fitness)
//! ```
//!
//! A GA child takes a prefix of its first parent's values and the rest from its second and
//! changes a few hundred of some 15,000, in a few of the chunks. It takes the sums `S_c` of the
//! chunks it did not change from its parents and sums only the others again. Each `S_c` is
//! summed in a fixed order ([`weighted_sum`]) and U adds them in chunk order, so equal values
//! give equal bits however they were reached.

/// Positions a chunk.
pub const CHUNK: usize = 256;

/// The values of all positions of one chromosome and their chunk sums.
#[derive(Clone, Debug, PartialEq)]
pub struct PoseValues {
    values: Vec<f64>,
    sums: Vec<f64>,
}

/// Σ vᵢ wᵢ in eight interleaved partial sums (lane j takes i ≡ j mod 8), added in a fixed
/// order: the same bits for the same values, and eight times fewer dependent additions than
/// one running sum.
pub fn weighted_sum(values: &[f64], weights: &[f64]) -> f64 {
    debug_assert_eq!(values.len(), weights.len());
    let mut lanes = [0.0f64; 8];
    let (v8, v_rest) = values.as_chunks::<8>();
    let (w8, w_rest) = weights.as_chunks::<8>();
    for (v, w) in v8.iter().zip(w8) {
        for j in 0..8 {
            lanes[j] += v[j] * w[j];
        }
    }
    for (j, (v, w)) in v_rest.iter().zip(w_rest).enumerate() {
        lanes[j] += v * w;
    }
    let quads = [
        lanes[0] + lanes[4],
        lanes[1] + lanes[5],
        lanes[2] + lanes[6],
        lanes[3] + lanes[7],
    ];
    (quads[0] + quads[2]) + (quads[1] + quads[3])
}

/// The positions of chunk `c` among `len`.
fn chunk_range(c: usize, len: usize) -> std::ops::Range<usize> {
    c * CHUNK..((c + 1) * CHUNK).min(len)
}

impl PoseValues {
    /// The values `values` with weights `weights` (one per position).
    pub fn new(values: Vec<f64>, weights: &[f64]) -> PoseValues {
        assert_eq!(values.len(), weights.len());
        let n = values.len();
        let sums = (0..n.div_ceil(CHUNK))
            .map(|c| weighted_sum(&values[chunk_range(c, n)], &weights[chunk_range(c, n)]))
            .collect();
        PoseValues { values, sums }
    }

    /// The values, in position order.
    pub fn values(&self) -> &[f64] {
        &self.values
    }

    /// U = Σ_c S_c, in chunk order.
    pub fn utility(&self) -> f64 {
        self.sums.iter().sum()
    }

    /// A copy of `a`, to be changed with [`ChildValues::set`].
    pub fn copied(a: &PoseValues) -> ChildValues {
        PoseValues::crossed(a, a, 0)
    }

    /// Positions `..k` from `a` and `k..` from `b` (of equal length), to be changed with
    /// [`ChildValues::set`].
    pub fn crossed(a: &PoseValues, b: &PoseValues, k: usize) -> ChildValues {
        assert_eq!(a.values.len(), b.values.len());
        let mut values = Vec::with_capacity(a.values.len());
        values.extend_from_slice(&a.values[..k]);
        values.extend_from_slice(&b.values[k..]);
        let split = k / CHUNK;
        let mut sums = Vec::with_capacity(a.sums.len());
        sums.extend_from_slice(&a.sums[..split]);
        sums.extend_from_slice(&b.sums[split..]);
        let mut dirty = vec![false; sums.len()];
        if !k.is_multiple_of(CHUNK) {
            dirty[split] = true; // the chunk the cut falls in
        }
        ChildValues {
            values: PoseValues { values, sums },
            dirty,
        }
    }
}

/// A child's values while it is scored.
#[derive(Debug)]
pub struct ChildValues {
    values: PoseValues,
    dirty: Vec<bool>,
}

impl ChildValues {
    /// Sets position `i` to `v` (its chunk is summed again only if `v` differs in its bits).
    #[inline]
    pub fn set(&mut self, i: usize, v: f64) {
        if self.values.values[i].to_bits() != v.to_bits() {
            self.values.values[i] = v;
            self.dirty[i / CHUNK] = true;
        }
    }

    /// The values, with the sums of changed chunks recomputed with `weights`.
    pub fn finish(mut self, weights: &[f64]) -> PoseValues {
        let n = self.values.values.len();
        for (c, _) in self.dirty.iter().enumerate().filter(|(_, &d)| d) {
            let r = chunk_range(c, n);
            self.values.sums[c] = weighted_sum(&self.values.values[r.clone()], &weights[r]);
        }
        self.values
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pseudo(n: usize, seed: u64) -> Vec<f64> {
        let mut s = seed;
        (0..n)
            .map(|_| {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (s >> 11) as f64 / (1u64 << 53) as f64
            })
            .collect()
    }

    #[test]
    fn a_child_equals_its_values_built_afresh() {
        // Crossed at every kind of cut (chunk edge, inside a chunk, the ends) and then
        // changed: the same values and the same utility bits as the values built from scratch.
        let n = 3 * CHUNK + 77;
        let w = pseudo(n, 1);
        let (va, vb) = (pseudo(n, 2), pseudo(n, 3));
        let (a, b) = (
            PoseValues::new(va.clone(), &w),
            PoseValues::new(vb.clone(), &w),
        );
        for k in [0, 1, CHUNK, CHUNK + 5, 2 * CHUNK - 1, n - 1, n] {
            let mut child = PoseValues::crossed(&a, &b, k);
            let mut expected: Vec<f64> = va[..k].iter().chain(&vb[k..]).copied().collect();
            for (j, i) in [3, CHUNK + 1, 2 * CHUNK + 100, n - 1]
                .into_iter()
                .enumerate()
            {
                child.set(i, j as f64 * 0.25);
                expected[i] = j as f64 * 0.25;
            }
            child.set(10, expected[10]); // the same bits
            let child = child.finish(&w);
            assert_eq!(child.values(), &expected[..], "cut {k}");
            let fresh = PoseValues::new(expected.clone(), &w);
            assert_eq!(child, fresh, "cut {k}");
            assert_eq!(
                child.utility().to_bits(),
                fresh.utility().to_bits(),
                "cut {k}"
            );
            let direct: f64 = expected.iter().zip(&w).map(|(v, w)| v * w).sum();
            assert!((child.utility() - direct).abs() < 1e-12 * direct);
        }
    }
}
