// 3x3 window generator over a raster stream of items (stages 1 and 2 of the front end).
//
// Every clock with `ce` high is one item in raster order: the real pixels of the frame (in_first
// marks item 0), then pad items past the last one (their data is never used). The window of the
// item at index k comes out W + 2 items later, with the edge row / column replicated (clamped
// coordinates, as the C++ model's Gaussian) and the centre's coordinates; o_valid is high for the
// W x H real centres. Two line buffers in one BRAM word {row y-2, row y-1, passenger of row y-1}:
// the passenger (PW bits) is delayed by exactly the window latency, so data computed beside the
// window input comes out aligned with the window's centre.
module rvt_window3 #(
  parameter DW = 8,
  parameter PW = 1
) (
  input  wire            clk,
  input  wire            rst,        // counters to 'past the frame': no item counts until in_first
  input  wire            ce,
  input  wire            in_first,
  input  wire [DW-1:0]   in_d,
  input  wire [PW-1:0]   in_p,
  input  wire [11:0]     width_m1,   // W - 1
  input  wire [11:0]     height_m1,  // H - 1
  output reg             o_valid,
  output reg             o_first,
  output reg  [11:0]     o_x,
  output reg  [11:0]     o_y,
  output reg  [9*DW-1:0] o_win,      // {up row: l c r, mid row: l c r, down row: l c r}, l in the low bits
  output reg  [PW-1:0]   o_p
);
  localparam LW = 2 * DW + PW;
  reg [LW-1:0] lb [0:2047];
  reg [LW-1:0] rd;
  // Input counters: column and row of the item presented now.
  reg [11:0] ix;
  reg [12:0] iy;
  wire [11:0] cx_in = in_first ? 12'd0 : ix;
  wire [12:0] cy_in = in_first ? 13'd0 : iy;
  always @(posedge clk) begin
    if (rst) begin
      ix <= 12'd0;
      iy <= 13'h1FFF;
    end else if (ce) begin
      if (cx_in == width_m1) begin
        ix <= 12'd0;
        iy <= (cy_in == 13'h1FFF) ? cy_in : cy_in + 13'd1;
      end else begin
        ix <= cx_in + 12'd1;
        iy <= cy_in;
      end
    end
  end

  // Stage A: read the column's two rows; keep the item.
  reg [DW-1:0] a_d;
  reg [PW-1:0] a_p;
  reg [11:0]   a_x;
  reg [12:0]   a_y;
  reg          a_ok;   // the item completes the column of a real centre (row 1 .. H), under this frame's H
  always @(posedge clk) begin
    if (ce) begin
      a_ok <= (cy_in != 13'd0) && (cy_in <= {1'b0, height_m1} + 13'd1);
      rd  <= lb[cx_in];
      a_d <= in_d;
      a_p <= in_p;
      a_x <= cx_in;
      a_y <= cy_in;
    end
  end
  wire [DW-1:0] rd_b = rd[LW-1 -: DW];
  wire [DW-1:0] rd_a = rd[LW-DW-1 -: DW];
  wire [PW-1:0] rd_p = rd[PW-1:0];
  // Stage B: write the column back shifted by one row; shift the column vector in.
  always @(posedge clk) begin
    if (ce) lb[a_x] <= {rd_a, a_d, a_p};
  end
  reg [3*DW-1:0] col_l, col_c, col_r;  // {b (y-2), a (y-1), d (y)} of each column
  reg [PW-1:0]   pc, pr;
  reg [11:0]     cx, rx;
  reg [12:0]     cyr, ry;
  reg            c_ok, r_ok;
  always @(posedge clk) begin
    if (ce) begin
      r_ok  <= a_ok;
      c_ok  <= r_ok;
      col_r <= {rd_b, rd_a, a_d};
      pr    <= rd_p;
      rx    <= a_x;
      ry    <= a_y;
      col_c <= col_r;
      pc    <= pr;
      cx    <= rx;
      cyr   <= ry;
      col_l <= col_c;
    end
  end
  // Centre (cx, cyr - 1), clamped window.
  wire [12:0] cy = cyr - 13'd1;
  wire        c_valid = c_ok;
  wire        left_clamp = (cx == 12'd0);
  wire        right_clamp = (cx == width_m1);
  wire        up_clamp = (cy == 13'd0);
  wire        down_clamp = (cy == {1'b0, height_m1});
  wire [3*DW-1:0] wl = left_clamp ? col_c : col_l;
  wire [3*DW-1:0] wr = right_clamp ? col_c : col_r;
  function [3*DW-1:0] vclamp(input [3*DW-1:0] c, input upc, input dnc);
    reg [DW-1:0] b, a, d;
    begin
      b = c[3*DW-1 -: DW];
      a = c[2*DW-1 -: DW];
      d = c[DW-1:0];
      vclamp = {upc ? a : b, a, dnc ? a : d};
    end
  endfunction
  wire [3*DW-1:0] vl = vclamp(wl, up_clamp, down_clamp);
  wire [3*DW-1:0] vc = vclamp(col_c, up_clamp, down_clamp);
  wire [3*DW-1:0] vr = vclamp(wr, up_clamp, down_clamp);
  always @(posedge clk) begin
    if (ce) begin
      o_valid <= c_valid;
      o_first <= c_valid && cy == 13'd0 && cx == 12'd0;
      o_x     <= cx;
      o_y     <= cy[11:0];
      o_win   <= {vr[3*DW-1 -: DW], vc[3*DW-1 -: DW], vl[3*DW-1 -: DW],
                  vr[2*DW-1 -: DW], vc[2*DW-1 -: DW], vl[2*DW-1 -: DW],
                  vr[DW-1:0],       vc[DW-1:0],       vl[DW-1:0]};
      o_p     <= pc;
    end
  end
endmodule
