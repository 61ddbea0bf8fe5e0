// Stage 3 `kirsch`: |N|, |NW|, |W|, |SW| (or, symmetric, each with its opposite mask) on the gray
// 3x3 window, bit-exact with src/kirsch.cpp: response = |8 A - 3 T| with T the sum of the eight
// neighbours and A the sum of the mask's three 5-cells; border pixels 0. Eleven ticks, the
// latency of the Gaussian beside it (the last ticks only delay).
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
  output wire        k_valid,
  output wire [47:0] k_resp     // {SW, W, NW, N}, 12 bits each (0 .. 3825)
);
  localparam NK = 11;
  wire [7:0] al = w_win[55:48], am = w_win[63:56], ar = w_win[71:64];
  wire [7:0] bl = w_win[31:24],                     br = w_win[47:40];
  wire [7:0] cl = w_win[7:0],   cm = w_win[15:8],   cr = w_win[23:16];
  // tick 1: the eight A sums, three partial sums of T
  reg [9:0]  a1 [0:7];
  reg [9:0]  tp1, tp2, tp3;
  reg [1:0]  vb [0:NK-1];  // valid, border
  integer i;
  always @(posedge clk) begin
    if (ce) begin
      a1[0] <= al + am + ar;  // N
      a1[1] <= al + am + bl;  // NW
      a1[2] <= al + bl + cl;  // W
      a1[3] <= bl + cl + cm;  // SW
      a1[4] <= cl + cm + cr;  // S
      a1[5] <= cm + cr + br;  // SE
      a1[6] <= ar + br + cr;  // E
      a1[7] <= am + ar + br;  // NE
      tp1 <= al + am + ar;
      tp2 <= bl + br;
      tp3 <= cl + cm + cr;
      vb[0] <= {w_valid, (w_x == 12'd0) || (w_x == width_m1) || (w_y == 12'd0) || (w_y == height_m1)};
      for (i = 1; i < NK; i = i + 1) vb[i] <= vb[i - 1];
    end
  end
  // tick 2: T; tick 3: 3 T; tick 4: 8 A - 3 T; tick 5: | |; tick 6: max with the opposite; tick 7: border
  reg [10:0] t2;
  reg [12:0] t3;
  reg [9:0]  a2 [0:7];
  reg [9:0]  a3 [0:7];
  reg signed [14:0] v4 [0:7];
  reg [11:0] m5 [0:7];
  reg [11:0] r6 [0:3];
  reg [47:0] r7;
  reg [47:0] rd [7:NK-1];
  always @(posedge clk) begin
    if (ce) begin
      t2 <= tp1 + tp2 + tp3;
      t3 <= {t2, 1'b0} + t2;
      for (i = 0; i < 8; i = i + 1) begin
        a2[i] <= a1[i];
        a3[i] <= a2[i];
        v4[i] <= $signed({2'b0, a3[i], 3'b0}) - $signed({2'b0, t3});
        m5[i] <= v4[i][14] ? -v4[i][11:0] : v4[i][11:0];
      end
      for (i = 0; i < 4; i = i + 1)
        r6[i] <= cfg_symmetric ? (m5[i] > m5[i + 4] ? m5[i] : m5[i + 4]) : m5[i];
      r7 <= vb[5][0] ? 48'd0 : {r6[3], r6[2], r6[1], r6[0]};
      rd[7] <= r7;
      for (i = 8; i < NK; i = i + 1) rd[i] <= rd[i - 1];
    end
  end
  assign k_resp = rd[NK-1];
  assign k_valid = vb[NK-1][1];
endmodule
