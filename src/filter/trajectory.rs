//! A particle's trajectory as a shared persistent list: each node points to its parent, so
//! a resampled copy shares its whole past in O(1) (DESIGN.md; GMapping's `TNode` tree).

use crate::geometry::Pose2;
use std::sync::Arc;

#[derive(Debug)]
struct Node {
    pose: Pose2,
    scan_index: usize,
    parent: Option<Arc<Node>>,
}

impl Drop for Node {
    // Drop long chains iteratively: the default recursive drop would use one stack frame
    // per node.
    fn drop(&mut self) {
        let mut next = self.parent.take();
        while let Some(n) = next {
            match Arc::try_unwrap(n) {
                Ok(mut node) => next = node.parent.take(),
                Err(_) => break,
            }
        }
    }
}

/// Poses of the processed scans, newest first, shared between particles.
#[derive(Debug, Clone, Default)]
pub struct Trajectory {
    head: Option<Arc<Node>>,
    len: usize,
}

impl Trajectory {
    /// The empty trajectory.
    pub fn new() -> Self {
        Self::default()
    }

    /// This trajectory with one more pose, for scan `scan_index`.
    pub fn push(&self, scan_index: usize, pose: Pose2) -> Trajectory {
        Trajectory {
            head: Some(Arc::new(Node {
                pose,
                scan_index,
                parent: self.head.clone(),
            })),
            len: self.len + 1,
        }
    }

    /// This trajectory with its newest pose replaced by `pose` (same scan index; the
    /// older poses shared). The empty trajectory stays empty.
    pub fn with_last_pose(&self, pose: Pose2) -> Trajectory {
        match &self.head {
            Some(n) => Trajectory {
                head: Some(Arc::new(Node {
                    pose,
                    scan_index: n.scan_index,
                    parent: n.parent.clone(),
                })),
                len: self.len,
            },
            None => self.clone(),
        }
    }

    /// Number of poses.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True when there are no poses.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The newest pose and its scan index.
    pub fn last(&self) -> Option<(usize, Pose2)> {
        self.head.as_ref().map(|n| (n.scan_index, n.pose))
    }

    /// All `(scan_index, pose)` pairs, oldest first.
    pub fn to_vec(&self) -> Vec<(usize, Pose2)> {
        let mut v = Vec::with_capacity(self.len);
        let mut n = self.head.as_ref();
        while let Some(node) = n {
            v.push((node.scan_index, node.pose));
            n = node.parent.as_ref();
        }
        v.reverse();
        v
    }

    /// An identity of the node `back` poses before the newest (the oldest if the
    /// trajectory is shorter): particles with the same ancestor there descend from one
    /// particle of that time.
    pub fn ancestor_id(&self, back: usize) -> Option<usize> {
        let mut n = self.head.as_ref()?;
        for _ in 0..back {
            match n.parent.as_ref() {
                Some(p) => n = p,
                None => break,
            }
        }
        Some(Arc::as_ptr(n) as usize)
    }

    /// True when both share the same newest node (a resampled copy not yet moved on).
    pub fn shares_head_with(&self, other: &Trajectory) -> bool {
        match (&self.head, &other.head) {
            (Some(a), Some(b)) => Arc::ptr_eq(a, b),
            (None, None) => true,
            _ => false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn copies_share_their_past_and_diverge_after() {
        let mut a = Trajectory::new();
        for i in 0..5 {
            a = a.push(i, Pose2::new(i as f64, 0.0, 0.0));
        }
        let b = a.clone();
        assert!(a.shares_head_with(&b));
        let a2 = a.push(5, Pose2::new(5.0, 0.0, 0.0));
        let b2 = b.push(5, Pose2::new(-5.0, 0.0, 0.0));
        assert_eq!(a2.to_vec()[..5], b2.to_vec()[..5]);
        assert_eq!(a2.last().unwrap().1.x, 5.0);
        assert_eq!(b2.last().unwrap().1.x, -5.0);
        assert_eq!(a2.len(), 6);
        assert_ne!(a2.ancestor_id(0), b2.ancestor_id(0));
        assert_eq!(a2.ancestor_id(1), b2.ancestor_id(1));
        assert_eq!(a2.ancestor_id(100), b2.ancestor_id(5));
    }

    #[test]
    fn dropping_a_very_long_trajectory_does_not_overflow_the_stack() {
        let mut t = Trajectory::new();
        for i in 0..1_000_000 {
            t = t.push(i, Pose2::IDENTITY);
        }
        drop(t);
    }
}
