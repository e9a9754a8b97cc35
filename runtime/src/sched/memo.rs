//! [`HashTable`], the table [`super::eval::RolloutMemo`] keeps its values in: 64-bit
//! state hashes to 64-bit values, with a prefetch of a key's slot ahead of its lookup.
//!
//! Written here rather than taken from hashbrown for one operation hashbrown does not
//! offer: telling the memory system which slot a lookup is about to read. A rollout
//! asks the memo once per step, almost always about a state it has not stored, and the
//! memo is far larger than the caches, so each question waited for main memory (about
//! a quarter of ql's training at 10 robots × 40 tasks). Now a rollout prefetches the
//! slot, computes the step's action meanwhile, and then asks; a filter of a few bits
//! per slot, small enough for the caches, answers most questions about absent keys
//! without reading the slots at all. The keys are already hashes (well mixed), so
//! they index the table directly.

/// An open-addressing table (linear probing, at most half full) from `u64` keys to
/// `u64` values, with its filter. The key 0 marks an empty slot; a key of 0 itself is
/// kept aside.
#[derive(Clone, Default)]
pub(crate) struct HashTable {
    /// Key and value side by side, so a probe reads one cache line.
    slots: Vec<(u64, u64)>,
    /// Four bits per slot, one set per key stored (by its low bits): a clear bit
    /// answers most questions about absent keys from a table small enough for the
    /// caches (an eighth of the slots' bytes), without reading the slots.
    bits: Vec<u64>,
    len: usize,
    zero: Option<u64>,
}

/// Slots of a table's first allocation.
const MIN_SLOTS: usize = 1 << 10;

impl HashTable {
    pub(crate) fn new() -> HashTable {
        HashTable::default()
    }

    pub(crate) fn len(&self) -> usize {
        self.len + usize::from(self.zero.is_some())
    }

    /// Empty the table, keeping room for `entries` without growing: its memory is
    /// reused when it is that size already (zeroed in place, no fresh pages to fault
    /// in), else allocated at once.
    pub(crate) fn clear_for(&mut self, entries: usize) {
        let n = (2 * entries).next_power_of_two().max(MIN_SLOTS);
        if self.slots.len() == n {
            self.slots.fill((0, 0));
            self.bits.fill(0);
        } else {
            self.slots = vec![(0, 0); n];
            huge_pages(&mut self.slots);
            self.bits = vec![0; n / 16];
        }
        self.len = 0;
        self.zero = None;
    }

    #[inline]
    fn home(&self, key: u64) -> usize {
        // The high bits: the low ones of a multiplicative hash mix less.
        (key >> (64 - self.slots.len().trailing_zeros())) as usize
    }

    /// Ask the memory system for `key`'s slot, ahead of [`HashTable::get`].
    #[inline]
    pub(crate) fn prefetch(&self, key: u64) {
        if self.slots.is_empty() {
            return;
        }
        prefetch_line((&self.bits[self.bit(key).0] as *const u64).cast());
        prefetch_line((&self.slots[self.home(key)] as *const (u64, u64)).cast());
    }

    /// `key`'s filter bit: its word and mask.
    #[inline]
    fn bit(&self, key: u64) -> (usize, u64) {
        let i = key as usize & (self.bits.len() * 64 - 1);
        (i >> 6, 1 << (i & 63))
    }

    #[inline]
    pub(crate) fn get(&self, key: u64) -> Option<u64> {
        if key == 0 {
            return self.zero;
        }
        if self.slots.is_empty() {
            return None;
        }
        let (w, b) = self.bit(key);
        if self.bits[w] & b == 0 {
            return None;
        }
        let mask = self.slots.len() - 1;
        let mut i = self.home(key);
        loop {
            let (k, v) = self.slots[i];
            if k == key {
                return Some(v);
            }
            if k == 0 {
                return None;
            }
            i = (i + 1) & mask;
        }
    }

    /// Store `v` under `key`, replacing what was there.
    pub(crate) fn insert(&mut self, key: u64, v: u64) {
        if key == 0 {
            self.zero = Some(v);
            return;
        }
        if 2 * (self.len + 1) > self.slots.len() {
            self.grow();
        }
        let (w, b) = self.bit(key);
        self.bits[w] |= b;
        let mask = self.slots.len() - 1;
        let mut i = self.home(key);
        loop {
            let k = self.slots[i].0;
            if k == key {
                self.slots[i].1 = v;
                return;
            }
            if k == 0 {
                self.slots[i] = (key, v);
                self.len += 1;
                return;
            }
            i = (i + 1) & mask;
        }
    }

    fn grow(&mut self) {
        let n = (2 * self.slots.len()).max(MIN_SLOTS);
        let old = std::mem::replace(&mut self.slots, vec![(0, 0); n]);
        huge_pages(&mut self.slots);
        self.bits = vec![0; n / 16];
        self.len = 0;
        for (k, v) in old {
            if k != 0 {
                self.insert(k, v);
            }
        }
    }
}

/// Ask the memory system for the cache line at `p`: a hint, which reads nothing.
#[inline]
fn prefetch_line(p: *const u8) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: a prefetch never faults and changes no memory, whatever `p` is; here it
    // points into a table this module owns.
    unsafe {
        use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
        _mm_prefetch::<_MM_HINT_T0>(p.cast());
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = p;
}

/// Ask the kernel to back a large table with huge pages: its probes land anywhere in
/// it, and with 4 KiB pages nearly each one also missed the address cache (TLB).
fn huge_pages(slots: &mut [(u64, u64)]) {
    const HUGE: usize = 2 << 20;
    let bytes = std::mem::size_of_val(slots);
    if bytes < 2 * HUGE {
        return;
    }
    #[cfg(target_os = "linux")]
    {
        // The huge-page-aligned part of the table.
        let start = slots.as_mut_ptr() as usize;
        let from = start.next_multiple_of(HUGE);
        let to = (start + bytes) / HUGE * HUGE;
        if to > from {
            // SAFETY: the range lies inside `slots`, which this table owns; the advice
            // changes how the kernel backs the memory, never its contents. A refusal
            // (no huge pages configured) is harmless and ignored.
            unsafe {
                libc::madvise(from as *mut libc::c_void, to - from, libc::MADV_HUGEPAGE);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::HashTable;
    use std::collections::HashMap;

    /// The table answers as a map does, through growth, replacement and the key 0.
    #[test]
    fn agrees_with_a_map() {
        let mut t = HashTable::new();
        let mut m = HashMap::new();
        let mut x = 0x1234_5678_9abc_def0u64;
        for i in 0..20_000u64 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            // Some keys repeat (replacement), some are 0 or share their high bits.
            let key = match i % 7 {
                0 => 0,
                1 => x & 0xff,
                2 => x << 40,
                _ => x,
            };
            t.prefetch(key);
            t.insert(key, i);
            m.insert(key, i);
            let probe = x.rotate_left(11);
            assert_eq!(t.get(probe), m.get(&probe).copied());
            assert_eq!(t.get(key), Some(i));
        }
        assert_eq!(t.len(), m.len());
        for (&k, &v) in &m {
            assert_eq!(t.get(k), Some(v));
        }
        // Emptied for as many again, its memory reused: nothing is left.
        for entries in [m.len(), 10] {
            t.clear_for(entries);
            assert_eq!(t.len(), 0);
            assert!(m.keys().all(|&k| t.get(k).is_none()));
            t.insert(0, 1);
            t.insert(5, 2);
            assert_eq!((t.get(0), t.get(5), t.len()), (Some(1), Some(2), 2));
        }
    }
}
