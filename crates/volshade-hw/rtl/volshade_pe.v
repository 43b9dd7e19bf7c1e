// volshade_pe: one processing element's shading pipeline (section 3,
// Figure 1: the shading subsystem and the rotation subsystem side by side,
// synchronised for the control unit), as volshade-hw's Pipeline models it.
// One voxel enters per clock; after the plane buffer and the window's centre
// delay (1 + nx + nx*ny clocks) each voxel leaves stage 5 five clocks later
// with its gradient, table index, shade and position; its visibility key
// follows one clock later, the depth compare's decision two.
//
//   voxel_in -> plane_buffer -> gradient_calculator (window, border unit,
//   stages 1-3) -> shading_table (stage 4 index, stage 5 table read)
//   rotation subsystem (axonometric_projection) -> tag -> control_unit
//
// Hold rst for at least six clocks before each volume (it clears the
// counters, the rotation subsystem and the stages' valid bits); every input
// but voxel_in is constant through a volume. The outputs are the stage-5
// registers.

module volshade_pe #(
    parameter MAX_NX = 256,
    parameter MAX_NY = 256,
    parameter B = 5,                 // table bits per component: a 2^(3B)-byte table
    parameter LUT_FILE = "lut.hex",
    parameter POS_W = 41             // 1 sign + 24 integer + 16 fraction bits
) (
    input  wire        clk,
    input  wire        rst,
    input  wire        cubic,        // 1: cubic shading, 0: central differences
    input  wire        block_float,  // 1: block-floating-point index, 0: msb
    input  wire [15:0] nx, ny, nz,
    input  wire [31:0] plane,        // nx * ny, written by the host
    input  wire [7:0]  threshold,
    input  wire signed [POS_W-1:0] step_xx, step_xy, step_xd,
    input  wire signed [POS_W-1:0] step_yx, step_yy, step_yd,
    input  wire signed [POS_W-1:0] step_zx, step_zy, step_zd,
    input  wire signed [POS_W-1:0] origin_x, origin_y, origin_d,
    input  wire [63:0] stored_key,   // the depth image's key at the pixel of the voxel in out_key
    input  wire [7:0]  voxel_in,
    output reg                     out_valid,
    output reg  [31:0]             out_index,
    output reg  [7:0]              out_grey,
    output reg  signed [12:0]      out_gx, out_gy, out_gz,
    output reg  [3*B-1:0]          out_table_index,
    output wire [7:0]              out_shade,
    output reg  signed [POS_W-1:0] out_x, out_y, out_d,
    // The control unit: the key one clock behind the stage-5 outputs, the
    // depth compare's decision (against stored_key, given with the key) two.
    output wire                    out_key_valid,
    output wire                    out_opaque,
    output wire [63:0]             out_key,
    output wire                    out_write
);
    wire [71:0] taps;
    plane_buffer #(.MAX_NX(MAX_NX), .MAX_NY(MAX_NY)) plane_buffer (
        .clk(clk), .rst(rst), .nx(nx), .plane(plane), .voxel_in(voxel_in), .taps(taps));

    wire centre_inside;
    wire [15:0] centre_x, centre_y;
    wire signed [POS_W-1:0] next_x, next_y, next_d;
    // The rotation subsystem runs one clock behind the window centre.
    reg rotation_advance;
    reg [15:0] rotation_x, rotation_y;
    always @(posedge clk) begin
        rotation_advance <= centre_inside && !rst;
        rotation_x <= centre_x;
        rotation_y <= centre_y;
    end
    axonometric_projection #(.POS_W(POS_W)) rotation (
        .clk(clk), .rst(rst), .advance(rotation_advance && !rst), .x(rotation_x), .y(rotation_y),
        .step_xx(step_xx), .step_xy(step_xy), .step_xd(step_xd),
        .step_yx(step_yx), .step_yy(step_yy), .step_yd(step_yd),
        .step_zx(step_zx), .step_zy(step_zy), .step_zd(step_zd),
        .origin_x(origin_x), .origin_y(origin_y), .origin_d(origin_d),
        .next_x(next_x), .next_y(next_y), .next_d(next_d));

    wire s3_valid;
    wire [31:0] s3_index;
    wire [7:0] s3_grey;
    wire signed [POS_W-1:0] s3_x, s3_y, s3_d;
    wire signed [12:0] s3_gx, s3_gy, s3_gz;
    gradient_calculator #(.POS_W(POS_W)) gradient (
        .clk(clk), .rst(rst), .cubic(cubic), .nx(nx), .ny(ny), .nz(nz), .plane(plane),
        .taps(taps), .pos_x(next_x), .pos_y(next_y), .pos_d(next_d),
        .centre_inside(centre_inside), .centre_x(centre_x), .centre_y(centre_y),
        .s3_valid(s3_valid), .s3_index(s3_index), .s3_grey(s3_grey),
        .s3_x(s3_x), .s3_y(s3_y), .s3_d(s3_d), .s3_gx(s3_gx), .s3_gy(s3_gy), .s3_gz(s3_gz));

    wire [3*B-1:0] s4_index;
    wire [7:0] s5_table;
    shading_table #(.B(B), .LUT_FILE(LUT_FILE)) table_read (
        .clk(clk), .cubic(cubic), .block_float(block_float),
        .gx(s3_gx), .gy(s3_gy), .gz(s3_gz), .s4_index(s4_index), .s5_table(s5_table));

    // The tag and the gradient travel beside stages 4 and 5.
    reg s4_valid;
    reg [31:0] s4_tag_index;
    reg [7:0] s4_grey;
    reg signed [12:0] s4_gx, s4_gy, s4_gz;
    reg signed [POS_W-1:0] s4_x, s4_y, s4_d;
    always @(posedge clk) begin
        s4_valid <= s3_valid && !rst; s4_tag_index <= s3_index; s4_grey <= s3_grey;
        s4_gx <= s3_gx; s4_gy <= s3_gy; s4_gz <= s3_gz;
        s4_x <= s3_x; s4_y <= s3_y; s4_d <= s3_d;
        out_valid <= s4_valid && !rst; out_index <= s4_tag_index; out_grey <= s4_grey;
        out_gx <= s4_gx; out_gy <= s4_gy; out_gz <= s4_gz;
        out_table_index <= s4_index;
        out_x <= s4_x; out_y <= s4_y; out_d <= s4_d;
    end
    // Stage 5's shade: the table entry, 0 for a clock with no voxel.
    assign out_shade = out_valid ? s5_table : 8'd0;

    control_unit #(.POS_W(POS_W)) control (
        .clk(clk), .rst(rst),
        .valid(out_valid), .grey(out_grey), .threshold(threshold), .depth(out_d),
        .stream_index(out_index), .stored_key(stored_key),
        .key_valid(out_key_valid), .opaque(out_opaque), .key(out_key), .write(out_write));
endmodule
