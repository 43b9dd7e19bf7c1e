// wide_gradient_calculator: the 5x5x5 separable gradient calculator, beyond
// the paper, register for register as volshade-hw's wide_gradient_calculator
// models it: a plane buffer of four planes (and four scanlines per plane
// tap), the border unit's counter, and four stages.
//
//   1  per row j of the entering column: Sz[j] = sum_k s(k) v, Dz[j] =
//      sum_k d(k) v across the five planes (the symmetric taps pre-added);
//   2  across the five rows: SzSy = sum_j s(j) Sz[j], DzSy = sum_j s(j) Dz[j],
//      SzDy = sum_j d(j) Sz[j];
//   -  a shift register of five columns along the scanline;
//   3  along x about the centre (column 2), gated at the scanline's ends:
//      G_x = sum_i d(i) SzSy, G_y = sum_i s(i) SzDy, G_z = sum_i s(i) DzSy;
//   4  each component rounded half away from zero by SHIFT into 16 bits.
//
// The weights are parameters (the derivative D1, D2 at offsets 1, 2; the
// smoothing S0, S1, S2 at 0, 1, 2): each product is a multiplication by a
// constant, which synthesis builds from shifts and adds (the binomial's 1, 2,
// 4 and 6 need one adder). Register widths follow from the weights.
// Dimensions are inputs, constant through a volume; MAX_NX, MAX_NY size the
// delay lines.

module wide_gradient_calculator #(
    parameter MAX_NX = 256,
    parameter MAX_NY = 256,
    parameter integer D1 = 2,
    parameter integer D2 = 1,
    parameter integer S0 = 6,
    parameter integer S1 = 4,
    parameter integer S2 = 1,
    parameter integer SHIFT = 3
) (
    input  wire        clk,
    input  wire        rst,          // before each volume
    input  wire [15:0] nx, ny, nz,
    input  wire [31:0] plane,        // nx * ny
    input  wire [7:0]  voxel_in,
    output reg         out_valid,
    output reg  [31:0] out_index,
    output reg  signed [15:0] out_gx, out_gy, out_gz
);
    localparam integer SSUM = S0 + 2 * S1 + 2 * S2;
    localparam integer DSUM = D1 + D2;
    localparam integer SZ_W = $clog2(255 * SSUM + 1) + 1;              // signed
    localparam integer DZ_W = $clog2(255 * DSUM + 1) + 1;
    localparam integer COL_W = $clog2(255 * SSUM * SSUM + 1) + 1;      // SzSy, DzSy, SzDy
    localparam integer G_W = $clog2(255 * DSUM * SSUM * SSUM + 1) + 1; // the exact sum

    // ---- the plane buffer: taps t[5*j + k] = voxel_in delayed j*nx + k*plane ----
    wire [199:0] taps;
    wide_plane_buffer #(.MAX_NX(MAX_NX), .MAX_NY(MAX_NY)) buffer (
        .clk(clk), .rst(rst), .nx(nx), .plane(plane), .voxel_in(voxel_in), .taps(taps));
    wire [7:0] t [0:24];
    genvar gt;
    generate
        for (gt = 0; gt < 25; gt = gt + 1) begin : tap
            assign t[gt] = taps[8 * gt +: 8];
        end
    endgenerate

    // ---- the border unit: the entering column's stream position ----
    wire signed [39:0] e_index;
    wire [15:0] ex, ey, ez;
    wire signed [39:0] tap_delay = $signed({23'd0, nx, 1'b0}) + $signed({7'd0, plane, 1'b0});
    stream_position entering (.clk(clk), .rst(rst), .start(-tap_delay), .nx(nx), .ny(ny),
        .index(e_index), .x(ex), .y(ey), .z(ez));
    // Row j lies 2 - j rows from the entering column, plane k 2 - k planes.
    wire [4:0] row_ok = {ey >= 16'd2, ey >= 16'd1, 1'b1, (ey + 16'd1) < ny, (ey + 16'd2) < ny}; // [j]
    wire [4:0] plane_ok = {ez >= 16'd2, ez >= 16'd1, 1'b1, (ez + 16'd1) < nz, (ez + 16'd2) < nz};
    wire live = !e_index[39];

    function signed [9:0] v;
        input [7:0] x;
        input ok;
        v = ok ? $signed({2'b0, x}) : 10'sd0;
    endfunction

    // ---- stage 1: across the five planes, per row ----
    reg signed [SZ_W-1:0] sz [0:4];
    reg signed [DZ_W-1:0] dz [0:4];
    reg signed [39:0] s1_index;
    reg [15:0] s1_x, s1_z;
    integer j;
    always @(posedge clk) begin
        s1_index <= e_index; s1_x <= ex; s1_z <= ez;
        for (j = 0; j < 5; j = j + 1) begin
            if (live && row_ok[j]) begin
                sz[j] <= S2 * (v(t[5*j + 0], plane_ok[0]) + v(t[5*j + 4], plane_ok[4]))
                       + S1 * (v(t[5*j + 1], plane_ok[1]) + v(t[5*j + 3], plane_ok[3]))
                       + S0 * v(t[5*j + 2], 1'b1);
                dz[j] <= D2 * (v(t[5*j + 0], plane_ok[0]) - v(t[5*j + 4], plane_ok[4]))
                       + D1 * (v(t[5*j + 1], plane_ok[1]) - v(t[5*j + 3], plane_ok[3]));
            end else begin
                sz[j] <= {SZ_W{1'b0}};
                dz[j] <= {DZ_W{1'b0}};
            end
        end
    end

    // ---- stage 2: across the five rows ----
    reg signed [COL_W-1:0] sz_sy, dz_sy, sz_dy;
    reg signed [39:0] s2_index;
    reg [15:0] s2_x, s2_z;
    always @(posedge clk) begin
        s2_index <= s1_index; s2_x <= s1_x; s2_z <= s1_z;
        sz_sy <= S2 * (sz[0] + sz[4]) + S1 * (sz[1] + sz[3]) + S0 * sz[2];
        dz_sy <= S2 * (dz[0] + dz[4]) + S1 * (dz[1] + dz[3]) + S0 * dz[2];
        sz_dy <= D2 * (sz[0] - sz[4]) + D1 * (sz[1] - sz[3]);
    end

    // ---- the shift register along the scanline: column 0 the newest ----
    reg signed [COL_W-1:0] c_sy [0:4], c_dzsy [0:4], c_szdy [0:4];
    reg signed [39:0] c_index [0:4];
    reg [15:0] c_x [0:4], c_z [0:4];
    integer i;
    always @(posedge clk) begin
        for (i = 4; i > 0; i = i - 1) begin
            c_sy[i] <= c_sy[i - 1]; c_dzsy[i] <= c_dzsy[i - 1]; c_szdy[i] <= c_szdy[i - 1];
            c_index[i] <= c_index[i - 1]; c_x[i] <= c_x[i - 1]; c_z[i] <= c_z[i - 1];
        end
        c_sy[0] <= sz_sy; c_dzsy[0] <= dz_sy; c_szdy[0] <= sz_dy;
        c_index[0] <= s2_index; c_x[0] <= s2_x; c_z[0] <= s2_z;
        if (rst) for (i = 0; i < 5; i = i + 1) c_index[i] <= -40'sd1;
    end

    // ---- stage 3: along x about the centre (column 2) ----
    wire [15:0] cx = c_x[2];
    // Column i holds x_centre + 2 - i.
    wire [4:0] x_ok = {cx >= 16'd2, cx >= 16'd1, 1'b1, (cx + 16'd1) < nx, (cx + 16'd2) < nx};
    // Columns gated at the scanline's ends.
    wire signed [COL_W-1:0] sy [0:4], szdy [0:4], dzsy [0:4];
    genvar gi;
    generate
        for (gi = 0; gi < 5; gi = gi + 1) begin : gated
            assign sy[gi] = x_ok[gi] ? c_sy[gi] : {COL_W{1'b0}};
            assign szdy[gi] = x_ok[gi] ? c_szdy[gi] : {COL_W{1'b0}};
            assign dzsy[gi] = x_ok[gi] ? c_dzsy[gi] : {COL_W{1'b0}};
        end
    endgenerate
    reg signed [G_W-1:0] gx, gy, gz;
    reg s3_valid;
    reg [31:0] s3_index;
    always @(posedge clk) begin
        s3_valid <= !rst && !c_index[2][39] && c_z[2] < nz;
        s3_index <= c_index[2][31:0];
        gx <= D2 * (sy[0] - sy[4]) + D1 * (sy[1] - sy[3]);
        gy <= S2 * (szdy[0] + szdy[4]) + S1 * (szdy[1] + szdy[3]) + S0 * szdy[2];
        gz <= S2 * (dzsy[0] + dzsy[4]) + S1 * (dzsy[1] + dzsy[3]) + S0 * dzsy[2];
    end

    // ---- stage 4: the 16-bit output register ----
    // Each component's magnitude, plus half an output step, shifted; the
    // sign put back (rounding half away from zero).
    localparam [G_W-1:0] HALF = SHIFT > 0 ? {{(G_W-1){1'b0}}, 1'b1} << (SHIFT > 0 ? SHIFT - 1 : 0) : {G_W{1'b0}};
    wire [G_W-1:0] mx = gx[G_W-1] ? -gx : gx;
    wire [G_W-1:0] my = gy[G_W-1] ? -gy : gy;
    wire [G_W-1:0] mz = gz[G_W-1] ? -gz : gz;
    wire [G_W-1:0] rx = (mx + HALF) >> SHIFT;
    wire [G_W-1:0] ry = (my + HALF) >> SHIFT;
    wire [G_W-1:0] rz = (mz + HALF) >> SHIFT;
    always @(posedge clk) begin
        out_valid <= s3_valid && !rst;
        out_index <= s3_index;
        out_gx <= gx[G_W-1] ? -$signed(rx[15:0]) : $signed(rx[15:0]);
        out_gy <= gy[G_W-1] ? -$signed(ry[15:0]) : $signed(ry[15:0]);
        out_gz <= gz[G_W-1] ? -$signed(rz[15:0]) : $signed(rz[15:0]);
    end
endmodule

// wide_plane_buffer: the delay lines of the 5x5x5 window, four planes deep:
// tap (j, k) is the voxel that entered j*nx + k*nx*ny clocks ago. Four
// plane-long delay lines in series give the plane taps; each is followed by
// four line-long ones. Storage: 4*P + 20*nx voxels (volshade-hw's model
// keeps one history of 4*P + 4*nx + 1 voxels tapped 25 times: the same
// delays). The delay lines are plane_buffer.v's.
module wide_plane_buffer #(
    parameter MAX_NX = 256,
    parameter MAX_NY = 256
) (
    input  wire         clk,
    input  wire         rst,
    input  wire [15:0]  nx,
    input  wire [31:0]  plane,
    input  wire [7:0]   voxel_in,
    output wire [199:0] taps      // tap (j, k) at [8*(5*j + k) +: 8]
);
    localparam PW = $clog2(MAX_NX * MAX_NY);
    localparam LW = $clog2(MAX_NX) > 0 ? $clog2(MAX_NX) : 1;
    wire [7:0] t00 = voxel_in;
    wire [7:0] t01;
    delay_line #(.MAX_DELAY(MAX_NX * MAX_NY), .AW(PW)) plane1 (.clk(clk), .rst(rst), .delay(plane[PW:0]), .d(t00), .q(t01));
    wire [7:0] t02;
    delay_line #(.MAX_DELAY(MAX_NX * MAX_NY), .AW(PW)) plane2 (.clk(clk), .rst(rst), .delay(plane[PW:0]), .d(t01), .q(t02));
    wire [7:0] t03;
    delay_line #(.MAX_DELAY(MAX_NX * MAX_NY), .AW(PW)) plane3 (.clk(clk), .rst(rst), .delay(plane[PW:0]), .d(t02), .q(t03));
    wire [7:0] t04;
    delay_line #(.MAX_DELAY(MAX_NX * MAX_NY), .AW(PW)) plane4 (.clk(clk), .rst(rst), .delay(plane[PW:0]), .d(t03), .q(t04));
    wire [7:0] t10;
    delay_line #(.MAX_DELAY(MAX_NX), .AW(LW)) line10 (.clk(clk), .rst(rst), .delay(nx[LW:0]), .d(t00), .q(t10));
    wire [7:0] t20;
    delay_line #(.MAX_DELAY(MAX_NX), .AW(LW)) line20 (.clk(clk), .rst(rst), .delay(nx[LW:0]), .d(t10), .q(t20));
    wire [7:0] t30;
    delay_line #(.MAX_DELAY(MAX_NX), .AW(LW)) line30 (.clk(clk), .rst(rst), .delay(nx[LW:0]), .d(t20), .q(t30));
    wire [7:0] t40;
    delay_line #(.MAX_DELAY(MAX_NX), .AW(LW)) line40 (.clk(clk), .rst(rst), .delay(nx[LW:0]), .d(t30), .q(t40));
    wire [7:0] t11;
    delay_line #(.MAX_DELAY(MAX_NX), .AW(LW)) line11 (.clk(clk), .rst(rst), .delay(nx[LW:0]), .d(t01), .q(t11));
    wire [7:0] t21;
    delay_line #(.MAX_DELAY(MAX_NX), .AW(LW)) line21 (.clk(clk), .rst(rst), .delay(nx[LW:0]), .d(t11), .q(t21));
    wire [7:0] t31;
    delay_line #(.MAX_DELAY(MAX_NX), .AW(LW)) line31 (.clk(clk), .rst(rst), .delay(nx[LW:0]), .d(t21), .q(t31));
    wire [7:0] t41;
    delay_line #(.MAX_DELAY(MAX_NX), .AW(LW)) line41 (.clk(clk), .rst(rst), .delay(nx[LW:0]), .d(t31), .q(t41));
    wire [7:0] t12;
    delay_line #(.MAX_DELAY(MAX_NX), .AW(LW)) line12 (.clk(clk), .rst(rst), .delay(nx[LW:0]), .d(t02), .q(t12));
    wire [7:0] t22;
    delay_line #(.MAX_DELAY(MAX_NX), .AW(LW)) line22 (.clk(clk), .rst(rst), .delay(nx[LW:0]), .d(t12), .q(t22));
    wire [7:0] t32;
    delay_line #(.MAX_DELAY(MAX_NX), .AW(LW)) line32 (.clk(clk), .rst(rst), .delay(nx[LW:0]), .d(t22), .q(t32));
    wire [7:0] t42;
    delay_line #(.MAX_DELAY(MAX_NX), .AW(LW)) line42 (.clk(clk), .rst(rst), .delay(nx[LW:0]), .d(t32), .q(t42));
    wire [7:0] t13;
    delay_line #(.MAX_DELAY(MAX_NX), .AW(LW)) line13 (.clk(clk), .rst(rst), .delay(nx[LW:0]), .d(t03), .q(t13));
    wire [7:0] t23;
    delay_line #(.MAX_DELAY(MAX_NX), .AW(LW)) line23 (.clk(clk), .rst(rst), .delay(nx[LW:0]), .d(t13), .q(t23));
    wire [7:0] t33;
    delay_line #(.MAX_DELAY(MAX_NX), .AW(LW)) line33 (.clk(clk), .rst(rst), .delay(nx[LW:0]), .d(t23), .q(t33));
    wire [7:0] t43;
    delay_line #(.MAX_DELAY(MAX_NX), .AW(LW)) line43 (.clk(clk), .rst(rst), .delay(nx[LW:0]), .d(t33), .q(t43));
    wire [7:0] t14;
    delay_line #(.MAX_DELAY(MAX_NX), .AW(LW)) line14 (.clk(clk), .rst(rst), .delay(nx[LW:0]), .d(t04), .q(t14));
    wire [7:0] t24;
    delay_line #(.MAX_DELAY(MAX_NX), .AW(LW)) line24 (.clk(clk), .rst(rst), .delay(nx[LW:0]), .d(t14), .q(t24));
    wire [7:0] t34;
    delay_line #(.MAX_DELAY(MAX_NX), .AW(LW)) line34 (.clk(clk), .rst(rst), .delay(nx[LW:0]), .d(t24), .q(t34));
    wire [7:0] t44;
    delay_line #(.MAX_DELAY(MAX_NX), .AW(LW)) line44 (.clk(clk), .rst(rst), .delay(nx[LW:0]), .d(t34), .q(t44));
    assign taps = {t44, t43, t42, t41, t40, t34, t33, t32, t31, t30, t24, t23, t22, t21, t20, t14, t13, t12, t11, t10, t04, t03, t02, t01, t00};
endmodule
