// The co-simulation testbench of the 5x5x5 gradient calculator: drives
// wide_gradient_calculator (Verilator) with a volume written by volshade and
// writes every clock's outputs to standard output, where volshade-hw's rtl
// module compares them with the model clock by clock.
//
// Usage: volshade_wide_sim CONFIG VOXELS
// CONFIG (little endian, 24 bytes): u16 nx, ny, nz, pad; u32 plane, pad;
//   u64 cycles.
// VOXELS: the stream, nx*ny*nz bytes; zeros are clocked in after it.
// Output per clock after reset, 16 bytes: u8 valid, pad[3]; u32 stream
//   index; i16 gx, gy, gz, pad.

#include "Vwide_gradient_calculator.h"
#include "verilated.h"
#include "tb_io.h"
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <vector>

int main(int argc, char** argv) {
    Verilated::commandArgs(argc, argv);
    if (argc < 3) {
        std::fprintf(stderr, "usage: %s CONFIG VOXELS\n", argv[0]);
        return 2;
    }
    std::vector<unsigned char> cfg, voxels;
    if (!read_file(argv[1], cfg) || cfg.size() != 24 || !read_file(argv[2], voxels)) {
        std::fprintf(stderr, "volshade_wide_sim: cannot read %s or %s\n", argv[1], argv[2]);
        return 2;
    }
    Vwide_gradient_calculator* top = new Vwide_gradient_calculator;
    top->nx = get<uint16_t>(cfg, 0);
    top->ny = get<uint16_t>(cfg, 2);
    top->nz = get<uint16_t>(cfg, 4);
    top->plane = get<uint32_t>(cfg, 8);
    uint64_t cycles = get<uint64_t>(cfg, 16);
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
    out.reserve(16 << 14);
    for (uint64_t t = 0; t < cycles; t++) {
        top->voxel_in = t < voxels.size() ? voxels[t] : 0;
        top->clk = 1; top->eval();
        top->clk = 0; top->eval();
        unsigned char r[16] = {0};
        r[0] = top->out_valid;
        uint32_t index = top->out_index;
        int16_t g[3] = {int16_t(top->out_gx), int16_t(top->out_gy), int16_t(top->out_gz)};
        std::memcpy(r + 4, &index, 4);
        std::memcpy(r + 8, g, 6);
        out.insert(out.end(), r, r + 16);
        if (out.size() >= (16u << 14)) {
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
