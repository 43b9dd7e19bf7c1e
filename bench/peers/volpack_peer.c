/*
 * volpack_peer.c: the outside measure for `volshade bench --mode static`.
 *
 * Renders an 8-bit volume with VolPack's pre-classified shear-warp renderer
 * (vpRenderClassifiedVolume, Debian package libvolpack1-dev) from the same
 * sequence of views as volshade's bench: frame k turns (17 + 7k, 29 + 11k,
 * 3k) degrees about x, then y, then z. Classification is a step at the
 * threshold (opacity 0 below, 1 at or above), as volshade's; the shading
 * table is VolPack's normal-indexed lookup shader, rebuilt every frame
 * (vpShadeTable), as volshade rebuilds its table every frame. The volume
 * is fitted as volshade fits it: its bounding-box diagonal spans 90% of the
 * image's smaller edge.
 *
 * usage: volpack_peer RAW NX NY NZ WIDTH HEIGHT FRAMES THRESHOLD|ramp:LO:HI:A [OUT.pgm]
 *
 * With ramp:LO:HI:A the classification is translucent instead: opacity 0
 * up to grey LO, rising linearly to A at HI and held to 255 (volshade's
 * `--opacity LO:0,HI:A,255:A`), every voxel with any opacity kept
 * (VP_MIN_VOXEL_OPACITY 0.001) and rays stopped at opacity 0.99, as
 * volshade's default termination.
 * prints one JSON object: prepare_ms, ms_per_frame (median), fps.
 *
 * Nothing of VolPack ships with volshade; this program is built only by
 * bench/peers/run.sh.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <volpack.h>

typedef struct {
    short normal;
    unsigned char density;
    unsigned char gradient;
} RawVoxel;

static RawVoxel *dummy_voxel;

#define NORMAL_FIELD 0
#define DENSITY_FIELD 1
#define GRADIENT_FIELD 2

static double now_ms(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return t.tv_sec * 1e3 + t.tv_nsec / 1e6;
}

static int compare(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static void check(vpContext *vpc, vpResult r, const char *what) {
    if (r != VP_OK) {
        fprintf(stderr, "volpack_peer: %s: %s\n", what, vpGetErrorString(vpGetError(vpc)));
        exit(1);
    }
}

int main(int argc, char **argv) {
    if (argc < 9) {
        fprintf(stderr, "usage: %s RAW NX NY NZ WIDTH HEIGHT FRAMES THRESHOLD [OUT.pgm]\n", argv[0]);
        return 2;
    }
    int nx = atoi(argv[2]), ny = atoi(argv[3]), nz = atoi(argv[4]);
    int width = atoi(argv[5]), height = atoi(argv[6]), frames = atoi(argv[7]);
    int ramp_lo = 0, ramp_hi = 0;
    double ramp_a = 0.0;
    int translucent = sscanf(argv[8], "ramp:%d:%d:%lf", &ramp_lo, &ramp_hi, &ramp_a) == 3;
    int threshold = translucent ? 1 : atoi(argv[8]);
    if (translucent && !(0 <= ramp_lo && ramp_lo < ramp_hi && ramp_hi <= 255 && ramp_a > 0.0 && ramp_a <= 1.0)) {
        fprintf(stderr, "volpack_peer: ramp:LO:HI:A needs 0 <= LO < HI <= 255 and 0 < A <= 1\n");
        return 2;
    }
    if (nx < 1 || ny < 1 || nz < 1 || width < 1 || height < 1 || frames < 1 || threshold < 1 || threshold > 255) {
        fprintf(stderr, "volpack_peer: dimensions, image, frames must be positive; threshold 1..=255\n");
        return 2;
    }
    size_t count = (size_t)nx * ny * nz;
    unsigned char *density = malloc(count);
    FILE *f = fopen(argv[1], "rb");
    if (!f || !density || fread(density, 1, count, f) != count) {
        fprintf(stderr, "volpack_peer: cannot read %zu voxels from %s\n", count, argv[1]);
        return 1;
    }
    fclose(f);

    vpContext *vpc = vpCreateContext();
    check(vpc, vpSetVolumeSize(vpc, nx, ny, nz), "vpSetVolumeSize");
    check(vpc, vpSetVoxelSize(vpc, sizeof(RawVoxel), 3, 1, 1), "vpSetVoxelSize");
    check(vpc, vpSetVoxelField(vpc, NORMAL_FIELD, sizeof(short), vpFieldOffset(dummy_voxel, normal), VP_NORM_MAX), "normal field");
    check(vpc, vpSetVoxelField(vpc, DENSITY_FIELD, sizeof(unsigned char), vpFieldOffset(dummy_voxel, density), 255), "density field");
    check(vpc, vpSetVoxelField(vpc, GRADIENT_FIELD, sizeof(unsigned char), vpFieldOffset(dummy_voxel, gradient), VP_GRAD_MAX), "gradient field");
    RawVoxel *voxels = malloc(count * sizeof(RawVoxel));
    if (!voxels) {
        fprintf(stderr, "volpack_peer: out of memory\n");
        return 1;
    }
    check(vpc, vpSetRawVoxels(vpc, voxels, count * sizeof(RawVoxel), sizeof(RawVoxel),
                              nx * sizeof(RawVoxel), (size_t)nx * ny * sizeof(RawVoxel)), "vpSetRawVoxels");

    /* A step at the threshold: the same opaque voxels as volshade's. */
    float density_ramp[256];
    int ramp_x[4] = {0, threshold - 1, threshold, 255};
    float ramp_y[4] = {0.0f, 0.0f, 1.0f, 1.0f};
    if (threshold == 1) /* the ramp's points must increase: 0 → 0, 1.. → 1 */
        vpRamp(density_ramp, sizeof(float), 3, ramp_x + 1, ramp_y + 1);
    else
        vpRamp(density_ramp, sizeof(float), 4, ramp_x, ramp_y);
    density_ramp[0] = 0.0f;
    if (translucent) {
        for (int v = 0; v < 256; v++)
            density_ramp[v] = v <= ramp_lo ? 0.0f
                            : v >= ramp_hi ? (float)ramp_a
                            : (float)(ramp_a * (v - ramp_lo) / (double)(ramp_hi - ramp_lo));
    }
    check(vpc, vpSetClassifierTable(vpc, 0, DENSITY_FIELD, density_ramp, sizeof(density_ramp)), "classifier");
    check(vpc, vpSetd(vpc, VP_MIN_VOXEL_OPACITY, translucent ? 0.001 : 0.05), "min opacity");

    double started = now_ms();
    check(vpc, vpClassifyScalars(vpc, density, count, DENSITY_FIELD, GRADIENT_FIELD, NORMAL_FIELD), "vpClassifyScalars");
    double prepare_ms = now_ms() - started;

    float shade_table[VP_NORM_MAX + 1];
    check(vpc, vpSetLookupShader(vpc, 1, 1, NORMAL_FIELD, shade_table, sizeof(shade_table), 0, NULL, 0), "shader");
    vpSetMaterial(vpc, VP_MATERIAL0, VP_AMBIENT, VP_BOTH_SIDES, 0.1, 0.1, 0.1);
    vpSetMaterial(vpc, VP_MATERIAL0, VP_DIFFUSE, VP_BOTH_SIDES, 0.75, 0.75, 0.75);
    vpSetMaterial(vpc, VP_MATERIAL0, VP_SPECULAR, VP_BOTH_SIDES, 0.25, 0.25, 0.25);
    vpSetMaterial(vpc, VP_MATERIAL0, VP_SHINYNESS, VP_BOTH_SIDES, 24.0, 0.0, 0.0);
    /* VolPack looks along +z with y up: the viewer's upper left, as volshade's default light. */
    vpSetLight(vpc, VP_LIGHT0, VP_DIRECTION, -0.4, 0.5, 1.0);
    vpSetLight(vpc, VP_LIGHT0, VP_COLOR, 1.0, 1.0, 1.0);
    vpEnable(vpc, VP_LIGHT0, 1);

    /* VolPack maps the volume's largest dimension onto -0.5..0.5. */
    int largest = nx > ny ? (nx > nz ? nx : nz) : (ny > nz ? ny : nz);
    double diagonal = sqrt((double)nx * nx + (double)ny * ny + (double)nz * nz) / largest;
    double half = 0.5 * diagonal / 0.9;
    double aspect = (double)width / height;
    double hx = aspect >= 1 ? half * aspect : half, hy = aspect >= 1 ? half : half / aspect;
    vpCurrentMatrix(vpc, VP_PROJECT);
    vpIdentityMatrix(vpc);
    check(vpc, vpWindow(vpc, VP_PARALLEL, -hx, hx, -hy, hy, -half, half), "vpWindow");
    vpCurrentMatrix(vpc, VP_MODEL);
    vpSeti(vpc, VP_CONCAT_MODE, VP_CONCAT_LEFT);

    unsigned char *image = malloc((size_t)width * height);
    check(vpc, vpSetImage(vpc, image, width, height, width, VP_LUMINANCE), "vpSetImage");
    check(vpc, vpSetd(vpc, VP_MAX_RAY_OPACITY, translucent ? 0.99 : 0.95), "max ray opacity");

    double *times = malloc(sizeof(double) * frames);
    for (int frame = 0; frame <= frames; frame++) {
        int k = frame > 0 ? frame - 1 : 0; /* frame 0 warms up on view 0 */
        vpIdentityMatrix(vpc);
        vpRotate(vpc, VP_X_AXIS, 17.0 + 7.0 * k);
        vpRotate(vpc, VP_Y_AXIS, 29.0 + 11.0 * k);
        vpRotate(vpc, VP_Z_AXIS, 3.0 * k);
        double t0 = now_ms();
        check(vpc, vpShadeTable(vpc), "vpShadeTable");
        check(vpc, vpRenderClassifiedVolume(vpc), "vpRenderClassifiedVolume");
        double t = now_ms() - t0;
        if (frame > 0)
            times[frame - 1] = t;
    }
    qsort(times, frames, sizeof(double), compare);
    double median = times[frames / 2];
    if (argc > 9) {
        FILE *out = fopen(argv[9], "wb");
        if (out) {
            fprintf(out, "P5\n%d %d\n255\n", width, height);
            fwrite(image, 1, (size_t)width * height, out);
            fclose(out);
        }
    }
    printf("{\"peer\": \"volpack\", \"voxels\": %zu, \"image\": [%d, %d], \"threads\": 1, \"frames\": %d, "
           "\"prepare_ms\": %.3f, \"ms_per_frame\": %.3f, \"fps\": %.2f}\n",
           count, width, height, frames, prepare_ms, median, 1e3 / median);
    return 0;
}
