//! MPI for `sinter` (cargo feature `mpi`, the `mpi` crate over Open MPI or MPICH): the ranks of
//! `mpirun -np N sinter …` for the studies that spread their runs ([`sinterscale_core::ranks`]).
//!
//! The rsmpi crate is used rather than raw FFI: it finds the MPI library (mpicc or pkg-config)
//! and gives typed collectives. Only two calls are made: an all-gather of one byte per rank at
//! each meeting, and `MPI_Abort` when a rank panics (so the others do not wait for it forever).
//! The studies call the meeting from one thread at a time (whichever rayon worker runs the
//! command), hence MPI's `Serialized` threading level.

use anyhow::{bail, Result};
use mpi::topology::SimpleCommunicator;
use mpi::traits::*;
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
}

/// MPI for the life of the process: finalised when dropped (at the end of `main`).
pub struct Session {
    _universe: mpi::environment::Universe,
}

/// Initialises MPI (under `mpirun`, or as a singleton of one rank), installs its ranks for the
/// studies, and makes a panic on any rank abort the job.
pub fn start() -> Result<Session> {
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
