//! Checkpoints: the whole state of a world (particles, walls, punch and its controller, the
//! pair list with every contact's state and last result, the wall histories and the neighbour
//! reference positions) in a little-endian binary payload, so that a run resumed from it
//! continues bit for bit; files are core's checkpoint container (kind `dem`: the hash of the
//! config the run was made with and a checksum of the payload). The contact law's parameters are
//! not stored: the caller builds the same law.

use crate::engine::cell::{AxisControl, PeriodicCell};
use crate::engine::walls::{Die, Punch, PunchControl, Schedule};
use crate::engine::world::{WallOut, World, WorldParams};
use crate::laws::PairOut;
use crate::laws::{ContactLaw, ContactState};
use glam::DVec3;
use sinterscale_core::checkpoint::{Checkpoint, ConfigHash};
use sinterscale_core::InputError;
use std::io::Write;
use std::path::Path;

const MAGIC: &[u8; 16] = b"SINTERSCALE-DEM2";

/// The payload's writer: little-endian words into any sink; the first error is kept (and the
/// rest of the writes skipped) so that the encoder reads as a list of fields.
struct W<'a> {
    out: &'a mut dyn Write,
    err: Option<std::io::Error>,
}
impl W<'_> {
    fn bytes(&mut self, b: &[u8]) {
        if self.err.is_none() {
            if let Err(e) = self.out.write_all(b) {
                self.err = Some(e);
            }
        }
    }
    fn u8(&mut self, v: u8) {
        self.bytes(&[v]);
    }
    fn u32(&mut self, v: u32) {
        self.bytes(&v.to_le_bytes());
    }
    fn u64(&mut self, v: u64) {
        self.bytes(&v.to_le_bytes());
    }
    fn f64(&mut self, v: f64) {
        self.bytes(&v.to_le_bytes());
    }
    fn v3(&mut self, v: DVec3) {
        self.f64(v.x);
        self.f64(v.y);
        self.f64(v.z);
    }
    fn str(&mut self, s: &str) {
        self.u64(s.len() as u64);
        self.bytes(s.as_bytes());
    }
    fn vf(&mut self, v: &[f64]) {
        self.u64(v.len() as u64);
        v.iter().for_each(|&x| self.f64(x));
    }
    fn vv(&mut self, v: &[DVec3]) {
        self.u64(v.len() as u64);
        v.iter().for_each(|&x| self.v3(x));
    }
    fn vu32(&mut self, v: &[u32]) {
        self.u64(v.len() as u64);
        v.iter().for_each(|&x| self.u32(x));
    }
    /// Law states as `vf` of their packed words, `WORDS` each, one state at a time.
    fn states<S: ContactState>(&mut self, states: &[S]) {
        self.u64((states.len() * S::WORDS) as u64);
        let mut words = Vec::with_capacity(S::WORDS);
        for s in states {
            words.clear();
            s.pack(&mut words);
            if words.len() != S::WORDS && self.err.is_none() {
                self.err = Some(std::io::Error::other(format!("a contact state packed {} words, not {}", words.len(), S::WORDS)));
            }
            words.iter().for_each(|&x| self.f64(x));
        }
    }
    fn schedule(&mut self, s: &Schedule) {
        self.u64(s.points.len() as u64);
        for &(t, y) in &s.points {
            self.f64(t);
            self.f64(y);
        }
    }
}

struct R<'a>(&'a [u8]);
impl R<'_> {
    fn take(&mut self, n: usize) -> Result<&[u8], String> {
        if self.0.len() < n {
            return Err("truncated".into());
        }
        let (a, b) = self.0.split_at(n);
        self.0 = b;
        Ok(a)
    }
    fn u8(&mut self) -> Result<u8, String> {
        Ok(self.take(1)?[0])
    }
    fn u32(&mut self) -> Result<u32, String> {
        Ok(u32::from_le_bytes(self.take(4)?.try_into().unwrap()))
    }
    fn u64(&mut self) -> Result<u64, String> {
        Ok(u64::from_le_bytes(self.take(8)?.try_into().unwrap()))
    }
    fn f64(&mut self) -> Result<f64, String> {
        Ok(f64::from_le_bytes(self.take(8)?.try_into().unwrap()))
    }
    fn v3(&mut self) -> Result<DVec3, String> {
        Ok(DVec3::new(self.f64()?, self.f64()?, self.f64()?))
    }
    fn len(&mut self, per: usize) -> Result<usize, String> {
        let n = self.u64()? as usize;
        if n.saturating_mul(per) > self.0.len() {
            return Err("truncated".into());
        }
        Ok(n)
    }
    fn str(&mut self) -> Result<String, String> {
        let n = self.len(1)?;
        String::from_utf8(self.take(n)?.to_vec()).map_err(|_| "bad string".to_string())
    }
    fn vf(&mut self) -> Result<Vec<f64>, String> {
        let n = self.len(8)?;
        (0..n).map(|_| self.f64()).collect()
    }
    fn vv(&mut self) -> Result<Vec<DVec3>, String> {
        let n = self.len(24)?;
        (0..n).map(|_| self.v3()).collect()
    }
    fn vu32(&mut self) -> Result<Vec<u32>, String> {
        let n = self.len(4)?;
        (0..n).map(|_| self.u32()).collect()
    }
    fn schedule(&mut self) -> Result<Schedule, String> {
        let n = self.len(16)?;
        let pts = (0..n).map(|_| Ok((self.f64()?, self.f64()?))).collect::<Result<Vec<_>, String>>()?;
        Schedule::new(pts)
    }
}

/// Serialises the world (and `extra`, a caller's own JSON, e.g. the process stage) to bytes.
pub fn to_bytes<L: ContactLaw>(w: &World<L>, extra: &serde_json::Value) -> Vec<u8> {
    // reserved at its size (an upper bound), so that the payload is not copied while it grows
    let extra = extra.to_string();
    let (n, np, sw) = (w.particles.len(), w.contacts.len(), 8 * L::State::WORDS);
    let mut b = Vec::with_capacity(4096 + extra.len() + n * (296 + 3 * sw) + np * (80 + sw));
    write_payload(w, &extra, &mut b).expect("writing to memory");
    b
}

/// Writes the payload of [`to_bytes`] (with `extra` as JSON text) into `out`.
fn write_payload<L: ContactLaw>(w: &World<L>, extra: &str, out: &mut dyn Write) -> std::io::Result<()> {
    let mut buffered = std::io::BufWriter::with_capacity(1 << 16, out);
    let mut o = W { out: &mut buffered, err: None };
    o.bytes(MAGIC);
    o.str(w.law.name());
    o.u32(L::State::WORDS as u32);
    o.str(extra);
    let p = &w.particles;
    o.vv(&p.pos);
    o.vv(&p.vel);
    o.vv(&p.omega);
    o.vf(&p.radius);
    o.vf(&p.mass);
    o.vf(&p.inv_mass);
    o.vf(&p.inertia);
    o.vf(&p.inv_inertia);
    o.vv(&p.force);
    o.vv(&p.torque);
    o.vu32(&p.material.iter().map(|&m| m as u32).collect::<Vec<_>>());
    o.vu32(&p.id);
    // die and punch
    o.f64(w.die.bottom_z);
    o.f64(w.die.radius);
    o.u32(w.die.material as u32);
    match &w.die.punch {
        None => o.u8(0),
        Some(pu) => {
            o.u8(1);
            o.f64(pu.z);
            o.f64(pu.v);
            o.f64(pu.force);
            match &pu.control {
                PunchControl::Velocity { v } => {
                    o.u8(0);
                    o.f64(*v);
                }
                PunchControl::Force { force, mass } => {
                    o.u8(1);
                    o.schedule(force);
                    o.f64(*mass);
                }
                PunchControl::Servo { pressure, kp, v_max } => {
                    o.u8(2);
                    o.schedule(pressure);
                    o.f64(*kp);
                    o.f64(*v_max);
                }
            }
        }
    }
    o.f64(w.params.dt);
    o.v3(w.params.gravity);
    o.f64(w.params.skin);
    o.f64(w.params.mass_scale);
    o.f64(w.time);
    o.u64(w.step);
    o.f64(w.temperature);
    o.f64(w.dtemperature_dt);
    o.vv(&w.ref_pos);
    o.u64(w.rebuilds);
    o.u64(w.lost_states);
    // contacts
    let c = &w.contacts;
    // every per-pair array goes out as it is encoded, never copied whole (the same bytes as
    // `vu32`/`vf` of the flattened arrays: the checkpoint's peak memory was these copies)
    o.u64(2 * c.pairs.len() as u64);
    c.pairs.iter().for_each(|p| {
        o.u32(p[0]);
        o.u32(p[1]);
    });
    o.states(&c.state);
    o.u64(c.out.len() as u64);
    for po in &c.out {
        o.v3(po.f);
        o.v3(po.c);
        o.f64(po.h);
    }
    o.u64(c.live.len() as u64);
    c.live.iter().for_each(|&l| o.u32(l as u32));
    o.vu32(&c.first);
    o.vu32(&c.second_off);
    o.vu32(&c.second);
    o.states(&w.wall_state);
    o.u64(w.wall_out.len() as u64);
    for wo in &w.wall_out {
        o.v3(wo.bottom);
        o.v3(wo.cylinder);
        o.f64(wo.cylinder_normal);
        o.v3(wo.punch);
        o.u8(wo.touching);
    }
    let (fv, nr) = w.flags();
    o.u8(fv as u8);
    o.u8(nr as u8);
    // the periodic box (absent in a die world's checkpoint, as before it existed)
    if let Some(c) = &w.cell {
        o.u8(1);
        o.v3(c.lengths);
        o.v3(c.velocity);
        for a in &c.control {
            match *a {
                AxisControl::StrainRate(d) => {
                    o.u8(0);
                    o.f64(d);
                }
                AxisControl::Stress(s) => {
                    o.u8(1);
                    o.f64(s);
                }
            }
        }
        o.v3(c.mass);
        c.stress.iter().flatten().for_each(|&x| o.f64(x));
        o.v3(c.ref_lengths);
        o.f64(c.list_reach);
    }
    if let Some(e) = o.err.take() {
        return Err(e);
    }
    buffered.flush()
}

const KIND: &str = "dem";
const PAYLOAD_VERSION: u32 = 2;

/// Writes a checkpoint atomically, with the hash of the config the run was made with. The payload
/// goes to the file as it is encoded (twice: its checksum first), never whole in memory.
pub fn save<L: ContactLaw>(path: &Path, w: &World<L>, extra: &serde_json::Value, config: ConfigHash) -> Result<(), InputError> {
    let extra = extra.to_string();
    sinterscale_core::checkpoint::write_streamed(path, KIND, PAYLOAD_VERSION, config, &|out| write_payload(w, &extra, out))
}

/// Reads a checkpoint into a world with the contact law `law` (which must be the law that wrote
/// it); returns the world and the caller's `extra` JSON.
pub fn load<L: ContactLaw>(path: &Path, law: L) -> Result<(World<L>, serde_json::Value), InputError> {
    load_with_config(path, law).map(|(w, e, _)| (w, e))
}

/// As [`load`], also returning the hash of the config the checkpoint was made with.
pub fn load_with_config<L: ContactLaw>(path: &Path, law: L) -> Result<(World<L>, serde_json::Value, ConfigHash), InputError> {
    let bad = |m: String| InputError::File { file: path.to_path_buf(), message: format!("not a usable DEM checkpoint: {m}") };
    let c = Checkpoint::read(path, KIND).map_err(|e| match e {
        InputError::File { message, .. } => bad(message),
        e => e,
    })?;
    if c.payload_version != PAYLOAD_VERSION {
        return Err(bad(format!("state format {}; this build reads {PAYLOAD_VERSION}", c.payload_version)));
    }
    let (w, extra) = from_bytes(&c.payload, law).map_err(bad)?;
    Ok((w, extra, c.config_hash))
}

pub fn from_bytes<L: ContactLaw>(bytes: &[u8], law: L) -> Result<(World<L>, serde_json::Value), String> {
    let mut r = R(bytes);
    if r.take(16)? != MAGIC {
        return Err("wrong magic (not written by sinterscale-dem)".into());
    }
    let name = r.str()?;
    if name != law.name() {
        return Err(format!("written with contact law {name:?}, resumed with {:?}", law.name()));
    }
    let words = r.u32()? as usize;
    if words != L::State::WORDS {
        return Err(format!("contact state has {words} words, the law expects {}", L::State::WORDS));
    }
    let extra: serde_json::Value = serde_json::from_str(&r.str()?).map_err(|e| e.to_string())?;
    let mut p = crate::engine::particles::Particles::new();
    p.pos = r.vv()?;
    p.vel = r.vv()?;
    p.omega = r.vv()?;
    p.radius = r.vf()?;
    p.mass = r.vf()?;
    p.inv_mass = r.vf()?;
    p.inertia = r.vf()?;
    p.inv_inertia = r.vf()?;
    p.force = r.vv()?;
    p.torque = r.vv()?;
    p.material = r.vu32()?.into_iter().map(|m| m as u16).collect();
    p.id = r.vu32()?;
    let n = p.pos.len();
    for (name, len) in [("vel", p.vel.len()), ("radius", p.radius.len()), ("mass", p.mass.len()), ("id", p.id.len())] {
        if len != n {
            return Err(format!("particle array {name} has {len} entries, expected {n}"));
        }
    }
    let mut die = Die::new(1.0);
    die.bottom_z = r.f64()?;
    die.radius = r.f64()?;
    die.material = r.u32()? as u16;
    if r.u8()? == 1 {
        let (z, v, force) = (r.f64()?, r.f64()?, r.f64()?);
        let control = match r.u8()? {
            0 => PunchControl::Velocity { v: r.f64()? },
            1 => PunchControl::Force { force: r.schedule()?, mass: r.f64()? },
            2 => PunchControl::Servo { pressure: r.schedule()?, kp: r.f64()?, v_max: r.f64()? },
            t => return Err(format!("unknown punch control {t}")),
        };
        die.punch = Some(Punch { z, v, control, force });
    }
    let params = WorldParams { dt: r.f64()?, gravity: r.v3()?, skin: r.f64()?, mass_scale: r.f64()? };
    if !(params.mass_scale.is_finite() && params.mass_scale > 0.0) {
        return Err("bad mass scale".into());
    }
    // masses are stored scaled: build with factor 1 and restore the factor afterwards
    let mut w = World::new(p, die, law, WorldParams { mass_scale: 1.0, ..params.clone() });
    w.params = params;
    w.time = r.f64()?;
    w.step = r.u64()?;
    w.temperature = r.f64()?;
    w.dtemperature_dt = r.f64()?;
    w.ref_pos = r.vv()?;
    w.rebuilds = r.u64()?;
    w.lost_states = r.u64()?;
    let flat = r.vu32()?;
    let pairs: Vec<[u32; 2]> = flat.chunks_exact(2).map(|c| [c[0], c[1]]).collect();
    let sw = r.vf()?;
    if sw.len() != pairs.len() * words {
        return Err("contact state size mismatch".into());
    }
    let state: Vec<L::State> =
        if words == 0 { vec![L::State::default(); pairs.len()] } else { sw.chunks_exact(words).map(L::State::unpack).collect() };
    let no = r.len(56)?;
    let mut out = Vec::with_capacity(no);
    for _ in 0..no {
        out.push(PairOut { f: r.v3()?, c: r.v3()?, h: r.f64()? });
    }
    let live: Vec<u8> = r.vu32()?.into_iter().map(|l| (l != 0) as u8).collect();
    let (first, second_off, second) = (r.vu32()?, r.vu32()?, r.vu32()?);
    // a world written before its first pair-list build has the empty store's offsets, `[0]`
    let unbuilt = pairs.is_empty() && first == [0] && second_off == [0];
    if out.len() != pairs.len()
        || live.len() != pairs.len()
        || (!unbuilt && (first.len() != n + 1 || second_off.len() != n + 1))
        || second.len() != pairs.len()
    {
        return Err("contact list size mismatch".into());
    }
    if pairs.iter().any(|p| p[0] as usize >= n || p[1] as usize >= n) || second.iter().any(|&k| k as usize >= pairs.len()) {
        return Err("contact index out of range".into());
    }
    if first.iter().chain(&second_off).any(|&k| k as usize > pairs.len())
        || first.windows(2).any(|w| w[0] > w[1])
        || second_off.windows(2).any(|w| w[0] > w[1])
    {
        return Err("contact offsets out of range".into());
    }
    w.contacts.pairs = pairs;
    w.contacts.state = state;
    w.contacts.out = out;
    w.contacts.live = live;
    w.contacts.first = first;
    w.contacts.second_off = second_off;
    w.contacts.second = second;
    let ws = r.vf()?;
    if ws.len() != n * crate::engine::walls::N_WALLS * words {
        return Err("wall state size mismatch".into());
    }
    if words > 0 {
        w.wall_state = ws.chunks_exact(words).map(L::State::unpack).collect();
    }
    let nw = r.len(73)?;
    if nw != n {
        return Err("wall output size mismatch".into());
    }
    w.wall_out = (0..nw)
        .map(|_| Ok(WallOut { bottom: r.v3()?, cylinder: r.v3()?, cylinder_normal: r.f64()?, punch: r.v3()?, touching: r.u8()? }))
        .collect::<Result<_, String>>()?;
    if w.ref_pos.len() != n && !w.ref_pos.is_empty() {
        return Err("reference positions size mismatch".into());
    }
    let (fv, nr) = (r.u8()? != 0, r.u8()? != 0);
    w.set_flags(fv, nr || w.ref_pos.len() != n);
    if !r.0.is_empty() {
        if r.u8()? != 1 {
            return Err("unknown section after the world".into());
        }
        let mut c = PeriodicCell::new(r.v3()?);
        c.velocity = r.v3()?;
        for a in 0..3 {
            c.control[a] = match r.u8()? {
                0 => AxisControl::StrainRate(r.f64()?),
                1 => AxisControl::Stress(r.f64()?),
                t => return Err(format!("unknown cell control {t}")),
            };
        }
        c.mass = r.v3()?;
        for row in c.stress.iter_mut() {
            for x in row.iter_mut() {
                *x = r.f64()?;
            }
        }
        c.ref_lengths = r.v3()?;
        c.list_reach = r.f64()?;
        if !(c.lengths.min_element() > 0.0 && c.lengths.is_finite()) {
            return Err("bad periodic box".into());
        }
        w.cell = Some(c);
    }
    if !r.0.is_empty() {
        return Err("trailing bytes".into());
    }
    Ok((w, extra))
}
