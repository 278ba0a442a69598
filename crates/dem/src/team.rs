//! A fixed team of threads that steps together through many time steps.
//!
//! A DEM step of a few thousand particles lasts some hundred microseconds, split into stages of
//! tens of microseconds each. Handing every stage to a thread pool as a new parallel job costs a
//! wake-up and a join per stage, and gives each stage's work to whichever thread comes first, so
//! the pair results a core wrote are read back by the other core. A team instead keeps its
//! threads for a whole `run` call, gives each thread the same ranges step after step, and meets
//! at spin barriers between the stages; the serial work of a step (punch control, neighbour
//! rebuild) is done by one thread while the others wait.

use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};

/// Spins before a waiting thread starts yielding its core (a stage lasts ~10–100 µs; a partner
/// descheduled by the OS must be able to run).
const SPINS_BEFORE_YIELD: u32 = 1 << 14;

/// Meeting point of a team: the leader (thread 0) waits until every other member has arrived,
/// optionally runs serial work, then releases them.
pub(crate) struct TeamSync {
    members: usize,
    arrived: AtomicUsize,
    generation: AtomicUsize,
    poisoned: AtomicBool,
}

impl TeamSync {
    pub(crate) fn new(members: usize) -> Self {
        TeamSync { members, arrived: AtomicUsize::new(0), generation: AtomicUsize::new(0), poisoned: AtomicBool::new(false) }
    }

    /// Marks the team broken (a member panicked): waiting members panic too instead of spinning
    /// forever.
    pub(crate) fn poison(&self) {
        self.poisoned.store(true, Ordering::Release);
    }

    fn spin_until(&self, done: impl Fn() -> bool) {
        let mut spins = 0u32;
        while !done() {
            if self.poisoned.load(Ordering::Relaxed) {
                panic!("another thread of the DEM team panicked");
            }
            if spins < SPINS_BEFORE_YIELD {
                spins += 1;
                std::hint::spin_loop();
            } else {
                std::thread::yield_now();
            }
        }
    }

    /// A member other than the leader: arrives, and returns when the leader releases the team.
    pub(crate) fn arrive(&self) {
        let g = self.generation.load(Ordering::Acquire);
        self.arrived.fetch_add(1, Ordering::AcqRel);
        self.spin_until(|| self.generation.load(Ordering::Acquire) != g);
    }

    /// The leader: waits for every other member, runs `serial` while they wait, releases them.
    pub(crate) fn lead<R>(&self, serial: impl FnOnce() -> R) -> R {
        self.spin_until(|| self.arrived.load(Ordering::Acquire) == self.members - 1);
        self.arrived.store(0, Ordering::Relaxed);
        let r = serial();
        self.generation.fetch_add(1, Ordering::Release);
        r
    }
}

/// How a stage's items are shared among the members: fractions adapted to the members' measured
/// speed on their shares, so that they reach the next meeting together although the cost per item
/// varies in space (touching and free pairs, particles at walls) and a core may be slowed by other
/// work. Where the bounds fall does not change any number, only who computes it.
pub(crate) struct Shares {
    share: Vec<f64>,
}

/// No member's share falls below this fraction of the even share (it must keep being measured).
const MIN_SHARE: f64 = 0.1;

impl Shares {
    pub(crate) fn even(members: usize) -> Self {
        Shares { share: vec![1.0 / members as f64; members] }
    }

    /// Bounds of each member's range of 0..n (`members + 1` values), multiples of `align` except n.
    pub(crate) fn bounds(&self, n: usize, align: usize) -> Vec<usize> {
        let mut b = Vec::with_capacity(self.share.len() + 1);
        b.push(0);
        let mut acc = 0.0;
        for s in &self.share[..self.share.len() - 1] {
            acc += s;
            let x = ((acc * n as f64 / align as f64).round() as usize * align).min(n);
            b.push(x.max(*b.last().unwrap()));
        }
        b.push(n);
        b
    }

    /// New shares from the members' busy times on their current shares over a window: each
    /// member's speed is share/busy, the new shares are proportional to the speeds, and the step
    /// is damped by half against timing noise.
    pub(crate) fn adapt(&mut self, busy: &[f64]) {
        if !busy.iter().all(|&t| t > 0.0 && t.is_finite()) {
            return;
        }
        let speed: Vec<f64> = self.share.iter().zip(busy).map(|(s, t)| s / t).collect();
        let total: f64 = speed.iter().sum();
        let floor = MIN_SHARE / self.share.len() as f64;
        for (s, v) in self.share.iter_mut().zip(&speed) {
            *s = (0.5 * *s + 0.5 * v / total).max(floor);
        }
        let sum: f64 = self.share.iter().sum();
        for s in &mut self.share {
            *s /= sum;
        }
    }
}

/// A member's busy time in the current balancing window, ns, on its own cache line.
#[repr(align(128))]
#[derive(Default)]
pub(crate) struct Busy {
    pub(crate) pairs: AtomicU64,
    pub(crate) particles: AtomicU64,
}

impl Busy {
    pub(crate) fn add(counter: &AtomicU64, since: std::time::Instant) {
        counter.fetch_add(since.elapsed().as_nanos() as u64, Ordering::Relaxed);
    }
    pub(crate) fn take(counter: &AtomicU64) -> f64 {
        counter.swap(0, Ordering::Relaxed) as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shares_converge_to_equal_busy_times() {
        // items cost 1 in the first half of the range and 4 in the second: equal work puts the
        // bound at 0.8 of the range; busy times are those the bounds give
        let n = 10_000usize;
        let cost = |a: usize, b: usize| -> f64 { (a..b).map(|k| if k < n / 2 { 1.0 } else { 4.0 }).sum() };
        let mut s = Shares::even(2);
        for _ in 0..30 {
            let b = s.bounds(n, 64);
            s.adapt(&[cost(b[0], b[1]), cost(b[1], b[2])]);
        }
        let b = s.bounds(n, 64);
        assert_eq!(b[0], 0);
        assert_eq!(b[2], n);
        assert_eq!(b[1] % 64, 0);
        let (w0, w1) = (cost(b[0], b[1]), cost(b[1], b[2]));
        assert!((w0 - w1).abs() / (w0 + w1) < 0.02, "{b:?}: {w0} vs {w1}");
        // a member that measured nothing leaves the shares as they are
        let before = s.bounds(n, 1);
        s.adapt(&[0.0, 1.0]);
        assert_eq!(s.bounds(n, 1), before);
    }

    #[test]
    fn every_round_sees_every_members_work() {
        // each member adds to a counter between meetings; the leader checks the total each round
        const ROUNDS: u64 = 2000;
        let members = 3;
        let sync = TeamSync::new(members);
        let sum = AtomicU64::new(0);
        std::thread::scope(|s| {
            for _ in 1..members {
                s.spawn(|| {
                    for _ in 0..ROUNDS {
                        sum.fetch_add(1, Ordering::Relaxed);
                        sync.arrive();
                    }
                });
            }
            for r in 0..ROUNDS {
                sum.fetch_add(1, Ordering::Relaxed);
                let seen = sync.lead(|| sum.load(Ordering::Relaxed));
                assert_eq!(seen, (r + 1) * members as u64);
            }
        });
    }
}
