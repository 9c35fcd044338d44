//! A chromosome's per-position values and local keys in
//! [`PoseOrder`](crate::fitness::PoseOrder) positions, in chunks shared with its parents, with
//! the sum of each chunk.
//!
//! ```text
//! position value  v_i = Σ_{q ∈ i} w_q m_q                       (Eq. 14, 16: see fitness)
//! utility         U = Σ_c S_c,   S_c = Σ_{i ∈ chunk c} v_i      (Eq. 17 by position)
//! ```
//!
//! A GA child takes a prefix of its first parent's positions and the rest from its second and
//! changes a few hundred of some 7,500, in a few of the chunks. It shares the chunks it did not
//! change with its parents (and their sums `S_c`), copies only the others, and sums only those
//! again. Shared chunks live in a [`ChunkStore`] that the GA fills and sweeps between
//! generations, so sharing costs neither a reference count nor a copy. Each `S_c` is summed in
//! a fixed order ([`lane_sum`]) and U adds them in chunk order, so equal values give equal bits
//! however they were reached.
//!
//! Each position also holds its [`LocalKey`] under the chromosome, so that a child whose
//! mutation changes one digit of a position's key gets the new key from the parent's by one
//! addition (see `PoseOrder::key_deltas`).

use crate::fitness::LocalKey;

/// Positions a chunk.
pub const CHUNK: usize = 256;

/// One position: its local key and its value.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Slot {
    /// The [`LocalKey`] (meaningless where the position has none).
    pub key: LocalKey,
    /// m_q.
    pub value: f64,
}

/// [`CHUNK`] positions and their sum; the last chunk of a chromosome may use fewer.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(align(64))]
pub struct Chunk {
    slots: [Slot; CHUNK],
    sum: f64,
}

/// A chunk of a chromosome: in the store (shared), or its own until the store takes it.
#[derive(Clone, Debug, PartialEq)]
enum ChunkRef {
    Stored(u32),
    Own(Box<Chunk>),
}

/// Chunks shared between chromosomes, by id. Filled between generations with the chunks of
/// new chromosomes ([`ChunkStore::adopt`]) and swept of those no chromosome uses
/// ([`ChunkStore::sweep`]); read while children are scored.
#[derive(Debug, Default)]
pub struct ChunkStore {
    chunks: Vec<Option<Box<Chunk>>>,
    free: Vec<u32>,
    /// Swept chunks, for children to copy into: allocating and freeing some 600 blocks of
    /// 4 KiB a generation costs more than their copies.
    spare: std::sync::Mutex<Vec<Box<Chunk>>>,
}

impl ChunkStore {
    /// An empty store.
    pub fn new() -> ChunkStore {
        ChunkStore::default()
    }

    #[inline]
    fn get(&self, id: u32) -> &Chunk {
        self.chunks[id as usize]
            .as_deref()
            .expect("a chunk in use is never swept")
    }

    /// Takes the chunks `values` owns, so that children can share them.
    pub fn adopt(&mut self, values: &mut PoseValues) {
        for r in &mut values.chunks {
            if let ChunkRef::Own(_) = r {
                let ChunkRef::Own(chunk) = std::mem::replace(r, ChunkRef::Stored(0)) else {
                    unreachable!()
                };
                let id = match self.free.pop() {
                    Some(id) => {
                        self.chunks[id as usize] = Some(chunk);
                        id
                    }
                    None => {
                        self.chunks.push(Some(chunk));
                        (self.chunks.len() - 1) as u32
                    }
                };
                *r = ChunkRef::Stored(id);
            }
        }
    }

    /// Drops every chunk that none of `live` uses.
    pub fn sweep<'v>(&mut self, live: impl IntoIterator<Item = &'v PoseValues>) {
        let mut used = vec![false; self.chunks.len()];
        for v in live {
            for r in &v.chunks {
                if let ChunkRef::Stored(id) = r {
                    used[*id as usize] = true;
                }
            }
        }
        let spare = self.spare.get_mut().expect("no thread panicked holding it");
        for (id, used) in used.into_iter().enumerate() {
            if !used {
                if let Some(chunk) = self.chunks[id].take() {
                    spare.push(chunk);
                    self.free.push(id as u32);
                }
            }
        }
    }

    /// A copy of `chunk`, in a swept block if there is one. Each thread takes the store's
    /// swept blocks [`SPARE_BATCH`] at a time, so that the lock is taken once for that many
    /// copies.
    fn copy_of(&self, chunk: &Chunk) -> Box<Chunk> {
        SPARE.with_borrow_mut(|mine| {
            if mine.is_empty() {
                let mut spare = self.spare.lock().expect("no thread panicked holding it");
                let from = spare.len().saturating_sub(SPARE_BATCH);
                mine.extend(spare.drain(from..));
            }
            match mine.pop() {
                Some(mut block) => {
                    *block = *chunk;
                    block
                }
                None => Box::new(*chunk),
            }
        })
    }

    /// Chunks held.
    pub fn len(&self) -> usize {
        self.chunks.len() - self.free.len()
    }

    /// Whether it holds no chunk.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Swept blocks a thread takes from a [`ChunkStore`] at once.
const SPARE_BATCH: usize = 16;

thread_local! {
    /// The swept blocks this thread took and has not yet copied into.
    static SPARE: std::cell::RefCell<Vec<Box<Chunk>>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// The slots of all positions of one chromosome, in chunks that children share, and their
/// utility.
#[derive(Clone, Debug, PartialEq)]
pub struct PoseValues {
    len: usize,
    chunks: Vec<ChunkRef>,
    utility: f64,
}

/// Σ vᵢ in eight interleaved partial sums (lane j takes i ≡ j mod 8), added in a fixed
/// order: the same bits for the same values, and eight times fewer dependent additions than
/// one running sum.
pub fn lane_sum(slots: &[Slot]) -> f64 {
    let mut lanes = [0.0f64; 8];
    let (s8, s_rest) = slots.as_chunks::<8>();
    for s in s8 {
        for j in 0..8 {
            lanes[j] += s[j].value;
        }
    }
    for (j, s) in s_rest.iter().enumerate() {
        lanes[j] += s.value;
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
    /// The slots `slots`, in chunks of its own.
    pub fn new(slots: &[Slot]) -> PoseValues {
        let len = slots.len();
        let chunks: Vec<Box<Chunk>> = (0..len.div_ceil(CHUNK))
            .map(|c| {
                let r = chunk_range(c, len);
                let mut chunk = Box::new(Chunk {
                    slots: [Slot::default(); CHUNK],
                    sum: lane_sum(&slots[r.clone()]),
                });
                chunk.slots[..r.len()].copy_from_slice(&slots[r]);
                chunk
            })
            .collect();
        PoseValues {
            len,
            utility: chunks.iter().map(|c| c.sum).sum(),
            chunks: chunks.into_iter().map(ChunkRef::Own).collect(),
        }
    }

    /// Positions.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether there are no positions.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Chunk `c`, from `store` if it is shared.
    #[inline]
    fn chunk<'s>(&'s self, store: &'s ChunkStore, c: usize) -> &'s Chunk {
        match &self.chunks[c] {
            ChunkRef::Stored(id) => store.get(*id),
            ChunkRef::Own(chunk) => chunk,
        }
    }

    /// The slot of position `i`.
    #[inline]
    pub fn slot(&self, store: &ChunkStore, i: usize) -> Slot {
        self.chunk(store, i / CHUNK).slots[i % CHUNK]
    }

    /// Every slot, in position order.
    pub fn slots<'s>(&'s self, store: &'s ChunkStore) -> impl Iterator<Item = Slot> + 's {
        (0..self.len).map(move |i| self.slot(store, i))
    }

    /// U = Σ_c S_c, in chunk order.
    pub fn utility(&self) -> f64 {
        self.utility
    }

    /// A copy of `a`, to be changed with [`ChildValues::set_value`] and
    /// [`ChildValues::set_key`]. `a`'s chunks are in `store`.
    pub fn copied<'p>(store: &'p ChunkStore, a: &'p PoseValues) -> ChildValues<'p> {
        PoseValues::crossed(store, a, a, 0)
    }

    /// Positions `..k` from `a` and `k..` from `b` (of equal length, their chunks in `store`),
    /// to be changed with [`ChildValues::set_value`] and [`ChildValues::set_key`].
    pub fn crossed<'p>(
        store: &'p ChunkStore,
        a: &'p PoseValues,
        b: &'p PoseValues,
        k: usize,
    ) -> ChildValues<'p> {
        assert_eq!(a.len, b.len);
        let split = k / CHUNK;
        let n_chunks = a.chunks.len();
        let mut child = ChildValues {
            store,
            a,
            b,
            split,
            parents: (0..n_chunks)
                .map(|c| if c < split { a } else { b }.chunk(store, c))
                .collect(),
            own: (0..n_chunks).map(|_| None).collect(),
            dirty: vec![false; n_chunks],
        };
        if !k.is_multiple_of(CHUNK) {
            // The chunk the cut falls in: A's slots before it, B's from it on.
            let mut chunk = store.copy_of(b.chunk(store, split));
            let at = k % CHUNK;
            chunk.slots[..at].copy_from_slice(&a.chunk(store, split).slots[..at]);
            child.own[split] = Some(chunk);
            child.dirty[split] = true;
        }
        child
    }
}

/// A child's slots while it is scored: its parents' chunks, and copies of those it changed.
#[derive(Debug)]
pub struct ChildValues<'p> {
    store: &'p ChunkStore,
    a: &'p PoseValues,
    b: &'p PoseValues,
    /// Chunks before `split` come from `a`, the others from `b`.
    split: usize,
    /// The parents' chunk of each chunk.
    parents: Vec<&'p Chunk>,
    own: Vec<Option<Box<Chunk>>>,
    /// Chunks whose values changed (their sums are computed again).
    dirty: Vec<bool>,
}

impl ChildValues<'_> {
    /// The parents' chunk `c`.
    #[inline]
    fn parent_chunk(&self, c: usize) -> &Chunk {
        self.parents[c]
    }

    /// The slot of position `i`.
    #[inline]
    pub fn slot(&self, i: usize) -> Slot {
        let c = i / CHUNK;
        match &self.own[c] {
            Some(chunk) => chunk.slots[i % CHUNK],
            None => self.parent_chunk(c).slots[i % CHUNK],
        }
    }

    /// The slot of position `i`, for writing: its chunk is copied first if it is a parent's.
    #[inline]
    fn slot_mut(&mut self, i: usize) -> &mut Slot {
        let c = i / CHUNK;
        if self.own[c].is_none() {
            let copy = self.store.copy_of(self.parent_chunk(c));
            self.own[c] = Some(copy);
        }
        &mut self.own[c].as_mut().expect("just copied").slots[i % CHUNK]
    }

    /// Sets the value of position `i` to `v` (its chunk is summed again only if `v` differs
    /// in its bits).
    #[inline]
    pub fn set_value(&mut self, i: usize, v: f64) {
        if self.slot(i).value.to_bits() != v.to_bits() {
            self.slot_mut(i).value = v;
            self.dirty[i / CHUNK] = true;
        }
    }

    /// Sets the key of position `i`.
    #[inline]
    pub fn set_key(&mut self, i: usize, key: LocalKey) {
        if self.slot(i).key != key {
            self.slot_mut(i).key = key;
        }
    }

    /// Adds `delta` (wrapping) to the key of position `i`.
    #[inline]
    pub fn add_to_key(&mut self, i: usize, delta: LocalKey) {
        let s = self.slot_mut(i);
        s.key = s.key.wrapping_add(delta);
    }

    /// The slots, with the sums of changed chunks recomputed; the chunks it copied are its
    /// own until a [`ChunkStore`] adopts them.
    pub fn finish(self) -> PoseValues {
        let len = self.a.len;
        let mut chunks = Vec::with_capacity(self.own.len());
        // U = Σ_c S_c in chunk order.
        let mut utility = 0.0;
        for (c, own) in self.own.into_iter().enumerate() {
            let parent = if c < self.split { self.a } else { self.b };
            match own {
                Some(mut chunk) => {
                    if self.dirty[c] {
                        let r = chunk_range(c, len);
                        chunk.sum = lane_sum(&chunk.slots[..r.len()]);
                    }
                    utility += chunk.sum;
                    chunks.push(ChunkRef::Own(chunk));
                }
                None => {
                    utility += self.parents[c].sum;
                    chunks.push(parent.chunks[c].clone());
                }
            }
        }
        PoseValues {
            len,
            chunks,
            utility,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pseudo(n: usize, seed: u64) -> Vec<Slot> {
        let mut s = seed;
        (0..n)
            .map(|_| {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                Slot {
                    key: s >> 7,
                    value: (s >> 11) as f64 / (1u64 << 53) as f64,
                }
            })
            .collect()
    }

    #[test]
    fn a_child_equals_its_values_built_afresh() {
        // Crossed at every kind of cut (chunk edge, inside a chunk, the ends) and then
        // changed: the same slots and the same utility bits as the slots built from scratch,
        // and the chunks it did not change shared with its parents through the store.
        let n = 3 * CHUNK + 77;
        let (sa, sb) = (pseudo(n, 2), pseudo(n, 3));
        let mut store = ChunkStore::new();
        let (mut a, mut b) = (PoseValues::new(&sa), PoseValues::new(&sb));
        store.adopt(&mut a);
        store.adopt(&mut b);
        assert_eq!(store.len(), 8);
        let mut children = Vec::new();
        for k in [0, 1, CHUNK, CHUNK + 5, 2 * CHUNK - 1, n - 1, n] {
            let mut child = PoseValues::crossed(&store, &a, &b, k);
            let mut expected: Vec<Slot> = sa[..k].iter().chain(&sb[k..]).copied().collect();
            for (j, i) in [3, CHUNK + 1, n - 1].into_iter().enumerate() {
                child.set_value(i, j as f64 * 0.25);
                expected[i].value = j as f64 * 0.25;
            }
            child.set_key(CHUNK + 2, 42);
            expected[CHUNK + 2].key = 42;
            child.add_to_key(CHUNK + 2, u64::MAX); // − 1, wrapping
            expected[CHUNK + 2].key = 41;
            child.set_value(10, expected[10].value); // the same bits
            let child = child.finish();
            assert_eq!(child.slots(&store).collect::<Vec<_>>(), expected, "cut {k}");
            let fresh = PoseValues::new(&expected);
            assert_eq!(
                child.utility().to_bits(),
                fresh.utility().to_bits(),
                "cut {k}"
            );
            let direct: f64 = expected.iter().map(|s| s.value).sum();
            assert!((child.utility() - direct).abs() < 1e-12 * direct);
            // Chunk 2 (positions 512 … 767) is unchanged: shared with the parent it came from.
            let parent = if k <= 2 * CHUNK { &b } else { &a };
            assert_eq!(child.chunks[2], parent.chunks[2], "cut {k}");
            assert!(matches!(child.chunks[2], ChunkRef::Stored(_)));
            children.push((child, expected));
        }
        // Adopted children keep their slots; sweeping with only them alive drops the parents'
        // chunks they do not use, and reuses the ids.
        for (child, _) in &mut children {
            store.adopt(child);
        }
        store.sweep(children.iter().map(|(c, _)| c));
        for (child, expected) in &children {
            assert_eq!(&child.slots(&store).collect::<Vec<_>>(), expected);
        }
        let held = store.len();
        store.sweep(children[..1].iter().map(|(c, _)| c));
        assert!(store.len() < held);
        assert_eq!(
            children[0].0.slots(&store).collect::<Vec<_>>(),
            children[0].1
        );
    }
}
