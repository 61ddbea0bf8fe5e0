// Top of the front end: AXI4-Stream video in, AXI4-Stream of Table 7.1 pixel words out (for an
// AXI VDMA S2MM in circular mode over the NUM_BUFFERS frame buffers of the ring), the AXI4-Lite
// register page of docs/register_map.md and the frame-done interrupt. One clock (aclk), one
// active-low synchronous reset (aresetn), as Xilinx IP.
//
// Stages 1-4 run here, and stage 5 (one segmenter per direction) on the words as they leave; each
// direction's list_writer turns the blobs into the segment records of list layout 1
// (docs/stream_format.md section 11) as they close, out on m_axis_list: 64-bit beats with the
// buffer (tid), the byte offset in that buffer (tuser: LIST_OFFSET_BYTES + d LIST_DIRECTION_BYTES
// + 8 beat) and the byte enables (tkeep), for a writer into DDR at RING_BASE + tid BUFFER_BYTES +
// tuser. The segment field of every pixel word is the idle word 0xFFFF. A frame is published
// when its last pixel word and the last beat of its four lists have left.
module ravven_frontend #(
  parameter        RGB = 0,                // 1: 24-bit RGB video in (R [7:0], G [15:8], B [23:16]); 0: 8-bit mono
  parameter [31:0] WIDTH = 752,
  parameter [31:0] HEIGHT = 480,
  parameter [31:0] STRIDE_BYTES = 752 * 8,
  parameter [31:0] NUM_BUFFERS = 4,
  parameter [31:0] BUFFER_BYTES = 3641568,      // 752 x 480 x 8 pixel bytes + 4 list regions of 4096 records
  parameter [31:0] NS_PER_CLOCK = 7,
  parameter [15:0] SEGMENT_CAPACITY = 4096  // records a direction's list region holds (1 .. 65535; the C++ default, kDefaultSegmentCapacity)
) (
  input  wire        aclk,
  input  wire        aresetn,
  // video in
  input  wire [23:0] s_axis_video_tdata,
  input  wire        s_axis_video_tvalid,
  output wire        s_axis_video_tready,
  input  wire        s_axis_video_tuser,
  input  wire        s_axis_video_tlast,
  // pixel words out
  output wire [63:0] m_axis_tdata,
  output wire        m_axis_tvalid,
  input  wire        m_axis_tready,
  output wire        m_axis_tuser,
  output wire        m_axis_tlast,
  // beside the words (verification; leave open in a block design)
  output wire [7:0]  dbg_codes,
  output wire [15:0] dbg_theta,
  output wire [15:0] dbg_mag,
  // the lists (layout 1): beats of four 16-bit words, tdest the direction (0 N, 1 NW, 2 W, 3 SW),
  // tlast the last beat of a direction's list of a frame
  output reg  [63:0] m_axis_list_tdata,
  output reg  [7:0]  m_axis_list_tkeep,
  output reg  [31:0] m_axis_list_tuser,
  output reg  [3:0]  m_axis_list_tid,
  output reg  [1:0]  m_axis_list_tdest,
  output reg         m_axis_list_tlast,
  output reg         m_axis_list_tvalid,
  input  wire        m_axis_list_tready,
  // register page
  input  wire [11:0] s_axil_awaddr,
  input  wire        s_axil_awvalid,
  output wire        s_axil_awready,
  input  wire [31:0] s_axil_wdata,
  input  wire [3:0]  s_axil_wstrb,
  input  wire        s_axil_wvalid,
  output wire        s_axil_wready,
  output wire [1:0]  s_axil_bresp,
  output wire        s_axil_bvalid,
  input  wire        s_axil_bready,
  input  wire [11:0] s_axil_araddr,
  input  wire        s_axil_arvalid,
  output wire        s_axil_arready,
  output wire [31:0] s_axil_rdata,
  output wire [1:0]  s_axil_rresp,
  output wire        s_axil_rvalid,
  input  wire        s_axil_rready,
  output wire        irq
);
  wire rst = !aresetn;
  // stage 5's memories sized for WIDTH: 2 x ceil(WIDTH / 2) labels (no run ever lacks one, see
  // segmenter.v), ceil(WIDTH / 2) runs a row, a FIFO of as many runs
  function integer clog2;
    input integer v;
    integer r;
    begin
      r = 0;
      while ((1 << r) < v) r = r + 1;
      clog2 = r;
    end
  endfunction
  // list layout 1: the regions after the pixel words (BUFFER_BYTES >= LIST_OFFSET + 4 LIST_REGION)
  localparam [31:0] LIST_OFFSET = STRIDE_BYTES * HEIGHT;
  localparam [31:0] LIST_REGION = (2 * (23 * {16'd0, SEGMENT_CAPACITY} + 27) + 7) / 8 * 8;
  localparam integer SEG_RB = clog2((WIDTH + 1) / 2);
  localparam integer SEG_LB = clog2(2 * ((WIDTH + 1) / 2));
  wire        enable, stats_reset, frame_sof, frame_start, frame_done;
  wire [11:0] wm1, hm1;
  wire        bt601, split, symmetric;
  wire [15:0] k_lo, k_hi;
  wire [14:0] t_mag;
  wire [13:0] gate;
  wire [30:0] min_pixels;
  wire [8:0]  sfloor, cfloor;
  wire [7:0]  tcap;
  wire [31:0] dropped;
  wire        w_tvalid, w_tready;   // the words of stages 1-4, before stage 5 takes them too
  wire        frame_complete;       // the frame's words and lists have left: publish
  reg  [63:0] list_count;           // the counters of the frame's lists (segmenters' frame_done)
  reg  [87:0] list_overflow;
  // the frame has left the core when its last line's last word is taken
  reg  [11:0] lines_out;
  wire        out_beat = m_axis_tvalid && m_axis_tready;
  wire        frame_written = out_beat && m_axis_tlast && lines_out == hm1;
  always @(posedge aclk) begin
    if (rst) lines_out <= 12'd0;
    else if (out_beat && m_axis_tuser) lines_out <= m_axis_tlast ? 12'd1 : 12'd0;
    else if (out_beat && m_axis_tlast) lines_out <= (lines_out == hm1) ? 12'd0 : lines_out + 12'd1;
  end

  register_page #(.WIDTH(WIDTH), .HEIGHT(HEIGHT), .STRIDE_BYTES(STRIDE_BYTES), .NUM_BUFFERS(NUM_BUFFERS),
                  .BUFFER_BYTES(BUFFER_BYTES), .NS_PER_CLOCK(NS_PER_CLOCK), .SEGMENT_CAPACITY({16'd0, SEGMENT_CAPACITY}),
                  .LIST_OFFSET(LIST_OFFSET), .LIST_REGION(LIST_REGION)) u_regs (
    .clk(aclk), .rst(rst),
    .s_axil_awaddr(s_axil_awaddr), .s_axil_awvalid(s_axil_awvalid), .s_axil_awready(s_axil_awready),
    .s_axil_wdata(s_axil_wdata), .s_axil_wstrb(s_axil_wstrb), .s_axil_wvalid(s_axil_wvalid),
    .s_axil_wready(s_axil_wready), .s_axil_bresp(s_axil_bresp), .s_axil_bvalid(s_axil_bvalid),
    .s_axil_bready(s_axil_bready), .s_axil_araddr(s_axil_araddr), .s_axil_arvalid(s_axil_arvalid),
    .s_axil_arready(s_axil_arready), .s_axil_rdata(s_axil_rdata), .s_axil_rresp(s_axil_rresp),
    .s_axil_rvalid(s_axil_rvalid), .s_axil_rready(s_axil_rready),
    .frame_sof(frame_sof), .frame_written(frame_complete), .list_count(list_count),
    .list_overflow(list_overflow), .enable(enable), .stats_reset(stats_reset),
    .opt_width_m1(wm1), .opt_height_m1(hm1), .opt_bt601(bt601), .opt_k_lo(k_lo), .opt_k_hi(k_hi),
    .opt_t_mag(t_mag), .opt_split(split), .opt_gate(gate), .opt_min_pixels(min_pixels),
    .opt_shadow_floor(sfloor), .opt_contrast_floor(cfloor), .opt_symmetric(symmetric), .opt_cap(tcap), .irq(irq));

  frontend_pixels u_pixels (
    .clk(aclk), .rst(rst), .enable(enable), .stats_reset(stats_reset),
    .cfg_width_m1(wm1), .cfg_height_m1(hm1), .cfg_rgb(RGB != 0), .cfg_bt601(bt601),
    .cfg_k_lo(k_lo), .cfg_k_hi(k_hi), .cfg_t_mag(t_mag), .cfg_split(split), .cfg_gate(gate),
    .cfg_shadow_floor(sfloor), .cfg_contrast_floor(cfloor), .cfg_symmetric(symmetric), .cfg_cap(tcap),
    .frame_sof(frame_sof), .frame_start(frame_start), .frame_done(frame_done), .dropped_pixels(dropped),
    .s_axis_tdata(s_axis_video_tdata), .s_axis_tvalid(s_axis_video_tvalid), .s_axis_tready(s_axis_video_tready),
    .s_axis_tuser(s_axis_video_tuser), .s_axis_tlast(s_axis_video_tlast),
    .m_axis_tdata(m_axis_tdata), .m_axis_tvalid(w_tvalid), .m_axis_tready(w_tready),
    .m_axis_tuser(m_axis_tuser), .m_axis_tlast(m_axis_tlast), .m_axis_codes(dbg_codes),
    .m_axis_theta(dbg_theta), .m_axis_mag(dbg_mag), .seg_field(16'hFFFF));

  // Stage 5: the four segmenters take each word as it leaves (a word leaves when m_axis and all
  // four take it). A frame's first word starts them (its options: the frame's size and
  // MIN_PIXELS, the capacity SEGMENT_CAPACITY) and the list writers, once the lists of the frame
  // before are out (so at most one frame's lists are in flight).
  wire [3:0]  seg_ready, seg_wait, seg_bvalid, seg_bready, seg_done, lw_idle, lw_valid, lw_last;
  wire [343:0] seg_bf [0:3];
  wire [15:0] seg_count [0:3];
  wire [21:0] seg_ovf [0:3];
  wire [63:0] lw_data [0:3];
  wire [7:0]  lw_keep [0:3];
  wire [19:0] lw_index [0:3];
  reg  [3:0]  lw_ready;
  wire        seg_all = &seg_ready;
  assign m_axis_tvalid = w_tvalid && seg_all;
  assign w_tready = m_axis_tready && seg_all;
  wire        seg_start = w_tvalid && m_axis_tuser && (&seg_wait) && (&lw_idle);
  genvar d;
  generate
    for (d = 0; d < 4; d = d + 1) begin : g_seg
      segmenter #(.LB(SEG_LB), .RB(SEG_RB), .FB(SEG_RB), .THETAS(8'h02)) u_seg (
        .clk(aclk), .rst(rst), .frame_start(seg_start), .cfg_width_m1(wm1), .cfg_height_m1(hm1),
        .cfg_min_pixels(min_pixels), .cfg_segment_capacity(SEGMENT_CAPACITY),
        .px_valid(w_tvalid && m_axis_tready && seg_all), .px_ready(seg_ready[d]),
        .px_value(dbg_codes[2 * d +: 2]), .px_theta(dbg_theta),
        .blob_valid(seg_bvalid[d]), .blob_ready(seg_bready[d]), .blob_features(seg_bf[d]),
        .frame_done(seg_done[d]), .segment_count(seg_count[d]), .segment_overflow(seg_ovf[d]),
        .cfg_error(), .busy(), .wait_start(seg_wait[d]), .peak_open(), .peak_fifo());
      list_writer #(.DIR(d)) u_list (
        .clk(aclk), .rst(rst), .frame_start(seg_start), .idle(lw_idle[d]),
        .blob_valid(seg_bvalid[d]), .blob_ready(seg_bready[d]), .blob_features(seg_bf[d]),
        .seg_done(seg_done[d]), .seg_count(seg_count[d]), .seg_overflow(seg_ovf[d]),
        .b_valid(lw_valid[d]), .b_ready(lw_ready[d]), .b_data(lw_data[d]), .b_keep(lw_keep[d]),
        .b_index(lw_index[d]), .b_last(lw_last[d]));
    end
  endgenerate
  // The buffer of the lists: the frames take buffers 0, 1, .. NUM_BUFFERS - 1, 0, .. in the order
  // the register page assigns them (every enabled frame starts the segmenters once).
  reg  [3:0]  list_buf;
  reg         list_any;
  always @(posedge aclk) begin
    if (rst) begin
      list_buf <= 4'd0;
      list_any <= 1'b0;
    end else if (seg_start) begin
      list_buf <= (!list_any || list_buf == NUM_BUFFERS[3:0] - 4'd1) ? 4'd0 : list_buf + 4'd1;
      list_any <= 1'b1;
    end
  end
  // beats out: the lowest direction with a beat first, through one register
  wire [1:0] grant = lw_valid[0] ? 2'd0 : lw_valid[1] ? 2'd1 : lw_valid[2] ? 2'd2 : 2'd3;
  wire       take = (|lw_valid) && (!m_axis_list_tvalid || m_axis_list_tready);
  wire [31:0] region_base = grant == 2'd0 ? LIST_OFFSET : grant == 2'd1 ? LIST_OFFSET + LIST_REGION :
                            grant == 2'd2 ? LIST_OFFSET + 2 * LIST_REGION : LIST_OFFSET + 3 * LIST_REGION;
  always @(*) lw_ready = take ? (4'd1 << grant) : 4'd0;
  always @(posedge aclk) begin
    if (rst) begin
      m_axis_list_tvalid <= 1'b0;
    end else begin
      if (m_axis_list_tvalid && m_axis_list_tready) m_axis_list_tvalid <= 1'b0;
      if (take) begin
        m_axis_list_tvalid <= 1'b1;
        m_axis_list_tdata <= lw_data[grant];
        m_axis_list_tkeep <= lw_keep[grant];
        m_axis_list_tuser <= region_base + {9'd0, lw_index[grant], 3'd0};
        m_axis_list_tid <= list_buf;
        m_axis_list_tdest <= grant;
        m_axis_list_tlast <= lw_last[grant];
      end
    end
  end
  integer di;
  always @(posedge aclk) begin
    for (di = 0; di < 4; di = di + 1)
      if (seg_done[di]) begin
        list_count[16 * di +: 16] <= seg_count[di];
        list_overflow[22 * di +: 22] <= seg_ovf[di];
      end
  end
  // Publication: the frame's last pixel word and the last beats of its four lists have left.
  reg  [3:0]  lists_out;
  reg         pix_out;
  wire [3:0]  list_end = (m_axis_list_tvalid && m_axis_list_tready && m_axis_list_tlast) ? (4'd1 << m_axis_list_tdest) : 4'd0;
  wire [3:0]  lists_now = lists_out | list_end;
  wire        pix_now = pix_out || frame_written;
  assign      frame_complete = pix_now && (&lists_now);
  always @(posedge aclk) begin
    if (rst) begin
      lists_out <= 4'd0;
      pix_out <= 1'b0;
    end else if (frame_complete) begin
      lists_out <= 4'd0;
      pix_out <= 1'b0;
    end else begin
      lists_out <= lists_now;
      pix_out <= pix_now;
    end
  end
endmodule
