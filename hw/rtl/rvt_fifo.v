// Synchronous FIFO, first-word fall-through (LUTRAM): the output stream's elastic buffer.
module rvt_fifo #(
  parameter W = 64,
  parameter LOG2 = 4
) (
  input  wire         clk,
  input  wire         rst,
  input  wire         wr,
  input  wire [W-1:0] wdata,
  output wire         full,
  input  wire         rd,
  output wire [W-1:0] rdata,
  output wire         empty
);
  reg [W-1:0]  mem [0:(1 << LOG2) - 1];
  reg [LOG2:0] wp, rp;
  wire [LOG2:0] count = wp - rp;
  assign full = count[LOG2];
  assign empty = wp == rp;
  assign rdata = mem[rp[LOG2-1:0]];
  always @(posedge clk) begin
    if (wr && !full) mem[wp[LOG2-1:0]] <= wdata;
  end
  always @(posedge clk) begin
    if (rst) begin
      wp <= 0;
      rp <= 0;
    end else begin
      if (wr && !full) wp <= wp + 1'b1;
      if (rd && !empty) rp <= rp + 1'b1;
    end
  end
endmodule
