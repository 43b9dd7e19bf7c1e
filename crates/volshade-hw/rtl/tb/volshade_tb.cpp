// The co-simulation testbench: drives volshade_pe (Verilator) with a volume
// written by volshade and writes every clock's outputs to standard output,
// where volshade-hw's rtl module compares them with the model clock by clock.
//
// Usage: volshade_rtl_sim CONFIG VOXELS +lut=TABLE.hex
// CONFIG (little endian): u16 nx, ny, nz, pad; u32 plane; u8 cubic,
//   block_float, threshold, pad; i64 step[3][3] (per x, y, z: X, Y, D);
//   i64 origin[3]; u64 cycles.
// VOXELS: the stream, nx*ny*nz bytes; zeros are clocked in after it.
// Output per clock after reset, 56 bytes: u8 valid, grey, shade,
//   flags (bit 0 opaque, bit 2 key valid: the control unit's key registers,
//   one clock behind the rest; bit 1 write, two clocks behind); u32 stream
//   index; i16 gx, gy, gz, pad;
//   u32 table index; i64 X, Y, D; u64 key.
// stored_key is driven, while the control unit holds a voxel's key, with the
// key of the voxel it held before (all ones before the first), so its
// compare is exercised too; the decision appears a clock later.

#include "Vvolshade_pe.h"
#include "verilated.h"
#include "tb_io.h"
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <vector>

static const uint64_t POS_MASK = (uint64_t(1) << 41) - 1;
static int64_t sext(uint64_t v, int bits) {
    return int64_t(v << (64 - bits)) >> (64 - bits);
}

int main(int argc, char** argv) {
    Verilated::commandArgs(argc, argv);
    if (argc < 3) {
        std::fprintf(stderr, "usage: %s CONFIG VOXELS +lut=FILE\n", argv[0]);
        return 2;
    }
    std::vector<unsigned char> cfg, voxels;
    if (!read_file(argv[1], cfg) || cfg.size() != 120 || !read_file(argv[2], voxels)) {
        std::fprintf(stderr, "volshade_rtl_sim: cannot read %s or %s\n", argv[1], argv[2]);
        return 2;
    }
    Vvolshade_pe* top = new Vvolshade_pe;
    top->nx = get<uint16_t>(cfg, 0);
    top->ny = get<uint16_t>(cfg, 2);
    top->nz = get<uint16_t>(cfg, 4);
    top->plane = get<uint32_t>(cfg, 8);
    top->cubic = cfg[12];
    top->block_float = cfg[13];
    top->threshold = cfg[14];
    uint64_t* steps[9] = {&top->step_xx, &top->step_xy, &top->step_xd,
                          &top->step_yx, &top->step_yy, &top->step_yd,
                          &top->step_zx, &top->step_zy, &top->step_zd};
    for (int i = 0; i < 9; i++) *steps[i] = uint64_t(get<int64_t>(cfg, 16 + 8 * i)) & POS_MASK;
    top->origin_x = uint64_t(get<int64_t>(cfg, 88)) & POS_MASK;
    top->origin_y = uint64_t(get<int64_t>(cfg, 96)) & POS_MASK;
    top->origin_d = uint64_t(get<int64_t>(cfg, 104)) & POS_MASK;
    uint64_t cycles = get<uint64_t>(cfg, 112);
    top->stored_key = ~uint64_t(0);
    top->voxel_in = 0;
    top->clk = 0;
    top->rst = 1;
    top->eval();
    for (int i = 0; i < 8; i++) {
        top->clk = 1; top->eval();
        top->clk = 0; top->eval();
    }
    top->rst = 0;
    std::vector<unsigned char> out;
    out.reserve(56 << 14);
    uint64_t last_key = ~uint64_t(0);
    for (uint64_t t = 0; t < cycles; t++) {
        top->voxel_in = t < voxels.size() ? voxels[t] : 0;
        top->clk = 1; top->eval();
        top->clk = 0; top->eval();
        unsigned char r[56] = {0};
        r[0] = top->out_valid;
        r[1] = top->out_grey;
        r[2] = top->out_shade;
        r[3] = (top->out_opaque ? 1 : 0) | (top->out_write ? 2 : 0) | (top->out_key_valid ? 4 : 0);
        uint32_t index = top->out_index;
        int16_t g[3] = {int16_t(sext(top->out_gx, 13)), int16_t(sext(top->out_gy, 13)),
                        int16_t(sext(top->out_gz, 13))};
        uint32_t table_index = top->out_table_index;
        int64_t p[3] = {sext(top->out_x, 41), sext(top->out_y, 41), sext(top->out_d, 41)};
        uint64_t key = top->out_key;
        std::memcpy(r + 4, &index, 4);
        std::memcpy(r + 8, g, 6);
        std::memcpy(r + 16, &table_index, 4);
        std::memcpy(r + 20, p, 24);
        std::memcpy(r + 44, &key, 8);
        out.insert(out.end(), r, r + 56);
        // The key held now is compared with the one held before it.
        if (top->out_key_valid) {
            top->stored_key = last_key;
            last_key = key;
        }
        top->eval();
        if (out.size() >= (56u << 14)) {
            if (std::fwrite(out.data(), 1, out.size(), stdout) != out.size()) return 3;
            out.clear();
        }
    }
    if (!out.empty() && std::fwrite(out.data(), 1, out.size(), stdout) != out.size()) return 3;
    std::fflush(stdout);
    top->final();
    delete top;
    return 0;
}
