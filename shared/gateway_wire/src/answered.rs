//! The answers the perception PC's gateway gave, kept a while: a query the robot PC's gateway
//! sends again (its first answer lost on the link, or late) is answered from here, and
//! perception never runs one query twice.

use std::collections::VecDeque;

/// A query's identity: the episode's and the planner's request id within it.
pub type QueryId = (u64, u64);

/// The last `capacity` answers, oldest first out.
#[derive(Debug)]
pub struct Answered {
    capacity: usize,
    kept: VecDeque<(QueryId, Vec<u8>)>,
}

impl Answered {
    pub fn new(capacity: usize) -> Self {
        Self {
            capacity: capacity.max(1),
            kept: VecDeque::with_capacity(capacity.max(1)),
        }
    }

    /// The answer given to `id`, if it is still kept.
    pub fn get(&self, id: QueryId) -> Option<&[u8]> {
        self.kept
            .iter()
            .rev()
            .find(|(k, _)| *k == id)
            .map(|(_, a)| a.as_slice())
    }

    /// Keeps `answer` as the one given to `id`.
    pub fn keep(&mut self, id: QueryId, answer: Vec<u8>) {
        if self.kept.len() == self.capacity {
            self.kept.pop_front();
        }
        self.kept.push_back((id, answer));
    }
}

/// How many answers are kept: far more than the queries a planner can send again while one
/// is in doubt (one at a time, each within seconds).
pub const KEPT: usize = 64;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_answer_is_found_until_newer_ones_push_it_out() {
        let mut a = Answered::new(2);
        a.keep((1, 1), vec![1]);
        a.keep((1, 2), vec![2]);
        assert_eq!(a.get((1, 1)), Some(&[1u8][..]));
        assert_eq!(
            a.get((2, 1)),
            None,
            "another episode's query 1 is another query"
        );
        a.keep((1, 3), vec![3]);
        assert_eq!(a.get((1, 1)), None);
        assert_eq!(a.get((1, 3)), Some(&[3u8][..]));
    }
}
