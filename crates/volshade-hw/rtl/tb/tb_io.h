// What both co-simulation testbenches share: reading a whole file, and a
// little-endian field of a byte buffer.
#pragma once
#include <cstdio>
#include <cstring>
#include <vector>

static bool read_file(const char* path, std::vector<unsigned char>& out) {
    FILE* f = std::fopen(path, "rb");
    if (!f) return false;
    unsigned char buf[1 << 16];
    size_t n;
    while ((n = std::fread(buf, 1, sizeof buf, f)) > 0) out.insert(out.end(), buf, buf + n);
    std::fclose(f);
    return true;
}

template <typename T> static T get(const std::vector<unsigned char>& b, size_t at) {
    T v;
    std::memcpy(&v, b.data() + at, sizeof v);
    return v;
}
