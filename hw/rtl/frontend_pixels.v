// Stages 1-4 of the front end on an AXI4-Stream of pixels, out as an AXI4-Stream of Table 7.1
// pixel words (docs/stream_format.md section 1) with the binary plane codes beside them.
//
// One enable (`ce`) moves the whole pipeline by one item: a pixel taken from the input (tvalid
// and tready) during the frame, a pad item while the frame's last rows drain. ce is low while
// the output FIFO is full, so gaps on the input and back-pressure on the output only stretch the
// pipeline in time: the words do not depend on them. Per frame: the tuser pixel starts it (the
// options are latched, the statistics engine runs, ~1600 clocks, tready low), W x H pixels are
// taken at one per clock, then about 2 W + 40 pad clocks drain it (tready low) before the next
// frame's tuser pixel is taken. Pixels outside a frame (no tuser seen) are dropped and counted.
module frontend_pixels (
  input  wire        clk,
  input  wire        rst,
  input  wire        enable,        // 0: frames are taken and dropped (CONTROL bit 0)
  input  wire        stats_reset,   // forget the statistics (before the frame's setup)
  // frame size and options, latched at the frame's start
  input  wire [11:0] cfg_width_m1,
  input  wire [11:0] cfg_height_m1,
  input  wire        cfg_rgb,
  input  wire        cfg_bt601,
  input  wire [15:0] cfg_k_lo,
  input  wire [15:0] cfg_k_hi,
  input  wire [14:0] cfg_t_mag,
  input  wire        cfg_split,
  input  wire [13:0] cfg_gate,
  input  wire [8:0]  cfg_shadow_floor,
  input  wire [8:0]  cfg_contrast_floor,
  input  wire        cfg_symmetric,
  input  wire [7:0]  cfg_cap,          // THRESHOLD_CAP_Q8, 0 .. 128 (0 = off)
  output wire        frame_sof,     // a frame's tuser pixel is seen: options are latched next clock
  output wire        frame_start,   // options latched, statistics engine started (one clock)
  output reg         frame_done,    // the frame's last word entered the output FIFO (one clock)
  output reg  [31:0] dropped_pixels,
  // video in
  input  wire [23:0] s_axis_tdata,
  input  wire        s_axis_tvalid,
  output wire        s_axis_tready,
  input  wire        s_axis_tuser,
  input  wire        s_axis_tlast,
  // pixel words out
  output wire [63:0] m_axis_tdata,
  output wire        m_axis_tvalid,
  input  wire        m_axis_tready,
  output wire        m_axis_tuser,
  output wire        m_axis_tlast,
  output wire [7:0]  m_axis_codes,  // binary planes, 2 bits per direction (N in 1..0)
  output wire [15:0] m_axis_theta,
  output wire [15:0] m_axis_mag,
  input  wire [15:0] seg_field      // the segment field of the word written now
);
  localparam S_IDLE = 3'd0, S_SETUP = 3'd1, S_RUN = 3'd2, S_FLUSH = 3'd3, S_LATCH = 3'd4, S_DROP = 3'd5;
  reg [2:0] state;
  reg [11:0] wm1, hm1;
  reg        rgb, bt601, symmetric;
  reg [15:0] k_lo, k_hi;
  reg [14:0] t_mag;
  reg        split;
  reg [13:0] gate;
  reg [8:0]  sfloor, cfloor;
  reg [7:0]  tcap;
  reg [11:0] cx, cy;
  reg        first_pending;
  reg        setup_go;
  wire       setup_done;
  wire       fifo_full;

  assign s_axis_tready = (state == S_RUN) ? !fifo_full : ((state == S_IDLE || state == S_DROP) && !s_axis_tuser);
  assign frame_sof = state == S_IDLE && s_axis_tvalid && s_axis_tuser;
  wire take = (state == S_RUN) && s_axis_tvalid && !fifo_full;
  wire ce = take || (state == S_FLUSH && !fifo_full);
  wire in_first = take && first_pending;
  assign frame_start = setup_go;

  wire last_word;
  always @(posedge clk) begin
    setup_go <= 1'b0;
    frame_done <= 1'b0;
    if (rst) begin
      state <= S_IDLE;
      dropped_pixels <= 32'd0;
    end else begin
      case (state)
        S_IDLE: begin
          if (s_axis_tvalid && !s_axis_tuser) dropped_pixels <= dropped_pixels + 32'd1;
          if (s_axis_tvalid && s_axis_tuser) state <= S_LATCH;
        end
        S_LATCH: begin
          // the register page latched its options on frame_sof; take them now
          if (!enable) begin
            state <= S_DROP;
          end else begin
            wm1 <= cfg_width_m1; hm1 <= cfg_height_m1; rgb <= cfg_rgb; bt601 <= cfg_bt601;
            k_lo <= cfg_k_lo; k_hi <= cfg_k_hi; t_mag <= cfg_t_mag; split <= cfg_split;
            gate <= cfg_gate; sfloor <= cfg_shadow_floor; cfloor <= cfg_contrast_floor;
            symmetric <= cfg_symmetric; tcap <= cfg_cap;
            setup_go <= 1'b1;
            state <= S_SETUP;
          end
        end
        S_DROP: begin
          // a disabled device takes the frame's pixels and writes nothing, up to the next tuser
          if (s_axis_tvalid && s_axis_tuser) state <= S_IDLE;
        end
        S_SETUP: begin
          cx <= 12'd0;
          cy <= 12'd0;
          first_pending <= 1'b1;
          if (setup_done) state <= S_RUN;
        end
        S_RUN: begin
          if (take) begin
            first_pending <= 1'b0;
            if (cx == wm1) begin
              cx <= 12'd0;
              cy <= cy + 12'd1;
              if (cy == hm1) state <= S_FLUSH;
            end else begin
              cx <= cx + 12'd1;
            end
          end
        end
        S_FLUSH: begin
          if (last_word) begin
            state <= S_IDLE;
            frame_done <= 1'b1;
          end
        end
        default: state <= S_IDLE;
      endcase
    end
  end

  // stage 1
  wire        g_first;
  wire [7:0]  g_pixel;
  wire        w_valid, w_first;
  wire [11:0] w_x, w_y;
  wire [71:0] w_win;
  wire        s_valid, s_first;
  wire [11:0] s_x, s_y;
  wire [13:0] s_q13;
  wire [7:0]  s_gray;
  preprocess u_preprocess (
    .clk(clk), .rst(rst), .ce(ce), .in_first(in_first), .in_pixel(s_axis_tdata), .cfg_rgb(rgb),
    .cfg_bt601(bt601), .width_m1(wm1), .height_m1(hm1), .g_first(g_first), .g_pixel(g_pixel),
    .w_valid(w_valid), .w_first(w_first), .w_x(w_x), .w_y(w_y), .w_win(w_win),
    .s_valid(s_valid), .s_first(s_first), .s_x(s_x), .s_y(s_y), .s_q13(s_q13), .s_gray(s_gray));
  // stage 3 (beside the Gaussian, same latency)
  wire        k_valid;
  wire [47:0] k_resp;
  kirsch u_kirsch (
    .clk(clk), .ce(ce), .cfg_symmetric(symmetric), .width_m1(wm1), .height_m1(hm1),
    .w_valid(w_valid), .w_x(w_x), .w_y(w_y), .w_win(w_win), .k_valid(k_valid), .k_resp(k_resp));
  // stage 2
  wire        q_valid, q_first;
  wire [11:0] q_x, q_y;
  wire [15:0] q_mag, q_theta;
  wire [55:0] q_p;
  gradient #(.PW(56)) u_gradient (
    .clk(clk), .rst(rst), .ce(ce), .width_m1(wm1), .height_m1(hm1), .in_first(s_first), .in_q13(s_q13),
    .in_p({s_gray, k_resp}), .o_valid(q_valid), .o_first(q_first), .o_x(q_x), .o_y(q_y),
    .o_mag(q_mag), .o_theta(q_theta), .o_p(q_p));
  // stage 4
  wire        b_valid, b_first;
  wire [11:0] b_x, b_y;
  wire [7:0]  b_gray, b_codes;
  wire [47:0] b_kirsch;
  wire [15:0] b_theta, b_mag;
  binarize u_binarize (
    .clk(clk), .rst(rst || stats_reset), .width_m1(wm1), .height_m1(hm1), .cfg_k_lo(k_lo), .cfg_k_hi(k_hi),
    .cfg_t_mag(t_mag), .cfg_split(split), .cfg_gate(gate), .cfg_shadow_floor(sfloor),
    .cfg_contrast_floor(cfloor), .cfg_cap(tcap), .setup_go(setup_go), .setup_done(setup_done),
    .frame_end(frame_done), .ce(ce), .g_first(g_first), .g_pixel(g_pixel),
    .k_valid(k_valid), .k_resp(k_resp), .p_valid(q_valid), .p_first(q_first), .p_x(q_x),
    .p_y(q_y), .p_kirsch(q_p[47:0]), .p_mag(q_mag), .p_theta(q_theta), .p_gray(q_p[55:48]),
    .o_valid(b_valid), .o_first(b_first), .o_x(b_x), .o_y(b_y), .o_gray(b_gray),
    .o_kirsch(b_kirsch), .o_theta(b_theta), .o_mag(b_mag), .o_codes(b_codes));

  // output: the word held by the last stage enters the FIFO on the tick that replaces it
  wire        wr = ce && b_valid;
  assign last_word = wr && b_x == wm1 && b_y == hm1;
  wire [63:0] word = {b_gray, b_kirsch[11:4], b_kirsch[23:16], b_kirsch[35:28], b_kirsch[47:40],
                      seg_field, 8'd0};
  wire [105:0] fin = {b_first, b_x == wm1, b_codes, b_theta, b_mag, word};
  wire [105:0] fout;
  wire         fempty;
  rvt_fifo #(.W(106), .LOG2(4)) u_fifo (
    .clk(clk), .rst(rst), .wr(wr), .wdata(fin), .full(fifo_full), .rd(m_axis_tready),
    .rdata(fout), .empty(fempty));
  assign m_axis_tvalid = !fempty;
  assign {m_axis_tuser, m_axis_tlast, m_axis_codes, m_axis_theta, m_axis_mag, m_axis_tdata} = fout;
endmodule
