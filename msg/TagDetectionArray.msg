# All tags detected in one image. header = the image's header (stamp, camera frame_id).
Header header
TagDetection[] detections
