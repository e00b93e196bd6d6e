//! The high-level commander's trajectory memory and uploaded trajectories: a 4096-byte
//! memory the host writes through the memory service (type TRAJ), 31 trajectory
//! definitions (`DEFINE_TRAJECTORY`: offset and piece count in that memory), and the
//! evaluation of a started trajectory of poly4d pieces.
//!
//! Facts (bitcraze/crazyflie-firmware, `crtp_commander_high_level.c`, `pptraj.h/.c`,
//! `planner.c`; cflib `mem/trajectory_memory.py`): `TRAJECTORY_MEMORY_SIZE` 4096,
//! `NUM_TRAJECTORY_DEFINITIONS` 31; a poly4d piece is 33 little-endian f32: 8 polynomial
//! coefficients (c0 + c1 t + … + c7 t⁷, t in s from the piece start) for x, y, z (m) and yaw
//! (rad), then its duration (s) — 132 bytes. A started trajectory is stretched by
//! `timescale` (each piece lasts duration × timescale: > 1 is slower, `pptraj.c`
//! piecewise_eval), optionally reversed, and with relative position
//! (shifted so it starts at the current position) and relative yaw (rotated about z so it
//! starts at the current yaw). Compressed trajectories (type 1) are not flown (ENOEXEC).
//!
//! World frame, SI units; time in s of the firmware clock.

/// Bytes of the trajectory memory.
pub const MEMORY_BYTES: usize = 4096;
/// Trajectory definitions the firmware keeps.
pub const DEFINITIONS: usize = 31;
const PIECE_BYTES: usize = 33 * 4;
const LOCATION_MEM: u8 = 1;
const TYPE_POLY4D: u8 = 0;
const ENOEXEC: u8 = 8;

/// One poly4d piece: coefficients per axis (x, y, z, yaw) and duration, s.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Piece {
    pub coef: [[f64; 8]; 4],
    pub duration_s: f64,
}

impl Piece {
    fn parse(b: &[u8]) -> Option<Self> {
        let f = |i: usize| -> Option<f64> {
            let w: [u8; 4] = b.get(i * 4..i * 4 + 4)?.try_into().ok()?;
            Some(f32::from_le_bytes(w) as f64)
        };
        let mut coef = [[0.0; 8]; 4];
        for (axis, row) in coef.iter_mut().enumerate() {
            for (k, c) in row.iter_mut().enumerate() {
                *c = f(axis * 8 + k)?;
            }
        }
        Some(Self {
            coef,
            duration_s: f(32)?,
        })
    }

    /// Value, first and second derivative of `axis` at local time `t_s`.
    fn eval(&self, axis: usize, t_s: f64) -> (f64, f64, f64) {
        let c = &self.coef[axis];
        let (mut p, mut v, mut a) = (0.0, 0.0, 0.0);
        for k in (0..8).rev() {
            p = p * t_s + c[k];
        }
        for k in (1..8).rev() {
            v = v * t_s + k as f64 * c[k];
        }
        for k in (2..8).rev() {
            a = a * t_s + (k * (k - 1)) as f64 * c[k];
        }
        (p, v, a)
    }
}

/// Where a trajectory is and how it moves at one instant.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TrajPoint {
    pub position_m: [f64; 3],
    pub velocity_mps: [f64; 3],
    pub acceleration_mps2: [f64; 3],
    pub yaw_rad: f64,
    pub yaw_rate_rps: f64,
}

/// A started trajectory (pieces copied out of the memory at start, as the firmware
/// points at them; a later upload does not change a running trajectory here).
#[derive(Clone, Debug, PartialEq)]
pub struct RunningTrajectory {
    pieces: Vec<Piece>,
    t0_s: f64,
    timescale: f64,
    reversed: bool,
    /// Added to the position after rotation.
    shift_m: [f64; 3],
    /// Rotation about z applied to position and yaw, rad.
    rotate_rad: f64,
}

impl RunningTrajectory {
    /// Total duration in trajectory time, s.
    fn length_s(&self) -> f64 {
        self.pieces.iter().map(|p| p.duration_s.max(0.0)).sum()
    }

    /// Duration in firmware time, s.
    pub fn duration_s(&self) -> f64 {
        self.length_s() * self.timescale
    }

    pub fn finished(&self, now_s: f64) -> bool {
        now_s - self.t0_s >= self.duration_s()
    }

    /// The unshifted trajectory at trajectory time `t` (clamped to its ends).
    fn raw(&self, t: f64) -> TrajPoint {
        let mut t = t.clamp(0.0, self.length_s());
        // `start` never builds an empty trajectory; an empty one would sit at the origin.
        let mut piece = match self.pieces.last() {
            Some(p) => p,
            None => return TrajPoint::default(),
        };
        for p in &self.pieces {
            let d = p.duration_s.max(0.0);
            if t <= d {
                piece = p;
                break;
            }
            t -= d;
        }
        let t = t.min(piece.duration_s.max(0.0));
        let ax: [(f64, f64, f64); 4] = std::array::from_fn(|i| piece.eval(i, t));
        TrajPoint {
            position_m: [ax[0].0, ax[1].0, ax[2].0],
            velocity_mps: [ax[0].1, ax[1].1, ax[2].1],
            acceleration_mps2: [ax[0].2, ax[1].2, ax[2].2],
            yaw_rad: ax[3].0,
            yaw_rate_rps: ax[3].1,
        }
    }

    /// The setpoint at firmware time `now_s`.
    pub fn eval(&self, now_s: f64) -> TrajPoint {
        // Trajectory time runs 1/timescale as fast as firmware time.
        let ts = 1.0 / self.timescale;
        let elapsed = ((now_s - self.t0_s) * ts).max(0.0);
        let (t, sign) = if self.reversed {
            (self.length_s() - elapsed, -1.0)
        } else {
            (elapsed, 1.0)
        };
        let mut p = self.raw(t);
        // Time scaling and reversal: d/dt_fw = sign·ts·d/dt.
        for i in 0..3 {
            p.velocity_mps[i] *= sign * ts;
            p.acceleration_mps2[i] *= ts * ts;
        }
        p.yaw_rate_rps *= sign * ts;
        let (s, c) = self.rotate_rad.sin_cos();
        let rot = |v: [f64; 3]| [c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]];
        let pos = rot(p.position_m);
        TrajPoint {
            position_m: std::array::from_fn(|i| pos[i] + self.shift_m[i]),
            velocity_mps: rot(p.velocity_mps),
            acceleration_mps2: rot(p.acceleration_mps2),
            yaw_rad: p.yaw_rad + self.rotate_rad,
            yaw_rate_rps: p.yaw_rate_rps,
        }
    }
}

#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Definition {
    location: u8,
    kind: u8,
    offset: u32,
    n_pieces: u8,
}

/// The trajectory memory and definitions of one virtual Crazyflie.
#[derive(Clone, Debug)]
pub struct Trajectories {
    memory: Vec<u8>,
    defs: [Option<Definition>; DEFINITIONS],
}

impl Default for Trajectories {
    fn default() -> Self {
        Self {
            memory: vec![0; MEMORY_BYTES],
            defs: [None; DEFINITIONS],
        }
    }
}

/// How a trajectory is started (START_TRAJECTORY / START_TRAJECTORY_2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StartRequest {
    pub id: u8,
    pub timescale: f64,
    pub reversed: bool,
    pub relative_position: bool,
    pub relative_yaw: bool,
}

impl Trajectories {
    /// Memory read: `None` (EIO) when the range leaves the memory.
    pub fn read(&self, addr: u32, len: usize) -> Option<&[u8]> {
        let start = addr as usize;
        self.memory.get(start..start.checked_add(len)?)
    }

    /// Memory write: `false` (EIO) when the range leaves the memory.
    pub fn write(&mut self, addr: u32, data: &[u8]) -> bool {
        let start = addr as usize;
        match start
            .checked_add(data.len())
            .and_then(|end| self.memory.get_mut(start..end))
        {
            Some(dst) => {
                dst.copy_from_slice(data);
                true
            }
            None => false,
        }
    }

    /// DEFINE_TRAJECTORY: 0, or ENOEXEC for an id past the table.
    pub fn define(&mut self, id: u8, location: u8, kind: u8, offset: u32, n_pieces: u8) -> u8 {
        match self.defs.get_mut(id as usize) {
            Some(slot) => {
                *slot = Some(Definition {
                    location,
                    kind,
                    offset,
                    n_pieces,
                });
                0
            }
            None => ENOEXEC,
        }
    }

    /// Start trajectory `req.id` at `now_s` from the current pose (position m, yaw rad).
    /// `Ok(None)` for an id that is undefined or not a poly4d in memory (the firmware
    /// accepts such a start and does nothing), `Err(code)` for a refused one.
    pub fn start(
        &self,
        req: &StartRequest,
        now_s: f64,
        pos_m: [f64; 3],
        yaw_rad: f64,
    ) -> Result<Option<RunningTrajectory>, u8> {
        let Some(Some(def)) = self.defs.get(req.id as usize) else {
            return Ok(None);
        };
        if def.location != LOCATION_MEM {
            return Ok(None);
        }
        if def.kind != TYPE_POLY4D {
            // Compressed trajectories are not modelled.
            return Err(ENOEXEC);
        }
        let mut pieces = Vec::with_capacity(def.n_pieces as usize);
        for i in 0..def.n_pieces as usize {
            let at = def.offset as usize + i * PIECE_BYTES;
            match self.memory.get(at..at + PIECE_BYTES).and_then(Piece::parse) {
                Some(p) if p.coef.iter().flatten().all(|c| c.is_finite()) => pieces.push(p),
                _ => return Err(ENOEXEC),
            }
        }
        let timescale = if req.timescale.is_finite() && req.timescale > 0.0 {
            req.timescale
        } else {
            return Err(ENOEXEC);
        };
        if pieces.is_empty() || !pieces.iter().all(|p| p.duration_s.is_finite()) {
            return Err(ENOEXEC);
        }
        let mut run = RunningTrajectory {
            pieces,
            t0_s: now_s,
            timescale,
            reversed: req.reversed,
            shift_m: [0.0; 3],
            rotate_rad: 0.0,
        };
        let start = run.eval(now_s);
        if req.relative_yaw {
            run.rotate_rad = yaw_rad - start.yaw_rad;
        }
        if req.relative_position {
            let rotated = run.eval(now_s).position_m;
            run.shift_m = std::array::from_fn(|i| pos_m[i] - rotated[i]);
        }
        Ok(Some(run))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A piece moving x by `c1·t` (and z constant at `z`) for `d` s.
    fn piece_bytes(c1: f32, z: f32, d: f32) -> Vec<u8> {
        let mut v = [0f32; 33];
        v[1] = c1;
        v[16] = z;
        v[32] = d;
        v.iter().flat_map(|f| f.to_le_bytes()).collect()
    }

    fn upload(t: &mut Trajectories) {
        let mut bytes = piece_bytes(1.0, 1.0, 2.0);
        // Second piece starts where the first ends: x = 2 + 0.5 t.
        let mut second = [0f32; 33];
        second[0] = 2.0;
        second[1] = 0.5;
        second[16] = 1.0;
        second[32] = 2.0;
        bytes.extend(second.iter().flat_map(|f| f.to_le_bytes()));
        for (i, chunk) in bytes.chunks(24).enumerate() {
            assert!(t.write((i * 24) as u32, chunk));
        }
        assert_eq!(t.define(3, 1, 0, 0, 2), 0);
    }

    #[test]
    fn evaluates_pieces_in_sequence_with_timescale_and_reversal() {
        let mut t = Trajectories::default();
        upload(&mut t);
        let req = StartRequest {
            id: 3,
            timescale: 1.0,
            reversed: false,
            relative_position: false,
            relative_yaw: false,
        };
        let run = t.start(&req, 10.0, [0.0; 3], 0.0).unwrap().unwrap();
        assert_eq!(run.duration_s(), 4.0);
        let p = run.eval(11.0);
        assert!((p.position_m[0] - 1.0).abs() < 1e-6 && (p.velocity_mps[0] - 1.0).abs() < 1e-6);
        let p = run.eval(13.0);
        assert!((p.position_m[0] - 2.5).abs() < 1e-6 && (p.velocity_mps[0] - 0.5).abs() < 1e-6);
        assert!((run.eval(20.0).position_m[0] - 3.0).abs() < 1e-6);
        assert!(run.finished(14.0) && !run.finished(13.9));
        // Timescale 2: twice as long, half the velocity.
        let slow = t
            .start(
                &StartRequest {
                    timescale: 2.0,
                    ..req
                },
                0.0,
                [0.0; 3],
                0.0,
            )
            .unwrap()
            .unwrap();
        assert_eq!(slow.duration_s(), 8.0);
        assert!((slow.eval(2.0).velocity_mps[0] - 0.5).abs() < 1e-6);
        // Reversed: starts at the end, moving backwards.
        let back = t
            .start(
                &StartRequest {
                    reversed: true,
                    ..req
                },
                0.0,
                [0.0; 3],
                0.0,
            )
            .unwrap()
            .unwrap();
        assert!((back.eval(0.0).position_m[0] - 3.0).abs() < 1e-6);
        assert!((back.eval(1.0).velocity_mps[0] + 0.5).abs() < 1e-6);
    }

    #[test]
    fn relative_start_shifts_and_rotates() {
        let mut t = Trajectories::default();
        upload(&mut t);
        let req = StartRequest {
            id: 3,
            timescale: 1.0,
            reversed: false,
            relative_position: true,
            relative_yaw: true,
        };
        let yaw = std::f64::consts::FRAC_PI_2;
        let run = t.start(&req, 0.0, [1.0, 1.0, 0.5], yaw).unwrap().unwrap();
        let p0 = run.eval(0.0);
        assert!((p0.position_m[0] - 1.0).abs() < 1e-6);
        assert!((p0.position_m[2] - 0.5).abs() < 1e-6);
        // +x of the trajectory becomes +y of the world after a quarter turn.
        let p1 = run.eval(1.0);
        assert!((p1.position_m[1] - 2.0).abs() < 1e-6 && (p1.position_m[0] - 1.0).abs() < 1e-6);
        assert!((p1.yaw_rad - yaw).abs() < 1e-9);
    }

    #[test]
    fn refuses_out_of_range_and_undefined() {
        let mut t = Trajectories::default();
        assert!(!t.write(4090, &[0; 24]));
        assert!(t.read(4090, 24).is_none());
        assert!(t.read(u32::MAX, 24).is_none());
        assert_eq!(t.define(31, 1, 0, 0, 1), ENOEXEC);
        let req = StartRequest {
            id: 5,
            timescale: 1.0,
            reversed: false,
            relative_position: false,
            relative_yaw: false,
        };
        assert_eq!(t.start(&req, 0.0, [0.0; 3], 0.0), Ok(None));
        // Pieces past the end of the memory, or a compressed trajectory.
        t.define(5, 1, 0, 4000, 2);
        assert_eq!(t.start(&req, 0.0, [0.0; 3], 0.0), Err(ENOEXEC));
        t.define(5, 1, 1, 0, 1);
        assert_eq!(t.start(&req, 0.0, [0.0; 3], 0.0), Err(ENOEXEC));
    }
}
