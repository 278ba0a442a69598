//! The DEM engine: particles, walls, contacts and the time step, independent of any process.
//!
//! A process (pressing, hot pressing, a periodic cell to come) builds a [`world::World`] with a
//! contact law, steps it with [`world::World::run`] and reads it through [`measure`] and
//! [`averaging`]; [`checkpoint`] stores and restores its whole state bit for bit.

pub mod averaging;
pub mod cell;
pub mod checkpoint;
pub mod contacts;
pub mod decomposed;
pub mod domain;
pub mod measure;
pub mod particles;
pub(crate) mod team;
pub mod walls;
pub mod world;
