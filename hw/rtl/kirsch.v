// Stage 3 `kirsch`: |N|, |NW|, |W|, |SW| (or, symmetric, each with its opposite mask) on the gray
// 3x3 window, bit-exact with src/kirsch.cpp: response = |8 A - 3 T| with T the sum of the eight
// neighbours and A the sum of the mask's three 5-cells; border pixels 0. Three ticks, the same
// latency as the Gaussian beside it.
module kirsch (
  input  wire        clk,
  input  wire        ce,
  input  wire        cfg_symmetric,
  input  wire [11:0] width_m1,
  input  wire [11:0] height_m1,
  input  wire        w_valid,
  input  wire [11:0] w_x,
  input  wire [11:0] w_y,
  input  wire [71:0] w_win,
  output reg         k_valid,
  output reg  [47:0] k_resp     // {SW, W, NW, N}, 12 bits each (0 .. 3825)
);
  wire [7:0] al = w_win[55:48], am = w_win[63:56], ar = w_win[71:64];
  wire [7:0] bl = w_win[31:24],                     br = w_win[47:40];
  wire [7:0] cl = w_win[7:0],   cm = w_win[15:8],   cr = w_win[23:16];
  // tick 1: the eight A sums and 3 T
  reg [9:0]  an, anw, aw, asw, as_, ase, ae, ane;
  reg [12:0] t3;
  reg        v1, b1, v2, b2;
  always @(posedge clk) begin
    if (ce) begin
      an  <= al + am + ar;
      anw <= al + am + bl;
      aw  <= al + bl + cl;
      asw <= bl + cl + cm;
      as_ <= cl + cm + cr;
      ase <= cm + cr + br;
      ae  <= ar + br + cr;
      ane <= am + ar + br;
      begin : tsum
        reg [10:0] t;
        t = al + am + ar + bl + br + cl + cm + cr;
        t3 <= {t, 1'b0} + t;
      end
      v1 <= w_valid;
      b1 <= (w_x == 12'd0) || (w_x == width_m1) || (w_y == 12'd0) || (w_y == height_m1);
    end
  end
  function [11:0] mag(input [9:0] a, input [12:0] t);
    reg signed [14:0] v;
    begin
      v = $signed({2'b0, a, 3'b0}) - $signed({2'b0, t});
      mag = v[14] ? -v[11:0] : v[11:0];
    end
  endfunction
  function [11:0] max12(input [11:0] p, input [11:0] q);
    max12 = p > q ? p : q;
  endfunction
  // tick 2: magnitudes; tick 3: border
  reg [47:0] r2;
  always @(posedge clk) begin
    if (ce) begin
      if (cfg_symmetric)
        r2 <= {max12(mag(asw, t3), mag(ane, t3)), max12(mag(aw, t3), mag(ae, t3)),
               max12(mag(anw, t3), mag(ase, t3)), max12(mag(an, t3), mag(as_, t3))};
      else
        r2 <= {mag(asw, t3), mag(aw, t3), mag(anw, t3), mag(an, t3)};
      v2 <= v1;
      b2 <= b1;
      k_resp  <= b2 ? 48'd0 : r2;
      k_valid <= v2;
    end
  end
endmodule
