//! Markings packed into bit fields, and the store that keeps them.
//!
//! A marking is stored as a few `u64` words. Each place gets a bit field
//! (its width chosen in [`super::sizing`]), with a guard bit just above
//! it that a stored marking always leaves clear. Packed this way, firing a
//! transition is whole-word arithmetic on the marking (a per-word delta),
//! an enabling test is a few whole-word subtractions ([`super::enabling`]),
//! and a successor that outgrew a field shows as a set guard bit, so the
//! hot loop never unpacks a marking. Kanban N=5 (16 places, at most 5
//! tokens each) fits one word per marking.
//!
//! The store is one flat array of words, markings one after another in
//! state order, which is also the breadth-first queue: there is no other
//! copy of a marking, and state `i` is found by multiplication.

/// Where each place's bit field lives.
///
/// Every field has a guard bit just above it, always zero in a stored
/// marking. Guards make whole-word arithmetic safe: setting every guard and
/// subtracting packed thresholds leaves a field's guard set exactly when
/// the field is at least its threshold, with no borrow into the next field;
/// and a successor whose field outgrew its width shows as a set guard.
#[derive(Debug, Clone)]
pub struct Layout {
    pub(super) word: Vec<u32>,
    pub(super) shift: Vec<u32>,
    pub(super) width: Vec<u32>,
    pub(super) words: usize,
    /// The guard bits of each word.
    pub(super) guards: Vec<u64>,
}

impl Layout {
    pub(super) fn new(widths: Vec<u32>) -> Self {
        let mut word = Vec::with_capacity(widths.len());
        let mut shift = Vec::with_capacity(widths.len());
        let mut guards = vec![0u64];
        let (mut w, mut s) = (0u32, 0u32);
        for &b in &widths {
            // The field and its guard.
            if s + b + 1 > 64 {
                w += 1;
                s = 0;
                guards.push(0);
            }
            word.push(w);
            shift.push(s);
            guards[w as usize] |= 1u64 << (s + b);
            s += b + 1;
        }
        let words = if widths.is_empty() { 1 } else { w as usize + 1 };
        guards.truncate(words);
        Self {
            word,
            shift,
            width: widths,
            words,
            guards,
        }
    }

    /// Words per marking.
    pub fn words(&self) -> usize {
        self.words
    }

    pub(super) fn max(&self, p: usize) -> u32 {
        if self.width[p] >= 32 {
            u32::MAX
        } else {
            (1u32 << self.width[p]) - 1
        }
    }

    pub(super) fn encode(&self, m: &[u32], out: &mut [u64]) {
        out.iter_mut().for_each(|w| *w = 0);
        for (p, &v) in m.iter().enumerate() {
            out[self.word[p] as usize] |= u64::from(v) << self.shift[p];
        }
    }

    /// How each place's field moves from this layout to `to`, for
    /// re-encoding markings without unpacking them.
    pub(super) fn moves_to(&self, to: &Layout) -> Vec<FieldMove> {
        (0..self.width.len())
            .map(|p| FieldMove {
                from_word: self.word[p] as usize,
                from_shift: self.shift[p],
                mask: (1u64 << self.width[p]) - 1,
                to_word: to.word[p] as usize,
                to_shift: to.shift[p],
            })
            .collect()
    }

    pub(super) fn decode(&self, key: &[u64], m: &mut [u32]) {
        for (p, v) in m.iter_mut().enumerate() {
            let mask = (1u64 << self.width[p]) - 1;
            *v = ((key[self.word[p] as usize] >> self.shift[p]) & mask) as u32;
        }
    }
}

/// Where one place's field goes when the layout widens: its bits
/// `(old[from_word] >> from_shift) & mask` land at `to_shift` of `to_word`.
#[derive(Debug, Clone, Copy)]
pub(super) struct FieldMove {
    pub(super) from_word: usize,
    pub(super) from_shift: u32,
    pub(super) mask: u64,
    pub(super) to_word: usize,
    pub(super) to_shift: u32,
}

/// Packed markings, one after another.
#[derive(Debug, Clone)]
pub struct MarkingStore {
    pub(super) layout: Layout,
    pub(super) places: usize,
    pub(super) words: Vec<u64>,
}

impl MarkingStore {
    pub(super) fn new(layout: Layout, places: usize) -> Self {
        Self {
            layout,
            places,
            words: Vec::new(),
        }
    }

    /// Number of markings stored.
    pub fn len(&self) -> usize {
        self.words.len() / self.layout.words
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.words.is_empty()
    }

    /// Number of places per marking.
    pub fn places(&self) -> usize {
        self.places
    }

    pub(super) fn key(&self, i: usize) -> &[u64] {
        let w = self.layout.words;
        &self.words[i * w..(i + 1) * w]
    }

    /// Writes marking `i` into `m` (one entry per place).
    pub fn decode_into(&self, i: usize, m: &mut [u32]) {
        self.layout.decode(self.key(i), m);
    }

    /// Marking `i` as a token vector.
    pub fn get(&self, i: usize) -> Vec<u32> {
        let mut m = vec![0; self.places];
        self.decode_into(i, &mut m);
        m
    }

    /// Bytes used by the packed markings.
    pub fn bytes(&self) -> usize {
        self.words.len() * 8
    }

    /// A store holding only the markings `keep`, in that order.
    pub fn select(&self, keep: impl Iterator<Item = usize>) -> Self {
        let mut out = Self::new(self.layout.clone(), self.places);
        for i in keep {
            out.words.extend_from_slice(self.key(i));
        }
        out.words.shrink_to_fit();
        out
    }
}

/// Hashes a packed marking. Table slots come from the low bits, so every
/// bit of every word must reach them: each word goes through MurmurHash3's
/// 64-bit finalizer, which mixes every input bit into every output bit.
/// (A weaker mix once left the top ten bits of a word out of the slot
/// index, and probes on Kanban ran five to seven slots long.)
#[inline]
pub(super) fn hash_key(key: &[u64]) -> u64 {
    let mut h = 0x9E37_79B9_7F4A_7C15u64;
    for &w in key {
        h = fmix64(h ^ w);
    }
    h
}

#[inline(always)]
pub(super) fn fmix64(mut h: u64) -> u64 {
    h ^= h >> 33;
    h = h.wrapping_mul(0xFF51_AFD7_ED55_8CCD);
    h ^= h >> 33;
    h = h.wrapping_mul(0xC4CE_B9FE_1A85_EC53);
    h ^ (h >> 33)
}
