// The register page (AXI4-Lite slave, 4 KiB) of docs/register_map.md: status, control latched at
// a frame start when CONFIG_COMMIT changed (refused sets: ERROR_FLAGS bit 2, old options kept),
// the buffer and stamp tables and the publication protocol, the frame-done interrupt.
// The checks are frontEndOptionsFromRegisters' (src/fpga/register_map.cpp) plus the capability
// check of the emulated device: STATISTICS_MODE 1 needs CAPABILITIES bit 0, which this core lacks.
module register_page #(
  parameter [31:0] WIDTH = 752,
  parameter [31:0] HEIGHT = 480,
  parameter [31:0] STRIDE_BYTES = 752 * 8,
  parameter [31:0] NUM_BUFFERS = 4,
  parameter [31:0] BUFFER_BYTES = 3641568,      // 752 x 480 x 8 pixel bytes + 4 list regions of 4096 records
  parameter [31:0] NS_PER_CLOCK = 7,      // the stamp counter's step (ns per clock, rounded)
  parameter [31:0] SEGMENT_CAPACITY = 4096,
  parameter [31:0] LIST_OFFSET = 752 * 8 * 480,  // list layout 1: the regions after the pixel words
  parameter [31:0] LIST_REGION = 188472
) (
  input  wire        clk,
  input  wire        rst,
  // AXI4-Lite slave
  input  wire [11:0] s_axil_awaddr,
  input  wire        s_axil_awvalid,
  output reg         s_axil_awready,
  input  wire [31:0] s_axil_wdata,
  input  wire [3:0]  s_axil_wstrb,
  input  wire        s_axil_wvalid,
  output reg         s_axil_wready,
  output reg  [1:0]  s_axil_bresp,
  output reg         s_axil_bvalid,
  input  wire        s_axil_bready,
  input  wire [11:0] s_axil_araddr,
  input  wire        s_axil_arvalid,
  output reg         s_axil_arready,
  output reg  [31:0] s_axil_rdata,
  output reg  [1:0]  s_axil_rresp,
  output reg         s_axil_rvalid,
  input  wire        s_axil_rready,
  // frame events from the pipeline
  input  wire        frame_sof,       // a frame's first pixel is being taken: latch now
  input  wire        frame_written,   // the frame's last word and its lists have left the core
  input  wire [63:0] list_count,      // that frame's lists: records of direction d in [16 d +: 16]
  input  wire [87:0] list_overflow,   // ... and blobs past the capacity in [22 d +: 22]
  // the options in force (for the next frame after frame_sof)
  output wire        enable,
  output reg         stats_reset,     // CONTROL bit 1, at the frame start
  output reg  [11:0] opt_width_m1,
  output reg  [11:0] opt_height_m1,
  output reg         opt_bt601,
  output reg  [15:0] opt_k_lo,
  output reg  [15:0] opt_k_hi,
  output reg  [14:0] opt_t_mag,
  output reg         opt_split,
  output reg  [13:0] opt_gate,
  output reg  [30:0] opt_min_pixels,
  output reg  [8:0]  opt_shadow_floor,
  output reg  [8:0]  opt_contrast_floor,
  output reg         opt_symmetric,
  output reg  [7:0]  opt_cap,
  output reg         irq
);
  localparam [31:0] ID = 32'h52565447, VERSION = 32'h0001_0006, CAPS = 32'd6;  // BT.601, interrupt
  // control block
  reg [31:0] control, commit, err_clear;
  reg [31:0] r_gray, r_klo, r_khi, r_tmag, r_smode, r_flags, r_gate, r_minpix, r_sfloor, r_cfloor, r_kmode, r_cap;
  // status
  reg [31:0] frame_counter, last_index, error_flags, applied;
  reg [63:0] stamp_end;
  reg [63:0] seg_count_r;
  reg [87:0] seg_ovf_r;
  reg [31:0] now_lo, now_hi;   // the stamp counter, ns: the high half takes the low half's carry a clock later
  reg        now_c;
  wire [63:0] now_ns = {now_hi + {31'd0, now_c}, now_lo};
  // BUFFER_FRAME and BUFFER_STAMP in LUT RAM, written once per frame at its publication; a valid
  // bit per buffer (cleared by reset and when the buffer's next frame starts) makes both read 0
  // while the buffer is being written or has never been.
  reg [31:0] buffer_frame [0:15];
  reg [63:0] buffer_stamp [0:15];
  reg [15:0] buffer_valid;
  // Frames between their start and their publication: a new frame may start while the words of
  // the one before are still in the output FIFO, so up to two, in a queue of (buffer, stamp).
  reg [3:0]  assign_index;     // the buffer of the last frame started
  reg        assigned_any;
  reg [3:0]  q_idx0, q_idx1;
  reg [63:0] q_st0, q_st1;
  reg [1:0]  q_n;

  // option checks (frontEndOptionsFromRegisters, checkBinarizeOptions, capabilities)
  // registered: the fields are written before the CONFIG_COMMIT that makes them count
  reg  cfg_ok;
  wire cfg_ok_now = r_gray <= 32'd1 && r_klo <= 32'hFFFF && r_khi <= 32'hFFFF && r_tmag <= 32'h7FFF &&
                r_smode == 32'd0 && (r_flags & ~32'd1) == 32'd0 && r_gate <= 32'd12868 &&
                r_minpix <= 32'h7FFF_FFFF && r_sfloor >= 32'd1 && r_sfloor <= 32'd256 &&
                r_cfloor >= 32'd1 && r_cfloor <= 32'd256 && r_kmode <= 32'd1 && r_khi >= r_klo &&
                r_cap <= 32'd128;
  always @(posedge clk) cfg_ok <= cfg_ok_now;
  assign enable = control[0];

  wire [3:0] next_index = (!assigned_any || assign_index == NUM_BUFFERS[3:0] - 4'd1) ? 4'd0 : assign_index + 4'd1;
  wire [15:0] next_onehot = 16'd1 << next_index;
  wire [15:0] pub_onehot = 16'd1 << q_idx0;
  wire        start_frame = frame_sof && control[0];
  wire        publish = frame_written && q_n != 2'd0;
  wire [31:0] next_counter = (frame_counter == 32'hFFFF_FFFF) ? 32'd1 : frame_counter + 32'd1;

  integer i;
  // AXI4-Lite write: address and data taken together, one at a time
  reg        aw_h, w_h;
  reg [11:0] aw_a;
  reg [31:0] w_d;
  wire       do_write = aw_h && w_h && !s_axil_bvalid;
  always @(posedge clk) begin
    stats_reset <= 1'b0;
    if (rst) begin
      s_axil_awready <= 1'b0; s_axil_wready <= 1'b0; s_axil_bvalid <= 1'b0; s_axil_bresp <= 2'b00;
      aw_h <= 1'b0; w_h <= 1'b0;
      control <= 32'd0; commit <= 32'd0; err_clear <= 32'd0;
      r_gray <= 0; r_klo <= 768; r_khi <= 1792; r_tmag <= 655; r_smode <= 0; r_flags <= 1;
      // the fields and the options in force reset to deviceResetOptions() (register_map.cpp)
      r_gate <= 4289; r_minpix <= 5; r_sfloor <= 128; r_cfloor <= 64; r_kmode <= 0; r_cap <= 61;
      opt_bt601 <= 1'b0; opt_k_lo <= 16'd768; opt_k_hi <= 16'd1792; opt_t_mag <= 15'd655;
      opt_split <= 1'b1; opt_gate <= 14'd4289; opt_min_pixels <= 31'd5; opt_shadow_floor <= 9'd128;
      opt_contrast_floor <= 9'd64; opt_symmetric <= 1'b0; opt_cap <= 8'd61;
      opt_width_m1 <= WIDTH[11:0] - 12'd1; opt_height_m1 <= HEIGHT[11:0] - 12'd1;
      frame_counter <= 32'd0; last_index <= 32'hFFFF_FFFF; error_flags <= 32'd0; applied <= 32'd0;
      seg_count_r <= 64'd0; seg_ovf_r <= 88'd0;
      now_lo <= 32'd0; now_hi <= 32'd0; now_c <= 1'b0; irq <= 1'b0;
      assign_index <= 4'd0; assigned_any <= 1'b0; q_n <= 2'd0;
      buffer_valid <= 16'd0;
    end else begin
      {now_c, now_lo} <= {1'b0, now_lo} + {1'b0, NS_PER_CLOCK};
      now_hi <= now_hi + {31'd0, now_c};
      irq <= 1'b0;
      // AXI write channel
      if (s_axil_awvalid && !aw_h && !s_axil_awready) begin s_axil_awready <= 1'b1; aw_a <= s_axil_awaddr; aw_h <= 1'b1; end
      else s_axil_awready <= 1'b0;
      if (s_axil_wvalid && !w_h && !s_axil_wready) begin s_axil_wready <= 1'b1; w_d <= s_axil_wdata; w_h <= 1'b1; end
      else s_axil_wready <= 1'b0;
      if (s_axil_bvalid && s_axil_bready) s_axil_bvalid <= 1'b0;
      if (do_write) begin
        aw_h <= 1'b0; w_h <= 1'b0; s_axil_bvalid <= 1'b1; s_axil_bresp <= 2'b00;
        case ({aw_a[11:2], 2'b00})
          12'h080: control <= w_d;
          12'h084: commit <= w_d;
          12'h088: err_clear <= err_clear | w_d;
          12'h090: r_gray <= w_d;
          12'h094: r_klo <= w_d;
          12'h098: r_khi <= w_d;
          12'h09C: r_tmag <= w_d;
          12'h0A0: r_smode <= w_d;
          12'h0A4: r_flags <= w_d;
          12'h0A8: r_gate <= w_d;
          12'h0AC: r_minpix <= w_d;
          12'h0B0: r_sfloor <= w_d;
          12'h0B4: r_cfloor <= w_d;
          12'h0B8: r_kmode <= w_d;
          12'h0BC: r_cap <= w_d;
          default: ;
        endcase
      end
      // frame start: error clear, reset, configuration; the buffer is marked as being written
      if (frame_sof) begin
        if (err_clear != 32'd0) error_flags <= error_flags & ~err_clear;
        err_clear <= 32'd0;
        if (control[1]) begin
          stats_reset <= 1'b1;
          control[1] <= 1'b0;
        end
        if (commit != applied) begin
          applied <= commit;
          if (cfg_ok) begin
            opt_bt601 <= r_gray[0]; opt_k_lo <= r_klo[15:0]; opt_k_hi <= r_khi[15:0];
            opt_t_mag <= r_tmag[14:0]; opt_split <= r_flags[0]; opt_gate <= r_gate[13:0];
            opt_min_pixels <= r_minpix[30:0]; opt_shadow_floor <= r_sfloor[8:0];
            opt_contrast_floor <= r_cfloor[8:0]; opt_symmetric <= r_kmode[0];
            opt_cap <= r_cap[7:0];
          end else begin
            error_flags <= ((err_clear != 32'd0) ? (error_flags & ~err_clear) : error_flags) | 32'd4;
          end
        end
      end
      // the queue of started frames: push at the start, pop at the publication
      if (start_frame) begin
        assign_index <= next_index;
        assigned_any <= 1'b1;
      end
      case ({start_frame, publish})
        2'b10: begin
          if (q_n == 2'd0) begin q_idx0 <= next_index; q_st0 <= now_ns; end
          else begin q_idx1 <= next_index; q_st1 <= now_ns; end
          q_n <= q_n + 2'd1;
        end
        2'b01: begin
          q_idx0 <= q_idx1; q_st0 <= q_st1;
          q_n <= q_n - 2'd1;
        end
        2'b11: begin
          if (q_n == 2'd1) begin q_idx0 <= next_index; q_st0 <= now_ns; end
          else begin q_idx0 <= q_idx1; q_st0 <= q_st1; q_idx1 <= next_index; q_st1 <= now_ns; end
        end
        default: ;
      endcase
      buffer_valid <= (buffer_valid | (publish ? pub_onehot : 16'd0)) & ~(start_frame ? next_onehot : 16'd0);
      // publication: stamp, status, BUFFER_FRAME, LAST_INDEX, FRAME_COUNTER, interrupt (the
      // page's registers change together on this clock; a reader sees them in that order of
      // dependence because FRAME_COUNTER is what it polls)
      if (publish) begin
        stamp_end <= now_ns;
        seg_count_r <= list_count;
        seg_ovf_r <= list_overflow;
        if (list_overflow != 88'd0) error_flags <= error_flags | 32'd1;  // segment overflow
        last_index <= {28'd0, q_idx0};
        frame_counter <= next_counter;
        irq <= control[2];
      end
    end
  end

  always @(posedge clk) begin
    if (!rst && publish) begin
      buffer_frame[q_idx0] <= next_counter;
      buffer_stamp[q_idx0] <= q_st0;
    end
  end

  // AXI4-Lite read
  reg [31:0] rd;
  wire [11:0] ra = {s_axil_araddr[11:2], 2'b00};
  wire [11:0] so = ra - 12'h140;  // offset into the stamp table
  always @(*) begin
    rd = 32'd0;
    case (ra)
      12'h000: rd = ID;
      12'h004: rd = VERSION;
      12'h008: rd = CAPS;
      12'h00C: rd = frame_counter;
      12'h010: rd = last_index;
      12'h014: rd = WIDTH;
      12'h018: rd = HEIGHT;
      12'h01C: rd = STRIDE_BYTES;
      12'h020: rd = NUM_BUFFERS;
      12'h024: rd = BUFFER_BYTES;
      12'h028: rd = error_flags;
      12'h02C: rd = applied;
      12'h060: rd = 32'd2048;
      12'h064: rd = SEGMENT_CAPACITY;
      12'h068: rd = stamp_end[31:0];
      12'h06C: rd = stamp_end[63:32];
      12'h070: rd = 32'd1;   // LIST_LAYOUT: the lists after the pixel words
      12'h074: rd = LIST_OFFSET;
      12'h078: rd = LIST_REGION;
      12'h080: rd = control;
      12'h084: rd = commit;
      12'h088: rd = err_clear;
      12'h090: rd = r_gray;
      12'h094: rd = r_klo;
      12'h098: rd = r_khi;
      12'h09C: rd = r_tmag;
      12'h0A0: rd = r_smode;
      12'h0A4: rd = r_flags;
      12'h0A8: rd = r_gate;
      12'h0AC: rd = r_minpix;
      12'h0B0: rd = r_sfloor;
      12'h0B4: rd = r_cfloor;
      12'h0B8: rd = r_kmode;
      12'h0BC: rd = r_cap;
      default: begin
        // the counters of the lists in the last published buffer (DROPPED_PIXELS: 0, no pixel is
        // ever refused a label)
        if (ra >= 12'h030 && ra < 12'h040) rd = {10'd0, seg_ovf_r[22 * ra[3:2] +: 22]};
        else if (ra >= 12'h050 && ra < 12'h060) rd = {16'd0, seg_count_r[16 * ra[3:2] +: 16]};
        else if (ra >= 12'h100 && ra < 12'h140) rd = buffer_valid[ra[5:2]] ? buffer_frame[ra[5:2]] : 32'd0;
        else if (ra >= 12'h140 && ra < 12'h1C0)
          rd = !buffer_valid[so[6:3]] ? 32'd0 : (so[2] ? buffer_stamp[so[6:3]][63:32] : buffer_stamp[so[6:3]][31:0]);
      end
    endcase
  end
  always @(posedge clk) begin
    if (rst) begin
      s_axil_arready <= 1'b0; s_axil_rvalid <= 1'b0; s_axil_rresp <= 2'b00; s_axil_rdata <= 32'd0;
    end else begin
      s_axil_arready <= 1'b0;
      if (s_axil_rvalid && s_axil_rready) s_axil_rvalid <= 1'b0;
      if (s_axil_arvalid && !s_axil_arready && !s_axil_rvalid) begin
        s_axil_arready <= 1'b1;
        s_axil_rdata <= rd;
        s_axil_rvalid <= 1'b1;
        s_axil_rresp <= 2'b00;
      end
    end
  end
endmodule
