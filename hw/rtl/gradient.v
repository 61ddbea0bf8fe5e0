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

  localparam NS = 16;  // pipeline ticks after the window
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
  // t2: magnitude bound and the shift
  wire [14:0] adx = dx[14] ? -dx : dx;
  wire [14:0] ady = dy[14] ? -dy : dy;
  wire [14:0] m = adx > ady ? adx : ady;
  function [3:0] shift_of(input [14:0] v);  // 15 - floor(log2 v) for v in 1 .. 2^15 - 1
    integer k;
    begin
      shift_of = 4'd15;
      for (k = 0; k < 15; k = k + 1) if (v[k]) shift_of = 4'd15 - k[3:0];
    end
  endfunction
  reg signed [14:0] dx2, dy2;
  reg [3:0]         s2;
  reg               z2;
  always @(posedge clk) begin
    if (ce) begin
      dx2 <= dx;
      dy2 <= dy;
      s2  <= shift_of(m);
      z2  <= z1 || (m == 15'd0);
    end
  end
  // t3: normalized inputs (17-bit signed values in 20-bit registers)
  reg signed [19:0] xn, yn;
  reg [3:0]         s3;
  reg               z3;
  always @(posedge clk) begin
    if (ce) begin
      xn <= $signed({{5{dx2[14]}}, dx2}) <<< s2;
      yn <= $signed({{5{dy2[14]}}, dy2}) <<< s2;
      s3 <= s2;
      z3 <= z2;
    end
  end
  // t4: pre-rotation and the first angle step
  localparam signed [17:0] L1 = 18'sd12868, L2 = 18'sd6434;
  wire signed [19:0] x0 = yn[19] ? -yn : yn;
  wire signed [19:0] y0 = yn[19] ? xn : -xn;
  wire signed [17:0] zpre = (yn[19] ? L1 : -L1) + (y0[19] ? L2 : -L2);
  reg signed [19:0] xr [0:10];
  reg signed [19:0] yr [0:10];
  reg signed [17:0] zr [0:10];
  reg [3:0]         sr [0:10];
  reg               zz [0:10];
  always @(posedge clk) begin
    if (ce) begin
      xr[0] <= x0;
      yr[0] <= y0;
      zr[0] <= zpre;
      sr[0] <= s3;
      zz[0] <= z3;
    end
  end
  // t5 .. t14: the ten iterations, shift 0 .. 9, LUT atan(2^-(k+1))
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
      wire signed [19:0] xnext = xr[k] + (yr[k][19] ? -ys : ys);
      wire signed [19:0] ynext = yr[k] - (yr[k][19] ? -xs : xs);
      always @(posedge clk) begin
        if (ce) begin
          xr[k + 1] <= xnext;
          yr[k + 1] <= ynext;
          zr[k + 1] <= zr[k] + (ynext[19] ? lut(k) : -lut(k));
          sr[k + 1] <= sr[k];
          zz[k + 1] <= zz[k];
        end
      end
    end
  endgenerate
  // t15: angle, x * K; t16: magnitude shifted back
  localparam signed [17:0] PI = 18'sd25736;
  wire signed [17:0] angle = -zr[10];
  wire signed [17:0] angle_sat = angle > PI ? PI : (angle < -PI ? -PI : angle);
  reg signed [17:0] ang15;
  reg [36:0]        prod;
  reg [3:0]         s15;
  reg               z15;
  always @(posedge clk) begin
    if (ce) begin
      ang15 <= angle_sat;
      prod  <= xr[10][18:0] * 18'd79594;
      s15   <= sr[10];
      z15   <= zz[10];
    end
  end
  wire [19:0] mag_scaled = (prod + 37'd65536) >> 17;
  wire [19:0] rounded = mag_scaled + ((20'd1 << s15) >> 1);
  reg  [15:0] mag16;
  reg  [15:0] th16;
  always @(posedge clk) begin
    if (ce) begin
      mag16 <= z15 ? 16'd0 : (rounded >> s15);
      th16  <= z15 ? 16'd0 : ang15[15:0];
    end
  end
  assign o_mag = mag16;
  assign o_theta = th16;
endmodule
