//! The keyframe store: density descriptors of the frames the planner marked as keyframes t'
//! (Eq. 3 and Eq. 4 compare against I_{t'}, I_{t'-1}, I_{t'-2}, I_{t'-5}). Bounded; the planner
//! keeps its own copy and sends it with every query, so a restarted perception process rebuilds
//! the store from the next request instead of keeping state on disk.

use bus::messages::{DensityDescriptor, MAX_KEYFRAMES};

#[derive(Debug, Default)]
pub struct KeyframeStore {
    entries: heapless::Vec<DensityDescriptor, MAX_KEYFRAMES>,
}

impl KeyframeStore {
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    pub fn get(&self, keyframe: u32) -> Option<&DensityDescriptor> {
        self.entries.iter().find(|d| d.keyframe == keyframe)
    }

    /// Stores `descriptor` under its t', replacing an older one of the same t'; when full, the
    /// oldest keyframe (smallest t') makes room: Algorithm 1 looks back at most five.
    pub fn insert(&mut self, descriptor: DensityDescriptor) {
        if let Some(slot) = self
            .entries
            .iter_mut()
            .find(|d| d.keyframe == descriptor.keyframe)
        {
            *slot = descriptor;
            return;
        }
        if self.entries.is_full() {
            let oldest = (0..self.entries.len())
                .min_by_key(|&i| self.entries[i].keyframe)
                .unwrap_or(0);
            self.entries.swap_remove(oldest);
        }
        // Cannot fail: there is room now.
        let _ = self.entries.push(descriptor);
    }

    /// Takes in the planner's keyframes: the planner's copy is the reference (it survives a
    /// restart of this process); descriptors marked invalid or holding NaN are skipped.
    pub fn absorb(&mut self, known: &[DensityDescriptor]) -> usize {
        let mut taken = 0;
        for d in known {
            if d.valid == 1 && d.values.iter().all(|v| v.is_finite()) {
                self.insert(*d);
                taken += 1;
            }
        }
        taken
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn desc(keyframe: u32, score: f32) -> DensityDescriptor {
        let mut d = DensityDescriptor {
            keyframe,
            valid: 1,
            frame_seq: keyframe as u64 * 10,
            ..Default::default()
        };
        d.values[0] = score;
        d
    }

    #[test]
    fn bounded_and_evicts_the_oldest_keyframe() {
        let mut s = KeyframeStore::default();
        for t in 0..MAX_KEYFRAMES as u32 + 3 {
            s.insert(desc(t, t as f32));
        }
        assert_eq!(s.len(), MAX_KEYFRAMES);
        assert!(s.get(0).is_none() && s.get(2).is_none());
        assert_eq!(
            s.get(MAX_KEYFRAMES as u32 + 2).unwrap().values[0],
            (MAX_KEYFRAMES + 2) as f32
        );
        s.insert(desc(5, 42.0));
        assert_eq!(s.get(5).unwrap().values[0], 42.0);
        assert_eq!(s.len(), MAX_KEYFRAMES);
    }

    #[test]
    fn rebuilt_from_the_planners_copy() {
        let mut s = KeyframeStore::default();
        let mut bad = desc(3, f32::NAN);
        bad.values[0] = f32::NAN;
        let invalid = DensityDescriptor {
            valid: 0,
            ..desc(4, 1.0)
        };
        assert_eq!(s.absorb(&[desc(1, 0.5), desc(2, 0.7), bad, invalid]), 2);
        assert_eq!(s.get(2).unwrap().values[0], 0.7);
        assert!(s.get(3).is_none() && s.get(4).is_none());
    }
}
