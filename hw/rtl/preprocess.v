// Stage 1 `preprocess`: gray (shift-add, eq. 4.2, or BT.601) and the 3x3 Gaussian normalized to
// Q13, bit-exact with src/preprocess.cpp (toGray, gaussianSmooth). Taps 924 / 2248 / 924 (Q12) as
// 4 x (231 / 562 / 231); S = 231 (h_up + h_dn) + 562 h_mid with h = 231 (g_l + g_r) + 562 g_c and
// smoothed = (S * 65793 + 2^30) >> 31 (fixed_point.h, the 32-bit form of preprocess.cpp), all
// shift-add (no multiplier), pipelined so that no tick has more than two short adders in series. Also hands the gray window and gray pixel to the kirsch stage and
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
  // Gray in four ticks (so that no tick has more than two short adders in series):
  // BT.601 77 R + 150 G + 29 B + 128, >> 8, as shift-add partial sums; shift-add eq. 4.2;
  // mono passes.
  reg [15:0] r64_8, r4_1, g128_16, g4_2, b16_8, b4_1;
  reg [15:0] s_r, s_g, s_b, s_rg, s_b2;
  reg [7:0]  sa1, sa2, sa3, mono1, mono2, mono3;
  reg        f1, f2, f3, rgb_q, bt_q;
  always @(posedge clk) begin
    if (ce) begin
      r64_8 <= {r, 6'd0} + {r, 3'd0};
      r4_1 <= {r, 2'd0} + r + 16'd128;
      g128_16 <= {g, 7'd0} + {g, 4'd0};
      g4_2 <= {g, 2'd0} + {g, 1'd0};
      b16_8 <= {b, 4'd0} + {b, 3'd0};
      b4_1 <= {b, 2'd0} + b;
      sa1 <= {2'b0, r[7:2]} + {1'b0, g[7:1]} + {3'b0, b[7:3]};
      mono1 <= in_pixel[7:0];
      f1 <= in_first;
      s_r <= r64_8 + r4_1;
      s_g <= g128_16 + g4_2;
      s_b <= b16_8 + b4_1;
      sa2 <= sa1; mono2 <= mono1; f2 <= f1;
      s_rg <= s_r + s_g;
      s_b2 <= s_b;
      sa3 <= sa2; mono3 <= mono2; f3 <= f2;
      begin : sel
        reg [15:0] bt;
        bt = s_rg + s_b2;
        g_pixel <= !cfg_rgb ? mono3 : (cfg_bt601 ? bt[15:8] : sa3);
      end
      g_first <= f3;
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

  // Gaussian in eleven ticks: per row s = l + r; 231 s + 562 c as four partial sums, then two;
  // the column the same on h; then the normalization of preprocess.cpp's 32-bit form,
  // (S >> 15) + ((((S & 0x7FFF) << 8) + 2^22 + S + (S >> 8)) >> 23) = (S * 65793 + 2^30) >> 31.
  localparam NG = 10;  // gside[NG-1] is taken on the tick s_q13 is
  reg [33:0] gside [0:NG-1];  // valid, first, x, y, centre gray
  integer j;
  always @(posedge clk) begin
    if (ce) begin
      gside[0] <= {wv, wf, wx, wy, win[39:32]};
      for (j = 1; j < NG; j = j + 1) gside[j] <= gside[j - 1];
    end
  end
  reg [8:0]  hs [0:2];
  reg [7:0]  hc [0:2];
  reg [17:0] ha1 [0:2], ha2 [0:2], hc1 [0:2], hc2 [0:2], hx [0:2], hy [0:2], h [0:2];
  integer q;
  always @(posedge clk) begin
    if (ce) begin
      // rows: 0 up, 1 mid, 2 down
      hs[0] <= win[55:48] + win[71:64]; hc[0] <= win[63:56];
      hs[1] <= win[31:24] + win[47:40]; hc[1] <= win[39:32];
      hs[2] <= win[7:0] + win[23:16];   hc[2] <= win[15:8];
      for (q = 0; q < 3; q = q + 1) begin
        ha1[q] <= {hs[q], 8'd0} - {hs[q], 4'd0};
        ha2[q] <= {hs[q], 3'd0} + hs[q];
        hc1[q] <= {hc[q], 9'd0} + {hc[q], 5'd0};
        hc2[q] <= {hc[q], 4'd0} + {hc[q], 1'd0};
        hx[q] <= ha1[q] - ha2[q];
        hy[q] <= hc1[q] + hc2[q];
        h[q] <= hx[q] + hy[q];
      end
    end
  end
  reg [18:0] vs;
  reg [17:0] vm;
  reg [27:0] va1, va2, vc1, vc2, vx, vy, sum;
  reg [23:0] na;
  reg [28:0] nb;
  reg [29:0] nc;
  reg [12:0] nhi, nhi2;
  always @(posedge clk) begin
    if (ce) begin
      vs <= h[0] + h[2];
      vm <= h[1];
      va1 <= {vs, 8'd0} - {vs, 4'd0};
      va2 <= {vs, 3'd0} + vs;
      vc1 <= {vm, 9'd0} + {vm, 5'd0};
      vc2 <= {vm, 4'd0} + {vm, 1'd0};
      vx <= va1 - va2;
      vy <= vc1 + vc2;
      sum <= vx + vy;
      na <= {1'b0, sum[14:0], 8'd0} + 24'h40_0000;
      nb <= {1'b0, sum} + {9'd0, sum[27:8]};
      nhi <= sum[27:15];
      nc <= {6'd0, na} + {1'b0, nb};
      nhi2 <= nhi;
      s_q13 <= nhi2 + {7'd0, nc[29:23]};
      {s_valid, s_first, s_x, s_y, s_gray} <= gside[NG-1];
    end
  end
endmodule
