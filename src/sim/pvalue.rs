//! Parameter value types and values in the firmware's encoding: TOC type codes (low nibble
//! of the TOC type byte) and exact-size little-endian values, as param replies must carry.

/// Parameter value types (TOC low nibble): the firmware's set; our table uses a subset.
#[allow(dead_code)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PType {
    I8 = 0x00,
    I16 = 0x01,
    I32 = 0x02,
    F32 = 0x06,
    U8 = 0x08,
    U16 = 0x09,
    U32 = 0x0A,
}

impl PType {
    pub fn size(self) -> usize {
        match self {
            Self::I8 | Self::U8 => 1,
            Self::I16 | Self::U16 => 2,
            Self::I32 | Self::U32 | Self::F32 => 4,
        }
    }
}

/// A parameter value in its firmware type.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PValue {
    I8(i8),
    I16(i16),
    I32(i32),
    F32(f32),
    U8(u8),
    U16(u16),
    U32(u32),
}

impl PValue {
    /// `v` converted to type `ty` (integers rounded and saturated).
    pub fn from_f64(ty: PType, v: f64) -> Self {
        let v = if v.is_finite() { v } else { 0.0 };
        let r = v.round();
        match ty {
            PType::I8 => Self::I8(r.clamp(-128.0, 127.0) as i8),
            PType::I16 => Self::I16(r.clamp(-32768.0, 32767.0) as i16),
            PType::I32 => Self::I32(r.clamp(i32::MIN as f64, i32::MAX as f64) as i32),
            PType::F32 => Self::F32(v as f32),
            PType::U8 => Self::U8(r.clamp(0.0, 255.0) as u8),
            PType::U16 => Self::U16(r.clamp(0.0, 65535.0) as u16),
            PType::U32 => Self::U32(r.clamp(0.0, u32::MAX as f64) as u32),
        }
    }

    /// Decode exactly `ty.size()` bytes.
    pub fn from_le(ty: PType, b: &[u8]) -> Option<Self> {
        Some(match ty {
            PType::I8 => Self::I8(i8::from_le_bytes(b.try_into().ok()?)),
            PType::I16 => Self::I16(i16::from_le_bytes(b.try_into().ok()?)),
            PType::I32 => Self::I32(i32::from_le_bytes(b.try_into().ok()?)),
            PType::F32 => Self::F32(f32::from_le_bytes(b.try_into().ok()?)),
            PType::U8 => Self::U8(u8::from_le_bytes(b.try_into().ok()?)),
            PType::U16 => Self::U16(u16::from_le_bytes(b.try_into().ok()?)),
            PType::U32 => Self::U32(u32::from_le_bytes(b.try_into().ok()?)),
        })
    }

    pub fn to_le(self) -> Vec<u8> {
        match self {
            Self::I8(v) => v.to_le_bytes().to_vec(),
            Self::I16(v) => v.to_le_bytes().to_vec(),
            Self::I32(v) => v.to_le_bytes().to_vec(),
            Self::F32(v) => v.to_le_bytes().to_vec(),
            Self::U8(v) => v.to_le_bytes().to_vec(),
            Self::U16(v) => v.to_le_bytes().to_vec(),
            Self::U32(v) => v.to_le_bytes().to_vec(),
        }
    }

    pub fn as_f64(self) -> f64 {
        match self {
            Self::I8(v) => v as f64,
            Self::I16(v) => v as f64,
            Self::I32(v) => v as f64,
            Self::F32(v) => v as f64,
            Self::U8(v) => v as f64,
            Self::U16(v) => v as f64,
            Self::U32(v) => v as f64,
        }
    }
}
