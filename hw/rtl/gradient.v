// Stage 2 `gradient`: central differences on the smoothed image and the normalized CORDIC,
// bit-exact with src/gradient.cpp and cordicAtan2 (src/cordic.cpp): zero at the frame's border;
// otherwise the normalizing left shift s = 15 - floor(log2 max(|Ix|, |Iy|)), the +-90 degree
// pre-rotation with the first angle step, 10 shift-add iterations on 20-bit registers, the angle
// negated and saturated to +-pi, the magnitude (x * K + 2^16) >> 17 (K = 79594, Q17; one
// DSP48E1) and shifted back with rounding. The passenger (gray and Kirsch of the same pixel)
// rides along.
module gradient #(
  parameter PW = 56
) (
  input  wire          clk,
  input  wire          rst,
  input  wire          ce,
  input  wire [11:0]   width_m1,
  input  wire [11:0]   height_m1,
  input  wire          in_first,
  input  wire [13:0]   in_q13,
  input  wire [PW-1:0] in_p,
  output wire          o_valid,
  output wire          o_first,
  output wire [11:0]   o_x,
  output wire [11:0]   o_y,
  output wire [15:0]   o_mag,
  output wire [15:0]   o_theta,  // signed Q13
  output wire [PW-1:0] o_p
);
  wire        wv, wf;
  wire [11:0] wx, wy;
  wire [125:0] win;
  wire [PW-1:0] wp;
  rvt_window3 #(.DW(14), .PW(PW)) window (
    .clk(clk), .rst(rst), .ce(ce), .in_first(in_first), .in_d(in_q13), .in_p(in_p),
    .width_m1(width_m1), .height_m1(height_m1),
    .o_valid(wv), .o_first(wf), .o_x(wx), .o_y(wy), .o_win(win), .o_p(wp));
  // mid row l / r, centre column up / down
  wire [13:0] s_l = win[3*14 +: 14];
  wire [13:0] s_r = win[5*14 +: 14];
  wire [13:0] s_u = win[7*14 +: 14];
  wire [13:0] s_d = win[1*14 +: 14];
  wire border = (wx == 12'd0) || (wx == width_m1) || (wy == 12'd0) || (wy == height_m1);

  localparam NS = 20;  // pipeline ticks after the window
  // Side band through the pipeline: valid, first, x, y, passenger.
  localparam SW = 2 + 24 + PW;
  reg [SW-1:0] side [0:NS-1];
  integer i;
  always @(posedge clk) begin
    if (ce) begin
      side[0] <= {wv, wf, wx, wy, wp};
      for (i = 1; i < NS; i = i + 1) side[i] <= side[i - 1];
    end
  end
  assign {o_valid, o_first, o_x, o_y, o_p} = side[NS-1];

  // t1: differences
  reg signed [14:0] dx, dy;
  reg               z1;
  always @(posedge clk) begin
    if (ce) begin
      dx <= $signed({1'b0, s_r}) - $signed({1'b0, s_l});
      dy <= $signed({1'b0, s_d}) - $signed({1'b0, s_u});
      z1 <= border;
    end
  end
  // t2: |dx|, |dy|; t3: their maximum; t4: the shift
  reg [14:0] adx, ady, m3;
  reg signed [14:0] dx2, dy2, dx3, dy3, dx4, dy4;
  reg        z2, z3, z4;
  reg [3:0]  s4;
  function [3:0] shift_of(input [14:0] v);  // 15 - floor(log2 v) for v in 1 .. 2^15 - 1
    integer k;
    begin
      shift_of = 4'd15;
      for (k = 0; k < 15; k = k + 1) if (v[k]) shift_of = 4'd15 - k[3:0];
    end
  endfunction
  always @(posedge clk) begin
    if (ce) begin
      adx <= dx[14] ? -dx : dx;
      ady <= dy[14] ? -dy : dy;
      dx2 <= dx; dy2 <= dy; z2 <= z1;
      m3 <= adx > ady ? adx : ady;
      dx3 <= dx2; dy3 <= dy2; z3 <= z2;
      s4 <= shift_of(m3);
      z4 <= z3 || (m3 == 15'd0);
      dx4 <= dx3; dy4 <= dy3;
    end
  end
  // t5: normalized inputs (17-bit signed values in 20-bit registers)
  reg signed [19:0] xn, yn;
  reg [3:0]         s5;
  reg               z5;
  always @(posedge clk) begin
    if (ce) begin
      xn <= $signed({{5{dx4[14]}}, dx4}) <<< s4;
      yn <= $signed({{5{dy4[14]}}, dy4}) <<< s4;
      s5 <= s4;
      z5 <= z4;
    end
  end
  // t6: pre-rotation and the first angle step (the angle is a choice of four constants: the sign
  // of y, and the sign of the rotated y, which is that of x for y < 0 and of -x otherwise)
  localparam signed [17:0] L1 = 18'sd12868, L2 = 18'sd6434;
  wire y0neg = yn[19] ? xn[19] : (!xn[19] && xn != 20'sd0);
  reg signed [19:0] xr [0:10];
  reg signed [19:0] yr [0:10];
  reg signed [17:0] zq [0:10];  // zq[j]: the angle before the step of iteration j - 1 (one tick late)
  reg [3:0]         sr [0:10];
  reg               zz [0:10];
  always @(posedge clk) begin
    if (ce) begin
      xr[0] <= yn[19] ? -yn : yn;
      yr[0] <= yn[19] ? xn : -xn;
      zq[0] <= (yn[19] ? L1 : -L1) + (y0neg ? L2 : -L2);
      sr[0] <= s5;
      zz[0] <= z5;
    end
  end
  // t7 .. t16: the ten iterations, shift 0 .. 9, LUT atan(2^-(k+1)); the angle step of iteration
  // k (by the sign of its new y) is added a tick later
  function signed [17:0] lut(input integer k);
    case (k)
      0: lut = 18'sd3798; 1: lut = 18'sd2007; 2: lut = 18'sd1019; 3: lut = 18'sd511;
      4: lut = 18'sd256;  5: lut = 18'sd128;  6: lut = 18'sd64;   7: lut = 18'sd32;
      8: lut = 18'sd16;   default: lut = 18'sd8;
    endcase
  endfunction
  genvar k;
  generate
    for (k = 0; k < 10; k = k + 1) begin : iter
      wire signed [19:0] ys = yr[k] >>> k;
      wire signed [19:0] xs = xr[k] >>> k;
      always @(posedge clk) begin
        if (ce) begin
          // one adder each: x -/+ ys and y +/- xs as a + (b ^ m) + m, m the sign of y
          xr[k + 1] <= xr[k] + (ys ^ {20{yr[k][19]}}) + {19'd0, yr[k][19]};
          yr[k + 1] <= yr[k] + (xs ^ {20{!yr[k][19]}}) + {19'd0, !yr[k][19]};
          if (k == 0) zq[k + 1] <= zq[k];
          else zq[k + 1] <= zq[k] + (yr[k][19] ? lut(k - 1) : -lut(k - 1));
          sr[k + 1] <= sr[k];
          zz[k + 1] <= zz[k];
        end
      end
    end
  endgenerate
  // t17: the last angle step, x * K (DSP48E1); t18: -z, (x K + 2^16) >> 17; t19: saturate,
  // + 2^(s-1); t20: >> s
  localparam signed [17:0] PI = 18'sd25736;
  reg signed [17:0] z17, a18, a19;
  reg [36:0]        prod;
  reg [19:0]        ms18, rd19;
  reg [3:0]         s17, s18, s19;
  reg               z17f, z18, z19;
  reg  [15:0]       mag16, th16;
  always @(posedge clk) begin
    if (ce) begin
      z17 <= zq[10] + (yr[10][19] ? lut(9) : -lut(9));
      prod <= xr[10][18:0] * 18'd79594;
      s17 <= sr[10];
      z17f <= zz[10];
      a18 <= -z17;
      ms18 <= prod[36:17] + {19'd0, prod[16]};
      s18 <= s17;
      z18 <= z17f;
      a19 <= a18 > PI ? PI : (a18 < -PI ? -PI : a18);
      rd19 <= ms18 + ((20'd1 << s18) >> 1);
      s19 <= s18;
      z19 <= z18;
      mag16 <= z19 ? 16'd0 : (rd19 >> s19);
      th16 <= z19 ? 16'd0 : a19[15:0];
    end
  end
  assign o_mag = mag16;
  assign o_theta = th16;
endmodule
