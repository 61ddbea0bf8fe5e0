// Top of the front end: AXI4-Stream video in, AXI4-Stream of Table 7.1 pixel words out (for an
// AXI VDMA S2MM in circular mode over the NUM_BUFFERS frame buffers of the ring), the AXI4-Lite
// register page of docs/register_map.md and the frame-done interrupt. One clock (aclk), one
// active-low synchronous reset (aresetn), as Xilinx IP.
//
// Stages 1-4 run here, and stage 5 (one segmenter per direction) on the words as they leave: the
// blobs come out on m_axis_seg (a stream of feature vectors with the direction in tdest). The
// segment field of every word is the idle word 0xFFFF: the segment-list writer is not part of
// this RTL yet (see hw/README.md).
module ravven_frontend #(
  parameter        RGB = 0,                // 1: 24-bit RGB video in (R [7:0], G [15:8], B [23:16]); 0: 8-bit mono
  parameter [31:0] WIDTH = 752,
  parameter [31:0] HEIGHT = 480,
  parameter [31:0] STRIDE_BYTES = 752 * 8,
  parameter [31:0] NUM_BUFFERS = 4,
  parameter [31:0] BUFFER_BYTES = 2887680,
  parameter [31:0] NS_PER_CLOCK = 7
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
  // blobs of stage 5: the eight feature points and the pixel count (segmenter.v), the direction in
  // tdest (0 N, 1 NW, 2 W, 3 SW); each direction's blobs in the model's order. dbg_seg_done: one
  // clock per direction when its list of a frame is complete.
  output wire [343:0] m_axis_seg_tdata,
  output wire [1:0]  m_axis_seg_tdest,
  output wire        m_axis_seg_tvalid,
  input  wire        m_axis_seg_tready,
  output wire [3:0]  dbg_seg_done,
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
                  .BUFFER_BYTES(BUFFER_BYTES), .NS_PER_CLOCK(NS_PER_CLOCK)) u_regs (
    .clk(aclk), .rst(rst),
    .s_axil_awaddr(s_axil_awaddr), .s_axil_awvalid(s_axil_awvalid), .s_axil_awready(s_axil_awready),
    .s_axil_wdata(s_axil_wdata), .s_axil_wstrb(s_axil_wstrb), .s_axil_wvalid(s_axil_wvalid),
    .s_axil_wready(s_axil_wready), .s_axil_bresp(s_axil_bresp), .s_axil_bvalid(s_axil_bvalid),
    .s_axil_bready(s_axil_bready), .s_axil_araddr(s_axil_araddr), .s_axil_arvalid(s_axil_arvalid),
    .s_axil_arready(s_axil_arready), .s_axil_rdata(s_axil_rdata), .s_axil_rresp(s_axil_rresp),
    .s_axil_rvalid(s_axil_rvalid), .s_axil_rready(s_axil_rready),
    .frame_sof(frame_sof), .frame_written(frame_written), .enable(enable), .stats_reset(stats_reset),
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
  // MIN_PIXELS, the capacity 2048 of SEGMENT_CAPACITY).
  wire [3:0]  seg_ready, seg_wait, seg_bvalid, seg_bready;
  wire [343:0] seg_bf [0:3];
  wire        seg_all = &seg_ready;
  assign m_axis_tvalid = w_tvalid && seg_all;
  assign w_tready = m_axis_tready && seg_all;
  wire        seg_start = w_tvalid && m_axis_tuser && (&seg_wait);
  genvar d;
  generate
    for (d = 0; d < 4; d = d + 1) begin : g_seg
      segmenter #(.LB(SEG_LB), .RB(SEG_RB), .FB(SEG_RB)) u_seg (
        .clk(aclk), .rst(rst), .frame_start(seg_start), .cfg_width_m1(wm1), .cfg_height_m1(hm1),
        .cfg_min_pixels(min_pixels), .cfg_segment_capacity(16'd2048),
        .px_valid(w_tvalid && m_axis_tready && seg_all), .px_ready(seg_ready[d]),
        .px_value(dbg_codes[2 * d +: 2]), .px_theta(dbg_theta),
        .blob_valid(seg_bvalid[d]), .blob_ready(seg_bready[d]), .blob_features(seg_bf[d]),
        .frame_done(dbg_seg_done[d]), .segment_count(), .segment_overflow(), .cfg_error(), .busy(),
        .wait_start(seg_wait[d]), .peak_open(), .peak_fifo());
    end
  endgenerate
  // blobs out: the lowest direction with a blob first
  wire [1:0] grant = seg_bvalid[0] ? 2'd0 : seg_bvalid[1] ? 2'd1 : seg_bvalid[2] ? 2'd2 : 2'd3;
  assign m_axis_seg_tvalid = |seg_bvalid;
  assign m_axis_seg_tdest = grant;
  assign m_axis_seg_tdata = seg_bf[grant];
  assign seg_bready = m_axis_seg_tready ? (4'd1 << grant) : 4'd0;
endmodule
