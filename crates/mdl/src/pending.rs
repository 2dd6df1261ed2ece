//! The source side of a combiner scope, shared by every backend:
//! contributions merged per target `(rank, index)` with the scope's combine
//! function, in the order they were added, kept in a `BTreeMap` so that
//! they leave in (rank, index) order. Each backend ships the map at close.

use std::collections::BTreeMap;
use std::collections::btree_map::Entry;

use crate::{CacheStats, Combiner, Pod, Rank};

/// One rank's pending contributions during a combiner scope.
pub(crate) struct PendingCombiner<'c, T, C> {
    /// This rank.
    pub(crate) me: usize,
    /// Every rank's number of elements, by rank.
    pub(crate) lens: Vec<usize>,
    /// Contributions merged per target (rank, index), in add order.
    pub(crate) pending: BTreeMap<(usize, usize), T>,
    pub(crate) combine: &'c C,
    /// Bytes are added by the backend at close.
    pub(crate) stats: CacheStats,
}

impl<'c, T, C> PendingCombiner<'c, T, C> {
    /// An empty scope for rank `me` of a world whose ranks hold `lens`
    /// elements.
    pub(crate) fn new(me: usize, lens: Vec<usize>, combine: &'c C) -> Self {
        PendingCombiner {
            me,
            lens,
            pending: BTreeMap::new(),
            combine,
            stats: CacheStats::default(),
        }
    }
}

impl<T: Pod, C: Fn(&mut T, &T)> Combiner<T> for PendingCombiner<'_, T, C> {
    fn add(&mut self, rank: Rank, index: usize, value: T) {
        let len = *self.lens.get(rank.0).unwrap_or_else(|| {
            panic!(
                "benzine-mdl: combiner of {}: no {rank} in a world of {} ranks",
                Rank(self.me),
                self.lens.len()
            )
        });
        assert!(
            index < len,
            "benzine-mdl: combiner of {}: index {index} out of range for {rank}, which has {len} elements",
            Rank(self.me)
        );
        let hit = match self.pending.entry((rank.0, index)) {
            Entry::Occupied(mut e) => {
                (self.combine)(e.get_mut(), &value);
                true
            }
            Entry::Vacant(e) => {
                e.insert(value);
                false
            }
        };
        if rank.0 != self.me {
            self.stats.requests += 1;
            if hit {
                self.stats.hits += 1;
            } else {
                self.stats.misses += 1;
            }
        }
    }

    fn stats(&self) -> CacheStats {
        self.stats
    }
}
