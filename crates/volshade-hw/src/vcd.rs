//! A Value Change Dump (IEEE 1364) of the pipeline, for GTKWave.
//!
//! Signals: the clock, the voxel entering, the 27 window registers, the
//! stage-1 column totals and entering rows, the stage-2 side totals and the
//! twice-buffered entering side, the stage-3 gradient, the index, the shade
//! and the output's valid flag and stream index. One timestep per half clock
//! period (the clock rises at even steps); values are written only when they
//! change. Meant for small volumes: [`MAX_VCD_VOXELS`].

use crate::Pipeline;
use std::io::Write;

/// The largest volume a waveform is written for.
pub const MAX_VCD_VOXELS: usize = 32_768;

struct Signal {
    name: String,
    width: u32,
    id: String,
}

/// Collects the waveform while the model runs.
pub struct VcdRecorder {
    signals: Vec<Signal>,
    last: Vec<Option<u64>>,
    body: Vec<u8>,
    half_period_ps: u64,
    clock: u64,
}

fn identifier(n: usize) -> String {
    // Printable ASCII 33..=126, base 94.
    let mut n = n;
    let mut s = String::new();
    loop {
        s.push((33 + (n % 94)) as u8 as char);
        n /= 94;
        if n == 0 {
            break;
        }
    }
    s
}

impl VcdRecorder {
    /// A recorder for a clock of `clock_ns`.
    pub fn new(clock_ns: f64) -> Self {
        let mut signals = Vec::new();
        let mut add = |name: String, width: u32| {
            let id = identifier(signals.len());
            signals.push(Signal { name, width, id });
        };
        add("clk".into(), 1);
        add("voxel_in".into(), 8);
        for j in 0..3 {
            for k in 0..3 {
                for d in 0..3 {
                    add(format!("window_j{j}_k{k}_d{d}"), 8);
                }
            }
        }
        for j in 0..3 {
            for k in 0..3 {
                add(format!("column_total_j{j}_k{k}"), 10);
            }
        }
        for k in 0..3 {
            add(format!("entering_row_k{k}"), 10);
        }
        for name in [
            "side_y_plus",
            "side_y_minus",
            "side_z_plus",
            "side_z_minus",
            "entering_side",
            "entering_buffer_1",
            "entering_buffer_2",
        ] {
            add(name.into(), 12);
        }
        for name in ["gradient_x", "gradient_y", "gradient_z"] {
            add(name.into(), 13);
        }
        add("table_index".into(), 24);
        add("shade".into(), 8);
        add("out_valid".into(), 1);
        add("out_stream_index".into(), 32);
        let n = signals.len();
        VcdRecorder {
            signals,
            last: vec![None; n],
            body: Vec::new(),
            half_period_ps: ((clock_ns * 1000.0) / 2.0).round().max(1.0) as u64,
            clock: 0,
        }
    }

    fn values(p: &Pipeline<'_>, voxel_in: u8) -> Vec<u64> {
        let g = &p.gradient;
        let mut v = vec![1, voxel_in as u64];
        for j in 0..3 {
            for k in 0..3 {
                for d in 0..3 {
                    v.push(g.window[j][k][d] as u64);
                }
            }
        }
        for j in 0..3 {
            for k in 0..3 {
                v.push(g.stage1.column_total[j][k] as u64);
            }
        }
        for k in 0..3 {
            v.push(g.stage1.entering_row[k] as u64);
        }
        let s2 = &g.stage2;
        for x in [
            s2.side_y_plus,
            s2.side_y_minus,
            s2.side_z_plus,
            s2.side_z_minus,
            s2.entering_side,
            s2.entering_buffer[0],
            s2.entering_buffer[1],
        ] {
            v.push(x as u64);
        }
        for c in g.stage3.gradient {
            v.push((c as i64 as u64) & 0x1FFF);
        }
        v.push(p.stage4.table_index as u64);
        v.push(p.stage5.shade as u64);
        let tag = &p.stage5.stage4.stage3.tag;
        v.push(tag.valid as u64);
        v.push(tag.stream_index as u64);
        v
    }

    /// Record the registers after one clock edge.
    pub fn record(&mut self, p: &Pipeline<'_>, voxel_in: u8) {
        let rise = 2 * self.clock * self.half_period_ps;
        let values = Self::values(p, voxel_in);
        let _ = writeln!(self.body, "#{rise}");
        for (i, (signal, value)) in self.signals.iter().zip(values).enumerate() {
            if self.last[i] == Some(value) {
                continue;
            }
            self.last[i] = Some(value);
            if signal.width == 1 {
                let _ = writeln!(self.body, "{}{}", value, signal.id);
            } else {
                let _ = writeln!(self.body, "b{:b} {}", value, signal.id);
            }
        }
        // The falling edge: only the clock changes.
        let _ = writeln!(
            self.body,
            "#{}\n0{}",
            rise + self.half_period_ps,
            self.signals[0].id
        );
        self.last[0] = Some(0);
        self.clock += 1;
    }

    /// The whole file.
    pub fn finish(self, out: &mut dyn Write) -> std::io::Result<()> {
        writeln!(out, "$date volshade hwsim $end")?;
        writeln!(
            out,
            "$version volshade-hw {} $end",
            env!("CARGO_PKG_VERSION")
        )?;
        writeln!(out, "$timescale 1ps $end")?;
        writeln!(out, "$scope module processing_element $end")?;
        for s in &self.signals {
            writeln!(out, "$var wire {} {} {} $end", s.width, s.id, s.name)?;
        }
        writeln!(out, "$upscope $end")?;
        writeln!(out, "$enddefinitions $end")?;
        out.write_all(&self.body)
    }
}
