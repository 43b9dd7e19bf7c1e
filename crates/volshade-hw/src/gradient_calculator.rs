//! The gradient calculator (section 5.1) register by register.
//!
//! # The cubic window
//! 27 eight-bit registers laid out as nine columns of three. Column (j, k)
//! is fed by the plane buffer's tap `j·nx + k·nx·ny`; each clock a voxel
//! enters the start of every column, moves one register along, and leaves at
//! the end: `w[j][k][d]` holds the voxel that entered column (j, k) d clocks
//! ago. So `d` runs along the scanline (the paper's window z axis), j across
//! scanlines and k across planes; relative to the centre `w[1][1][1]`,
//! d = 0 is x+1, j = 0 is y+1 and k = 0 is z+1.
//!
//! # The border unit
//! Counters follow the stream position of the window centre and of the
//! column entering the window (the centre's x+1 neighbour). Their
//! comparators give six flags each (is there a neighbour at x−1, x+1, …);
//! the window's outputs are gated to zero where the flag says the neighbour
//! lies outside the volume. This is the library's border policy (a sea of
//! zeros) at no cost in clocks, and it also removes the wrap-around of the
//! delay lines at the end of each scanline and plane.
//!
//! # The component pipelines (cubic)
//! Three stages, registers between them, one result per clock:
//!
//! | stage | y and z components (the paper's X and Y calculators) | x component (the paper's Z calculator) |
//! |---|---|---|
//! | 1 | nine column totals `C[j][k] = w[j][k][0]+w[j][k][1]+w[j][k][2]` (9 TIAs, shared by both) | three row totals of the entering side (3 TIAs) |
//! | 2 | side totals y+1, y−1, z+1, z−1 (4 TIAs) | the entering side total (1 TIA), buffered twice |
//! | 3 | differences G_y, G_z | G_x = entering side − the entering side of two clocks ago |
//!
//! The x component reuses a side total: the side that enters the window at
//! one clock is the side that leaves it two centre voxels later, so it is
//! summed once and buffered twice, as the paper describes. The paper also
//! says the Y difference takes "a side total from the X gradient calculator";
//! with its own side equations no X side total equals a Y side total, so
//! what is shared here is the stage before: the Y calculator (our z
//! component) has no column adders of its own and reads the X calculator's
//! (our y component's) nine column-total registers.
//!
//! # Central differences
//! The grey-level gradient uses the same window and border unit; its stages
//! 1 and 2 only carry the six neighbours, stage 3 takes three differences,
//! so both estimators have the same latency.

use crate::plane_buffer::PlaneBuffer;
use volshade_core::GradientEstimator;

/// Register widths in bits, derived from the arithmetic.
pub mod widths {
    /// A voxel: u8.
    pub const VOXEL: u32 = 8;
    /// Sum of 3 voxels ≤ 765: 10 bits unsigned.
    pub const COLUMN_TOTAL: u32 = 10;
    /// Sum of 9 voxels ≤ 2295: 12 bits unsigned.
    pub const SIDE_TOTAL: u32 = 12;
    /// Difference of two side totals, −2295..=2295: 13 bits signed.
    pub const CUBIC_COMPONENT: u32 = 13;
    /// Difference of two voxels, −255..=255: 9 bits signed.
    pub const CENTRAL_COMPONENT: u32 = 9;
}

/// Neighbour flags of one stream position: is there a voxel at x−1, x+1, …?
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct BorderFlags {
    pub x_minus: bool,
    pub x_plus: bool,
    pub y_minus: bool,
    pub y_plus: bool,
    pub z_minus: bool,
    pub z_plus: bool,
}

/// A counter that follows one stream position through the volume.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StreamPosition {
    /// Stream index; negative before the volume, ≥ voxels after it.
    pub index: i64,
    pub x: usize,
    pub y: usize,
    pub z: usize,
}

impl StreamPosition {
    pub fn starting_at(index: i64) -> Self {
        StreamPosition {
            index,
            x: 0,
            y: 0,
            z: 0,
        }
    }

    /// One clock: the next stream position.
    #[inline(always)]
    pub fn advance(&mut self, [nx, ny, _]: [usize; 3]) {
        self.index += 1;
        if self.index <= 0 {
            return;
        }
        self.x += 1;
        if self.x == nx {
            self.x = 0;
            self.y += 1;
            if self.y == ny {
                self.y = 0;
                self.z += 1;
            }
        }
    }

    pub fn is_inside(&self, voxels: usize) -> bool {
        self.index >= 0 && (self.index as usize) < voxels
    }

    /// The comparators of the border unit.
    #[inline(always)]
    pub fn flags(&self, [nx, ny, nz]: [usize; 3]) -> BorderFlags {
        BorderFlags {
            x_minus: self.x > 0,
            x_plus: self.x + 1 < nx,
            y_minus: self.y > 0,
            y_plus: self.y + 1 < ny,
            z_minus: self.z > 0,
            z_plus: self.z + 1 < nz,
        }
    }
}

/// What travels down the pipeline beside the data: which voxel it is.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Tag {
    pub valid: bool,
    pub stream_index: u32,
    /// The centre voxel's grey value, for the control unit's classification.
    pub grey: u8,
    /// Its fixed-point (X, Y, D) from the rotation subsystem.
    pub position: [i64; 3],
    pub centre_flags: BorderFlags,
}

/// Stage-1 registers.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Stage1 {
    pub tag: Tag,
    /// Cubic: column totals `[j][k]` (10 bits). Central: the six neighbours
    /// in `[0][1]` (y+1), `[2][1]` (y−1), `[1][0]` (z+1), `[1][2]` (z−1).
    pub column_total: [[u16; 3]; 3],
    /// Cubic: row totals of the entering side, by k (10 bits). Central: [0]
    /// holds the x+1 neighbour, [2] the x−1 neighbour.
    pub entering_row: [u16; 3],
}

/// Stage-2 registers.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Stage2 {
    pub tag: Tag,
    pub side_y_plus: u16,
    pub side_y_minus: u16,
    pub side_z_plus: u16,
    pub side_z_minus: u16,
    /// Cubic: the entering (x+1) side total. Central: the x+1 neighbour.
    pub entering_side: u16,
    /// Cubic: the entering side total of one and two clocks before.
    /// Central: [1] holds the x−1 neighbour.
    pub entering_buffer: [u16; 2],
}

/// Stage-3 registers: the gradient.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Stage3 {
    pub tag: Tag,
    /// G_x, G_y, G_z (13-bit signed for cubic, 9-bit for central).
    pub gradient: [i16; 3],
}

/// The window, the border unit and the three component stages.
#[derive(Clone, Debug)]
pub struct GradientCalculator {
    dims: [usize; 3],
    voxels: usize,
    cubic: bool,
    pub plane_buffer: PlaneBuffer,
    /// `[j][k][d]`.
    pub window: [[[u8; 3]; 3]; 3],
    /// Stream position of the window centre, and of the entering column.
    pub centre: StreamPosition,
    pub entering: StreamPosition,
    pub stage1: Stage1,
    pub stage2: Stage2,
    pub stage3: Stage3,
}

impl GradientCalculator {
    /// Clocks from a voxel entering to it being the window centre.
    pub fn centre_delay(dims: [usize; 3]) -> usize {
        1 + dims[0] + dims[0] * dims[1]
    }

    pub fn new(dims: [usize; 3], estimator: GradientEstimator) -> Self {
        let delay = Self::centre_delay(dims) as i64;
        GradientCalculator {
            dims,
            voxels: dims.iter().product(),
            cubic: estimator == GradientEstimator::Cubic,
            plane_buffer: PlaneBuffer::new(dims[0], dims[1]),
            window: [[[0; 3]; 3]; 3],
            // After clock edge t (from 0) the centre is stream position
            // t − delay, so before the first edge it is −delay − 1.
            centre: StreamPosition::starting_at(-delay - 1),
            entering: StreamPosition::starting_at(-delay),
            stage1: Stage1::default(),
            stage2: Stage2::default(),
            stage3: Stage3::default(),
        }
    }

    /// One clock edge. `voxel_in` enters the plane buffer; `tag_in` is the
    /// tag of the voxel that is the window centre *before* this edge (built
    /// by the caller from [`Self::centre`]); every register takes its next
    /// value from the previous stage's current value.
    #[inline(always)]
    pub fn clock(&mut self, voxel_in: u8, tag_in: Tag) {
        // Stage 3 from stage 2.
        let s2 = &self.stage2;
        self.stage3 = if self.cubic {
            let f = s2.tag.centre_flags;
            let plus = if f.x_plus { s2.entering_side as i16 } else { 0 };
            let minus = if f.x_minus {
                s2.entering_buffer[1] as i16
            } else {
                0
            };
            Stage3 {
                tag: s2.tag,
                gradient: [
                    plus - minus,
                    s2.side_y_plus as i16 - s2.side_y_minus as i16,
                    s2.side_z_plus as i16 - s2.side_z_minus as i16,
                ],
            }
        } else {
            Stage3 {
                tag: s2.tag,
                gradient: [
                    s2.entering_side as i16 - s2.entering_buffer[1] as i16,
                    s2.side_y_plus as i16 - s2.side_y_minus as i16,
                    s2.side_z_plus as i16 - s2.side_z_minus as i16,
                ],
            }
        };
        // Stage 2 from stage 1.
        let s1 = &self.stage1;
        let previous = self.stage2;
        self.stage2 = if self.cubic {
            let c = &s1.column_total;
            Stage2 {
                tag: s1.tag,
                side_y_plus: c[0][0] + c[0][1] + c[0][2],
                side_y_minus: c[2][0] + c[2][1] + c[2][2],
                side_z_plus: c[0][0] + c[1][0] + c[2][0],
                side_z_minus: c[0][2] + c[1][2] + c[2][2],
                entering_side: s1.entering_row[0] + s1.entering_row[1] + s1.entering_row[2],
                entering_buffer: [previous.entering_side, previous.entering_buffer[0]],
            }
        } else {
            let c = &s1.column_total;
            Stage2 {
                tag: s1.tag,
                side_y_plus: c[0][1],
                side_y_minus: c[2][1],
                side_z_plus: c[1][0],
                side_z_minus: c[1][2],
                entering_side: s1.entering_row[0],
                entering_buffer: [0, s1.entering_row[2]],
            }
        };
        // Stage 1 from the window, gated by the border unit.
        let f = self.centre.flags(self.dims);
        let fe = self.entering.flags(self.dims);
        let w = &self.window;
        let gate_d = [f.x_plus, true, f.x_minus];
        let gate_j = [f.y_plus, true, f.y_minus];
        let gate_k = [f.z_plus, true, f.z_minus];
        let mut stage1 = Stage1 {
            tag: tag_in,
            ..Stage1::default()
        };
        if self.cubic {
            for j in 0..3 {
                for k in 0..3 {
                    let mut total = 0u16;
                    if gate_j[j] && gate_k[k] {
                        for d in 0..3 {
                            if gate_d[d] {
                                total += w[j][k][d] as u16;
                            }
                        }
                    }
                    stage1.column_total[j][k] = total;
                }
            }
            let entering_j = [fe.y_plus, true, fe.y_minus];
            let entering_k = [fe.z_plus, true, fe.z_minus];
            for k in 0..3 {
                let mut row = 0u16;
                if entering_k[k] {
                    for j in 0..3 {
                        if entering_j[j] {
                            row += w[j][k][0] as u16;
                        }
                    }
                }
                stage1.entering_row[k] = row;
            }
        } else {
            let gated = |ok: bool, v: u8| if ok { v as u16 } else { 0 };
            stage1.column_total[0][1] = gated(f.y_plus, w[0][1][1]);
            stage1.column_total[2][1] = gated(f.y_minus, w[2][1][1]);
            stage1.column_total[1][0] = gated(f.z_plus, w[1][0][1]);
            stage1.column_total[1][2] = gated(f.z_minus, w[1][2][1]);
            stage1.entering_row[0] = gated(f.x_plus, w[1][1][0]);
            stage1.entering_row[2] = gated(f.x_minus, w[1][1][2]);
        }
        self.stage1 = stage1;
        // The window shifts; the plane buffer gives the new column inputs.
        let taps = self.plane_buffer.clock(voxel_in);
        for j in 0..3 {
            for k in 0..3 {
                let column = &mut self.window[j][k];
                column[2] = column[1];
                column[1] = column[0];
                column[0] = taps[j][k];
            }
        }
        self.centre.advance(self.dims);
        self.entering.advance(self.dims);
    }

    /// The centre voxel's grey value (the middle register).
    pub fn centre_grey(&self) -> u8 {
        self.window[1][1][1]
    }

    /// Whether the window centre is a voxel of the volume.
    pub fn centre_is_inside(&self) -> bool {
        self.centre.is_inside(self.voxels)
    }
}
