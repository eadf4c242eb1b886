//! The state table for markings that fit one word: eight bytes a slot.
//!
//! A one-word marking holds `K` bits of counts and one guard bit per
//! field, and stored markings have every guard clear. Squeezing the guards
//! out gives a `K`-bit code, which goes through a bijection of `H`-bit
//! words, `H` being `K` rounded up to whole bytes, to make its hash. The
//! slot a probe starts at is given by the low `b` bits of the hash (the
//! table has 2^b slots), so a slot need only keep the other `H − b` bits,
//! the *remainder*, to tell markings apart: this is quotienting, as in
//! Cleary's compact hash tables (1984). A slot keeps the remainder where it
//! sits in the hash, bits `b..H`; the state number in the low `b` bits,
//! which the slot's position makes free; and in the `64 − H` bits above
//! the hash (above the index, in a table of more than 2^H slots), how far
//! the marking sits past its home slot. So a probe compares a slot with
//! the hash under one mask, and reads the state number with another. With
//! `H ≤ 56` the displacement has at least eight bits, and one that would
//! not fit (a run of 255 slots, at load ½) makes the table grow.
//!
//! Compared with sixteen-byte slots that hold the whole marking and a
//! 32-bit state number, this halves the table, the largest structure
//! exploration builds after the edges: fewer pages to fault in, more slots
//! per cache line, and growing needs neither the markings nor their hashes,
//! since a slot's position, displacement and remainder give the hash back.
//!
//! The hash is Fibonacci hashing, then a byte swap and two xor-shifts: it
//! is linear but for those last steps. Codes are linear in the fields:
//! when a firing changes no field past its width, the successor's code is
//! the code plus a per-transition constant, and so is the linear part of
//! its hash. The hot loop squeezes out guards and multiplies once per
//! expanded state; a successor's hash costs an addition, a byte swap and
//! two xor-shifts.

use super::store::Layout;

/// An empty slot. No stored slot equals it: displacements stop one short
/// of all ones.
const FREE: u64 = u64::MAX;

/// Fewest displacement bits worth the compact table.
const MIN_DISPLACEMENT_BITS: u32 = 8;

/// How one-word markings of a layout become codes and hashes.
#[derive(Debug, Clone)]
pub(super) struct Coding {
    /// Per field: `(shift in the marking, mask of its width, shift in the code)`.
    fields: Vec<(u32, u64, u32)>,
    /// Bits of a hash, `H`: the bits of a code, `K`, rounded up to whole
    /// bytes.
    hash_bits: u32,
    /// An odd multiplier, shifted left by `64 − H`.
    multiplier: u64,
    /// `2^H − 1`.
    hash_mask: u64,
    /// Whether [`Self::hash_from`] mixes strongly.
    strong: bool,
    /// Every field's bits in the marking, when the processor can gather
    /// them with one fast instruction ([`fast_bit_gather`]).
    gather: Option<u64>,
}

/// The odd multipliers of the strong hash (MurmurHash3's).
const MIX: u64 = 0xFF51_AFD7_ED55_8CCD;
const MIX2: u64 = 0xC4CE_B9FE_1A85_EC53;

/// The inverse of an odd number modulo 2^64, by Newton's iteration
/// (each step doubles the correct low bits, from 3 to 96).
const fn inverse(a: u64) -> u64 {
    let mut x = a;
    let mut i = 0;
    while i < 5 {
        x = x.wrapping_mul(2u64.wrapping_sub(a.wrapping_mul(x)));
        i += 1;
    }
    x
}

/// Fewest markings whose mean displacement says something about the hash.
const CLUSTER_SAMPLE: usize = 1024;

/// True when `stored` markings in `slots` slots, `displaced` slots past
/// home in all, sit more than four times as far as random hashing would
/// leave them at this load (α/(2(1 − α)) on average for linear probing):
/// the fast hash is clustering them.
fn clustered(stored: usize, displaced: u64, slots: usize) -> bool {
    if stored < CLUSTER_SAMPLE {
        return false;
    }
    let load = stored as f64 / slots as f64;
    let random = load / (2.0 * (1.0 - load));
    displaced as f64 / stored as f64 > 4.0 * random + 0.1
}

/// 2^64 / φ, rounded to an odd number: Fibonacci hashing's multiplier,
/// whose products spread consecutive codes furthest apart in their high
/// bits.
const FIBONACCI: u64 = 0x9E37_79B9_7F4A_7C15;

impl Coding {
    /// The coding of `layout`, if its markings fit one word and their
    /// hashes leave room for eight displacement bits.
    pub(super) fn new(layout: &Layout) -> Option<Self> {
        if layout.words != 1 {
            return None;
        }
        let mut fields = Vec::with_capacity(layout.width.len());
        let mut bits = 0u32;
        for (&shift, &width) in layout.shift.iter().zip(&layout.width) {
            fields.push((shift, (1u64 << width) - 1, bits));
            bits += width;
        }
        let hash_bits = bits.next_multiple_of(8);
        if hash_bits + MIN_DISPLACEMENT_BITS > 64 || bits == 0 {
            return None;
        }
        let gather = fast_bit_gather().then(|| {
            fields
                .iter()
                .fold(0u64, |m, &(from, mask, _)| m | mask << from)
        });
        Some(Self {
            hash_bits,
            multiplier: FIBONACCI << (64 - hash_bits),
            hash_mask: (1u64 << hash_bits) - 1,
            strong: false,
            fields,
            gather,
        })
    }

    /// The code of a stored marking: its fields side by side, without
    /// guards. Fields lie in the marking in the order they lie in the code,
    /// so gathering the bits under their masks, low to high, is the same.
    #[inline]
    pub(super) fn code(&self, key: u64) -> u64 {
        match self.gather {
            // SAFETY: `gather` is set only where `fast_bit_gather` found BMI2.
            #[cfg(target_arch = "x86_64")]
            Some(mask) => unsafe { gather_bits(key, mask) },
            _ => self.spread_code(key),
        }
    }

    /// [`Self::code`], a field at a time.
    #[inline]
    fn spread_code(&self, key: u64) -> u64 {
        self.fields
            .iter()
            .fold(0, |c, &(from, mask, to)| c | ((key >> from) & mask) << to)
    }

    /// The linear part of a code's hash: the code times an odd number
    /// modulo 2^H, held in the top `H` bits of a word. Linear, so that a
    /// firing adds a constant to it ([`Self::delta`]).
    #[inline(always)]
    pub(super) fn linear(&self, code: u64) -> u64 {
        code.wrapping_mul(self.multiplier)
    }

    /// What firing adds to the linear part of a marking's hash, from the
    /// transition's net change per place: wrapping, so that falls are
    /// added as their complement.
    pub(super) fn delta(&self, change: &[i64]) -> u64 {
        let code_delta = change
            .iter()
            .zip(&self.fields)
            .fold(0u64, |c, (&d, &(_, _, to))| {
                c.wrapping_add((d as u64).wrapping_shl(to))
            });
        self.linear(code_delta)
    }

    /// The hash with linear part `linear`.
    ///
    /// Fast, as tables start: its bytes reversed, which moves the
    /// product's top `H` bits, the ones every bit of the code reaches, to
    /// the bottom `H`, where slots are chosen; then an xor-shift by `H/2`.
    /// Each step is a bijection of `H`-bit words, as quotienting needs.
    /// Without the xor-shift, Kanban N=3's markings at load 0.45 sit 0.58
    /// slots past home on average where random hashing would leave them
    /// 0.41; with it, 0.41, at no cost in exploration rate.
    ///
    /// Strong, once a table has grown badly loaded ([`CompactTable::grown`]):
    /// two rounds of xor-shift and multiply within the `H` bits, which
    /// spread any set of codes like random hashing, for about ten percent
    /// of the exploration rate. The fast hash's top byte is the product's
    /// bottom byte, and a product's low bits see only the code's low bits:
    /// markings that differ only in their last fields (a chain of
    /// vanishing markings counting up one place) agree there, and a table
    /// whose index reaches that byte put them all in a sixteenth of its
    /// homes, with probes quadratically long.
    #[inline(always)]
    pub(super) fn hash_from(&self, linear: u64) -> u64 {
        if self.strong {
            self.hash_strong(linear)
        } else {
            self.hash_fast(linear)
        }
    }

    /// [`Self::hash_from`] when the hash is known to be `STRONG` or not,
    /// for the hot loop, which is compiled once for each.
    #[inline(always)]
    pub(super) fn hash_as<const STRONG: bool>(&self, linear: u64) -> u64 {
        if STRONG {
            self.hash_strong(linear)
        } else {
            self.hash_fast(linear)
        }
    }

    /// The fast hash of [`Self::hash_from`].
    #[inline(always)]
    fn hash_fast(&self, linear: u64) -> u64 {
        let h = linear.swap_bytes();
        h ^ (h >> (self.hash_bits / 2))
    }

    /// The strong hash of [`Self::hash_from`].
    #[inline(always)]
    fn hash_strong(&self, linear: u64) -> u64 {
        self.strong_hash(linear >> (64 - self.hash_bits))
    }

    /// The strong hash of the product `p` (in the low `H` bits).
    #[inline]
    fn strong_hash(&self, mut h: u64) -> u64 {
        let half = self.hash_bits / 2;
        h ^= h >> half;
        h = h.wrapping_mul(MIX) & self.hash_mask;
        h ^= h >> half;
        h = h.wrapping_mul(MIX2) & self.hash_mask;
        h ^ (h >> half)
    }

    /// The code whose hash is `hash`.
    fn unhash(&self, hash: u64) -> u64 {
        let half = self.hash_bits / 2;
        // An xor-shift by half of `H` bits is its own inverse.
        let unshift = |h: u64| h ^ (h >> half);
        let product = if self.strong {
            let h = unshift(hash);
            let h = h.wrapping_mul(inverse(MIX2)) & self.hash_mask;
            let h = unshift(h);
            let h = h.wrapping_mul(inverse(MIX)) & self.hash_mask;
            unshift(h)
        } else {
            unshift(hash).swap_bytes() >> (64 - self.hash_bits)
        };
        product.wrapping_mul(inverse(FIBONACCI)) & self.hash_mask
    }

    /// This coding with the strong hash.
    fn strengthened(&self) -> Self {
        Self {
            strong: true,
            ..self.clone()
        }
    }

    /// Whether the hash is the strong one.
    pub(super) fn is_strong(&self) -> bool {
        self.strong
    }

    /// The hash of a code: a bijection of `H`-bit words.
    #[inline(always)]
    pub(super) fn hash(&self, code: u64) -> u64 {
        self.hash_from(self.linear(code))
    }
}

/// True when the processor gathers masked bits (BMI2's `pext`) in a few
/// cycles: every x86-64 processor with BMI2 but those of AMD's design
/// before Zen 3, which take up to hundreds of cycles, data-dependent, and
/// would lose to gathering a field at a time. On Kanban N=4 and N=5,
/// gathering instead of a shift and a mask per field explores 3 to 4%
/// faster (best of 6 alternating in-process runs). Asked once: CPUID
/// traps to the hypervisor on a VM.
fn fast_bit_gather() -> bool {
    static FAST: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *FAST.get_or_init(ask_fast_bit_gather)
}

fn ask_fast_bit_gather() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::__cpuid;
        if !std::arch::is_x86_feature_detected!("bmi2") {
            return false;
        }
        // SAFETY: CPUID is available on every x86-64 processor. (Rust
        // 1.87 made the intrinsic safe; the block is for older compilers.)
        #[allow(unused_unsafe)]
        let (vendor, signature) = unsafe { (__cpuid(0), __cpuid(1).eax) };
        let vendor = (vendor.ebx, vendor.edx, vendor.ecx);
        // "AuthenticAMD", and Hygon's "HygonGenuine", whose Dhyana is Zen.
        let amd = vendor == (0x6874_7541, 0x6974_6E65, 0x444D_4163)
            || vendor == (0x6F67_7948, 0x6E65_476E, 0x656E_6975);
        // Family 0xF plus the extended family: 0x17 is Zen to Zen 2, 0x18
        // Hygon's, 0x19 Zen 3.
        let family = ((signature >> 8) & 0xF) + ((signature >> 20) & 0xFF);
        !(amd && family < 0x19)
    }
    #[cfg(not(target_arch = "x86_64"))]
    false
}

/// The bits of `key` under `mask`, packed low to high.
///
/// # Safety
///
/// The processor must have BMI2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "bmi2")]
unsafe fn gather_bits(key: u64, mask: u64) -> u64 {
    std::arch::x86_64::_pext_u64(key, mask)
}

/// Where a marking the table lacks would go: the slot, and the slot's
/// contents but for the state number.
#[derive(Debug, Clone, Copy)]
pub(super) struct Vacancy {
    slot: usize,
    entry: u64,
}

/// What a probe found.
#[derive(Debug, Clone, Copy)]
pub(super) enum Probe {
    /// The marking is state `id`.
    Found(u32),
    /// The marking is new, and would go here.
    Vacant(Vacancy),
    /// The marking is new, but its run is too long to record its
    /// displacement: the table must grow first.
    Full,
}

/// Open-addressing set of one-word markings, eight bytes a slot.
#[derive(Debug)]
pub(super) struct CompactTable {
    slots: Vec<u64>,
    /// `2^b − 1`: the slot index of a hash, and the state number of a slot.
    mask: usize,
    coding: Coding,
    /// Where the displacement starts: `max(K, b)`.
    displacement_shift: u32,
    /// A displacement of one.
    step: u64,
    /// The longest displacement a slot records, at its place.
    last: u64,
    /// The most states the table holds before it must grow.
    holds: usize,
    /// Markings stored, and how far past home they sit in all: kept as
    /// they are inserted, so that growing knows whether the hash clusters
    /// them without a pass over the table.
    stored: usize,
    displaced: u64,
}

impl CompactTable {
    /// A table of `cap` slots (a power of two, at least 1024) for markings
    /// coded by `coding`, or `None` when its slots would have too few bits
    /// for the displacement.
    pub(super) fn new(coding: Coding, cap: usize) -> Option<Self> {
        let cap = cap.max(1024);
        let displacement_shift = coding.hash_bits.max(cap.trailing_zeros());
        if displacement_shift + MIN_DISPLACEMENT_BITS > 64 {
            return None;
        }
        let step = 1u64 << displacement_shift;
        Some(Self {
            slots: super::table::empty_slots(cap, FREE),
            mask: cap - 1,
            coding,
            displacement_shift,
            step,
            // All ones but the lowest displacement bit: one short of FREE.
            last: (u64::MAX << displacement_shift).wrapping_sub(step),
            holds: super::table::table_holds(cap),
            stored: 0,
            displaced: 0,
        })
    }

    pub(super) fn coding(&self) -> &Coding {
        &self.coding
    }

    pub(super) fn capacity(&self) -> usize {
        self.slots.len()
    }

    pub(super) fn bytes(&self) -> usize {
        self.slots.len() * std::mem::size_of::<u64>()
    }

    /// Asks the CPU to start loading the slot where a probe for `hash` begins.
    #[inline(always)]
    pub(super) fn prefetch(&self, hash: u64) {
        super::table::prefetch(self.slots.as_ptr().wrapping_add(hash as usize & self.mask));
    }

    /// Looks up the marking whose hash is `hash`.
    #[inline(always)]
    pub(super) fn probe(&self, hash: u64) -> Probe {
        let mask = self.mask as u64;
        let mut i = hash & mask;
        // The slot the marking would fill at displacement 0, but for the
        // state number; each step on adds one to the displacement.
        let mut entry = hash & !mask;
        loop {
            let s = self.slots[i as usize];
            if s == FREE {
                return Probe::Vacant(Vacancy {
                    slot: i as usize,
                    entry,
                });
            }
            if s & !mask == entry {
                return Probe::Found((s & mask) as u32);
            }
            if entry >= self.last {
                return Probe::Full;
            }
            entry += self.step;
            i = (i + 1) & mask;
        }
    }

    /// Records state `id` where [`Self::probe`] found room.
    #[inline(always)]
    pub(super) fn insert(&mut self, at: Vacancy, id: u32) {
        self.slots[at.slot] = at.entry | u64::from(id);
        self.stored += 1;
        self.displaced += at.entry >> self.displacement_shift;
    }

    /// True when `states` states are more than the table holds
    /// ([`super::table::table_holds`]).
    #[inline(always)]
    pub(super) fn needs_room(&self, states: usize) -> bool {
        states > self.holds
    }

    /// The hash of the marking in slot `i`, from where it sits, how far
    /// that is from its home, and its remainder.
    fn hash_at(&self, i: usize, s: u64) -> u64 {
        let mask = self.mask as u64;
        let home = (i as u64).wrapping_sub(s >> self.displacement_shift) & mask;
        (s & (self.step - 1) & !mask) | home
    }

    /// A table of at least `cap` slots with the same markings: bigger
    /// still if some run is too long for the displacement bits. If the
    /// markings sit badly far from home ([`clustered`]), or a run
    /// outgrew the displacement bits, the new table hashes them with the
    /// strong hash ([`Coding::hash_from`]): so its coding may differ from
    /// this one's, and hashes computed before growing must be computed
    /// again when it does.
    pub(super) fn grown(&self, cap: usize) -> Self {
        let mut coding = self.coding.clone();
        let mut cap = cap;
        let mut full = false;
        if !coding.strong && clustered(self.stored, self.displaced, self.slots.len()) {
            coding = coding.strengthened();
        }
        'size: loop {
            let Some(mut bigger) = Self::new(coding.clone(), cap) else {
                unreachable!("tables of up to 2^56 slots leave eight displacement bits");
            };
            let rehash = coding.strong != self.coding.strong;
            // Slot order is home order, but for wrapped runs: the writes
            // sweep the new table instead of landing at random.
            for (i, &s) in self.slots.iter().enumerate() {
                if s == FREE {
                    continue;
                }
                let id = (s & self.mask as u64) as u32;
                let mut hash = self.hash_at(i, s);
                if rehash {
                    hash = coding.hash(self.coding.unhash(hash));
                }
                match bigger.probe(hash) {
                    Probe::Vacant(at) => bigger.insert(at, id),
                    Probe::Full => {
                        if !coding.strong && full {
                            coding = coding.strengthened();
                        } else {
                            cap *= 2;
                        }
                        full = true;
                        continue 'size;
                    }
                    Probe::Found(_) => unreachable!("stored markings are distinct"),
                }
            }
            // This table's clustering was weighed before the rebuild;
            // the new one's is known now.
            if !coding.strong && clustered(bigger.stored, bigger.displaced, bigger.slots.len()) {
                coding = coding.strengthened();
                continue 'size;
            }
            return bigger;
        }
    }

    /// Mean displacement of the stored markings: how many slots past the
    /// first a successful probe reads.
    #[cfg(test)]
    pub(super) fn mean_displacement(&self) -> f64 {
        let (sum, n) = self
            .slots
            .iter()
            .filter(|&&s| s != FREE)
            .fold((0u64, 0u64), |(sum, n), &s| {
                (sum + (s >> self.displacement_shift), n + 1)
            });
        sum as f64 / n.max(1) as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn coding(widths: Vec<u32>) -> Coding {
        Coding::new(&Layout::new(widths)).unwrap()
    }

    #[test]
    fn the_code_hash_is_a_bijection_of_whole_byte_words() {
        let c = coding(vec![3, 4, 5, 4]);
        assert_eq!(c.hash_bits, 16);
        let mut seen = vec![false; 1 << 16];
        for code in 0..1u64 << 16 {
            let h = c.hash(code);
            assert!(h < 1 << 16);
            assert!(!seen[h as usize], "two codes hash to {h}");
            seen[h as usize] = true;
        }
        // Twelve bits of code round up to two bytes of hash.
        let c = coding(vec![3, 4, 5]);
        assert_eq!(c.hash_bits, 16);
        assert!((0..1u64 << 12).all(|code| c.hash(code) < 1 << 16));
    }

    #[test]
    fn gathered_and_spread_codes_agree() {
        let layout = Layout::new(vec![3, 0, 5, 1, 7]);
        let c = Coding::new(&layout).unwrap();
        for m in [
            [0, 0, 0, 0, 0],
            [7, 0, 31, 1, 127],
            [5, 0, 17, 0, 64],
            [1, 0, 2, 1, 3],
        ] {
            let mut k = [0u64];
            layout.encode(&m, &mut k);
            assert_eq!(c.code(k[0]), c.spread_code(k[0]), "{m:?}");
            let expected =
                m[0] as u64 | (m[2] as u64) << 3 | (m[3] as u64) << 8 | (m[4] as u64) << 9;
            assert_eq!(c.spread_code(k[0]), expected, "{m:?}");
        }
    }

    #[test]
    fn a_firing_adds_a_constant_to_the_linear_part_of_the_hash() {
        let layout = Layout::new(vec![3, 2, 4]);
        let c = Coding::new(&layout).unwrap();
        let key = |m: [u32; 3]| {
            let mut k = [0u64];
            layout.encode(&m, &mut k);
            k[0]
        };
        let delta = c.delta(&[-2, 1, 5]);
        for (before, after) in [([2, 0, 0], [0, 1, 5]), ([7, 2, 10], [5, 3, 15])] {
            let linear = c.linear(c.code(key(before))).wrapping_add(delta);
            assert_eq!(c.hash_from(linear), c.hash(c.code(key(after))));
        }
    }

    #[test]
    fn layouts_too_dense_for_displacement_bits_get_no_compact_coding() {
        // 57 bits of counts round up to 64 bits of hash, leaving none for
        // the displacement; 56 leave eight.
        assert!(Coding::new(&Layout::new(vec![28, 29])).is_none());
        assert!(Coding::new(&Layout::new(vec![28, 28])).is_some());
        assert!(Coding::new(&Layout::new(vec![20, 20, 20])).is_none());
    }

    #[test]
    fn the_counts_kept_at_insertion_match_the_slots_after_growth() {
        // Growth weighs clustering on the counts kept as markings are
        // inserted, not on a pass over the slots: they must agree, through
        // growths that keep the fast hash and one that switches to the
        // strong one.
        let recount = |t: &CompactTable| {
            t.slots
                .iter()
                .filter(|&&s| s != FREE)
                .fold((0usize, 0u64), |(n, d), &s| {
                    (n + 1, d + (s >> t.displacement_shift))
                })
        };
        for (widths, step, strong) in [
            (vec![7; 6], 7919u64, false),
            (vec![2, 1, 1, 20], 1 << 4, true),
        ] {
            let c = coding(widths.clone());
            let mut t = CompactTable::new(c, 1024).unwrap();
            for k in 0..100_000u64 {
                loop {
                    if t.needs_room(k as usize + 1) {
                        t = t.grown(super::super::grown_capacity(t.capacity(), k as usize + 1));
                        assert_eq!((t.stored, t.displaced), recount(&t), "{widths:?}");
                    }
                    match t.probe(t.coding().hash(k * step % (1 << 24))) {
                        Probe::Vacant(at) => break t.insert(at, k as u32),
                        Probe::Full => t = t.grown(t.capacity() * 2),
                        Probe::Found(_) => panic!("{widths:?}: {k} found twice"),
                    }
                }
            }
            assert_eq!((t.stored, t.displaced), recount(&t), "{widths:?}");
            assert_eq!(t.stored, 100_000);
            assert_eq!(t.coding().is_strong(), strong, "{widths:?}");
        }
    }

    #[test]
    fn every_marking_is_found_again_after_the_table_grows() {
        let c = coding(vec![7; 6]);
        let mut t = CompactTable::new(c.clone(), 1024).unwrap();
        let codes: Vec<u64> = (0..5000u64).map(|i| i * 7919 % (1 << 42)).collect();
        for (id, &code) in codes.iter().enumerate() {
            if t.needs_room(id + 1) {
                t = t.grown(t.capacity() * 2);
            }
            match t.probe(c.hash(code)) {
                Probe::Vacant(at) => t.insert(at, id as u32),
                other => panic!("code {code} new but probe says {other:?}"),
            }
        }
        assert_eq!(t.capacity(), 32768);
        for (id, &code) in codes.iter().enumerate() {
            assert!(matches!(t.probe(c.hash(code)), Probe::Found(i) if i == id as u32));
        }
        assert!(matches!(t.probe(c.hash(1)), Probe::Vacant(_)));
    }

    #[test]
    fn markings_that_differ_only_in_their_last_field_spread_over_the_table() {
        // A chain of vanishing markings that counts up one place while the
        // others stay put: codes in steps of 2^s. Multiplying keeps those
        // s low zero bits at the bottom of the product, and the byte swap
        // brought the product's bottom byte into the slot index of a table
        // of more than 2^(H - 8) slots, so that a sixteenth of the homes
        // took every marking and probes ran quadratically long.
        for widths in [
            vec![2, 1, 1, 20],
            vec![3, 3, 18],
            vec![1, 1, 1, 1, 1, 1, 1, 1, 18],
            vec![9, 18],
            vec![12, 4, 20],
        ] {
            let c = coding(widths.clone());
            let s = widths[..widths.len() - 1].iter().sum::<u32>();
            for states in [1 << 16, 160_000, 1 << 14] {
                // Grown from a small table as exploration grows it.
                let mut t = CompactTable::new(c.clone(), 1024).unwrap();
                for k in 0..states as u64 {
                    loop {
                        if t.needs_room(k as usize + 1) {
                            t = t.grown(super::super::grown_capacity(t.capacity(), k as usize + 1));
                        }
                        match t.probe(t.coding().hash(k << s)) {
                            Probe::Vacant(at) => break t.insert(at, k as u32),
                            Probe::Full => t = t.grown(t.capacity() * 2),
                            Probe::Found(_) => panic!("{widths:?}: {k} found twice"),
                        }
                    }
                }
                // The next growth, due at the next marking, sees them
                // sitting far from home, and hashes strongly from then on.
                let t = t.grown(t.capacity());
                let d = t.mean_displacement();
                assert!(d < 1.0, "{widths:?}, {states}: mean displacement {d}");
                for k in (0..states as u64).step_by(97) {
                    assert!(
                        matches!(t.probe(t.coding().hash(k << s)), Probe::Found(i) if i == k as u32)
                    );
                }
            }
        }
    }

    #[test]
    fn both_hashes_are_bijections_that_unhash_gives_back() {
        for widths in [vec![3, 4, 5, 4], vec![2, 1, 1, 20], vec![7; 6]] {
            let c = coding(widths);
            for c in [c.clone(), c.strengthened()] {
                for code in (0..1u64 << c.hash_bits.min(20)).step_by(7) {
                    let h = c.hash(code);
                    assert!(h <= c.hash_mask);
                    assert_eq!(c.unhash(h), code, "strong: {}", c.strong);
                }
            }
        }
        let c = coding(vec![3, 4, 5, 4]).strengthened();
        let mut seen = vec![false; 1 << 16];
        for code in 0..1u64 << 16 {
            let h = c.hash(code) as usize;
            assert!(!seen[h], "two codes hash to {h}");
            seen[h] = true;
        }
    }

    #[test]
    fn a_run_longer_than_the_displacement_bits_asks_for_growth() {
        // 56 bits of counts leave exactly eight bits: runs up to 254.
        let c = coding(vec![18, 19, 19]);
        let mut t = CompactTable::new(c.clone(), 1024).unwrap();
        assert_eq!(t.displacement_shift, 56);
        // Hashes that all start at slot 0: 255 of them fill displacements
        // 0..=254, and the next cannot be recorded.
        let hashes: Vec<u64> = (0..256u64).map(|r| r << 10).collect();
        for (id, &h) in hashes.iter().take(255).enumerate() {
            match t.probe(h) {
                Probe::Vacant(at) => t.insert(at, id as u32),
                other => panic!("{other:?}"),
            }
        }
        assert!(matches!(t.probe(hashes[255]), Probe::Full));
        assert!(matches!(t.probe(hashes[254]), Probe::Found(254)));
        // Growing spreads them over two homes (hashed strongly if they
        // cluster); every one is still there.
        let g = t.grown(2048);
        for (id, &h) in hashes.iter().take(255).enumerate() {
            let h = g.coding().hash(c.unhash(h));
            assert!(matches!(g.probe(h), Probe::Found(i) if i == id as u32));
        }
    }
}
