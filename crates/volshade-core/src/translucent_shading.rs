//! The shades of a composited frame: the normals (a shading table of the
//! gradients, at most [`TRANSLUCENT_TABLE_BITS`] per component, or none for
//! unshaded compositing) and the frame's tables — the sample-distance
//! correction `α' = 1 − (1 − α)^Δ` by base opacity and the shade by stored
//! index — made once per frame from the plan's light.

use crate::frame_plan::FramePlan;
use crate::shading_table::{IndexFormat, ShadingTable};
use crate::shear_warp::{CompositePlan, CORRECTION_STEPS};

/// `table[i]` = the opacity of a sample Δ mm long whose 1 mm opacity is
/// i / 4096: `1 − (1 − α)^Δ`.
pub(crate) fn correction_table(correction: f32) -> Vec<f32> {
    (0..=CORRECTION_STEPS)
        .map(|i| {
            let alpha = i as f32 / CORRECTION_STEPS as f32;
            if correction == 1.0 || alpha >= 1.0 {
                alpha
            } else {
                1.0 - (1.0 - alpha).powf(correction)
            }
        })
        .collect()
}

pub use crate::shear_warp::{Normals, TRANSLUCENT_TABLE_BITS};

impl Normals {
    /// The table format a voxel's index is in; none when it stores its shade.
    pub(crate) fn format(&self) -> Option<IndexFormat> {
        match self {
            Normals::Table(format) => Some(*format),
            Normals::Double => None,
        }
    }

    /// The value a voxel with gradient `g` stores.
    #[inline(always)]
    pub(crate) fn index(&self, plan: &FramePlan, g: [i32; 3]) -> u16 {
        match self {
            Normals::Table(format) => format.index_of(g) as u16,
            Normals::Double => {
                plan.lighting
                    .shade_gradient(g.map(|v| v as f64), plan.spacing) as u16
            }
        }
    }
}

/// The frame's shades by stored index.
pub(crate) fn frame_shades(plan: &FramePlan, normals: &Normals) -> Vec<u8> {
    let m = plan.lighting.model();
    let flat = !(m.diffuse > 0.0 || m.specular > 0.0);
    match normals {
        Normals::Table(format) if flat => {
            vec![plan.lighting.shade_gradient([1.0, 0.0, 0.0], plan.spacing); format.entries()]
        }
        Normals::Table(format) => ShadingTable::build_at(
            plan.cpu,
            *format,
            &plan.lighting,
            plan.spacing,
            plan.threads,
        )
        .shades()
        .to_vec(),
        Normals::Double => (0..=255).collect(),
    }
}

/// The view's tables: correction by base opacity, shade by stored index.
/// Both are indexed by a stored u16 (a base opacity, a shade index), so
/// they hold an entry for every u16 and the compositing pass reads them
/// with no bounds check; the entries past the correction's 4097 and the
/// format's shades are never stored in a voxel.
pub(crate) struct FrameShades {
    pub(crate) correction: Box<[f32; 1 << 16]>,
    pub(crate) shades: Box<[f32; 1 << 16]>,
}

impl FrameShades {
    pub(crate) fn of(plan: &FramePlan, c: &CompositePlan, normals: &Normals) -> FrameShades {
        let table = |values: &mut dyn Iterator<Item = f32>| -> Box<[f32; 1 << 16]> {
            let mut t: Box<[f32; 1 << 16]> = vec![0f32; 1 << 16]
                .into_boxed_slice()
                .try_into()
                .expect("65536 entries");
            for (entry, v) in t.iter_mut().zip(values) {
                *entry = v;
            }
            t
        };
        FrameShades {
            correction: table(&mut correction_table(c.correction).into_iter()),
            shades: table(
                &mut frame_shades(plan, normals)
                    .into_iter()
                    .map(|s| s as f32 / 255.0),
            ),
        }
    }
}
