//! The common shape of every file-per-frame layout: an index of (meta, colour file, depth file)
//! built once at open, and on-demand decoding. Each layout only builds the index.

use super::io::{self, DepthEncoding};
use super::{DatasetError, FrameMeta, FrameSource, Layout, SkippedFrame, assemble, check_index};
use crate::frame::PosedFrame;
use crate::geometry::Intrinsics;
use crate::raster::DepthMap;
use std::path::{Path, PathBuf};

/// One indexed frame.
#[derive(Debug, Clone)]
pub struct Entry {
    /// Id, timestamp, pose.
    pub meta: FrameMeta,
    /// Colour image file.
    pub rgb: PathBuf,
    /// Depth image file, if any.
    pub depth: Option<PathBuf>,
}

/// An indexed sequence of one layout.
#[derive(Debug, Clone)]
pub struct Indexed {
    /// The layout.
    pub layout: Layout,
    /// Sequence directory.
    pub root: PathBuf,
    /// Intrinsics for the delivered colour size (after any resize).
    pub intrinsics: Intrinsics,
    /// How depth PNGs encode metres.
    pub depth_encoding: DepthEncoding,
    /// Frames in order.
    pub entries: Vec<Entry>,
    /// Frames left out while indexing.
    pub skipped: Vec<SkippedFrame>,
}

impl Indexed {
    /// The entry at `index`.
    pub fn entry(&self, index: usize) -> Result<&Entry, DatasetError> {
        check_index(index, self.entries.len())?;
        Ok(&self.entries[index])
    }
}

impl FrameSource for Indexed {
    fn layout(&self) -> Layout {
        self.layout
    }

    fn len(&self) -> usize {
        self.entries.len()
    }

    fn intrinsics(&self) -> Intrinsics {
        self.intrinsics
    }

    fn meta(&self, index: usize) -> Result<FrameMeta, DatasetError> {
        Ok(self.entry(index)?.meta)
    }

    fn read(&self, index: usize) -> Result<PosedFrame, DatasetError> {
        let entry = self.entry(index)?;
        let k = self.intrinsics;
        // Colour is resized to the intrinsics' size when the layout says so (ScanNet colour → depth
        // size); elsewhere a size mismatch is reported by frame validation.
        let rgb = io::read_rgb(&entry.rgb)?;
        let rgb = if self.layout == Layout::Scannet {
            io::resize_rgb(rgb, k.width, k.height)
        } else {
            rgb
        };
        let depth = self.read_depth(index)?;
        assemble(&entry.rgb, &entry.meta, rgb, depth, k)
    }

    fn read_depth(&self, index: usize) -> Result<Option<DepthMap>, DatasetError> {
        let entry = self.entry(index)?;
        let k = self.intrinsics;
        entry
            .depth
            .as_deref()
            .map(|p| io::read_depth(p, self.depth_encoding, Some((k.width, k.height))))
            .transpose()
    }

    fn skipped(&self) -> &[SkippedFrame] {
        &self.skipped
    }

    fn root(&self) -> &Path {
        &self.root
    }
}
