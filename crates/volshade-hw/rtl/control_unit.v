// control_unit: the depth compare of the screen control unit (section 3:
// the outputs of the two subsystems are "synchronized prior to display by a
// control unit"): of the voxels reaching a pixel it keeps the nearest opaque
// one. A voxel is opaque when its grey value is at least the threshold; its
// visibility key is volshade_core's: the depth in 1/256 pixel, biased to
// unsigned and clamped to 32 bits, above the 32-bit stream index. The
// smaller key is nearer, so a depth tie goes to the voxel earlier in the
// stream and the merge of any slabs in any order gives the same image. The
// depth image itself (a RAM of keys and shades per pixel) sits outside this
// unit: it is given the stored key and says whether to write. The key is
// registered one clock behind stage 5, the decision two (volshade-hw's
// control_unit::DepthCompare).

module control_unit #(
    parameter POS_W = 41
) (
    input  wire                     clk,
    input  wire                     rst,
    input  wire                     valid,        // stage 5 holds a voxel
    input  wire [7:0]               grey,
    input  wire [7:0]               threshold,
    input  wire signed [POS_W-1:0]  depth,        // fixed point, 16 fraction bits
    input  wire [31:0]              stream_index,
    input  wire [63:0]              stored_key,   // the depth image's key for the voxel in `key`
    output reg                      key_valid,    // the registers below hold a voxel
    output reg                      opaque,
    output reg  [63:0]              key,
    output wire                     write         // the voxel of the clock before is nearer
);
    // Clock 1 after stage 5: the key (bias add and clamp) and opaque.
    wire signed [POS_W:0] bias = 42'sd2147483648;   // 2^31
    wire signed [POS_W:0] coarse = ($signed({depth[POS_W-1], depth}) >>> 8) + bias;
    wire [31:0] clamped = coarse < 0 ? 32'd0
                        : (coarse > $signed({{(POS_W-31){1'b0}}, 32'hFFFFFFFF}) ? 32'hFFFFFFFF : coarse[31:0]);
    always @(posedge clk) begin
        key_valid <= valid && !rst;
        opaque <= valid && grey >= threshold;
        key <= {clamped, stream_index};
    end
    // Clock 2: the 64-bit compare as four 16-bit compares (short carry
    // chains), registered, then combined: less in the highest differing part.
    reg [3:0] less, equal;
    reg candidate;
    integer p;
    always @(posedge clk) begin
        candidate <= key_valid && opaque && !rst;
        for (p = 0; p < 4; p = p + 1) begin
            less[p] <= key[16*p +: 16] < stored_key[16*p +: 16];
            equal[p] <= key[16*p +: 16] == stored_key[16*p +: 16];
        end
    end
    assign write = candidate && (less[3] || (equal[3] && (less[2] || (equal[2]
                   && (less[1] || (equal[1] && less[0]))))));
endmodule
