//! Checkpoints: the complete state of an [`Md`] engine in a small binary file (every f64 as its
//! bits), so that a resumed run continues bit for bit, inside core's checkpoint container (kind
//! `md`: the config hash of the run and a checksum of the state). The neighbour list is not stored; its
//! reference positions and box are, and it is rebuilt from them (the same pairs in the same
//! order, hence the same sums).

use crate::dynamics::{Md, NhState};
use crate::force::{Eam, ForceOutput, Workspace};
use crate::neighbor::NeighborList;
use crate::system::{SimBox, System};
use crate::MdError;
use sinterscale_core::checkpoint::{Checkpoint, ConfigHash};
use sinterscale_core::InputError;
use std::path::Path;
use std::sync::Arc;

const MAGIC: &[u8; 8] = b"SSMDCK01";

struct W(Vec<u8>);
impl W {
    fn u(&mut self, v: u64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn f(&mut self, v: f64) {
        self.u(v.to_bits());
    }
    fn fs(&mut self, v: &[f64]) {
        self.u(v.len() as u64);
        for &x in v {
            self.f(x);
        }
    }
    fn v3(&mut self, v: &[[f64; 3]]) {
        self.u(v.len() as u64);
        for x in v {
            for &c in x {
                self.f(c);
            }
        }
    }
    fn s(&mut self, s: &str) {
        self.u(s.len() as u64);
        self.0.extend_from_slice(s.as_bytes());
    }
    fn bx(&mut self, b: &SimBox) {
        for &c in b.lo.iter().chain(b.len.iter()) {
            self.f(c);
        }
    }
}

struct R<'a> {
    b: &'a [u8],
    k: usize,
    file: &'a Path,
}
impl R<'_> {
    fn err(&self, what: &str) -> MdError {
        MdError::Input(InputError::File { file: self.file.to_path_buf(), message: format!("corrupt or truncated checkpoint ({what})") })
    }
    fn u(&mut self) -> Result<u64, MdError> {
        let s = self.b.get(self.k..self.k + 8).ok_or_else(|| self.err("unexpected end"))?;
        self.k += 8;
        Ok(u64::from_le_bytes(s.try_into().unwrap()))
    }
    fn f(&mut self) -> Result<f64, MdError> {
        Ok(f64::from_bits(self.u()?))
    }
    fn len(&mut self, max: usize) -> Result<usize, MdError> {
        let n = self.u()? as usize;
        if n > max {
            return Err(self.err("array length"));
        }
        Ok(n)
    }
    fn fs(&mut self) -> Result<Vec<f64>, MdError> {
        let n = self.len(self.b.len() / 8)?;
        (0..n).map(|_| self.f()).collect()
    }
    fn v3(&mut self) -> Result<Vec<[f64; 3]>, MdError> {
        let n = self.len(self.b.len() / 24)?;
        (0..n).map(|_| Ok([self.f()?, self.f()?, self.f()?])).collect()
    }
    fn s(&mut self) -> Result<String, MdError> {
        let n = self.len(self.b.len())?;
        let s = self.b.get(self.k..self.k + n).ok_or_else(|| self.err("string"))?;
        self.k += n;
        String::from_utf8(s.to_vec()).map_err(|_| self.err("string"))
    }
    fn bx(&mut self) -> Result<SimBox, MdError> {
        Ok(SimBox { lo: [self.f()?, self.f()?, self.f()?], len: [self.f()?, self.f()?, self.f()?] })
    }
}

/// The container's kind and the version of the state format below.
const KIND: &str = "md";
const PAYLOAD_VERSION: u32 = 1;

/// Writes the engine's state to `path` (atomically), with the hash of the config it runs.
pub fn write_checkpoint(path: &Path, md: &Md, config: ConfigHash) -> Result<(), MdError> {
    Checkpoint::new(KIND, PAYLOAD_VERSION, config, state_bytes(md)).write(path)?;
    Ok(())
}

/// The engine's state as bytes (the container's payload).
fn state_bytes(md: &Md) -> Vec<u8> {
    let mut w = W(Vec::with_capacity(md.sys.len() * 120 + 1024));
    w.0.extend_from_slice(MAGIC);
    w.u(md.step);
    w.f(md.time_ps);
    let s = &md.sys;
    w.bx(&s.bx);
    w.u(s.ntypes() as u64);
    for t in 0..s.ntypes() {
        w.s(&s.type_names[t]);
        w.f(s.type_mass[t]);
    }
    w.u(s.len() as u64);
    for i in 0..s.len() {
        w.u(s.id[i]);
        w.u(s.typ[i] as u64);
        for &c in &s.image[i] {
            w.u(c as i64 as u64);
        }
    }
    w.v3(&s.x);
    w.v3(&s.v);
    w.v3(&s.f);
    w.f(md.nl.cutoff);
    w.f(md.nl.skin);
    w.u(md.nl.builds);
    w.u(md.nl.sort as u64);
    w.v3(&md.nl.x_ref);
    w.bx(&md.nl.box_ref.unwrap_or(s.bx));
    w.f(md.last.energy);
    w.fs(&md.last.virial);
    w.u(md.ev_valid as u64);
    w.fs(&md.nh.to_vec());
    w.s(&md.eam.tables.file.display().to_string());
    w.0
}

/// Restores an engine from a checkpoint; `eam` must be the potential the run used (its types
/// are checked against the checkpoint's).
pub fn read_checkpoint(path: &Path, eam: Arc<Eam>) -> Result<Md, MdError> {
    Ok(read_checkpoint_with_config(path, eam)?.0)
}

/// As [`read_checkpoint`], also returning the hash of the config the checkpoint was made with.
pub fn read_checkpoint_with_config(path: &Path, eam: Arc<Eam>) -> Result<(Md, ConfigHash), MdError> {
    let c = Checkpoint::read(path, KIND)?;
    if c.payload_version != PAYLOAD_VERSION {
        return Err(MdError::Input(InputError::File {
            file: path.to_path_buf(),
            message: format!("MD state format {}; this build reads {PAYLOAD_VERSION}", c.payload_version),
        }));
    }
    Ok((from_state_bytes(&c.payload, path, eam)?, c.config_hash))
}

fn from_state_bytes(b: &[u8], path: &Path, eam: Arc<Eam>) -> Result<Md, MdError> {
    let mut r = R { b, k: 8, file: path };
    if b.len() < 8 || &b[..8] != MAGIC {
        return Err(r.err("not a sinterscale MD checkpoint"));
    }
    let step = r.u()?;
    let time_ps = r.f()?;
    let bx = r.bx()?;
    let nt = r.len(1 << 16)?;
    let mut names = Vec::new();
    let mut masses = Vec::new();
    for _ in 0..nt {
        names.push(r.s()?);
        masses.push(r.f()?);
    }
    let mut sys = System::new(bx, names, masses);
    let n = r.len(b.len() / 40)?;
    for _ in 0..n {
        let id = r.u()?;
        let typ = r.u()?;
        if typ as usize >= nt {
            return Err(r.err("atom type"));
        }
        let im = [r.u()? as i64 as i32, r.u()? as i64 as i32, r.u()? as i64 as i32];
        sys.push_with_id(id, typ as u32, [0.0; 3]);
        *sys.image.last_mut().unwrap() = im;
    }
    sys.x = r.v3()?;
    sys.v = r.v3()?;
    sys.f = r.v3()?;
    if sys.x.len() != n || sys.v.len() != n || sys.f.len() != n {
        return Err(r.err("array sizes"));
    }
    let cutoff = r.f()?;
    let skin = r.f()?;
    let builds = r.u()?;
    let sort = r.u()? != 0;
    let x_ref = r.v3()?;
    let box_ref = r.bx()?;
    let energy = r.f()?;
    let v = r.fs()?;
    let virial: [f64; 6] = v.try_into().map_err(|_| r.err("virial"))?;
    let ev_valid = r.u()? != 0;
    let nh = NhState::from_slice(&r.fs()?).ok_or_else(|| r.err("integrator state"))?;
    let _pot = r.s()?;
    if eam.type_elem().len() != nt {
        return Err(MdError::Invalid(format!("checkpoint has {nt} atom types, the potential is bound to {}", eam.type_elem().len())));
    }
    if (eam.cutoff() - cutoff).abs() > 0.0 {
        return Err(MdError::Invalid(format!("checkpoint was written with cutoff {cutoff} Å, this potential has {}", eam.cutoff())));
    }
    let mut nl = NeighborList::new(cutoff, skin);
    nl.sort = sort;
    nl.builds = builds;
    nl.restore(x_ref, box_ref)?;
    Ok(Md { sys, eam, nl, ws: Workspace::default(), step, time_ps, last: ForceOutput { energy, virial }, ev_valid, nh })
}
