// Stage 5 `segmenter` of one binary plane: single-pass 4-connected connected components with a
// merger table and the eight feature registers per blob, exactly as src/segmenter.cpp (the run
// form, Segmenter::labelRowByRuns, and the end-of-row walk over the open labels in creation
// order). The blobs come out in the model's order (by the row of their last pixel, then by their
// first pixel), already filtered by min_pixels and the segment capacity.
//
// Two parts, decoupled by a FIFO of runs:
//   run encoder  one pixel per clock (px_valid / px_ready): turns the raster into runs of one
//                nonzero value {begin, end, value, theta at begin, theta at end - 1}, an end-of-row
//                mark on the row's last entry and an end-of-frame mark on the frame's last one.
//   labeller     a sequential machine over the runs of a row against the runs of the row above
//                (the model's merge join), the union-find parents, the creation order of labels
//                and the feature memory (one read, one write port: a block RAM), then the walk of
//                the open labels that frees merged aliases and emits the blobs that have no pixel
//                in the row just done. Its clocks per row grow with the runs and the open labels
//                of the row (about 3 per run, 1-3 per open label, 1 per step of a merge chain);
//                px_ready goes low only when the run FIFO is full (back-pressure, never a loss).
//
// Label capacity: LABELS labels open at once. A row holds at most ceil(W/2) runs, so at most
// 2 * ceil(W/2) labels are open while a row is labelled (the roots of the row above, and one new
// label per run of this row); with LABELS >= 2 * ceil(W/2) no run ever lacks a label, which is
// the case of the model's default capacity (2048) at every width up to 2048. The module requires
// it (the width is checked against LABELS at the frame start: `cfg_error`).
//
// Feature vector (FEAT bits): point i (0 min_x, 1 max_x, 2 min_y, 3 max_y, 4 min_sum, 5 max_sum,
// 6 min_diff, 7 max_diff) in bits [40 i +: 40] as {theta[15:0], y[11:0], x[11:0]}, the pixel count
// in bits [320 +: 24].
module segmenter #(
  parameter LB = 11,          // label address bits: LABELS = 2^LB
  parameter RB = 10,          // run buffer address bits (runs of one row: ceil(W/2) <= 2^RB)
  parameter FB = 10,          // run FIFO address bits
  // the points whose theta the feature memory keeps (bit i: point i); the others' theta reads 0
  // on blob_features. The list writer reads only max_x's (point 1): the top keeps 8'h02, which
  // takes 112 of the 344 bits out of the memory.
  parameter [7:0] THETAS = 8'hFF
) (
  input  wire         clk,
  input  wire         rst,
  // frame start (one clock, before the frame's first pixel): the frame's size and options
  input  wire         frame_start,
  input  wire [11:0]  cfg_width_m1,
  input  wire [11:0]  cfg_height_m1,
  input  wire [30:0]  cfg_min_pixels,    // MIN_PIXELS, 0 .. 2^31 - 1
  input  wire [15:0]  cfg_segment_capacity,
  // pixels in raster order: value 0 background, 1..3 foreground; theta Q13
  input  wire         px_valid,
  output wire         px_ready,
  input  wire [1:0]   px_value,
  input  wire [15:0]  px_theta,
  // blobs out
  output reg          blob_valid,
  input  wire         blob_ready,
  output reg  [343:0] blob_features,
  // end of a frame's list (one clock, after its last blob has been taken)
  output reg          frame_done,
  output reg  [15:0]  segment_count,     // blobs emitted for the frame (valid at frame_done)
  output reg  [21:0]  segment_overflow,  // blobs past the capacity (valid at frame_done; saturates
                                         // at 2^22 - 1 as the stream's counters, above W x H / 2)
  output reg          cfg_error,         // the frame's width needs more labels than LABELS
  output wire         busy,              // the labeller still works on a frame
  output wire         wait_start,        // the run encoder waits for a frame_start
  // the frame's peaks (verification, valid at frame_done): open labels, runs in the FIFO
  output reg  [LB:0]  peak_open,
  output reg  [FB:0]  peak_fifo
);
  localparam LABELS = 1 << LB;
  localparam RUNS = 1 << RB;
  localparam FIFO = 1 << FB;
  localparam FEAT = 344;
  // where point i starts in a stored feature vector: 24 bits of (y, x) a point, 16 more for a
  // theta THETAS keeps; the pixel count at feat_off(8)
  function integer feat_off;
    input integer i;
    integer j;
    begin
      feat_off = 0;
      for (j = 0; j < i; j = j + 1) feat_off = feat_off + 24 + (THETAS[j] ? 16 : 0);
    end
  endfunction
  localparam FEATM = feat_off(8) + 24;

  // ------------------------------------------------------------------ feature functions
  function automatic better;
    input [2:0] kind;
    input [11:0] ax, ay, bx, by;
    reg [12:0] as_, bs_;
    reg signed [12:0] ad, bd;
    begin
      as_ = {1'b0, ax} + {1'b0, ay};
      bs_ = {1'b0, bx} + {1'b0, by};
      ad = $signed({1'b0, ax}) - $signed({1'b0, ay});
      bd = $signed({1'b0, bx}) - $signed({1'b0, by});
      case (kind)
        3'd0: better = ax < bx || (ax == bx && ay < by);
        3'd1: better = ax > bx || (ax == bx && ay < by);
        3'd2: better = ay < by || (ay == by && ax < bx);
        3'd3: better = ay > by || (ay == by && ax < bx);
        3'd4: better = as_ < bs_ || (as_ == bs_ && ay < by);
        3'd5: better = as_ > bs_ || (as_ == bs_ && ay < by);
        3'd6: better = ad < bd || (ad == bd && ay < by);
        default: better = ad > bd || (ad == bd && ay < by);
      endcase
    end
  endfunction

  function automatic [FEAT-1:0] feat_init;
    input [11:0] x, y;
    input [15:0] t;
    integer i;
    begin
      for (i = 0; i < 8; i = i + 1) feat_init[40 * i +: 40] = {t, y, x};
      feat_init[320 +: 24] = 24'd1;
    end
  endfunction

  // add pixel (x, y, t) and `extra` more to the count
  function automatic [FEAT-1:0] feat_add;
    input [FEAT-1:0] f;
    input [11:0] x, y;
    input [15:0] t;
    input [23:0] extra;
    integer i;
    begin
      feat_add = f;
      for (i = 0; i < 8; i = i + 1)
        if (better(i[2:0], x, y, f[40 * i +: 12], f[40 * i + 12 +: 12])) feat_add[40 * i +: 40] = {t, y, x};
      feat_add[320 +: 24] = f[320 +: 24] + 24'd1 + extra;
    end
  endfunction

  function automatic [FEAT-1:0] feat_merge;
    input [FEAT-1:0] a, b;
    integer i;
    begin
      feat_merge = a;
      for (i = 0; i < 8; i = i + 1)
        if (better(i[2:0], b[40 * i +: 12], b[40 * i + 12 +: 12], a[40 * i +: 12], a[40 * i + 12 +: 12]))
          feat_merge[40 * i +: 40] = b[40 * i +: 40];
      feat_merge[320 +: 24] = a[320 +: 24] + b[320 +: 24];
    end
  endfunction

  // ------------------------------------------------------------------ run encoder
  // FIFO entry: {kind[1:0], eor, eof, begin[11:0], end[11:0], value[1:0], tb[15:0], te[15:0]}
  // kind 0: a run; 1: an end-of-row mark alone; 2: the frame's options (tb = min_pixels,
  // te = segment capacity, begin = width - 1, end[7:0] = min_pixels[23:16]).
  localparam EW = 62;
  reg [EW-1:0] fifo_mem [0:FIFO-1];
  reg [FB:0]   fifo_count;
  reg [FB-1:0] fifo_wp, fifo_rp;
  reg          push;
  reg [EW-1:0] push_data;
  wire         pop;
  wire [EW-1:0] fifo_head = fifo_mem[fifo_rp];
  wire         fifo_empty = fifo_count == 0;

  reg [11:0] e_wm1, e_hm1, e_x, e_y;
  reg        e_active;      // inside a frame: pixels are taken
  reg        e_cfg_pend;    // the options entry is still to be pushed
  reg [23:0] e_minpix;         // saturated: a count is at most 2048 x 2048 < 2^24 - 1
  reg [15:0] e_cap;
  reg        e_open;
  reg [11:0] e_b;
  reg [1:0]  e_v;
  reg [15:0] e_tb, e_tl;
  reg        e_pend;        // a second run closed at a row end, pushed the clock after
  reg [EW-1:0] e_pend_data;

  assign wait_start = !e_active && !e_cfg_pend;
  assign px_ready = e_active && !e_cfg_pend && !e_pend && (fifo_count <= FIFO - 2);
  wire take = px_valid && px_ready;

  always @(*) begin
    push = 1'b0;
    push_data = {EW{1'b0}};
    if (e_cfg_pend && fifo_count < FIFO) begin
      push = 1'b1;
      push_data = {2'd2, 1'b0, 1'b0, e_wm1, 4'd0, e_minpix[23:16], 2'd0, e_minpix[15:0], e_cap};
    end else if (e_pend) begin
      push = 1'b1;
      push_data = e_pend_data;
    end else if (take) begin
      // a run closes on a change of value, or at the row's end
      if (e_open && px_value != e_v) begin
        push = 1'b1;
        push_data = {2'd0, (e_x == e_wm1) && px_value == 2'd0, (e_x == e_wm1) && (e_y == e_hm1) && px_value == 2'd0,
                     e_b, e_x, e_v, e_tb, e_tl};
      end else if (e_x == e_wm1) begin
        push = 1'b1;
        if (e_open) push_data = {2'd0, 1'b1, e_y == e_hm1, e_b, e_x + 12'd1, e_v, e_tb, px_theta};
        else if (px_value != 2'd0) push_data = {2'd0, 1'b1, e_y == e_hm1, e_x, e_x + 12'd1, px_value, px_theta, px_theta};
        else push_data = {2'd1, 1'b1, e_y == e_hm1, 12'd0, 12'd0, 2'd0, 16'd0, 16'd0};
      end
    end
  end

  always @(posedge clk) begin
    if (rst) begin
      e_active <= 1'b0;
      e_cfg_pend <= 1'b0;
      e_pend <= 1'b0;
      e_open <= 1'b0;
    end else begin
      if (frame_start) begin
        e_wm1 <= cfg_width_m1;
        e_hm1 <= cfg_height_m1;
        e_minpix <= cfg_min_pixels > 31'hFFFFFF ? 24'hFFFFFF : cfg_min_pixels[23:0];
        e_cap <= cfg_segment_capacity;
        e_x <= 12'd0;
        e_y <= 12'd0;
        e_open <= 1'b0;
        e_active <= 1'b1;
        e_cfg_pend <= 1'b1;
      end else begin
        if (e_cfg_pend && push) e_cfg_pend <= 1'b0;
        if (e_pend) e_pend <= 1'b0;
        if (take) begin
          if (e_open && px_value != e_v) begin
            // the old run closed; a new one may start here
            if (px_value != 2'd0) begin
              e_b <= e_x;
              e_v <= px_value;
              e_tb <= px_theta;
              e_tl <= px_theta;
              if (e_x == e_wm1) begin
                e_pend <= 1'b1;
                e_pend_data <= {2'd0, 1'b1, e_y == e_hm1, e_x, e_x + 12'd1, px_value, px_theta, px_theta};
                e_open <= 1'b0;
              end
            end else begin
              e_open <= 1'b0;
            end
          end else if (px_value != 2'd0) begin
            if (!e_open) begin
              e_b <= e_x;
              e_v <= px_value;
              e_tb <= px_theta;
            end
            e_tl <= px_theta;
            e_open <= e_x != e_wm1;
          end
          if (e_x == e_wm1) begin
            e_x <= 12'd0;
            e_y <= e_y + 12'd1;
            if (e_y == e_hm1) e_active <= 1'b0;
          end else begin
            e_x <= e_x + 12'd1;
          end
        end
      end
    end
  end

  always @(posedge clk) begin
    if (rst) begin
      fifo_count <= 0;
      fifo_wp <= 0;
      fifo_rp <= 0;
    end else begin
      if (push) begin
        fifo_mem[fifo_wp] <= push_data;
        fifo_wp <= fifo_wp + 1'b1;
      end
      if (pop) fifo_rp <= fifo_rp + 1'b1;
      fifo_count <= fifo_count + (push ? 1'b1 : 1'b0) - (pop ? 1'b1 : 1'b0);
    end
  end

  // ------------------------------------------------------------------ labeller memories
  reg [LB-1:0] parent [0:LABELS-1];
  reg [23:0]   order  [0:LABELS-1];
  reg          seen   [0:LABELS-1];
  reg [FEATM-1:0] feat [0:LABELS-1];
  reg [LB-1:0] free_stack [0:LABELS-1];
  reg [LB:0]   free_sp;       // labels on the stack
  reg [LB:0]   fresh;         // labels never handed out: fresh .. LABELS-1
  reg [LB-1:0] open_q [0:LABELS-1];
  reg [LB-1:0] open_head, open_tail;
  reg [LB:0]   open_count;
  // runs of the row above (bank rb) and of this row (bank !rb)
  reg [11:0]   run_b [0:2*RUNS-1];
  reg [11:0]   run_e [0:2*RUNS-1];
  reg [1:0]    run_v [0:2*RUNS-1];
  reg [LB-1:0] run_l [0:2*RUNS-1];

  // feature memory: synchronous read, FEATM bits a label (the thetas THETAS leaves out are not
  // stored and read 0)
  reg [LB-1:0]   feat_raddr;
  wire [FEAT-1:0] feat_q;
  reg            feat_we;
  reg [LB-1:0]   feat_waddr;
  reg [FEAT-1:0] feat_wdata;
  reg [FEATM-1:0] feat_mq;
  wire [FEATM-1:0] feat_mw;
  always @(posedge clk) begin
    feat_mq <= feat[feat_raddr];
    if (feat_we) feat[feat_waddr] <= feat_mw;
  end
  genvar gp;
  generate
    for (gp = 0; gp < 8; gp = gp + 1) begin : g_pack
      assign feat_mw[feat_off(gp) +: 24] = feat_wdata[40 * gp +: 24];
      assign feat_q[40 * gp +: 24] = feat_mq[feat_off(gp) +: 24];
      if (THETAS[gp]) begin : g_theta
        assign feat_mw[feat_off(gp) + 24 +: 16] = feat_wdata[40 * gp + 24 +: 16];
        assign feat_q[40 * gp + 24 +: 16] = feat_mq[feat_off(gp) + 24 +: 16];
      end else begin : g_zero
        assign feat_q[40 * gp + 24 +: 16] = 16'd0;
      end
    end
  endgenerate
  assign feat_mw[feat_off(8) +: 24] = feat_wdata[320 +: 24];
  assign feat_q[320 +: 24] = feat_mq[feat_off(8) +: 24];

  // ------------------------------------------------------------------ labeller
  localparam L_IDLE = 4'd0, L_FETCH = 4'd1, L_SKIP = 4'd2, L_SCAN = 4'd3, L_FIND = 4'd4, L_FEAT = 4'd5,
             L_CLOSE = 4'd6, L_ROWEND = 4'd7, L_REWRITE = 4'd8, L_WALK = 4'd9, L_EMIT = 4'd10,
             L_EMIT_OUT = 4'd11, L_FINAL = 4'd12, L_DONE = 4'd13, L_FEAT_WAIT = 4'd14;
  reg [3:0]  st;
  reg        final_pass;    // the walk after the last row: every open blob finishes
  reg        rb;            // bank of the row above
  reg [RB:0] np, nc, j, k, ri;
  reg [11:0] y;
  reg [23:0] minpix;
  reg [15:0] cap;
  reg [23:0] order_cnt;
  // the run being labelled
  reg [11:0] r_b, r_e;
  reg [1:0]  r_v;
  reg [15:0] r_tb, r_te;
  reg        r_eor, r_eof;
  reg        have_label;
  reg [LB-1:0] label;
  reg [23:0] label_order;
  reg        have_up;
  reg [LB-1:0] last_up;
  reg [LB-1:0] f;           // label being resolved to its root
  reg [FEAT-1:0] wf;        // the run's blob registers
  reg        merged;
  reg [LB:0] walk_n;
  reg [LB-1:0] walk_l;

  assign pop = (st == L_IDLE || st == L_FETCH) && !fifo_empty;
  assign busy = st != L_IDLE;

  wire [RB+1:0] pk = {rb, k[RB-1:0]};
  wire [RB+1:0] pj = {rb, j[RB-1:0]};
  wire [RB+1:0] cn = {!rb, nc[RB-1:0]};
  wire [RB+1:0] ci = {!rb, ri[RB-1:0]};
  wire [LB-1:0] new_label = (free_sp != 0) ? free_stack[free_sp - 1'b1] : fresh[LB-1:0];

  // hand out a label for the run's first pixel
`define RVT_SEG_NEW_LABEL \
if (free_sp != 0) free_sp <= free_sp - 1'b1; \
else fresh <= fresh + 1'b1; \
label <= new_label; \
label_order <= order_cnt; \
order_cnt <= order_cnt + 24'd1; \
par_we = 1'b1; par_wa = new_label; par_wd = new_label; \
order[new_label] <= order_cnt; \
oq_we = 1'b1; oq_wa = open_tail; oq_wd = new_label; \
open_tail <= open_tail + 1'b1; \
open_count <= open_count + 1'b1; \
have_label <= 1'b1; \
wf <= feat_init(r_b, y, r_tb);

  // One write port per memory: the machine below sets these (blocking, within its clock), and
  // the writes happen at its end.
  reg          par_we, oq_we, fs_we, seen_we, rl_we, seen_wd;
  reg [LB-1:0] par_wa, par_wd, oq_wa, oq_wd, fs_wa, fs_wd, seen_wa, rl_wd;
  reg [RB+1:0] rl_wa;

  always @(posedge clk) begin
    par_we = 1'b0; oq_we = 1'b0; fs_we = 1'b0; seen_we = 1'b0; rl_we = 1'b0;
    par_wa = 0; par_wd = 0; oq_wa = 0; oq_wd = 0; fs_wa = 0; fs_wd = 0; seen_wa = 0; seen_wd = 1'b0;
    rl_wa = 0; rl_wd = 0;
    feat_we <= 1'b0;
    frame_done <= 1'b0;
    if (rst) begin
      st <= L_IDLE;
      free_sp <= 0;
      fresh <= 0;
      open_head <= 0;
      open_tail <= 0;
      open_count <= 0;
      blob_valid <= 1'b0;
      cfg_error <= 1'b0;
    end else begin
      case (st)
        L_IDLE, L_FETCH: if (!fifo_empty) begin
          if (fifo_head[61:60] == 2'd2) begin
            // a frame's options: a new frame
            minpix <= {fifo_head[41:34], fifo_head[31:16]};
            cap <= fifo_head[15:0];
            cfg_error <= ((({1'b0, fifo_head[57:46]} + 13'd2) & ~13'd1) > (13'd1 << LB)) ||
                         ((({1'b0, fifo_head[57:46]} + 13'd2) >> 1) > (13'd1 << RB));
            y <= 12'd0;
            np <= 0;
            nc <= 0;
            j <= 0;
            rb <= 1'b0;
            order_cnt <= 24'd0;
            merged <= 1'b0;
            segment_count <= 16'd0;
            segment_overflow <= 22'd0;
            peak_open <= 0;
            peak_fifo <= 0;
            st <= L_FETCH;
          end else begin
            r_eor <= fifo_head[59];
            r_eof <= fifo_head[58];
            if (fifo_head[61:60] == 2'd1) begin
              st <= L_ROWEND;
            end else begin
              r_b <= fifo_head[57:46];
              r_e <= fifo_head[45:34];
              r_v <= fifo_head[33:32];
              r_tb <= fifo_head[31:16];
              r_te <= fifo_head[15:0];
              st <= L_SKIP;
            end
          end
        end
        L_SKIP: begin
          // skip the runs above that end before this run begins
          if (j < np && run_e[pj] <= r_b) begin
            j <= j + 1'b1;
          end else begin
            k <= j;
            have_label <= 1'b0;
            have_up <= 1'b0;
            st <= L_SCAN;
          end
        end
        L_SCAN: begin
          if (k < np && run_b[pk] < r_e) begin
            if (run_v[pk] == r_v && !(have_up && run_l[pk] == last_up)) begin
              if (!have_label && run_b[pk] > r_b) begin
                `RVT_SEG_NEW_LABEL   // the run's first pixel has nothing above it; k again next clock
              end else begin
                have_up <= 1'b1;
                last_up <= run_l[pk];
                f <= run_l[pk];
                st <= L_FIND;
              end
            end else begin
              k <= k + 1'b1;
            end
          end else begin
            if (!have_label) begin `RVT_SEG_NEW_LABEL end
            st <= L_CLOSE;
          end
        end
        L_FIND: begin
          if (parent[f] != f) begin
            f <= parent[f];
          end else if (have_label && f == label) begin
            k <= k + 1'b1;
            st <= L_SCAN;
          end else begin
            feat_raddr <= f;
            st <= L_FEAT_WAIT;
          end
        end
        L_FEAT_WAIT: st <= L_FEAT;
        L_FEAT: begin
          if (!have_label) begin
            have_label <= 1'b1;
            label <= f;
            label_order <= order[f];
            wf <= feat_add(feat_q, r_b, y, r_tb, 24'd0);
          end else begin
            // unite: the older label survives
            wf <= feat_merge(wf, feat_q);
            merged <= 1'b1;
            if (order[f] < label_order) begin
              par_we = 1'b1; par_wa = label; par_wd = f;
              label <= f;
              label_order <= order[f];
            end else begin
              par_we = 1'b1; par_wa = f; par_wd = label;
            end
          end
          k <= k + 1'b1;
          st <= L_SCAN;
        end
        L_CLOSE: begin
          feat_we <= 1'b1;
          feat_waddr <= label;
          feat_wdata <= (r_e - 12'd1 > r_b) ? feat_add(wf, r_e - 12'd1, y, r_te, {12'd0, r_e - r_b - 12'd2}) : wf;
          seen_we = 1'b1; seen_wa = label; seen_wd = 1'b1;
          run_b[cn] <= r_b;
          run_e[cn] <= r_e;
          run_v[cn] <= r_v;
          rl_we = 1'b1; rl_wa = cn; rl_wd = label;
          nc <= nc + 1'b1;
          st <= r_eor ? L_ROWEND : L_FETCH;
        end
        L_ROWEND: begin
          // the row's runs to roots (merges of this row left aliases), then the walk
          ri <= 0;
          f <= run_l[{!rb, {RB{1'b0}}}];
          walk_n <= open_count;
          final_pass <= 1'b0;
          st <= merged ? L_REWRITE : L_WALK;
        end
        L_REWRITE: begin
          if (ri == nc) begin
            st <= L_WALK;
          end else if (parent[f] != f) begin
            f <= parent[f];
          end else begin
            rl_we = 1'b1; rl_wa = ci; rl_wd = f;
            ri <= ri + 1'b1;
            f <= run_l[{!rb, ri[RB-1:0] + 1'b1}];
          end
        end
        L_WALK: begin
          if (walk_n == 0) begin
            if (r_eof && !final_pass) begin
              final_pass <= 1'b1;
              walk_n <= open_count;
            end else if (r_eof) begin
              st <= L_DONE;
            end else begin
              rb <= !rb;
              np <= nc;
              nc <= 0;
              j <= 0;
              merged <= 1'b0;
              y <= y + 12'd1;
              st <= L_FETCH;
            end
          end else begin
            walk_n <= walk_n - 1'b1;
            walk_l <= open_q[open_head];
            open_head <= open_head + 1'b1;
            if (parent[open_q[open_head]] != open_q[open_head]) begin
              // a merged alias
              fs_we = 1'b1; fs_wa = free_sp[LB-1:0]; fs_wd = open_q[open_head];
              free_sp <= free_sp + 1'b1;
              open_count <= open_count - 1'b1;
            end else if (seen[open_q[open_head]] && !final_pass) begin
              seen_we = 1'b1; seen_wa = open_q[open_head]; seen_wd = 1'b0;
              oq_we = 1'b1; oq_wa = open_tail; oq_wd = open_q[open_head];
              open_tail <= open_tail + 1'b1;
            end else begin
              // finished: its registers, then out
              seen_we = 1'b1; seen_wa = open_q[open_head]; seen_wd = 1'b0;
              feat_raddr <= open_q[open_head];
              open_count <= open_count - 1'b1;
              fs_we = 1'b1; fs_wa = free_sp[LB-1:0]; fs_wd = open_q[open_head];
              free_sp <= free_sp + 1'b1;
              st <= L_EMIT;
            end
          end
        end
        L_EMIT: st <= L_EMIT_OUT;
        L_EMIT_OUT: begin
          if (feat_q[320 +: 24] < minpix) begin
            st <= L_WALK;
          end else if (segment_count >= cap) begin
            if (segment_overflow != 22'h3FFFFF) segment_overflow <= segment_overflow + 1'b1;
            st <= L_WALK;
          end else if (!blob_valid) begin
            blob_valid <= 1'b1;
            blob_features <= feat_q;
            segment_count <= segment_count + 1'b1;
            st <= L_FINAL;
          end
        end
        L_FINAL: if (blob_ready) begin   // wait for the blob to be taken
          blob_valid <= 1'b0;
          st <= L_WALK;
        end
        L_DONE: begin
          frame_done <= 1'b1;
          st <= L_IDLE;
        end
        default: st <= L_IDLE;
      endcase
      if (!(st == L_IDLE || st == L_FETCH) || fifo_empty || fifo_head[61:60] != 2'd2) begin
        if (open_count > peak_open) peak_open <= open_count;
        if (fifo_count > peak_fifo) peak_fifo <= fifo_count;
      end
    end
    if (par_we) parent[par_wa] <= par_wd;
    if (oq_we) open_q[oq_wa] <= oq_wd;
    if (fs_we) free_stack[fs_wa] <= fs_wd;
    if (seen_we) seen[seen_wa] <= seen_wd;
    if (rl_we) run_l[rl_wa] <= rl_wd;
  end
endmodule
`undef RVT_SEG_NEW_LABEL
