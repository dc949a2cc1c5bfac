//! A fixed window of recent latencies with percentiles; preallocated, so recording on the frame
//! path allocates nothing.

#[derive(Debug, Clone)]
pub struct LatencyWindow {
    samples_ns: Vec<u64>,
    next: usize,
    filled: usize,
    scratch: Vec<u64>,
}

impl LatencyWindow {
    pub fn new(capacity: usize) -> Self {
        let capacity = capacity.max(1);
        Self {
            samples_ns: vec![0; capacity],
            next: 0,
            filled: 0,
            scratch: Vec::with_capacity(capacity),
        }
    }

    pub fn record(&mut self, ns: u64) {
        self.samples_ns[self.next] = ns;
        self.next = (self.next + 1) % self.samples_ns.len();
        self.filled = (self.filled + 1).min(self.samples_ns.len());
    }

    pub fn len(&self) -> usize {
        self.filled
    }

    pub fn is_empty(&self) -> bool {
        self.filled == 0
    }

    /// The q-quantile (0..=1) of the samples in the window, nearest rank; None when empty.
    /// Sorted in the preallocated scratch buffer: no allocation.
    pub fn quantile(&mut self, q: f64) -> Option<u64> {
        self.scratch.clear();
        self.scratch
            .extend_from_slice(&self.samples_ns[..self.filled]);
        self.scratch.sort_unstable();
        stats::nearest_rank(&self.scratch, q)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_over_a_sliding_window() {
        let mut w = LatencyWindow::new(100);
        assert_eq!(w.quantile(0.5), None);
        for v in 1..=100 {
            w.record(v);
        }
        assert_eq!(w.quantile(0.5), Some(50));
        assert_eq!(w.quantile(0.99), Some(99));
        assert_eq!(w.quantile(1.0), Some(100));
        // The window slides: 100 more samples of 1000 push the old ones out.
        for _ in 0..100 {
            w.record(1000);
        }
        assert_eq!(w.quantile(0.0), Some(1000));
        assert_eq!(w.len(), 100);
    }
}
