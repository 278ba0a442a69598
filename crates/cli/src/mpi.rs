//! MPI for `sinter` (cargo feature `mpi`, the `mpi` crate over Open MPI or MPICH): the ranks of
//! `mpirun -np N sinter …` for the studies that spread their runs ([`sinterscale_core::ranks`]).
//!
//! The rsmpi crate is used rather than raw FFI: it finds the MPI library (mpicc or pkg-config)
//! and gives typed collectives. The calls made: an all-gather of one byte per rank at each
//! meeting, an all-to-all of counts then of words for a decomposed DEM run's messages
//! ([`Ranks::exchange`]), point-to-point messages to the bricks that touch where not every brick
//! touches every other ([`Ranks::exchange_among_into`] each step, [`Ranks::exchange_among`] at the
//! rebuilds), and `MPI_Abort` when a rank panics (so the others do not wait for it
//! forever).
//! The studies call the meeting from one thread at a time (whichever rayon worker runs the
//! command), hence MPI's `Serialized` threading level.

use anyhow::{bail, Result};
use mpi::datatype::{Partition, PartitionMut};
use mpi::topology::SimpleCommunicator;
use mpi::traits::*;
use mpi::Count;
use sinterscale_core::ranks::Ranks;

/// The world communicator's ranks (rank and size read once; the communicator is made per call,
/// MPI_COMM_WORLD being a constant handle).
struct WorldRanks {
    rank: usize,
    size: usize,
}

impl Ranks for WorldRanks {
    fn rank(&self) -> usize {
        self.rank
    }
    fn size(&self) -> usize {
        self.size
    }
    fn failed(&self, ok: bool) -> Vec<usize> {
        let mine = u8::from(!ok);
        let mut all = vec![0u8; self.size];
        SimpleCommunicator::world().all_gather_into(&mine, &mut all[..]);
        all.iter().enumerate().filter(|(_, &f)| f != 0).map(|(r, _)| r).collect()
    }
    fn exchange(&self, out: Vec<Vec<f64>>) -> Vec<Vec<f64>> {
        assert_eq!(out.len(), self.size, "one message per rank");
        let world = SimpleCommunicator::world();
        // the counts first (MPI_Alltoall), then the words (MPI_Alltoallv)
        let send_counts: Vec<Count> = out.iter().map(|m| m.len() as Count).collect();
        let mut recv_counts: Vec<Count> = vec![0; self.size];
        world.all_to_all_into(&send_counts[..], &mut recv_counts[..]);
        alltoallv(&world, out, send_counts, recv_counts)
    }
    fn exchange_sized(&self, out: Vec<Vec<f64>>, sizes: &[usize]) -> Vec<Vec<f64>> {
        assert_eq!(out.len(), self.size, "one message per rank");
        let send_counts: Vec<Count> = out.iter().map(|m| m.len() as Count).collect();
        let recv_counts: Vec<Count> = sizes.iter().map(|&n| n as Count).collect();
        alltoallv(&SimpleCommunicator::world(), out, send_counts, recv_counts)
    }
    fn exchange_into(&self, send: &[f64], send_counts: &[usize], recv: &mut Vec<f64>, recv_counts: &[usize]) {
        assert_eq!(send_counts.len(), self.size, "one message per rank");
        let counts = |c: &[usize]| -> Vec<Count> { c.iter().map(|&n| n as Count).collect() };
        let (sc, rc) = (counts(send_counts), counts(recv_counts));
        let (sd, rd) = (displacements(&sc), displacements(&rc));
        recv.clear();
        recv.resize(recv_counts.iter().sum(), 0.0);
        let sp = Partition::new(send, &sc[..], &sd[..]);
        let mut rp = PartitionMut::new(&mut recv[..], &rc[..], &rd[..]);
        SimpleCommunicator::world().all_to_all_varcount_into(&sp, &mut rp);
    }
    fn exchange_among_into(&self, send: &[f64], send_counts: &[usize], recv: &mut Vec<f64>, recv_counts: &[usize]) {
        // point to point (MPI_Irecv and MPI_Isend, then MPI_Waitall) with the ranks of nonzero
        // counts only: a brick's neighbours, not every rank of the job
        assert_eq!(send_counts.len(), self.size, "one count per rank");
        assert_eq!(recv_counts.len(), self.size, "one count per rank");
        recv.clear();
        recv.resize(recv_counts.iter().sum(), 0.0);
        let me = self.rank;
        let mut sends: Vec<&[f64]> = Vec::with_capacity(self.size);
        let mut rest = send;
        for &n in send_counts {
            let (m, r) = rest.split_at(n);
            sends.push(m);
            rest = r;
        }
        let mut recvs: Vec<&mut [f64]> = Vec::with_capacity(self.size);
        let mut rest = &mut recv[..];
        for &n in recv_counts {
            let (m, r) = rest.split_at_mut(n);
            recvs.push(m);
            rest = r;
        }
        if send_counts[me] == recv_counts[me] {
            recvs[me].copy_from_slice(sends[me]);
        }
        let world = SimpleCommunicator::world();
        mpi::request::scope(|scope| {
            let mut pending = Vec::with_capacity(2 * self.size);
            for (r, buf) in recvs.into_iter().enumerate() {
                if r != me && !buf.is_empty() {
                    pending.push(world.process_at_rank(r as i32).immediate_receive_into_with_tag(scope, buf, AMONG_TAG));
                }
            }
            for (r, buf) in sends.iter().enumerate() {
                if r != me && !buf.is_empty() {
                    pending.push(world.process_at_rank(r as i32).immediate_send_with_tag(scope, *buf, AMONG_TAG));
                }
            }
            for q in pending {
                q.wait();
            }
        });
    }
    fn exchange_among(&self, mut out: Vec<Vec<f64>>, peers: &[usize]) -> Vec<Vec<f64>> {
        // point to point with the peers alone: MPI_Isend to each, then a probed receive of each
        // (MPI_Mprobe and MPI_Mrecv: the receiver need not know the size), then the sends' wait
        assert_eq!(out.len(), self.size, "one message per rank");
        let me = self.rank;
        assert!(
            out.iter().enumerate().all(|(d, m)| d == me || peers.contains(&d) || m.is_empty()),
            "rank {me}: a message to a rank that is not a peer"
        );
        // this rank's own message (its spheres that stay) is moved, not copied
        let mut back = vec![Vec::new(); self.size];
        back[me] = std::mem::take(&mut out[me]);
        let world = SimpleCommunicator::world();
        mpi::request::scope(|scope| {
            let sends: Vec<_> =
                peers.iter().map(|&d| world.process_at_rank(d as i32).immediate_send_with_tag(scope, &out[d][..], MIGRATE_TAG)).collect();
            for &d in peers {
                back[d] = world.process_at_rank(d as i32).receive_vec_with_tag::<f64>(MIGRATE_TAG).0;
            }
            for q in sends {
                q.wait();
            }
        });
        back
    }
    fn gather_all_fixed(&self, mine: &[f64]) -> Vec<f64> {
        // one MPI_Allgather: every rank gives as many words
        let mut all = vec![0.0f64; mine.len() * self.size];
        SimpleCommunicator::world().all_gather_into(mine, &mut all[..]);
        all
    }
    fn gather_all(&self, mine: &[f64]) -> Vec<Vec<f64>> {
        // the counts (MPI_Allgather), then the words once each (MPI_Allgatherv)
        let world = SimpleCommunicator::world();
        let n = mine.len() as Count;
        let mut counts: Vec<Count> = vec![0; self.size];
        world.all_gather_into(&n, &mut counts[..]);
        let displs = displacements(&counts);
        let mut all = vec![0.0f64; counts.iter().map(|&c| c as usize).sum()];
        {
            let mut rp = PartitionMut::new(&mut all[..], &counts[..], &displs[..]);
            world.all_gather_varcount_into(mine, &mut rp);
        }
        displs.iter().zip(&counts).map(|(&d, &c)| all[d as usize..(d + c) as usize].to_vec()).collect()
    }
}

/// The tag of [`Ranks::exchange_among_into`]'s messages (MPI matches them in order per pair of
/// ranks and tag, and every rank makes the same calls in the same order).
const AMONG_TAG: mpi::Tag = 19;
/// The tag of [`Ranks::exchange_among`]'s messages (a decomposed run's migrations).
const MIGRATE_TAG: mpi::Tag = 20;

/// Where each rank's words start in a buffer of messages back to back.
fn displacements(counts: &[Count]) -> Vec<Count> {
    counts
        .iter()
        .scan(0, |acc, &n| {
            let d = *acc;
            *acc += n;
            Some(d)
        })
        .collect()
}

/// One MPI_Alltoallv of the messages `out` (`send_counts` words each), `recv_counts` words from
/// each rank.
fn alltoallv(world: &SimpleCommunicator, out: Vec<Vec<f64>>, send_counts: Vec<Count>, recv_counts: Vec<Count>) -> Vec<Vec<f64>> {
    let (send_displs, recv_displs) = (displacements(&send_counts), displacements(&recv_counts));
    let send: Vec<f64> = out.concat();
    let mut recv = vec![0.0f64; recv_counts.iter().map(|&c| c as usize).sum()];
    {
        let sp = Partition::new(&send[..], &send_counts[..], &send_displs[..]);
        let mut rp = PartitionMut::new(&mut recv[..], &recv_counts[..], &recv_displs[..]);
        world.all_to_all_varcount_into(&sp, &mut rp);
    }
    recv_displs.iter().zip(&recv_counts).map(|(&d, &c)| recv[d as usize..(d + c) as usize].to_vec()).collect()
}

/// Open MPI's shared-memory transport sends a message of up to its eager limit (4 KiB by
/// default) by copying it through a shared buffer, and a larger one by a rendezvous and a
/// single-copy system call. A decomposed DEM run's forward message each step (9 words per
/// ghost: 2–50 kB for 10³–10⁴ spheres per rank) is over the default: in the 2-rank LIGGGHTS
/// benchmark (1,900 spheres, 8.8 kB each way) an exchange took 3.7 µs, against 0.6 µs with a
/// 64 KiB limit (a ping of MPI_Alltoallv, 10⁵ calls), and the ranks' time in the exchanges fell
/// from 1.1–1.3 s to 0.7 s of a 9 s run (docs/mpi.md). So the limit is raised to 64 KiB before
/// MPI starts, unless the user set it (in the environment or by `mpirun --mca`, which exports it
/// the same way). Open MPI 4 names the transport `vader`, 5 `sm`; MPICH reads neither.
fn shared_memory_eager_limit() {
    for var in ["OMPI_MCA_btl_vader_eager_limit", "OMPI_MCA_btl_sm_eager_limit"] {
        if std::env::var_os(var).is_none() {
            // before MPI and before any thread: nothing else reads the environment yet
            std::env::set_var(var, "65536");
        }
    }
}

/// MPI for the life of the process: finalised when dropped (at the end of `main`).
pub struct Session {
    _universe: mpi::environment::Universe,
}

/// Initialises MPI (under `mpirun`, or as a singleton of one rank), installs its ranks for the
/// studies, and makes a panic on any rank abort the job.
pub fn start() -> Result<Session> {
    shared_memory_eager_limit();
    let Some((universe, level)) = mpi::initialize_with_threading(mpi::Threading::Serialized) else {
        bail!("MPI was initialised already");
    };
    if !matches!(level, mpi::Threading::Serialized | mpi::Threading::Multiple) {
        bail!("the MPI library gives the threading level {level:?}; sinter needs Serialized (its runs use threads)");
    }
    let world = universe.world();
    let (rank, size) = (world.rank() as usize, world.size() as usize);
    sinterscale_core::ranks::install(Box::new(WorldRanks { rank, size }));
    if size > 1 {
        let default = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            default(info);
            eprintln!("rank {rank}/{size}: panicked; aborting the MPI job");
            SimpleCommunicator::world().abort(101);
        }));
    }
    Ok(Session { _universe: universe })
}
