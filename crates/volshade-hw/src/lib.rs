//! # volshade-hw
//!
//! A cycle-accurate, bit-exact model of the shading pipeline of Doggett and
//! Hellestrand's architecture: one voxel enters per clock, every register is
//! a field updated at the clock edge, and every stage is named as the
//! library's stage it models, so the two read side by side:
//!
//! | clock stage | module | registers |
//! |---|---|---|
//! | delay lines | [`plane_buffer`] | `2·nx·ny + 2·nx + 1` voxels |
//! | window | [`gradient_calculator`] | 27 × 8 bits, border unit |
//! | 1, 2, 3 | [`gradient_calculator`] | column totals, side totals, components |
//! | 4, 5 | [`shading_table`] | table index, shade |
//! | beside them | [`axonometric_projection`] | X, Y, D and their line and plane starts |
//! | output | [`control_unit`] | [`PipelineOutput`] |
//!
//! [`try_simulate`] runs a volume through it and [`try_verify`] compares every
//! output with the library: gradient, table index, shade and projected
//! position. [`timing`] turns cycles into frame rates for a clock period and
//! a number of processing elements; [`resources`] counts adders and bits;
//! [`vcd`] writes a waveform.

#![forbid(unsafe_code)]

pub mod axonometric_projection;
pub mod control_unit;
pub mod gradient_calculator;
pub mod plane_buffer;
pub mod resources;
pub mod rtl;
pub mod shading_table;
#[doc(hidden)]
#[cfg(feature = "test-support")]
pub mod test_support;
pub mod timing;
pub mod vcd;
pub mod wide_gradient_calculator;

pub use control_unit::PipelineOutput;

use axonometric_projection::RotationSubsystem;
use gradient_calculator::{GradientCalculator, Stage3, Tag};
use volshade_core::axonometric_projection::AxonometricProjection;
use volshade_core::{
    GradientEstimator, GradientField, IndexFormat, ShadingTable, TableIndex, Volume,
};

/// The one error type of the hardware crate.
#[derive(Debug)]
pub enum HwError {
    /// An estimator the model (and the RTL) does not implement.
    UnsupportedEstimator(GradientEstimator),
    /// A table index the model (and the RTL) does not implement.
    UnsupportedIndex(TableIndex),
    /// A volume of more voxels than the element's 32-bit stream index
    /// counts (the library recovers the rest; the hardware does not).
    TooManyVoxels(u64),
    /// A tool the RTL flow needs is not installed.
    MissingTool {
        tool: &'static str,
        install: &'static str,
    },
    /// Building or running the RTL simulator failed.
    Rtl { stage: &'static str, reason: String },
    /// A file of the RTL flow could not be written or read.
    Io {
        what: String,
        source: std::io::Error,
    },
}

impl std::fmt::Display for HwError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            HwError::UnsupportedEstimator(e) => write!(
                f,
                "the hardware model implements the paper's central and cubic estimators, not {}",
                e.name()
            ),
            HwError::TooManyVoxels(n) => write!(
                f,
                "{n} voxels: the element's stream index register is 32 bits, at most 4294967296 voxels"
            ),
            HwError::UnsupportedIndex(i) => write!(
                f,
                "the hardware model implements the msb and block-float table indexes, not {} (it needs a divider)",
                i.name()
            ),
            HwError::MissingTool { tool, install } => {
                write!(f, "{tool} is not installed (on Debian: {install})")
            }
            HwError::Rtl { stage, reason } => write!(f, "{stage}: {reason}"),
            HwError::Io { what, source } => write!(f, "{what}: {source}"),
        }
    }
}

impl std::error::Error for HwError {}

/// Pipeline stages after the window: three gradient stages, index, table read.
pub const STAGES_AFTER_WINDOW: usize = 5;

/// Stage-4 registers.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Stage4 {
    pub stage3: Stage3,
    pub table_index: u32,
}

/// Stage-5 registers: what leaves for the control unit.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Stage5 {
    pub stage4: Stage4,
    pub shade: u8,
}

/// The whole processing element's shading pipeline.
pub struct Pipeline<'a> {
    dims: [usize; 3],
    voxels: usize,
    pub gradient: GradientCalculator,
    pub rotation: RotationSubsystem,
    pub stage4: Stage4,
    pub stage5: Stage5,
    table: &'a ShadingTable,
    format: IndexFormat,
    /// Clock edges so far.
    pub cycle: u64,
}

impl<'a> Pipeline<'a> {
    /// A pipeline for a volume of `dims`, its table and projection, for the
    /// paper's estimators (central or cubic). The table's format should be
    /// made for `estimator`.
    pub fn new(
        dims: [usize; 3],
        estimator: GradientEstimator,
        table: &'a ShadingTable,
        projection: &AxonometricProjection,
    ) -> Result<Self, HwError> {
        if !GradientEstimator::PAPER.contains(&estimator) {
            return Err(HwError::UnsupportedEstimator(estimator));
        }
        if table.format().index == TableIndex::CubeMap {
            return Err(HwError::UnsupportedIndex(TableIndex::CubeMap));
        }
        let voxels = dims.iter().map(|&d| d as u64).product::<u64>();
        if voxels > 1 << 32 {
            return Err(HwError::TooManyVoxels(voxels));
        }
        Ok(Pipeline {
            dims,
            voxels: dims.iter().product(),
            gradient: GradientCalculator::new(dims, estimator),
            rotation: RotationSubsystem::new(projection),
            stage4: Stage4::default(),
            stage5: Stage5::default(),
            table,
            format: *table.format(),
            cycle: 0,
        })
    }

    /// Clocks from the first voxel entering to the first shade leaving:
    /// the window's centre delay plus the five stages.
    pub fn latency(dims: [usize; 3]) -> u64 {
        (GradientCalculator::centre_delay(dims) + STAGES_AFTER_WINDOW) as u64
    }

    /// Clocks to stream a whole volume through: every voxel, the flush that
    /// brings the last one to the centre, and the stages behind it.
    pub fn cycles_per_volume(dims: [usize; 3]) -> u64 {
        dims.iter().product::<usize>() as u64 + Self::latency(dims)
    }

    /// One clock edge; returns the voxel leaving stage 5, if any.
    #[inline(always)]
    pub fn clock(&mut self, voxel_in: u8) -> Option<PipelineOutput> {
        // Stage 5 from stage 4: the table read.
        self.stage5 = Stage5 {
            stage4: self.stage4,
            shade: if self.stage4.stage3.tag.valid {
                self.table.shade(self.stage4.table_index as usize)
            } else {
                0
            },
        };
        // Stage 4 from stage 3: the index.
        let s3 = self.gradient.stage3;
        self.stage4 = Stage4 {
            stage3: s3,
            table_index: shading_table::table_index(&self.format, s3.gradient),
        };
        // The window centre's tag, with the rotation subsystem's position.
        let centre = self.gradient.centre;
        let tag = if centre.is_inside(self.voxels) {
            self.rotation.advance(centre.x, centre.y);
            Tag {
                valid: true,
                stream_index: centre.index as u32,
                grey: self.gradient.centre_grey(),
                position: self.rotation.position,
                centre_flags: centre.flags(self.dims),
            }
        } else {
            Tag::default()
        };
        self.gradient.clock(voxel_in, tag);
        self.cycle += 1;
        let out = &self.stage5;
        let s3 = &out.stage4.stage3;
        s3.tag.valid.then(|| PipelineOutput {
            cycle: self.cycle - 1,
            stream_index: s3.tag.stream_index,
            grey: s3.tag.grey,
            gradient: s3.gradient,
            table_index: out.stage4.table_index,
            shade: out.shade,
            position: s3.tag.position,
        })
    }
}

/// What a run of the model measured.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SimulationStats {
    pub voxels: u64,
    /// Clock edges until the last output left.
    pub cycles: u64,
    /// Clock edges from voxel 0 entering (edge 0) to its shade leaving.
    pub latency_cycles: u64,
    /// Clocks after the first output on which no output left (0: no stall).
    pub stall_cycles: u64,
}

/// What `try_simulate` calls after every clock: the pipeline's registers
/// and the voxel that entered.
pub type ClockTrace<'t> = dyn FnMut(&Pipeline<'_>, u8) + 't;

/// Stream `volume` through the pipeline, calling `each` for every output
/// and `trace` after every clock (for waveforms).
pub fn try_simulate(
    volume: &Volume,
    estimator: GradientEstimator,
    table: &ShadingTable,
    projection: &AxonometricProjection,
    mut each: impl FnMut(&PipelineOutput),
    mut trace: Option<&mut ClockTrace<'_>>,
) -> Result<SimulationStats, HwError> {
    let dims = volume.dims();
    let mut pipeline = Pipeline::new(dims, estimator, table, projection)?;
    let voxels = volume.voxel_count() as u64;
    let total = Pipeline::cycles_per_volume(dims);
    let (mut first, mut last, mut outputs) = (None, 0u64, 0u64);
    let stream = volume.voxels();
    for t in 0..total {
        let voxel_in = stream.get(t as usize).copied().unwrap_or(0);
        if let Some(out) = pipeline.clock(voxel_in) {
            first.get_or_insert(out.cycle);
            last = out.cycle;
            outputs += 1;
            each(&out);
        }
        if let Some(trace) = trace.as_mut() {
            trace(&pipeline, voxel_in);
        }
    }
    let latency = first.unwrap_or(0);
    Ok(SimulationStats {
        voxels,
        cycles: last + 1,
        latency_cycles: latency,
        stall_cycles: (last + 1 - latency).saturating_sub(outputs),
    })
}

/// The model against the library, voxel by voxel.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Verification {
    pub stats: SimulationStats,
    /// Voxels whose gradient, index, shade or position differ, or that never left.
    pub mismatches: u64,
    /// The first mismatching stream index, if any.
    pub first_mismatch: Option<u64>,
}

/// Run the model and compare every output with `volshade-core`: the
/// streamed gradient field, the library's table index and shade, and the
/// library's projection of the voxel.
pub fn try_verify(
    volume: &Volume,
    estimator: GradientEstimator,
    table: &ShadingTable,
    projection: &AxonometricProjection,
    threads: usize,
) -> Result<Verification, HwError> {
    let field = GradientField::compute(volume, estimator, threads);
    let format = *table.format();
    let [nx, ny, _] = volume.dims();
    let mut seen = vec![false; volume.voxel_count()];
    let mut mismatches = 0u64;
    let mut first_mismatch = None;
    let stats = try_simulate(
        volume,
        estimator,
        table,
        projection,
        |out| {
            let i = out.stream_index as usize;
            let (x, y, z) = (i % nx, (i / nx) % ny, i / (nx * ny));
            let g = field.at(x, y, z);
            let index = format.index_of(g);
            let ok = !seen[i]
                && out.gradient.map(|v| v as i32) == g
                && out.table_index as usize == index
                && out.shade == table.shade(index)
                && out.grey == volume.voxels()[i]
                && out.position == projection.at(x, y, z);
            seen[i] = true;
            if !ok {
                mismatches += 1;
                first_mismatch.get_or_insert(i as u64);
            }
        },
        None,
    )?;
    let missing = seen.iter().filter(|&&s| !s).count() as u64;
    if missing > 0 && first_mismatch.is_none() {
        first_mismatch = seen.iter().position(|&s| !s).map(|i| i as u64);
    }
    Ok(Verification {
        stats,
        mismatches: mismatches + missing,
        first_mismatch,
    })
}

#[cfg(test)]
mod tests;
