// shading_table: stage 4, the look-up table index, and stage 5, the table
// read (section 5.1: "the gradient is used as the LUT index"; "If the LUT has
// an index of 15 bits then the five most significant bits are used from each
// gradient component result").
//
// Stage 4, from the stage-3 component registers (W = 13 bits for cubic, 9
// for central differences):
//   msb (block_float = 0): the top B bits of each W-bit component: wiring.
//   block-float: a priority encoder finds the bit length of
//     m = |G_x|' | |G_y|' | |G_z|'  (|G|' = G XOR its sign: the bits a two's
//     complement number needs beside its sign), and three barrel shifters
//     shift each component left by W-1 minus that length before the top B
//     bits are taken.
// Stage 5 reads the table: a ROM of 2^(3B) bytes, initialised from the table
// volshade builds (a hex file: LUT_FILE for synthesis, +lut=FILE in
// simulation, so one simulator serves every lighting and view).

module shading_table #(
    parameter B = 5,
    parameter LUT_FILE = "lut.hex"
) (
    input  wire              clk,
    input  wire              cubic,
    input  wire              block_float,
    input  wire signed [12:0] gx, gy, gz,
    output reg  [3*B-1:0]    s4_index,
    output reg  [7:0]        s5_table   // the table entry of the stage-4 index
);
    reg [7:0] rom [0:(1 << (3*B)) - 1];
`ifdef VOLSHADE_SIM
    reg [8*512-1:0] lut_file;
    initial begin
        if ($value$plusargs("lut=%s", lut_file)) $readmemh(lut_file, rom);
    end
`else
    initial $readmemh(LUT_FILE, rom);
`endif

    // |G|' of a 13-bit register (central values are sign-extended 9-bit ones).
    function [12:0] magnitude;
        input signed [12:0] v;
        magnitude = v ^ {13{v[12]}};
    endfunction
    // The priority encoder: bit length of m (0 for 0).
    function [3:0] bit_length;
        input [12:0] m;
        integer i;
        begin
            bit_length = 4'd0;
            for (i = 0; i < 13; i = i + 1)
                if (m[i]) bit_length = i[3:0] + 4'd1;
        end
    endfunction

    wire [3:0]  w = cubic ? 4'd13 : 4'd9;
    wire [3:0]  len = bit_length(magnitude(gx) | magnitude(gy) | magnitude(gz));
    wire [3:0]  shift = !block_float ? 4'd0 : ((w - 4'd1) > len ? (w - 4'd1 - len) : 4'd0);
    // A W-bit register shifted left by `shift`, then its top B bits.
    function [B-1:0] field;
        input signed [12:0] v;
        input [3:0] by;
        input [3:0] width;
        reg [12:0] shifted;
        reg [12:0] mask;
        reg [12:0] top;
        begin
            mask = (13'd1 << width) - 13'd1;
            shifted = (v << by) & mask;
            top = shifted >> (width - B);
            field = top[B-1:0];
        end
    endfunction

    always @(posedge clk) begin
        s4_index <= {field(gx, shift, w), field(gy, shift, w), field(gz, shift, w)};
        s5_table <= rom[s4_index];
    end
endmodule
