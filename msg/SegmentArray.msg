# The `segmenter` stage's output for one frame: the segments of the four Kirsch directions.
# header: the stamp and frame_id of the camera image the segments came from (for the FPGA source,
# the frame they belong to, not the one whose segment field carried them).
Header header
uint16 width                 # size of the frame the segments came from
uint16 height
Segment[] segments           # grouped by direction N, NW, W, SW; in scan order within a direction
uint32[4] segment_count      # per direction: how many of `segments` belong to it
uint32[4] segment_overflow   # per direction: finished blobs past the segment capacity
uint32[4] dropped_pixels     # per direction: pixels refused for lack of a free label
