// control_unit: the depth compare of the screen control unit (section 3:
// the outputs of the two subsystems are "synchronized prior to display by a
// control unit"): of the voxels reaching a pixel it keeps the nearest opaque
// one. A voxel is opaque when its grey value is at least the threshold; its
// visibility key is volshade_core's: the depth in 1/256 pixel, biased to
// unsigned and clamped to 32 bits, above the 32-bit stream index. The
// smaller key is nearer, so a depth tie goes to the voxel earlier in the
// stream and the merge of any slabs in any order gives the same image. The
// depth image itself (a RAM of keys and shades per pixel) sits outside this
// unit: it is given the stored key and says whether to write.

module control_unit #(
    parameter POS_W = 41
) (
    input  wire                     valid,
    input  wire [7:0]               grey,
    input  wire [7:0]               threshold,
    input  wire signed [POS_W-1:0]  depth,        // fixed point, 16 fraction bits
    input  wire [31:0]              stream_index,
    input  wire [63:0]              stored_key,   // the pixel's key so far
    output wire                     opaque,
    output wire [63:0]              key,
    output wire                     write         // nearer than the stored key
);
    wire signed [POS_W:0] bias = 42'sd2147483648;   // 2^31
    wire signed [POS_W:0] coarse = ($signed({depth[POS_W-1], depth}) >>> 8) + bias;
    wire [31:0] clamped = coarse < 0 ? 32'd0
                        : (coarse > $signed({{(POS_W-31){1'b0}}, 32'hFFFFFFFF}) ? 32'hFFFFFFFF : coarse[31:0]);
    assign opaque = valid && grey >= threshold;
    assign key = {clamped, stream_index};
    assign write = opaque && key < stored_key;
endmodule
