// Top of the front end: AXI4-Stream video in, AXI4-Stream of Table 7.1 pixel words out (for an
// AXI VDMA S2MM in circular mode over the NUM_BUFFERS frame buffers of the ring), the AXI4-Lite
// register page of docs/register_map.md and the frame-done interrupt. One clock (aclk), one
// active-low synchronous reset (aresetn), as Xilinx IP.
//
// Stages 1-4 run here; the segment field of every word is the idle word 0xFFFF (the segmenter
// and the segment-list writer are not part of this RTL yet, see hw/README.md).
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
  wire        enable, stats_reset, frame_sof, frame_start, frame_done;
  wire [11:0] wm1, hm1;
  wire        bt601, split, symmetric;
  wire [15:0] k_lo, k_hi;
  wire [14:0] t_mag;
  wire [13:0] gate;
  wire [30:0] min_pixels;
  wire [8:0]  sfloor, cfloor;
  wire [31:0] dropped;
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
    .opt_shadow_floor(sfloor), .opt_contrast_floor(cfloor), .opt_symmetric(symmetric), .irq(irq));

  frontend_pixels u_pixels (
    .clk(aclk), .rst(rst), .enable(enable), .stats_reset(stats_reset),
    .cfg_width_m1(wm1), .cfg_height_m1(hm1), .cfg_rgb(RGB != 0), .cfg_bt601(bt601),
    .cfg_k_lo(k_lo), .cfg_k_hi(k_hi), .cfg_t_mag(t_mag), .cfg_split(split), .cfg_gate(gate),
    .cfg_shadow_floor(sfloor), .cfg_contrast_floor(cfloor), .cfg_symmetric(symmetric),
    .frame_sof(frame_sof), .frame_start(frame_start), .frame_done(frame_done), .dropped_pixels(dropped),
    .s_axis_tdata(s_axis_video_tdata), .s_axis_tvalid(s_axis_video_tvalid), .s_axis_tready(s_axis_video_tready),
    .s_axis_tuser(s_axis_video_tuser), .s_axis_tlast(s_axis_video_tlast),
    .m_axis_tdata(m_axis_tdata), .m_axis_tvalid(m_axis_tvalid), .m_axis_tready(m_axis_tready),
    .m_axis_tuser(m_axis_tuser), .m_axis_tlast(m_axis_tlast), .m_axis_codes(dbg_codes),
    .m_axis_theta(dbg_theta), .m_axis_mag(dbg_mag), .seg_field(16'hFFFF));
endmodule
