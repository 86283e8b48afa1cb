//! A prefetching loader: a worker thread prepares the next batches while the consumer
//! trains, with a bounded queue so memory stays bounded.
//!
//! ## Design
//! The order is fixed by the seed alone (a seeded permutation per epoch, and each pair's
//! randomness from `(seed, epoch, index)`), so a run is reproducible however fast the
//! consumer is. The queue is a `sync_channel` of `prefetch_batches`: the worker blocks when
//! it is that far ahead. Dropping the loader drops the receiver, which makes the worker's
//! next send fail, and then joins it.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::thread::JoinHandle;

use msreg_geometry::ports::{PairSource, TrainingPair};
use rand::SeedableRng as _;
use rand::seq::SliceRandom as _;
use rand_chacha::ChaCha8Rng;

use crate::error::{Error, Result, invalid};

/// How a [`PrefetchLoader`] walks its source.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LoaderConfig {
    /// Pairs per batch (the reference trains with 4).
    pub batch_size: usize,
    /// Batches prepared ahead of the consumer (the memory bound), at least 1.
    pub prefetch_batches: usize,
    /// Epochs to run; each is one pass over the source in a new shuffled order.
    pub epochs: usize,
    /// Seed of the order and of every pair.
    pub seed: u64,
}

/// A batch of training pairs.
#[derive(Debug, Clone, PartialEq)]
pub struct Batch {
    /// The epoch, from 0.
    pub epoch: usize,
    /// The source indices of the pairs, in order.
    pub indices: Vec<usize>,
    /// The pairs.
    pub pairs: Vec<TrainingPair>,
}

/// Iterates over the batches of `epochs` passes over a [`PairSource`], built one batch
/// ahead (or `prefetch_batches` ahead) on a worker thread. The last batch of an epoch may be
/// smaller. A pair that fails yields an `Err` item for its batch ([`Error::Source`]), and
/// the loader goes on with the next batch.
#[derive(Debug)]
pub struct PrefetchLoader {
    receiver: Option<Receiver<Result<Batch>>>,
    worker: Option<JoinHandle<()>>,
    stop: Arc<AtomicBool>,
    finished: bool,
}

impl PrefetchLoader {
    /// Starts the worker.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] for a zero batch size or prefetch depth, [`Error::Io`] if
    /// the thread cannot be spawned.
    pub fn new<S: PairSource + 'static>(source: Arc<S>, config: LoaderConfig) -> Result<Self> {
        if config.batch_size == 0 {
            return Err(invalid("loader.batch_size", 0, "must be at least 1"));
        }
        if config.prefetch_batches == 0 {
            return Err(invalid("loader.prefetch_batches", 0, "must be at least 1"));
        }
        let (sender, receiver) = sync_channel(config.prefetch_batches);
        let stop = Arc::new(AtomicBool::new(false));
        let worker_stop = Arc::clone(&stop);
        let worker = std::thread::Builder::new()
            .name("udge-loader".into())
            .spawn(move || run(&*source, config, &sender, &worker_stop))
            .map_err(|source| Error::Io { path: "<loader thread>".into(), source })?;
        Ok(Self { receiver: Some(receiver), worker: Some(worker), stop, finished: false })
    }

    /// The order of epoch `epoch` for a source of `len` pairs: what the loader follows.
    pub fn epoch_order(seed: u64, epoch: usize, len: usize) -> Vec<usize> {
        let mut order: Vec<usize> = (0..len).collect();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(u64::MAX - epoch as u64);
        order.shuffle(&mut rng);
        order
    }

    /// The seed the loader passes to [`PairSource::pair`] in epoch `epoch`: each epoch
    /// augments differently.
    pub fn pair_seed(seed: u64, epoch: usize) -> u64 {
        seed ^ (epoch as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15)
    }
}

fn run<S: PairSource>(
    source: &S,
    config: LoaderConfig,
    sender: &SyncSender<Result<Batch>>,
    stop: &AtomicBool,
) {
    for epoch in 0..config.epochs {
        let order = PrefetchLoader::epoch_order(config.seed, epoch, source.len());
        let seed = PrefetchLoader::pair_seed(config.seed, epoch);
        for chunk in order.chunks(config.batch_size) {
            if stop.load(Ordering::Relaxed) {
                return;
            }
            let batch = chunk
                .iter()
                .map(|&index| {
                    source.pair(index, seed).map_err(|e| Error::Source {
                        epoch,
                        index,
                        source: Box::new(e),
                    })
                })
                .collect::<Result<Vec<_>>>()
                .map(|pairs| Batch { epoch, indices: chunk.to_vec(), pairs });
            // A failed send means the loader was dropped: stop quietly.
            if sender.send(batch).is_err() {
                return;
            }
        }
    }
}

impl Iterator for PrefetchLoader {
    type Item = Result<Batch>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.finished {
            return None;
        }
        match self.receiver.as_ref()?.recv() {
            Ok(batch) => Some(batch),
            Err(_) => {
                // The worker hung up: normally after the last epoch; a panic is an error.
                self.finished = true;
                let panicked = self.worker.take().is_some_and(|w| w.join().is_err());
                panicked.then_some(Err(Error::WorkerDied))
            }
        }
    }
}

impl Drop for PrefetchLoader {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        // Dropping the receiver unblocks a worker waiting on a full queue.
        drop(self.receiver.take());
        if let Some(w) = self.worker.take() {
            // A panic in the worker was already reported by `next` or is moot now.
            let _ = w.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use std::sync::atomic::AtomicUsize;
    use std::time::{Duration, Instant};

    use msreg_geometry::PointCloud;
    use nalgebra::Point3;

    use super::*;

    /// A source whose pairs record their index and seed, counting the calls.
    #[derive(Debug, Default)]
    struct Counting {
        calls: AtomicUsize,
        fail_at: Option<usize>,
        delay_ms: u64,
    }

    impl PairSource for Counting {
        type Error = Error;
        fn len(&self) -> usize {
            10
        }
        fn pair(&self, index: usize, seed: u64) -> Result<TrainingPair> {
            self.calls.fetch_add(1, Ordering::SeqCst);
            std::thread::sleep(Duration::from_millis(self.delay_ms));
            if self.fail_at == Some(index) {
                return Err(Error::IndexOutOfRange { index, len: 0 });
            }
            let p = PointCloud::new(vec![Point3::new(index as f32, (seed % 1000) as f32, 0.0)]);
            Ok(TrainingPair { src: p.clone(), tgt: p, positives: vec![], t_tgt_from_src: None })
        }
    }

    fn config(seed: u64) -> LoaderConfig {
        LoaderConfig { batch_size: 4, prefetch_batches: 2, epochs: 2, seed }
    }

    #[test]
    fn covers_every_index_per_epoch_in_a_seeded_order() {
        let batches: Vec<Batch> = PrefetchLoader::new(Arc::new(Counting::default()), config(7))
            .unwrap()
            .collect::<Result<_>>()
            .unwrap();
        assert_eq!(batches.len(), 6, "3 batches (4, 4, 2) per epoch");
        for epoch in 0..2 {
            let mut seen: Vec<usize> = batches
                .iter()
                .filter(|b| b.epoch == epoch)
                .flat_map(|b| b.indices.clone())
                .collect();
            assert_eq!(seen, PrefetchLoader::epoch_order(7, epoch, 10));
            seen.sort_unstable();
            assert_eq!(seen, (0..10).collect::<Vec<_>>());
        }
        assert_ne!(PrefetchLoader::epoch_order(7, 0, 10), PrefetchLoader::epoch_order(7, 1, 10));
        let again: Vec<Batch> = PrefetchLoader::new(Arc::new(Counting::default()), config(7))
            .unwrap()
            .collect::<Result<_>>()
            .unwrap();
        assert_eq!(batches, again);
    }

    #[test]
    fn stays_bounded_and_shuts_down_when_dropped() {
        let source = Arc::new(Counting::default());
        let mut loader =
            PrefetchLoader::new(Arc::clone(&source), LoaderConfig { epochs: 1000, ..config(1) })
                .unwrap();
        assert!(loader.next().is_some());
        std::thread::sleep(Duration::from_millis(100));
        // One batch taken, at most 2 queued and one being built: 4 batches of 4 pairs.
        let calls = source.calls.load(Ordering::SeqCst);
        assert!(calls <= 16, "{calls} pairs made: the queue is not bounded");
        let t = Instant::now();
        drop(loader);
        assert!(t.elapsed() < Duration::from_secs(2));
        let after = source.calls.load(Ordering::SeqCst);
        std::thread::sleep(Duration::from_millis(50));
        assert_eq!(source.calls.load(Ordering::SeqCst), after, "the worker still runs");
    }

    #[test]
    fn prefetches_while_the_consumer_works() {
        let source = Arc::new(Counting { delay_ms: 60, ..Counting::default() });
        let mut loader =
            PrefetchLoader::new(source, LoaderConfig { epochs: 1, batch_size: 1, ..config(1) })
                .unwrap();
        assert!(loader.next().is_some());
        // "Train" for longer than a pair takes: the next batch must then be ready at once.
        std::thread::sleep(Duration::from_millis(300));
        let t = Instant::now();
        assert!(loader.next().is_some());
        assert!(t.elapsed() < Duration::from_millis(40), "{:?}", t.elapsed());
    }

    #[test]
    fn a_failing_pair_is_reported_and_the_rest_continues() {
        let source = Arc::new(Counting { fail_at: Some(3), ..Counting::default() });
        let items: Vec<Result<Batch>> =
            PrefetchLoader::new(source, LoaderConfig { epochs: 1, ..config(2) }).unwrap().collect();
        assert_eq!(items.len(), 3);
        let errors: Vec<&Error> = items.iter().filter_map(|r| r.as_ref().err()).collect();
        assert_eq!(errors.len(), 1);
        assert!(matches!(errors[0], Error::Source { index: 3, epoch: 0, .. }), "{}", errors[0]);
        assert!(
            PrefetchLoader::new(
                Arc::new(Counting::default()),
                LoaderConfig { batch_size: 0, ..config(1) }
            )
            .is_err()
        );
    }
}
