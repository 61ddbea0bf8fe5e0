# The dynamic_reconfigure parameters of ravven_tag, each declared once. Every .cfg file of cfg/
# imports this module and adds the stages it configures: the stage nodelets' files one stage each,
# Detector.cfg all of them (in groups), FpgaFrontend.cfg the front-end options the FPGA's control
# registers hold. Real units here; nodelets/common/config_options.h rounds them once to the core's
# fixed-point fields (k_*_q8 = round(256 k), t_mag_q13 = round(8192 t), orientation_gate_q13 =
# round(8192 rad), *_floor_q8 = round(256 f)). The defaults are the core's option structs
# (test/ros/cfg_defaults.cpp checks every one against them).
#
# catkin regenerates a config when its .cfg file changes: after an edit here, touch the .cfg files.
#
# Each add_* function takes the ParameterGenerator (for its enums) and where to add: the generator
# itself or one of its groups.
from dynamic_reconfigure.parameter_generator_catkin import bool_t, double_t, int_t

PACKAGE = "ravven_tag"


def add_preprocess(gen, to, bt601_help="(77R+150G+29B+128)>>8: exact luma"):
    """Stage 1 `preprocess` (PreprocessOptions; thesis 4.3.1, eq. 4.2)."""
    gray_modes = gen.enum([gen.const("shift_add", int_t, 0, "(R>>2)+(G>>1)+(B>>3): the hardware mode, gain 0.875"),
                           gen.const("bt601", int_t, 1, bt601_help)],
                          "Colour to gray conversion")
    to.add("gray_mode", int_t, 0, "Colour to gray conversion (mono8 input passes untouched)", 0, 0, 1,
           edit_method=gray_modes)


def add_binarize(gen, to, statistics_default=1,
                 current_frame_help="thresholds from the frame itself (software, no lag)", threshold_cap=True):
    """Stages 3-4 `kirsch` and `binarize` (KirschOptions, BinarizeOptions; thesis 4.3.4, 5.4).
    statistics_default: 1 (current frame) for the CPU, 0 (previous frame) for the FPGA's reset.
    threshold_cap: False for a front end without the THRESHOLD_CAP_Q8 register (every backend has it now)."""
    modes = gen.enum([gen.const("previous_frame", int_t, 0, "thresholds from frame N-1 (hardware, one frame of lag)"),
                      gen.const("current_frame", int_t, 1, current_frame_help)],
                     "Which frame gives the Kirsch statistics for the thresholds")
    to.add("k_lo", double_t, 0, "Low threshold, standard deviations above the mean (gated by t_mag)", 3.0, 0.0, 255.0)
    to.add("k_hi", double_t, 0, "High threshold, standard deviations above the mean (always accepted; >= k_lo)",
           7.0, 0.0, 255.0)
    to.add("t_mag", double_t, 0, "Gradient magnitude gate of the low threshold (normalized image, 1 = full step over 2 px)",
           0.0799560546875, 0.0, 1.4142)
    to.add("statistics_mode", int_t, 0, "Statistics used for the thresholds", statistics_default, 0, 1, edit_method=modes)
    to.add("split_polarity", bool_t, 0, "Write 1/2 by edge polarity so inner and outer border edges stay apart", True)
    to.add("orientation_gate_deg", double_t, 0, "Keep a pixel in plane d only within this angle of the mask normal (0 = off)",
           30.0, 0.0, 90.0)
    to.add("shadow_floor", double_t, 0, "Shadow compensation: lowest scale of the low threshold in a tile darker than the frame's whites (1 = off)", 0.5, 0.004, 1.0)
    to.add("contrast_floor", double_t, 0, "Contrast compensation: lowest scale of the magnitude gate t_mag in a frame whose gray range is below 90% of the scale (1 = off)", 0.25, 0.004, 1.0)
    if threshold_cap:
        to.add("threshold_cap", double_t, 0, "Cluttered frames (checkerboard or tiled floors, grids, fine texture): thresholds at most this fraction of a step edge's response over the frame's gray range (0 = off)", 0.24, 0.0, 0.5)
    to.add("symmetric_kirsch", bool_t, 0, "Kirsch: each plane the larger of its mask and the opposite one (the same for both polarities and every orientation); false = the thesis", False)


def add_segmenter(gen, to, capacities=True):
    """Stage 5 `segmenter` (SegmenterOptions; labels: the hardware's 11-bit capacity; segments: 4096, what a direction's list region in DDR holds).
    capacities: False where the bitstream fixes them (the FPGA)."""
    to.add("min_pixels", int_t, 0, "Blobs with fewer pixels are dropped (1 = keep all, the thesis; 5 = none the quads stage can use is lost)", 5, 0, 100000)
    if capacities:
        to.add("label_capacity", int_t, 0, "Labels open at once per direction", 2048, 1, 65535)
        to.add("segment_capacity", int_t, 0, "Segments kept per direction per frame (the rest count as overflow)", 4096, 0, 65535)


def add_quads(gen, to):
    """Stage 6 `quads` (QuadOptions)."""
    to.add("min_segment_length", int_t, 0, "Shortest segment used, px (|dx|+|dy|)", 4, 1, 1000)
    to.add("max_theta_misalignment_deg", double_t, 0, "Largest segment normal vs theta angle when orienting by theta", 35.0, 0.0, 180.0)
    to.add("min_contrast", double_t, 0, "Smallest contrast across a segment, gray levels", 8.0, 0.0, 255.0)
    to.add("max_gap_fraction", double_t, 0, "Largest end-to-start gap, fraction of the shorter segment", 0.5, 0.0, 10.0)
    to.add("min_gap_px", double_t, 0, "Gap always allowed, px", 6.0, 0.0, 100.0)
    to.add("max_overshoot_fraction", double_t, 0, "How far a segment may run on past a corner, fraction of its length", 0.75, 0.5, 0.99)
    to.add("min_turn_deg", double_t, 0, "Smallest turn between consecutive sides, degrees", 12.0, 0.0, 90.0)
    to.add("merge_angle_deg", double_t, 0, "Collinear merge: largest angle, degrees", 12.0, 0.0, 90.0)
    to.add("merge_gap_px", double_t, 0, "Collinear merge: largest gap, px", 6.0, 0.0, 100.0)
    to.add("min_area_px2", double_t, 0, "Smallest quad area, px^2", 64.0, 0.0, 1.0e6)
    to.add("refine_edges", bool_t, 0, "Sub-pixel edge refinement on the gray image", True)
    to.add("refine_search_px", double_t, 0, "Half-width of the refinement search across an edge, px", 3.0, 0.1, 20.0)
    to.add("complete_three_sides", bool_t, 0, "Close three-side chains when refinement finds the fourth edge", True)
    to.add("max_quads", int_t, 0, "Most quads per frame", 1024, 0, 100000)


def add_decode(gen, to):
    """Stage 7 `decode` (DecoderOptions)."""
    to.add("max_hamming", int_t, 0, "Bits the code lookup may correct", 2, 0, 3)
    to.add("decode_sharpening", double_t, 0, "Laplacian weight on the bit values (as AprilTag 3)", 0.25, 0.0, 4.0)
    to.add("min_decision_margin", double_t, 0, "Drop detections below this decision margin", 0.0, 0.0, 255.0)
    to.add("min_white_black_diff", double_t, 0, "White minus black model at the centre, gray levels", 5.0, 0.0, 255.0)
    to.add("max_border_error_fraction", double_t, 0, "Largest fraction of wrong border samples (1 = off)", 0.25, 0.0, 1.0)


def add_pose(gen, to):
    """Stage 8 `pose` (PoseOptions)."""
    to.add("corner_sigma_px", double_t, 0, "Corner standard deviation for the covariance, px", 0.5, 0.001, 100.0)
    to.add("sigma_from_residual", bool_t, 0, "Estimate the corner sigma from the residual (floored at min_sigma_px)", False)
    to.add("min_sigma_px", double_t, 0, "Floor of the residual sigma, px", 0.05, 0.0, 100.0)
    to.add("pose_refine", bool_t, 0, "Levenberg-Marquardt refinement of the best IPPE solution", False)
    to.add("pose_refine_max_iterations", int_t, 0, "Iterations of the refinement", 20, 1, 1000)
