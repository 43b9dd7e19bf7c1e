// gradient_calculator: the cubic window, its border unit and the three
// component pipelines (section 5.1, Figures 3, 4 and 5), register for
// register as volshade-hw's gradient_calculator models them.
//
// The cubic window is 27 eight-bit registers, nine columns of three: column
// (j, k) is fed by plane-buffer tap j*nx + k*nx*ny; each clock a voxel enters
// the start of every column (d = 0), moves one register along and leaves at
// the end (d = 2). Relative to the centre w[1][1][1]: d = 0 is x+1, j = 0 is
// y+1, k = 0 is z+1.
//
// The border unit: counters follow the stream position of the window centre
// and of the entering column; their comparators give the six neighbour flags,
// and the window's outputs are gated to zero where a neighbour lies outside
// the volume (the library's border policy, a sea of zeros).
//
// Cubic (cubic = 1), three stages:
//   1  nine column totals C[j][k] (9 triple input adders) and the entering
//      side's three row totals (3 TIAs);
//   2  side totals y+1, y-1, z+1, z-1 (4 TIAs) and the entering side total
//      (1 TIA), buffered twice;
//   3  G_x = entering side - the entering side of two clocks before, G_y, G_z.
// Central differences (cubic = 0) use the same window and stages: stages 1
// and 2 carry the six neighbours, stage 3 takes three differences.
//
// The tag beside the data: valid, stream index, the centre's grey value, its
// border flags, and from stage 2 on its projected position (the rotation
// subsystem advances one clock behind the window centre, so that its select
// and its 41-bit adds have a clock of their own; the outputs are on the same
// clocks as volshade-hw's model, which advances it at the centre).

module gradient_calculator #(
    parameter POS_W = 41
) (
    input  wire        clk,
    input  wire        rst,          // before each volume
    input  wire        cubic,
    input  wire [15:0] nx, ny, nz,
    input  wire [31:0] plane,        // nx * ny
    input  wire [71:0] taps,         // from the plane buffer
    // The rotation subsystem's position of the voxel now in stage 1 (it runs
    // one clock behind the window centre), for the tag at stage 2.
    input  wire signed [POS_W-1:0] pos_x, pos_y, pos_d,
    // The centre's stream position, for the rotation subsystem.
    output wire        centre_inside,
    output wire [15:0] centre_x, centre_y,
    // Stage-3 registers.
    output reg                     s3_valid,
    output reg  [31:0]             s3_index,
    output reg  [7:0]              s3_grey,
    output reg  signed [POS_W-1:0] s3_x, s3_y, s3_d,
    output reg  signed [12:0]      s3_gx, s3_gy, s3_gz
);
    // ---- the cubic window: w[(3*j + k)*3 + d] ----
    reg [7:0] w [0:26];
    integer n;
    initial for (n = 0; n < 27; n = n + 1) w[n] = 8'd0;
    always @(posedge clk) begin
        for (n = 0; n < 9; n = n + 1) begin
            w[3*n + 2] <= w[3*n + 1];
            w[3*n + 1] <= w[3*n];
            w[3*n]     <= taps[8*n +: 8];
        end
    end

    // ---- the border unit ----
    // Stream positions: index < 0 before the volume; x, y, z follow it from 0.
    wire signed [39:0] c_index, e_index;
    wire [15:0] cx, cy, cz, ex, ey, ez;
    wire signed [39:0] delay = 40'sd1 + $signed({24'd0, nx}) + $signed({8'd0, plane});
    // After clock edge t the centre is stream position t - delay.
    stream_position centre (.clk(clk), .rst(rst), .start(-delay - 40'sd1), .nx(nx), .ny(ny),
        .index(c_index), .x(cx), .y(cy), .z(cz));
    stream_position entering (.clk(clk), .rst(rst), .start(-delay), .nx(nx), .ny(ny),
        .index(e_index), .x(ex), .y(ey), .z(ez));
    // Neighbour flags of the centre and of the entering column.
    wire cx_minus = cx != 16'd0,  cx_plus = (cx + 16'd1) < nx;
    wire cy_minus = cy != 16'd0,  cy_plus = (cy + 16'd1) < ny;
    wire cz_minus = cz != 16'd0,  cz_plus = (cz + 16'd1) < nz;
    wire ey_minus = ey != 16'd0,  ey_plus = (ey + 16'd1) < ny;
    wire ez_minus = ez != 16'd0,  ez_plus = (ez + 16'd1) < nz;
    assign centre_inside = (c_index >= 0) && (cz < nz);
    assign centre_x = cx;
    assign centre_y = cy;
    wire [2:0] gate_d = {cx_minus, 1'b1, cx_plus};   // [d]
    wire [2:0] gate_j = {cy_minus, 1'b1, cy_plus};   // [j]
    wire [2:0] gate_k = {cz_minus, 1'b1, cz_plus};   // [k]
    wire [2:0] enter_j = {ey_minus, 1'b1, ey_plus};
    wire [2:0] enter_k = {ez_minus, 1'b1, ez_plus};

    // Gated window outputs.
    function [7:0] g;
        input [7:0] v;
        input ok;
        g = ok ? v : 8'd0;
    endfunction

    // ---- stage 1 ----
    reg                     s1_valid;
    reg  [31:0]             s1_index;
    reg  [7:0]              s1_grey;
    reg  [5:0]              s1_flags;   // {z-, z+, y-, y+, x-, x+}
    reg  [9:0]              col [0:8];  // [3*j + k]
    reg  [9:0]              row [0:2];  // [k]
    integer j, k;
    always @(posedge clk) begin
        s1_valid <= centre_inside && !rst;
        s1_index <= c_index[31:0];
        s1_grey  <= w[13];
        s1_flags <= {cz_minus, cz_plus, cy_minus, cy_plus, cx_minus, cx_plus};
        for (j = 0; j < 3; j = j + 1)
            for (k = 0; k < 3; k = k + 1)
                col[3*j + k] <= 10'd0;
        for (k = 0; k < 3; k = k + 1) row[k] <= 10'd0;
        if (cubic) begin
            for (j = 0; j < 3; j = j + 1)
                for (k = 0; k < 3; k = k + 1)
                    col[3*j + k] <= (gate_j[j] && gate_k[k])
                        ? {2'b0, g(w[(3*j + k)*3 + 0], gate_d[0])}
                          + {2'b0, g(w[(3*j + k)*3 + 1], gate_d[1])}
                          + {2'b0, g(w[(3*j + k)*3 + 2], gate_d[2])}
                        : 10'd0;
            for (k = 0; k < 3; k = k + 1)
                row[k] <= enter_k[k]
                    ? {2'b0, g(w[(0 + k)*3], enter_j[0])}
                      + {2'b0, g(w[(3 + k)*3], enter_j[1])}
                      + {2'b0, g(w[(6 + k)*3], enter_j[2])}
                    : 10'd0;
        end else begin
            col[1] <= {2'b0, g(w[(0*3 + 1)*3 + 1], cy_plus)};   // y+1
            col[7] <= {2'b0, g(w[(2*3 + 1)*3 + 1], cy_minus)};  // y-1
            col[3] <= {2'b0, g(w[(1*3 + 0)*3 + 1], cz_plus)};   // z+1
            col[5] <= {2'b0, g(w[(1*3 + 2)*3 + 1], cz_minus)};  // z-1
            row[0] <= {2'b0, g(w[(1*3 + 1)*3 + 0], cx_plus)};   // x+1
            row[2] <= {2'b0, g(w[(1*3 + 1)*3 + 2], cx_minus)};  // x-1
        end
    end

    // ---- stage 2 ----
    reg                     s2_valid;
    reg  [31:0]             s2_index;
    reg  [7:0]              s2_grey;
    reg  signed [POS_W-1:0] s2_x, s2_y, s2_d;
    reg  [5:0]              s2_flags;
    reg  [11:0]             side_y_plus, side_y_minus, side_z_plus, side_z_minus;
    reg  [11:0]             entering_side, entering_buffer0, entering_buffer1;
    always @(posedge clk) begin
        s2_valid <= s1_valid; s2_index <= s1_index; s2_grey <= s1_grey;
        s2_x <= pos_x; s2_y <= pos_y; s2_d <= pos_d; s2_flags <= s1_flags;
        if (cubic) begin
            side_y_plus  <= {2'b0, col[0]} + {2'b0, col[1]} + {2'b0, col[2]};
            side_y_minus <= {2'b0, col[6]} + {2'b0, col[7]} + {2'b0, col[8]};
            side_z_plus  <= {2'b0, col[0]} + {2'b0, col[3]} + {2'b0, col[6]};
            side_z_minus <= {2'b0, col[2]} + {2'b0, col[5]} + {2'b0, col[8]};
            entering_side <= {2'b0, row[0]} + {2'b0, row[1]} + {2'b0, row[2]};
            entering_buffer0 <= entering_side;
            entering_buffer1 <= entering_buffer0;
        end else begin
            side_y_plus  <= {2'b0, col[1]};
            side_y_minus <= {2'b0, col[7]};
            side_z_plus  <= {2'b0, col[3]};
            side_z_minus <= {2'b0, col[5]};
            entering_side <= {2'b0, row[0]};
            entering_buffer0 <= 12'd0;
            entering_buffer1 <= {2'b0, row[2]};
        end
    end

    // ---- stage 3 ----
    wire [11:0] plus  = (!cubic || s2_flags[0]) ? entering_side : 12'd0;
    wire [11:0] minus = (!cubic || s2_flags[1]) ? entering_buffer1 : 12'd0;
    always @(posedge clk) begin
        s3_valid <= s2_valid; s3_index <= s2_index; s3_grey <= s2_grey;
        s3_x <= s2_x; s3_y <= s2_y; s3_d <= s2_d;
        s3_gx <= $signed({1'b0, plus}) - $signed({1'b0, minus});
        s3_gy <= $signed({1'b0, side_y_plus}) - $signed({1'b0, side_y_minus});
        s3_gz <= $signed({1'b0, side_z_plus}) - $signed({1'b0, side_z_minus});
    end
endmodule

// stream_position: a counter that follows one stream position through the
// volume (the border unit's counters; volshade-hw's StreamPosition): the
// index counts every clock from `start`; once it is past 0, x, y and z follow
// it, x fastest.
module stream_position (
    input  wire               clk,
    input  wire               rst,
    input  wire signed [39:0] start,
    input  wire [15:0]        nx, ny,
    output reg  signed [39:0] index,
    output reg  [15:0]        x, y, z
);
    always @(posedge clk) begin
        if (rst) begin
            index <= start;
            {x, y, z} <= 48'd0;
        end else begin
            index <= index + 40'sd1;
            // index + 1 > 0 is index >= 0: the sign bit, not a second carry chain.
            if (!index[39]) begin
                if (x + 16'd1 == nx) begin
                    x <= 16'd0;
                    if (y + 16'd1 == ny) begin y <= 16'd0; z <= z + 16'd1; end
                    else y <= y + 16'd1;
                end else x <= x + 16'd1;
            end
        end
    end
endmodule
