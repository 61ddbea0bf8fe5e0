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
//  * per pixel (frame N+1): the tile's shadow scale (a 256-entry table over the tile white,
//    built at the end of the setup by an exact recurrence for floor(65536 w / (230 gmax))), the tile's low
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
  input  wire [7:0]  cfg_cap,      // threshold_cap_q8, 0 .. 128 (0 = off)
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
  reg [7:0]  wslot0, rslot0;  // their slots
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


  // Kirsch sums. The sums of squares are kept as two 23-bit halves with the carry of the low
  // half registered (one short adder per clock); the snapshot adds the pending carry.
  reg [33:0] sum_acc [0:3];
  reg [22:0] sq_lo [0:3];
  reg [22:0] sq_hi [0:3];
  reg [3:0]  sq_c;
  reg        kv1, kv2;
  reg [47:0] kr1, kr2;
  reg [23:0] ksq [0:3];
  reg        clear_sums;
  integer d;
  always @(posedge clk) begin
    if (ce) begin
      kv1 <= k_valid;
      kr1 <= k_resp;
      for (d = 0; d < 4; d = d + 1) ksq[d] <= kr1[12*d +: 12] * kr1[12*d +: 12];
      kv2 <= kv1;
      kr2 <= kr1;
    end
    if (clear_sums) begin
      for (d = 0; d < 4; d = d + 1) begin
        sum_acc[d] <= 34'd0;
        sq_lo[d] <= 23'd0;
        sq_hi[d] <= 23'd0;
      end
      sq_c <= 4'd0;
    end else if (ce) begin
      for (d = 0; d < 4; d = d + 1) begin : acc_d
        reg [23:0] lo;
        lo = {1'b0, sq_lo[d]} + (kv2 ? {1'b0, ksq[d][22:0]} : 24'd0);
        if (kv2) sum_acc[d] <= sum_acc[d] + {22'd0, kr2[12*d +: 12]};
        sq_lo[d] <= lo[22:0];
        sq_hi[d] <= sq_hi[d] + {22'd0, sq_c[d]} + (kv2 ? {22'd0, ksq[d][23]} : 23'd0);
        sq_c[d] <= lo[23];
      end
    end
  end

  // ---------------- setup engine ----------------
  // One 80-bit adder done in four 20-bit slices (a rotating register pair and a carry), used by a
  // shift-add multiplier, a restoring divider and the program below; a 32-bit square root.
  reg        have_prev, frame_seen, st_valid;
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

  reg [79:0] ea, eb, er;       // ALU operands (rotating) and result
  reg        esub, ec;         // subtract; carry (after a subtract: 1 = no borrow)
  reg [1:0]  eslice;
  reg [39:0] edv;              // divider: dividend bits still to shift in (MSB first)
  reg [31:0] eq;               // divider: quotient
  reg [39:0] emb;              // multiplier: multiplier bits (LSB first)
  reg [6:0]  ecnt;             // iterations left
  reg [31:0] sv, sres, sbit, ssum;
  localparam E_IDLE = 3'd0, E_ALU = 3'd1, E_MUL = 3'd2, E_DIV = 3'd3, E_SQRT = 3'd4, E_SQRT2 = 3'd5, E_TAB = 3'd6;
  reg [2:0]  est;              // engine state
  reg [2:0]  ekind;            // what the ALU pass belongs to: E_IDLE (a plain add/sub), E_MUL, E_DIV
  reg [5:0]  pc;
  reg [1:0]  dd;
  reg        busy;
  reg [21:0] n;
  reg [43:0] nn;
  reg [31:0] mean_q, sigma, klo_prod, tsum, thr_sum;
  reg [67:0] p1;
  reg [8:0]  cscale;
  reg [16:0] tq0, tdmr, tr0, tr, tq;  // the scale table's recurrence
  reg        tc;
  reg [8:0]  tw;
  reg [14:0] cap_q4;           // the threshold cap, Q4
  reg        cap_on;
  wire [7:0]  grange = gmax_p - gmin_p;
  wire [23:0] tlo_raw = mean_q[23:0] + klo_prod[31:8];
  wire [15:0] thi16 = thr_sum[31:20] != 12'd0 ? 16'hFFFF : thr_sum[19:4];
  wire [11:0] wm2 = width_m1 - 12'd1;   // W - 2
  wire [11:0] hm2 = height_m1 - 12'd1;  // H - 2
  wire [20:0] slice = {1'b0, ea[19:0]} + {1'b0, esub ? ~eb[19:0] : eb[19:0]} + {20'd0, ec};

  task alu(input [79:0] a, input [79:0] b, input sub, input [2:0] kind);
    begin
      ea <= a; eb <= b; esub <= sub; ec <= sub; eslice <= 2'd0; ekind <= kind; est <= E_ALU;
    end
  endtask
  task mul(input [79:0] a, input [39:0] b, input [6:0] bits);  // ea = a * b
    begin
      ea <= 80'd0; eb <= a; emb <= b; ecnt <= bits; est <= E_MUL;
    end
  endtask
  task div(input [79:0] r0, input [39:0] dvd, input [79:0] dvs, input [6:0] bits);
    // eq = ({r0, dvd's first `bits` bits}) / dvs: dvd left-aligned, r0 < dvs
    begin
      ea <= r0; eb <= dvs; edv <= dvd; eq <= 32'd0; ecnt <= bits; est <= E_DIV;
    end
  endtask

  always @(posedge clk) begin
    clear_sums <= 1'b0;
    if (rst) begin
      have_prev <= 1'b0;
      frame_seen <= 1'b0;
      busy <= 1'b0;
      setup_done <= 1'b0;
      est <= E_IDLE;
      st_valid <= 1'b0;
      rbase0 <= 15'd0;
      wbase0 <= 15'd0;
      rslot0 <= 8'd0;
      wslot0 <= 8'd0;
      clear_sums <= 1'b1;
    end else begin
      if (frame_end) frame_seen <= 1'b1;
      setup_done <= 1'b0;
      if (setup_go && !busy) begin
        busy <= 1'b1;
        pc <= 6'd0;
        dd <= 2'd0;
        // snapshot of the previous frame; the accumulators start over
        for (d = 0; d < 4; d = d + 1) begin
          sums_p[d] <= sum_acc[d];
          sq_p[d] <= {sq_hi[d] + {22'd0, sq_c[d]}, sq_lo[d]};
        end
        gmax_p <= gmax_acc;
        gmin_p <= gmin_acc;
        have_prev <= frame_seen;
        rbase0 <= wbase0;
        rslot0 <= wslot0;
        clear_sums <= 1'b1;
        sfloor <= cfg_shadow_floor;
        use_codes <= cfg_split || (cfg_gate != 14'd0);
        split_q <= cfg_split;
        gate_q <= (cfg_gate == 14'd0) ? 14'd12868 : cfg_gate;
      end else if (busy && est != E_IDLE) begin
        case (est)
          E_ALU: begin
            ea <= {ea[19:0], ea[79:20]};
            eb <= {eb[19:0], eb[79:20]};
            er <= {slice[19:0], er[79:20]};
            ec <= slice[20];
            eslice <= eslice + 2'd1;
            if (eslice == 2'd3) begin
              case (ekind)
                E_MUL: begin
                  ea <= {slice[19:0], er[79:20]};   // the sum becomes the accumulator
                  eb <= {eb[18:0], eb[79:20], 1'b0};  // multiplicand rotated back, times 2
                  est <= (ecnt == 7'd1) ? E_IDLE : E_MUL;
                  ecnt <= ecnt - 7'd1;
                end
                E_DIV: begin
                  if (slice[20]) ea <= {slice[19:0], er[79:20]};  // no borrow: keep the difference
                  else ea <= {ea[19:0], ea[79:20]};
                  eq <= {eq[30:0], slice[20]};
                  est <= (ecnt == 7'd1) ? E_IDLE : E_DIV;
                  ecnt <= ecnt - 7'd1;
                end
                default: est <= E_IDLE;
              endcase
            end
          end
          E_MUL: begin
            emb <= {1'b0, emb[39:1]};
            if (emb[0]) begin
              ea <= ea; esub <= 1'b0; ec <= 1'b0; eslice <= 2'd0; ekind <= E_MUL; est <= E_ALU;
            end else begin
              eb <= {eb[78:0], 1'b0};
              ecnt <= ecnt - 7'd1;
              if (ecnt == 7'd1) est <= E_IDLE;
            end
          end
          E_DIV: begin
            // shift the next dividend bit in, then a trial subtraction
            ea <= {ea[78:0], edv[39]};
            edv <= {edv[38:0], 1'b0};
            esub <= 1'b1; ec <= 1'b1; eslice <= 2'd0; ekind <= E_DIV; est <= E_ALU;
          end
          E_TAB: begin
            // cycle w: r(w+1) and the carry of step w; q(w) from the carry of step w - 1
            begin : tab
              reg [17:0] dmr;
              dmr = {1'b0, tr} - {1'b0, tdmr};                                // r + R0 - dsh
              tr <= dmr[17] ? tr + tr0 : dmr[16:0];
              tc <= !dmr[17];
            end
            if (tw != 9'd0) tq <= tq + tq0 + {16'd0, tc};
            tw <= tw + 9'd1;
            if (tw == 9'd256) est <= E_IDLE;
          end
          E_SQRT: begin
            ssum <= sres + sbit;
            est <= E_SQRT2;
          end
          default: begin  // E_SQRT2
            if (sv >= ssum) begin
              sv <= sv - ssum;
              sres <= (sres >> 1) + sbit;
            end else begin
              sres <= sres >> 1;
            end
            sbit <= sbit >> 2;
            est <= (sbit == 32'd1) ? E_IDLE : E_SQRT;
          end
        endcase
      end else if (busy) begin
        // the program; each step reads the last operation's result and starts the next
        pc <= pc + 6'd1;
        case (pc)
          6'd0: mul({68'd0, wm2}, {28'd0, hm2}, 7'd12);                       // n = (W-2)(H-2)
          6'd1: begin n <= ea[21:0]; mul({58'd0, ea[21:0]}, {18'd0, ea[21:0]}, 7'd22); end  // n^2
          // the threshold cap: (15 range << 4) cap_q8 >> 8, at most 30600 (15 bits)
          6'd2: begin nn <= ea[43:0]; mul({64'd0, grange, 8'd0} - {68'd0, grange, 4'd0}, {32'd0, cfg_cap}, 7'd8); end
          6'd3: begin cap_q4 <= ea[22:8]; cap_on <= cfg_cap != 8'd0 && gmax_p > gmin_p; end
          // per direction dd: mean = (16 sum + n/2) / n
          6'd4: alu({42'd0, sums_p[dd], 4'd0}, {59'd0, n[21:1]}, 1'b0, E_IDLE);
          6'd5: div(80'd0, er[39:0], {58'd0, n}, 7'd40);
          6'd6: begin mean_q <= eq; mul({34'd0, sq_p[dd]}, {18'd0, n}, 7'd22); end   // n sumsq
          6'd7: begin p1 <= ea[67:0]; mul({46'd0, sums_p[dd]}, {6'd0, sums_p[dd]}, 7'd34); end  // sum^2
          6'd8: alu({12'd0, p1}, ea, 1'b1, E_IDLE);                            // n sumsq - sum^2
          // 256 var = (num << 8) / n^2 < 2^32: the top 44 bits of num << 8 are below n^2
          6'd9: div({36'd0, er[67:24]}, {er[23:0], 8'd0, 8'd0}, {36'd0, nn}, 7'd32);
          6'd10: begin sv <= eq; sres <= 32'd0; sbit <= 32'h4000_0000; est <= E_SQRT; end
          6'd11: begin sigma <= sres; mul({48'd0, sres}, {24'd0, cfg_k_lo}, 7'd16); end
          6'd12: begin klo_prod <= ea[31:0] + 32'd128; mul({48'd0, sigma}, {24'd0, cfg_k_hi}, 7'd16); end
          6'd13: begin
                   tsum <= ea[31:0] + 32'd128;                                // k_hi sigma + 128
                   t_lo[dd] <= (cap_on && tlo_raw > {9'd0, cap_q4}) ? {9'd0, cap_q4} : tlo_raw;  // thresholdQ4 (k_lo), capped
                 end
          6'd14: thr_sum <= mean_q + {8'd0, tsum[31:8]};                       // thresholdQ4 (k_hi)
          6'd15: begin
                   // min(t_hi, 2 cap) >> 4 = min(t_hi >> 4, cap >> 3)
                   hi16[dd] <= !have_prev ? 16'hFFFF : (cap_on && thi16 > {4'd0, cap_q4[14:3]}) ? {4'd0, cap_q4[14:3]} : thi16;
                   if (dd != 2'd3) begin
                     dd <= dd + 2'd1;
                     pc <= 6'd4;
                   end
                 end
          // contrast: (range << 16) / (255 * 230), clamped to [floor, 256]
          6'd16: div(80'd0, {gmax_p - gmin_p, 16'd0, 16'd0}, 80'd58650, 7'd24);
          6'd17: begin
                   if (cfg_contrast_floor[8] || gmax_p == 8'd0 || gmax_p < gmin_p) cscale <= 9'd256;
                   else if (eq[31:9] != 23'd0 || (eq[8] && eq[7:0] != 8'd0)) cscale <= 9'd256;  // eq > 256
                   else cscale <= (eq[8:0] < cfg_contrast_floor) ? cfg_contrast_floor : eq[8:0];
                 end
          6'd18: mul({71'd0, cscale}, {25'd0, cfg_t_mag}, 7'd15);
          6'd19: begin
                   tmag_eff <= ea[23:8];
                   mul({72'd0, tiles_y_m1 + 8'd1}, {31'd0, tiles_x}, 7'd9);
                 end
          6'd20: begin
                   dsh <= {gmax_p, 8'd0} - {gmax_p, 4'd0};                      // 240 gmax, then - 10 gmax
                   tsum <= {21'd0, gmax_p, 3'd0} + {23'd0, gmax_p, 1'd0};
                   shadow_on <= have_prev && !cfg_shadow_floor[8] && gmax_p != 8'd0;
                   st_valid <= have_prev;
                   // this frame's tile rows start one slot before the previous frame's
                   wbase0 <= (rbase0 == 15'd0) ? ea[14:0] : rbase0 - {6'd0, tiles_x};
                   wslot0 <= (rslot0 == 8'd0) ? tiles_y_m1 + 8'd1 : rslot0 - 8'd1;
                 end
          6'd21: dsh <= dsh - tsum[15:0];                                        // 230 gmax
          // The shadow scale of every tile white w: q(w) = floor(65536 w / dsh), built as
          // q(w + 1) = q(w) + Q0 + [r(w) + R0 >= dsh] with 65536 = Q0 dsh + R0, then clamped.
          6'd22: div(80'd0, {17'h10000, 23'd0}, {64'd0, dsh}, 7'd17);
          6'd23: begin
                   tq0 <= eq[16:0];
                   tdmr <= {1'b0, dsh} - ea[16:0];                                // dsh - R0
                   tr0 <= ea[16:0];
                   tr <= 17'd0; tq <= 17'd0; tc <= 1'b0; tw <= 9'd0;
                   est <= E_TAB;
                 end
          default: begin
                   busy <= 1'b0;
                   setup_done <= 1'b1;
                 end
        endcase
      end
    end
  end

  // The table: entry w is written on cycle w + 1 of the recurrence, when tq holds q(w).
  reg [8:0] stab [0:255];
  wire       tab_we = busy && est == E_TAB && tw != 9'd0;
  wire [8:0] tab_w9 = tw - 9'd1;
  wire [7:0] tab_w = tab_w9[7:0];
  wire       tq_big = tq[16:9] != 8'd0 || (tq[8] && tq[7:0] != 8'd0);  // q > 256
  wire [8:0] tq_cl = tq_big ? 9'd256 : tq[8:0];
  always @(posedge clk) begin
    if (tab_we) stab[tab_w] <= (tq_cl < sfloor) ? sfloor : tq_cl;
  end

  // ---------------- per pixel ----------------
  // b0: tile map read (previous frame), slot counters
  reg [14:0] rbase, rbase_next;
  reg [7:0]  rslot;
  reg [7:0]  white;
  reg [8:0]  tiles_y_q;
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
  wire row_step = p_valid && p_x == 12'd0 && p_y[3:0] == 4'd0;
  wire slot_wrap = {1'b0, rslot} == tiles_y_q;
  wire [14:0] rb_row = p_first ? rbase0 : (row_step ? (slot_wrap ? 15'd0 : rbase_next) : rbase);
  always @(posedge clk) begin
    tiles_y_q <= {1'b0, tiles_y_m1} + 9'd1;
    if (ce) begin
      if (p_first) begin
        rbase <= rbase0;
        rslot <= rslot0;
      end else if (row_step) begin
        rbase <= rb_row;
        rslot <= slot_wrap ? 8'd0 : rslot + 8'd1;
      end
      white <= tmap[rb_row + {7'd0, p_x[11:4]}];
    end
    rbase_next <= rbase + {6'd0, tiles_x};
  end
  // b1: the tile's shadow scale from the table (clamped to [floor, 256] when it was built);
  // b2 .. b11: delayed to the products' tick
  reg [8:0] sc_d [1:11];
  always @(posedge clk) begin
    if (ce) begin
      sc_d[1] <= stab[white];
      for (i = 2; i < 12; i = i + 1) sc_d[i] <= sc_d[i - 1];
    end
  end
  wire [8:0] scale = shadow_on ? sc_d[11] : 9'd256;
  genvar k;
  reg [32:0] lprod [0:3];
  reg [15:0] lo16 [0:3];
  always @(posedge clk) begin
    if (ce) begin
      for (d = 0; d < 4; d = d + 1) begin
        lprod[d] <= t_lo[d] * scale;
        lo16[d] <= (lprod[d][32:28] != 5'd0) ? 16'hFFFF : lprod[d][27:12];
      end
    end
  end
  // The plane codes from theta (OrientationCodes' rule), six ticks beside the divider:
  // u = |t - s|, a = min(u, 2 pi - u), err = min(a, pi - a), pass = err <= gate, away = a > pi/2.
  localparam [15:0] SIDE_N = -16'sd12868, SIDE_NW = -16'sd19302, SIDE_W = 16'sd25736, SIDE_SW = 16'sd19302;
  wire [15:0] side_of [0:3];
  assign side_of[0] = SIDE_N;
  assign side_of[1] = SIDE_NW;
  assign side_of[2] = SIDE_W;
  assign side_of[3] = SIDE_SW;
  reg [15:0] pu [0:3], pa [0:3], pe [0:3];
  reg [3:0]  paway;
  reg [1:0]  pcode [0:3];
  generate
    for (k = 0; k < 4; k = k + 1) begin : codes
      wire signed [16:0] d1 = $signed({p_theta[15], p_theta}) - $signed({side_of[k][15], side_of[k]});
      wire signed [16:0] d2 = $signed({side_of[k][15], side_of[k]}) - $signed({p_theta[15], p_theta});
      always @(posedge clk) begin
        if (ce) begin
          // tick 0 (beside b0): u = |t - s| (0 .. 2 pi)
          pu[k] <= d1[16] ? d2[15:0] : d1[15:0];
          // tick 1: a = min(u, 2 pi - u)  (u < 2 pi - u <=> u < pi)
          pa[k] <= (pu[k] < 16'd25736) ? pu[k] : 16'd51472 - pu[k];
          // tick 2: err = min(a, pi - a)  (a < pi - a <=> a < pi / 2), away = a > pi / 2
          pe[k] <= (pa[k] < 16'd12868) ? pa[k] : 16'd25736 - pa[k];
          paway[k] <= pa[k] > 16'd12868;
          // tick 3: the code
          pcode[k] <= (pe[k] <= {2'b0, gate_q}) ? ((paway[k] & split_q) ? 2'd2 : 2'd1) : 2'd0;
        end
      end
    end
  endgenerate
  // the codes are registered at tick 3; the compare reads tick 13: ten more
  reg [7:0] code_d [0:9];
  always @(posedge clk) begin
    if (ce) begin
      code_d[0] <= {pcode[3], pcode[2], pcode[1], pcode[0]};
      for (i = 1; i < 10; i = i + 1) code_d[i] <= code_d[i - 1];
    end
  end
  wire [SWD-1:0] sl = side[NP-2];
  wire [15:0] mg_l = sl[15:0];
  wire [47:0] kk_l = sl[79:32];
  wire [7:0]  cc_l = code_d[9];
  always @(posedge clk) begin
    if (ce) begin : cmp
      reg gate_m;
      reg [1:0] b;
      reg [7:0] o;
      gate_m = $signed(mg_l) > $signed(tmag_eff);
      for (d = 0; d < 4; d = d + 1) begin
        b = {1'b0, ({4'd0, kk_l[12*d +: 12]} > hi16[d]) | (({4'd0, kk_l[12*d +: 12]} > lo16[d]) & gate_m)};
        if (!st_valid) b = 2'd0;
        else if (use_codes && b[0]) b = cc_l[2*d +: 2];
        o[2*d +: 2] = b;
      end
      o_codes <= o;
    end
  end
  wire [SWD-1:0] so = side[NP-1];
  assign {o_valid, o_first, o_x, o_y, o_gray, o_kirsch, o_theta, o_mag} = so;
endmodule
