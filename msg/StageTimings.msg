# Wall time of each pipeline stage for one frame, in pipeline order (the stage names of
# include/ravven_tag/stage_names.h: preprocess gradient kirsch binarize segmenter quads decode pose).
# header = the image's header. A nodelet of the chain publishes only its own stages.
Header header
string[] stage
float64[] ms
float64 total_ms
