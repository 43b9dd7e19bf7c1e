//! # volshade-core
//!
//! The shading and rotation subsystems of Doggett and Hellestrand, "A
//! hardware architecture for video rate smooth shading of volume data", as
//! one frame pipeline, its modules in the order the data flows:
//!
//! 1. [`volume`] — the grey-level grid, streamed plane by plane, x fastest;
//!    [`voxeliser`] makes the paper's supersampled sphere and other solids.
//! 2. [`frame_plan`] — the settings checked and every decision of a frame
//!    made once: estimator, footprint, shading stage, lights and shadows,
//!    cut-aways, occlusion proof, CPU level ([`occlusion`] is the proof).
//! 3. [`plane_interpolator`] — planes inserted along a coarse axis, so a
//!    thick-slice scan streams at its in-plane resolution; [`plane_buffer`]
//!    and [`cubic_window`] — the planes that feed the 3×3×3 window;
//!    [`cut_away`] clears the removed voxels as they enter.
//! 4. [`gradient_calculator`] — the `central`, `cubic`, Sobel and
//!    Zucker–Hummel estimators on the window, in integer arithmetic.
//! 5. [`classification`] — opacity as bit masks ([`simd`] holds the
//!    run-time chosen vector kernels); static mode's surface list.
//! 6. [`axonometric_projection`] — the rotation subsystem's incremental
//!    fixed-point projection.
//! 7. [`visibility`] — each pixel's nearest voxel as a visibility key, per
//!    processing element; [`control_unit`] merges the keys.
//! 8. [`shading`] — each pixel's winner shaded: [`shading_table`] (filled by
//!    the [`lighting`] equations) or double precision; axis lights and
//!    shadows from [`lights_and_shadows`].
//! 9. [`image_resampling`] — the final 2-D magnification.
//!
//! [`render`] runs them for one frame, streaming; [`classified_volume`] is
//! static mode, the same pipeline reading a volume classified once.
//! [`processing_elements`] owns every thread. [`reference`] is the paper's
//! own order (every opaque voxel shaded as it streams), which the tests
//! hold the pipeline equal to byte for byte. [`quantitative_analysis`] is
//! the paper's section 6.1 (Table 1) and the angular accuracy of the
//! normals. No I/O lives here: files are `volshade-formats`, the program
//! is `volshade-cli`.

#![deny(unsafe_code)]

pub mod volume;
pub mod voxeliser;

pub mod frame_plan;
pub mod occlusion;

pub mod cubic_window;
pub mod cut_away;
pub mod plane_buffer;
pub mod plane_interpolator;
pub mod wide_window;

pub mod gradient_calculator;
pub mod kernel;

pub mod classification;
pub mod simd;

pub mod axonometric_projection;

pub mod control_unit;
pub mod visibility;

pub mod lighting;
pub mod lights_and_shadows;
pub mod shading;
pub mod shading_table;
pub mod sub_voxel_surface;
pub mod table_index;
pub mod transfer_function;

pub mod compositing;
pub mod image_resampling;
pub mod projection;
pub mod runs;
pub mod shear_warp;
pub mod translucent_classification;
pub mod translucent_shading;
pub mod warp;

pub mod classified_volume;
pub mod frame;
pub mod render;

pub mod buffer_pool;
pub mod processing_elements;
pub mod reference;
pub mod sort_last;

pub mod error;
pub mod quantitative_analysis;

#[cfg(any(test, feature = "test-support"))]
#[doc(hidden)]
pub mod test_support;

pub use classified_volume::{ClassifiedVolume, StaticVolume, TranslucentVolume};
pub use error::Error;
pub use frame_plan::{Fit, FramePlan, Framing, Light, RenderSettings, Shading};
pub use gradient_calculator::{GradientEstimator, GradientField};
pub use lighting::{Lighting, LightingModel, SpecularModel};
pub use render::{render, Frame};
pub use shading_table::{IndexFormat, ShadingTable, TableIndex};
pub use volume::Volume;
pub use voxeliser::{GeneratedVolume, Shape};
