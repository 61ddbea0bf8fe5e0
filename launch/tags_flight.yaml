# Tags of the synthetic flight (make_flight_bag, docs/flight_bag.md): a floor of 9x6 tag36h11
# tags, ids 0..53, all 0.16 m (outer edge of the black border). Loaded by pipeline.launch into
# the detecting nodelet's private namespace (~families, ~tag_size, ~standalone_tags).
families: tag36h11          # comma-separated libapriltag family names
tag_size: 0.16              # metres, for every id not listed in standalone_tags (0 = unknown: no pose)
max_hamming: 2              # bits corrected at most
# apriltag_ros's form, for tags whose size or frame name differs from the default
# (the tf frame is then `name` instead of tag_<id>); none do on the flight's floor.
standalone_tags: []
