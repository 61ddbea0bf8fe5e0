# One detected tag. The first three fields are apriltag_ros's AprilTagDetection, so tools written for
# it read this message unchanged; the rest is ravven_tag's superset.
int32[] id            # one id (apriltag_ros uses several for bundles)
float64[] size        # tag edge length in metres (outer edge of the black border); 0 = unknown
geometry_msgs/PoseWithCovarianceStamped pose   # tag frame in the camera frame (apriltag_ros axes)

string family         # libapriltag family name, e.g. tag36h11
int32 hamming         # bits corrected
float32 decision_margin
# Corners in AprilTag 3's order (p0 = tag (-1,+1) .. p3 = (-1,-1), counter-clockwise on screen),
# pixel convention of sensor_msgs/CameraInfo and OpenCV: the centre of pixel (i, j) is at (i, j).
float64[8] corners    # x0 y0 x1 y1 x2 y2 x3 y3
float64[2] centre     # x y
float64[9] homography # row-major, tag (-1..1) -> pixel
bool pose_valid       # false: no camera_info or unknown size; pose is then all zeros
float64 reprojection_error       # RMS over the 4 corners, pixels, of the reported pose
float64 reprojection_error_alt   # the other IPPE solution's
float64 ambiguity                # error / error_alt: near 1 means the two solutions are ambiguous
