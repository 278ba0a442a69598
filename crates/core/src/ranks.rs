//! The processes a sweep of independent runs is spread over: MPI ranks, or this process alone.
//!
//! A study made of independent runs (the MD study's temperatures, the moduli studies' pressures
//! and stress paths) hands run `k` of its list to rank `k mod N` ([`Ranks::owns`]). Every rank
//! writes the runs it owns into their own directories, as the serial study does, so the ranks
//! must share a file system (one machine, or a cluster's shared scratch); then all ranks meet
//! ([`Ranks::failed`]) and rank 0 reads every run back from its files and writes the study's
//! outputs. The runs are deterministic and each is made by one rank whatever N, so the outputs
//! are the serial study's, bit for bit. The split is static (round robin in the study's order):
//! it needs no master rank and no messages but the meetings.
//!
//! The transport is not here: the command line installs an MPI one ([`install`]) when it is
//! built with its `mpi` feature and started by `mpirun`; without it every study sees one rank
//! ([`Single`]), and libraries and tests never need MPI.

use std::sync::OnceLock;

/// The ranks of a spread sweep. Both collective calls must be made by every rank, in the same
/// order.
pub trait Ranks: Send + Sync {
    /// This process's rank, 0 ≤ rank < size.
    fn rank(&self) -> usize;
    /// The number of ranks.
    fn size(&self) -> usize;
    /// Collective: every rank says whether its share succeeded; all get back the ranks that
    /// failed, in increasing order (empty when all succeeded). Also a barrier: the runs every
    /// rank wrote before the call are on disk for all after it.
    fn failed(&self, ok: bool) -> Vec<usize>;
    /// Collective: `out[r]` goes to rank r (`out.len()` is the size; the entry for this rank comes
    /// back to it); returns `in[r]`, what rank r sent here. The words of a decomposed run's
    /// messages (positions, states, ids as exact f64s).
    fn exchange(&self, out: Vec<Vec<f64>>) -> Vec<Vec<f64>>;
    /// [`Ranks::exchange`] when every rank knows how many words it gets from each (`sizes[r]`
    /// from rank r): the transport may then skip sending the counts.
    fn exchange_sized(&self, out: Vec<Vec<f64>>, sizes: &[usize]) -> Vec<Vec<f64>> {
        let back = self.exchange(out);
        debug_assert!(back.iter().zip(sizes).all(|(m, &n)| m.len() == n), "messages of other sizes than expected");
        back
    }

    /// [`Ranks::exchange_sized`] on the caller's buffers, kept from call to call (a decomposed
    /// run's forward message at every step): `send` holds the words to each rank back to back,
    /// `send_counts[r]` of them for rank r; `recv` gets, back to back, the `recv_counts[r]` words
    /// from each rank r.
    fn exchange_into(&self, send: &[f64], send_counts: &[usize], recv: &mut Vec<f64>, recv_counts: &[usize]) {
        let mut out = Vec::with_capacity(send_counts.len());
        let mut at = 0;
        for &n in send_counts {
            out.push(send[at..at + n].to_vec());
            at += n;
        }
        recv.clear();
        for m in self.exchange_sized(out, recv_counts) {
            recv.extend_from_slice(&m);
        }
    }

    /// [`Ranks::exchange_into`] where only the ranks with words to exchange meet: a zero count
    /// means no message at all (not an empty one), so each rank talks only to the ranks whose
    /// counts to it or from it are not zero (a decomposed run's bricks that touch). Every rank
    /// must know the counts of both directions, as for `exchange_into`, and the counts must
    /// agree pairwise (what r sends to s is what s expects from r). Not a barrier. The default
    /// is `exchange_into` itself (the messages to the others are then empty).
    fn exchange_among_into(&self, send: &[f64], send_counts: &[usize], recv: &mut Vec<f64>, recv_counts: &[usize]) {
        self.exchange_into(send, send_counts, recv, recv_counts);
    }

    /// [`Ranks::exchange`] among `peers` only (other ranks than this one, a relation that holds
    /// both ways: r lists s when s lists r): `out[r]` goes to each peer r, even when empty, and
    /// must be empty for every other rank; returns what each peer sent (empty from the others),
    /// and `out` of this rank itself. The sizes need not be known. Every rank calls it at the
    /// same point; the default is `exchange` itself (every rank meets), which checks that no
    /// message goes to or comes from a rank that is not a peer, as a transport of messages
    /// between peers alone would lose it.
    fn exchange_among(&self, out: Vec<Vec<f64>>, peers: &[usize]) -> Vec<Vec<f64>> {
        let me = self.rank();
        let peer = |d: usize| d == me || peers.contains(&d);
        assert!(out.iter().enumerate().all(|(d, m)| peer(d) || m.is_empty()), "rank {me}: a message to a rank that is not a peer");
        let back = self.exchange(out);
        assert!(back.iter().enumerate().all(|(d, m)| peer(d) || m.is_empty()), "rank {me}: a message from a rank that is not a peer");
        back
    }

    /// Collective: every rank's `mine`, in rank order, on every rank (an all-gather).
    fn gather_all(&self, mine: &[f64]) -> Vec<Vec<f64>> {
        self.exchange(vec![mine.to_vec(); self.size()])
    }

    /// Collective: [`Ranks::gather_all`] when every rank gives as many words (`mine.len()` the
    /// same on all): every rank's words back to back, in rank order (the transport may then skip
    /// gathering the counts).
    fn gather_all_fixed(&self, mine: &[f64]) -> Vec<f64> {
        self.gather_all(mine).concat()
    }

    /// Collective: the sum of every rank's `x`, added in rank order (the same on every rank, for
    /// a given number of ranks).
    fn sum(&self, x: f64) -> f64 {
        self.exchange(vec![vec![x]; self.size()]).iter().map(|v| v[0]).sum()
    }
    /// Collective: true on every rank when `b` is true on any.
    fn any(&self, b: bool) -> bool {
        self.sum(f64::from(u8::from(b))) > 0.0
    }

    /// Collective: every rank's `mine`, in rank order, on every rank (an all-gather of bytes, such
    /// as a serialised world). The bytes travel four to a word, as exact integers, so nothing in
    /// the transport can alter them.
    fn gather_bytes(&self, mine: &[u8]) -> Vec<Vec<u8>> {
        let mut words = Vec::with_capacity(1 + mine.len().div_ceil(4));
        words.push(mine.len() as f64);
        words.extend(mine.chunks(4).map(|c| {
            let mut b = [0u8; 4];
            b[..c.len()].copy_from_slice(c);
            f64::from(u32::from_le_bytes(b))
        }));
        self.gather_all(&words)
            .into_iter()
            .map(|w| {
                let n = w.first().map_or(0, |&n| n as usize);
                let mut b: Vec<u8> = w.iter().skip(1).flat_map(|&x| (x as u32).to_le_bytes()).collect();
                b.truncate(n);
                b
            })
            .collect()
    }

    /// Whether run `k` of a sweep is this rank's (round robin).
    fn owns(&self, k: usize) -> bool {
        k % self.size().max(1) == self.rank()
    }
    /// Rank 0: the one that reads the runs back and writes a study's outputs.
    fn is_root(&self) -> bool {
        self.rank() == 0
    }
    /// A label for messages: empty with one rank, `rank R/N: ` otherwise.
    fn label(&self) -> String {
        if self.size() > 1 {
            format!("rank {}/{}: ", self.rank(), self.size())
        } else {
            String::new()
        }
    }
}

/// This process alone.
#[derive(Debug, Clone, Copy, Default)]
pub struct Single;

impl Ranks for Single {
    fn rank(&self) -> usize {
        0
    }
    fn size(&self) -> usize {
        1
    }
    fn failed(&self, ok: bool) -> Vec<usize> {
        if ok {
            Vec::new()
        } else {
            vec![0]
        }
    }
    fn exchange(&self, out: Vec<Vec<f64>>) -> Vec<Vec<f64>> {
        assert_eq!(out.len(), 1, "one rank: one message, to itself");
        out
    }
}

/// Ranks that are threads of this process ([`Local::team`]): the same collectives as MPI's
/// through a shared mailbox, for tests and examples of decomposed runs without an MPI library.
pub struct Local {
    rank: usize,
    mail: std::sync::Arc<Mailbox>,
}

struct Mailbox {
    size: usize,
    /// `slots[to][from]`.
    slots: std::sync::Mutex<Vec<Vec<Option<Vec<f64>>>>>,
    barrier: std::sync::Barrier,
}

impl Local {
    /// `size` ranks; give one to each of `size` threads (each call of a collective then waits for
    /// all of them).
    pub fn team(size: usize) -> Vec<Local> {
        assert!(size >= 1, "at least one rank");
        let mail = std::sync::Arc::new(Mailbox {
            size,
            slots: std::sync::Mutex::new(vec![vec![None; size]; size]),
            barrier: std::sync::Barrier::new(size),
        });
        (0..size).map(|rank| Local { rank, mail: mail.clone() }).collect()
    }
}

impl Ranks for Local {
    fn rank(&self) -> usize {
        self.rank
    }
    fn size(&self) -> usize {
        self.mail.size
    }
    fn failed(&self, ok: bool) -> Vec<usize> {
        let all = self.exchange(vec![vec![f64::from(u8::from(!ok))]; self.size()]);
        all.iter().enumerate().filter(|(_, v)| v[0] != 0.0).map(|(r, _)| r).collect()
    }
    fn exchange(&self, out: Vec<Vec<f64>>) -> Vec<Vec<f64>> {
        assert_eq!(out.len(), self.size(), "one message per rank");
        {
            let mut slots = self.mail.slots.lock().unwrap_or_else(|e| e.into_inner());
            for (to, m) in out.into_iter().enumerate() {
                slots[to][self.rank] = Some(m);
            }
        }
        // everyone has posted; then everyone takes its own row; then the row is free again
        self.mail.barrier.wait();
        let mine: Vec<Vec<f64>> = {
            let mut slots = self.mail.slots.lock().unwrap_or_else(|e| e.into_inner());
            slots[self.rank].iter_mut().map(|m| m.take().unwrap_or_default()).collect()
        };
        self.mail.barrier.wait();
        mine
    }
}

static RANKS: OnceLock<Box<dyn Ranks>> = OnceLock::new();

/// Installs the process's ranks (once, before any study runs; the command line does it under
/// MPI). Returns false if ranks were installed already.
pub fn install(r: Box<dyn Ranks>) -> bool {
    RANKS.set(r).is_ok()
}

/// The installed ranks, or [`Single`].
pub fn current() -> &'static dyn Ranks {
    static SINGLE: Single = Single;
    match RANKS.get() {
        Some(r) => r.as_ref(),
        None => &SINGLE,
    }
}

/// How the error of a rank whose own share succeeded, but another's did not, ends ([`meet`]):
/// a caller that holds every rank's error (ranks that are threads) reports a failing rank's own.
pub const FAILED_ELSEWHERE: &str = "failed (its messages say why)";

/// The meeting after a rank's share of a sweep: every rank passes its own outcome. Returns `Ok`
/// when every rank succeeded; otherwise this rank's own error, or, on a rank that succeeded, the
/// error `other` makes of a line naming the ranks that failed (their messages say why).
pub fn meet<E>(ranks: &dyn Ranks, what: &str, mine: Result<(), E>, other: impl FnOnce(String) -> E) -> Result<(), E> {
    let failed = ranks.failed(mine.is_ok());
    mine?;
    if failed.is_empty() {
        return Ok(());
    }
    Err(other(format!(
        "{what}: rank{} {} of {} {FAILED_ELSEWHERE}",
        if failed.len() > 1 { "s" } else { "" },
        failed.iter().map(|r| r.to_string()).collect::<Vec<_>>().join(", "),
        ranks.size()
    )))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Ranks of a sweep that would be spread over `size` processes, seen from `rank` (the
    /// meetings are not exercised here; the MPI tests of the command line do that).
    struct Fake(usize, usize);
    impl Ranks for Fake {
        fn rank(&self) -> usize {
            self.0
        }
        fn size(&self) -> usize {
            self.1
        }
        fn failed(&self, ok: bool) -> Vec<usize> {
            if ok {
                vec![]
            } else {
                vec![self.0]
            }
        }
        fn exchange(&self, out: Vec<Vec<f64>>) -> Vec<Vec<f64>> {
            out
        }
    }

    #[test]
    fn local_ranks_exchange_and_sum_in_rank_order() {
        let team = Local::team(3);
        type Seen = (Vec<Vec<f64>>, f64, bool, Vec<usize>);
        let got: Vec<Seen> = std::thread::scope(|s| {
            let hs: Vec<_> = team
                .iter()
                .map(|r| {
                    s.spawn(move || {
                        let me = r.rank() as f64;
                        // rank r sends [10 r + to] to rank `to`
                        let back = r.exchange((0..3).map(|to| vec![10.0 * me + to as f64]).collect());
                        (back, r.sum(me + 0.5), r.any(r.rank() == 2), r.failed(r.rank() != 1))
                    })
                })
                .collect();
            hs.into_iter().map(|h| h.join().unwrap()).collect()
        });
        for (rank, (back, sum, any, failed)) in got.into_iter().enumerate() {
            let want: Vec<Vec<f64>> = (0..3).map(|from| vec![10.0 * from as f64 + rank as f64]).collect();
            assert_eq!(back, want, "rank {rank}");
            assert_eq!(sum, 0.5 + 1.5 + 2.5);
            assert!(any);
            assert_eq!(failed, vec![1]);
        }
    }

    #[test]
    fn bytes_gathered_arrive_unaltered() {
        let team = Local::team(3);
        // lengths that are not multiples of 4, bytes that as f64 bits would be NaNs, and nothing
        let mine = |r: usize| -> Vec<u8> { (0..[7usize, 0, 13][r]).map(|k| (255 - k * 17 - r) as u8).collect() };
        let got: Vec<Vec<Vec<u8>>> = std::thread::scope(|s| {
            let hs: Vec<_> = team.iter().map(|r| s.spawn(move || r.gather_bytes(&mine(r.rank())))).collect();
            hs.into_iter().map(|h| h.join().unwrap()).collect()
        });
        for g in got {
            assert_eq!(g, (0..3).map(mine).collect::<Vec<_>>());
        }
        assert_eq!(Single.gather_bytes(&[1, 2, 3]), vec![vec![1, 2, 3]]);
    }

    #[test]
    fn every_run_has_exactly_one_owner() {
        for size in 1..6 {
            for k in 0..23 {
                let owners = (0..size).filter(|&r| Fake(r, size).owns(k)).count();
                assert_eq!(owners, 1, "run {k} of {size} ranks");
            }
        }
        assert!((0..9).all(|k| Single.owns(k)));
    }

    #[test]
    fn a_failed_share_is_reported() {
        assert!(meet::<String>(&Single, "x", Ok(()), |m| m).is_ok());
        assert_eq!(meet(&Single, "x", Err("boom".to_string()), |m| m).unwrap_err(), "boom");
        assert_eq!(Single.label(), "");
        assert_eq!(Fake(1, 3).label(), "rank 1/3: ");
    }
}
