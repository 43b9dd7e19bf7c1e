// volshade_fpga_top: volshade_pe on a small FPGA's pins, for synthesis,
// place and route (rtl/synth/synth.sh). Not part of the modelled pipeline:
// the frame's constants (dimensions, estimator, index, threshold, the
// rotation subsystem's steps and origin) arrive over an 8-bit configuration
// port into one shift register, as a host would write them once per frame,
// and only what the control unit needs leaves: valid, shade, the integer
// pixel position and the depth compare's decision.
//
// Configuration order (shifted in first to last, most significant first):
// nx, ny, nz (16 bits each), plane (32), threshold (8), {cubic,
// block_float} (8), then step_xx ... step_zd and origin_x, _y, _d (41 bits
// each, padded to 48).

module volshade_fpga_top #(
    parameter MAX_NX = 64,
    parameter MAX_NY = 64,
    parameter B = 4,
    parameter LUT_FILE = "lut.hex"
) (
    input  wire        clk,
    input  wire        rst,
    input  wire        cfg_we,
    input  wire [7:0]  cfg_data,
    input  wire [7:0]  voxel_in,
    output wire        out_valid,
    output wire [7:0]  out_shade,
    output wire [11:0] out_x,      // integer pixel column
    output wire [11:0] out_y,      // integer pixel row
    output wire        out_write   // nearer than the depth image's key
);
    localparam CFG_BITS = 16 * 3 + 32 + 8 + 8 + 12 * 48;
    reg [CFG_BITS-1:0] cfg;
    always @(posedge clk) if (cfg_we) cfg <= {cfg[CFG_BITS-9:0], cfg_data};
    function signed [40:0] word;
        input integer k;           // 0: step_xx ... 11: origin_d
        word = cfg[(11 - k) * 48 +: 41];
    endfunction
    wire [15:0] nx = cfg[CFG_BITS-1 -: 16];
    wire [15:0] ny = cfg[CFG_BITS-17 -: 16];
    wire [15:0] nz = cfg[CFG_BITS-33 -: 16];
    wire [31:0] plane = cfg[CFG_BITS-49 -: 32];
    wire [7:0] threshold = cfg[CFG_BITS-81 -: 8];
    wire cubic = cfg[CFG_BITS-89 - 6];
    wire block_float = cfg[CFG_BITS-89 - 7];

    // The depth image's key is kept here for one pixel, so that the compare
    // has a real operand (a full depth image is the board's memory, not this core's).
    reg [63:0] stored_key;
    wire [63:0] key;
    wire signed [40:0] x, y;
    volshade_pe #(.MAX_NX(MAX_NX), .MAX_NY(MAX_NY), .B(B), .LUT_FILE(LUT_FILE)) pe (
        .clk(clk), .rst(rst), .cubic(cubic), .block_float(block_float),
        .nx(nx), .ny(ny), .nz(nz), .plane(plane), .threshold(threshold),
        .step_xx(word(0)), .step_xy(word(1)), .step_xd(word(2)),
        .step_yx(word(3)), .step_yy(word(4)), .step_yd(word(5)),
        .step_zx(word(6)), .step_zy(word(7)), .step_zd(word(8)),
        .origin_x(word(9)), .origin_y(word(10)), .origin_d(word(11)),
        .stored_key(stored_key), .voxel_in(voxel_in),
        .out_valid(out_valid), .out_index(), .out_grey(), .out_gx(), .out_gy(), .out_gz(),
        .out_table_index(), .out_shade(out_shade), .out_x(x), .out_y(y), .out_d(),
        .out_key_valid(), .out_opaque(), .out_key(key), .out_write(out_write));
    always @(posedge clk) if (rst) stored_key <= 64'hFFFFFFFFFFFFFFFF; else if (out_write) stored_key <= key;
    assign out_x = x[27:16];
    assign out_y = y[27:16];
endmodule
