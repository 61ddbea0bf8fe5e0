// Stage 4 `binarize`: the frame statistics (previous-frame mode, the hardware's), the shadow and
// contrast compensation and the hysteresis threshold with the orientation codes, bit-exact with
// src/binarize.cpp (statisticsFromSums, tileWhites, contrastScaleQ8, shadowScaleQ8, binarize).
//
//  * accumulate (during frame N): per direction the sum and the sum of squares of the Kirsch
//    responses (border pixels are 0 and add nothing), the gray maximum and minimum, and per 16x16
//    tile the brightest gray into the tile map;
//  * setup (at the start of frame N+1, before its first pixel is taken): a sequential engine
//    (one shift-add multiplier, one restoring divider, one square root) computes mean_q4,
//    sigma_q4, the thresholds of the frame's options, the contrast-scaled t_mag;
//  * per pixel (frame N+1): the tile's shadow scale (9-step pipelined divider), the tile's low
//    thresholds (four 24x9 products), the compares and the plane codes.
// The tile map holds tiles_y + 1 rows of slots used in rotation: frame N+1 writes its tile row j
// where frame N kept row j - 1 (read 16 rows earlier), so one map serves both frames.
module binarize (
  input  wire        clk,
  input  wire        rst,          // forget the statistics (CONTROL reset)
  input  wire [11:0] width_m1,
  input  wire [11:0] height_m1,
  // options of the frame (latched by the caller at frame start)
  input  wire [15:0] cfg_k_lo,
  input  wire [15:0] cfg_k_hi,
  input  wire [14:0] cfg_t_mag,
  input  wire        cfg_split,
  input  wire [13:0] cfg_gate,
  input  wire [8:0]  cfg_shadow_floor,
  input  wire [8:0]  cfg_contrast_floor,
  // setup handshake
  input  wire        setup_go,
  output reg         setup_done,
  input  wire        frame_end,    // the frame's last item has left the pipeline
  // level 0: the gray items
  input  wire        ce,
  input  wire        g_first,
  input  wire [7:0]  g_pixel,
  // Kirsch responses (for the sums)
  input  wire        k_valid,
  input  wire [47:0] k_resp,
  // per pixel, after the gradient
  input  wire        p_valid,
  input  wire        p_first,
  input  wire [11:0] p_x,
  input  wire [11:0] p_y,
  input  wire [47:0] p_kirsch,
  input  wire [15:0] p_mag,
  input  wire [15:0] p_theta,
  input  wire [7:0]  p_gray,
  output wire        o_valid,
  output wire        o_first,
  output wire [11:0] o_x,
  output wire [11:0] o_y,
  output wire [7:0]  o_gray,
  output wire [47:0] o_kirsch,
  output wire [15:0] o_theta,
  output wire [15:0] o_mag,
  output reg  [7:0]  o_codes      // plane d in bits 2d+1..2d: 0, 1, 2
);
  // ---------------- frame geometry ----------------
  wire [7:0] tiles_x_m1 = width_m1[11:4];
  wire [7:0] tiles_y_m1 = height_m1[11:4];
  wire [8:0] tiles_x = {1'b0, tiles_x_m1} + 9'd1;

  // ---------------- accumulation at level 0 ----------------
  reg [11:0] gx, gy;
  reg        gact;            // items of the frame still to come
  reg [7:0]  gmax_acc, gmin_acc;
  reg [7:0]  rowmax;
  reg [7:0]  acc [0:127];
  reg [7:0]  tmap [0:16511];
  reg [14:0] wbase, wbase0;   // write base of the current tile row, of the frame's first
  reg [7:0]  wslot;
  wire [11:0] cgx = g_first ? 12'd0 : gx;
  wire [11:0] cgy = g_first ? 12'd0 : gy;
  wire        gval = g_first || gact;
  wire [7:0]  rm = (cgx[3:0] == 4'd0) ? g_pixel : (g_pixel > rowmax ? g_pixel : rowmax);
  wire        tile_col_end = (cgx[3:0] == 4'hF) || (cgx == width_m1);
  wire        tile_row_end = (cgy[3:0] == 4'hF) || (cgy == height_m1);
  wire [7:0]  acc_old = acc[cgx[10:4]];
  wire [7:0]  tv = (cgy[3:0] == 4'd0) ? rm : (rm > acc_old ? rm : acc_old);
  always @(posedge clk) begin
    if (ce && gval) begin
      rowmax <= rm;
      if (tile_col_end) begin
        acc[cgx[10:4]] <= tv;
        if (tile_row_end) tmap[wbase + {7'd0, cgx[11:4]}] <= tv;
      end
    end
  end
  always @(posedge clk) begin
    if (rst) begin
      gact <= 1'b0;
    end else if (ce && gval) begin
      if (g_first) begin
        gmax_acc <= g_pixel;
        gmin_acc <= g_pixel;
        wbase <= wbase0;
        wslot <= wslot0;
      end else begin
        if (g_pixel > gmax_acc) gmax_acc <= g_pixel;
        if (g_pixel < gmin_acc) gmin_acc <= g_pixel;
      end
      if (cgx == width_m1) begin
        gx <= 12'd0;
        gy <= cgy + 12'd1;
        gact <= cgy != height_m1;
        if (tile_row_end) begin
          if ({1'b0, wslot} == {1'b0, tiles_y_m1} + 9'd1) begin
            wslot <= 8'd0;
            wbase <= 15'd0;
          end else begin
            wslot <= wslot + 8'd1;
            wbase <= wbase + {6'd0, tiles_x};
          end
        end
      end else begin
        gx <= cgx + 12'd1;
        gy <= cgy;
        gact <= 1'b1;
      end
    end
  end

  // Kirsch sums
  reg [33:0] sum_acc [0:3];
  reg [45:0] sq_acc [0:3];
  reg        kv1;
  reg [47:0] kr1;
  reg [23:0] ksq [0:3];
  integer d;
  always @(posedge clk) begin
    if (ce) begin
      kv1 <= k_valid;
      kr1 <= k_resp;
      for (d = 0; d < 4; d = d + 1) ksq[d] <= kr1[12*d +: 12] * kr1[12*d +: 12];
    end
  end
  reg kv2;
  reg [47:0] kr2;
  reg clear_sums;
  always @(posedge clk) begin
    if (ce) begin
      kv2 <= kv1;
      kr2 <= kr1;
    end
    if (clear_sums) begin
      for (d = 0; d < 4; d = d + 1) begin
        sum_acc[d] <= 34'd0;
        sq_acc[d] <= 46'd0;
      end
    end else if (ce && kv2) begin
      for (d = 0; d < 4; d = d + 1) begin
        sum_acc[d] <= sum_acc[d] + {22'd0, kr2[12*d +: 12]};
        sq_acc[d] <= sq_acc[d] + {22'd0, ksq[d]};
      end
    end
  end

  // ---------------- setup engine ----------------
  reg        have_prev;        // a frame completed since reset
  reg        frame_seen;
  reg        st_valid;         // statistics of this frame's thresholds exist
  reg [7:0]  wslot0, rslot0;
  reg [45:0] sq_p [0:3];
  reg [33:0] sums_p [0:3];
  reg [7:0]  gmax_p, gmin_p;
  reg [14:0] rbase0;           // read base of the previous frame's first tile row
  reg [23:0] t_lo [0:3];
  reg [15:0] hi16 [0:3];
  reg [15:0] tmag_eff;
  reg [15:0] dsh;
  reg        shadow_on;
  reg [8:0]  sfloor;
  reg        use_codes, split_q;
  reg [13:0] gate_q;

  // engines
  reg [79:0] ma, mr;
  reg [39:0] mb;
  reg [79:0] da, dq, dr;
  reg [47:0] db;
  reg [31:0] sv, sres, sbit;
  reg [6:0]  cnt;
  reg [1:0]  eng;              // 0 none, 1 mul, 2 div, 3 sqrt
  reg [5:0]  pc;
  reg [1:0]  dd;
  reg [21:0] n;
  reg [43:0] nn;
  reg [37:0] mean_q;
  reg [67:0] p1;
  reg [31:0] sigma;
  reg [31:0] klo_prod;
  reg [8:0]  cscale;
  reg [14:0] tyx;              // tiles_y * tiles_x
  reg        busy;
  wire [11:0] wm2 = width_m1 - 12'd1;   // W - 2
  wire [11:0] hm2 = height_m1 - 12'd1;  // H - 2

  task start_mul(input [79:0] a, input [39:0] b);
    begin
      ma <= a; mb <= b; mr <= 80'd0; cnt <= 7'd40; eng <= 2'd1;
    end
  endtask
  task start_div(input [79:0] a, input [47:0] b);
    begin
      da <= a; db <= b; dq <= 80'd0; dr <= 80'd0; cnt <= 7'd80; eng <= 2'd2;
    end
  endtask
  task start_sqrt(input [31:0] v);
    begin
      sv <= v; sres <= 32'd0; sbit <= 32'h4000_0000; cnt <= 7'd16; eng <= 2'd3;
    end
  endtask

  wire [79:0] dr_shift = {dr[78:0], da[79]};
  wire [31:0] sum_rb = sres + sbit;

  always @(posedge clk) begin
    clear_sums <= 1'b0;
    if (rst) begin
      have_prev <= 1'b0;
      frame_seen <= 1'b0;
      busy <= 1'b0;
      setup_done <= 1'b0;
      eng <= 2'd0;
      st_valid <= 1'b0;
      rbase0 <= 15'd0;
      wbase0 <= 15'd0;
      clear_sums <= 1'b1;
    end else begin
      if (frame_end) frame_seen <= 1'b1;
      if (setup_go && !busy) begin
        busy <= 1'b1;
        setup_done <= 1'b0;
        pc <= 6'd0;
        dd <= 2'd0;
        // snapshot of the previous frame; the accumulators start over
        for (d = 0; d < 4; d = d + 1) begin
          sums_p[d] <= sum_acc[d];
          sq_p[d] <= sq_acc[d];
        end
        gmax_p <= gmax_acc;
        gmin_p <= gmin_acc;
        have_prev <= frame_seen;
        rbase0 <= wbase0;
        clear_sums <= 1'b1;
        sfloor <= cfg_shadow_floor;
        use_codes <= cfg_split || (cfg_gate != 14'd0);
        split_q <= cfg_split;
        gate_q <= (cfg_gate == 14'd0) ? 14'd12868 : cfg_gate;
      end else if (busy && eng != 2'd0) begin
        case (eng)
          2'd1: begin
            if (mb[0]) mr <= mr + ma;
            ma <= {ma[78:0], 1'b0};
            mb <= {1'b0, mb[39:1]};
          end
          2'd2: begin
            da <= {da[78:0], 1'b0};
            if (dr_shift >= {32'd0, db}) begin
              dr <= dr_shift - {32'd0, db};
              dq <= {dq[78:0], 1'b1};
            end else begin
              dr <= dr_shift;
              dq <= {dq[78:0], 1'b0};
            end
          end
          default: begin
            if (sv >= sum_rb) begin
              sv <= sv - sum_rb;
              sres <= (sres >> 1) + sbit;
            end else begin
              sres <= sres >> 1;
            end
            sbit <= sbit >> 2;
          end
        endcase
        cnt <= cnt - 7'd1;
        if (cnt == 7'd1) eng <= 2'd0;
      end else if (busy) begin
        // the program; each step reads the last engine's result and starts the next
        pc <= pc + 6'd1;
        case (pc)
          6'd0: start_mul({68'd0, wm2}, {28'd0, hm2});                 // n
          6'd1: begin n <= mr[21:0]; start_mul({58'd0, mr[21:0]}, {18'd0, mr[21:0]}); end  // n^2
          6'd2: begin nn <= mr[43:0];
                  start_div({42'd0, sums_p[dd], 4'd0} + {58'd0, n[21:1]}, {26'd0, n}); end // mean
          6'd3: begin mean_q <= dq[37:0]; start_mul({34'd0, sq_p[dd]}, {18'd0, n}); end   // n sumsq
          6'd4: begin p1 <= mr[67:0]; start_mul({46'd0, sums_p[dd]}, {6'd0, sums_p[dd]}); end  // sum^2
          6'd5: start_div({p1 - mr[67:0], 8'd0} , {4'd0, nn});         // 256 var
          6'd6: start_sqrt(dq[31:0]);
          6'd7: begin sigma <= sres; start_mul({48'd0, sres}, {24'd0, cfg_k_lo}); end
          6'd8: begin klo_prod <= mr[31:0]; start_mul({48'd0, sigma}, {24'd0, cfg_k_hi}); end
          6'd9: begin : thr
                  reg [31:0] tlo, thi;
                  // thresholdQ4: mean + ((k sigma + 128) >> 8), 32-bit as the model
                  tlo = {8'd0, mean_q[23:0]} + ((klo_prod + 32'd128) >> 8);
                  thi = {8'd0, mean_q[23:0]} + ((mr[31:0] + 32'd128) >> 8);
                  t_lo[dd] <= tlo[23:0];
                  hi16[dd] <= !have_prev ? 16'hFFFF : (thi[31:20] != 12'd0 ? 16'hFFFF : thi[19:4]);
                  if (dd != 2'd3) begin
                    dd <= dd + 2'd1;
                    pc <= 6'd3;
                    start_div({42'd0, sums_p[dd + 2'd1], 4'd0} + {58'd0, n[21:1]}, {26'd0, n});
                  end
                end
          6'd10: begin
                  // contrast: (range << 16) / (255 * 230)
                  start_div({56'd0, gmax_p - gmin_p, 16'd0}, 48'd58650);
                end
          6'd11: begin
                  if (cfg_contrast_floor[8] || gmax_p == 8'd0 || gmax_p < gmin_p)
                    cscale <= 9'd256;
                  else if (dq > 80'd256)
                    cscale <= (9'd256 < cfg_contrast_floor) ? cfg_contrast_floor : 9'd256;
                  else
                    cscale <= (dq[8:0] < cfg_contrast_floor) ? cfg_contrast_floor : dq[8:0];
                end
          6'd12: start_mul({71'd0, cscale}, {25'd0, cfg_t_mag});
          6'd13: begin
                  tmag_eff <= mr[23:8];
                  start_mul({72'd0, tiles_y_m1 + 8'd1}, {31'd0, tiles_x});
                end
          6'd14: begin
                  tyx <= mr[14:0];
                  dsh <= {gmax_p, 8'd0} - {gmax_p, 4'd0} - {gmax_p, 3'd0} - {gmax_p, 1'd0};  // 230 gmax
                  shadow_on <= have_prev && !cfg_shadow_floor[8] && gmax_p != 8'd0;
                  st_valid <= have_prev;
                  // this frame's tile rows start one slot before the previous frame's
                  wbase0 <= (rbase0 == 15'd0) ? mr[14:0] : rbase0 - {6'd0, tiles_x};
                end
          default: begin
                  busy <= 1'b0;
                  setup_done <= 1'b1;
                end
        endcase
      end else begin
        setup_done <= 1'b0;
      end
    end
  end
  // the write base of the frame's first tile row, taken when the frame starts
  always @(posedge clk) begin
    if (rst) wslot0 <= 8'd0;
    else if (busy && eng == 2'd0 && pc == 6'd14) wslot0 <= (rslot0 == 8'd0) ? tiles_y_m1 + 8'd1 : rslot0 - 8'd1;
  end
  always @(posedge clk) begin
    if (rst) rslot0 <= 8'd0;
    else if (setup_go && !busy) rslot0 <= wslot0;
  end

  // ---------------- per pixel ----------------
  // b0: tile map read (previous frame), slot counters
  reg [14:0] rbase;
  reg [7:0]  rslot;
  reg [7:0]  white;
  localparam NP = 15;  // ticks from p_* to the codes
  localparam SWD = 2 + 24 + 8 + 48 + 16 + 16;
  reg [SWD-1:0] side [0:NP-1];
  integer i;
  always @(posedge clk) begin
    if (ce) begin
      side[0] <= {p_valid, p_first, p_x, p_y, p_gray, p_kirsch, p_theta, p_mag};
      for (i = 1; i < NP; i = i + 1) side[i] <= side[i - 1];
    end
  end
  wire [14:0] rb_row = p_first ? rbase0 :
                       (p_valid && p_x == 12'd0 && p_y[3:0] == 4'd0) ?
                         (({1'b0, rslot} == {1'b0, tiles_y_m1} + 9'd1) ? 15'd0 : rbase + {6'd0, tiles_x}) : rbase;
  always @(posedge clk) begin
    if (ce) begin
      if (p_first) begin
        rbase <= rbase0;
        rslot <= rslot0;
      end else if (p_valid && p_x == 12'd0 && p_y[3:0] == 4'd0) begin
        rbase <= rb_row;
        rslot <= ({1'b0, rslot} == {1'b0, tiles_y_m1} + 9'd1) ? 8'd0 : rslot + 8'd1;
      end
      white <= tmap[rb_row + {7'd0, p_x[11:4]}];
    end
  end
  // b1 .. b9: q = floor(white * 65536 / dsh), 9 quotient bits (white <= gmax, so q < 512)
  reg [24:0] dvr [0:9];
  reg [8:0]  dvq [0:9];
  always @(posedge clk) begin
    if (ce) begin
      dvr[0] <= {1'b0, white, 16'd0};
      dvq[0] <= 9'd0;
    end
  end
  genvar k;
  generate
    for (k = 0; k < 9; k = k + 1) begin : div
      wire [24:0] sub = {9'd0, dsh} << (8 - k);
      always @(posedge clk) begin
        if (ce) begin
          if (dvr[k] >= sub) begin
            dvr[k + 1] <= dvr[k] - sub;
            dvq[k + 1] <= dvq[k] | (9'd1 << (8 - k));
          end else begin
            dvr[k + 1] <= dvr[k];
            dvq[k + 1] <= dvq[k];
          end
        end
      end
    end
  endgenerate
  // b10: clamp; b11: products; b12: low thresholds; b13: compare
  reg [8:0] scale;
  always @(posedge clk) begin
    if (ce) begin
      if (!shadow_on) scale <= 9'd256;
      else begin : clampq
        reg [8:0] q;
        q = dvq[9] > 9'd256 ? 9'd256 : dvq[9];
        scale <= q < sfloor ? sfloor : q;
      end
    end
  end
  reg [32:0] lprod [0:3];
  reg [15:0] lo16 [0:3];
  always @(posedge clk) begin
    if (ce) begin
      for (d = 0; d < 4; d = d + 1) begin
        lprod[d] <= t_lo[d] * scale;
        lo16[d] <= (lprod[d][32:12] > 21'h00FFFF) ? 16'hFFFF : lprod[d][27:12];
      end
    end
  end
  // orientation codes of the pixel, from theta (computed beside the divider)
  wire [SWD-1:0] sl = side[NP-2];
  wire [15:0] th_l = sl[31:16];
  wire [15:0] mg_l = sl[15:0];
  wire [47:0] kk_l = sl[79:32];
  function [1:0] plane_code(input [15:0] t, input [15:0] s, input [13:0] gate, input split);
    reg [15:0] u, wrapped, a, folded, err;
    reg pass, away;
    begin
      u = ($signed(t) > $signed(s)) ? t - s : s - t;
      wrapped = 16'd51472 - u;
      a = u < wrapped ? u : wrapped;
      folded = 16'd25736 - a;
      err = a < folded ? a : folded;
      pass = err <= {2'b0, gate};
      away = (a > 16'd12868) & split;
      plane_code = pass ? (away ? 2'd2 : 2'd1) : 2'd0;
    end
  endfunction
  localparam [15:0] SIDE_N = -16'sd12868, SIDE_NW = -16'sd19302, SIDE_W = 16'sd25736, SIDE_SW = 16'sd19302;
  always @(posedge clk) begin
    if (ce) begin : cmp
      reg gate_m;
      reg [1:0] b [0:3];
      reg [1:0] c [0:3];
      gate_m = $signed(mg_l) > $signed(tmag_eff);
      c[0] = plane_code(th_l, SIDE_N, gate_q, split_q);
      c[1] = plane_code(th_l, SIDE_NW, gate_q, split_q);
      c[2] = plane_code(th_l, SIDE_W, gate_q, split_q);
      c[3] = plane_code(th_l, SIDE_SW, gate_q, split_q);
      for (d = 0; d < 4; d = d + 1) begin
        b[d] = {1'b0, ({4'd0, kk_l[12*d +: 12]} > hi16[d]) | (({4'd0, kk_l[12*d +: 12]} > lo16[d]) & gate_m)};
        if (!st_valid) b[d] = 2'd0;
        else if (use_codes && b[d][0]) b[d] = c[d];
      end
      o_codes <= {b[3], b[2], b[1], b[0]};
    end
  end
  wire [SWD-1:0] so = side[NP-1];
  assign {o_valid, o_first, o_x, o_y, o_gray, o_kirsch, o_theta, o_mag} = so;
endmodule
