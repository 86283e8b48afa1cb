//! A small bounded cache of prepared base clouds, so that the epochs after the first do not
//! re-read and re-grid every scan.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex, PoisonError};

use crate::error::Result;

/// At most `capacity` values by index, the oldest insertion evicted first. Values are
/// deterministic functions of their index, so a miss only costs time.
#[derive(Debug)]
pub(crate) struct BaseCache<T> {
    capacity: usize,
    entries: Mutex<VecDeque<(usize, Arc<T>)>>,
}

impl<T> BaseCache<T> {
    pub(crate) fn new(capacity: usize) -> Self {
        Self { capacity, entries: Mutex::new(VecDeque::new()) }
    }

    /// The value of `index`, loaded by `load` on a miss (outside the lock, so that threads
    /// load different scans in parallel).
    pub(crate) fn get_or_load(
        &self,
        index: usize,
        load: impl FnOnce() -> Result<T>,
    ) -> Result<Arc<T>> {
        if self.capacity == 0 {
            return load().map(Arc::new);
        }
        // A poisoned lock only means another thread panicked mid-update of a cache whose
        // entries are immutable: the data is still valid.
        let hit = {
            let entries = self.entries.lock().unwrap_or_else(PoisonError::into_inner);
            entries.iter().find(|(i, _)| *i == index).map(|(_, v)| Arc::clone(v))
        };
        if let Some(v) = hit {
            return Ok(v);
        }
        let value = Arc::new(load()?);
        let mut entries = self.entries.lock().unwrap_or_else(PoisonError::into_inner);
        if !entries.iter().any(|(i, _)| *i == index) {
            if entries.len() >= self.capacity {
                entries.pop_front();
            }
            entries.push_back((index, Arc::clone(&value)));
        }
        Ok(value)
    }
}

#[cfg(test)]
mod tests {
    use std::cell::Cell;

    use super::*;

    #[test]
    fn caches_up_to_capacity() {
        let cache = BaseCache::new(2);
        let loads = Cell::new(0);
        let get = |i: usize| {
            *cache
                .get_or_load(i, || {
                    loads.set(loads.get() + 1);
                    Ok(i * 10)
                })
                .unwrap()
        };
        assert_eq!(get(1), 10);
        assert_eq!(get(1), 10);
        assert_eq!(loads.get(), 1);
        get(2);
        get(3); // evicts 1
        get(1);
        assert_eq!(loads.get(), 4);
    }
}
