//! sinterscale-dem: the discrete element model of a powder in a die (MODEL.md §2).
//!
//! Spheres as flat arrays ([`particles::Particles`]), a die with a controlled punch
//! ([`walls`]), a contact store that keeps per-pair state across neighbour-list rebuilds
//! ([`contacts::ContactStore`]), contact laws behind one trait that receives its context
//! (dt, T, dT/dt) as an argument ([`law::ContactLaw`], [`law::StepContext`]; Hertz–Mindlin with
//! tangential history in [`law::HertzMindlin`]), and a deterministic parallel step made of named,
//! timed stages ([`world::World`]). Packings ([`packing`]), measurements ([`measure`]), outputs
//! (CSV, VTK, checkpoints: [`vtk`], [`checkpoint`]) and the press process of
//! `sinter dem press` ([`press`]) build on these.

pub mod averaging;
pub mod calibrate;
pub mod checkpoint;
pub mod contacts;
pub mod distribution;
pub mod law;
pub mod measure;
pub mod packing;
pub mod particles;
pub mod press;
pub mod sinter;
pub mod sintering;
mod team;
pub mod vtk;
pub mod walls;
pub mod world;

pub use contacts::ContactStore;
pub use law::{ContactForce, ContactGeometry, ContactLaw, ContactState, HertzMindlin, Partner, StepContext};
pub use particles::Particles;
pub use walls::{Die, Punch, PunchControl, Schedule, WallId};
pub use world::{World, WorldParams};
