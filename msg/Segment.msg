# One line segment of the `segmenter` stage: one 4-connected blob of one Kirsch direction's binary
# plane (include/ravven_tag/segmenter.h, thesis 4.3.4.3). Pixel coordinates, OpenCV convention.
uint16 x0
uint16 y0
uint16 x1
uint16 y1
int16 theta_q13       # gradient angle at the blob's max_x point, Q13 radians (pi = 25736)
uint8 direction       # Kirsch direction: 0 N, 1 NW, 2 W, 3 SW

# The blob's feature registers (segmenter.h BlobFeatures), in the order
# min_x, max_x, min_y, max_y, min_sum (x+y), max_sum, min_diff (x-y), max_diff.
# Empty when the source does not carry them (the FPGA segment stream carries endpoints and theta).
bool has_features
uint16[8] feature_x
uint16[8] feature_y
int16[8] feature_theta_q13
uint32 pixel_count
