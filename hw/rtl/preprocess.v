// Stage 1 `preprocess`: gray (shift-add, eq. 4.2, or BT.601) and the 3x3 Gaussian normalized to
// Q13, bit-exact with src/preprocess.cpp (toGray, gaussianSmooth). Taps 924 / 2248 / 924 (Q12) as
// 4 x (231 / 562 / 231); S = 231 (h_up + h_dn) + 562 h_mid with h = 231 (g_l + g_r) + 562 g_c and
// smoothed = (S * 65793 + 2^30) >> 31 (fixed_point.h, the 32-bit form of preprocess.cpp), all
// shift-add (no multiplier). Also hands the gray window and gray pixel to the kirsch stage and
// the statistics.
module preprocess (
  input  wire        clk,
  input  wire        rst,
  input  wire        ce,
  input  wire        in_first,
  input  wire [23:0] in_pixel,   // rgb: R [7:0], G [15:8], B [23:16]; mono: gray [7:0]
  input  wire        cfg_rgb,    // 1: 24-bit RGB in, 0: 8-bit mono
  input  wire        cfg_bt601,  // gray mode: 0 shift-add, 1 BT.601
  input  wire [11:0] width_m1,
  input  wire [11:0] height_m1,
  // gray item stream (level 0: one tick after the input)
  output reg         g_first,
  output reg  [7:0]  g_pixel,
  // window of gray (for kirsch) and the smoothed value, aligned: both 3 ticks after the window
  output wire        w_valid,
  output wire        w_first,
  output wire [11:0] w_x,
  output wire [11:0] w_y,
  output wire [71:0] w_win,
  output reg         s_valid,
  output reg         s_first,
  output reg  [11:0] s_x,
  output reg  [11:0] s_y,
  output reg  [13:0] s_q13,
  output reg  [7:0]  s_gray      // the centre's gray, same latency as s_q13
);
  wire [7:0] r = in_pixel[7:0];
  wire [7:0] g = in_pixel[15:8];
  wire [7:0] b = in_pixel[23:16];
  // BT.601: 77 R + 150 G + 29 B + 128, >> 8 (shift-add).
  wire [15:0] r77  = {r, 6'd0} + {r, 3'd0} + {r, 2'd0} + r;          // 64 + 8 + 4 + 1
  wire [15:0] g150 = {g, 7'd0} + {g, 4'd0} + {g, 2'd0} + {g, 1'd0};  // 128 + 16 + 4 + 2
  wire [15:0] b29  = {b, 4'd0} + {b, 3'd0} + {b, 2'd0} + b;          // 16 + 8 + 4 + 1
  wire [15:0] bt = r77 + g150 + b29 + 16'd128;
  wire [7:0]  sa = {2'b0, r[7:2]} + {1'b0, g[7:1]} + {3'b0, b[7:3]};
  wire [7:0]  gray = !cfg_rgb ? in_pixel[7:0] : (cfg_bt601 ? bt[15:8] : sa);
  always @(posedge clk) begin
    if (ce) begin
      g_first <= in_first;
      g_pixel <= gray;
    end
  end

  wire        wv, wf;
  wire [11:0] wx, wy;
  wire [71:0] win;
  wire [0:0]  unused_p;
  rvt_window3 #(.DW(8), .PW(1)) window (
    .clk(clk), .rst(rst), .ce(ce), .in_first(g_first), .in_d(g_pixel), .in_p(1'b0),
    .width_m1(width_m1), .height_m1(height_m1),
    .o_valid(wv), .o_first(wf), .o_x(wx), .o_y(wy), .o_win(win), .o_p(unused_p));
  assign w_valid = wv;
  assign w_first = wf;
  assign w_x = wx;
  assign w_y = wy;
  assign w_win = win;

  // Gaussian: h per row (tick 1), S (tick 2), normalize (tick 3).
  function [17:0] hrow(input [7:0] l, input [7:0] c, input [7:0] rr);
    reg [8:0] s;
    begin
      s = l + rr;
      // 231 s + 562 c: 231 = 256 - 16 - 8 - 1, 562 = 512 + 32 + 16 + 2
      hrow = ({s, 8'd0} - {s, 4'd0} - {s, 3'd0} - s) + ({c, 9'd0} + {c, 5'd0} + {c, 4'd0} + {c, 1'd0});
    end
  endfunction
  reg [17:0] h_up, h_mid, h_dn;
  reg        v1, f1, v2, f2;
  reg [11:0] x1, y1, x2, y2;
  reg [7:0]  c1, c2;
  reg [27:0] sum;
  always @(posedge clk) begin
    if (ce) begin
      h_up  <= hrow(win[55:48], win[63:56], win[71:64]);
      h_mid <= hrow(win[31:24], win[39:32], win[47:40]);
      h_dn  <= hrow(win[7:0],   win[15:8],  win[23:16]);
      v1 <= wv; f1 <= wf; x1 <= wx; y1 <= wy; c1 <= win[39:32];
      begin : vsum
        reg [18:0] s;
        s = h_up + h_dn;
        sum <= ({s, 8'd0} - {s, 4'd0} - {s, 3'd0} - s) + ({h_mid, 9'd0} + {h_mid, 5'd0} + {h_mid, 4'd0} + {h_mid, 1'd0});
      end
      v2 <= v1; f2 <= f1; x2 <= x1; y2 <= y1; c2 <= c1;
      begin : norm
        reg [45:0] p;
        p = {sum, 16'd0} + {10'd0, sum, 8'd0} + {18'd0, sum} + 46'h0_4000_0000;
        s_q13 <= p[44:31];
      end
      s_valid <= v2; s_first <= f2; s_x <= x2; s_y <= y2; s_gray <= c2;
    end
  end
endmodule
