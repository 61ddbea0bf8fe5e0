// The list of one direction in list layout 1 (docs/stream_format.md section 11): each blob the
// segmenter emits becomes an extended segment record as it closes, written out in 64-bit beats of
// four 16-bit words (word 4j in bits 15..0 of beat j) with the beat's index in the direction's
// region; the format word first, then the records, the end record (this direction's count and
// overflow, zeros for the other three) and the two check words (CRC-16/CCITT-FALSE over every
// word before them). Word for word encodeDirectionList (src/fpga/stream_format.cpp) of the
// model's list of the same frame.
//
// Per blob: segmentFromFeatures (the longest of six extreme-point pairs, first of equals wins:
// one pair a clock, in two stages), theta11 = round(theta of max_x * 1024 / pi) (an 11-step restoring divider,
// beside the pairs), then 23 words, one a clock while the output takes them. About 34 clocks a
// record; blob_ready is low meanwhile (the segmenter waits, the FIFOs before it absorb it).
module list_writer #(
  parameter [1:0] DIR = 2'd0
) (
  input  wire         clk,
  input  wire         rst,
  input  wire         frame_start,      // the frame's segmenters start (only while idle)
  output wire         idle,             // no list in progress, every beat taken
  // the segmenter's blobs (segmenter.v: point i in [40 i +: 40] as {theta, y, x}, pixels [320 +: 24])
  input  wire         blob_valid,
  output wire         blob_ready,
  input  wire [343:0] blob_features,
  input  wire         seg_done,         // the frame's last blob was taken
  input  wire [15:0]  seg_count,
  input  wire [21:0]  seg_overflow,
  // beats out
  output reg          b_valid,
  input  wire         b_ready,
  output reg  [63:0]  b_data,
  output reg  [7:0]   b_keep,
  output reg  [19:0]  b_index,          // beat index in the region
  output reg          b_last            // the list's last beat
);
  localparam S_IDLE = 3'd0, S_FMT = 3'd1, S_WAIT = 3'd2, S_CALC = 3'd3, S_REC = 3'd4, S_END = 3'd5,
             S_CHK = 3'd6;
  localparam [25:0] PI_Q13 = 26'd25736;
  reg [2:0]   st;
  reg [343:0] f;
  reg         done_pend;
  reg [21:0]  count_q, ovf_q;
  reg [4:0]   wi;          // word of a record, 0 .. 22; of the end record (dd, k); check 0 .. 1
  reg [1:0]   dd;
  reg [2:0]   k;
  reg [3:0]   cnt;         // S_CALC clock
  reg [2:0]   best;
  reg [12:0]  best_len;
  reg [25:0]  num, dsh;
  reg [10:0]  q;
  reg [15:0]  crc;
  reg [15:0]  crc_in;      // the word pushed last clock, into the CRC this clock
  reg         crc_pend;
  reg [3:0]   fpi;         // feature word 0 .. 15 of the record: point fpi[3:1], y when fpi[0]
  reg [47:0]  acc;         // words 0 .. 2 of the beat being filled
  reg [1:0]   slot;
  reg [19:0]  beats;

  assign blob_ready = st == S_WAIT;
  assign idle = st == S_IDLE && !b_valid;

  // CRC-16/CCITT-FALSE of one 16-bit word, MSB first
  function [15:0] crc_word;
    input [15:0] c0;
    input [15:0] w;
    integer j;
    reg [15:0] c;
    begin
      c = c0 ^ w;
      for (j = 0; j < 16; j = j + 1) c = c[15] ? ({c[14:0], 1'b0} ^ 16'h1021) : {c[14:0], 1'b0};
      crc_word = c;
    end
  endfunction
  function [15:0] sw;  // a sub-stream word (f, s, payload)
    input [2:0] fc;
    input [1:0] s;
    input [10:0] p;
    sw = {fc, s, p};
  endfunction

  // Point i's x (y) of the feature vector: an 8:1 multiplexer (a part-select at 40 i would be a
  // 344-bit shifter).
  function [11:0] px;
    input [343:0] v;
    input [2:0] i;
    case (i)
      3'd0: px = v[11:0];    3'd1: px = v[51:40];   3'd2: px = v[91:80];   3'd3: px = v[131:120];
      3'd4: px = v[171:160]; 3'd5: px = v[211:200]; 3'd6: px = v[251:240]; default: px = v[291:280];
    endcase
  endfunction
  function [11:0] py;
    input [343:0] v;
    input [2:0] i;
    case (i)
      3'd0: py = v[23:12];   3'd1: py = v[63:52];   3'd2: py = v[103:92];  3'd3: py = v[143:132];
      3'd4: py = v[183:172]; 3'd5: py = v[223:212]; 3'd6: py = v[263:252]; default: py = v[303:292];
    endcase
  endfunction

  // the six pairs of segmentFromFeatures: (min_x, max_x), (min_x, min_y), (min_x, max_y),
  // (max_x, min_y), (max_x, max_y), (min_y, max_y)
  wire [2:0] pa = (cnt == 4'd0 || cnt == 4'd1 || cnt == 4'd2) ? 3'd0 : (cnt == 4'd3 || cnt == 4'd4) ? 3'd1 : 3'd2;
  wire [2:0] pb = (cnt == 4'd0) ? 3'd1 : (cnt == 4'd1 || cnt == 4'd3) ? 3'd2 : 3'd3;
  wire [11:0] ax = px(f, pa), ay = py(f, pa);
  wire [11:0] bx = px(f, pb), by = py(f, pb);
  wire [11:0] dx = ax >= bx ? ax - bx : bx - ax;
  wire [11:0] dy = ay >= by ? ay - by : by - ay;
  // two stages: the differences of pair cnt, then (a clock later) their sum against the best
  reg  [11:0] dxq, dyq;
  wire [12:0] len = {1'b0, dxq} + {1'b0, dyq};
  // the record's endpoints: the best pair
  wire [2:0]  ea = (best <= 3'd2) ? 3'd0 : (best <= 3'd4) ? 3'd1 : 3'd2;
  wire [2:0]  eb = (best == 3'd0) ? 3'd1 : (best == 3'd1 || best == 3'd3) ? 3'd2 : 3'd3;
  wire [15:0] theta = f[40 + 24 +: 16];   // max_x's
  wire [23:0] pc24 = f[320 +: 24];
  wire [21:0] pc = pc24[23:22] != 2'd0 ? 22'h3FFFFF : pc24[21:0];
  wire [10:0] theta11 = theta[15] ? (~q + 11'd1) : q;
  wire [11:0] fx = px(f, fpi[3:1]), fy = py(f, fpi[3:1]);
  wire [11:0] e0x = px(f, ea), e0y = py(f, ea), e1x = px(f, eb), e1y = py(f, eb);
  reg  [15:0] rec_word;
  always @(*) begin
    case (wi)
      5'd0: rec_word = sw(3'd0, DIR, e0x[10:0]);
      5'd1: rec_word = sw(3'd1, DIR, e0y[10:0]);
      5'd2: rec_word = sw(3'd2, DIR, e1x[10:0]);
      5'd3: rec_word = sw(3'd3, DIR, e1y[10:0]);
      5'd4: rec_word = sw(3'd4, DIR, theta11);
      5'd21: rec_word = sw(3'd6, DIR, pc[10:0]);
      5'd22: rec_word = sw(3'd6, DIR, pc[21:11]);
      default: rec_word = fpi[0] ? sw(3'd1, DIR, fy[10:0]) : sw(3'd0, DIR, fx[10:0]);
    endcase
  end
  wire [21:0] end_v = (dd != DIR || k[2:1] == 2'd2) ? 22'd0 : (k[2:1] == 2'd0 ? count_q : ovf_q);
  wire [15:0] end_word = sw(k[2:1] == 2'd0 ? 3'd5 : 3'd6, dd, k[0] ? end_v[21:11] : end_v[10:0]);
  wire [15:0] chk_word = wi[0] ? {3'd7, 2'd1, 6'd0, crc[15:11]} : {3'd7, 2'd0, crc[10:0]};

  // the word offered this clock and whether it goes out
  wire        can_push = !b_valid || b_ready;
  // (the check words wait for the CRC of the last end-record word)
  wire        pushing = can_push && (st == S_FMT || st == S_REC || st == S_END || (st == S_CHK && !crc_pend));
  wire [15:0] word = st == S_FMT ? 16'hF001 : st == S_REC ? rec_word : st == S_END ? end_word : chk_word;
  wire        last_word = st == S_CHK && wi[0];

  always @(posedge clk) begin
    if (rst) begin
      st <= S_IDLE;
      b_valid <= 1'b0;
      done_pend <= 1'b0;
      slot <= 2'd0;
      crc_pend <= 1'b0;
    end else begin
      if (seg_done) begin
        done_pend <= 1'b1;
        count_q <= {6'd0, seg_count};
        ovf_q <= seg_overflow;
      end
      // the beat register
      if (b_valid && b_ready) b_valid <= 1'b0;
      crc_pend <= 1'b0;
      if (crc_pend) crc <= crc_word(crc, crc_in);
      if (pushing) begin
        if (st != S_CHK) begin
          crc_in <= word;
          crc_pend <= 1'b1;
        end
        if (slot == 2'd3 || last_word) begin
          b_valid <= 1'b1;
          b_data <= slot == 2'd0 ? {48'd0, word} : slot == 2'd1 ? {32'd0, word, acc[15:0]} :
                    slot == 2'd2 ? {16'd0, word, acc[31:0]} : {word, acc};
          b_keep <= slot == 2'd0 ? 8'h03 : slot == 2'd1 ? 8'h0F : slot == 2'd2 ? 8'h3F : 8'hFF;
          b_index <= beats;
          b_last <= last_word;
          beats <= beats + 20'd1;
          slot <= 2'd0;
        end else begin
          case (slot)
            2'd0: acc[15:0] <= word;
            2'd1: acc[31:16] <= word;
            default: acc[47:32] <= word;
          endcase
          slot <= slot + 2'd1;
        end
      end
      case (st)
        S_IDLE: if (frame_start) begin
          st <= S_FMT;
          crc <= 16'hFFFF;
          beats <= 20'd0;
          slot <= 2'd0;
        end
        S_FMT: if (pushing) st <= S_WAIT;
        S_WAIT: begin
          if (blob_valid) begin
            f <= blob_features;
            st <= S_CALC;
            cnt <= 4'd0;
            num <= {theta_abs(blob_features[40 + 24 +: 16]), 10'd0} + 26'd12868;
            dsh <= PI_Q13 << 10;
            q <= 11'd0;
          end else if (done_pend || seg_done) begin
            // seg_done comes after the last blob was taken
            st <= S_END;
            dd <= 2'd0;
            k <= 3'd0;
            done_pend <= 1'b0;  // (the counters of a seg_done on this clock are latched above)
          end
        end
        S_CALC: begin
          dxq <= dx;
          dyq <= dy;
          if (cnt >= 4'd1 && cnt <= 4'd6 && (cnt == 4'd1 || len > best_len)) begin
            best <= cnt[2:0] - 3'd1;
            best_len <= len;
          end
          if (num >= dsh) begin
            num <= num - dsh;
            q <= {q[9:0], 1'b1};
          end else begin
            q <= {q[9:0], 1'b0};
          end
          dsh <= dsh >> 1;
          cnt <= cnt + 4'd1;
          if (cnt == 4'd10) begin
            st <= S_REC;
            wi <= 5'd0;
            fpi <= 4'd0;
          end
        end
        S_REC: if (pushing) begin
          wi <= wi + 5'd1;
          if (wi >= 5'd5) fpi <= fpi + 4'd1;
          if (wi == 5'd22) st <= S_WAIT;
        end
        S_END: if (pushing) begin
          if (k == 3'd5) begin
            k <= 3'd0;
            dd <= dd + 2'd1;
            if (dd == 2'd3) begin
              st <= S_CHK;
              wi <= 5'd0;
            end
          end else begin
            k <= k + 3'd1;
          end
        end
        default: if (pushing) begin  // S_CHK
          wi <= wi + 5'd1;
          if (wi[0]) st <= S_IDLE;
        end
      endcase
    end
  end

  function [15:0] theta_abs;  // |theta| of a Q13 angle (-32768 gives 32768)
    input [15:0] t;
    theta_abs = t[15] ? (~t + 16'd1) : t;
  endfunction
endmodule
