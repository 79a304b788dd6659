//! The shared-memory wire format of a posed frame: a fixed `#[repr(C)]` user header (version
//! first) plus a `[u8]` payload holding the colour pixels and, optionally, the depth.
//!
//! # Byte layout of [`FrameHeader`] (little-endian, 8-byte aligned, 240 bytes)
//! | offset | size | field | meaning |
//! |---|---|---|---|
//! | 0 | 4 | `magic` | `0x5356_4D50` ("PMVS" read as little-endian bytes `50 4D 56 53`) |
//! | 4 | 2 | `version` | [`WIRE_VERSION`] (1) |
//! | 6 | 2 | `pixel_format` | 1 = RGB8 (row-major, `width·height·3` bytes) |
//! | 8 | 4 | `depth_format` | 0 = none, 1 = f32 metres LE, 2 = u16 millimetres LE (0 = invalid) |
//! | 12 | 4 | `flags` | bit 0: end of stream (no image; width = height = 0); other bits 0 |
//! | 16 | 8 | `frame_id` | u64, increasing |
//! | 24 | 8 | `timestamp_ns` | i64 capture time |
//! | 32 | 8 | `send_time_ns` | i64 wall clock (Unix epoch, ns) just before `send`, for latency |
//! | 40 | 4 | `width` | u32 pixels |
//! | 44 | 4 | `height` | u32 pixels |
//! | 48 | 32 | `intrinsics` | f64 × 4: fx, fy, cx, cy (pixels, for this size) |
//! | 80 | 128 | `world_from_cam` | f64 × 16, row-major 4×4 camera-to-world, OpenCV axes |
//! | 208 | 8 | `rgb_offset` | byte offset of the colour block in the payload |
//! | 216 | 8 | `rgb_len` | its length (`width·height·3`) |
//! | 224 | 8 | `depth_offset` | byte offset of the depth block (0 when none) |
//! | 232 | 8 | `depth_len` | its length (`width·height·4` or `·2`; 0 when none) |
//!
//! A C, C++ or Python publisher writes this
//! struct as the iceoryx2 user header of service `planemvs/<name>/frames` with payload type `[u8]`
//! and type name [`HEADER_TYPE_NAME`], then notifies event service `planemvs/<name>/frames_evt`.

use crate::frame::PosedFrame;
use crate::geometry::{Intrinsics, Pose};
use crate::raster::Raster;
use iceoryx2::prelude::ZeroCopySend;

/// Header magic.
pub const WIRE_MAGIC: u32 = 0x5356_4D50;
/// Header version this build reads and writes.
pub const WIRE_VERSION: u16 = 1;
/// iceoryx2 type name of the header.
pub const HEADER_TYPE_NAME: &str = "planemvs::FrameHeaderV1";
/// `pixel_format` of 8-bit RGB.
pub const PIXEL_RGB8: u16 = 1;
/// `depth_format`: no depth.
pub const DEPTH_NONE: u32 = 0;
/// `depth_format`: f32 metres.
pub const DEPTH_F32_M: u32 = 1;
/// `depth_format`: u16 millimetres.
pub const DEPTH_U16_MM: u32 = 2;
/// `flags` bit: the publisher's stream ends here (the sample carries no image).
pub const FLAG_END_OF_STREAM: u32 = 1;
/// Largest accepted image side, pixels (guards allocations against garbage headers).
pub const MAX_SIDE: u32 = 8192;

/// The user header of a frame sample. See the module docs for the byte layout.
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("planemvs::FrameHeaderV1")]
#[repr(C)]
pub struct FrameHeader {
    /// [`WIRE_MAGIC`].
    pub magic: u32,
    /// [`WIRE_VERSION`].
    pub version: u16,
    /// [`PIXEL_RGB8`].
    pub pixel_format: u16,
    /// [`DEPTH_NONE`], [`DEPTH_F32_M`] or [`DEPTH_U16_MM`].
    pub depth_format: u32,
    /// Bit 0: end of stream ([`FLAG_END_OF_STREAM`]).
    pub flags: u32,
    /// Frame id.
    pub frame_id: u64,
    /// Capture time, ns.
    pub timestamp_ns: i64,
    /// Wall-clock send time, ns since the Unix epoch.
    pub send_time_ns: i64,
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// fx, fy, cx, cy.
    pub intrinsics: [f64; 4],
    /// Row-major camera-to-world.
    pub world_from_cam: [f64; 16],
    /// Colour block offset.
    pub rgb_offset: u64,
    /// Colour block length.
    pub rgb_len: u64,
    /// Depth block offset.
    pub depth_offset: u64,
    /// Depth block length.
    pub depth_len: u64,
}

/// Why a received sample is not a valid frame.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WireError {
    /// Wrong magic: not a planemvs frame.
    #[error("frame {frame_id}: bad magic {magic:#010x} (expected {WIRE_MAGIC:#010x})")]
    BadMagic {
        /// Frame id as sent.
        frame_id: u64,
        /// Magic as sent.
        magic: u32,
    },
    /// A version this build does not read.
    #[error("frame {frame_id}: wire version {version} (this build reads {WIRE_VERSION})")]
    BadVersion {
        /// Frame id.
        frame_id: u64,
        /// Version as sent.
        version: u16,
    },
    /// Unknown pixel or depth format.
    #[error("frame {frame_id}: unsupported {what} {value}")]
    BadFormat {
        /// Frame id.
        frame_id: u64,
        /// `pixel_format` or `depth_format`.
        what: &'static str,
        /// Value as sent.
        value: u32,
    },
    /// Sizes, offsets and lengths do not fit the payload.
    #[error("frame {frame_id}: {message}")]
    BadLayout {
        /// Frame id.
        frame_id: u64,
        /// What is inconsistent.
        message: String,
    },
    /// The decoded frame fails validation (NaN pose, bad intrinsics, …).
    #[error("frame {frame_id}: {source}")]
    Invalid {
        /// Frame id.
        frame_id: u64,
        /// The validation error.
        source: crate::frame::FrameError,
    },
}

/// Wall clock now, ns since the Unix epoch.
pub fn wall_clock_ns() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as i64)
}

impl FrameHeader {
    /// The end-of-stream marker after frame `last_id`.
    pub fn end_of_stream(last_id: u64) -> Self {
        Self {
            magic: WIRE_MAGIC,
            version: WIRE_VERSION,
            pixel_format: PIXEL_RGB8,
            flags: FLAG_END_OF_STREAM,
            frame_id: last_id,
            ..Self::default()
        }
    }

    /// Whether this header marks the end of the publisher's stream.
    pub fn is_end_of_stream(&self) -> bool {
        self.magic == WIRE_MAGIC && self.flags & FLAG_END_OF_STREAM != 0
    }

    /// Header and payload length for a frame (colour, then f32 depth if any).
    pub fn for_frame(frame: &PosedFrame) -> (Self, usize) {
        let (w, h) = frame.size();
        let rgb_len = w as u64 * h as u64 * 3;
        let (depth_format, depth_offset, depth_len) = match &frame.depth {
            Some(_) => (DEPTH_F32_M, rgb_len, w as u64 * h as u64 * 4),
            None => (DEPTH_NONE, 0, 0),
        };
        let k = frame.intrinsics;
        let header = Self {
            magic: WIRE_MAGIC,
            version: WIRE_VERSION,
            pixel_format: PIXEL_RGB8,
            depth_format,
            flags: 0,
            frame_id: frame.id,
            timestamp_ns: frame.timestamp_ns,
            send_time_ns: 0,
            width: w,
            height: h,
            intrinsics: [k.fx, k.fy, k.cx, k.cy],
            world_from_cam: frame.world_from_cam.to_row_major_4x4(),
            rgb_offset: 0,
            rgb_len,
            depth_offset,
            depth_len,
        };
        (header, (rgb_len + depth_len) as usize)
    }
}

/// Writes a frame's payload (colour, then depth) into `out` (length from [`FrameHeader::for_frame`]).
pub fn write_payload(frame: &PosedFrame, out: &mut [u8]) {
    let rgb = frame.rgb.as_raw();
    out[..rgb.len()].copy_from_slice(rgb);
    if let Some(depth) = &frame.depth {
        for (chunk, d) in out[rgb.len()..].chunks_exact_mut(4).zip(depth.as_slice()) {
            chunk.copy_from_slice(&d.to_le_bytes());
        }
    }
}

fn block<'a>(
    payload: &'a [u8],
    offset: u64,
    len: u64,
    what: &str,
    frame_id: u64,
) -> Result<&'a [u8], WireError> {
    let end = offset
        .checked_add(len)
        .filter(|e| *e <= payload.len() as u64);
    match end {
        Some(end) => Ok(&payload[offset as usize..end as usize]),
        None => Err(WireError::BadLayout {
            frame_id,
            message: format!(
                "{what} block [{offset}, +{len}) exceeds the {}-byte payload",
                payload.len()
            ),
        }),
    }
}

/// Decodes and validates a received sample into a frame (one copy out of shared memory).
pub fn decode(header: &FrameHeader, payload: &[u8]) -> Result<PosedFrame, WireError> {
    let id = header.frame_id;
    if header.magic != WIRE_MAGIC {
        return Err(WireError::BadMagic {
            frame_id: id,
            magic: header.magic,
        });
    }
    if header.version != WIRE_VERSION {
        return Err(WireError::BadVersion {
            frame_id: id,
            version: header.version,
        });
    }
    if header.pixel_format != PIXEL_RGB8 {
        return Err(WireError::BadFormat {
            frame_id: id,
            what: "pixel_format",
            value: u32::from(header.pixel_format),
        });
    }
    let (w, h) = (header.width, header.height);
    if w == 0 || h == 0 || w > MAX_SIDE || h > MAX_SIDE {
        return Err(WireError::BadLayout {
            frame_id: id,
            message: format!("image size {w}×{h} outside 1..={MAX_SIDE}"),
        });
    }
    let px = w as u64 * h as u64;
    if header.rgb_len != px * 3 {
        return Err(WireError::BadLayout {
            frame_id: id,
            message: format!("rgb_len {} but {w}×{h}×3 = {}", header.rgb_len, px * 3),
        });
    }
    let rgb = block(payload, header.rgb_offset, header.rgb_len, "colour", id)?;
    let depth = match header.depth_format {
        DEPTH_NONE => None,
        DEPTH_F32_M | DEPTH_U16_MM => {
            let bytes = if header.depth_format == DEPTH_F32_M {
                4
            } else {
                2
            };
            if header.depth_len != px * bytes {
                return Err(WireError::BadLayout {
                    frame_id: id,
                    message: format!(
                        "depth_len {} but {w}×{h}×{bytes} = {}",
                        header.depth_len,
                        px * bytes
                    ),
                });
            }
            let raw = block(payload, header.depth_offset, header.depth_len, "depth", id)?;
            let data: Vec<f32> = if bytes == 4 {
                raw.chunks_exact(4)
                    .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                    .collect()
            } else {
                raw.chunks_exact(2)
                    .map(|c| f32::from(u16::from_le_bytes([c[0], c[1]])) / 1000.0)
                    .collect()
            };
            Some(
                Raster::from_vec(w, h, data).map_err(|e| WireError::BadLayout {
                    frame_id: id,
                    message: e.to_string(),
                })?,
            )
        }
        other => {
            return Err(WireError::BadFormat {
                frame_id: id,
                what: "depth_format",
                value: other,
            });
        }
    };
    let image =
        image::RgbImage::from_raw(w, h, rgb.to_vec()).ok_or_else(|| WireError::BadLayout {
            frame_id: id,
            message: "colour block does not fill the image".into(),
        })?;
    let [fx, fy, cx, cy] = header.intrinsics;
    let invalid = |source| WireError::Invalid {
        frame_id: id,
        source,
    };
    let k = Intrinsics::new(fx, fy, cx, cy, w, h).map_err(|e| invalid(e.into()))?;
    let pose = Pose::from_row_major_4x4(&header.world_from_cam).map_err(|e| invalid(e.into()))?;
    PosedFrame::new(id, header.timestamp_ns, image, depth, k, pose).map_err(invalid)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame() -> PosedFrame {
        let k = Intrinsics::new(50.0, 50.0, 3.5, 2.5, 8, 6).unwrap();
        let rgb = image::RgbImage::from_fn(8, 6, |x, y| image::Rgb([x as u8, y as u8, 7]));
        let depth = Raster::from_fn(8, 6, |x, _| 1.0 + x as f32);
        PosedFrame::new(9, 123, rgb, Some(depth), k, Pose::IDENTITY).unwrap()
    }

    #[test]
    fn header_is_240_bytes_with_the_documented_offsets() {
        assert_eq!(std::mem::size_of::<FrameHeader>(), 240);
        let h = FrameHeader::default();
        let base = &h as *const _ as usize;
        assert_eq!(&h.frame_id as *const _ as usize - base, 16);
        assert_eq!(&h.width as *const _ as usize - base, 40);
        assert_eq!(&h.intrinsics as *const _ as usize - base, 48);
        assert_eq!(&h.world_from_cam as *const _ as usize - base, 80);
        assert_eq!(&h.depth_len as *const _ as usize - base, 232);
        assert_eq!(WIRE_MAGIC.to_le_bytes(), *b"PMVS");
    }

    #[test]
    fn encode_decode_round_trip() {
        let f = frame();
        let (h, len) = FrameHeader::for_frame(&f);
        let mut buf = vec![0u8; len];
        write_payload(&f, &mut buf);
        let g = decode(&h, &buf).unwrap();
        assert_eq!((g.id, g.timestamp_ns), (9, 123));
        assert_eq!(g.rgb, f.rgb);
        assert_eq!(g.depth, f.depth);
        assert_eq!(g.intrinsics, f.intrinsics);
    }

    #[test]
    fn malformed_headers_are_rejected_with_a_reason() {
        let f = frame();
        let (h, len) = FrameHeader::for_frame(&f);
        let mut buf = vec![0u8; len];
        write_payload(&f, &mut buf);
        let bad = |m: &dyn Fn(&mut FrameHeader)| {
            let mut x = h;
            m(&mut x);
            decode(&x, &buf).unwrap_err()
        };
        assert!(matches!(bad(&|x| x.magic = 1), WireError::BadMagic { .. }));
        assert!(matches!(
            bad(&|x| x.version = 9),
            WireError::BadVersion { .. }
        ));
        assert!(matches!(bad(&|x| x.width = 9), WireError::BadLayout { .. }));
        assert!(matches!(
            bad(&|x| x.depth_offset = 1 << 40),
            WireError::BadLayout { .. }
        ));
        assert!(matches!(
            bad(&|x| x.depth_format = 7),
            WireError::BadFormat { .. }
        ));
        assert!(matches!(
            bad(&|x| x.world_from_cam[3] = f64::NAN),
            WireError::Invalid { .. }
        ));
        assert!(matches!(
            bad(&|x| x.intrinsics[0] = -1.0),
            WireError::Invalid { .. }
        ));
        assert!(matches!(
            bad(&|x| x.width = 100_000),
            WireError::BadLayout { .. }
        ));
        assert!(decode(&h, &buf[..10]).is_err());
    }
}
