//! Static mode: the same volume seen from a new view every frame.
//!
//! When the volume does not change between frames, the work that depends
//! only on the volume is done once, as VolPack does with its pre-classified
//! volume: classification (which voxels are opaque), the occlusion test of
//! `deferred_shading` at radius 1 (which opaque voxels have a fully opaque
//! 3×3×3 block), and the gradient of every voxel that is left. What remains
//! is the *surface list*: the opaque voxels with a transparent voxel among
//! their 26 neighbours, in stream order, each with its gradient. A frame then
//! costs the shading table, one projection and key per listed voxel, and one
//! shade per covered pixel: it grows with the surface, not with the volume.
//!
//! The keys carry the voxel's place in the list instead of its stream index;
//! the list is in stream order, so every comparison of keys, and so every
//! pixel, comes out as in streaming mode. A frame whose view the occlusion
//! check cannot prove at radius 1 (or that has axis lights or cut-aways,
//! which change opacity per frame) is rendered by streaming the volume
//! instead, so the bytes never differ: tests hold the two modes equal.

use super::deferred_shading::{
    gradient_at, neighbourhood, shade_winners, KeyImage, Occlusion, OpaquePlanes,
};
use super::{
    ms, on_processing_elements, plan, render, shade_in_bands, slab_ranges, Frame, RenderSettings,
    Shading, StageTimings, CENTRAL, CUBIC, SOBEL, ZUCKER_HUMMEL,
};
use super::{DoublePrecisionStage, ExactNormalStage, LazyTableStage, ShadeStage};
use crate::control_unit::{visibility_key, EMPTY};
use crate::error::Error;
use crate::gradient_calculator::GradientEstimator;
use crate::image_resampling::magnify_on;
use crate::shading_table::{IndexFormat, LazyShadingTable, TableIndex};
use crate::simd::CpuLevel;
use crate::volume::Volume;
use std::time::Instant;

/// One preparing thread's share of the surface list.
#[derive(Default)]
struct Part {
    voxels: Vec<[u32; 3]>,
    gradients: Vec<[i32; 3]>,
    neighbours: Vec<u32>,
    opaque: usize,
}

/// A volume prepared for static mode at one threshold and estimator.
#[derive(Clone, Debug)]
pub struct ClassifiedVolume {
    volume: Volume,
    threshold: u8,
    estimator: GradientEstimator,
    /// The surface list: (x, y, z) of each listed voxel, in stream order.
    voxels: Vec<[u32; 3]>,
    /// The integer gradient of each listed voxel.
    gradients: Vec<[i32; 3]>,
    /// Which of each listed voxel's 27-voxel neighbourhood is opaque (bit
    /// (dz+1)·9 + (dy+1)·3 + (dx+1)), for the per-frame occlusion test.
    neighbours: Vec<u32>,
    /// Opaque voxels in the volume (listed or not).
    opaque: usize,
}

impl ClassifiedVolume {
    /// Classify `volume` at `threshold` and compute the surface list's
    /// gradients with `estimator`, on `threads` threads.
    pub fn prepare(
        volume: &Volume,
        threshold: u8,
        estimator: GradientEstimator,
        threads: usize,
    ) -> Self {
        let [nx, ny, nz] = volume.dims();
        let level = CpuLevel::current();
        let slabs = slab_ranges(nz, threads.clamp(1, super::MAX_THREADS));
        let parts: Vec<Part> = on_processing_elements(&slabs, |planes| {
            let mut masks = OpaquePlanes::new(volume, threshold, level, planes.start);
            let mut inside = vec![0u64; crate::simd::mask_words(nx)];
            let mut part = Part::default();
            for z in planes {
                masks.advance_to(z);
                for y in 0..ny {
                    masks.inside_block(y, &mut inside);
                    for (word, (&o, &i)) in masks.row(y).iter().zip(&inside).enumerate() {
                        part.opaque += o.count_ones() as usize;
                        let mut bits = o & !i;
                        while bits != 0 {
                            let x = word * 64 + bits.trailing_zeros() as usize;
                            bits &= bits - 1;
                            let voxel = [x, y, z];
                            part.voxels.push([x as u32, y as u32, z as u32]);
                            let n = neighbourhood(volume, voxel);
                            part.neighbours.push(
                                n.iter()
                                    .enumerate()
                                    .fold(0, |m, (k, &g)| m | ((g >= threshold) as u32) << k),
                            );
                            part.gradients.push(match estimator.id() {
                                CENTRAL => gradient_at::<CENTRAL>(volume, voxel),
                                CUBIC => gradient_at::<CUBIC>(volume, voxel),
                                SOBEL => gradient_at::<SOBEL>(volume, voxel),
                                _ => gradient_at::<ZUCKER_HUMMEL>(volume, voxel),
                            });
                        }
                    }
                }
            }
            part
        });
        let _ = nx;
        let mut c = ClassifiedVolume {
            volume: volume.clone(),
            threshold,
            estimator,
            voxels: Vec::new(),
            gradients: Vec::new(),
            neighbours: Vec::new(),
            opaque: 0,
        };
        for part in parts {
            c.voxels.extend(part.voxels);
            c.gradients.extend(part.gradients);
            c.neighbours.extend(part.neighbours);
            c.opaque += part.opaque;
        }
        c
    }

    /// Voxels in the surface list.
    pub fn surface_voxels(&self) -> usize {
        self.voxels.len()
    }

    /// Opaque voxels in the volume.
    pub fn opaque_voxels(&self) -> usize {
        self.opaque
    }

    pub fn volume(&self) -> &Volume {
        &self.volume
    }

    /// Whether `settings` can be drawn from the surface list (else a frame streams the volume).
    pub fn serves(&self, settings: &RenderSettings) -> Result<bool, Error> {
        let p = plan(&self.volume, settings)?;
        Ok(settings.threshold == self.threshold
            && settings.estimator == self.estimator
            && !settings.axis_lights.is_active()
            && !settings.cut_away.is_active()
            && Occlusion::of(&p.projection, p.footprint).is_some())
    }

    /// Render one frame: the same bytes as [`render`] of the volume.
    pub fn render(&self, settings: &RenderSettings) -> Result<Frame, Error> {
        if !self.serves(settings)? {
            return render(&self.volume, settings);
        }
        let plan = plan(&self.volume, settings)?;
        let mut timings = StageTimings::default();
        let threads = settings.threads.clamp(1, super::MAX_THREADS);

        // Visibility: each thread keys a contiguous run of the list.
        let started = Instant::now();
        let [bw, bh] = plan.base_size;
        let n = self.voxels.len();
        let hidden_by =
            Occlusion::of(&plan.projection, plan.footprint).map_or(u32::MAX, |o| o.mask());
        let dims = self.volume.dims();
        let parts = threads.min(n.max(1));
        let runs: Vec<std::ops::Range<usize>> = (0..parts)
            .map(|t| (t * n / parts)..((t + 1) * n / parts))
            .collect();
        let key_images: Vec<Vec<u64>> = on_processing_elements(&runs, |range| {
            let (voxels, plan) = (&self.voxels[range.clone()], &plan);
            let neighbours = &self.neighbours[range.clone()];
            let mut keys = vec![EMPTY; bw * bh];
            let mut image = KeyImage {
                keys: &mut keys,
                width: bw,
                height: bh,
            };
            // The projection as three per-axis tables: each
            // position is a sum of three table entries, the
            // adders' exact integers without a multiply.
            let p = &plan.projection;
            let [nx, ny, nz] = dims;
            let axis = |a: usize, n: usize| -> Vec<[i64; 3]> {
                (0..n as i64).map(|i| p.step[a].map(|s| s * i)).collect()
            };
            let (ax, ay, az) = (axis(0, nx), axis(1, ny), axis(2, nz));
            let fp = plan.footprint;
            for (k, (&[x, y, z], &n)) in voxels.iter().zip(neighbours).enumerate() {
                if n & hidden_by == hidden_by {
                    continue; // its nearer neighbours are all opaque
                }
                let (px, py, pz) = (ax[x as usize], ay[y as usize], az[z as usize]);
                let at = [0, 1, 2].map(|i| p.origin[i] + px[i] + py[i] + pz[i]);
                let key = visibility_key(at[2], range.start + k);
                if fp == 1 {
                    image.splat::<1>(at[0], at[1], key);
                } else {
                    image.splat::<2>(at[0], at[1], key);
                }
            }
            keys
        });
        timings.pipeline_ms = ms(started);

        let started = Instant::now();
        let keys = super::deferred_shading::merge_keys(key_images);
        timings.merge_ms = ms(started);

        let started = Instant::now();
        let volume = &self.volume;
        let base = shade_in_bands(&keys, plan.base_size, threads, |keys, shades| {
            with_lazy_shade_stage!(settings, plan, volume, |stage| self
                .shade_band(stage, keys, shades, bw))
        });
        timings.shading_ms = ms(started);

        let started = Instant::now();
        let [width, height] = settings.image_size;
        let image = if plan.base_size == settings.image_size {
            base
        } else {
            magnify_on(&base, width, height, plan.magnification, threads)
        };
        timings.resampling_ms = ms(started);
        Ok(Frame {
            image,
            plan,
            timings,
        })
    }

    fn shade_band<S: ShadeStage>(&self, stage: &S, keys: &[u64], shades: &mut [u8], width: usize) {
        shade_winners(keys, shades, Some(width), |k| {
            let [x, y, z] = self.voxels[k as usize];
            stage.shade(
                self.gradients[k as usize],
                [x as usize, y as usize, z as usize],
            )
        });
    }
}
