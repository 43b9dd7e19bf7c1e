//! # volshade-core
//!
//! The shading and rotation subsystems of Doggett and Hellestrand, "A
//! hardware architecture for video rate smooth shading of volume data", in
//! the order the voxels flow through them:
//!
//! 1. [`volume`] — the grey-level grid, streamed plane by plane, x fastest;
//!    [`voxeliser`] makes the paper's supersampled sphere and other solids.
//! 2. [`plane_buffer`] — the planes that feed the 3×3×3 cubic window.
//! 3. [`gradient_calculator`] — the cubic window and the `central` and
//!    `cubic` gradient estimators, in integer arithmetic.
//! 4. [`shading_table`] — the quantised gradient as a table index, and the
//!    table filled by the [`lighting`] equations.
//! 5. [`axonometric_projection`] — the rotation subsystem's incremental
//!    fixed-point projection.
//! 6. [`control_unit`] — visibility by depth and the merge of processing
//!    elements' slabs.
//! 7. [`image_resampling`] — the final 2-D magnification.
//!
//! [`render`] runs them for one frame (visibility first, then one shade per
//! covered pixel: the same bytes as the paper's order, see
//! `render::deferred_shading`), and [`render::ClassifiedVolume`] is static
//! mode, the volume classified once for many views; [`simd`] holds the
//! run-time chosen vector kernels; [`quantitative_analysis`] is the
//! paper's section 6.1 (Table 1) and the angular accuracy of the normals. No I/O lives here: files are
//! `volshade-formats`, the program is `volshade-cli`.

#![deny(unsafe_code)]

pub mod axonometric_projection;
pub mod control_unit;
pub mod cut_away;
pub mod error;
pub mod gradient_calculator;
pub mod image_resampling;
pub mod lighting;
pub mod lights_and_shadows;
pub mod plane_buffer;
pub mod quantitative_analysis;
pub mod render;
pub mod shading_table;
pub mod simd;
pub mod volume;
pub mod voxeliser;

#[doc(hidden)]
pub mod test_support;

pub use error::Error;
pub use gradient_calculator::{GradientEstimator, GradientField};
pub use lighting::{Lighting, LightingModel, SpecularModel};
pub use render::{render, Frame, RenderSettings, Shading};
pub use shading_table::{IndexFormat, ShadingTable, TableIndex};
pub use volume::Volume;
pub use voxeliser::{GeneratedVolume, Shape};
