//! The contact store: the Verlet pair list (i < j, sorted by (i, j)), one law state per pair in
//! a flat array, per-pair force results, and the per-particle index of the pairs each particle
//! belongs to (for the fixed-order accumulation).
//!
//! At a rebuild the new pair list is merged with the states of the old one by their sorted
//! (i, j) keys (after renumbering, when the particles were re-sorted), so the history of every
//! touching pair survives; a pair whose two spheres exchange order gets its state mirrored
//! ([`ContactState::mirrored`]: a tangential spring seen from the other sphere).

use crate::laws::{ContactState, PairOut};

#[derive(Debug, Clone, PartialEq)]
pub struct ContactStore<S> {
    /// Pairs (i, j), i < j, sorted.
    pub pairs: Vec<[u32; 2]>,
    pub state: Vec<S>,
    pub out: Vec<PairOut>,
    /// 1 where the pair interacted at the last force evaluation (its `out` and state are then
    /// reset when it stops).
    pub live: Vec<u8>,
    /// Pairs with i as first member: `first[i]..first[i + 1]`.
    pub first: Vec<u32>,
    /// Pairs with i as second member: `second[second_off[i]..second_off[i + 1]]` (pair indices).
    pub second_off: Vec<u32>,
    pub second: Vec<u32>,
}

impl<S: ContactState> Default for ContactStore<S> {
    fn default() -> Self {
        ContactStore {
            pairs: Vec::new(),
            state: Vec::new(),
            out: Vec::new(),
            live: Vec::new(),
            first: vec![0],
            second_off: vec![0],
            second: Vec::new(),
        }
    }
}

impl<S: ContactState> ContactStore<S> {
    pub fn len(&self) -> usize {
        self.pairs.len()
    }

    pub fn is_empty(&self) -> bool {
        self.pairs.is_empty()
    }

    /// The states worth keeping, renumbered with `new_of_old` (None: unchanged), sorted by key.
    pub fn carry(&self, new_of_old: Option<&[u32]>) -> Vec<([u32; 2], S)> {
        let mut c: Vec<([u32; 2], S)> = Vec::with_capacity(self.state.iter().filter(|s| !s.is_fresh()).count());
        for (k, s) in self.state.iter().enumerate() {
            if s.is_fresh() {
                continue;
            }
            let [a, b] = self.pairs[k];
            let (a, b) = match new_of_old {
                Some(m) => (m[a as usize], m[b as usize]),
                None => (a, b),
            };
            // a pair whose spheres exchange order is seen from the other sphere now
            c.push(if a < b { ([a, b], *s) } else { ([b, a], s.mirrored()) });
        }
        c.sort_unstable_by_key(|e| ((e.0[0] as u64) << 32) | e.0[1] as u64);
        c
    }

    /// Installs a new sorted pair list for `n` particles and merges the carried states into it.
    /// Returns the number of carried states that found no pair (should be 0: a touching pair is
    /// always within the list's cutoff).
    pub fn install(&mut self, n: usize, pairs: Vec<[u32; 2]>, carry: &[([u32; 2], S)]) -> usize {
        debug_assert!(pairs.windows(2).all(|w| (w[0][0], w[0][1]) < (w[1][0], w[1][1])));
        let key = |p: &[u32; 2]| ((p[0] as u64) << 32) | p[1] as u64;
        // the old list's arrays go first (the carried states are a copy): a large run's peak
        // memory is set at the rebuilds, and the old and new lists together were most of it
        *self = ContactStore::default();
        let mut state = vec![S::default(); pairs.len()];
        let (mut a, mut lost) = (0usize, 0usize);
        for (k, p) in pairs.iter().enumerate() {
            let kp = key(p);
            while a < carry.len() && key(&carry[a].0) < kp {
                a += 1;
                lost += 1;
            }
            if a < carry.len() && key(&carry[a].0) == kp {
                state[k] = carry[a].1;
                a += 1;
            }
        }
        lost += carry.len() - a;
        // CSR of first members
        let mut first = vec![0u32; n + 1];
        for p in &pairs {
            first[p[0] as usize + 1] += 1;
        }
        for i in 0..n {
            first[i + 1] += first[i];
        }
        // CSR of second members, pair indices in increasing order
        let mut second_off = vec![0u32; n + 1];
        for p in &pairs {
            second_off[p[1] as usize + 1] += 1;
        }
        for i in 0..n {
            second_off[i + 1] += second_off[i];
        }
        let mut fill = second_off.clone();
        let mut second = vec![0u32; pairs.len()];
        for (k, p) in pairs.iter().enumerate() {
            let s = &mut fill[p[1] as usize];
            second[*s as usize] = k as u32;
            *s += 1;
        }
        self.out = vec![PairOut::default(); pairs.len()];
        // carried states count as live so that they are reset if the pair does not interact
        self.live = state.iter().map(|s: &S| !s.is_fresh() as u8).collect();
        self.pairs = pairs;
        self.state = state;
        self.first = first;
        self.second_off = second_off;
        self.second = second;
        lost
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::laws::TangentialHistory;
    use glam::DVec3;

    fn h(x: f64) -> TangentialHistory {
        TangentialHistory { xi: DVec3::new(x, 0.0, 0.0) }
    }

    #[test]
    fn merge_keeps_history_across_renumbering() {
        let mut s: ContactStore<TangentialHistory> = ContactStore::default();
        s.install(4, vec![[0, 1], [0, 3], [1, 2], [2, 3]], &[]);
        s.state[0] = h(1.0); // (0,1)
        s.state[3] = h(4.0); // (2,3)
                             // particles reversed: new index of old k is 3 − k
        let m = [3u32, 2, 1, 0];
        let c = s.carry(Some(&m));
        // both pairs now have their spheres in the other order: their springs seen from the
        // other sphere
        assert_eq!(c, vec![([0, 1], h(-4.0)), ([2, 3], h(-1.0))]);
        let lost = s.install(4, vec![[0, 1], [0, 2], [2, 3]], &c);
        assert_eq!(lost, 0);
        assert_eq!(s.state, vec![h(-4.0), h(0.0), h(-1.0)]);
        assert_eq!(s.first, vec![0, 2, 2, 3, 3]);
        assert_eq!(s.second_off, vec![0, 0, 1, 2, 3]);
        assert_eq!(s.second, vec![0, 1, 2]);
        // a carried pair with no slot is counted as lost
        let lost = s.install(4, vec![[0, 2]], &c);
        assert_eq!(lost, 2);
    }
}
