// axonometric_projection: the rotation subsystem's incremental adders
// (section 3.2: "only having to recalculate the increment along one axis,
// the scanline direction, for each voxel processed").
//
// Three position registers (X, Y, D) plus a line-start and a plane-start copy
// of each, fixed point (16 fraction bits) as volshade_core's projection.
// Each clock after one whose window centre was a voxel (the subsystem runs
// one clock behind the centre, see gradient_calculator), one addition happens per
// register: along the scanline the position adds the x step; at the start of
// a scanline the line start adds the y step and is copied into the position;
// at the start of a plane the plane start adds the z step and is copied into
// both. The first voxel loads the origin. No multiplier exists. The steps and
// origin are inputs, written by the host once per frame.

module axonometric_projection #(
    parameter POS_W = 41
) (
    input  wire clk,
    input  wire rst,
    input  wire advance,                   // the window centre is a voxel
    input  wire [15:0] x, y,               // the centre's x and y
    input  wire signed [POS_W-1:0] step_xx, step_xy, step_xd,   // per x
    input  wire signed [POS_W-1:0] step_yx, step_yy, step_yd,   // per y
    input  wire signed [POS_W-1:0] step_zx, step_zy, step_zd,   // per z
    input  wire signed [POS_W-1:0] origin_x, origin_y, origin_d,
    // The position after this clock's advance (for the tag).
    output wire signed [POS_W-1:0] next_x, next_y, next_d
);
    reg signed [POS_W-1:0] plane_x, plane_y, plane_d;
    reg signed [POS_W-1:0] line_x, line_y, line_d;
    reg signed [POS_W-1:0] pos_x, pos_y, pos_d;
    reg started;

    wire first = !started;
    wire new_plane = started && x == 16'd0 && y == 16'd0;
    wire new_line = started && x == 16'd0 && y != 16'd0;
    wire signed [POS_W-1:0] plane_nx = first ? origin_x : plane_x + step_zx;
    wire signed [POS_W-1:0] plane_ny = first ? origin_y : plane_y + step_zy;
    wire signed [POS_W-1:0] plane_nd = first ? origin_d : plane_d + step_zd;
    wire signed [POS_W-1:0] line_nx = (first || new_plane) ? plane_nx : line_x + step_yx;
    wire signed [POS_W-1:0] line_ny = (first || new_plane) ? plane_ny : line_y + step_yy;
    wire signed [POS_W-1:0] line_nd = (first || new_plane) ? plane_nd : line_d + step_yd;
    assign next_x = (first || new_plane || new_line) ? line_nx : pos_x + step_xx;
    assign next_y = (first || new_plane || new_line) ? line_ny : pos_y + step_xy;
    assign next_d = (first || new_plane || new_line) ? line_nd : pos_d + step_xd;

    always @(posedge clk) begin
        if (rst) begin
            started <= 1'b0;
        end else if (advance) begin
            started <= 1'b1;
            if (first || new_plane) begin
                plane_x <= plane_nx; plane_y <= plane_ny; plane_d <= plane_nd;
            end
            if (first || new_plane || new_line) begin
                line_x <= line_nx; line_y <= line_ny; line_d <= line_nd;
            end
            pos_x <= next_x; pos_y <= next_y; pos_d <= next_d;
        end
    end
endmodule
