//! Where a scan's voxels lie in the patient's frame, and how the renderer
//! shows it.
//!
//! Every direction and position a user gives (`--light`, `--axis-lights`
//! by name, `--cut` in mm) and every one printed (`info`'s extent) is in
//! one frame: **RAS**, millimetres, x toward the patient's right, y toward
//! anterior, z toward superior — the frame of NIfTI, 3D Slicer and FSL.
//! A file that states an orientation places its voxels by its direction
//! matrix and origin. A file that states none is placed as its format's
//! ecosystem reads it, voxel (0, 0, 0) at the origin: NRRD, MetaImage and
//! DICOM as LPS (DICOM's patient frame, which ITK and 3D Slicer assume for
//! them: an axial stack in DICOM row order shows its anterior side in
//! front), NIfTI (qform and sform codes 0), raw and `.den` in their stored
//! axes taken as RAS; `--assume-orientation CODE` states any other
//! ([`AxisCode`]), and `info`, `--json` and the viewer say what was
//! assumed. Generated volumes and `--orient none` use the stored axes.
//!
//! [`PatientFrame::display`] is the renderer's orientation: rotation 0 is
//! an upright frontal view (the viewer facing the patient, the patient's
//! left on the image's right, superior up). In the renderer's view frame
//! (x right, y down, depth away from the viewer) that is x → L, y → I,
//! depth → P. An unoriented file much thinner along one axis than along
//! both others (a single slice, a 2-D cine, a thin slab) is instead shown
//! face-on, as stored.

use crate::scalar_volume::ScalarVolume;
use volshade_core::axonometric_projection::{Rotation, IDENTITY};

/// RAS → display frame (x → L, y → I, depth → P).
const RAS_TO_DISPLAY: Rotation = [[-1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, -1.0, 0.0]];

/// An axis much thinner than both others: under this fraction of each.
const SLAB_RATIO: f64 = 0.5;

/// The six anatomical directions by name, as RAS unit vectors.
pub const DIRECTION_NAMES: [(&str, [f64; 3]); 6] = [
    ("right", [1.0, 0.0, 0.0]),
    ("left", [-1.0, 0.0, 0.0]),
    ("anterior", [0.0, 1.0, 0.0]),
    ("posterior", [0.0, -1.0, 0.0]),
    ("superior", [0.0, 0.0, 1.0]),
    ("inferior", [0.0, 0.0, -1.0]),
];

/// Which way each stored axis runs in the patient: three letters, one per
/// axis, naming the direction it increases toward (`RAS`: x toward the
/// right, y anterior, z superior; `LPS`: DICOM's; any of the 48 with one
/// of R/L, A/P, S/I each).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct AxisCode([u8; 3]);

impl AxisCode {
    pub const RAS: AxisCode = AxisCode(*b"RAS");
    pub const LPS: AxisCode = AxisCode(*b"LPS");

    /// Parse a code such as `RAS`, `lps`, `LAS`.
    pub fn parse(text: &str) -> Result<Self, String> {
        let upper = text.trim().to_ascii_uppercase();
        let bytes: [u8; 3] = upper.as_bytes().try_into().map_err(|_| {
            format!("'{text}' is not three letters, one of R/L, A/P, S/I for each stored axis (RAS, LPS, LAS, …)")
        })?;
        let mut seen = [false; 3];
        for b in bytes {
            let Some(axis) = Self::patient_axis(b) else {
                return Err(format!(
                    "'{text}': '{}' is not one of R, L, A, P, S, I",
                    b as char
                ));
            };
            if std::mem::replace(&mut seen[axis], true) {
                return Err(format!(
                    "'{text}' names one patient axis twice; each of R/L, A/P, S/I once"
                ));
            }
        }
        Ok(AxisCode(bytes))
    }

    fn patient_axis(letter: u8) -> Option<usize> {
        match letter {
            b'R' | b'L' => Some(0),
            b'A' | b'P' => Some(1),
            b'S' | b'I' => Some(2),
            _ => None,
        }
    }

    /// The RAS unit vector each stored axis increases toward.
    pub fn axes(self) -> [[f64; 3]; 3] {
        self.0.map(|b| {
            let mut v = [0.0; 3];
            let axis = Self::patient_axis(b).expect("checked when made");
            v[axis] = if matches!(b, b'R' | b'A' | b'S') {
                1.0
            } else {
                -1.0
            };
            v
        })
    }

    /// The code of axes that each lie along a RAS axis, if they do.
    pub fn of_axes(axes: &[[f64; 3]; 3]) -> Option<Self> {
        let mut code = [0u8; 3];
        for (c, a) in axes.iter().enumerate() {
            let k = (0..3).find(|&k| a[k].abs() > 1.0 - 1e-9)?;
            code[c] = [[b'R', b'L'], [b'A', b'P'], [b'S', b'I']][k][(a[k] < 0.0) as usize];
        }
        Self::parse(std::str::from_utf8(&code).ok()?).ok()
    }

    pub fn name(self) -> String {
        String::from_utf8_lossy(&self.0).into_owned()
    }

    /// What a file of `format` that states no orientation is taken as.
    pub fn assumed_for(format: crate::scalar_volume::Format) -> Self {
        use crate::scalar_volume::Format;
        match format {
            Format::Nrrd | Format::MetaImage | Format::Dicom => AxisCode::LPS,
            _ => AxisCode::RAS,
        }
    }
}

/// A scan's voxel grid placed in the patient's RAS frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PatientFrame {
    /// `axes[c]`: the RAS unit vector stored axis c increases toward
    /// (orthonormal, with the file's handedness).
    pub axes: [[f64; 3]; 3],
    /// RAS position of voxel (0, 0, 0), mm.
    pub origin: [f64; 3],
    /// mm per voxel along each stored axis.
    pub spacing: [f64; 3],
    /// Whether the file stated the orientation (else `axes` is what was
    /// assumed: [`PatientFrame::assumed_code`]).
    pub stated: bool,
    /// Whether an unoriented volume is a slab shown face-on (see the module docs).
    slab_axis: Option<usize>,
}

impl PatientFrame {
    /// The frame as 21 numbers, for a process that read the file to send
    /// to those that did not ([`PatientFrame::from_numbers`] undoes it).
    pub fn to_numbers(&self) -> [f64; 21] {
        let mut n = [0.0; 21];
        for c in 0..3 {
            n[3 * c..3 * c + 3].copy_from_slice(&self.axes[c]);
        }
        n[9..12].copy_from_slice(&self.origin);
        n[12..15].copy_from_slice(&self.spacing);
        n[15] = self.stated as u8 as f64;
        n[16] = self.slab_axis.map_or(-1.0, |a| a as f64);
        n
    }

    /// The frame [`PatientFrame::to_numbers`] gave.
    pub fn from_numbers(n: &[f64; 21]) -> Self {
        let v = |k: usize| [n[k], n[k + 1], n[k + 2]];
        PatientFrame {
            axes: [v(0), v(3), v(6)],
            origin: v(9),
            spacing: v(12),
            stated: n[15] != 0.0,
            slab_axis: (0.0..3.0).contains(&n[16]).then_some(n[16] as usize),
        }
    }

    /// The stored axes taken as RAS, voxel (0, 0, 0) at the origin.
    pub fn stored(dims: [usize; 3], spacing: [f64; 3]) -> Self {
        PatientFrame {
            axes: IDENTITY,
            origin: [0.0; 3],
            spacing,
            stated: false,
            slab_axis: slab_axis(dims, spacing),
        }
    }

    /// Stored axes running as `code` says, voxel (0, 0, 0) at the origin.
    pub fn assumed(dims: [usize; 3], spacing: [f64; 3], code: AxisCode) -> Self {
        PatientFrame {
            axes: code.axes(),
            ..Self::stored(dims, spacing)
        }
    }

    /// What was assumed of a file that stated no orientation (None when it
    /// stated one).
    pub fn assumed_code(&self) -> Option<AxisCode> {
        match self.stated {
            true => None,
            false => AxisCode::of_axes(&self.axes),
        }
    }

    /// The frame a file states, or, if it states none (or its direction
    /// matrix is degenerate), its format's assumption.
    pub fn of(volume: &ScalarVolume) -> Self {
        Self::of_assuming(volume, None)
    }

    /// [`PatientFrame::of`], with `assume` instead of the format's
    /// assumption for a file that states no orientation.
    pub fn of_assuming(volume: &ScalarVolume, assume: Option<AxisCode>) -> Self {
        // A slab read (`part`) is placed by the whole volume it is part of.
        let dims = volume.part.as_ref().map_or(volume.dims, |p| p.dims);
        let code = assume.unwrap_or_else(|| AxisCode::assumed_for(volume.format));
        let stored = Self::assumed(dims, volume.spacing, code);
        if !volume.oriented {
            return stored;
        }
        // LPS columns → RAS, then Gram–Schmidt, keeping the handedness.
        let d = volume.direction;
        let mut axes = [0, 1, 2].map(|c| [-d[0][c], -d[1][c], d[2][c]]);
        for i in 0..3 {
            for j in 0..i {
                let dot = dot(axes[i], axes[j]);
                for k in 0..3 {
                    axes[i][k] -= dot * axes[j][k];
                }
            }
            let length = dot(axes[i], axes[i]).sqrt();
            if length.is_nan() || length <= 1e-9 {
                return stored;
            }
            axes[i] = axes[i].map(|v| v / length);
        }
        let o = volume.origin;
        PatientFrame {
            axes,
            origin: [-o[0], -o[1], o[2]],
            spacing: volume.spacing,
            stated: true,
            slab_axis: None,
        }
    }

    /// The renderer's orientation: rotation 0 is the upright frontal view
    /// (or, for an unoriented slab, the face-on view as stored).
    pub fn display(&self) -> Rotation {
        match self.slab_axis {
            Some(2) => IDENTITY,
            // x to depth, y down, z to the left: a proper rotation.
            Some(0) => [[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]],
            // x right, y to depth, z up.
            Some(_) => [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]],
            None => {
                let mut m = [[0.0; 3]; 3];
                for (r, row) in m.iter_mut().enumerate() {
                    for (c, value) in row.iter_mut().enumerate() {
                        *value = dot(RAS_TO_DISPLAY[r], self.axes[c]);
                    }
                }
                m
            }
        }
    }

    /// A RAS direction in the volume's physical frame (components along
    /// the stored axes), as the renderer's `light` takes it.
    pub fn direction_in_volume(&self, ras: [f64; 3]) -> [f64; 3] {
        self.axes.map(|axis| dot(axis, ras))
    }

    /// The stored axis nearest a RAS direction, and whether the direction
    /// points along it (true) or against it.
    pub fn nearest_axis(&self, ras: [f64; 3]) -> (usize, bool) {
        let v = self.direction_in_volume(ras);
        let axis = (0..3)
            .max_by(|&a, &b| v[a].abs().total_cmp(&v[b].abs()))
            .unwrap_or(0);
        (axis, v[axis] > 0.0)
    }

    /// The voxel index coordinates of a RAS point in mm.
    pub fn index_of(&self, ras: [f64; 3]) -> [f64; 3] {
        let d = [0, 1, 2].map(|k| ras[k] - self.origin[k]);
        [0, 1, 2].map(|c| dot(self.axes[c], d) / self.spacing[c])
    }

    /// The RAS point in mm of voxel index coordinates.
    pub fn position_of(&self, index: [f64; 3]) -> [f64; 3] {
        [0, 1, 2].map(|k| {
            self.origin[k]
                + (0..3)
                    .map(|c| self.axes[c][k] * self.spacing[c] * index[c])
                    .sum::<f64>()
        })
    }

    /// Whether every stored axis lies along a RAS axis (within 1e-6), so
    /// that a box in mm is a box of voxel indices.
    pub fn is_axis_aligned(&self) -> bool {
        self.axes
            .iter()
            .all(|a| a.iter().filter(|v| v.abs() > 1e-6).count() == 1)
    }
}

/// Most |cos| between two stated axes taken as orthogonal (0.06°).
const MAX_SHEAR_COSINE: f64 = 1e-3;

/// A file whose stated axes are not at right angles (a sheared grid, such
/// as a tilted CT gantry's) is refused where it would be placed: the
/// renderer draws orthogonal grids, and orthogonalising silently would
/// print and render another geometry than the file's.
pub fn check_orthogonal(volume: &ScalarVolume) -> Result<(), crate::error::FormatError> {
    if !volume.oriented {
        return Ok(());
    }
    let d = volume.direction;
    let column = |c: usize| [d[0][c], d[1][c], d[2][c]];
    for (a, b) in [(0, 1), (0, 2), (1, 2)] {
        let cos = dot(column(a), column(b)).clamp(-1.0, 1.0);
        if cos.abs() > MAX_SHEAR_COSINE {
            let path = volume.sources.first().cloned().unwrap_or_default();
            return Err(crate::error::FormatError::header(
                &path,
                "orientation",
                format!(
                    "stored axes {a} and {b} meet at {:.2}° (a sheared grid, e.g. a tilted gantry); volshade draws orthogonal grids: resample it, or --orient none reads the stored axes",
                    cos.acos().to_degrees()
                ),
            ));
        }
    }
    Ok(())
}

/// The axis of a grid much thinner than both others, if any.
fn slab_axis(dims: [usize; 3], spacing: [f64; 3]) -> Option<usize> {
    let e = [0, 1, 2].map(|k| dims[k] as f64 * spacing[k]);
    (0..3).find(|&a| (0..3).all(|b| b == a || e[a] < SLAB_RATIO * e[b]))
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// A direction by name: one of [`DIRECTION_NAMES`] or several joined by
/// `-` (`anterior-left-superior`), as a RAS unit vector.
pub fn named_direction(name: &str) -> Option<[f64; 3]> {
    let mut sum = [0.0; 3];
    for part in name.split('-') {
        let (_, v) = DIRECTION_NAMES.iter().find(|(n, _)| *n == part)?;
        for k in 0..3 {
            sum[k] += v[k];
        }
    }
    let length = dot(sum, sum).sqrt();
    (length > 0.5).then(|| sum.map(|v| v / length))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scalar_volume::{Format, Rescale, VoxelType, IDENTITY_DIRECTION};

    fn scan(direction: [[f64; 3]; 3], origin: [f64; 3], oriented: bool) -> ScalarVolume {
        ScalarVolume {
            notes: Vec::new(),
            dims: [10, 12, 8],
            time_points: 1,
            spacing: [2.0, 2.0, 3.0],
            voxel_type: VoxelType::U8,
            data: vec![0; 960],
            rescale: Rescale::IDENTITY,
            direction,
            origin,
            oriented,
            format: Format::Nifti,
            sources: Vec::new(),
            nifti: None,
            colour: None,
            part: None,
        }
    }

    #[test]
    fn an_unoriented_scan_is_ras_and_shown_from_the_front() {
        let f = PatientFrame::of(&scan(IDENTITY_DIRECTION, [0.0; 3], false));
        assert!(!f.stated);
        assert_eq!(f.axes, IDENTITY);
        // x (right) to the image's left, y (anterior) toward the viewer, z (superior) up.
        assert_eq!(
            f.display(),
            [[-1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, -1.0, 0.0]]
        );
        assert_eq!(
            f.nearest_axis(named_direction("anterior").unwrap()),
            (1, true)
        );
        assert_eq!(f.index_of([3.0, 4.0, 9.0]), [1.5, 2.0, 3.0]);
    }

    #[test]
    fn an_lps_scan_is_placed_by_its_direction_and_origin() {
        // Stored LPS identity: x toward left, y posterior, z superior.
        let f = PatientFrame::of(&scan(IDENTITY_DIRECTION, [10.0, 20.0, 30.0], true));
        assert_eq!(
            f.axes,
            [[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]]
        );
        assert_eq!(f.origin, [-10.0, -20.0, 30.0]);
        assert_eq!(f.nearest_axis(named_direction("left").unwrap()), (0, true));
        assert_eq!(
            f.nearest_axis(named_direction("anterior").unwrap()),
            (1, false)
        );
        for index in [[0.0, 0.0, 0.0], [2.5, 7.0, 1.0], [9.0, 11.0, 7.0]] {
            let back = f.index_of(f.position_of(index));
            assert!(
                (0..3).all(|k| (back[k] - index[k]).abs() < 1e-12),
                "{back:?}"
            );
        }
        assert!(f.is_axis_aligned());
        // Display: LPS x (left) to the image's right, z up.
        let d = f.display();
        assert_eq!([d[0][0], d[1][2], d[2][1]], [1.0, -1.0, 1.0]);
    }

    #[test]
    fn a_thin_unoriented_slab_is_shown_face_on() {
        let mut v = scan(IDENTITY_DIRECTION, [0.0; 3], false);
        v.dims = [256, 256, 1];
        assert_eq!(PatientFrame::of(&v).display(), IDENTITY);
        v.dims = [1, 256, 256];
        let d = PatientFrame::of(&v).display();
        // A proper rotation that sends x to depth.
        assert_eq!([d[2][0], d[0][0], d[1][0]], [1.0, 0.0, 0.0]);
        let det = d[0][0] * (d[1][1] * d[2][2] - d[1][2] * d[2][1])
            - d[0][1] * (d[1][0] * d[2][2] - d[1][2] * d[2][0])
            + d[0][2] * (d[1][0] * d[2][1] - d[1][1] * d[2][0]);
        assert_eq!(det, 1.0);
    }

    #[test]
    fn names_combine_into_unit_directions() {
        let s = 1.0 / 2f64.sqrt();
        assert_eq!(named_direction("anterior-left"), Some([-s, s, 0.0]));
        assert_eq!(named_direction("left-right"), None);
        assert_eq!(named_direction("up"), None);
    }
}
