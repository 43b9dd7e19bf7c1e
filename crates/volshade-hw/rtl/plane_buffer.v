// plane_buffer: the delay lines that give the cubic window its nine column
// inputs from one voxel stream (section 5: "the plane buffer, which holds
// approximately two adjacent planes"; section 5.1, Figure 3's voxel input).
//
// Column (j, k) of the window must receive the voxel that entered
// j*nx + k*nx*ny clocks ago. Three plane taps come from two plane-long
// delay lines in series (delays 0, P, 2P, P = nx*ny); each is followed by
// two line-long delay lines (delays +nx, +2nx). Storage: 2*P + 6*nx voxels,
// for any nx, ny >= 1. (volshade-hw's model keeps one circular history of
// 2*P + 2*nx + 1 voxels tapped nine times: the same delays; a chain that
// short needs ny >= 2 and a zero-length segment, so the RTL pays 4*nx bytes
// for generality.) Each delay line is one inferred RAM with one read and one
// write per clock (read-before-write), so it maps to block RAM.
//
// Dimensions are inputs, held constant through a volume; MAX_NX and MAX_NY
// size the RAMs. Contents need no reset: the border unit gates every
// neighbour outside the volume.

module delay_line #(
    parameter W = 8,
    parameter MAX_DELAY = 256,
    parameter AW = 8            // >= $clog2(MAX_DELAY)
) (
    input  wire          clk,
    input  wire          rst,
    input  wire [AW:0]   delay,  // 1..MAX_DELAY
    input  wire [W-1:0]  d,
    output wire [W-1:0]  q       // d delayed by `delay` clocks
);
    reg [W-1:0] mem [0:MAX_DELAY-1];
    reg [W-1:0] read, last;
    reg [AW-1:0] ptr;
    wire short = delay <= 1;
    // No initial contents: a RAM has none, and none are needed (the border
    // unit gates every neighbour that is not this volume's voxel).
    // One slot read and written each clock (read before write): the RAM
    // holds delay-1 voxels and its output register the last. The read is
    // unconditional, so the RAM's own output register is the delay's last
    // stage and it maps to block RAM; a delay of 1 is one register.
    always @(posedge clk) begin
        read <= mem[ptr];
        if (!short) mem[ptr] <= d;
        last <= d;
        if (rst || short || {1'b0, ptr} == delay - 2)
            ptr <= {AW{1'b0}};
        else
            ptr <= ptr + 1'b1;
    end
    assign q = short ? last : read;
endmodule

module plane_buffer #(
    parameter MAX_NX = 256,
    parameter MAX_NY = 256
) (
    input  wire        clk,
    input  wire        rst,
    input  wire [15:0] nx,
    input  wire [31:0] plane,     // nx * ny
    input  wire [7:0]  voxel_in,
    // Taps, column (j, k) at [8*(3*j+k) +: 8].
    output wire [71:0] taps
);
    localparam PW = $clog2(MAX_NX * MAX_NY);
    localparam LW = $clog2(MAX_NX) > 0 ? $clog2(MAX_NX) : 1;
    wire [7:0] t00, t10, t20, t01, t11, t21, t02, t12, t22;
    assign t00 = voxel_in;
    delay_line #(.MAX_DELAY(MAX_NX * MAX_NY), .AW(PW)) plane1 (
        .clk(clk), .rst(rst), .delay(plane[PW:0]), .d(t00), .q(t01));
    delay_line #(.MAX_DELAY(MAX_NX * MAX_NY), .AW(PW)) plane2 (
        .clk(clk), .rst(rst), .delay(plane[PW:0]), .d(t01), .q(t02));
    delay_line #(.MAX_DELAY(MAX_NX), .AW(LW)) line10 (
        .clk(clk), .rst(rst), .delay(nx[LW:0]), .d(t00), .q(t10));
    delay_line #(.MAX_DELAY(MAX_NX), .AW(LW)) line20 (
        .clk(clk), .rst(rst), .delay(nx[LW:0]), .d(t10), .q(t20));
    delay_line #(.MAX_DELAY(MAX_NX), .AW(LW)) line11 (
        .clk(clk), .rst(rst), .delay(nx[LW:0]), .d(t01), .q(t11));
    delay_line #(.MAX_DELAY(MAX_NX), .AW(LW)) line21 (
        .clk(clk), .rst(rst), .delay(nx[LW:0]), .d(t11), .q(t21));
    delay_line #(.MAX_DELAY(MAX_NX), .AW(LW)) line12 (
        .clk(clk), .rst(rst), .delay(nx[LW:0]), .d(t02), .q(t12));
    delay_line #(.MAX_DELAY(MAX_NX), .AW(LW)) line22 (
        .clk(clk), .rst(rst), .delay(nx[LW:0]), .d(t12), .q(t22));
    assign taps = {t22, t21, t20, t12, t11, t10, t02, t01, t00};
endmodule
